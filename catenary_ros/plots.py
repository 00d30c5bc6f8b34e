"""PNG plots of core results (matplotlib, Agg backend: no display).

- Like the seed's Figs. 10-17: contact force and contact-wire uplift at the
  contact point against position, one file each per speed, every pantograph
  in the same axes (plot_speed_run); with the model's line features, the
  contact wire's deviation under the force, the roof motion and the dropper
  forces of the pass.
- Like its Figs. 18-20: the statistics against speed, a line per model
  variant and pantograph (plot_speed_summary): mean contact force with
  Fm +- 3 sigma, sigma with the common 0.3 Fm target, contact loss.
- The panels of the line features (draw_deviation, draw_roof_motion,
  draw_dropper_forces), which `catenary report` and the HTML report draw too.
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .core.analyses import SpeedRun
    from .core.line_features import WireDeviation


def force_axis_limits(position_m, force_n, window_m, margin: float = 0.08) -> tuple[float, float] | None:
    """Force-axis limits that show the analysed window's trace whole: its extremes there plus a margin.
    (Scaled to the whole pass, the spike where the pantograph meets the end of the line flattens the window.)"""
    x, f = np.asarray(position_m, dtype=float), np.asarray(force_n, dtype=float)
    inside = (x >= window_m[0]) & (x <= window_m[1]) & np.isfinite(f)
    if not inside.any():
        return None
    low, high = float(f[inside].min()), float(f[inside].max())
    pad = margin * max(high - low, 1.0)
    return low - pad, high + pad


def draw_deviation(ax, deviation: "WireDeviation", x_range=None) -> None:
    """The contact wire's static deviation from its design height [mm] along the line, the held points marked;
    ``x_range``: only that part of the line (a pass's positions)."""
    x, z = deviation.x_m, deviation.deviation_m
    hx, hz = deviation.held_x_m, deviation.held_m
    if x_range is not None:
        keep, held = (x >= x_range[0]) & (x <= x_range[1]), (hx >= x_range[0]) & (hx <= x_range[1])
        x, z, hx, hz = x[keep], z[keep], hx[held], hz[held]
    ax.plot(x, 1000.0 * z, lw=0.9, color="tab:green", label="contact wire, static deviation from design")
    ax.plot(hx, 1000.0 * hz, ".", ms=3, color="darkgreen", label="held at droppers and supports")
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.set_ylabel("deviation [mm]")


def draw_roof_motion(ax, series) -> None:
    """z_b [mm] against position: ``series`` is [(label, position_m, z_m)]."""
    for label, x, z in series:
        ax.plot(x, 1000.0 * np.asarray(z), lw=0.8, label=label)
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.set_ylabel("roof z_b [mm]")


def draw_dropper_forces(ax, rows: list[dict], label: str = "") -> None:
    """Per dropper against its position: the range from the smallest to the largest force, both ends marked, the
    static force where known, and a dropper that went slack in red with its slack count."""
    x = np.array([r["x_m"] for r in rows])
    high = np.array([r["max_n"] for r in rows])
    low = np.array([r["min_n"] for r in rows])
    slack = np.array([r["slack_steps"] for r in rows])
    prefix = f"{label}: " if label else ""
    ax.vlines(x, low, high, color="tab:blue", lw=2.0, alpha=0.6)
    ax.plot(x, high, "v", color="tab:blue", ms=4, label=f"{prefix}max")
    ax.plot(x, low, "^", color="tab:blue", ms=4, label=f"{prefix}min")
    if all("static_n" in r for r in rows):
        ax.plot(x, [r["static_n"] for r in rows], "_", color="k", ms=12, mew=1.5, label="static")
    if slack.any():
        ax.plot(x[slack > 0], low[slack > 0], "^", color="tab:red", ms=5, label=f"{prefix}slack (count)")
        for xi, n in zip(x[slack > 0], slack[slack > 0]):
            ax.annotate(str(int(n)), (xi, 0.0), xytext=(0, -11), textcoords="offset points", ha="center",
                        fontsize=7, color="tab:red")
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.set_ylabel("dropper force [N]")
    ax.set_xlabel("dropper position along the line [m]")


def plot_dropper_forces(rows: list[dict], path: Path, title: str) -> Path:
    """Write draw_dropper_forces() of ``rows`` as a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(10, 4), dpi=110)
    draw_dropper_forces(ax, rows)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    return _save(fig, path, plt)


def _save(fig, path, plt) -> Path:
    """Lay the figure out, write it to `path` and free it (pyplot keeps every open figure)."""
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def _figure(height: float, panels: int = 1):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(panels, 1, figsize=(10, height), dpi=110, sharex=True, squeeze=False,
                             gridspec_kw={"height_ratios": [2.2] + [1.0] * (panels - 1)})
    return fig, list(axes[:, 0]), plt


def _mark_line(ax, run: "SpeedRun", label: bool = True) -> None:
    ax.axvspan(*run.window_m, color="0.92", zorder=0,
               label=f"analysed spans {run.window_m[0]:g}-{run.window_m[1]:g} m" if label else None)
    for x in run.window_m:
        ax.axvline(x, color="0.45", lw=0.8, ls="--", zorder=1)
    for x in run.support_x_m:
        ax.axvline(x, color="0.75", lw=0.6, ls=":", zorder=1)
    ax.grid(True, alpha=0.3)


def plot_speed_run(run: "SpeedRun", directory: Path, cutoff_hz: float = 20.0, name: str = "",
                   deviation: "WireDeviation | None" = None, roof=None) -> list[Path]:
    """Write contact_force_<v>kmh.png and uplift_<v>kmh.png; with the model's line features also the contact
    wire's deviation under the force (``deviation``: line_features.contact_wire_deviation), roof_motion_<v>kmh.png
    (``roof``: [(label, position_m, z_m)]) and dropper_forces_<v>kmh.png (the run's dropper statistics). Return
    their paths."""
    from .core.statistics import lowpass
    directory = Path(directory)
    tag = f"{run.speed_kmh:g}kmh"
    prefix = f"{name} " if name else ""
    paths = []

    fig, axes, plt = _figure(4.0 if deviation is None else 6.0, 1 if deviation is None else 2)
    ax = axes[0]
    _mark_line(ax, run)
    ax.set_title(f"{prefix}contact force, v = {run.speed_kmh:g} km/h")
    ax.set_ylabel("contact force [N]")
    limits = []
    for pantograph, h in run.histories.items():
        on = np.asarray(h["x"]) >= 0.0
        x, force = h["x"][on], h["force"][on]
        dt = float(np.median(np.diff(h["time"]))) if len(h["time"]) > 1 else 1.0
        line, = ax.plot(x, force, lw=0.4, alpha=0.35)
        ax.plot(x, lowpass(force, 1.0 / dt, cutoff_hz), lw=1.0, color=line.get_color(),
                label=f"{pantograph} ({cutoff_hz:g} Hz low-pass)")
        limits.append(force_axis_limits(x, force, run.window_m))
    limits = [pair for pair in limits if pair is not None]
    if limits:  # the analysed spans, not the spike at the end of the line, set the scale
        ax.set_ylim(min(pair[0] for pair in limits), max(pair[1] for pair in limits))
    ax.legend(loc="upper right", fontsize=8)
    if deviation is not None:
        _mark_line(axes[1], run, label=False)
        shown = [h["x"][np.asarray(h["x"]) >= 0.0] for h in run.histories.values()]
        x_range = (min(float(x.min()) for x in shown if len(x)), max(float(x.max()) for x in shown if len(x))) \
            if any(len(x) for x in shown) else None
        draw_deviation(axes[1], deviation, x_range)
        axes[1].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("position along the line [m]")
    path = directory / f"contact_force_{tag}.png"
    paths.append(_save(fig, path, plt))

    fig, (ax,), plt = _figure(4.0)
    _mark_line(ax, run)
    ax.set_title(f"{prefix}contact-wire uplift at the contact point, v = {run.speed_kmh:g} km/h")
    ax.set_ylabel("uplift [mm]")
    ax.set_xlabel("position along the line [m]")
    for pantograph, h in run.histories.items():
        on = np.asarray(h["x"]) >= 0.0
        ax.plot(h["x"][on], 1000.0 * h["uplift"][on], lw=1.0, label=pantograph)
    ax.legend(loc="upper right", fontsize=8)
    path = directory / f"uplift_{tag}.png"
    paths.append(_save(fig, path, plt))

    if roof:
        fig, (ax,), plt = _figure(3.5)
        _mark_line(ax, run)
        draw_roof_motion(ax, roof)
        ax.set_title(f"{prefix}roof motion under the pantograph (prescribed), v = {run.speed_kmh:g} km/h")
        ax.set_xlabel("position along the line [m]")
        ax.legend(loc="upper right", fontsize=8)
        path = directory / f"roof_motion_{tag}.png"
        paths.append(_save(fig, path, plt))
    if run.droppers:
        path = plot_dropper_forces(list(run.droppers), directory / f"dropper_forces_{tag}.png",
                                   f"{prefix}dropper forces over the pass, v = {run.speed_kmh:g} km/h "
                                   f"({run.droppers[0]['steps']} steps; droppers in the analysed spans)")
        paths.append(path)
    return paths


#: (file, y label, the row key) of the summary plots against speed
SUMMARY_QUANTITIES = (
    ("summary_mean_force.png", "mean contact force Fm [N]", "fm_n"),
    ("summary_sigma.png", "standard deviation sigma [N]", "sigma_n"),
    ("summary_contact_loss.png", "contact loss [%]", "contact_loss_pct"),
)


def summary_series(rows: list[dict], variant_of_row: list[str] | None = None) -> dict:
    """{row key: {line label: (speeds, values)}}, speeds ascending, one line per (variant, pantograph);
    ``variant_of_row``: each row's variant label ('' or None: the model as it is)."""
    variants = variant_of_row or [""] * len(rows)
    several_pantographs = len({row["pantograph"] for row in rows}) > 1
    series: dict = {}
    for key in [q[2] for q in SUMMARY_QUANTITIES] + ["stat_max_n", "stat_min_n"]:
        lines: dict = {}
        for row, variant in zip(rows, variants):
            label = " ".join(part for part in (variant, several_pantographs and row["pantograph"]) if part)
            if row[key] is not None:
                lines.setdefault(label, []).append((float(row["speed_kmh"]), float(row[key])))
        series[key] = {label: tuple(np.array(v) for v in zip(*sorted(points))) for label, points in lines.items()}
    return series


def plot_speed_summary(rows: list[dict], directory: Path, variant_of_row: list[str] | None = None,
                       name: str = "") -> list[Path]:
    """Write the SUMMARY_QUANTITIES plots of ``rows`` (catenary run's result rows) against speed."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    series = summary_series(rows, variant_of_row)
    paths = []
    for file, ylabel, key in SUMMARY_QUANTITIES:
        fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
        for label, (v, y) in series[key].items():
            line, = ax.plot(v, y, marker="o", lw=1.2, label=label or "model")
            if key == "fm_n":
                lo, hi = series["stat_min_n"][label][1], series["stat_max_n"][label][1]
                ax.fill_between(v, lo, hi, color=line.get_color(), alpha=0.12)
            if key == "sigma_n":
                ax.plot(v, 0.3 * series["fm_n"][label][1], ls="--", lw=0.8, color=line.get_color())
        if key == "fm_n":
            ax.fill_between([], [], [], color="0.6", alpha=0.3, label="Fm - 3 sigma .. Fm + 3 sigma")
            ax.axhline(0.0, color="0.5", lw=0.6)
        if key == "sigma_n":
            ax.plot([], [], ls="--", lw=0.8, color="0.4", label="0.3 Fm (a common target)")
        ax.set_title(f"{name + ': ' if name else ''}{ylabel.split(' [')[0]} against speed")
        ax.set_xlabel("speed [km/h]")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        path = Path(directory) / file
        paths.append(_save(fig, path, plt))
    return paths
