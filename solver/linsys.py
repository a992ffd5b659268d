"""Sparse symmetric position systems with a pattern fixed once per grid size.

The Schur complement of the web energy (see :mod:`solver.optimize`) is a
3|V| x 3|V| symmetric positive definite matrix whose block pattern is that of
the vertex stencils: every interior vertex couples its 7 stencil vertices
pairwise, and fairness couples neighbours along each family. The pattern does
not change between iterations, so the storage, the scatter indices and the
ordering are computed once, and every iteration assembles straight into the
final storage with ``np.bincount``.

Back ends (:func:`make_system` picks one):

* :class:`BandedSystem`: LAPACK banded Cholesky (``scipy.linalg.cholesky_banded``)
  in grid order along the shorter side, for webs whose band is narrow
  (a regular grid has bandwidth about 3 (2 min(m, n) + 3)); the fastest while
  min(m, n) is at most about 64. :class:`CompactBandedSystem` runs the same
  factorization behind the compact storage below (cheaper assembly).
* :class:`MultifrontalSystem`: geometric nested dissection of the grid
  (separators as wide as the couplings reach: two grid lines for the web
  energy, one for the isometric system) and a supernodal multifrontal
  Cholesky with dense fronts (LAPACK ``potrf``, BLAS ``trsm`` / ``syrk``);
  all structure is built once, an iteration gathers values into the fronts
  and factorizes them.
  The fastest for wide webs (200 x 200: about 1.5 s against 12-16 s for SuperLU).
* :class:`SuperLUSystem`: SuperLU with a symmetric minimum-degree ordering
  (``MMD_AT_PLUS_A``, no pivoting), and :class:`NDSuperLUSystem`, SuperLU on
  the nested-dissection ordering; kept for comparison and as fallbacks.

The banded and SuperLU back ends keep a dense band / the full symmetric CSC
pattern; the nested-dissection back ends keep a compact storage of the lower
3 x 3 blocks only (9 slots per block), which is also cheaper to assemble.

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

    #: solves with the factor of the last :meth:`solve` (set by ``solve``).
    #: It must not refer to the system itself: a reference cycle kept every
    #: round's system and factor (hundreds of MB at 100 x 100) alive until the
    #: garbage collector happened to run.
    _again = None

    def solve_again(self, rhs: np.ndarray) -> np.ndarray:
        """Solve with the matrix of the last :meth:`solve` for another
        right-hand side (3N,), reusing its factor: only the triangular solves
        (a second step direction, e.g. the LM geodesic acceleration)."""
        if self._again is None:
            raise RuntimeError("solve_again before any solve")
        return self._again(np.asarray(rhs, float))


class BandedSystem(_Base):
    """Lower banded storage ``ab[i - j, j] = A[i, j]`` in a grid ordering.

    m, n: grid size; the ordering (:func:`band_order`) runs along the shorter
    side so the bandwidth is set by min(m, n). ``pairs``: coupled vertex
    pairs (to size the band).
    """

    def __init__(self, m: int, n: int, pairs):
        self.N = m * n
        self.order = band_order(m, n, pairs)  # vertex -> position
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
        self._again = None
        c = sla.cholesky_banded(ab, lower=True, check_finite=False)
        ndof = self.ndof

        def again(rhs):
            b = np.empty(ndof)
            b[perm] = rhs
            return sla.cho_solve_banded((c, True), b, check_finite=False)[perm]

        self._again = again
        return again(rhs)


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
        self._again = None
        A = sp.csc_matrix((data[: self.size], self.indices, self.indptr),
                          shape=(self.ndof, self.ndof))
        try:
            lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                           options=dict(SymmetricMode=True))
        except RuntimeError as e:  # exactly singular
            raise np.linalg.LinAlgError(str(e)) from None
        # no pivoting on a symmetric matrix: the pivots are those of L D L^T
        if not np.all(lu.U.diagonal() > 0):
            raise np.linalg.LinAlgError("matrix is not positive definite")
        self._again = lu.solve
        return lu.solve(np.asarray(rhs, float))


# ---------------------------------------------------------------------------
# Nested dissection + multifrontal Cholesky with dense fronts
# ---------------------------------------------------------------------------

def grid_nested_dissection(m: int, n: int, leaf: int = 64, width: int = 2):
    """Geometric nested dissection of the m x n vertex grid.

    Regions are bisected across their longer side by separators ``width``
    grid lines wide: the reach of the couplings (the web energy's stencil
    couples vertices up to two rows / columns apart, so it needs 2; the
    isometric system with majorized fairness couples only neighbours, 1).
    Regions of at most ``leaf`` vertices stay whole. Returns ``(nodes,
    parent)``: the vertex sets of the supernodes in postorder (children
    before parents) and each node's parent (-1 for roots).
    Separator vertices run along the strip first, across it second, so the
    part of a strip next to a sub-region is one contiguous run.
    """
    nodes, parent = [], []

    def rec(r0, r1, c0, c1):
        h, w = r1 - r0, c1 - c0
        if h <= 0 or w <= 0:
            return None
        if h * w <= leaf or max(h, w) <= width:
            r, c = np.meshgrid(np.arange(r0, r1), np.arange(c0, c1), indexing="ij")
            nodes.append((r * n + c).ravel())
            parent.append(-1)
            return len(nodes) - 1
        if h >= w:
            s = r0 + (h - width) // 2
            kids = (rec(r0, s, c0, c1), rec(s + width, r1, c0, c1))
            c, r = np.meshgrid(np.arange(c0, c1), np.arange(s, s + width), indexing="ij")
        else:
            s = c0 + (w - width) // 2
            kids = (rec(r0, r1, c0, s), rec(r0, r1, s + width, c1))
            r, c = np.meshgrid(np.arange(r0, r1), np.arange(s, s + width), indexing="ij")
        nodes.append((r * n + c).ravel())
        parent.append(-1)
        me = len(nodes) - 1
        for k in kids:
            if k is not None:
                parent[k] = me
        return me

    rec(0, m, 0, n)
    return nodes, np.array(parent, dtype=np.int64)


def _runs(r: np.ndarray):
    """Maximal runs of consecutive values in the increasing int array r:
    (source start, destination start, length) triples."""
    if r.size == 0:
        return []
    cut = np.flatnonzero(np.diff(r) != 1) + 1
    s = np.concatenate([[0], cut])
    e = np.concatenate([cut, [r.size]])
    return [(int(a), int(r[a]), int(b - a)) for a, b in zip(s, e)]


class _VertexPattern:
    """Symmetric vertex-level pattern in a vertex ordering, lower blocks kept
    (block (pu, pv) with pu >= pv in positions), sorted column-major."""

    def __init__(self, N, pairs, pos):
        a, b = (np.asarray(x, np.int64).ravel() for x in pairs)
        pa, pb = pos[a], pos[b]
        hi = np.concatenate([np.maximum(pa, pb), np.arange(N)])
        lo = np.concatenate([np.minimum(pa, pb), np.arange(N)])
        self.key = np.unique(lo * N + hi)  # column-major: key = pv * N + pu
        self.pv, self.pu = np.divmod(self.key, N)
        self.N = N

    def lookup(self, pu, pv):
        """Block id of (pu, pv) (positions, pu >= pv), -1 if absent."""
        key = pv * self.N + pu
        i = np.searchsorted(self.key, key)
        i = np.minimum(i, self.key.size - 1)
        return np.where(self.key[i] == key, i, -1)


class _BlockStorage(_Base):
    """Compact storage: 9 consecutive slots per lower block (pu >= pv) of the
    vertex pattern in the ordering ``pos`` (vertex -> position); in diagonal
    blocks only the lower entries are used."""

    def _init_storage(self, m, n, pairs, pos):
        self.N = m * n
        self.ndof = 3 * self.N
        self.pos = np.asarray(pos, np.int64)
        self.pat = _VertexPattern(self.N, pairs, self.pos)
        self.size = 9 * self.pat.key.size
        inv = np.empty(self.N, np.int64)
        inv[self.pos] = np.arange(self.N)
        self.pdof = (3 * inv[:, None] + np.arange(3)).ravel()  # position dof -> dof

    def _index(self, pu, pv, k, l):
        lower = pu >= pv
        blk = self.pat.lookup(np.where(lower, pu, pv), np.where(lower, pv, pu))
        ok = lower & (blk >= 0) & ((pu != pv) | (k >= l))
        return np.where(ok, 9 * blk + 3 * k + l, self.size)

    def block_index(self, U, V):
        pu = self.pos[np.asarray(U)]
        pv = self.pos[np.asarray(V)]
        lower = pu >= pv
        blk = self.pat.lookup(np.where(lower, pu, pv), np.where(lower, pv, pu))
        ok = lower & (blk >= 0)
        k = np.arange(3)
        out = 9 * blk[..., None, None] + (3 * k[:, None] + k[None, :])
        out[~ok] = self.size
        diag = ok & (pu == pv)
        out[diag] = np.where(k[:, None] < k[None, :], self.size, out[diag])
        return out

    def entry_index(self, I, J):
        vi, ki = np.divmod(np.asarray(I, np.int64), 3)
        vj, kj = np.divmod(np.asarray(J, np.int64), 3)
        return self._index(self.pos[vi], self.pos[vj], ki, kj)

    def _symmetric_entries(self):
        """Every entry of the full symmetric matrix as (I, J, slot), I and J
        in position-dof order: the stored lower entries and their mirrors."""
        pat = self.pat
        k = np.arange(3)
        I = (3 * pat.pu[:, None, None] + k[:, None] + 0 * k).reshape(-1)
        J = (3 * pat.pv[:, None, None] + 0 * k[:, None] + k).reshape(-1)
        slot = np.arange(self.size)
        keep = ~((pat.pu == pat.pv)[:, None, None] & (k[:, None] < k[None, :])).reshape(-1)
        I, J, slot = I[keep], J[keep], slot[keep]
        off = I != J
        return (np.concatenate([I, J[off]]), np.concatenate([J, I[off]]),
                np.concatenate([slot, slot[off]]))

    def csr(self, data: np.ndarray) -> sp.csr_matrix:
        """The stored matrix as a full symmetric CSR matrix in dof order (3N x 3N),
        for products with it and checks (the tests' model of the isometric
        step; the solver's own PCG needs only the factor); the structure is
        built at the first call, later calls only gather ``data``."""
        if getattr(self, "_csr_src", None) is None:
            I, J, slot = self._symmetric_entries()
            I, J = self.pdof[I], self.pdof[J]
            o = np.lexsort((J, I))
            self._csr_src = slot[o]
            self._csr_indices = J[o].astype(np.int32)
            self._csr_indptr = np.searchsorted(I[o], np.arange(self.ndof + 1)).astype(np.int32)
        return sp.csr_matrix((data[self._csr_src], self._csr_indices, self._csr_indptr),
                             shape=(self.ndof, self.ndof))


def band_order(m: int, n: int, pairs) -> np.ndarray:
    """The grid ordering (vertex -> position) with the narrowest band for the
    coupled vertex ``pairs``: rows or columns, each in either direction.

    The web's stencil is skewed by its diagonal (W runs (r, c) -> (r+1, c+1)),
    so the couplings two rows apart reach columns c .. c+2 but not c-2: run
    the columns backwards and the widest coupling spans 2n instead of
    2n + 2 positions (a band of 218 instead of 224 at 42 x 36, 5 % less
    factorization work)."""
    v = np.arange(m * n)
    r, c = v // n, v % n
    a, b = (np.asarray(x, np.int64).ravel() for x in pairs)
    best, width = None, None
    for order in (r * n + c, r * n + (n - 1 - c), c * m + r, c * m + (m - 1 - r)):
        w = int(np.abs(order[a] - order[b]).max()) if a.size else 0
        if width is None or w < width:
            best, width = order, w
    return best


class CompactBandedSystem(_BlockStorage):
    """:class:`BandedSystem`'s banded Cholesky behind the compact block storage.

    The caller assembles into 9 slots per lower vertex block (a few times
    smaller than the dense band, so ``np.bincount`` and the updates of
    ``data`` are cheaper); :meth:`solve` scatters the slots into a persistent
    LAPACK band array (grid order along the shorter side) and factorizes it.
    """

    def __init__(self, m: int, n: int, pairs):
        self._init_storage(m, n, pairs, band_order(m, n, pairs))
        pat = self.pat
        dv = int((pat.pu - pat.pv).max()) if pat.key.size else 0
        self.bw = 3 * dv + 2
        k = np.arange(3)
        i = 3 * pat.pu[:, None, None] + k[:, None] + 0 * k  # (blocks, 3, 3)
        j = 3 * pat.pv[:, None, None] + 0 * k[:, None] + k
        slot = np.arange(self.size).reshape(-1, 3, 3)
        keep = i >= j
        self.src = slot[keep]
        self.bpos = ((i - j) + (self.bw + 1) * j)[keep]  # Fortran order: no copy in LAPACK
        self._ab = None

    def solve(self, data, rhs):
        if self._ab is None:
            self._ab = np.zeros((self.bw + 1) * self.ndof)
        ab = self._ab
        ab.fill(0.0)
        ab[self.bpos] = data[self.src]
        self._again = None
        c = sla.cholesky_banded(ab.reshape(self.bw + 1, self.ndof, order="F"), lower=True,
                                overwrite_ab=True, check_finite=False)
        pdof = self.pdof

        def again(rhs):
            # c lives in the persistent band array until the next solve
            y = sla.cho_solve_banded((c, True), rhs[pdof], overwrite_b=True,
                                     check_finite=False)
            x = np.empty_like(y)
            x[pdof] = y
            return x

        self._again = again
        return again(np.asarray(rhs, float))


def pattern_reach(n: int, pairs) -> int:
    """How many grid lines apart the coupled vertex ``pairs`` of a grid with
    n columns reach (the larger of the row and the column distance; 1 if
    none), the separator width the nested dissection needs."""
    a, b = (np.asarray(x, np.int64).ravel() for x in pairs)
    if a.size == 0:
        return 1
    ra, ca = np.divmod(a, n)
    rb, cb = np.divmod(b, n)
    return max(1, int(max(np.abs(ra - rb).max(), np.abs(ca - cb).max())))


def _nd_positions(m: int, n: int, leaf: int, width: int = 2):
    """Nested-dissection nodes and parents of an m x n grid, and the
    position of every vertex in the elimination order (N,)."""
    nodes, parent = grid_nested_dissection(m, n, leaf, width)
    pos = np.empty(m * n, np.int64)
    pos[np.concatenate(nodes)] = np.arange(m * n)
    return nodes, parent, pos


class MultifrontalSystem(_BlockStorage):
    """Supernodal multifrontal Cholesky with dense fronts, nested-dissection
    ordering of the grid (:func:`grid_nested_dissection`).

    All structure (supernodes, their row structures, where every stored entry
    lands in its front, the extend-add runs of every child into its parent)
    is computed once here; :meth:`solve` only gathers values into the fronts
    and runs LAPACK ``potrf`` / BLAS ``trsm`` / ``syrk`` per front, then two
    triangular sweeps.
    """

    def __init__(self, m: int, n: int, pairs, leaf: int | None = None):
        # separators as wide as the couplings reach: 1 or 2 grid lines
        # (patterns that reach further are rejected below)
        width = min(pattern_reach(n, pairs), 2)
        nodes, parent, pos = _nd_positions(m, n, 48 if leaf is None else leaf, width)
        self._init_storage(m, n, pairs, pos)
        N = m * n
        pat = self.pat
        nn = len(nodes)
        sizes = np.array([len(v) for v in nodes], np.int64)
        end = np.cumsum(sizes)
        start = end - sizes
        self.nnode = nn
        self.parent = parent
        # vertex-level adjacency in position space (both directions), CSR
        A = sp.csr_matrix((np.ones(pat.key.size), (pat.pv, pat.pu)), shape=(N, N))
        A = (A + A.T).tocsr()
        A.sort_indices()
        children = [[] for _ in range(nn)]
        for c in range(nn):
            if parent[c] >= 0:
                children[parent[c]].append(c)
        # every coupling must join a node to one of its ancestors (a node's
        # subtree is the node range [lo, s] in postorder)
        lo = np.arange(nn)
        for c in range(nn):
            if parent[c] >= 0:
                lo[parent[c]] = min(lo[parent[c]], lo[c])
        node_of = np.repeat(np.arange(nn), sizes)
        t, u = node_of[pat.pu], node_of[pat.pv]
        if np.any((u < lo[t]) | (u > t)):
            raise ValueError("the pattern couples vertices that the grid dissection "
                             "separates (couplings must stay within two rows / columns)")
        struct = [None] * nn
        for s in range(nn):
            st, en = start[s], end[s]
            nb = A.indices[A.indptr[st]:A.indptr[en]]
            parts = [nb[nb >= en]] + [struct[c][struct[c] >= en] for c in children[s]]
            struct[s] = np.unique(np.concatenate(parts)).astype(np.int64)
        # dof-level front layout: pivots 3*(pos - st) + k, then boundary
        self.k = 3 * sizes
        self.b = np.array([3 * len(x) for x in struct], np.int64)
        self.p0 = 3 * start
        self.bnd = [(3 * x[:, None] + np.arange(3)).ravel() for x in struct]
        # gather maps: stored block entries into F11 (pivot x pivot) and F21
        blk_lo = np.searchsorted(pat.pv, start)
        blk_hi = np.searchsorted(pat.pv, end)
        kk, ll = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
        kk, ll = kk.ravel(), ll.ravel()
        src_all, self.g11, self.g21, self.goff = [], [], [], [0]
        for s in range(nn):
            st, en = start[s], end[s]
            K, B = self.k[s], self.b[s]
            bid = np.arange(blk_lo[s], blk_hi[s])
            pu, pv = pat.pu[bid], pat.pv[bid]
            slot = 9 * bid[:, None] + 3 * kk + ll  # (nb, 9)
            col = 3 * (pv - st)[:, None] + ll
            inside = pu < en
            # pivot block: lower entries only
            i_in = 3 * (pu[inside] - st)[:, None] + kk
            c_in = col[inside]
            low = i_in >= c_in
            s11 = slot[inside][low]
            f11 = (i_in + K * c_in)[low]
            j = np.searchsorted(struct[s], pu[~inside])
            i_out = 3 * j[:, None] + kk
            s21 = slot[~inside].ravel()
            f21 = (i_out + B * col[~inside]).ravel()
            src_all += [s11, s21]
            self.g11.append(f11)
            self.g21.append(f21)
            self.goff.append(self.goff[-1] + s11.size + s21.size)
        self.src = np.concatenate(src_all)
        # extend-add runs of each child into its parent's F11 / F21 / F22
        self.children = children
        self.ea = [None] * nn
        for c in range(nn):
            p = parent[c]
            if p < 0:
                continue
            sc = struct[c]
            inp = sc < end[p]
            rel = np.where(inp, sc - start[p], 0)
            rel[~inp] = np.searchsorted(struct[p], sc[~inp])
            q = 3 * int(inp.sum())  # child boundary dofs landing in parent pivots
            dof = (3 * rel[:, None] + np.arange(3)).ravel()
            rp = _runs(dof[:q])
            rb = _runs(dof[q:])
            rb = [(a + q, d, L) for a, d, L in rb]
            self.ea[c] = (q, dof[:q], dof[q:], rp, rb)
        # the child covering most of a parent's F22 initializes it by copy; the
        # rest of F22 is zeroed (gaps: the complement of its runs)
        self.first = [None] * nn
        for p in range(nn):
            B = int(self.b[p])
            if not B or not children[p]:
                continue
            c = max(children[p], key=lambda c: self.ea[c][2].size)
            ib = self.ea[c][2]
            if ib.size == 0:
                continue
            cover = np.zeros(B, bool)
            cover[ib] = True
            gaps = _runs(np.flatnonzero(~cover))
            self.first[p] = (c, [(d, d + L) for _, d, L in gaps])
        # persistent factor storage: F11 (K x K) then F21 (B x K) of every
        # node, Fortran order; the stored entries land at fixed places
        sz = self.k * self.k + self.b * self.k
        self.off = np.concatenate([[0], np.cumsum(sz)])
        self.gpos = np.concatenate(
            [np.concatenate([self.off[s] + self.g11[s],
                             self.off[s] + self.k[s] * self.k[s] + self.g21[s]])
             for s in range(nn)])
        del self.g11, self.g21, self.goff
        self._buf = None   # allocated at the first factorization
        self._pool = []    # reusable update-matrix buffers
        self.L = None

    # ------------------------------------------------------------ numerics
    @staticmethod
    def _add_lower(F, U, rows, cols, diag):
        """F[d_i, d_j] += U[s_i, s_j] over run pairs (lower part only)."""
        for i, (sa, da, La) in enumerate(rows):
            for sb, db, Lb in (rows[: i] if diag else cols):
                F[da:da + La, db:db + Lb] += U[sa:sa + La, sb:sb + Lb]
            if diag:  # the diagonal run block: whole, or its lower trapezoids
                w = La if La < 384 else La // 4 if La < 1024 else La // 8
                for j in range(0, La, w):
                    e = min(j + w, La)
                    F[da + j:da + La, da + j:da + e] += U[sa + j:sa + La, sa + j:sa + e]

    def _extend_add(self, F11, F21, F22, U, ea):
        q, ip, ib, rp, rb = ea
        nrun = len(rp) + len(rb)
        if nrun * nrun * RUNCOST < U.size:  # few contiguous runs: slice adds
            add = self._add_lower
            if rp:
                add(F11, U, rp, rp, True)
            if rb:
                if rp:
                    add(F21, U, rb, rp, False)
                add(F22, U, rb, rb, True)
        else:
            if q:
                F11[np.ix_(ip, ip)] += U[:q, :q]
                if ib.size:
                    F21[np.ix_(ib, ip)] += U[q:, :q]
            if ib.size:
                F22[np.ix_(ib, ib)] += U[q:, q:]

    def _take(self, n):
        pool = self._pool
        best = -1
        for i, a in enumerate(pool):
            if a.size >= n and (best < 0 or a.size < pool[best].size):
                best = i
        return pool.pop(best) if best >= 0 else np.zeros(n)

    def factor(self, data):
        """Numerical factorization of the stored matrix ``data`` (length >= size)."""
        potrf, trsm, syrk = _LAPACK()
        if self._buf is None:
            self._buf = np.empty(int(self.off[-1]))
        buf = self._buf
        buf.fill(0.0)
        buf[self.gpos] = data[self.src]
        L = [None] * self.nnode
        upd = {}
        for s in range(self.nnode):
            K, B = int(self.k[s]), int(self.b[s])
            o = int(self.off[s])
            F11 = buf[o:o + K * K].reshape(K, K, order="F")
            F21 = buf[o + K * K:o + K * K + B * K].reshape(B, K, order="F")
            first = None
            if B:
                w22 = self._take(B * B)
                F22 = w22[:B * B].reshape(B, B, order="F")
                first = self.first[s] if COPY_FIRST else None
                if first is not None:
                    nr = len(self.ea[first[0]][4])
                    if nr * nr * RUNCOST >= upd[first[0]][1].size:
                        first = None  # scattered: plain zero + add
                if first is None:
                    F22.fill(0.0)
                else:
                    c, gaps = first
                    rb = self.ea[c][4]
                    U = upd[c][1]
                    for a, e in gaps:
                        F22[:, a:e] = 0.0
                    for sb, db, Lb in rb:
                        for a, e in gaps:
                            F22[a:e, db:db + Lb] = 0.0
                        for sa, da, La in rb:
                            F22[da:da + La, db:db + Lb] = U[sa:sa + La, sb:sb + Lb]
            for c in self.children[s]:
                wc, U = upd.pop(c)
                if first is not None and c == first[0]:
                    q, ip, _, rp, rb = self.ea[c]
                    if rp:
                        self._add_lower(F11, U, rp, rp, True)
                        self._add_lower(F21, U, rb, rp, False)
                else:
                    self._extend_add(F11, F21, F22 if B else None, U, self.ea[c])
                self._pool.append(wc)
            L11, info = potrf(F11, lower=1, overwrite_a=1, clean=0)
            if info != 0:
                for wc, _ in upd.values():
                    self._pool.append(wc)
                if B:
                    self._pool.append(w22)
                self.L = None
                raise np.linalg.LinAlgError(
                    "matrix is not positive definite" if info > 0 else f"dpotrf info {info}")
            if B:
                L21 = trsm(1.0, L11, F21, side=1, lower=1, trans_a=1, overwrite_b=1)
                U = syrk(-1.0, L21, beta=1.0, c=F22, trans=0, lower=1, overwrite_c=1)
                upd[s] = (w22, U)
            else:
                L21 = None
            L[s] = (L11, L21)
        self.L = L
        return L

    def solve_factored(self, rhs):
        trsv = sla.get_blas_funcs("trsv", dtype=np.float64)
        y = np.asarray(rhs, float)[self.pdof]
        L = self.L
        for s in range(self.nnode):
            a, e = self.p0[s], self.p0[s] + self.k[s]
            L11, L21 = L[s]
            ys = trsv(L11, y[a:e], lower=1)
            y[a:e] = ys
            if L21 is not None:
                y[self.bnd[s]] -= L21 @ ys
        for s in range(self.nnode - 1, -1, -1):
            a, e = self.p0[s], self.p0[s] + self.k[s]
            L11, L21 = L[s]
            xs = y[a:e]
            if L21 is not None:
                xs = xs - L21.T @ y[self.bnd[s]]
            y[a:e] = trsv(L11, xs, lower=1, trans=1)
        x = np.empty_like(y)
        x[self.pdof] = y
        return x

    def solve(self, data, rhs):
        self._factored = False
        self.factor(data)
        self._factored = True
        return self.solve_factored(rhs)

    _factored = False

    def solve_again(self, rhs):
        # not a stored bound method: that is a reference cycle
        if not self._factored:
            raise RuntimeError("solve_again before any solve")
        return self.solve_factored(np.asarray(rhs, float))


_LAPACK_CACHE = []
#: extend-add by slices over contiguous runs when (number of runs)^2 * RUNCOST
#: < entries of the update matrix, else by fancy indexing (np.ix_)
RUNCOST = 100.0
#: initialize each F22 by copying its largest child's update (and zeroing the
#: gaps) instead of zero-fill + add: about 5 % faster at 200 x 200
COPY_FIRST = True


def _LAPACK():
    if not _LAPACK_CACHE:
        from scipy.linalg import blas, lapack
        _LAPACK_CACHE.append((lapack.dpotrf, blas.dtrsm, blas.dsyrk))
    return _LAPACK_CACHE[0]


class NDSuperLUSystem(_BlockStorage):
    """SuperLU (no pivoting, natural order) on the matrix permuted by the
    grid nested-dissection ordering; same compact storage as
    :class:`MultifrontalSystem`. Kept for comparison."""

    def __init__(self, m: int, n: int, pairs, leaf: int = 48):
        _, _, pos = _nd_positions(m, n, leaf)
        self._init_storage(m, n, pairs, pos)
        I2, J2, s2 = self._symmetric_entries()  # full symmetric CSC
        o = np.lexsort((I2, J2))
        self.rows, self.src = I2[o], s2[o]
        self.indptr = np.searchsorted(J2[o], np.arange(self.ndof + 1))

    def solve(self, data, rhs):
        self._again = None
        A = sp.csc_matrix((data[self.src], self.rows, self.indptr), shape=(self.ndof, self.ndof))
        try:
            lu = spla.splu(A, permc_spec="NATURAL", diag_pivot_thresh=0.0,
                           options=dict(SymmetricMode=True))
        except RuntimeError as e:  # exactly singular
            raise np.linalg.LinAlgError(str(e)) from None
        if np.any(lu.U.diagonal() <= 0):
            raise np.linalg.LinAlgError("matrix is not positive definite")

        pdof = self.pdof

        def again(rhs):
            y = lu.solve(rhs[pdof])
            x = np.empty_like(y)
            x[pdof] = y
            return x

        self._again = again
        return again(np.asarray(rhs, float))


#: ``make_system(backend="auto")`` keeps the (compact) banded solver while the
#: shorter grid side s is at most BANDED_MAX_SIDE, or, for elongated webs (long
#: side L), at most min(BANDED_MAX_SIDE_LONG, BANDED_MAX_SIDE + 12 (L / s - 1)).
#: Measured factor + solve, 1 BLAS thread (banded vs multifrontal): 64x64 72 vs
#: 82 ms, 72x72 112 vs 104 ms, 80x80 149 vs 124 ms, 150x64 165 vs 218 ms,
#: 300x56 272 vs 468 ms, 200x80 409 vs 425 ms, 200x96 827 vs 836 ms,
#: 300x100 1071 vs 897 ms.
BANDED_MAX_SIDE = 64
BANDED_MAX_SIDE_LONG = 96


def auto_backend(m: int, n: int) -> str:
    """The back end ``make_system(backend="auto")`` uses for an m x n web."""
    s, L = min(m, n), max(m, n)
    limit = min(BANDED_MAX_SIDE_LONG, BANDED_MAX_SIDE + 12.0 * (L / max(s, 1) - 1.0))
    return "compact-banded" if s <= max(BANDED_MAX_SIDE, limit) else "multifrontal"


def make_system(m: int, n: int, pairs, backend: str = "auto"):
    """Build the linear system of an m x n web.

    backend: ``"banded"`` (:class:`BandedSystem`, dense band storage),
    ``"compact-banded"`` (:class:`CompactBandedSystem`), ``"multifrontal"``
    (:class:`MultifrontalSystem`), ``"superlu"`` (:class:`SuperLUSystem`),
    ``"ndsuperlu"`` (:class:`NDSuperLUSystem`), or ``"auto"``
    (:func:`auto_backend`: compact banded for narrow webs, multifrontal for
    wide ones; SuperLU if the pattern reaches beyond the 2-ring of the grid).

    pairs: ``(a, b)``, two int arrays of the same length of flat vertex ids
    (i = r n + c) coupled in the normal equations, as :func:`stencil_pairs`
    returns them.
    """
    if backend == "auto":
        backend = auto_backend(m, n)
        if backend == "multifrontal":
            try:
                return MultifrontalSystem(m, n, pairs)
            except ValueError:  # couplings across the dissection's separators
                return SuperLUSystem(m, n, pairs)
    if backend == "banded":
        return BandedSystem(m, n, pairs)
    if backend == "superlu":
        return SuperLUSystem(m, n, pairs)
    if backend == "multifrontal":
        return MultifrontalSystem(m, n, pairs)
    if backend == "compact-banded":
        return CompactBandedSystem(m, n, pairs)
    if backend == "ndsuperlu":
        return NDSuperLUSystem(m, n, pairs)
    raise ValueError(f"unknown linear solver back end {backend!r}")
