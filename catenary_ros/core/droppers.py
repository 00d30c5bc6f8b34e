"""Dropper forces over a pass, per dropper: the maximum, the minimum, their range and the samples at which the
dropper was slack (what its fatigue depends on). Fed by the caller with Simulation.dropper_forces() every step
(analyses.PassRunner when the model file's ``analysis.dropper_statistics`` is on), so a pass without it pays
nothing; or with the recorded samples of catenary/dropper_forces (recording/report.py), where a message holds only
the droppers near a pantograph. One summary for both, so a batch pass and a recording report the same numbers."""
from __future__ import annotations

import numpy as np


class DropperForceStatistics:
    """Running max / min / slack count of every dropper; ``rows()`` gives those whose position is inside
    ``window_m`` (the analysed spans) and that have a sample. ``static_n``: each dropper's static force (the
    form-finding's), shown beside the extremes; ``ids``: each dropper's index along the line (default its place
    in ``dropper_x_m``)."""

    def __init__(self, dropper_x_m: np.ndarray, window_m: tuple[float, float], static_n=None, ids=None):
        self.x_m = np.asarray(dropper_x_m, dtype=float)
        n = len(self.x_m)
        self.max_n = np.full(n, -np.inf)
        self.min_n = np.full(n, np.inf)
        self.slack_steps = np.zeros(n, dtype=np.int64)
        self.samples = np.zeros(n, dtype=np.int64)
        self.steps = 0
        self.static_n = None if static_n is None else np.asarray(static_n, dtype=float)
        self.ids = np.arange(n) if ids is None else np.asarray(ids)
        with np.errstate(invalid="ignore"):  # (a position not known: NaN, never inside)
            self._selected = np.flatnonzero((self.x_m >= window_m[0]) & (self.x_m <= window_m[1]))

    def add(self, forces: np.ndarray, slack=None, index=None) -> None:
        """One step's (or one recorded sample's) forces, 0 where slack, and its slack set: an object with ``size``
        and ``index``, or a boolean mask beside ``forces``, or None (none slack). ``index``: the droppers
        ``forces`` belong to (None: every dropper, in line order)."""
        self.steps += 1
        if index is None:
            np.maximum(self.max_n, forces, out=self.max_n)
            np.minimum(self.min_n, forces, out=self.min_n)
            self.samples += 1
            if slack is not None:
                if hasattr(slack, "index"):
                    if slack.size:
                        self.slack_steps[slack.index] += 1
                else:
                    self.slack_steps += np.asarray(slack, dtype=bool)
            return
        index = np.asarray(index, dtype=np.intp)
        forces = np.asarray(forces, dtype=float)
        self.max_n[index] = np.maximum(self.max_n[index], forces)
        self.min_n[index] = np.minimum(self.min_n[index], forces)
        self.samples[index] += 1
        if slack is not None:
            self.slack_steps[index] += np.asarray(slack, dtype=bool)

    def rows(self) -> list[dict]:
        """One dict per dropper in the window: dropper (its index along the line), x_m, max_n, min_n, range_n,
        slack_steps (samples at which it was slack), steps (its samples: every step of a batch pass) and, with
        static forces given, static_n."""
        rows = []
        for j in self._selected:
            if not self.samples[j]:
                continue
            row = {"dropper": int(self.ids[j]), "x_m": float(self.x_m[j]), "max_n": float(self.max_n[j]),
                   "min_n": float(self.min_n[j]), "range_n": float(self.max_n[j] - self.min_n[j]),
                   "slack_steps": int(self.slack_steps[j]), "steps": int(self.samples[j])}
            if self.static_n is not None and np.isfinite(self.static_n[j]):
                row["static_n"] = float(self.static_n[j])
            rows.append(row)
        return rows


def extremes(rows: list[dict]) -> dict:
    """Over the droppers of a pass's rows: the largest force, the smallest, the largest range, how many went
    slack and their slack samples in all (a study's row per pass)."""
    return {"droppers": len(rows), "max_n": max(r["max_n"] for r in rows), "min_n": min(r["min_n"] for r in rows),
            "range_n": max(r["range_n"] for r in rows),
            "slack_droppers": sum(1 for r in rows if r["slack_steps"]),
            "slack_steps": sum(r["slack_steps"] for r in rows)}
