"""Symmetric banded matrices: assembly from element contributions, Cholesky
factors, and solves on a local window.

The catenary's unknowns are ordered by position along the line, so every
matrix is banded (half-bandwidth 7 with two wires on one node grid). Upper
LAPACK storage: ``ab[kd + i - j, j] = A[i, j]`` for ``i <= j``.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.linalg import cholesky_banded
from scipy.linalg.lapack import dpbtrf, dpbtrs


class SparseAssembler:
    """Collects (row, col, value) triplets; duplicates add up."""

    def __init__(self, n: int):
        self.n = n
        self.rows: list[np.ndarray] = []
        self.cols: list[np.ndarray] = []
        self.vals: list[np.ndarray] = []

    def add_block(self, dofs, block) -> None:
        dofs = np.asarray(dofs)
        block = np.asarray(block, dtype=float)
        r, c = np.meshgrid(dofs, dofs, indexing="ij")
        self.rows.append(r.ravel())
        self.cols.append(c.ravel())
        self.vals.append(block.ravel())

    def add_blocks(self, dofs, blocks) -> None:
        """dofs: (n_el, k) indices, blocks: (n_el, k, k) or (k, k) for all."""
        dofs = np.asarray(dofs)
        blocks = np.broadcast_to(np.asarray(blocks, dtype=float), (dofs.shape[0],) + (dofs.shape[1],) * 2)
        k = dofs.shape[1]
        self.rows.append(np.repeat(dofs, k, axis=1).ravel())
        self.cols.append(np.tile(dofs, (1, k)).ravel())
        self.vals.append(blocks.reshape(dofs.shape[0], -1).ravel())

    def add_diagonal(self, dofs, values) -> None:
        dofs = np.atleast_1d(np.asarray(dofs))
        self.rows.append(dofs)
        self.cols.append(dofs)
        self.vals.append(np.broadcast_to(np.asarray(values, dtype=float), dofs.shape).copy())

    def tocsr(self) -> sp.csr_matrix:
        if not self.rows:
            return sp.csr_matrix((self.n, self.n))
        m = sp.coo_matrix((np.concatenate(self.vals), (np.concatenate(self.rows), np.concatenate(self.cols))),
                          shape=(self.n, self.n))
        return m.tocsr()


def half_bandwidth(a: sp.spmatrix) -> int:
    coo = a.tocoo()
    return int(np.max(np.abs(coo.row - coo.col))) if coo.nnz else 0


def to_upper_banded(a: sp.spmatrix, kd: int) -> np.ndarray:
    coo = sp.triu(a).tocoo()
    if coo.nnz and np.max(coo.col - coo.row) > kd:
        raise ValueError("matrix is wider than the requested band")
    ab = np.zeros((kd + 1, a.shape[0]))
    np.add.at(ab, (kd + coo.row - coo.col, coo.col), coo.data)
    return ab


class BandedSPD:
    """A symmetric positive definite banded matrix with its Cholesky factor."""

    def __init__(self, a: sp.spmatrix, kd: int | None = None):
        self.matrix = a.tocsr()
        self.kd = half_bandwidth(a) if kd is None else kd
        self.ab = to_upper_banded(a, self.kd)
        self.factor = np.asfortranarray(cholesky_banded(self.ab))

    @property
    def n(self) -> int:
        return self.ab.shape[1]

    def solve(self, b: np.ndarray, overwrite: bool = False) -> np.ndarray:
        """A^-1 b: one LAPACK banded triangular solve pair (dpbtrs), no checks."""
        x, info = dpbtrs(self.factor, b, overwrite_b=overwrite)
        if info != 0:
            raise np.linalg.LinAlgError(f"dpbtrs failed (info={info})")
        return x

    def local_factor(self, start: int, stop: int) -> np.ndarray:
        """Cholesky factor of the principal sub-matrix rows/cols start:stop
        (the system with zero displacement imposed outside the window)."""
        ab = np.array(self.ab[:, start:stop], order="F")
        for j in range(min(self.kd, ab.shape[1])):
            ab[: self.kd - j, j] = 0.0  # entries coupling to rows before the window
        c, info = dpbtrf(ab, overwrite_ab=True)
        if info != 0:
            raise np.linalg.LinAlgError(f"dpbtrf failed on a local window (info={info})")
        return c

    def local_solve(self, start: int, stop: int, rhs: np.ndarray) -> np.ndarray:
        x, info = dpbtrs(self.local_factor(start, stop), rhs)
        if info != 0:
            raise np.linalg.LinAlgError(f"dpbtrs failed on a local window (info={info})")
        return x
