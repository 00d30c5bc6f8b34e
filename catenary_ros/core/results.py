"""What a Simulation step returns and keeps: each pantograph's sample, the step's result, the wire profile, and
the per-step history the statistics are computed from."""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np


class PantographSample(NamedTuple):
    """One pantograph's state after a step. (A NamedTuple, not a frozen dataclass: built every step, and a
    frozen dataclass's __init__ costs ~1 us more per object through object.__setattr__.)"""
    name: str
    position_m: float
    contact_force_n: float
    in_contact: bool
    on_line: bool
    uplift_m: float
    wire_height_m: float  # contact-wire height at the contact point, rel. nominal (static sag + uplift)
    positions_m: np.ndarray
    velocities_mps: np.ndarray
    actuator_force_n: float
    nearest_support_x_m: float
    nearest_support_uplift_m: float


class StepResult(NamedTuple):
    time_s: float
    step_index: int
    pantographs: tuple[PantographSample, ...]


@dataclass(frozen=True)
class WireProfile:
    x_m: np.ndarray
    messenger_z_m: np.ndarray
    contact_z_m: np.ndarray
    dropper_x_m: np.ndarray
    dropper_top_z_m: np.ndarray
    dropper_bottom_z_m: np.ndarray


class StepHistory:
    """Per-step samples of every pantograph in preallocated arrays (a ring
    buffer in continuous mode, so long runs do not grow). One step's samples
    are contiguous (data[step, pantograph, field]): a step writes one cache line."""
    FIELDS = ("time", "x", "force", "uplift", "in_contact", "support_x", "support_uplift")

    def __init__(self, n_pantographs: int, capacity: int, ring: bool):
        self.capacity, self.ring, self.count = capacity, ring, 0
        self.data = np.zeros((capacity, n_pantographs, len(self.FIELDS)))

    def next_row(self) -> np.ndarray:
        """The (pantographs x fields) block the next step fills; count it with ``count += 1``."""
        if self.count >= self.capacity and not self.ring:
            grown = np.zeros((2 * self.capacity,) + self.data.shape[1:])
            grown[:self.capacity] = self.data
            self.data, self.capacity = grown, 2 * self.capacity
        return self.data[self.count % self.capacity]

    def arrays(self, k: int) -> dict[str, np.ndarray]:
        n = min(self.count, self.capacity)
        if self.ring and self.count > self.capacity:
            order = np.roll(np.arange(self.capacity), -(self.count % self.capacity))
        else:
            order = np.arange(n)
        return {name: self.data[order, k, i] for i, name in enumerate(self.FIELDS)}
