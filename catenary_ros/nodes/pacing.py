"""Pacing simulated time against a steady wall clock, and measuring the real-time factor achieved.

Pure logic, no ROS. The sim node's loop ticks every few milliseconds (one tick per 1 kHz physics step
would cost more than the step itself in Python); at each tick the Pacer says how many steps are due so that
simulated time = real_time_factor x wall time since the schedule's anchor, and the node runs them (catch-up).

A step is due when its period *begins*: the step from t[n-1] to t[n] may run from the wall instant of t[n-1]
on, with the command held at that instant (zero-order hold, as a sampled plant sees it), and its deadline is
the wall instant of t[n]. A step run only once t[n] had come would be late by its own cost every time, and
would apply a command to a period that began before the command arrived.

A stall (the machine, the executor) leaves a backlog of due steps, which the following ticks catch up: the
node then runs faster than real time until it is on schedule, so the achieved factor over a run stays the
requested one. It does not hide lateness: a tick that ends more than `late_after_s` (one tick period) behind
the schedule is a *late tick* (counted). Under overload, or after a stall longer than `max_lag_s` (the
`max_catch_up_s` parameter), the schedule is re-anchored at "now" (a *rebase*, counted) instead of running
ever further behind; the achieved factor then is lower than requested, which RtfMeter reports.
"""
from __future__ import annotations

import math
import sys
from collections import deque
from typing import Optional

#: steps_due() when real_time_factor is 0 (as fast as possible): the tick's time budget decides instead.
UNLIMITED = sys.maxsize


class Pacer:
    def __init__(self, dt_s: float, real_time_factor: float, late_after_s: float, max_lag_s: float = 0.1):
        if dt_s <= 0.0:
            raise ValueError('dt_s must be > 0')
        self.dt_s = dt_s
        self.rtf = real_time_factor
        self.late_after_s = late_after_s
        self.max_lag_s = max(max_lag_s, late_after_s)
        self.late_ticks = 0
        self.rebases = 0
        self._anchor_wall_s: Optional[float] = None
        self._steps_since_anchor = 0

    def restart(self, now_s: float) -> None:
        """Anchor the schedule at `now_s` (start, resume after pause, new real-time factor, rebase)."""
        self._anchor_wall_s = now_s
        self._steps_since_anchor = 0

    def set_rtf(self, real_time_factor: float, now_s: float) -> None:
        self.rtf = real_time_factor
        self.restart(now_s)

    def _target_steps(self, now_s: float) -> int:
        """Steps whose period has begun by now_s (module docstring): one more than the periods elapsed."""
        # small epsilon: a tick landing a hair before the nominal instant still counts the step as due
        return int(math.floor((now_s - self._anchor_wall_s) * self.rtf / self.dt_s + 1e-9)) + 1

    def steps_due(self, now_s: float) -> int:
        """How many steps the schedule wants run now (UNLIMITED when real_time_factor is 0)."""
        if self.rtf <= 0.0:
            return UNLIMITED
        if self._anchor_wall_s is None:
            self.restart(now_s)
        return max(0, self._target_steps(now_s) - self._steps_since_anchor)

    def tick_done(self, done: int, now_s: float, count_late: bool = True) -> bool:
        """Account `done` steps run by a tick that ended at `now_s`. Returns True if the tick was late.

        `count_late=False` for stops the schedule is not to blame for (a lockstep wait): the backlog is still
        tracked and rebased, but no late tick is counted."""
        if self._anchor_wall_s is None:
            self.restart(now_s)
        self._steps_since_anchor += done
        if self.rtf <= 0.0:
            return False
        lag = self.lag_s(now_s)
        late = count_late and lag > self.late_after_s
        if late:
            self.late_ticks += 1
        if lag > self.max_lag_s:
            self.rebases += 1
            self.restart(now_s)
        return late

    def step_due_s(self, steps_ahead: int = 1) -> Optional[float]:
        """Wall instant the `steps_ahead`-th step not yet run is due at, the end of its period: the instant of
        its simulated time (None when as fast as possible)."""
        if self.rtf <= 0.0 or self._anchor_wall_s is None:
            return None
        return self._anchor_wall_s + (self._steps_since_anchor + steps_ahead) * self.dt_s / self.rtf

    def lag_s(self, now_s: float) -> float:
        """Wall time the schedule is behind (0 when on time or as fast as possible)."""
        if self.rtf <= 0.0 or self._anchor_wall_s is None:
            return 0.0
        return max(0, self._target_steps(now_s) - self._steps_since_anchor) * self.dt_s / self.rtf


class RtfMeter:
    """Achieved real-time factor: over the whole run and over a sliding wall-clock window.

    Paused intervals are excluded (pause() / resume()), so pausing does not show up as a slow simulation.
    """

    def __init__(self, window_s: float = 2.0):
        self.window_s = window_s
        self._samples: deque[tuple[float, float]] = deque()  # (active wall s, sim s)
        self._active_wall_s = 0.0
        self._sim_s = 0.0
        self._last_wall_s: Optional[float] = None  # None while paused / not started

    def start(self, now_s: float) -> None:
        self._last_wall_s = now_s
        self._samples.append((self._active_wall_s, self._sim_s))

    def pause(self, now_s: float) -> None:
        self.update(now_s, 0.0)
        self._last_wall_s = None

    def resume(self, now_s: float) -> None:
        self._last_wall_s = now_s

    @property
    def running(self) -> bool:
        return self._last_wall_s is not None

    def update(self, now_s: float, sim_advanced_s: float) -> None:
        """Record `sim_advanced_s` of simulated time run up to wall instant `now_s`."""
        if self._last_wall_s is None:
            self._sim_s += sim_advanced_s   # e.g. single steps while paused: count sim time, not wall time
            return
        self._active_wall_s += max(0.0, now_s - self._last_wall_s)
        self._last_wall_s = now_s
        self._sim_s += sim_advanced_s
        self._samples.append((self._active_wall_s, self._sim_s))
        while len(self._samples) > 2 and self._samples[1][0] <= self._active_wall_s - self.window_s:
            self._samples.popleft()

    def overall(self) -> Optional[float]:
        if self._active_wall_s <= 0.0:
            return None
        return self._sim_s / self._active_wall_s

    def recent(self) -> Optional[float]:
        """Over (about) the last window_s of active wall time."""
        if len(self._samples) < 2:
            return None
        (w0, s0), (w1, s1) = self._samples[0], self._samples[-1]
        if w1 - w0 <= 0.0:
            return None
        return (s1 - s0) / (w1 - w0)
