"""Hermite-cubic Euler-Bernoulli beam element under axial tension (the seed's
eqs. 3-20): consistent mass, bending and tension (geometric) stiffness, and the
shape functions that carry a point load to the nodes (eqs. 26-27).

Element DOFs: (w_i, theta_i, w_j, theta_j).
"""
from __future__ import annotations

import numpy as np


def _entries(rows) -> np.ndarray:
    """A 4 x 4 matrix (or vector) whose entries are numbers or arrays of one shape: shape + (4, 4) (or + (4,))."""
    if isinstance(rows[0], (list, tuple)):
        return np.stack([_entries(row) for row in rows], axis=-2)
    return np.stack(np.broadcast_arrays(*rows), axis=-1)


# The element matrices take one length or an array of lengths (one matrix per element, stacked on the first axes):
# a model's elements are built in one call each, not in a Python loop over thousands of elements.

def mass_matrix(mass_per_length: float, length) -> np.ndarray:
    l = np.asarray(length, dtype=float)
    return (mass_per_length * l / 420.0)[..., None, None] * _entries([
        [156.0, 22.0 * l, 54.0, -13.0 * l],
        [22.0 * l, 4.0 * l * l, 13.0 * l, -3.0 * l * l],
        [54.0, 13.0 * l, 156.0, -22.0 * l],
        [-13.0 * l, -3.0 * l * l, -22.0 * l, 4.0 * l * l],
    ])


def bending_stiffness(ei: float, length) -> np.ndarray:
    l = np.asarray(length, dtype=float)
    return (ei / l ** 3)[..., None, None] * _entries([
        [12.0, 6.0 * l, -12.0, 6.0 * l],
        [6.0 * l, 4.0 * l * l, -6.0 * l, 2.0 * l * l],
        [-12.0, -6.0 * l, 12.0, -6.0 * l],
        [6.0 * l, 2.0 * l * l, -6.0 * l, 4.0 * l * l],
    ])


def tension_stiffness(tension: float, length) -> np.ndarray:
    l = np.asarray(length, dtype=float)
    return (tension / (30.0 * l))[..., None, None] * _entries([
        [36.0, 3.0 * l, -36.0, 3.0 * l],
        [3.0 * l, 4.0 * l * l, -3.0 * l, -l * l],
        [-36.0, -3.0 * l, 36.0, -3.0 * l],
        [3.0 * l, -l * l, -3.0 * l, 4.0 * l * l],
    ])


def uniform_load(q: float, length) -> np.ndarray:
    """Consistent nodal loads of a uniform line load q [N/m]."""
    l = np.asarray(length, dtype=float)
    return (q * l)[..., None] * _entries([0.5, l / 12.0, 0.5, -l / 12.0])


def shape_functions(xi, length: float) -> np.ndarray:
    """Hermite shape functions at local coordinate xi in [0, 1]; the transverse
    displacement at xi is N . (w_i, theta_i, w_j, theta_j)."""
    xi = np.asarray(xi, dtype=float)
    x2, x3 = xi * xi, xi * xi * xi
    return np.stack([1.0 - 3.0 * x2 + 2.0 * x3,
                     length * (xi - 2.0 * x2 + x3),
                     3.0 * x2 - 2.0 * x3,
                     length * (x3 - x2)], axis=-1)


def shape_values_at(x: float, x0: float, length: float) -> tuple[float, float, float, float]:
    """shape_functions() of one element at position x (clamped to the element), in plain floats: the contact point
    needs them every step, where a numpy call per value would cost more than the arithmetic."""
    xi = min(max((x - x0) / length, 0.0), 1.0)
    x2 = xi * xi
    x3 = x2 * xi
    return 1.0 - 3.0 * x2 + 2.0 * x3, length * (xi - 2.0 * x2 + x3), 3.0 * x2 - 2.0 * x3, length * (x3 - x2)


def shape_and_value_at(x: float, x0: float, length: float, nodal: list) -> tuple[np.ndarray, float]:
    """shape_values_at() as an array, and the field with the element's four nodal values ``nodal`` (w, theta,
    w, theta as floats) interpolated at x, summed in plain floats for the same reason."""
    n0, n1, n2, n3 = shape_values_at(x, x0, length)
    s0, s1, s2, s3 = nodal
    return np.array((n0, n1, n2, n3)), n0 * s0 + n1 * s1 + n2 * s2 + n3 * s3


def tensioned_beam_wave_speed(tension: float, ei: float, mass_per_length: float, omega) -> np.ndarray:
    """Phase speed of a tensioned beam (the seed's eq. 2); ei = 0 gives sqrt(T/m)."""
    omega = np.asarray(omega, dtype=float)
    a = tension / (2.0 * mass_per_length)
    return np.sqrt(a + np.sqrt(a * a + ei / mass_per_length * omega ** 2))


def tensioned_beam_wave_number(tension: float, ei: float, mass_per_length: float, omega) -> np.ndarray:
    """Wave number of a tensioned beam (the seed's eq. 1)."""
    omega = np.asarray(omega, dtype=float)
    if ei == 0.0:
        return omega * np.sqrt(mass_per_length / tension)
    a = tension / (2.0 * ei)
    return np.sqrt(-a + np.sqrt(a * a + mass_per_length / ei * omega ** 2))
