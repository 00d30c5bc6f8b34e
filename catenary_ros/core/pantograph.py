"""Lumped-mass pantographs (the seed's eqs. 23-25 for three masses): a chain
of masses from the car roof up to the panhead, each joined to the one below by
a spring and a damper. Any number of masses is a config change.

Heights are measured upward from the nominal contact-wire height; every spring
is unstretched when all heights are zero, so the static uplift force is the
force at the nominal working height. The static force, the aerodynamic uplift
and the actuator act on the masses; the contact force pushes the panhead down.

Several pantographs are stacked into one block-diagonal system.
"""
from __future__ import annotations

import numpy as np

from .config import KMH, PantographConfig


class PantographSystem:
    def __init__(self, pantographs: tuple[PantographConfig, ...]):
        self.configs = pantographs
        sizes = [len(p.masses) for p in pantographs]
        n = int(sum(sizes))
        self.n = n
        self.bottom = np.cumsum([0] + sizes[:-1]).astype(int)
        self.top = self.bottom + np.array(sizes) - 1
        self.M = np.zeros((n, n))
        self.K = np.zeros((n, n))
        self.C = np.zeros((n, n))
        for p, b in zip(pantographs, self.bottom):
            for i, mass in enumerate(p.masses):
                g = b + i
                self.M[g, g] = mass.mass_kg
                below = g - 1 if i > 0 else None
                for mat, value in ((self.K, mass.stiffness_n_m), (self.C, mass.damping_ns_m)):
                    mat[g, g] += value
                    if below is not None:
                        mat[below, below] += value
                        mat[g, below] -= value
                        mat[below, g] -= value

    def constant_forces(self, speed_kmh: float) -> np.ndarray:
        """Static uplift plus aerodynamic uplift on every mass [N]."""
        v = speed_kmh * KMH
        f = np.zeros(self.n)
        for p, b in zip(self.configs, self.bottom):
            for i, mass in enumerate(p.masses):
                f[b + i] = mass.static_force_n + mass.aero.force_n(v)
        return f

    def static_heights(self, forces: np.ndarray, contact_forces: np.ndarray) -> np.ndarray:
        f = forces.copy()
        f[self.top] -= contact_forces
        return np.linalg.solve(self.K, f)
