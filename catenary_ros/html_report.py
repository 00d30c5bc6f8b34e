"""``catenary report PATH --html FILE``: one self-contained HTML page of a study directory (``catenary run --out``),
a batch run's output (the lines of ``catenary run --json``) or an MCAP recording of the sim node.

The page needs nothing but itself to open (figures are PNG in data: URIs, the style is inline, no script, no link
out): it can be mailed or archived with the study. What it shows, as far as the input has it:

- the statistics table, cells inside the EN 50318 ranges (config/en50318_ranges.yaml) green, outside red;
- contact force (low-pass filtered) and uplift against position (the seed's Figs. 10-17);
- the statistics against speed with the ranges drawn in (Figs. 18-19);
- contact loss and sigma over one design axis (a line per speed) or two (a heat map per speed, Fig. 20);
- the static stiffness of the contact wire along the analysed spans;
- with the model's line features (and nothing of them without): its irregularities (parts, the contact wire's
  deviation drawn under the force, its RMS and peak), the roof motion under each pantograph (z_b drawn under the
  uplift, its RMS and peak) and the dropper forces per dropper (figure and table, as `catenary run` and
  `catenary report` give them);

each figure with the command and the model file it came from.
"""
from __future__ import annotations

import base64
import csv
import hashlib
import html
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: passes whose force and uplift are drawn (a study's first variant at each speed when it has more)
MAX_TRACE_PASSES = 6
#: speeds with a heat map of their own
MAX_HEATMAP_SPEEDS = 4
#: probes per span of the stiffness figure
STIFFNESS_POINTS = 41
TABLE_COLUMNS = (  # key, header, scale
    ("fm_n", "Fm [N]", 1.0), ("sigma_n", "sigma [N]", 1.0), ("stat_max_n", "Fm+3s [N]", 1.0),
    ("stat_min_n", "Fm-3s [N]", 1.0), ("max_n", "max [N]", 1.0), ("min_n", "min [N]", 1.0),
    ("max_support_uplift_m", "support uplift [mm]", 1000.0), ("contact_loss_pct", "contact loss [%]", 1.0),
    ("uplift_mean_m", "mean uplift [mm]", 1000.0), ("uplift_sigma_m", "uplift sd [mm]", 1000.0))


class HtmlReportError(ValueError):
    """The input is not a study, a batch run's output or a recording the report can read: one line."""


@dataclass
class Trace:
    label: str
    pantographs: dict            # name -> {"x", "force" (filtered), "uplift"} arrays
    deviation: object = None     # line_features.WireDeviation of the pass's model (irregularities)
    roof: list = field(default_factory=list)   # [(label, position_m, z_b_m)]


@dataclass
class ReportInput:
    title: str
    kind: str                    # "study", "batch run output", "recording"
    origin: str                  # the command (or file) the results came from
    config_note: str             # the model file: path and content hash, or why there is none
    rows: list                   # dicts: RESULT_KEYS (what a row has), "set" (dict), "error" (text or absent)
    axes: list                   # [(key, [values])]
    cfg: object = None           # the (base) ModelConfig, when the input has it
    traces: list = field(default_factory=list)
    window_m: tuple | None = None
    support_x_m: tuple = ()
    irregularities: list = field(default_factory=list)  # [(label, line_features.irregularity_summary)]
    roof: list = field(default_factory=list)            # [(pass label, {"pantograph", "source", "rms_m", ...})]
    droppers: list = field(default_factory=list)        # [(pass label, droppers.py rows)]


# --------------------------------------------------------------------------- inputs
def read_input(path: str | Path) -> ReportInput:
    path = Path(path)
    if path.is_dir():
        if not (path / "study.json").is_file():
            raise HtmlReportError(f"{path}: a directory without study.json is not a study (catenary run --out DIR)")
        return _study_input(path)
    if not path.is_file():
        raise HtmlReportError(f"{path}: no such file or directory")
    if path.suffix == ".mcap":
        return _recording_input(path)
    return _batch_input(path)


def _config_note(file: str, text: str) -> str:
    return f"{file} (sha256 {hashlib.sha256(text.encode()).hexdigest()[:12]})"


def _study_input(directory: Path) -> ReportInput:
    import yaml

    from .core.config import ConfigError, parse_model_config
    from .studies.store import ROWS, TRACES, parse_result_row, read_features, read_traces
    study = json.loads((directory / "study.json").read_text(encoding="utf-8"))
    axes = [(key, values) for key, values in study["axes"]]
    try:
        cfg = parse_model_config(yaml.safe_load(study["config_text"]), study["config_file"], study["config_text"])
    except (ConfigError, yaml.YAMLError):
        cfg = None
    text = (directory / ROWS).read_text(encoding="utf-8")
    lines = sorted(csv.DictReader(text[:text.rfind("\n") + 1].splitlines()), key=lambda r: int(r["pass"]))
    rows, passes = [], {}
    for line in lines:
        values = {key: json.loads(line[key]) for key, _ in axes}
        if line["error"]:
            row = {"speed_kmh": float(line["speed_kmh"]) if line["speed_kmh"] else None, "error": line["error"]}
        else:
            row = parse_result_row(line)
        row["set"], row["pass"] = values, int(line["pass"])
        rows.append(row)
        passes.setdefault(row["pass"], row)
    chosen = sorted(passes)
    if len(chosen) > MAX_TRACE_PASSES:  # the first variant's passes: force and uplift against speed
        first = passes[chosen[0]]["set"]
        chosen = [i for i in chosen if passes[i]["set"] == first][:MAX_TRACE_PASSES]
    varied = any(key.startswith("irregularities") for key, _ in axes)
    traces, irregularities = [], []
    for index in chosen:
        file = directory / TRACES / f"pass-{index:06d}.npz"
        if file.is_file() and not passes[index].get("error"):
            label = _pass_label(passes[index])
            pantographs = read_traces(file)
            roof = [(f"{name}: prescribed", data["x"], data["roof"]) for name, data in pantographs.items()
                    if "roof" in data]
            pass_cfg = _variant_config(study, passes[index]["set"]) if varied else cfg
            deviation = _deviation(pass_cfg)
            traces.append(Trace(label, pantographs, deviation, roof))
            variant = " ".join(f"{k}={v}" for k, v in passes[index]["set"].items())
            if varied and deviation is not None and variant not in [v for v, _ in irregularities]:
                irregularities.append((variant, _irregularity_summary(pass_cfg, deviation)))
    if not varied and cfg is not None and cfg.irregularities is not None:
        irregularities.append(("the model file", _irregularity_summary(cfg, _deviation(cfg))))
    droppers, roof_rows = [], []
    for index in sorted(passes):
        features = read_features(directory, index)
        label = _pass_label(passes[index])
        if features.get("droppers"):
            droppers.append((label, features["droppers"]))
        roof_rows += [(label, {**row, "source": "prescribed"}) for row in features.get("roof", ())]
    return ReportInput(
        title=f"Study: {directory}", kind="study", origin=" ".join(study.get("command") or ["catenary run"]),
        config_note=_config_note(study["config_file"], study["config_text"]), rows=rows, axes=axes, cfg=cfg,
        traces=traces, window_m=tuple(cfg.analysis.window_m) if cfg else None,
        support_x_m=tuple(cfg.line.support_positions_m) if cfg else (), irregularities=irregularities,
        roof=roof_rows, droppers=droppers)


def _variant_config(study: dict, values: dict):
    """The model of a study's pass: its file's text with the pass's --set values (None if it does not parse)."""
    from .core.config import ConfigError, load_yaml, parse_model_config
    from .core.variants import set_key
    try:
        data = load_yaml(study["config_text"])
        for key, value in values.items():
            set_key(data, key, value)
        return parse_model_config(data, study["config_file"], study["config_text"])
    except (ConfigError, ValueError):
        return None


def _deviation(cfg):
    if cfg is None or cfg.irregularities is None:
        return None
    from .core.line_features import contact_wire_deviation
    return contact_wire_deviation(cfg)


def _irregularity_summary(cfg, deviation) -> dict:
    from .core.line_features import irregularity_summary
    return irregularity_summary(cfg, cfg.analysis.window_m, deviation)


def _batch_input(path: Path) -> ReportInput:
    rows, droppers = [], []
    for number, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except ValueError:
            raise HtmlReportError(f"{path}:{number}: not a line of `catenary run --json` (nor a study directory "
                                  "or an .mcap recording)") from None
        if not isinstance(row, dict) or "speed_kmh" not in row:
            raise HtmlReportError(f"{path}:{number}: a JSON line without speed_kmh is not a row of "
                                  "`catenary run --json`")
        row.setdefault("set", {})
        if "dropper" in row:  # a pass's dropper statistics (analysis.dropper_statistics), under its rows
            label = _pass_label(row)
            if not droppers or droppers[-1][0] != label:
                droppers.append((label, []))
            droppers[-1][1].append({k: v for k, v in row.items() if k not in ("speed_kmh", "set")})
            continue
        rows.append(row)
    if not rows:
        raise HtmlReportError(f"{path}: no rows")
    axes: dict = {}
    for row in rows:
        for key, value in row["set"].items():
            if value not in axes.setdefault(key, []):
                axes[key].append(value)
    return ReportInput(title=f"Batch run {path.name}", kind="batch run output",
                       origin=f"the output of catenary run --json in {path}",
                       config_note="not in a batch run's output (a study directory, catenary run --out, keeps it)",
                       rows=rows, axes=list(axes.items()), droppers=droppers)


def _recording_input(path: Path) -> ReportInput:
    from .recording.loader import RecordingFileError, load_recording
    from .recording.report import (
        ReportError,
        _filtered,
        _irregularities,
        _recorded_model,
        _speed,
        analysis_settings,
        compute,
        dropper_summaries,
        pantograph_passes,
        roof_series,
    )
    try:
        rec = load_recording(str(path))
        passes = pantograph_passes(rec)
        settings = analysis_settings(rec)
        results = compute(rec, settings, passes)
    except (RecordingFileError, ReportError) as exc:
        raise HtmlReportError(str(exc)) from None
    cfg = _recorded_model(rec)
    speed = _speed(rec)
    several = len({r["pass"] for r in results}) > 1
    irregular, deviation = _irregularities(cfg, settings)
    rows, traces, roof_rows = [], [], []
    for data, entry in zip(passes, results):
        row = {"speed_kmh": speed, "pantograph": data.pantograph + (f" pass {data.pass_index}" if several else ""),
               "set": {}, **{k: v for k, v in entry.items() if k not in ("pantograph", "pass")}}
        rows.append(row)
        filtered = _filtered(data, settings.cutoff_hz)
        series = roof_series(rec, data, cfg, speed)
        roof_rows += [(row["pantograph"], {"pantograph": data.pantograph, **r.summary(settings.window_m)})
                      for r in series]
        traces.append(Trace(row["pantograph"], {data.pantograph: {
            "x": data.position_m, "force": data.force_n if filtered is None else filtered, "uplift": data.uplift_m}},
            deviation, [(r.label, r.position_m, r.z_m) for r in series]))
    droppers = [(f"{block['topic']}" + (f", pass {block['pass']}" if several else ""), block["rows"])
                for block in dropper_summaries(rec, settings, passes, cfg)]
    config_text = cfg.source_text if cfg is not None else ""
    return ReportInput(
        title=f"Recording {path.name}", kind="recording", origin=f"the recording {path}",
        config_note=_config_note(f"{cfg.name}.yaml attached to the recording", config_text) if cfg is not None
        else "no model config attached to the recording", rows=rows, axes=[], cfg=cfg, traces=traces,
        window_m=tuple(settings.window_m), support_x_m=tuple(cfg.line.support_positions_m) if cfg else (),
        irregularities=[("the recorded model", irregular)] if irregular is not None else [], roof=roof_rows,
        droppers=droppers)


def _pass_label(row: dict) -> str:
    label = " ".join(f"{k}={v}" for k, v in row.get("set", {}).items())
    speed = row.get("speed_kmh")
    return (f"{speed:g} km/h" if speed is not None else "?") + (f", {label}" if label else "")


# --------------------------------------------------------------------------- figures
def _png(fig) -> str:
    import matplotlib.pyplot as plt
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=80)
    plt.close(fig)
    return base64.b64encode(buffer.getvalue()).decode("ascii")


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def trace_figure(report: ReportInput, trace: Trace) -> str:
    """Force over uplift against position; the contact wire's deviation under the force and z_b under the uplift
    when the pass has them."""
    from .plots import draw_deviation, draw_roof_motion
    plt = _pyplot()
    panels = (["force"] + (["deviation"] if trace.deviation is not None else []) + ["uplift"]
              + (["roof"] if trace.roof else []))
    fig, axes = plt.subplots(len(panels), 1, figsize=(10, 5.2 + 2.0 * (len(panels) - 2)), sharex=True)
    ax_of = dict(zip(panels, axes))
    ax_f, ax_u = ax_of["force"], ax_of["uplift"]
    for ax in axes:
        if report.window_m:
            ax.axvspan(*report.window_m, color="0.92", zorder=0, label="analysed spans")
        for x in report.support_x_m:
            ax.axvline(x, color="0.75", lw=0.6, ls=":", zorder=1)
        ax.grid(True, alpha=0.3)
    for name, data in trace.pantographs.items():
        ax_f.plot(data["x"], data["force"], lw=0.9, label=name)
        ax_u.plot(data["x"], 1000.0 * np.asarray(data["uplift"]), lw=0.9, label=name)
    ax_f.set_ylabel("contact force [N]\n(low-pass filtered)")
    ax_u.set_ylabel("uplift at contact [mm]")
    if trace.deviation is not None:
        xs = [np.asarray(d["x"]) for d in trace.pantographs.values() if len(d["x"])]
        draw_deviation(ax_of["deviation"], trace.deviation,
                       (min(float(x.min()) for x in xs), max(float(x.max()) for x in xs)) if xs else None)
        ax_of["deviation"].legend(loc="upper right", fontsize=8)
    if trace.roof:
        draw_roof_motion(ax_of["roof"], trace.roof)
        ax_of["roof"].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("position along the line [m]")
    ax_f.legend(loc="upper right", fontsize=8)
    ax_f.set_title(f"contact force and uplift, {trace.label}")
    fig.tight_layout()
    return _png(fig)


def dropper_figure(label: str, rows: list) -> str:
    """Per dropper of one pass: its force range, the static force, the slack count (plots.draw_dropper_forces)."""
    from .plots import draw_dropper_forces
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(10, 3.6))
    draw_dropper_forces(ax, rows)
    ax.set_title(f"dropper forces, {label} (droppers in the analysed spans)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return _png(fig)


def _row_label(row: dict, several_pantographs: bool) -> str:
    label = " ".join(f"{k}={v}" for k, v in row.get("set", {}).items())
    return " ".join(p for p in (label, several_pantographs and str(row.get("pantograph", ""))) if p) or "model"


def speed_figure(report: ReportInput, ranges) -> str | None:
    rows = [r for r in report.rows if not r.get("error") and r.get("speed_kmh") is not None]
    if len({r["speed_kmh"] for r in rows}) < 2:
        return None
    plt = _pyplot()
    several = len({r.get("pantograph") for r in rows}) > 1
    quantities = (("fm_n", "mean contact force Fm [N]", 1.0), ("sigma_n", "sigma [N]", 1.0),
                  ("contact_loss_pct", "contact loss [%]", 1.0), ("max_support_uplift_m", "support uplift [mm]", 1e3))
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    lines: dict = {}
    for row in rows:
        lines.setdefault(_row_label(row, several), []).append(row)
    for ax, (key, ylabel, scale) in zip(axes.flat, quantities):
        for label, group in lines.items():
            group = sorted(group, key=lambda r: r["speed_kmh"])
            v = [r["speed_kmh"] for r in group]
            y = [np.nan if r.get(key) is None else scale * r[key] for r in group]
            line, = ax.plot(v, y, marker="o", ms=3, lw=1.1, label=label)
            if key == "fm_n" and all(r.get("stat_min_n") is not None for r in group):
                ax.fill_between(v, [r["stat_min_n"] for r in group], [r["stat_max_n"] for r in group],
                                color=line.get_color(), alpha=0.1)
        quantity = next((q for q in ranges.quantities if q.key == key), None) if ranges else None
        if quantity is not None:
            for speed, (low, high) in quantity.ranges.items():
                if not min(r["speed_kmh"] for r in rows) <= speed <= max(r["speed_kmh"] for r in rows):
                    continue  # (a range at a speed the input does not have would only widen the axis)
                ax.add_patch(plt.Rectangle((speed - 4, low), 8, max(high - low, 0.02 * (abs(high) + 1)),
                                           color="tab:green", alpha=0.35, zorder=3))
            ax.plot([], [], color="tab:green", alpha=0.5, lw=6, label="EN 50318 range")
        ax.set_xlabel("speed [km/h]")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    if len(handles) > 12:  # (the table has them all)
        handles, labels = handles[:11] + handles[-1:], labels[:11] + labels[-1:]
    fig.suptitle("statistics against speed (band: Fm - 3 sigma .. Fm + 3 sigma)")
    fig.tight_layout(rect=(0, 0.04 + 0.022 * math.ceil(len(handles) / 2), 1, 1))
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=8, frameon=False)
    return _png(fig)


def axes_figure(report: ReportInput) -> str | None:
    """Contact loss and sigma over the design axes: lines for one axis, heat maps for two (the first pantograph;
    axes beyond two at their first value)."""
    axes = [(k, v) for k, v in report.axes if len(v) >= 2]
    if not axes:
        return None
    rows = [r for r in report.rows if not r.get("error")]
    first_pantograph = next((r.get("pantograph") for r in rows), None)
    rows = [r for r in rows if r.get("pantograph") == first_pantograph]
    fixed = {k: v[0] for k, v in axes[2:]}
    rows = [r for r in rows if all(r["set"].get(k) == v for k, v in fixed.items())]
    speeds = sorted({r["speed_kmh"] for r in rows})
    plt = _pyplot()
    quantities = (("contact_loss_pct", "contact loss [%]"), ("sigma_n", "sigma [N]"))
    if len(axes) == 1:
        key_x, values = axes[0]
        fig, panels = plt.subplots(1, 2, figsize=(11, 4.2))
        for ax, (key, label) in zip(panels, quantities):
            for speed in speeds:
                y = [next((r[key] for r in rows if r["speed_kmh"] == speed and r["set"].get(key_x) == value
                           and r.get(key) is not None), np.nan) for value in values]
                ax.plot(_numeric(values), y, marker="o", ms=3, label=f"{speed:g} km/h")
            ax.set_xlabel(key_x)
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
            _ticks(ax, values, "x")
        panels[0].legend(fontsize=8)
    else:
        (key_x, xs), (key_y, ys) = axes[0], axes[1]
        shown = speeds[:MAX_HEATMAP_SPEEDS]
        fig, panels = plt.subplots(len(shown), 2, figsize=(11, 3.2 * len(shown)), squeeze=False)
        # one colour scale per quantity over every speed, so that colours compare across the maps
        scale = {key: (0.0 if key == "contact_loss_pct" else
                       min((r[key] for r in rows if r.get(key) is not None), default=0.0),
                       max((r[key] for r in rows if r.get(key) is not None), default=1.0)) for key, _ in quantities}
        for row_axes, speed in zip(panels, shown):
            for ax, (key, label) in zip(row_axes, quantities):
                grid = np.full((len(ys), len(xs)), np.nan)
                for r in rows:
                    if r["speed_kmh"] == speed and r.get(key) is not None:
                        grid[ys.index(r["set"][key_y]), xs.index(r["set"][key_x])] = r[key]
                low, high = scale[key]
                high = high if high > low else low + 1.0
                image = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis", vmin=low, vmax=high)
                for (i, j), value in np.ndenumerate(grid):
                    if math.isfinite(value):
                        bright = (value - low) / (high - low) > 0.6
                        ax.text(j, i, f"{value:.3g}", ha="center", va="center", fontsize=8,
                                color="k" if bright else "w")
                fig.colorbar(image, ax=ax, label=label)
                ax.set_xticks(range(len(xs)), [str(v) for v in xs], fontsize=7)
                ax.set_yticks(range(len(ys)), [str(v) for v in ys], fontsize=7)
                ax.set_xlabel(key_x)
                ax.set_ylabel(key_y)
                ax.set_title(f"{label} at {speed:g} km/h", fontsize=9)
    note = f" ({first_pantograph})" if first_pantograph else ""
    fig.suptitle(f"contact loss and sigma over the design axes{note}"
                 + (f", {', '.join(f'{k}={v}' for k, v in fixed.items())}" if fixed else ""))
    fig.tight_layout()
    return _png(fig)


def _numeric(values):
    return values if all(isinstance(v, (int, float)) for v in values) else list(range(len(values)))


def _ticks(ax, values, which):
    if not all(isinstance(v, (int, float)) for v in values):
        getattr(ax, f"set_{which}ticks")(range(len(values)), [str(v) for v in values])


def stiffness_figure(cfg) -> str | None:
    from .core.analyses import StaticSolver, stiffness_along_span
    if cfg is None:
        return None
    first, last = cfg.analysis.window_spans
    solver = StaticSolver(cfg)
    results = [stiffness_along_span(cfg, span_index=s - 1, n_points=STIFFNESS_POINTS, solver=solver)
               for s in range(first, last + 1)]
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(10, 3.8))
    for result in results:
        ax.plot(result.x_m, result.stiffness_n_m, lw=1.2, color="tab:blue")
        summary = result.summary()
        ax.annotate(f"span {result.span_index + 1}: U = {summary['uniformity']:.3f}",
                    (float(result.x_m[len(result.x_m) // 2]), float(np.nanmax(result.stiffness_n_m[1:-1]))),
                    fontsize=8, ha="center", va="bottom")
    for x in cfg.line.support_positions_m:
        if results[0].x_m[0] - 1 <= x <= results[-1].x_m[-1] + 1:
            ax.axvline(x, color="0.6", lw=0.7, ls=":")
    finite = np.concatenate([r.stiffness_n_m[np.isfinite(r.stiffness_n_m)] for r in results])
    if len(finite):
        ax.set_ylim(0, 1.15 * float(finite.max()))
    ax.set_xlabel("position of the probe force along the line [m]")
    ax.set_ylabel("static stiffness [N/m]")
    ax.set_title(f"static stiffness of the contact wire, analysed spans {first}-{last} "
                 f"(probe {results[0].force_n:g} N; U: uniformity)")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return _png(fig)


# --------------------------------------------------------------------------- the page
STYLE = """
body { font-family: sans-serif; margin: 1.5em; color: #222; max-width: 1150px; }
h1 { font-size: 1.5em; } h2 { font-size: 1.15em; margin-top: 1.6em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; font-size: 0.8em; }
th, td { border: 1px solid #ccc; padding: 2px 6px; text-align: right; }
th { background: #eee; } td.text { text-align: left; }
td.pass { background: #c8f0c8; } td.fail { background: #f5c0c0; } tr.error td { background: #fbe3c0; }
figure { margin: 0.8em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption, .source { font-size: 0.8em; color: #555; } code { font-size: 0.95em; }
.legend span { padding: 1px 6px; margin-right: 6px; }
"""


def _range_of(ranges, key: str, speed) -> tuple | None:
    if ranges is None or speed is None:
        return None
    for quantity in ranges.quantities:
        if quantity.key == key and float(speed) in quantity.ranges:
            return quantity.ranges[float(speed)], quantity.scale
    return None


def stats_table(report: ReportInput, ranges) -> str:
    axis_keys = [k for k, _ in report.axes]
    head = ["speed [km/h]", *axis_keys, "pantograph", *[h for _, h, _ in TABLE_COLUMNS]]
    out = ["<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>"]
    counts = [0, 0]
    for row in report.rows:
        speed = row.get("speed_kmh")
        cells = [f"<td>{'-' if speed is None else format(speed, 'g')}</td>"]
        cells += [f"<td>{html.escape(str(row.get('set', {}).get(k, '')))}</td>" for k in axis_keys]
        if row.get("error"):
            cells.append(f"<td class='text' colspan='{1 + len(TABLE_COLUMNS)}'>error: "
                         f"{html.escape(row['error'])}</td>")
            out.append("<tr class='error'>" + "".join(cells) + "</tr>")
            continue
        cells.append(f"<td class='text'>{html.escape(str(row.get('pantograph', '')))}</td>")
        for key, _, scale in TABLE_COLUMNS:
            value = row.get(key)
            if value is None or (isinstance(value, float) and not math.isfinite(value)):
                cells.append("<td>-</td>")
                continue
            css, title = "", ""
            found = _range_of(ranges, key, speed)
            if found is not None:
                (low, high), range_scale = found
                passed = low <= value * range_scale <= high
                counts[0 if passed else 1] += 1
                css = " class='pass'" if passed else " class='fail'"
                title = f" title='EN 50318: {low:g} .. {high:g}'"
            cells.append(f"<td{css}{title}>{value * scale:.2f}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    legend = ""
    if ranges is not None:
        legend = (f"<p class='legend'><span class='pass' style='background:#c8f0c8'>inside</span>"
                  f"<span style='background:#f5c0c0'>outside</span> the EN 50318 ranges at 250 and 300 km/h "
                  f"({counts[0]} cells inside, {counts[1]} outside; hover a cell for its range). The ranges are "
                  f"the acceptance ranges of the standard's reference model: a design other than that model is "
                  f"compared with them for orientation only.</p>")
    return legend + "\n".join(out)


def render(report: ReportInput, ranges=None) -> str:
    """The page (a str of HTML) of ``report``."""
    source = (f"<p class='source'>{html.escape(report.kind)}: from <code>{html.escape(report.origin)}</code>; "
              f"model: <code>{html.escape(report.config_note)}</code></p>")
    caption = (f"<figcaption>from <code>{html.escape(report.origin)}</code>, model "
               f"<code>{html.escape(report.config_note)}</code></figcaption>")
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(report.title)}</title>"
             f"<style>{STYLE}</style></head><body>", f"<h1>{html.escape(report.title)}</h1>", source]
    n_failed = sum(1 for r in report.rows if r.get("error"))
    passes = len({(r.get("pass"), r.get("speed_kmh"), json.dumps(r.get("set"), sort_keys=True))
                  for r in report.rows})
    parts.append(f"<p>{len(report.rows)} rows of {passes} passes" + (f", {n_failed} failed" if n_failed else "")
                 + "; statistics over the analysed spans, contact force low-pass filtered as the model file says "
                   "(EN 50318).</p>")
    parts += ["<h2 id='statistics'>Statistics</h2>", stats_table(report, ranges)]

    def figure(anchor: str, title: str, png: str | None, missing: str):
        parts.append(f"<h2 id='{anchor}'>{html.escape(title)}</h2>")
        if png is None:
            parts.append(f"<p class='missing'>{html.escape(missing)}</p>")
        else:
            parts.append(f"<figure><img alt='{html.escape(title)}' src='data:image/png;base64,{png}'>"
                         f"{caption}</figure>")

    parts.append("<h2 id='traces'>Contact force and uplift against position</h2>")
    if not report.traces:
        parts.append("<p class='missing'>no traces in this input (a study directory and a recording have them)"
                     "</p>")
    for trace in report.traces:
        parts.append(f"<figure><img alt='contact force and uplift, {html.escape(trace.label)}' "
                     f"src='data:image/png;base64,{trace_figure(report, trace)}'>{caption}</figure>")
    parts += _feature_sections(report, caption)
    figure("speed", "Statistics against speed", speed_figure(report, ranges),
           "fewer than two speeds: nothing to draw against speed")
    figure("design", "Contact loss and sigma over the design axes", axes_figure(report),
           "no --set axis with two or more values")
    figure("stiffness", "Static stiffness along the analysed spans", stiffness_figure(report.cfg),
           "no model config in this input: no stiffness")
    parts.append("</body></html>\n")
    return "\n".join(parts)


def _number(value, scale: float = 1.0, spec: str = ".2f") -> str:
    return "-" if value is None else format(value * scale, spec)


def _table(head: list, body: list) -> str:
    out = ["<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>"]
    for cells in body:
        out.append("<tr>" + "".join(f"<td class='text'>{html.escape(c)}</td>" if k == 0 else
                                    f"<td>{html.escape(c)}</td>" for k, c in enumerate(cells)) + "</tr>")
    return "\n".join(out + ["</table>"])


def _feature_sections(report: ReportInput, caption: str) -> list:
    """The sections of the line features the input has (none without them)."""
    from .core.droppers import extremes
    from .core.line_features import describe_irregularities
    parts = []
    if report.irregularities:
        parts.append("<h2 id='irregularities'>Contact-wire irregularities</h2>")
        parts.append("<p>The contact wire's static deviation from its design height (the model with its "
                     "irregularities minus the same line without), drawn under the contact force above; RMS and "
                     "peak over the analysed spans.</p><ul>")
        parts += [f"<li>{html.escape(label)}: {html.escape(describe_irregularities(summary))}</li>"
                  for label, summary in report.irregularities]
        parts.append("</ul>")
    if report.roof:
        parts.append("<h2 id='roof'>Roof motion under the pantograph</h2>")
        parts.append("<p>z_b over the analysed spans (drawn under the uplift above): prescribed by the model's "
                     "base_motion, or recorded on pantograph/base_motion (held between messages).</p>")
        parts.append(_table(["pass", "pantograph", "source", "RMS [mm]", "peak [mm]", "samples"], [
            [label, str(row.get("pantograph", "")), f"{row['source']}: {row.get('topic') or row.get('motion')}",
             _number(row["rms_m"], 1000.0), _number(row["peak_m"], 1000.0), str(row["n_samples"])]
            for label, row in report.roof]))
    if report.droppers:
        parts.append("<h2 id='droppers'>Dropper forces</h2>")
        parts.append("<p>Per dropper in the analysed spans: the largest and the smallest force over the pass, "
                     "their range, the samples at which it was slack (0 N) and its static force.</p>")
        if len(report.droppers) > 1:
            parts.append(_table(["pass", "droppers", "max [N]", "min [N]", "largest range [N]", "slack droppers",
                                 "slack samples"],
                                [[label, str(e["droppers"]), _number(e["max_n"], spec=".1f"),
                                  _number(e["min_n"], spec=".1f"), _number(e["range_n"], spec=".1f"),
                                  str(e["slack_droppers"]), str(e["slack_steps"])]
                                 for label, e in ((label, extremes(rows)) for label, rows in report.droppers)]))
        for label, rows in report.droppers[:MAX_TRACE_PASSES]:
            parts.append(f"<h3>{html.escape(label)}</h3>")
            parts.append(f"<figure><img alt='dropper forces, {html.escape(label)}' "
                         f"src='data:image/png;base64,{dropper_figure(label, rows)}'>{caption}</figure>")
            parts.append(_table(["dropper", "x [m]", "max [N]", "min [N]", "range [N]", "static [N]",
                                 "slack [samples]", "samples"],
                                [["-" if r["dropper"] is None else str(r["dropper"]), f"{r['x_m']:.2f}",
                                  f"{r['max_n']:.1f}", f"{r['min_n']:.1f}", f"{r['range_n']:.1f}",
                                  _number(r.get("static_n"), spec=".1f"), str(r["slack_steps"]), str(r["steps"])]
                                 for r in rows]))
        if len(report.droppers) > MAX_TRACE_PASSES:
            parts.append(f"<p class='note'>per dropper for the first {MAX_TRACE_PASSES} passes; the table above "
                         "has every pass</p>")
    return parts


def write_report(path: str | Path, html_path: str | Path, ranges_path: str | Path | None = None) -> Path:
    """Read ``path`` (a study directory, a batch run's output or a recording) and write the page to ``html_path``."""
    from .core.validation import load_ranges
    report = read_input(path)
    if ranges_path is None:
        from .cli_common import DEFAULT_RANGES, CliError, package_config
        try:
            ranges_path = package_config(DEFAULT_RANGES)
        except CliError:  # not installed, no source tree: a table without colours
            ranges_path = None
    ranges = load_ranges(ranges_path) if ranges_path is not None else None
    html_path = Path(html_path)
    text = render(report, ranges)
    try:
        html_path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise HtmlReportError(f"--html {html_path}: cannot write it: {exc.strerror or exc}") from None
    return html_path


def cmd_html_report(args) -> int:
    """``catenary report PATH --html FILE``: 0, or 1 with one line when the input is unusable."""
    import sys
    try:
        written = write_report(args.file, args.html)
    except HtmlReportError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {written}")
    return 0
