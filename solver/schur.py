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
side, the position and auxiliary gradients and ``Z = H_aa^-1 [Ja_p^T | g_a]``.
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
    geodesic family, its two rows.
    """

    keys: tuple
    blk: np.ndarray
    plus: np.ndarray
    minus: np.ndarray
    on_n: np.ndarray
    on_b: tuple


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
    return Plan(tuple(keys), blk, np.array(plus), np.array(minus), np.flatnonzero(blk == 0),
                tuple(np.flatnonzero(blk == 1 + g) for g in range(len(lay.geo))))


def _outer(a, b):
    return a[:, :, None] * b[:, None, :]


class Workspace:
    """Arrays reused from call to call: a web's per-vertex blocks are
    megabytes, and fresh allocations of that size come back from the
    operating system as new pages every iteration (a measurable part of the
    assembly time). ``get(name, shape)`` returns the same array for the same
    name and shape; a new one is allocated zeroed (so one workspace can serve
    vertex ranges of two sizes without reallocating)."""

    def __init__(self):
        self._a = {}
        self.factors = None  # the last local_blocks call's auxiliary factors
        self.aux_diag_max = 0.0  # and its largest undamped auxiliary diagonal

    def get(self, name, shape):
        key = (name, tuple(shape))
        a = self._a.get(key)
        if a is None:
            a = self._a[key] = np.zeros(shape)
        return a


def _position_rows(X, aux, lay: EN.Layout, pl: Plan, U=None, V=None, g=None):
    """The position residuals v . u of every interior vertex: unit vectors U
    (K, P, 3), residuals rp (K, P) and position gradients g (K, P, 3),
    g = (v - (v . u) u) / |p+ - p-| (+g at the row's slot ``plus``, -g at
    ``minus``). U, V, g: optional output buffers.

    The rows' vectors p+ - p- are the chords and edges of
    :func:`solver.energy.edge_units` (``pl.keys``), taken here in one gather
    from the stencil's slots instead of one per edge (a third of the time)."""
    K, P = lay.K, pl.blk.size
    S = lay.S
    E = np.subtract(X[S[:, pl.plus]], X[S[:, pl.minus]], out=U)  # (K, P, 3), then made unit
    length = np.sqrt(np.einsum("kpj,kpj->kp", E, E))
    length = np.where(length > 0, length, 1e-300)  # as edge_units: a zero edge gives 0, not NaN
    E /= length[:, :, None]
    U = E
    V = np.take(aux.reshape(K, -1, 3), pl.blk, axis=1, out=V)
    rp = np.einsum("kpj,kpj->kp", V, U)
    g = np.multiply(rp[:, :, None], U, out=g)
    np.subtract(V, g, out=g)
    g /= length[:, :, None]
    return U, rp, g


def _apply_inverse(aux, Sinv, Dinv, d, Yn, Yb):
    """Solve H_aa z = y with the arrowhead's factors, for right-hand sides
    in blocks: Yn (K, 3, c) on the normal, Yb (K, G, 3, c) on the binormals
    of the G geodesic families; Sinv (K, 3, 3), Dinv (K, G, 3, 3) and
    d (K, G, 3) from :func:`local_blocks`. Eliminating the binormals leaves
    S z_n = Y_n - sum_F b_F (d_F^T Y_F), d_F = D_F^-1 n (the coupling
    b_F n^T has rank one); then z_F = D_F^-1 Y_F - d_F (b_F^T z_n).
    Returns (z_n (K, 3, c), z_b (K, G, 3, c))."""
    K, G = Yb.shape[0], Yb.shape[1]
    n = aux[:, 0:3]
    B = aux[:, 3:3 + 3 * G].reshape(K, G, 3)
    DY = Dinv @ Yb  # (K, G, 3, c)
    w = (d[:, :, None, :] @ Yb)[:, :, 0, :]  # d_F^T Y_F (K, G, c)
    zn = Sinv @ (Yn - B.transpose(0, 2, 1) @ w)
    zb = DY - d[:, :, :, None] * (B @ zn)[:, :, None, :]
    return zn, zb


def local_blocks(X, aux, lay: EN.Layout, pl: Plan, mu: float, Jp, out, ws: Workspace,
                 scratch: Workspace | None = None):
    """Schur-reduced blocks of the interior vertices of ``lay``.

    X: (N, 3) positions; aux: (K, A) auxiliaries; mu: auxiliary damping;
    Jp: (K, P, 7, 3) buffer for the position Jacobian of the P position
    residuals, written in place (only its nonzero entries: a buffer that
    starts zeroed can be reused for every call with the same layout);
    ws: this vertex range's :class:`Workspace`; scratch: one for the
    temporaries, which vertex ranges of the same size can share (default ws).

    Keeps in ``ws`` what a second right-hand side needs (``factors``, "U")
    and the largest undamped auxiliary diagonal (``aux_diag_max``).

    Writes into ``out`` = (M (K, 21, 21), rhs (K, 21), gp (K, 21), ga (K, A),
    Z (K, A, P+1)): M and rhs = -Jp^T (rp - Ja_p Z_g) the vertex's share of the reduced
    system, gp = Jp^T rp and ga = Ja^T r the gradients (halved), and
    Z = H_aa^-1 [Ja_p^T | g_a] so that da = -(Z_g + Z_J (Jp dp)).
    Raises LinAlgError if an auxiliary block is singular.

    The G geodesic families are handled together, as a (K, G, ...) batch:
    one NumPy call per quantity instead of one per family.
    """
    K = lay.K
    G = len(lay.geo)
    P = pl.blk.size
    scratch = ws if scratch is None else scratch
    M_out, rhs_out, gp_out, ga, Z = out
    n = aux[:, 0:3]
    B = aux[:, 3:3 + 3 * G].reshape(K, G, 3)  # the binormals b_F
    U, rp, g = _position_rows(X, aux, lay, pl, ws.get("U", (K, P, 3)),
                              scratch.get("V", (K, P, 3)), scratch.get("g", (K, P, 3)))
    # position Jacobian: +-g at the two slots of every row
    rows = np.arange(P)
    Jp[:, rows, pl.plus] = g
    Jp[:, rows, pl.minus] = -g
    # auxiliary blocks and gradient
    eye = np.eye(3)
    on_b = np.array(pl.on_b, int).reshape(G, 2)  # each family's two rows
    Un = U[:, pl.on_n]  # (K, n0, 3)
    UnT = np.ascontiguousarray(Un.transpose(0, 2, 1))
    Ub = U[:, on_b]  # (K, G, 2, 3)
    UbT = np.ascontiguousarray(Ub.transpose(0, 1, 3, 2))
    nn = _outer(n, n)
    BB = B[:, :, :, None] * B[:, :, None, :]  # (K, G, 3, 3)
    r_nn = np.einsum("kj,kj->k", n, n) - 1.0
    r_bb = np.einsum("kgj,kgj->kg", B, B) - 1.0
    r_nb = np.einsum("kj,kgj->kg", n, B)
    Hnn = 4.0 * nn + UnT @ Un + BB.sum(axis=1) + mu * eye
    g_n = (2.0 * r_nn[:, None] * n + (UnT @ rp[:, pl.on_n, None])[:, :, 0]
           + np.einsum("kg,kgj->kj", r_nb, B))
    Hbb = 4.0 * BB + UbT @ Ub + nn[:, None] + mu * eye  # (K, G, 3, 3)
    gb = (2.0 * r_bb[:, :, None] * B + (UbT @ rp[:, on_b, None])[..., 0]
          + r_nb[:, :, None] * n[:, None, :])  # (K, G, 3)
    ga[:, 0:3] = g_n
    ga[:, 3:3 + 3 * G] = gb.reshape(K, 3 * G)
    # the undamped auxiliary diagonals (the LM's Marquardt scaling)
    ad = np.concatenate([np.einsum("kgii->kgi", Hbb).reshape(K, 3 * G),
                         np.einsum("kii->ki", Hnn)], axis=1) - mu
    ad = ad[np.isfinite(ad)]
    ws.aux_diag_max = float(ad.max()) if ad.size else 0.0
    Dinv = EN.inv3(Hbb.reshape(K * G, 3, 3)).reshape(K, G, 3, 3)
    d = (Dinv @ n[:, None, :, None])[..., 0]  # (K, G, 3): D_F^-1 n
    # eliminate the binormals: rank-one updates of the normal's block
    sigma = np.einsum("kj,kgj->kg", n, d)
    S = Hnn - np.einsum("kg,kgij->kij", sigma, BB)
    Sinv = EN.inv3(S)
    # kept for second right-hand sides with the same matrix (aux_solve)
    ws.factors = (Sinv, Dinv, d)
    # right-hand sides [Ja_p^T | g_a]: on n its rows' unit vectors, on b_F its two
    Yn = np.zeros((K, 3, P + 1))
    Yn[:, :, pl.on_n] = UnT
    Yn[:, :, P] = g_n
    Yb = np.zeros((K, G, 3, P + 1))
    for k in range(G):
        Yb[:, k, :, on_b[k]] = UbT[:, k].transpose(2, 0, 1)
    Yb[:, :, :, P] = gb
    zn, zb = _apply_inverse(aux, Sinv, Dinv, d, Yn, Yb)  # (K, 3, P+1), (K, G, 3, P+1)
    Z[:, 0:3] = zn
    Z[:, 3:3 + 3 * G] = zb.reshape(K, 3 * G, P + 1)
    T = scratch.get("T", (K, P, P + 1))  # Ja_p Z
    T[:, pl.on_n] = Un @ zn
    T[:, on_b.ravel()] = (Ub @ zb).reshape(K, 2 * G, P + 1)
    Wm = np.subtract(np.eye(P), T[:, :, :P], out=scratch.get("W", (K, P, P)))
    t = rp - T[:, :, P]
    J = Jp.reshape(K, P, 21)
    JT = scratch.get("JT", (K, 21, P))
    JT[:] = J.transpose(0, 2, 1)  # contiguous: batched matmul is much faster
    np.matmul(JT, np.matmul(Wm, J, out=scratch.get("WJ", (K, P, 21))), out=M_out)
    np.matmul(JT, t[:, :, None], out=rhs_out[:, :, None])
    np.negative(rhs_out, out=rhs_out)
    np.matmul(JT, rp[:, :, None], out=gp_out[:, :, None])


# ---------------------------------------------------------------------------
# second right-hand sides with the last matrix (LM geodesic acceleration)
# ---------------------------------------------------------------------------

def _aux_rows(lay: EN.Layout):
    """Rows of the auxiliary-only residuals: |n|^2 - 1, and per geodesic
    family |b|^2 - 1 and n . b (see energy.residuals)."""
    G = len(lay.geo)
    return 0, [3 + 4 * g for g in range(G)], [3 + 4 * g + 3 for g in range(G)]


def aux_jt(aux, lay: EN.Layout, pl: Plan, U, v):
    """Ja^T v per vertex (K, A) for residual values v (K, R); U (K, P, 3) the
    unit vectors of the position rows (``Workspace`` "U" of the last call)."""
    K = aux.shape[0]
    G = len(lay.geo)
    n = aux[:, 0:3]
    nn_row, bb_rows, nb_rows = _aux_rows(lay)
    vp = v[:, lay.pos_rows]
    out = np.empty((K, 3 + 3 * G))
    yn = 2.0 * v[:, nn_row, None] * n + np.einsum("kpj,kp->kj", U[:, pl.on_n], vp[:, pl.on_n])
    for g in range(G):
        b = aux[:, 3 + 3 * g:6 + 3 * g]
        on = pl.on_b[g]
        yn += v[:, nb_rows[g], None] * b
        out[:, 3 + 3 * g:6 + 3 * g] = (2.0 * v[:, bb_rows[g], None] * b
                                       + np.einsum("kpj,kp->kj", U[:, on], vp[:, on])
                                       + v[:, nb_rows[g], None] * n)
    out[:, 0:3] = yn
    return out


def aux_solve(ws: Workspace, aux, y):
    """H_aa^-1 y (K, A) with the auxiliary blocks (and damping) of the last
    :func:`local_blocks` call that used the workspace ``ws``."""
    Sinv, Dinv, d = ws.factors
    K, G = Dinv.shape[0], Dinv.shape[1]
    zn, zb = _apply_inverse(aux, Sinv, Dinv, d, y[:, 0:3, None],
                            y[:, 3:3 + 3 * G].reshape(K, G, 3, 1))
    return np.concatenate([zn[:, :, 0], zb.reshape(K, 3 * G)], axis=1)


def aux_jp(U, pl: Plan, y):
    """Ja_p y (K, P): each position row's unit vector dotted with its block of y (K, A)."""
    blk = np.stack([y[:, 3 * k:3 * k + 3] for k in pl.blk], axis=1)  # (K, P, 3)
    return np.einsum("kpj,kpj->kp", U, blk)


def jac_vec(aux, lay: EN.Layout, pl: Plan, U, jdp, da):
    """J h (K, R) of the web residuals for a step h = (dp, da): ``jdp`` (K, P)
    the position part Jp dp of the position rows (the step's back
    substitution has it), da (K, A) the auxiliary step."""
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
    K = lay.K
    U, _, g = _position_rows(X, aux, lay, pl)
    n = aux[:, 0:3]
    d = np.zeros((K, 7, 3))
    auxd = [4.0 * n * n]
    for k in range(len(lay.geo)):
        b = aux[:, 3 + 3 * k:6 + 3 * k]
        auxd[0] = auxd[0] + b * b
        auxd.append(4.0 * b * b + n * n)
    for a in range(pl.blk.size):
        d[:, pl.plus[a]] += g[:, a] ** 2
        d[:, pl.minus[a]] += g[:, a] ** 2
        auxd[pl.blk[a]] = auxd[pl.blk[a]] + U[:, a] ** 2
    amax = max((float(a.max()) for a in auxd if a.size), default=0.0)
    return d.reshape(K, 21), amax
