"""Per-vertex elimination of the auxiliaries in closed form (Schur complement).

The Gauss-Newton normal equations of E_c (paper Eq. 1-7, :mod:`solver.energy`)
couple the auxiliaries of an interior vertex (its normal ``n`` and one
binormal ``b_F`` per geodesic family) only to that vertex's residuals, so they
are eliminated vertex by vertex, as in bundle adjustment. This module does it
from the unit edges and the auxiliaries directly, without forming the
residual Jacobian with respect to the auxiliaries (K x R x A, mostly zeros):

* every residual that depends on positions is ``v . u`` with ``v`` an
  auxiliary (``n`` or ``b_F``) and ``u`` a unit chord or edge
  ``unit(p_plus - p_minus)``; its position gradient is ``+-g`` with
  ``g = (v - (v . u) u) / |p_plus - p_minus|`` at the two stencil slots;
* the auxiliary block of the normal matrix is an arrowhead of 3x3 blocks:
  ``H_nn = 4 n n^T + sum_{u on n} u u^T + sum_F b_F b_F^T + mu I``,
  ``H_FF = 4 b_F b_F^T + sum_{u on b_F} u u^T + n n^T + mu I`` and the only
  coupling ``H_nF = b_F n^T`` (from ``n . b_F``) has rank one, so eliminating
  the binormals changes ``H_nn`` by ``- sum_F (n^T H_FF^-1 n) b_F b_F^T``.

Outputs are the pieces :class:`solver.optimize.Solver` scatters and keeps for
the back substitution (P position residuals per vertex, A auxiliaries):
``M = Jp^T (I - Ja_p H_aa^-1 Ja_p^T) Jp`` (K, 21, 21), the reduced right-hand
side, the position and auxiliary gradients and ``zg = H_aa^-1 g_a``; the
auxiliary factors stay in the :class:`Workspace` for the auxiliaries' back
substitution (:func:`aux_step`) and second right-hand sides.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import energy as EN


@dataclass(frozen=True)
class Plan:
    """Where the position residuals of one web kind live (fixed per layout).

    keys: (P,) edge_units keys of the unit vectors u; blk: (P,) auxiliary
    block of each (0 = n, 1 + g = b of the g-th geodesic family); plus, minus:
    (P,) stencil slots of p_plus and p_minus; on_n: rows on n; on_b: per
    geodesic family, its two rows; slot_rows: per stencil slot s (7), the
    rows a touching it and the sign of their gradient there
    (Jp[a, s] = +-g_a), ((a, +-1.0), ...).
    """

    keys: tuple
    blk: np.ndarray
    plus: np.ndarray
    minus: np.ndarray
    on_n: np.ndarray
    on_b: tuple
    slot_rows: tuple


def plan(lay: EN.Layout) -> Plan:
    """The position rows of ``lay`` in the order of ``lay.pos_rows``."""
    keys, blk, plus, minus = ["cV", "cU"], [0, 0], [2, 4], [1, 3]
    for g, f in enumerate(lay.geo):
        keys += [(f, -1), (f, +1)]
        blk += [1 + g, 1 + g]
        plus += [0, EN.SLOT[(f, +1)]]
        minus += [EN.SLOT[(f, -1)], 0]
    for f in lay.asy:
        keys += [(f, -1), (f, +1)]
        blk += [0, 0]
        plus += [0, EN.SLOT[(f, +1)]]
        minus += [EN.SLOT[(f, -1)], 0]
    blk = np.array(blk)
    slot_rows = tuple(tuple((a, 1.0 if plus[a] == s else -1.0) for a in range(blk.size)
                            if s in (plus[a], minus[a])) for s in range(7))
    return Plan(tuple(keys), blk, np.array(plus), np.array(minus), np.flatnonzero(blk == 0),
                tuple(np.flatnonzero(blk == 1 + g) for g in range(len(lay.geo))), slot_rows)


class Workspace:
    """Arrays reused from call to call: a web's per-vertex blocks are
    megabytes, and fresh allocations of that size come back from the
    operating system as new pages every iteration (a measurable part of the
    assembly time). ``get(name, shape)`` returns the same array for the same
    name and shape; a new one is allocated zeroed (so one workspace can serve
    vertex ranges of two sizes without reallocating)."""

    def __init__(self):
        self._a = {}
        #: the last local_blocks call's auxiliary factors (vertex-last, see
        #: :func:`aux_solve`), its position rows' unit vectors (3, P, K) and
        #: their position gradients g (P, 3, K): the position Jacobian Jp is
        #: +-g at each row's two stencil slots (:func:`jp_mul`, :func:`jpt_mul`)
        self.factors = None
        self.units = None
        self.grads = None
        self.aux_diag_max = 0.0  # and its largest undamped auxiliary diagonal

    def get(self, name, shape):
        key = (name, tuple(shape))
        a = self._a.get(key)
        if a is None:
            a = self._a[key] = np.zeros(shape)
        return a


# Vertex-last arrays. The per-vertex algebra works on 3-vectors and 3 x 3
# blocks of K vertices; stored as (..., K), with the vertex index last, every
# NumPy operation runs one long contiguous loop per component, where the
# vertex-major (K, ..., 3) layout ran thousands of 3-long loops (batched
# 3 x 3 products): the assembly's auxiliary algebra took a third of the time.

#: The stencil slot pairs (s, t), s <= t, whose 3 x 3 blocks M_st of a vertex's
#: Schur block :func:`local_blocks` writes (M_ts = M_st^T), grouped by t.
SLOT_PAIRS = tuple((s, t) for t in range(7) for s in range(t + 1))


def _vertex_last(aux, G):
    """Per-vertex auxiliary values (K, 3 + 3G) (the auxiliaries, or a vector
    on them) as blocks (1 + G, 3, K): on n, then on each b_F."""
    return np.ascontiguousarray(aux.T).reshape(1 + G, 3, aux.shape[0])


def _mv(M, v):
    """Matrix-vector products, vertex-last: M (3, 3, ...), v (3, ...) -> (3, ...)."""
    return M[:, 0] * v[0] + M[:, 1] * v[1] + M[:, 2] * v[2]


def _position_rows(X, A3, lay: EN.Layout, pl: Plan, U=None, grads: bool = True):
    """The position residuals v . u of every interior vertex, vertex-last:
    unit vectors U (3, P, K), residuals rp (P, K) and position gradients
    g (3, P, K), g = (v - (v . u) u) / |p+ - p-| (+g at the row's slot
    ``plus``, -g at ``minus``; None unless ``grads``). A3: the auxiliaries
    as (1 + G, 3, K); U: an optional output buffer.

    The rows' vectors p+ - p- are the chords and edges of
    :func:`solver.energy.edge_units` (``pl.keys``), taken here in one gather
    from the stencil's slots instead of one per edge."""
    S = lay.S
    XT = np.ascontiguousarray(X.T)
    E = np.subtract(XT[:, S[:, pl.plus].T], XT[:, S[:, pl.minus].T], out=U)
    length = np.sqrt(E[0] * E[0] + E[1] * E[1] + E[2] * E[2])
    length = np.where(length > 0, length, 1e-300)  # as edge_units: a zero edge gives 0, not NaN
    E /= length
    U = E
    V = A3[pl.blk].transpose(1, 0, 2)  # (3, P, K): each row's auxiliary
    rp = (V * U).sum(axis=0)
    g = (V - rp * U) / length if grads else None
    return U, rp, g


def residuals(X, aux, lay: EN.Layout, pl: Plan):
    """E_c's residuals r (K, R) at (X, aux), as :func:`solver.energy.residuals`
    without Jacobians gives them (the same rows), a few times faster: the
    position rows come vertex-last in one gather (:func:`_position_rows`)."""
    _, rp, _ = _position_rows(X, _vertex_last(aux, len(lay.geo)), lay, pl, grads=False)
    r = np.empty((lay.K, lay.n_res))
    r[:, lay.pos_rows] = rp.T
    nn_row, bb_rows, nb_rows = _aux_rows(lay)
    n = aux[:, 0:3]
    r[:, nn_row] = np.einsum("kj,kj->k", n, n) - 1.0
    for g in range(len(lay.geo)):
        b = aux[:, 3 + 3 * g:6 + 3 * g]
        r[:, bb_rows[g]] = np.einsum("kj,kj->k", b, b) - 1.0
        r[:, nb_rows[g]] = np.einsum("kj,kj->k", n, b)
    return r


def _apply_inverse(factors, B, yn, yb):
    """Solve H_aa z = y with the arrowhead's factors, vertex-last: yn (3, ...,
    K) on the normal, yb (3, G, ..., K) on the binormals b_F (B (3, G, K));
    factors (Sinv (3, 3, K), Dinv (3, 3, G, K), d (3, G, K)) from
    :func:`local_blocks`. Eliminating the binormals leaves
    S z_n = y_n - sum_F b_F (d_F . y_F), d_F = D_F^-1 n (the coupling b_F n^T
    has rank one); then z_F = D_F^-1 y_F - d_F (b_F . z_n).
    Trailing dimensions between the component and the vertex index are
    right-hand sides. Returns (z_n, z_b) shaped as (yn, yb)."""
    Sinv, Dinv, d = factors
    extra = yn.ndim - 2  # right-hand-side dimensions
    ex = (slice(None), slice(None)) + (None,) * extra
    dy = (d[ex] * yb).sum(axis=0)  # (G, ..., K): d_F . y_F
    Bx = B[ex]
    zn = _mv(Sinv[(slice(None),) + ex], yn - (Bx * dy).sum(axis=1))
    Dx = Dinv[(slice(None),) + ex]
    zb = _mv(Dx, yb) - d[ex] * (Bx * zn[:, None]).sum(axis=0)
    return zn, zb


def local_blocks(X, aux, lay: EN.Layout, pl: Plan, mu: float, out, ws: Workspace,
                 scratch: Workspace | None = None):
    """Schur-reduced blocks of the interior vertices of ``lay``.

    X: (N, 3) positions; aux: (K, A) auxiliaries; mu: auxiliary damping;
    ws: this vertex range's :class:`Workspace`; scratch: one for the
    temporaries, which vertex ranges of the same size can share (default ws).

    Keeps in ``ws`` what the back substitution and second right-hand sides
    need (``factors``, ``units``, ``grads``: the position Jacobian) and the
    largest undamped auxiliary diagonal (``aux_diag_max``).

    Writes into ``out`` = (M (28, 3, 3, K), rhs (K, 21), gp (K, 21), ga (K, A),
    zg (K, A)): M the vertex's share of the reduced system Jp^T W Jp,
    W = I - Ja_p H_aa^-1 Ja_p^T, as its 3 x 3 blocks M_st between stencil slots
    s <= t (:data:`SLOT_PAIRS`; vertex-last), rhs = -Jp^T (rp - Ja_p zg), gp = Jp^T rp
    and ga = Ja^T r the gradients (halved), and zg = H_aa^-1 g_a, so that the
    auxiliary step is da = -(zg + H_aa^-1 Ja_p^T (Jp dp)) (:func:`aux_step`).
    Local dofs (21) are stencil slot-major: 3 s + coordinate.
    Raises LinAlgError if an auxiliary block is singular.

    The per-vertex algebra is vertex-last (see :func:`_vertex_last`), the
    G geodesic families batched together; W (P x P) is written out from the
    arrowhead's inverse instead of solving for P right-hand sides, and M
    from the rows' gradients at their two slots (Jp has 6 of 21 entries
    per row nonzero), only the blocks the symmetric system needs.
    """
    K = lay.K
    G = len(lay.geo)
    P = pl.blk.size
    scratch = ws if scratch is None else scratch
    M_out, rhs_out, gp_out, ga, zg_out = out
    on_n = pl.on_n
    on_b = np.array(pl.on_b, int).reshape(G, 2)  # each family's two rows
    A3 = _vertex_last(aux, G)
    n = A3[0]  # (3, K)
    B = A3[1:].transpose(1, 0, 2)  # (3, G, K): the binormals b_F
    U, rp, g = _position_rows(X, A3, lay, pl, ws.get("U", (3, P, K)))
    ws.units = U
    gP = ws.grads = np.ascontiguousarray(g.transpose(1, 0, 2))  # (P, 3, K)
    # the auxiliaries' Gauss-Newton blocks H_aa (E_n, E_b, E_g: Eq. 3-5) and gradient
    eye = np.eye(3)[:, :, None]
    Un = U[:, on_n]  # (3, n0, K)
    Ub = U[:, on_b]  # (3, G, 2, K)
    nn = n[:, None] * n[None]
    BB = B[:, None] * B[None]  # (3, 3, G, K)
    r_nn = (n * n).sum(axis=0) - 1.0
    r_bb = (B * B).sum(axis=0) - 1.0  # (G, K)
    r_nb = (n[:, None] * B).sum(axis=0)
    Hnn = 4.0 * nn + (Un[:, None] * Un[None]).sum(axis=2) + BB.sum(axis=2) + mu * eye
    g_n = 2.0 * r_nn * n + (Un * rp[on_n]).sum(axis=1) + (r_nb * B).sum(axis=1)
    Hbb = (4.0 * BB + (Ub[:, None] * Ub[None]).sum(axis=3) + nn[:, :, None]
           + mu * eye[:, :, None])  # (3, 3, G, K)
    gb = 2.0 * r_bb * B + (Ub * rp[on_b]).sum(axis=2) + r_nb * n[:, None]  # (3, G, K)
    ga[:, 0:3] = g_n.T
    ga[:, 3:3 + 3 * G] = gb.transpose(2, 1, 0).reshape(K, 3 * G)
    # the undamped auxiliary diagonals (the LM's Marquardt scaling)
    ad = np.concatenate([np.einsum("iigk->gik", Hbb).reshape(3 * G, K),
                         np.einsum("iik->ik", Hnn)], axis=0) - mu
    ad = ad[np.isfinite(ad)]
    ws.aux_diag_max = float(ad.max()) if ad.size else 0.0
    Dinv = EN.inv3(Hbb, last=True)
    d = _mv(Dinv, n[:, None])  # (3, G, K): D_F^-1 n
    # eliminate the binormals: rank-one updates of the normal's block
    sigma = (n[:, None] * d).sum(axis=0)
    Sinv = EN.inv3(Hnn - (sigma * BB).sum(axis=2), last=True)
    ws.factors = (Sinv, Dinv, d)  # kept for second right-hand sides (aux_solve)
    zn_g, zb_g = _apply_inverse(ws.factors, B, g_n, gb)
    zg_out[:, 0:3] = zn_g.T
    zg_out[:, 3:3 + 3 * G] = zb_g.transpose(2, 1, 0).reshape(K, 3 * G)
    # T = Ja_p H_aa^-1 Ja_p^T from the blocks of the arrowhead's inverse:
    # [H^-1]_nn = S^-1, [H^-1]_nF = -S^-1 b_F d_F^T and
    # [H^-1]_FF' = delta_FF' D_F^-1 + d_F (b_F . S^-1 b_F') d_F'^T,
    # between the unit vectors u of the rows on n and on each b_F
    s = _mv(Sinv[:, :, None], Un)  # (3, n0, K): S^-1 u
    beta = _mv(Sinv[:, :, None], B)  # (3, G, K): S^-1 b_F
    q = (d[:, :, None] * Ub).sum(axis=0)  # (G, 2, K): d_F . u
    e = _mv(Dinv[:, :, :, None], Ub)  # (3, G, 2, K): D_F^-1 u
    r = (B[:, :, None] * beta[:, None]).sum(axis=0)  # (G, G, K): b_F . S^-1 b_F'
    T = scratch.get("T", (P, P, K))
    T[on_n[:, None], on_n[None]] = (Un[:, :, None] * s[:, None]).sum(axis=0)
    TnF = -(Un[:, :, None] * beta[:, None]).sum(axis=0)[:, :, None] * q[None]  # (n0, G, 2, K)
    T[on_n[:, None, None], on_b[None]] = TnF
    T[on_b[:, :, None], on_n[None, None]] = TnF.transpose(1, 2, 0, 3)
    Tbb = q[:, :, None, None] * (r[:, None, :, None] * q[None, None])  # (G, 2, G, 2, K)
    ue = (Ub[:, :, :, None] * e[:, :, None]).sum(axis=0)  # (G, 2, 2, K): u . D_F^-1 u'
    for f in range(G):
        Tbb[f, :, f] += ue[f]
    T[on_b[:, :, None, None], on_b[None, None]] = Tbb
    zall = np.concatenate([zn_g[None], zb_g.transpose(1, 0, 2)], axis=0)  # (1 + G, 3, K)
    t = rp - (U * zall[pl.blk].transpose(1, 0, 2)).sum(axis=0)  # rp - Ja_p zg (P, K)
    Wm = np.negative(T, out=T)  # W = I - T (P, P, K)
    rows = np.arange(P)
    Wm[rows, rows] += 1.0
    _slot_blocks(gP, Wm, pl, M_out, scratch)
    rhs_out[:] = -_jpt(gP, pl, t).reshape(21, K).T
    gp_out[:] = _jpt(gP, pl, rp).reshape(21, K).T


def _accumulate(out, term, sign, first):
    """out (=, +=, -=) sign * term: the first of a signed sum sets out."""
    if first:
        np.multiply(term, sign, out=out)
    elif sign > 0:
        out += term
    else:
        out -= term


def _slot_blocks(gP, Wm, pl: Plan, M_out, scratch: Workspace):
    """The blocks M_st = sum_{a at s, b at t} (+-)(+-) W_ab g_a g_b^T of
    Jp^T W Jp for the slot pairs of SLOT_PAIRS, vertex-last, into M_out
    (28, 3, 3, K): first Y_s = (Jp^T W)[s] = sum_{a at s} +-g_a W_a. (3, P, K),
    then each t's blocks M_st (s <= t) from the rows b at t."""
    P, K = gP.shape[0], gP.shape[2]
    R = pl.slot_rows
    Y = scratch.get("Y", (7, 3, P, K))
    tmp = scratch.get("Ytmp", (3, P, K))
    for s in range(7):
        for i, (a, c) in enumerate(R[s]):
            np.multiply(gP[a][:, None], Wm[a][None], out=tmp)
            _accumulate(Y[s], tmp, c, i == 0)
    tmp = scratch.get("Mtmp", (7, 3, 3, K))
    o = 0
    for t in range(7):
        Ys, tm = Y[:t + 1], tmp[:t + 1]
        for i, (b, c) in enumerate(R[t]):
            np.multiply(Ys[:, :, b, None], gP[b][None, None], out=tm)
            _accumulate(M_out[o:o + t + 1], tm, c, i == 0)
        o += t + 1


def _jpt(gP, pl: Plan, w):
    """Jp^T w, vertex-last (7, 3, K), for row values w (P, K)."""
    out = np.zeros((7,) + gP.shape[1:])
    gw = gP * w[:, None]
    for a in range(gP.shape[0]):
        out[pl.plus[a]] += gw[a]
        out[pl.minus[a]] -= gw[a]
    return out


def jp_mul(gP, pl: Plan, x):
    """Jp x (K, P) for local position values x (K, 21); gP (P, 3, K) the
    gradients of a local_blocks call (``Workspace.grads``)."""
    xl = x.reshape(-1, 7, 3)
    return np.einsum("pjk,kpj->kp", gP, xl[:, pl.plus] - xl[:, pl.minus])


def jpt_mul(gP, pl: Plan, w):
    """Jp^T w (K, 21) for row values w (K, P); gP as :func:`jp_mul`."""
    return _jpt(gP, pl, w.T).reshape(21, -1).T


def jp_diag(gP, pl: Plan):
    """The diagonal of Jp^T Jp (K, 21); gP as :func:`jp_mul`."""
    out = np.zeros((7,) + gP.shape[1:])
    g2 = gP * gP
    for a in range(gP.shape[0]):
        out[pl.plus[a]] += g2[a]
        out[pl.minus[a]] += g2[a]
    return out.reshape(21, -1).T


def aux_step(ws: Workspace, aux, pl: Plan, jdp, zg):
    """The auxiliaries' back substitution da = -(zg + H_aa^-1 Ja_p^T jdp)
    (K, A), with the factors and unit vectors of the last
    :func:`local_blocks` call that used ``ws``; jdp (K, P) = Jp dp."""
    return -(zg + aux_solve(ws, aux, _ja_p_t(ws.units, pl, jdp, aux.shape[1])))


def _ja_p_t(U, pl: Plan, y, A):
    """Ja_p^T y (K, A) for values y (K, P) of the position rows: on each
    row's auxiliary block its unit vector times its value."""
    Uy = U * y.T  # (3, P, K)
    out = np.zeros((A // 3, 3, y.shape[0]))
    for a, blk in enumerate(pl.blk):
        out[blk] += Uy[:, a]
    return out.reshape(A, -1).T


# ---------------------------------------------------------------------------
# second right-hand sides with the last matrix (LM geodesic acceleration)
# ---------------------------------------------------------------------------

def _aux_rows(lay: EN.Layout):
    """Rows of the auxiliary-only residuals: |n|^2 - 1, and per geodesic
    family |b|^2 - 1 and n . b (see energy.residuals)."""
    G = len(lay.geo)
    return 0, [3 + 4 * g for g in range(G)], [3 + 4 * g + 3 for g in range(G)]


def aux_jt(aux, lay: EN.Layout, pl: Plan, U, v):
    """Ja^T v per vertex (K, A) for residual values v (K, R); U (3, P, K) the
    unit vectors of the position rows (``Workspace.units`` of the last call)."""
    G = len(lay.geo)
    nn_row, bb_rows, nb_rows = _aux_rows(lay)
    out = _ja_p_t(U, pl, v[:, lay.pos_rows], 3 + 3 * G)
    n = aux[:, 0:3]
    out[:, 0:3] += 2.0 * v[:, nn_row, None] * n
    for g in range(G):
        b = aux[:, 3 + 3 * g:6 + 3 * g]
        out[:, 0:3] += v[:, nb_rows[g], None] * b
        out[:, 3 + 3 * g:6 + 3 * g] += 2.0 * v[:, bb_rows[g], None] * b + v[:, nb_rows[g], None] * n
    return out


def aux_solve(ws: Workspace, aux, y):
    """H_aa^-1 y (K, A) with the auxiliary blocks (and damping) of the last
    :func:`local_blocks` call that used the workspace ``ws``."""
    K, A = aux.shape
    G = A // 3 - 1
    B = _vertex_last(aux, G)[1:].transpose(1, 0, 2)
    Y3 = _vertex_last(y, G)
    zn, zb = _apply_inverse(ws.factors, B, Y3[0], Y3[1:].transpose(1, 0, 2))
    return np.concatenate([zn[None], zb.transpose(1, 0, 2)]).reshape(A, K).T


def aux_jp(U, pl: Plan, y):
    """Ja_p y (K, P): each position row's unit vector (U (3, P, K)) dotted
    with its block of y (K, A)."""
    Y3 = _vertex_last(y, y.shape[1] // 3 - 1)
    return (U * Y3[pl.blk].transpose(1, 0, 2)).sum(axis=0).T


def jac_vec(aux, lay: EN.Layout, pl: Plan, U, jdp, da):
    """J h (K, R) of the web residuals for a step h = (dp, da): ``jdp`` (K, P)
    the position part Jp dp of the position rows (the step's back
    substitution has it), da (K, A) the auxiliary step; U (3, P, K) as
    :func:`aux_jt`."""
    K = aux.shape[0]
    n, dn = aux[:, 0:3], da[:, 0:3]
    out = np.empty((K, lay.n_res))
    out[:, lay.pos_rows] = jdp + aux_jp(U, pl, da)
    nn_row, bb_rows, nb_rows = _aux_rows(lay)
    out[:, nn_row] = 2.0 * np.einsum("kj,kj->k", n, dn)
    for g in range(len(lay.geo)):
        b, db = aux[:, 3 + 3 * g:6 + 3 * g], da[:, 3 + 3 * g:6 + 3 * g]
        out[:, bb_rows[g]] = 2.0 * np.einsum("kj,kj->k", b, db)
        out[:, nb_rows[g]] = np.einsum("kj,kj->k", b, dn) + np.einsum("kj,kj->k", n, db)
    return out


def diagonals(X, aux, lay: EN.Layout, pl: Plan):
    """Diagonal of Jc^T Jc of the web energy at (X, aux), without damping:
    per interior vertex and stencil position dof (K, 21), and the largest
    auxiliary diagonal entry (float; 0 for no vertices)."""
    U, _, g = _position_rows(X, _vertex_last(aux, len(lay.geo)), lay, pl)
    n = aux[:, 0:3]
    auxd = [4.0 * n * n]
    for k in range(len(lay.geo)):
        b = aux[:, 3 + 3 * k:6 + 3 * k]
        auxd[0] = auxd[0] + b * b
        auxd.append(4.0 * b * b + n * n)
    for a in range(pl.blk.size):
        auxd[pl.blk[a]] = auxd[pl.blk[a]] + U[:, a].T ** 2
    amax = max((float(a.max()) for a in auxd if a.size), default=0.0)
    return jp_diag(g.transpose(1, 0, 2), pl), amax
