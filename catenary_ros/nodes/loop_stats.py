"""Timing statistics of the sim node's stepping loop: how late ticks wake up and steps finish, deadline misses.

Pure logic, no ROS; the node feeds it wall-clock instants (time.monotonic, the clock of its loop's ticks).
Histograms with fixed bins keep the memory constant however long the node runs (a 30-minute run must not
grow), at 10 us resolution up to 0.25 s (anything later is counted in the last bin and in `max`).

Definitions (docs/node.md, "Loop timing"):
- tick lateness: wake-up of the loop's tick (step_loop.py) minus the instant that tick was due (its nominal
  schedule: wake-up jitter plus time the loop spent elsewhere, e.g. in a command or a service);
- step lateness: when a physics step is done (its messages published) minus the wall instant its simulated time was
  due at (simulated time = real_time_factor x wall time since the schedule's anchor): the end of the step's
  period. A step may run from the start of its period on (pacing.py), so on an idle machine it is done up to
  one step early (counted as 0) or, waiting for the tick that runs it, up to one tick period less one step late
  (plus its own cost);
- deadline miss: a step done more than one tick period after it was due (it missed its tick).
Only kept while the schedule is real time (real_time_factor > 0).
"""
from __future__ import annotations

from typing import Optional

import numpy as np


class LatenessHistogram:
    def __init__(self, bin_s: float = 1e-5, max_s: float = 0.25):
        self.bin_s = bin_s
        self._counts = np.zeros(int(round(max_s / bin_s)) + 1, dtype=np.int64)
        self._last = len(self._counts) - 1
        self.count = 0
        self.max_s = 0.0
        self.sum_s = 0.0

    def add(self, value_s: float) -> None:
        if value_s < 0.0:
            value_s = 0.0
        i = int(value_s / self.bin_s)
        self._counts[i if i < self._last else self._last] += 1
        self.count += 1
        self.sum_s += value_s
        if value_s > self.max_s:
            self.max_s = value_s

    def percentiles(self, qs) -> list:
        """Upper edges of the bins holding the q-th percentiles (0..100): never below the true values."""
        if self.count == 0:
            return [None for _ in qs]
        cumulative = np.cumsum(self._counts)
        out = []
        for q in qs:
            rank = max(1, int(np.ceil(q / 100.0 * self.count)))
            i = int(np.searchsorted(cumulative, rank))
            out.append(min((i + 1) * self.bin_s, self.max_s))
        return out

    def summary_ms(self) -> dict:
        if self.count == 0:
            return {'count': 0, 'p50_ms': None, 'p99_ms': None, 'p999_ms': None, 'max_ms': None, 'mean_ms': None}
        p50, p99, p999 = self.percentiles((50, 99, 99.9))
        return {'count': self.count, 'p50_ms': 1e3 * p50, 'p99_ms': 1e3 * p99, 'p999_ms': 1e3 * p999,
                'max_ms': 1e3 * self.max_s, 'mean_ms': 1e3 * self.sum_s / self.count}


class LoopStats:
    def __init__(self, tick_period_s: float):
        self.tick_period_s = tick_period_s
        self.tick_lateness = LatenessHistogram()
        self.step_lateness = LatenessHistogram()
        self.deadline_misses = 0
        self._next_tick_due_s: Optional[float] = None

    def tick_started(self, now_s: float, until_next_s: Optional[float]) -> None:
        """A tick woke up at now_s; the next tick is due in until_next_s (None: unknown)."""
        if self._next_tick_due_s is not None:
            self.tick_lateness.add(now_s - self._next_tick_due_s)
        self._next_tick_due_s = None if until_next_s is None else now_s + until_next_s

    def step_done(self, now_s: float, due_s: Optional[float]) -> None:
        if due_s is None:
            return
        late = now_s - due_s
        self.step_lateness.add(late)
        if late > self.tick_period_s:
            self.deadline_misses += 1

    def interrupted(self) -> None:
        """Pause, reset, lockstep wait: the next tick's lateness is not the loop's fault."""
        self._next_tick_due_s = None

    def as_dict(self) -> dict:
        return {'tick_period_s': self.tick_period_s, 'tick_lateness': self.tick_lateness.summary_ms(),
                'step_lateness': self.step_lateness.summary_ms(), 'deadline_misses': self.deadline_misses}
