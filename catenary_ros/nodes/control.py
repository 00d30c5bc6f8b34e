"""Contact-force control law of the example active pantograph: low-pass + PID, span-periodic learning, limits.

Pure logic, no ROS. Time comes only from the stamps of the states it is given, never from a clock, so the same
sequence of states gives bit-identical commands (what lockstep's determinism rests on). A state with the stamp
of the previous one (the sim re-sends a state) gives the same command again without touching the controller's
memory; a stamp earlier than the previous one means the sim was reset, and the controller starts afresh.

    e   = setpoint - lowpass(P)
    u   = kp e + ki integral(e) + kd de/dt - panhead_damping * v_panhead + r(x)     clipped to +/- max_force_n

The derivative acts on the filtered error; the integral stops growing while the output is saturated in the
direction the error pushes (conditional integration), so it does not wind up during contact loss.

Why the learning term r(x): the frame force reaches the contact through the pantograph's springs and the
catenary, which together act like a delay of about 60 ms up to ~6 Hz (measured on the seed line at 300 km/h).
Feedback alone (PI/PID) then amplifies the 1-3 Hz span-passing variation about as much as it damps it. But that
variation repeats every span, so a repetitive (iterative-learning) feedforward indexed by the position in the
span removes it: after the state at position x shows error e, the correction stored for the position the
pantograph had `learning_lead_s` earlier (whose command caused this error) grows by learning_gain * e per pass,
spread over a Gaussian of `learning_smoothing_m` (the Q filter that keeps the learning below ~8 Hz, where the
phase lead no longer matches). Set learning_period_m to the span length; 0 turns the term off.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np


@dataclass
class ControllerGains:
    setpoint_n: float = 150.0
    kp: float = 0.0
    ki: float = 0.5            # 1/s
    kd: float = 0.0            # s
    lowpass_hz: float = 20.0   # cutoff of the first-order filter on the measured force; 0 = no filter
    max_force_n: float = 200.0
    panhead_damping_ns_m: float = 0.0   # extra damping on the panhead velocity [N s/m]; 0 = off
    learning_period_m: float = 63.0     # span length the disturbance repeats with (seed line); 0 = no learning
    learning_gain: float = 0.5          # per pass (0 < g < ~1)
    learning_lead_s: float = 0.08       # phase lead: about the plant's apparent delay (best of 0.04-0.12 s)
    learning_bin_m: float = 0.25        # resolution of the stored correction
    learning_smoothing_m: float = 1.5   # Gaussian sigma of the spatial Q filter


class SpanLearning:
    """Correction r(x) stored per position bin over one period (span), learned pass after pass."""

    def __init__(self, period_m: float, bin_m: float, smoothing_m: float):
        self.period_m = period_m
        self.n_bins = max(1, int(round(period_m / bin_m)))
        self.bin_m = period_m / self.n_bins
        half = int(math.ceil(3.0 * smoothing_m / self.bin_m))
        offsets = np.arange(-half, half + 1)
        kernel = np.exp(-0.5 * (offsets * self.bin_m / max(smoothing_m, 1e-9)) ** 2)
        self._offsets = offsets
        self._kernel = kernel / kernel.sum()
        self.table = np.zeros(self.n_bins)

    def _bin(self, x_m: float) -> int:
        return int(math.floor((x_m % self.period_m) / self.bin_m)) % self.n_bins

    def correction(self, x_m: float) -> float:
        return float(self.table[self._bin(x_m)])

    def learn(self, x_m: float, amount: float) -> None:
        """Add `amount` (already scaled to this sample's share of a pass) around position x_m."""
        idx = (self._bin(x_m) + self._offsets) % self.n_bins
        np.add.at(self.table, idx, amount * self._kernel)


class ContactForceController:
    def __init__(self, gains: ControllerGains):
        self.gains = gains
        self.resets = 0   # times the stamps went backwards (sim reset / new pass)
        self.reset()

    def rebuild_learning(self) -> None:
        """New (empty) learned table for the current learning_* gains."""
        g = self.gains
        self.learning = (SpanLearning(g.learning_period_m, g.learning_bin_m, g.learning_smoothing_m)
                         if g.learning_period_m > 0.0 else None)

    def reset(self) -> None:
        self.rebuild_learning()
        self._last_x: Optional[float] = None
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

    @property
    def uses_position(self) -> bool:
        return self.gains.learning_period_m > 0.0

    def update(self, stamp_ns: int, contact_force_n: float, panhead_velocity_mps: float = 0.0,
               position_m: Optional[float] = None) -> float:
        """Command [N] that answers the state stamped `stamp_ns` (position_m: pantograph x along the line, needed
        by the learning term)."""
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
        if self.learning is not None and position_m is not None:
            unsaturated += self._learn_and_correct(error, float(position_m), dt)
        if dt > 0.0:
            step = g.ki * error * dt
            pushes_out = (unsaturated >= g.max_force_n and step > 0.0) or (unsaturated <= -g.max_force_n and step < 0.0)
            if not pushes_out:
                self._integral += step
                unsaturated += step
        output = min(g.max_force_n, max(-g.max_force_n, unsaturated))
        self._last_x = position_m if position_m is not None else self._last_x
        self._last_error = error
        self._last_stamp_ns = stamp_ns
        self._last_output = output
        return output

    def _learn_and_correct(self, error: float, x_m: float, dt: float) -> float:
        g, learning = self.gains, self.learning
        if self._last_x is not None and dt > 0.0:
            travelled = x_m - self._last_x                  # this sample's share of the line
            if 0.0 < travelled < learning.period_m:
                speed = travelled / dt
                share = travelled / learning.bin_m           # a pass puts 1/bin of weight on every bin
                learning.learn(x_m - speed * g.learning_lead_s, g.learning_gain * error * share)
        return learning.correction(x_m)
