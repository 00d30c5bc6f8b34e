"""PNG plots of a batch run like the seed's Figs. 10-17: contact force and
contact-wire uplift at the contact point against position, one file each per
speed, every pantograph in the same axes (matplotlib, Agg backend: no display).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .core.analyses import SpeedRun
from .core.statistics import lowpass


def _axes(title: str, ylabel: str, run: SpeedRun):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(10, 4), dpi=110)
    ax.axvspan(*run.window_m, color="0.92", zorder=0, label="analysed spans")
    for x in run.support_x_m:
        ax.axvline(x, color="0.75", lw=0.6, ls=":", zorder=1)
    ax.set_title(title)
    ax.set_xlabel("position along the line [m]")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    return fig, ax, plt


def plot_speed_run(run: SpeedRun, directory: Path, cutoff_hz: float = 20.0, name: str = "") -> list[Path]:
    """Write contact_force_<v>kmh.png and uplift_<v>kmh.png; return their paths."""
    directory = Path(directory)
    tag = f"{run.speed_kmh:g}kmh"
    prefix = f"{name} " if name else ""
    paths = []

    fig, ax, plt = _axes(f"{prefix}contact force, v = {run.speed_kmh:g} km/h", "contact force [N]", run)
    for pantograph, h in run.histories.items():
        on = np.asarray(h["x"]) >= 0.0
        x, force = h["x"][on], h["force"][on]
        dt = float(np.median(np.diff(h["time"]))) if len(h["time"]) > 1 else 1.0
        line, = ax.plot(x, force, lw=0.4, alpha=0.35)
        ax.plot(x, lowpass(force, 1.0 / dt, cutoff_hz), lw=1.0, color=line.get_color(),
                label=f"{pantograph} ({cutoff_hz:g} Hz low-pass)")
    ax.legend(loc="upper right", fontsize=8)
    path = directory / f"contact_force_{tag}.png"
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    paths.append(path)

    fig, ax, plt = _axes(f"{prefix}contact-wire uplift at the contact point, v = {run.speed_kmh:g} km/h",
                         "uplift [mm]", run)
    for pantograph, h in run.histories.items():
        on = np.asarray(h["x"]) >= 0.0
        ax.plot(h["x"][on], 1000.0 * h["uplift"][on], lw=1.0, label=pantograph)
    ax.legend(loc="upper right", fontsize=8)
    path = directory / f"uplift_{tag}.png"
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    paths.append(path)
    return paths
