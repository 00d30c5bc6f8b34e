"""Lockstep bookkeeping: which command the sim waits for, who has answered, when to give up.

Protocol (documented in docs/node.md, "Lockstep"): after every control step (a physics step whose index is a
multiple of control_period_steps) the sim publishes the state stamped with its simulated time t and waits. A
controller answers by publishing its actuator command with header.stamp = t (copied from the state it reacted
to). When every pantograph that has a controller connected has answered t, the sim applies those commands and
runs the next control period. Commands with any other stamp are not applied (they would make the result depend
on timing) and are counted. If an answer does not come within the timeout, the held commands are used, the
timeout is counted and reported, and the sim goes on, so a dead controller slows the run but cannot hang it.

Pure logic, no ROS; the wall clock is passed in.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Iterable, Optional


@dataclass
class LockstepCounters:
    waits: int = 0               # control steps that waited for an answer
    answered: int = 0            # ... and got it
    timeouts: int = 0            # ... and gave up after the timeout
    unattended: int = 0          # control steps with no controller connected (nothing to wait for)
    republished: int = 0         # first wait after start/reset: state published again (see SimNode)
    total_wait_s: float = 0.0
    max_wait_s: float = 0.0

    def as_dict(self) -> dict:
        return asdict(self)


class LockstepGate:
    def __init__(self, control_period_steps: int, timeout_s: float):
        if control_period_steps < 1:
            raise ValueError('control_period_steps must be >= 1')
        self.control_period_steps = control_period_steps
        self.timeout_s = timeout_s
        self.counters = LockstepCounters()
        self._stamp_ns: Optional[int] = None
        self._pending: set[int] = set()
        self._since_s = 0.0

    def is_control_step(self, step_index: int) -> bool:
        return step_index % self.control_period_steps == 0

    # -- one wait ------------------------------------------------------------------------------------------------
    def begin(self, stamp_ns: int, now_s: float, pantographs: Iterable[int]) -> bool:
        """Start waiting for the answers to the state stamped `stamp_ns` from `pantographs` (indices with a
        controller connected). Returns False (and counts it) when there is no one to wait for."""
        pending = set(pantographs)
        if not pending:
            self.counters.unattended += 1
            self._stamp_ns = None
            return False
        self.counters.waits += 1
        self._stamp_ns = stamp_ns
        self._pending = pending
        self._since_s = now_s
        return True

    @property
    def waiting(self) -> bool:
        return self._stamp_ns is not None

    @property
    def awaited_stamp_ns(self) -> Optional[int]:
        return self._stamp_ns

    def offer(self, pantograph: int, stamp_ns: int) -> bool:
        """A command arrived. True if it is an awaited answer (the caller applies it), False if it must be
        ignored (wrong stamp, nothing awaited, or a duplicate)."""
        if self._stamp_ns is None or stamp_ns != self._stamp_ns or pantograph not in self._pending:
            return False
        self._pending.discard(pantograph)
        return True

    def answered(self, now_s: float) -> bool:
        """All awaited answers are in: ends the wait (counted) and returns True."""
        if self._stamp_ns is None or self._pending:
            return False
        self.counters.answered += 1
        self._end(now_s)
        return True

    def timed_out(self, now_s: float, timeout_s: Optional[float] = None) -> bool:
        """The wait has lasted longer than the timeout: ends it (counted) and returns True."""
        limit = self.timeout_s if timeout_s is None else timeout_s
        if self._stamp_ns is None or now_s - self._since_s <= limit:
            return False
        self.counters.timeouts += 1
        self._end(now_s)
        return True

    def waited_s(self, now_s: float) -> float:
        return now_s - self._since_s if self._stamp_ns is not None else 0.0

    def cancel(self) -> None:
        """Drop the current wait without counting it (reset)."""
        self._stamp_ns = None
        self._pending = set()

    def _end(self, now_s: float) -> None:
        waited = now_s - self._since_s
        self.counters.total_wait_s += waited
        self.counters.max_wait_s = max(self.counters.max_wait_s, waited)
        self._stamp_ns = None
        self._pending = set()
