"""`catenary`: the ROS-free command line of catenary_ros.

    catenary run --config FILE --speed KMH [KMH ...] [--set KEY=V1,V2 ...] [--json] [--plot DIR] [--jobs N]
                 [--scheduler tcp://HOST:PORT | local:N] [--out DIR]          (a study: docs/studies.md)
    catenary validate [--config FILE] [--speed KMH ...] [--ranges FILE] [--json] [--jobs N]
    catenary stiffness [--config FILE] [--span N] [--json]
    catenary wave-speed [--config FILE] [--freq HZ ...] [--json]
    catenary tables --out|--check docs/validation.md [--readme README.md]
    catenary info|recover|report FILE.mcap           (recording commands)
    catenary report PATH --html FILE                 (PATH: a study directory, run --json output or an MCAP)

Exit status: 0 ok, 1 validation failed (validate), a study's pass failed or unusable recording,
2 bad arguments or configuration (one line on stderr, no traceback), 130 Ctrl-C.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import re
import sys
from pathlib import Path

from .cli_common import DEFAULT_MODEL, DEFAULT_RANGES, DEFAULT_VALIDATION_MODEL, PACKAGE, CliError, package_config  # noqa: F401


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (no usage dump), exit status 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


_WARNED: set[str] = set()


def _warn(text: str) -> None:
    """A warning on stderr, once (the variants of a --set sweep share most of theirs)."""
    if text not in _WARNED:
        _WARNED.add(text)
        print(f"warning: {text}", file=sys.stderr)


def _load_model(path: str | None, default: str):
    from .core.config import load_model_config
    return load_model_config(path if path else package_config(default))


def _check_speeds(cfg, speeds, refuse: bool = True) -> None:
    """Refuse impossible speeds (exit 2; not with ``refuse=False``: a study's rows say it); warn about the
    config's own warnings and each speed's (above 70 % of the wave speed, a modal cutoff too low for it), once
    each."""
    file = cfg.source_path or cfg.name
    config_speed = cfg.simulation.speed_kmh
    config_speed_warnings = cfg.speed_problems(config_speed)[1]
    for w in cfg.warnings:
        if w in config_speed_warnings and (speeds is not None and config_speed not in speeds):
            continue  # about a speed that is not run
        _warn(f"{file}: {w}")
    for v in speeds or ():
        error, warnings = cfg.speed_problems(v)
        if error and refuse:
            raise CliError(f"--speed: {error} ({file})")
        for warning in warnings:
            if not (v == config_speed and warning in config_speed_warnings):
                _warn(f"{file}: --speed {v:g}: {warning}")


class _ModelErrors:
    """Model construction errors (e.g. a line that cannot hold its design
    profile) are configuration errors: one line naming the file."""

    def __init__(self, cfg):
        self.file = cfg.source_path or cfg.name

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        if kind is not None and issubclass(kind, (ValueError, ArithmeticError)) and not isinstance(exc, CliError):
            from .core.config import ConfigError
            if isinstance(exc, ConfigError):
                return False
            raise CliError(f"{self.file}: {exc}") from exc
        return False


def _json_safe(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _fmt(value, spec: str) -> str:
    return "-" if value is None or (isinstance(value, float) and not math.isfinite(value)) else format(value, spec)


# --------------------------------------------------------------------------
# run
# --------------------------------------------------------------------------
RUN_COLUMNS = (  # header, key, scale to the shown unit (None: text), format
    ("speed", "speed_kmh", 1.0, "g"), ("pantograph", "pantograph", None, ""),
    ("Fm[N]", "fm_n", 1.0, ".2f"), ("sigma[N]", "sigma_n", 1.0, ".2f"),
    ("Fm+3s[N]", "stat_max_n", 1.0, ".1f"), ("Fm-3s[N]", "stat_min_n", 1.0, ".1f"),
    ("max[N]", "max_n", 1.0, ".1f"), ("min[N]", "min_n", 1.0, ".1f"),
    ("sup.upl[mm]", "max_support_uplift_m", 1000.0, ".1f"), ("loss[%]", "contact_loss_pct", 1.0, ".2f"),
    ("upl.mean[mm]", "uplift_mean_m", 1000.0, ".1f"), ("upl.sd[mm]", "uplift_sigma_m", 1000.0, ".1f"),
    ("steps", "steps", None, "d"), ("wall[s]", "wall_s", 1.0, ".1f"),
)
PANTOGRAPH_WIDTH = 11
# Every column after the speed (at most 1000 km/h: 5 characters) is at least this wide (a force of -9999.99 N,
# 10 million steps), so a value never pushes the cells after it out from under their headers.
RUN_MIN_WIDTH = 8


def _run_width(head: str, key: str) -> int:
    if key == "pantograph":
        return PANTOGRAPH_WIDTH
    return len(head) if key == "speed_kmh" else max(len(head), RUN_MIN_WIDTH)


def _run_header() -> str:
    return "  ".join(format(head, f"<{PANTOGRAPH_WIDTH}") if key == "pantograph" else
                     format(head, f">{_run_width(head, key)}") for head, key, _, _ in RUN_COLUMNS)


def _run_line(row: dict) -> str:
    if row.get("error"):      # a failed pass: its speed, pantograph and what went wrong instead of statistics
        return "  ".join((format(_fmt(row["speed_kmh"], "g"), f">{len('speed')}"),
                          format(str(row["pantograph"]), f"<{PANTOGRAPH_WIDTH}"), f"error: {row['error']}"))
    cells = []
    for head, key, scale, spec in RUN_COLUMNS:
        value = row[key]
        if key == "pantograph":
            cells.append(format(str(value), f"<{PANTOGRAPH_WIDTH}"))
            continue
        if scale is not None and value is not None:
            value = float(value) * scale
        cells.append(format(_fmt(value, spec), f">{_run_width(head, key)}"))
    return "  ".join(cells)


def _passes(cfg, passes, jobs: int, **options):
    """The passes of a sweep, (config, speed) pairs, in order (core/sweep.py: on ``jobs`` processes); a model
    error of any of them is a configuration error of ``cfg``'s file (exit 2)."""
    from .core.sweep import run_passes_iter  # scipy: imported once the arguments are known to be good
    runs = run_passes_iter(passes, jobs=jobs, **options)
    while True:
        with _ModelErrors(cfg):
            result = next(runs, None)
        if result is None:
            return
        yield result


def _load_variants(path: str | None, default: str, assignments: list[str], keep_errors: bool = False):
    """The model file's variants of ``--set`` (just the file without any); a malformed ``--set`` is an
    argument error, a value the model refuses a configuration error naming the file and the key (with
    ``keep_errors``: a variant with its error, for a study's rows)."""
    from .core.config import ConfigError
    from .core.variants import model_variants
    try:
        return model_variants(path if path else package_config(default), assignments, keep_errors=keep_errors)
    except ConfigError:
        raise
    except ValueError as exc:
        raise CliError(f"--set: {exc}") from None


def _plot_subdirectory(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9._=+-]+", "_", label.replace(" ", ",")) or "model"


def cmd_run(args) -> int:
    from .core.config import override_step_and_mesh
    # the flags are checked as the model file's keys are (core/config.py), per variant (a --set may change the span)
    flags = {"time_step_s": "--time-step", "element_length_m": "--element-length"}
    if args.scheduler is not None or args.out:
        # a study: its passes' errors are rows, a store, Dask; the flags are checked against the base model first
        override_step_and_mesh(_load_model(args.config, DEFAULT_MODEL), args.time_step, args.element_length,
                               names=flags)
        return _run_study(args)
    variants = _load_variants(args.config, DEFAULT_MODEL, args.set)
    variants = [dataclasses.replace(v, cfg=override_step_and_mesh(v.cfg, args.time_step, args.element_length,
                                                                  names=flags))
                for v in variants]
    cfg = variants[0].cfg
    for variant in variants:
        _check_speeds(variant.cfg, args.speed)
    passes = [(variant, v) for variant in variants for v in (args.speed or [variant.cfg.simulation.speed_kmh])]
    plot_dir = _plot_directory(args.plot)
    if not args.json:
        print(f"# {cfg.name} ({cfg.source_path}): statistics over {cfg.analysis.window_m[0]:g}-"
              f"{cfg.analysis.window_m[1]:g} m, contact force low-pass {cfg.analysis.filter_cutoff_hz:g} Hz")
        if not variants[0].values:
            _print_irregularities(cfg)
        print(_run_header(), flush=True)
    shown, all_rows, row_variants, any_failed = None, [], [], False
    runs = _passes(cfg, [(variant.cfg, v) for variant, v in passes], args.jobs)
    progress = _progress(len(passes), args)
    for (variant, _), result in zip(passes, runs):
        progress.clear()
        if variant is not shown and variant.values and not args.json:
            print(f"# set {variant.label}", flush=True)
            _print_irregularities(variant.cfg)
        shown = variant
        failed = any(row.get("error") for row in result.rows)
        any_failed |= failed
        if not failed:
            all_rows += result.rows
            row_variants += [variant.label] * len(result.rows)
        for row in result.rows:
            if args.json:
                if variant.values:
                    row = {**row, "set": variant.values}
                print(json.dumps({k: _json_safe(val) for k, val in row.items()}), flush=True)
            else:
                print(_run_line(row), flush=True)
        _print_line_features(result.speed_kmh, result.droppers, result.roof, variant.values, args.json)
        if plot_dir is not None and not failed:
            _plot_pass(result, variant, plot_dir)
        progress.redraw()
        progress.advance()
    progress.finish()
    if plot_dir is not None and len({v for _, v in passes}) >= 2:
        _plot_summary(all_rows, plot_dir, row_variants, cfg.name)
    return 1 if any_failed else 0


def _progress(total: int, args, already_done: int = 0):
    """A run's or a study's progress bar on stderr (none under --json); it shows once the run has taken
    CATENARY_PROGRESS_DELAY_S (3 s; the tests set 0)."""
    from .studies.progress import Progress
    return Progress(total, already_done=already_done, enabled=not args.json,
                    delay_s=float(os.environ.get("CATENARY_PROGRESS_DELAY_S", 3.0)))


_DEVIATIONS: dict = {}


def _deviation(cfg):
    """line_features.contact_wire_deviation of a variant's model, computed once (None for a regular line)."""
    if cfg.irregularities is None:
        return None
    if id(cfg) not in _DEVIATIONS:
        from .core.line_features import contact_wire_deviation
        with _ModelErrors(cfg):
            _DEVIATIONS[id(cfg)] = (cfg, contact_wire_deviation(cfg))  # (cfg kept: its id stays its own)
    return _DEVIATIONS[id(cfg)][1]


def _print_irregularities(cfg) -> None:
    """A comment line under the header for a model with irregularities: its parts, the contact wire's RMS and
    peak deviation over the analysed spans."""
    if cfg is None or cfg.irregularities is None:
        return
    from .core.line_features import describe_irregularities, irregularity_summary
    summary = irregularity_summary(cfg, cfg.analysis.window_m, _deviation(cfg))
    print(f"# irregularities: {describe_irregularities(summary)}", flush=True)


def _print_line_features(speed_kmh: float, droppers, roof, values: dict, as_json: bool) -> None:
    """A pass's per-dropper force statistics (the model's analysis.dropper_statistics): JSON lines with a
    "dropper" key, or a commented table under the pass's rows; and (in the table) the roof motion's RMS and
    peak under each pantograph with a base_motion."""
    if as_json:
        for row in droppers:
            print(json.dumps({"speed_kmh": speed_kmh, **row, **({"set": values} if values else {})}), flush=True)
        return
    for row in roof:
        if row["rms_m"] is None:
            continue
        print(f"# roof motion under {row['pantograph']} at {speed_kmh:g} km/h ({row['motion']}): z_b "
              f"{1000 * row['rms_m']:.2f} mm RMS, peak {1000 * row['peak_m']:.2f} mm over the analysed spans",
              flush=True)
    if not droppers:
        return
    static = all("static_n" in row for row in droppers)
    print(f"# dropper forces at {speed_kmh:g} km/h over the pass ({droppers[0]['steps']} steps), "
          f"droppers in the analysed spans:", flush=True)
    print("#  dropper     x[m]    max[N]    min[N]  range[N]  slack[steps]" + ("  static[N]" if static else ""),
          flush=True)
    for row in droppers:
        print(f"#  {row['dropper']:7d}  {row['x_m']:7.2f}  {row['max_n']:8.1f}  {row['min_n']:8.1f}  "
              f"{row['range_n']:8.1f}  {row['slack_steps']:12d}" + (f"  {row['static_n']:9.1f}" if static else ""),
              flush=True)


def _run_study(args) -> int:
    """`run` as a study: with --scheduler (a Dask cluster) or --out DIR (a result store); the table and JSON lines
    of a plain run, plus a line per failed pass; exit status 1 when a pass failed or the cluster lost passes."""
    from .core.config import ConfigError
    from .core.variants import parse_assignment
    from .studies import plan, run_study
    from .studies.dask_engine import SchedulerError, parse_scheduler
    from .studies.store import StoreError, StudyStore, definition
    if args.scheduler is not None:
        try:
            parse_scheduler(args.scheduler)
        except ValueError as exc:
            raise CliError(f"--scheduler: {exc}") from None
        try:
            import distributed  # noqa: F401  (before any pass, not after the first)
        except ImportError:
            raise CliError("--scheduler needs Dask, which this Python does not have "
                               "(pip install 'dask[distributed]'; see docs/studies.md)") from None
    model_path = Path(args.config) if args.config else package_config(DEFAULT_MODEL)
    variants = _load_variants(args.config, DEFAULT_MODEL, args.set, keep_errors=True)
    good = [v for v in variants if v.cfg is not None]
    if not good:  # the file itself, not one combination
        raise ConfigError(f"{variants[0].error} (with {variants[0].label})")
    for variant in good:
        _check_speeds(variant.cfg, args.speed, refuse=False)
    passes = plan(variants, args.speed)
    plot_dir = _plot_directory(args.plot)
    store = None
    if args.out:
        study = definition(model_path, model_path.read_text(encoding="utf-8"),
                           [parse_assignment(a) for a in args.set], args.speed, args.time_step,
                           args.element_length, ["catenary", *getattr(args, "argv", sys.argv[1:])])
        try:
            store = StudyStore.open(args.out, study,
                                    lambda i: len(passes[i].cfg.pantographs) if passes[i].cfg is not None else 1)
        except StoreError as exc:
            raise CliError(str(exc)) from None
        if store.done:
            missing = len(passes) - len(store.done)
            print(f"{args.out}: {len(store.done)} of {len(passes)} passes are stored, "
                  + (f"running the {missing} missing" if missing else "none to run"), file=sys.stderr)
    cfg = good[0].cfg
    if not args.json:
        print(f"# {cfg.name} ({cfg.source_path}): statistics over {cfg.analysis.window_m[0]:g}-"
              f"{cfg.analysis.window_m[1]:g} m, contact force low-pass {cfg.analysis.filter_cutoff_hz:g} Hz")
        if not variants[0].values:
            _print_irregularities(cfg)
        print(_run_header(), flush=True)
    progress = _progress(len(passes), args, already_done=len(store.done) if store else 0)
    shown, failed, all_rows, row_variants = None, 0, [], []
    outcomes = run_study(passes, jobs=args.jobs, scheduler=args.scheduler, time_step_s=args.time_step,
                         element_length_m=args.element_length, store=store, progress=progress,
                         keep_runs=plot_dir is not None)
    try:
        for outcome in outcomes:
            p = outcome.study_pass
            progress.clear()
            if p.variant is not shown and p.variant.values and not args.json:
                print(f"# set {p.variant.label}", flush=True)
                _print_irregularities(p.cfg)
            shown = p.variant
            if outcome.error is not None:
                failed += 1
                if args.json:
                    row = {"speed_kmh": p.speed_kmh, **({"set": p.variant.values} if p.variant.values else {}),
                           "error": outcome.error}
                    print(json.dumps(row), flush=True)
                else:
                    speed = "-" if p.speed_kmh is None else format(p.speed_kmh, "g")
                    print(f"{speed:>5}  error: {outcome.error}", flush=True)
            for row in outcome.rows:
                if args.json:
                    if p.variant.values:
                        row = {**row, "set": p.variant.values}
                    print(json.dumps({k: _json_safe(v) for k, v in row.items()}), flush=True)
                else:
                    print(_run_line(row), flush=True)
            _print_line_features(p.speed_kmh, outcome.droppers, outcome.roof, p.variant.values, args.json)
            all_rows += outcome.rows
            row_variants += [p.variant.label] * len(outcome.rows)
            if plot_dir is not None and outcome.run is not None:
                _plot_pass(outcome.run, p.variant, plot_dir)
            progress.redraw()
    except StoreError as exc:
        raise CliError(str(exc)) from None
    except SchedulerError as exc:
        progress.clear()
        print(f"error: {exc}", file=sys.stderr)
        return exc.status
    finally:
        progress.finish()
    if plot_dir is not None and len({p.speed_kmh for p in passes}) >= 2 and all_rows:
        _plot_summary(all_rows, plot_dir, row_variants, cfg.name)
    if failed:
        print(f"{failed} of {len(passes)} passes failed (their lines say why)", file=sys.stderr)
        return 1
    return 0


def _plot_directory(plot: str | None) -> Path | None:
    """--plot's directory, made (None without --plot); matplotlib checked before the passes, not after them."""
    plot_dir = Path(plot) if plot else None
    if plot_dir is not None:
        try:
            plot_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CliError(f"--plot: cannot create {plot_dir}: {exc.strerror or exc}") from None
        import importlib.util
        if importlib.util.find_spec("matplotlib") is None:
            raise CliError("--plot needs matplotlib, which this Python does not have (pip install matplotlib)")
    return plot_dir


def _plot_pass(result, variant, plot_dir: Path) -> None:
    from .plots import plot_speed_run
    directory = plot_dir / _plot_subdirectory(variant.label) if variant.values else plot_dir
    directory.mkdir(exist_ok=True)
    roof = None
    if result.roof:
        from .core.line_features import prescribed_roof_motion
        roof = [(f"{name}: {row['motion']}", x, z) for (name, (x, z)), row in
                zip(prescribed_roof_motion(variant.cfg, result.histories, result.speed_kmh).items(), result.roof)]
    for path in plot_speed_run(result, directory, cutoff_hz=variant.cfg.analysis.filter_cutoff_hz,
                               name=f"{variant.cfg.name} {variant.label}".strip(),
                               deviation=_deviation(variant.cfg), roof=roof):
        print(f"wrote {path}", file=sys.stderr)


def _plot_summary(all_rows, plot_dir: Path, row_variants, name: str) -> None:
    from .plots import plot_speed_summary
    for path in plot_speed_summary(all_rows, plot_dir, row_variants, name=name):
        print(f"wrote {path}", file=sys.stderr)


# --------------------------------------------------------------------------
# validate
# --------------------------------------------------------------------------
def cmd_validate(args) -> int:
    from .core.validation import all_pass, compare, load_ranges
    cfg = _load_model(args.config, DEFAULT_VALIDATION_MODEL)
    ranges = load_ranges(args.ranges if args.ranges else package_config(DEFAULT_RANGES))
    speeds = [float(v) for v in args.speed] if args.speed else list(ranges.speeds_kmh)
    for v in speeds:
        for q in ranges.quantities:
            if v not in q.ranges:
                raise CliError(f"--speed: the reference table {ranges.path} has no ranges at {v:g} km/h "
                               f"(it has {', '.join(f'{s:g}' for s in sorted(q.ranges))})")
    _check_speeds(cfg, speeds)
    runs = list(_passes(cfg, [(cfg, v) for v in speeds], args.jobs))
    rows = []
    for k, name in enumerate(p.name for p in cfg.pantographs):
        rows += compare({run.speed_kmh: run.rows[k] for run in runs}, ranges, pantograph=name)
    if args.json:
        for r in rows:
            print(json.dumps(r.to_dict()))
    else:
        print(f"EN 50318 validation of {cfg.name} ({cfg.source_path})")
        print(f"reference: {ranges.path}")
        print(f"source: {ranges.source}")
        if ranges.method:
            print(f"method: {ranges.method}")
        print(f"{'speed':>5}  {'pantograph':<11} {'quantity':<36} {'unit':<4} {'model':>8}  {'range':>15}  result")
        for r in rows:
            rng = f"{r.low:g} - {r.high:g}"
            print(f"{r.speed_kmh:>5g}  {r.pantograph:<11} {r.quantity:<36} {r.unit:<4} {_fmt(r.value, '8.2f'):>8}  "
                  f"{rng:>15}  {'pass' if r.passed else 'FAIL'}")
        n_pass = sum(r.passed for r in rows)
        print(f"{n_pass} of {len(rows)} rows pass: {'VALID' if all_pass(rows) else 'NOT VALID'}")
    return 0 if all_pass(rows) else 1


# --------------------------------------------------------------------------
# stiffness
# --------------------------------------------------------------------------
def cmd_stiffness(args) -> int:
    cfg = _load_model(args.config, DEFAULT_MODEL)
    _check_speeds(cfg, ())
    n_spans = cfg.line.n_spans
    span = args.span if args.span is not None else (n_spans - 1) // 2 + 1
    if not 1 <= span <= n_spans:
        raise CliError(f"--span: {span} is not a span of {cfg.source_path} (1..{n_spans})")
    if args.points is not None and args.points < 2:
        raise CliError(f"--points: must be >= 2, got {args.points}")
    if args.force is not None and not (math.isfinite(args.force) and args.force > 0):
        raise CliError(f"--force: must be a number > 0 N, got {args.force:g}")
    from .core.analyses import stiffness_along_span
    with _ModelErrors(cfg):
        result = stiffness_along_span(cfg, span_index=span - 1, n_points=args.points, force_n=args.force)
    summary = result.summary()
    if args.json:
        print(json.dumps({"config": str(cfg.source_path), "name": cfg.name, "span": span, **summary,
                          "x_m": result.x_m.tolist(), "position_in_span_m": result.position_in_span_m.tolist(),
                          "stiffness_n_m": [_json_safe(float(v)) for v in result.stiffness_n_m],
                          "elasticity_mm_n": result.elasticity_mm_n.tolist(),
                          "slack_droppers": result.slack_droppers.tolist()}))
        return 0
    print(f"# {cfg.name} ({cfg.source_path}): static stiffness of the contact wire, span {span} of {n_spans} "
          f"({summary['x0_m']:g}-{summary['x1_m']:g} m), probe force {summary['force_n']:g} N")
    print(f"stiffness min {summary['stiffness_min_n_m']:.0f} N/m at {summary['stiffness_min_at_m']:.2f} m, "
          f"max {summary['stiffness_max_n_m']:.0f} N/m at {summary['stiffness_max_at_m']:.2f} m (in the span)")
    print(f"elasticity min {summary['elasticity_min_mm_n']:.4f} mm/N, max {summary['elasticity_max_mm_n']:.4f} mm/N, "
          f"mean {summary['elasticity_mean_mm_n']:.4f} mm/N")
    print(f"uniformity U = (emax - emin) / (emax + emin) = {summary['uniformity']:.3f}")
    print(f"{'x[m]':>8}  {'in span[m]':>10}  {'stiffness[N/m]':>14}  {'elasticity[mm/N]':>16}  {'slack':>5}")
    for x, xs, k, e, s in zip(result.x_m, result.position_in_span_m, result.stiffness_n_m,
                              result.elasticity_mm_n, result.slack_droppers):
        print(f"{x:>8.2f}  {xs:>10.2f}  {_fmt(float(k), '.0f'):>14}  {e:>16.4f}  {s:>5d}")
    return 0


# --------------------------------------------------------------------------
# wave speed
# --------------------------------------------------------------------------
def cmd_wave_speed(args) -> int:
    from .core.analyses import wave_speed_relation
    from .core.config import KMH, WAVE_SPEED_WARNING_RATIO
    cfg = _load_model(args.config, DEFAULT_MODEL)
    _check_speeds(cfg, ())
    wire = cfg.contact_wire
    tension = wire.tension_n if args.tension is None else args.tension
    ei = wire.bending_stiffness_n_m2 if args.ei is None else args.ei
    mass = wire.mass_per_length_kg_m if args.mass is None else args.mass
    for name, value, low in (("--tension", tension, 0.0), ("--mass", mass, 0.0)):
        if not (math.isfinite(value) and value > low):
            raise CliError(f"{name}: must be > 0, got {value:g}")
    if not (math.isfinite(ei) and ei >= 0):
        raise CliError(f"--ei: must be >= 0, got {ei:g}")
    if any(not (math.isfinite(f) and f >= 0) for f in args.freq):
        raise CliError("--freq: frequencies must be >= 0 Hz")
    table = wave_speed_relation(tension, ei, mass, args.freq)
    if args.json:
        for row in table.rows():
            print(json.dumps(row))
        return 0
    c = float(table.string_speed_mps[0]) if len(table.frequency_hz) else math.sqrt(tension / mass)
    print(f"# contact wire T = {tension:g} N, EI = {ei:g} N m^2, m = {mass:g} kg/m (seed eqs. 1-2)")
    print(f"# string wave speed sqrt(T/m) = {c:.1f} m/s = {c / KMH:.1f} km/h; "
          f"{100 * WAVE_SPEED_WARNING_RATIO:.0f} % of it = {WAVE_SPEED_WARNING_RATIO * c / KMH:.1f} km/h (EN 50119)")
    print(f"{'f[Hz]':>8}  {'string[m/s]':>11}  {'beam[m/s]':>10}  {'beam/string':>11}  {'k string[1/m]':>13}  "
          f"{'k beam[1/m]':>11}")
    for r in table.rows():
        print(f"{r['frequency_hz']:>8g}  {r['string_speed_mps']:>11.2f}  {r['beam_speed_mps']:>10.2f}  "
              f"{r['beam_to_string']:>11.4f}  {r['string_wave_number_1_m']:>13.4f}  {r['beam_wave_number_1_m']:>11.4f}")
    return 0


def _job_count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 0 (0: one per CPU), got {text!r}")
    return value


# --------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="catenary", description="catenary_ros command line: batch simulation, EN 50318 "
                     "validation and static analyses of the catenary model (no ROS graph needed), and "
                     "MCAP recording tools.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    def add_config(p, default):
        p.add_argument("--config", metavar="FILE", help=f"model YAML (default: the package's config/{default})")

    def add_jobs(p, passes: str):
        p.add_argument("-j", "--jobs", type=_job_count, default=1, metavar="N",
                       help=f"{passes} run at once, one worker process each (default 1; 0: one per CPU); "
                            "the output keeps their order")

    p = sub.add_parser("run", help="coupled pantograph-catenary runs: contact statistics per speed",
                       description="Run the coupled simulation once per speed and --set variant (one pass over "
                                   "the line until every pantograph has passed the analysed spans) and print "
                                   "the EN 50318 statistics per pantograph.")
    add_config(p, DEFAULT_MODEL)
    p.add_argument("--speed", type=float, nargs="+", metavar="KMH", help="train speed(s) in km/h "
                   "(default: the config's simulation.speed_kmh)")
    p.add_argument("--json", action="store_true", help="one JSON object per line per pantograph and speed")
    p.add_argument("--plot", metavar="DIR", help="write contact force and uplift against position as PNG files")
    p.add_argument("--time-step", type=float, metavar="S", help="override simulation.time_step_s")
    p.add_argument("--element-length", type=float, metavar="M", help="override simulation.element_length_m")
    p.add_argument("--set", action="append", default=[], metavar="KEY=V1[,V2...]",
                   help="a parameter study: run the model with KEY (as in the model file, e.g. contact_wire.tension_n "
                        "or pantograph.masses[2].stiffness_n_m) at each value; several --set: every combination")
    add_jobs(p, "passes (speeds, --set variants)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the passes on a Dask cluster: tcp://HOST:PORT of a running scheduler, or local:N for "
                        "N worker processes on this machine (needs dask[distributed]; docs/studies.md)")
    p.add_argument("--out", metavar="DIR", help="keep the study in DIR (one row per pass as it finishes); the same "
                   "command again runs only the passes DIR does not have")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("validate", help="EN 50318 reference table: the model's values beside the ranges",
                       description="Run the model at the reference speeds and compare its statistics with the "
                                   "EN 50318 acceptance ranges. Exit status 0 only if every row passes.")
    add_config(p, DEFAULT_VALIDATION_MODEL)
    p.add_argument("--speed", type=float, nargs="+", metavar="KMH",
                   help="speeds to check (default: every speed of the table, 250 and 300 km/h)")
    p.add_argument("--ranges", metavar="FILE", help=f"reference ranges YAML (default: config/{DEFAULT_RANGES})")
    p.add_argument("--json", action="store_true", help="one JSON object per row")
    add_jobs(p, "speeds")
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("stiffness", help="static stiffness (elasticity) of the contact wire along one span",
                       description="Static uplift under a point force moved along one span (tension-only "
                                   "droppers): stiffness N/m, elasticity mm/N and the uniformity coefficient.")
    add_config(p, DEFAULT_MODEL)
    p.add_argument("--span", type=int, metavar="N", help="span number, 1-based (default: the middle span)")
    p.add_argument("--points", type=int, metavar="N", help="evenly spaced probes (default: every mesh node)")
    p.add_argument("--force", type=float, metavar="N",
                   help="probe force in N (default: analysis.stiffness_probe_force_n)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_stiffness)

    p = sub.add_parser("wave-speed", help="wave speed of the contact wire, string vs tensioned beam (seed eqs. 1-2)",
                       description="Phase speed of bending waves on the contact wire against frequency, as a "
                                   "string (sqrt(T/m)) and as a tensioned beam.")
    add_config(p, DEFAULT_MODEL)
    p.add_argument("--tension", type=float, metavar="N", help="override the contact wire's tension")
    p.add_argument("--ei", type=float, metavar="NM2", help="override the bending stiffness EI")
    p.add_argument("--mass", type=float, metavar="KG_M", help="override the mass per length")
    p.add_argument("--freq", type=float, nargs="+", metavar="HZ",
                   default=[0.0, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0], help="frequencies in Hz")
    p.add_argument("--json", action="store_true", help="one JSON object per frequency")
    p.set_defaults(func=cmd_wave_speed)

    from .recording import commands as recording_commands
    recording_commands.register(sub)
    sub.choices["report"].set_defaults(func=cmd_report)
    from . import tables
    tables.register(sub)
    return parser


def cmd_report(args) -> int:
    """`report`: the recording's PNG/JSON/MD report, or with --html one page of a study, a run or a recording."""
    if getattr(args, "html", None):
        from .html_report import cmd_html_report
        return cmd_html_report(args)
    from .recording.commands import cmd_report as recording_report
    return recording_report(args)


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # (a study's store keeps its command)
    from .core import notices
    notices.show_on_stderr()   # e.g. a modal basis being computed
    from .core.config import ConfigError
    try:
        return int(args.func(args) or 0)
    except (ConfigError, CliError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `catenary run ... | head`
        return 0
    except KeyboardInterrupt:  # Ctrl-C: the sweep's workers are already ended (core/sweep.py)
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
