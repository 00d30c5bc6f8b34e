"""Time integration coefficients: Newmark average acceleration (the seed's
scheme), HHT-alpha and generalized-alpha (Chung & Hulbert 1993), written as one
generalized-alpha family so the stepping code is shared.

The equation is satisfied at the intermediate instant
    (1-am) M a1 + am M a0 + (1-af) (C v1 + K u1) + af (C v0 + K u0) = (1-af) F1 + af F0
with the Newmark relations
    a1 = c0 (u1 - u0) - c2 v0 - c3 a0,   v1 = c1 (u1 - u0) + c4 v0 + c5 a0.
"""
from __future__ import annotations

from dataclasses import dataclass

from .config import IntegratorConfig


@dataclass(frozen=True)
class Integrator:
    dt: float
    beta: float
    gamma: float
    alpha_m: float
    alpha_f: float

    @classmethod
    def from_config(cls, cfg: IntegratorConfig, dt: float) -> "Integrator":
        if cfg.scheme == "newmark":
            return cls(dt, 0.25, 0.5, 0.0, 0.0)
        if cfg.scheme == "hht":
            a = cfg.alpha
            return cls(dt, (1.0 + a) ** 2 / 4.0, 0.5 + a, 0.0, a)
        rho = cfg.rho_infinity
        am = (2.0 * rho - 1.0) / (rho + 1.0)
        af = rho / (rho + 1.0)
        return cls(dt, (1.0 - am + af) ** 2 / 4.0, 0.5 - am + af, am, af)

    @property
    def c0(self) -> float:
        return 1.0 / (self.beta * self.dt ** 2)

    @property
    def c1(self) -> float:
        return self.gamma / (self.beta * self.dt)

    @property
    def c2(self) -> float:
        return 1.0 / (self.beta * self.dt)

    @property
    def c3(self) -> float:
        return 1.0 / (2.0 * self.beta) - 1.0

    @property
    def c4(self) -> float:
        return 1.0 - self.gamma / self.beta

    @property
    def c5(self) -> float:
        return self.dt * (1.0 - self.gamma / (2.0 * self.beta))

    @property
    def mass_factor(self) -> float:
        """Factor of M in the effective matrix."""
        return (1.0 - self.alpha_m) * self.c0

    @property
    def damping_factor(self) -> float:
        return (1.0 - self.alpha_f) * self.c1

    @property
    def stiffness_factor(self) -> float:
        return 1.0 - self.alpha_f

    def effective(self, m, c, k):
        return self.mass_factor * m + self.damping_factor * c + self.stiffness_factor * k

    def history_terms(self, u, v, a):
        """(z, w): the effective right-hand side is F_alpha + M z + C w - af K u."""
        z = (1.0 - self.alpha_m) * (self.c0 * u + self.c2 * v + self.c3 * a) - self.alpha_m * a
        w = (1.0 - self.alpha_f) * (self.c1 * u - self.c4 * v - self.c5 * a) - self.alpha_f * v
        return z, w

    def advance(self, u0, v0, a0, u1):
        """(v1, a1) from the Newmark relations."""
        du = u1 - u0
        a1 = self.c0 * du - self.c2 * v0 - self.c3 * a0
        v1 = self.c1 * du + self.c4 * v0 + self.c5 * a0
        return v1, a1
