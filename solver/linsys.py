"""Sparse symmetric position systems with a pattern fixed once per grid size.

The Schur complement of the web energy (see :mod:`solver.optimize`) is a
3|V| x 3|V| symmetric positive definite matrix whose block pattern is that of
the vertex stencils: every interior vertex couples its 7 stencil vertices
pairwise, and fairness couples neighbours along each family. The pattern does
not change between iterations, so the storage, the scatter indices and the
ordering are computed once, and every iteration assembles straight into the
final storage with ``np.bincount``.

Two back ends:

* :class:`BandedSystem`: LAPACK banded Cholesky (``scipy.linalg.cholesky_banded``)
  in grid order along the shorter side, for webs whose band is narrow
  (a regular grid has bandwidth about 3 (2 min(m, n) + 3)).
* :class:`SuperLUSystem`: SuperLU with a symmetric minimum-degree ordering
  (``MMD_AT_PLUS_A``, no pivoting), for large webs where the band would be wide.

Degrees of freedom are vertex-major: dof ``3 v + k`` is coordinate k of vertex v.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla


def stencil_pairs(S: np.ndarray):
    """All vertex pairs (u, v) coupled within each row of S (K, s)."""
    s = S.shape[1]
    a = np.repeat(S, s, axis=1).ravel()
    b = np.tile(S, (1, s)).ravel()
    return a, b


class _Base:
    N: int  # vertices

    def block_index(self, U: np.ndarray, V: np.ndarray) -> np.ndarray:
        """Flat storage index of every entry of the 3x3 blocks (U[j], V[j]).

        U, V: int arrays of the same shape; returns shape U.shape + (3, 3),
        entries the storage does not keep map to the dummy slot ``self.size``.
        """
        U = np.asarray(U)
        V = np.asarray(V)
        k = np.arange(3)
        I = 3 * U[..., None, None] + k[:, None]
        J = 3 * V[..., None, None] + k[None, :]
        return self.entry_index(I, J)

    def diag_index(self) -> np.ndarray:
        """Storage index of every diagonal entry, in dof order (3N,)."""
        d = np.arange(3 * self.N)
        return self.entry_index(d, d)


class BandedSystem(_Base):
    """Lower banded storage ``ab[i - j, j] = A[i, j]`` in a grid ordering.

    m, n: grid size; the ordering runs along the shorter side so the
    bandwidth is set by min(m, n). ``pairs``: coupled vertex pairs (to size the band).
    """

    def __init__(self, m: int, n: int, pairs):
        self.N = m * n
        v = np.arange(self.N)
        r, c = v // n, v % n
        self.order = r * n + c if n <= m else c * m + r  # vertex -> position
        a, b = pairs
        dv = np.abs(self.order[a] - self.order[b]).max() if len(a) else 0
        self.bw = 3 * int(dv) + 2
        self.ndof = 3 * self.N
        self.size = (self.bw + 1) * self.ndof

    def block_index(self, U, V):
        # vertex-level order first: avoids a divmod over every entry
        k = np.arange(3)
        i = 3 * self.order[np.asarray(U)][..., None, None] + k[:, None]
        j = 3 * self.order[np.asarray(V)][..., None, None] + k[None, :]
        return self._flat(i, j)

    def _flat(self, i, j):
        ok = (i >= j) & (i - j <= self.bw)
        return np.where(ok, (i - j) * self.ndof + j, self.size)

    def entry_index(self, I, J):
        vi, ki = np.divmod(I, 3)
        vj, kj = np.divmod(J, 3)
        return self._flat(3 * self.order[vi] + ki, 3 * self.order[vj] + kj)

    def solve(self, data: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """Solve A x = rhs; rhs in dof order (3N,). Raises LinAlgError if A is
        not positive definite."""
        ab = data[: self.size].reshape(self.bw + 1, self.ndof)
        perm = (3 * self.order[:, None] + np.arange(3)).ravel()  # dof -> position
        b = np.empty(self.ndof)
        b[perm] = rhs
        c = sla.cholesky_banded(ab, lower=True, check_finite=False)
        x = sla.cho_solve_banded((c, True), b, check_finite=False)
        return x[perm]


class SuperLUSystem(_Base):
    """Full symmetric CSC pattern, factorized by SuperLU with a symmetric
    ordering and no pivoting (the matrix is symmetric positive definite)."""

    def __init__(self, m: int, n: int, pairs):
        self.N = m * n
        self.ndof = 3 * self.N
        a, b = pairs
        k = np.arange(3)
        I = (3 * a[:, None, None] + k[:, None] + 0 * k[None, :]).ravel()
        J = (3 * b[:, None, None] + 0 * k[:, None] + k[None, :]).ravel()
        d = np.arange(self.ndof)
        I = np.concatenate([I, d])
        J = np.concatenate([J, d])
        A = sp.csc_matrix((np.ones(I.size), (I, J)), shape=(self.ndof, self.ndof))
        A.sum_duplicates()
        A.sort_indices()
        self.indptr, self.indices = A.indptr, A.indices
        self.size = A.nnz
        self._key = self.indices.astype(np.int64) + self.ndof * np.repeat(
            np.arange(self.ndof, dtype=np.int64), np.diff(self.indptr))

    def entry_index(self, I, J):
        key = np.asarray(I, np.int64) + self.ndof * np.asarray(J, np.int64)
        pos = np.searchsorted(self._key, key)
        pos = np.minimum(pos, self.size - 1)
        return np.where(self._key[pos] == key, pos, self.size)

    def solve(self, data, rhs):
        A = sp.csc_matrix((data[: self.size], self.indices, self.indptr),
                          shape=(self.ndof, self.ndof))
        lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options=dict(SymmetricMode=True))
        return lu.solve(rhs)


def make_system(m: int, n: int, pairs, backend: str = "auto"):
    """Pick the back end: banded while its storage stays small (about
    min(m, n) <= 60), SuperLU beyond."""
    if backend == "auto":
        backend = "banded" if min(m, n) <= 60 else "superlu"
    if backend == "banded":
        return BandedSystem(m, n, pairs)
    if backend == "superlu":
        return SuperLUSystem(m, n, pairs)
    raise ValueError(f"unknown linear solver back end {backend!r}")
