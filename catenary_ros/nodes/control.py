"""Contact-force control law of the example active pantograph: low-pass filter + PID, anti-windup, saturation.

Pure logic, no ROS. Time comes only from the stamps of the states it is given, never from a clock, so the same
sequence of states gives bit-identical commands (what lockstep's determinism rests on). A state with the stamp
of the previous one (the sim re-sends a state) gives the same command again without touching the controller's
memory; a stamp earlier than the previous one means the sim was reset, and the controller starts afresh.

    e   = setpoint - lowpass(P)
    u   = kp e + ki integral(e) + kd de/dt - panhead_damping * v_panhead        clipped to +/- max_force_n

The derivative acts on the filtered error; the integral stops growing while the output is saturated in the
direction the error pushes (conditional integration), so it does not wind up during contact loss.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional


@dataclass
class ControllerGains:
    setpoint_n: float = 150.0
    kp: float = 0.5
    ki: float = 2.0            # 1/s
    kd: float = 0.0            # s
    lowpass_hz: float = 20.0   # cutoff of the first-order filter on the measured force; 0 = no filter
    max_force_n: float = 200.0
    panhead_damping_ns_m: float = 0.0   # extra damping on the panhead velocity [N s/m]; 0 = off


class ContactForceController:
    def __init__(self, gains: ControllerGains):
        self.gains = gains
        self.resets = 0   # times the stamps went backwards (sim reset / new pass)
        self.reset()

    def reset(self) -> None:
        self._last_stamp_ns: Optional[int] = None
        self._last_output = 0.0
        self._filtered: Optional[float] = None
        self._integral = 0.0
        self._last_error: Optional[float] = None

    @property
    def last_output_n(self) -> float:
        return self._last_output

    @property
    def last_stamp_ns(self) -> Optional[int]:
        return self._last_stamp_ns

    def update(self, stamp_ns: int, contact_force_n: float, panhead_velocity_mps: float = 0.0) -> float:
        """Command [N] that answers the state stamped `stamp_ns`."""
        if self._last_stamp_ns is not None:
            if stamp_ns == self._last_stamp_ns:
                return self._last_output          # the same state again: the same answer
            if stamp_ns < self._last_stamp_ns:
                self.resets += 1
                self.reset()                      # the sim went back in time: reset / a new pass
        g = self.gains
        force = float(contact_force_n)
        if not math.isfinite(force):
            force = self._filtered if self._filtered is not None else g.setpoint_n
        if self._last_stamp_ns is None:
            dt = 0.0
            self._filtered = force
        else:
            dt = (stamp_ns - self._last_stamp_ns) * 1e-9
            if g.lowpass_hz > 0.0:
                tau = 1.0 / (2.0 * math.pi * g.lowpass_hz)
                self._filtered += dt / (tau + dt) * (force - self._filtered)   # backward-Euler first order
            else:
                self._filtered = force
        error = g.setpoint_n - self._filtered
        derivative = 0.0
        if self._last_error is not None and dt > 0.0:
            derivative = (error - self._last_error) / dt
        unsaturated = g.kp * error + self._integral + g.kd * derivative - g.panhead_damping_ns_m * panhead_velocity_mps
        if dt > 0.0:
            step = g.ki * error * dt
            pushes_out = (unsaturated >= g.max_force_n and step > 0.0) or (unsaturated <= -g.max_force_n and step < 0.0)
            if not pushes_out:
                self._integral += step
                unsaturated += step
        output = min(g.max_force_n, max(-g.max_force_n, unsaturated))
        self._last_error = error
        self._last_stamp_ns = stamp_ns
        self._last_output = output
        return output
