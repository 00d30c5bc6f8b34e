"""The pantographs' side of the coupled step (simulation.py): their step as a linear map, the known loads on
them (static force, aerodynamic uplift, actuator, roof), their prediction without the new contact forces, and
their state once those are solved.

The step map: the Newmark step of the pantographs' M y'' + C y' + K y = f is linear in the state
s = (y, y', y'') and the loads, s[n+1] = Phi s[n] + B1 f[n+1] + B0 f[n]; the contact forces act on the panheads
only, so once they are known the prediction is corrected by the panhead columns of B1.

A roof (base_motion.py: the model's motion, or a state held from outside) acts through the frame's spring and
damper: k z_b + c z_b' among the known loads of the frame.
"""
from __future__ import annotations

import math

import numpy as np

from .base_motion import HeldBaseMotion
from .config import PantographConfig
from .integrator import Integrator
from .pantograph import PantographSystem


def pantograph_step_map(p: PantographSystem, it: Integrator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pantographs' step as a linear map on s = (y, y', y''): s[n+1] = Phi s[n] + B1 f[n+1] + B0 f[n];
    (Phi, B1, B0)."""
    n = p.n
    a_inv = np.linalg.inv(it.effective(p.M, p.C, p.K))
    af = it.alpha_f

    def step(s, f1, f0):
        y, yv, ya = s[:n], s[n:2 * n], s[2 * n:]
        z, w = it.history_terms(y, yv, ya)
        y1 = a_inv @ ((1.0 - af) * f1 + af * f0 + p.M @ z + p.C @ w - af * (p.K @ y))
        v1, a1 = it.advance(y, yv, ya, y1)
        return np.concatenate([y1, v1, a1])

    eye, zero3, zero = np.eye(3 * n), np.zeros(3 * n), np.zeros(n)
    phi = np.array([step(eye[i], zero, zero) for i in range(3 * n)]).T
    b1 = np.array([step(zero3, np.eye(n)[i], zero) for i in range(n)]).T
    b0 = np.array([step(zero3, zero, np.eye(n)[i]) for i in range(n)]).T
    return phi, b1, b0


class PantographDynamics:
    """The pantographs of a model in the coupled step. ``offsets_m``: each pantograph's distance behind the
    leading one (the roof motions that follow the track see it)."""

    def __init__(self, pantographs: tuple[PantographConfig, ...], integrator: Integrator, offsets_m: list[float]):
        self.configs = pantographs
        self.system = p = PantographSystem(pantographs)
        self.n = p.n
        self._offset_list = offsets_m
        #: (bottom, top + 1) mass indices of every pantograph: its frame is the first, its panhead the last
        self.mass_ranges = [(int(b), int(t) + 1) for b, t in zip(p.bottom, p.top)]
        self._phi, self._b1, self._b0 = pantograph_step_map(p, integrator)
        self._b1_top = self._b1[:, p.top]
        self._panto_map = np.hstack([self._phi, self._b1, self._b0])  # fast path: one product
        #: head height response to its own unit contact force (pushes the head down)
        self.head_compliance = -self._b1[p.top, p.top]
        #: (pantograph, frame index, roof spring, roof damper, motion) of every pantograph on a moving roof
        self.base_motion = [(k, int(b), c.masses[0].stiffness_n_m, c.masses[0].damping_ns_m, c.base_motion)
                            for k, (c, b) in enumerate(zip(pantographs, p.bottom))
                            if c.base_motion is not None] or None
        self._held_base: dict = {}   # pantograph -> HeldBaseMotion (set_base_state)
        #: the current actuator forces as floats, one per pantograph (None: none yet)
        self.actuator_list: list | None = None
        self._known_forces = None
        self.speed_mps = 0.0
        self.constant_forces = np.zeros(self.n)
        self.state = np.zeros(3 * self.n)     # s = (y, y', y'') of every mass
        self.forces = np.zeros(self.n)        # the loads of the last step, contact forces included

    def set_speed(self, speed_kmh: float, speed_mps: float) -> None:
        """The train speed (validated by the caller): the aerodynamic uplift and the roofs' track motion."""
        self.speed_mps = speed_mps
        self.constant_forces = self.system.constant_forces(speed_kmh)
        self._known_forces = None  # (the aerodynamic uplift changed)

    def set_actuator(self, actuator_forces_n) -> None:
        """The step's actuator force on every pantograph (validated; the old one is kept on error). The same
        numbers as the step before, as one number or as a list or tuple (what the sim node passes every step),
        keep actuator_list and the fast path's known forces as they are: ~8 us of a step otherwise. Anything
        else replaces actuator_list and clears the known forces (made again by predict_fast)."""
        if isinstance(actuator_forces_n, (float, int)):
            same = [actuator_forces_n] * len(self._offset_list) == self.actuator_list
        else:
            same = isinstance(actuator_forces_n, (list, tuple)) and list(actuator_forces_n) == self.actuator_list
        if same:  # (the stored forces are finite, and a NaN never equals a number)
            return
        act = np.array(np.broadcast_to(np.asarray(actuator_forces_n, dtype=float), (len(self.configs),)))
        if not np.all(np.isfinite(act)):
            raise ValueError("actuator forces must be finite")
        self.actuator_list, self._known_forces = act.tolist(), None

    # ------------------------------------------------------------------ static start
    def static_forces(self, travel_m: float) -> np.ndarray:
        """The constant forces on every mass at the start, with the roofs at their start heights (their springs'
        share) at train travel ``travel_m``."""
        forces = self.constant_forces
        if self.base_motion is not None:
            forces = forces + self._base_forces(0.0, travel_m, springs_only=True)
        return forces

    def start(self, forces: np.ndarray, contact: np.ndarray) -> None:
        """At rest in the static equilibrium under ``forces`` and the panheads' contact forces ``contact``."""
        p = self.system
        self.state = np.concatenate([p.static_heights(forces, contact), np.zeros(2 * p.n)])
        self.forces = forces.copy()
        self.forces[p.top] -= contact

    # ------------------------------------------------------------------ one step
    def predict(self) -> tuple[np.ndarray, np.ndarray]:
        """The pantographs' state at t[n+1] without the new contact forces, and
        the known forces on them (plain path: the reference of the one below)."""
        p = self.system
        f_known = self.constant_forces.copy()
        f_known[p.bottom] += self.actuator_list
        s_free = self._phi @ self.state + self._b1 @ f_known + self._b0 @ self.forces
        return s_free, f_known

    def predict_fast(self) -> tuple[np.ndarray, np.ndarray]:
        """predict() as one product with [Phi B1 B0]."""
        if self._known_forces is None:  # (cleared by a new actuator command or speed)
            known = self.constant_forces.copy()
            for (b, _), a in zip(self.mass_ranges, self.actuator_list):
                known[b] += a
            self._known_forces = known
        f_known = self._known_forces.copy()
        return self._panto_map.dot(np.concatenate((self.state, f_known, self.forces))), f_known

    def predict_moving_base(self, time_s: float, travel_m: float, fast: bool) -> tuple[np.ndarray, np.ndarray]:
        """predict() with the roofs' forces at ``time_s`` and train travel ``travel_m`` (those of t[n+1]) among
        the known ones."""
        p = self.system
        f_known = self.constant_forces.copy()
        f_known[p.bottom] += self.actuator_list
        f_known += self._base_forces(time_s, travel_m)
        if fast:  # (the same products as the path without base motion, so a zero motion is bit for bit)
            return self._panto_map.dot(np.concatenate((self.state, f_known, self.forces))), f_known
        s_free = self._phi @ self.state + self._b1 @ f_known + self._b0 @ self.forces
        return s_free, f_known

    def advance(self, s_free: np.ndarray, f_known: np.ndarray, force: np.ndarray) -> None:
        """The step's end: the prediction corrected by the solved contact forces ``force`` on the panheads."""
        self.state = s_free - self._b1_top.dot(force)
        for (_, t), f in zip(self.mass_ranges, force.tolist()):
            f_known[t - 1] -= f
        self.forces = f_known

    # ------------------------------------------------------------------ roofs
    def set_base_state(self, pantograph: int, z_m: float | None, z_dot_mps: float = 0.0) -> None:
        """Drive pantograph ``pantograph``'s roof from outside: z_b [m] and z_b' [m/s] from the next step on, held
        until changed (in place of its model's base_motion); ``z_m`` None: back to the model's motion (or rest)."""
        z_m = None if z_m is None else float(z_m)
        z_dot_mps = float(z_dot_mps)
        if z_m is not None and not (math.isfinite(z_m) and math.isfinite(z_dot_mps)):
            raise ValueError("base state must be finite")
        if z_m is None:
            if pantograph not in self._held_base:
                return
            self._held_base.pop(pantograph)
        elif pantograph in self._held_base:
            held = self._held_base[pantograph]
            held.z_m, held.z_dot_mps = z_m, z_dot_mps
            return
        else:
            self._held_base[pantograph] = HeldBaseMotion(z_m, z_dot_mps)
        frames = []
        for k, (c, b) in enumerate(zip(self.configs, self.system.bottom)):
            motion = self._held_base.get(k, c.base_motion)
            if motion is not None:
                frames.append((k, int(b), c.masses[0].stiffness_n_m, c.masses[0].damping_ns_m, motion))
        self.base_motion = frames or None

    def _base_forces(self, time_s: float, travel_m: float, springs_only: bool = False) -> np.ndarray:
        """The roof's force on every frame, k z_b + c z_b' (base_motion.py), at a time and train travel."""
        f = np.zeros(self.n)
        for k, frame, spring, damper, motion in self.base_motion:
            z, zd = motion.at(time_s, travel_m - self._offset_list[k], self.speed_mps)
            f[frame] += spring * z + (0.0 if springs_only else damper * zd)
        return f
