"""What a report says about a model's line features (ROS-free; recording/report.py, plots.py, html_report.py and
cli.py show it):

- irregularities: the contact wire's static deviation from its design height along the line (the static shape of
  the model with ``irregularities`` minus that of the same line without them, so what the pantograph meets, also
  between the droppers), its RMS and peak over the analysed spans, and the parts of the config with their
  parameters;
- roof motion: a pantograph's prescribed ``base_motion`` along a pass (the z_b the time stepper applies at each
  step's time and position), and the RMS and peak of a z_b series over the analysed spans.

Dropper forces are summarised by droppers.py.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .base_motion import SineBaseMotion, TableBaseMotion
from .beam import shape_functions
from .catenary import CatenaryModel
from .config import KMH, ModelConfig
from .irregularity import IrregularityConfig

#: spacing of the grid the deviation is given on [m] (elements are 0.5-1 m: this resolves their Hermite shape)
DEVIATION_STEP_M = 0.1


@dataclass(frozen=True)
class WireDeviation:
    """The contact wire's static height minus the regular line's [m, upward], on a uniform grid over the line, and
    the deviation the form-finding holds at every support and dropper (in line order)."""
    x_m: np.ndarray
    deviation_m: np.ndarray
    held_x_m: np.ndarray
    held_m: np.ndarray

    def over(self, window_m) -> dict:
        """RMS (about the design height) and peak |deviation| of the grid points inside ``window_m``, and where
        the peak is."""
        inside = (self.x_m >= window_m[0]) & (self.x_m <= window_m[1])
        z, x = self.deviation_m[inside], self.x_m[inside]
        if not len(z):
            return {"rms_m": None, "peak_m": None, "peak_at_m": None}
        k = int(np.argmax(np.abs(z)))
        return {"rms_m": float(np.sqrt(np.mean(z * z))), "peak_m": float(abs(z[k])), "peak_at_m": float(x[k])}


def _static_heights(model: CatenaryModel, x: np.ndarray) -> np.ndarray:
    """The static contact-wire height at every x (the elements' Hermite shape, as static_contact_height_at)."""
    e = np.clip(np.searchsorted(model.x, x, side="right") - 1, 0, model.n_nodes - 2)
    length = model.element_lengths[e]
    n = shape_functions(np.clip((x - model.x[e]) / length, 0.0, 1.0), length)
    s = model.static
    return np.einsum("ij,ij->i", n, np.stack([s.contact_w[e], s.contact_theta[e], s.contact_w[e + 1],
                                              s.contact_theta[e + 1]], axis=1))


def contact_wire_deviation(cfg: ModelConfig, step_m: float = DEVIATION_STEP_M) -> WireDeviation | None:
    """The deviation of ``cfg``'s contact wire from the regular line's (None without ``irregularities``)."""
    if cfg.irregularities is None:
        return None
    irregular = CatenaryModel(cfg)
    regular = CatenaryModel(dataclasses.replace(cfg, irregularities=None))
    length = cfg.line.length_m
    x = np.linspace(0.0, length, int(round(length / step_m)) + 1)
    held = np.concatenate([irregular.support_nodes, irregular.dropper_nodes])
    order = np.argsort(irregular.x[held], kind="stable")
    held = held[order]
    difference = irregular.static.contact_w - regular.static.contact_w
    return WireDeviation(x_m=x, deviation_m=_static_heights(irregular, x) - _static_heights(regular, x),
                         held_x_m=irregular.x[held], held_m=difference[held])


def irregularity_parts(irregularities: IrregularityConfig) -> list[dict]:
    """The parts of ``irregularities:`` with their parameters (the model file's keys), in the file's order."""
    parts = []
    if irregularities.measured is not None:
        m = irregularities.measured
        parts.append({"kind": "measured_profile", "file": m.file, "points": len(m.position_m)})
    if irregularities.random is not None:
        r = irregularities.random
        part: dict = {"kind": "random_profile", "seed": r.seed}
        if r.psd_a is not None:
            part["psd"] = {"a": r.psd_a, "k0_rad_m": r.psd_k0_rad_m, "wavelengths_m": list(r.psd_wavelengths_m)}
        if r.bands:
            part["bands"] = [{"wavelengths_m": [b.shortest_m, b.longest_m], "rms_m": b.rms_m} for b in r.bands]
        part["expected_rms_m"] = r.rms_m()
        parts.append(part)
    if irregularities.dropper_length_error is not None:
        d = irregularities.dropper_length_error
        parts.append({"kind": "dropper_length_error", "std_m": d.std_m, "seed": d.seed})
    return parts


def irregularity_summary(cfg: ModelConfig, window_m, deviation: WireDeviation | None = None) -> dict | None:
    """``{"parts": [...], "window_m", "rms_m", "peak_m", "peak_at_m"}`` of the contact wire's deviation over
    ``window_m`` (None without ``irregularities``)."""
    if cfg.irregularities is None:
        return None
    deviation = deviation or contact_wire_deviation(cfg)
    return {"parts": irregularity_parts(cfg.irregularities), "window_m": [float(v) for v in window_m],
            **deviation.over(window_m)}


def _mm(value_m: float) -> str:
    return f"{1000.0 * value_m:.3g} mm"


def describe_part(part: dict) -> str:
    """One part of irregularity_parts() in a few words."""
    kind = part["kind"]
    if kind == "measured_profile":
        return f"measured profile {part['file']} ({part['points']} points)"
    if kind == "dropper_length_error":
        return f"dropper length errors (std {_mm(part['std_m'])}, seed {part['seed']})"
    pieces = []
    if "psd" in part:
        psd = part["psd"]
        pieces.append(f"PSD a = {psd['a']:g} m^2 rad/m, k0 = {psd['k0_rad_m']:g} rad/m, "
                      f"{psd['wavelengths_m'][0]:g}-{psd['wavelengths_m'][1]:g} m")
    for band in part.get("bands", ()):
        pieces.append(f"{band['wavelengths_m'][0]:g}-{band['wavelengths_m'][1]:g} m at {_mm(band['rms_m'])} RMS")
    return (f"random profile (seed {part['seed']}, {'; '.join(pieces)}; expected RMS "
            f"{_mm(part['expected_rms_m'])})")


def describe_irregularities(summary: dict) -> str:
    """'<parts>: RMS .. mm, peak .. mm at .. m over the analysed spans x0-x1 m'."""
    x0, x1 = summary["window_m"]
    text = " + ".join(describe_part(p) for p in summary["parts"])
    if summary.get("rms_m") is None:
        return text
    return (f"{text}: contact wire {_mm(summary['rms_m'])} RMS, peak {_mm(summary['peak_m'])} at "
            f"{summary['peak_at_m']:.1f} m, over {x0:g}-{x1:g} m")


# --------------------------------------------------------------------------- roof motion
def describe_base_motion(motion) -> str:
    """A pantograph's ``base_motion`` in a few words."""
    if isinstance(motion, SineBaseMotion):
        return "sines " + ", ".join(f"{1000.0 * a:.3g} mm at {f:g} Hz" for a, f in
                                    zip(motion.amplitudes_m, motion.frequencies_hz))
    if isinstance(motion, TableBaseMotion):
        return f"table over {motion.over} ({motion.file}, {len(motion.points)} points)"
    return type(motion).__name__


def base_motion_along(motion, time_s, position_m, speed_mps: float) -> np.ndarray:
    """z_b [m] of ``motion`` at each (time, pantograph position) of a pass: what the step applies there."""
    return np.array([motion.at(float(t), float(x), speed_mps)[0] for t, x in zip(time_s, position_m)])


def roof_summary(z_m, position_m, window_m) -> dict:
    """RMS (about 0, the roof at rest) and peak |z_b| of the samples whose pantograph position is inside
    ``window_m``; their count."""
    z, x = np.asarray(z_m, dtype=float), np.asarray(position_m, dtype=float)
    inside = (x >= window_m[0]) & (x <= window_m[1]) & np.isfinite(z)
    if not inside.any():
        return {"rms_m": None, "peak_m": None, "n_samples": 0}
    zi = z[inside]
    return {"rms_m": float(math.sqrt(float(np.mean(zi * zi)))), "peak_m": float(np.max(np.abs(zi))),
            "n_samples": int(inside.sum())}


def prescribed_roof_motion(cfg: ModelConfig, histories: dict, speed_kmh: float) -> dict:
    """{pantograph name: (position_m, z_b_m)} along a pass's histories (Simulation.history()) for every pantograph
    with a ``base_motion`` (the samples on the line)."""
    out = {}
    for pantograph in cfg.pantographs:
        h = histories.get(pantograph.name)
        if pantograph.base_motion is None or h is None:
            continue
        on = np.asarray(h["x"]) >= 0.0
        x, t = np.asarray(h["x"])[on], np.asarray(h["time"])[on]
        out[pantograph.name] = (x, base_motion_along(pantograph.base_motion, t, x, speed_kmh * KMH))
    return out
