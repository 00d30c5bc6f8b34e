"""Actuator command handling for one pantograph: zero-order hold, staleness, NaN/inf rejection, clipping.

Pure logic, no ROS: the sim node feeds it commands as they are received and asks it, before every physics step,
which force to apply. Ages are measured in *simulated* time since the command was received, so a controller
that cannot keep up with a fast-running sim (real_time_factor 0) sees its commands go stale as they should.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Optional

ACCEPTED = 'accepted'
CLIPPED = 'clipped'
REJECTED = 'rejected'


@dataclass
class ActuatorCounters:
    received: int = 0            # every command handed to receive()
    rejected_nonfinite: int = 0  # NaN / inf: dropped, the held command stays
    clipped: int = 0             # |F| > max: applied as +/- max
    stale_events: int = 0        # transitions fresh -> stale (force back to 0)
    lockstep_ignored: int = 0    # lockstep: commands whose stamp is not the awaited one (not applied)

    def as_dict(self) -> dict:
        return asdict(self)


class ActuatorInput:
    """Latest-command hold with a staleness timeout (simulated time)."""

    def __init__(self, timeout_s: float, max_force_n: float):
        self.timeout_s = timeout_s        # 0 = never stale
        self.max_force_n = max_force_n
        self.counters = ActuatorCounters()
        self._force_n: Optional[float] = None     # held (already clipped) command; None = none yet
        self._received_at_s: Optional[float] = None
        self._stale = False

    # -- input ---------------------------------------------------------------------------------------------------
    def receive(self, force_n: float, sim_time_s: float) -> str:
        """Take a command received at simulated time `sim_time_s`. Returns ACCEPTED, CLIPPED or REJECTED."""
        self.counters.received += 1
        force_n = float(force_n)
        if not math.isfinite(force_n):
            self.counters.rejected_nonfinite += 1
            return REJECTED
        status = ACCEPTED
        if abs(force_n) > self.max_force_n:
            force_n = math.copysign(self.max_force_n, force_n)
            self.counters.clipped += 1
            status = CLIPPED
        self._force_n = force_n
        self._received_at_s = sim_time_s
        self._stale = False
        return status

    def note_ignored(self) -> None:
        self.counters.lockstep_ignored += 1

    # -- output --------------------------------------------------------------------------------------------------
    def force_for_step(self, sim_time_s: float) -> tuple[float, bool]:
        """The force to apply in the step that starts at `sim_time_s`, and whether it just went stale.

        The held command is applied until it is older than `timeout_s`; then 0 N, and the first call that finds
        it stale returns True (one warning and one count per stale event, not one per step).
        """
        if self._force_n is None:
            return 0.0, False
        if self._stale:
            return 0.0, False
        # (1 ns slack: sim times are multiples of dt in floating point, "exactly the timeout" is not stale)
        if self.timeout_s > 0.0 and self.age_s(sim_time_s) > self.timeout_s + 1e-9:
            self._stale = True
            self.counters.stale_events += 1
            return 0.0, True
        return self._force_n, False

    def age_s(self, sim_time_s: float) -> Optional[float]:
        """Simulated time since the held command was received (None: no command yet)."""
        if self._received_at_s is None:
            return None
        return sim_time_s - self._received_at_s

    @property
    def held_force_n(self) -> Optional[float]:
        return self._force_n

    @property
    def stale(self) -> bool:
        return self._stale

    # -- lifecycle -----------------------------------------------------------------------------------------------
    def clear(self) -> None:
        """Forget the held command (reset: back to 0 N). Counters are kept: they describe the node's life."""
        self._force_n = None
        self._received_at_s = None
        self._stale = False
