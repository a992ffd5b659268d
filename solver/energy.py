"""The web energy E_c (paper Eq. 1-7) per interior vertex, with Jacobians.

Every interior vertex (1 <= r <= m-2, 1 <= c <= n-2) carries auxiliary
variables: a normal ``n`` and one binormal ``b_F`` per geodesic family F, laid
out per vertex as ``[n, b_F for F in geodesic_families(kind)]`` (shape
``(K, 3 + 3*G)``). Its residuals, in this order, are

* E_n (Eq. 3):  ``|n|^2 - 1``, ``n . c_V``, ``n . c_U`` with ``c`` the unit
  chords ``unit(p_{i+1} - p_{i-1})`` and ``unit(p_{i+n} - p_{i-n})``;
* per geodesic family F (Eq. 4-5): ``|b|^2 - 1``, ``b . e-``, ``b . e+``,
  ``n . b`` (E_b^F and E_g^F);
* per asymptotic family F (Eq. 2): ``n . e-``, ``n . e+``;

with ``e- = unit(p_i - p_prev)`` and ``e+ = unit(p_next - p_i)`` along F. Every
edge or chord is divided by its current length (so E_c is unit-free) and the
Jacobians differentiate that division exactly. All terms have weight 1, the A/G
terms included (the paper's code weights them 0.01, which stops AAG at the
paper's accuracy: AAG webs from curve5 do not get below 1e-5 so).

Boundary vertices carry no auxiliaries and no E_c residual (paper Fig. 3c).
The stencil of an interior vertex is 7 vertices, in this local order:
``[i, V-, V+, U-, U+, W-, W+]``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import web as W
from ._blas import blas_threads

#: Local stencil slot of each (family, side); slot 0 is the vertex itself.
#: |e- x e+| below which a geodesic vertex counts as straight (angle error 0).
COLLINEAR = 1e-3

SLOT = {("V", -1): 1, ("V", +1): 2, ("U", -1): 3, ("U", +1): 4, ("W", -1): 5, ("W", +1): 6}


@dataclass(frozen=True)
class Layout:
    """Residual and auxiliary layout of one web kind on one grid size."""

    kind: str
    m: int
    n: int
    geo: tuple  # geodesic families
    asy: tuple  # asymptotic families
    S: np.ndarray  # (K, 7) flat vertex indices of each interior vertex's stencil

    @property
    def K(self) -> int:
        return self.S.shape[0]

    @property
    def n_aux(self) -> int:
        return 3 + 3 * len(self.geo)

    @property
    def n_res(self) -> int:
        return 3 + 4 * len(self.geo) + 2 * len(self.asy)

    @property
    def pos_rows(self) -> np.ndarray:
        """Indices of the residuals that depend on positions (the others,
        |n|^2 - 1, |b|^2 - 1 and n . b, involve auxiliaries only)."""
        rows = [1, 2]
        for g in range(len(self.geo)):
            o = 3 + 4 * g
            rows += [o + 1, o + 2]
        o = 3 + 4 * len(self.geo)
        rows += list(range(o, o + 2 * len(self.asy)))
        return np.array(rows)


def layout(kind: str, m: int, n: int) -> Layout:
    """Stencil and residual layout for a web of kind ``kind`` with m rows, n cols."""
    kind = W.check_kind(kind)
    st = W.stencil(m, n)
    S = np.stack([st["i"]] + [st[k] for k in sorted(SLOT, key=SLOT.get)], axis=1)
    return Layout(kind, m, n, W.geodesic_families(kind), W.asymptotic_families(kind), S)


def _unit(e):
    """Unit vectors and lengths of e (..., 3)."""
    l = np.sqrt(np.einsum("...k,...k->...", e, e))
    l = np.where(l > 0, l, 1e-300)
    return e / l[..., None], l


def _dproj(v, u, l):
    """d(v . unit(e))/de for unit u = unit(e), |e| = l: (v - (v.u) u) / l."""
    return (v - np.einsum("...k,...k->...", v, u)[..., None] * u) / l[..., None]


def edge_units(X, lay: Layout):
    """Unit chords and edges of every interior vertex.

    X: (N, 3) positions. Returns dict: ``"cV", "cU"`` -> (unit (K,3), length (K,)),
    ``(F, -1)`` / ``(F, +1)`` -> e- / e+ as (unit, length).
    """
    Q = X[lay.S]  # (K, 7, 3)
    out = {
        "cV": _unit(Q[:, 2] - Q[:, 1]),
        "cU": _unit(Q[:, 4] - Q[:, 3]),
    }
    for f in W.FAMILIES:
        out[(f, -1)] = _unit(Q[:, 0] - Q[:, SLOT[(f, -1)]])
        out[(f, +1)] = _unit(Q[:, SLOT[(f, +1)]] - Q[:, 0])
    return out


def residuals(X, aux, lay: Layout, jac: bool = True):
    """E_c residuals of every interior vertex.

    X: (N, 3) positions, aux: (K, A) auxiliaries.
    Returns ``r`` (K, R) and, if ``jac``, ``Jp`` (K, R, 7, 3) (derivative with
    respect to the 7 stencil positions) and ``Ja`` (K, R, A).
    """
    K, A, R = lay.K, lay.n_aux, lay.n_res
    E = edge_units(X, lay)
    nv = aux[:, 0:3]
    r = np.empty((K, R))
    if jac:
        Jp = np.zeros((K, R, 7, 3))
        Ja = np.zeros((K, R, A))
    row = 0

    def dot_term(v, key, jv_slot, slots_sign):
        """Residual v . unit(e) for the edge/chord `key`; v is the aux block
        starting at column jv_slot; slots_sign lists (stencil slot, sign of e)."""
        nonlocal row
        u, l = E[key]
        r[:, row] = np.einsum("kj,kj->k", v, u)
        if jac:
            Ja[:, row, jv_slot:jv_slot + 3] = u
            g = _dproj(v, u, l)
            for slot, sgn in slots_sign:
                Jp[:, row, slot] += sgn * g
        row += 1

    # E_n, Eq. 3
    r[:, row] = np.einsum("kj,kj->k", nv, nv) - 1.0
    if jac:
        Ja[:, row, 0:3] = 2 * nv
    row += 1
    dot_term(nv, "cV", 0, ((2, +1), (1, -1)))
    dot_term(nv, "cU", 0, ((4, +1), (3, -1)))
    # geodesic families: E_b^F (Eq. 5) and E_g^F (Eq. 4)
    for gi, f in enumerate(lay.geo):
        o = 3 + 3 * gi
        b = aux[:, o:o + 3]
        sm, sp = SLOT[(f, -1)], SLOT[(f, +1)]
        r[:, row] = np.einsum("kj,kj->k", b, b) - 1.0
        if jac:
            Ja[:, row, o:o + 3] = 2 * b
        row += 1
        dot_term(b, (f, -1), o, ((0, +1), (sm, -1)))
        dot_term(b, (f, +1), o, ((sp, +1), (0, -1)))
        r[:, row] = np.einsum("kj,kj->k", nv, b)
        if jac:
            Ja[:, row, 0:3] = b
            Ja[:, row, o:o + 3] = nv
        row += 1
    # asymptotic families: E_a^F (Eq. 2)
    for f in lay.asy:
        sm, sp = SLOT[(f, -1)], SLOT[(f, +1)]
        dot_term(nv, (f, -1), 0, ((0, +1), (sm, -1)))
        dot_term(nv, (f, +1), 0, ((sp, +1), (0, -1)))
    assert row == R
    if jac:
        return r, Jp, Ja
    return r


def angle_residuals(X, lay: Layout, jac: bool = True):
    """Sauer's angle energy E_angle (paper Eq. 23), the GGG baseline of Fig. 12a.

    At each interior vertex the opposite angles of the six edges must be
    equal; with e+ / e- the unit edges cast from / to the vertex along each
    family the three residuals are the cosine differences
    ``e+_V.e+_W - e-_V.e-_W``, ``e+_U.e+_W - e-_U.e-_W``, ``e+_U.e-_V - e-_U.e+_V``.
    No auxiliary variables. Returns r (K, 3) and, if ``jac``, Jp (K, 3, 7, 3).
    """
    E = edge_units(X, lay)
    terms = (((("V", +1), ("W", +1)), (("V", -1), ("W", -1))),
             ((("U", +1), ("W", +1)), (("U", -1), ("W", -1))),
             ((("U", +1), ("V", -1)), (("U", -1), ("V", +1))))
    K = lay.K
    r = np.empty((K, 3))
    Jp = np.zeros((K, 3, 7, 3)) if jac else None

    def add(row, ka, kb, sign):
        (ua, la), (ub, lb) = E[ka], E[kb]
        r[:, row] += sign * np.einsum("kj,kj->k", ua, ub)
        if jac:
            for (u, l, key), other in (((ua, la, ka), ub), ((ub, lb, kb), ua)):
                g = sign * _dproj(other, u, l)
                f, side = key
                slot = SLOT[key]
                # e+ = unit(p_next - p_i), e- = unit(p_i - p_prev)
                Jp[:, row, slot] += g if side > 0 else -g
                Jp[:, row, 0] += -g if side > 0 else g

    for row, (plus, minus) in enumerate(terms):
        r[:, row] = 0.0
        add(row, *plus, +1.0)
        add(row, *minus, -1.0)
    if jac:
        return r, Jp
    return r


def init_aux(X, lay: Layout) -> np.ndarray:
    """Auxiliaries from the geometry: n = unit(c_V x c_U); each b_F the unit
    vector most nearly orthogonal to e-, e+ and n (smallest eigenvector of
    e- e-^T + e+ e+^T + n n^T), which is well defined also on straight
    polylines, where the cross product of the edges is not.

    X: (N, 3) positions, N = m n; returns (K, lay.n_aux) unit vectors
    [n, b_F per geodesic family F], one row per interior vertex (lay.S)."""
    E = edge_units(X, lay)
    nv, _ = _unit(np.cross(E["cV"][0], E["cU"][0]))
    blocks = [nv]
    for f in lay.geo:
        a, b = E[(f, -1)][0], E[(f, +1)][0]
        M = (a[:, :, None] * a[:, None, :] + b[:, :, None] * b[:, None, :]
             + nv[:, :, None] * nv[:, None, :])
        _, V = np.linalg.eigh(M)
        blocks.append(V[:, :, 0])
    return np.concatenate(blocks, axis=1)


def minimize_aux(X, lay: Layout, aux=None, iterations: int = 50, tol: float = 1e-10):
    """Minimize E_c over the auxiliaries with positions fixed, per vertex.

    A batched Levenberg-Marquardt over all interior vertices at once (each
    vertex's auxiliaries couple only to its own residuals). Returns
    ``(aux (K, A), per-vertex E_c (K,))``. Used by :func:`evaluate`, so that the
    reported E_c depends on positions only, and to initialise auxiliaries.
    """
    with blas_threads():
        return _minimize_aux(X, lay, aux, iterations, tol)


def _minimize_aux(X, lay, aux, iterations, tol):
    if aux is None:
        aux = init_aux(X, lay)
    aux = aux.copy()
    K, A = lay.K, lay.n_aux
    if K == 0:
        return aux, np.zeros(0)
    E_units = edge_units(X, lay)  # positions fixed: reuse the unit vectors
    mu = np.full(K, 1e-6)
    eye = np.eye(A)

    def res_jac(a):
        return _aux_res_jac(a, E_units, lay)

    r, J = res_jac(aux)
    e = np.einsum("kr,kr->k", r, r)
    prev_total = np.inf
    for _ in range(iterations):
        JT = np.ascontiguousarray(J.transpose(0, 2, 1))
        H = JT @ J
        g = (JT @ r[:, :, None])[:, :, 0]
        h = -arrow_solve(H + mu[:, None, None] * eye, g[:, :, None])[:, :, 0]
        a_new = aux + h
        r_new, J_new = res_jac(a_new)
        e_new = np.einsum("kr,kr->k", r_new, r_new)
        ok = e_new <= e
        aux[ok], r[ok], J[ok], e[ok] = a_new[ok], r_new[ok], J_new[ok], e_new[ok]
        mu = np.where(ok, np.maximum(mu / 3, 1e-12), mu * 4)
        total = float(e.sum())
        if np.abs(h).max() < 1e-12 or prev_total - total <= tol * max(total, 1e-300):
            break
        prev_total = total
    return aux, e


def inv3(M: np.ndarray, last: bool = False) -> np.ndarray:
    """Inverses of a batch of 3x3 matrices by the adjugate over the
    determinant, element by element (views of strided blocks are fine).
    M: (K, 3, 3), or with ``last`` (3, 3, ...) (the batch after the matrix
    axes: vertex-last arrays, :mod:`solver.schur`); the result has M's layout.
    Raises LinAlgError if a matrix is singular or not finite."""
    if not last:
        return inv3(M.transpose(1, 2, 0), last=True).transpose(2, 0, 1)
    a, b, c = M[0, 0], M[0, 1], M[0, 2]
    d, e, f = M[1, 0], M[1, 1], M[1, 2]
    g, h, i = M[2, 0], M[2, 1], M[2, 2]
    A, B, C = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * A + b * B + c * C
    if not np.all(np.isfinite(det) & (det != 0)):
        raise np.linalg.LinAlgError("singular 3x3 auxiliary block")
    out = np.empty(M.shape)
    out[0, 0], out[0, 1], out[0, 2] = A, c * h - b * i, b * f - c * e
    out[1, 0], out[1, 1], out[1, 2] = B, a * i - c * g, c * d - a * f
    out[2, 0], out[2, 1], out[2, 2] = C, b * g - a * h, a * e - b * d
    out /= det
    return out


def arrow_solve(H: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Solve H Z = Y for the auxiliary blocks of every interior vertex.

    H: (K, A, A) with A = 3 + 3G, Y: (K, A, r). The auxiliaries are the normal
    n and G binormals b_F; only n couples to the binormals (through n . b_F),
    so H is an arrowhead of 3x3 blocks [[N, C_F], [C_F^T, D_F]]. Eliminating
    the binormals leaves a 3x3 system for n: everything is closed-form 3x3
    algebra, vectorized over K (a generic batched Cholesky of the 12x12 GGG
    block costs 4x more here). Raises LinAlgError on a singular block.
    """
    K, A, _ = H.shape
    G = (A - 3) // 3
    # contiguous 3x3 / 3xr blocks: batched matmul on strided views is slow
    blk = [np.ascontiguousarray(H[:, 0:3, 3 * i:3 * i + 3]) for i in range(G + 1)]
    Yb = [np.ascontiguousarray(Y[:, 3 * i:3 * i + 3]) for i in range(G + 1)]
    Sn = blk[0].copy()
    Yn = Yb[0].copy()
    Dinv = []
    for g in range(1, G + 1):
        o = 3 * g
        Di = inv3(H[:, o:o + 3, o:o + 3])
        CD = blk[g] @ Di  # C_F D_F^-1
        Sn -= CD @ np.ascontiguousarray(blk[g].transpose(0, 2, 1))
        Yn -= CD @ Yb[g]
        Dinv.append(Di)
    Z = np.empty(Y.shape)
    Zn = inv3(Sn) @ Yn
    Z[:, 0:3] = Zn
    for g in range(1, G + 1):
        o = 3 * g
        CT = np.ascontiguousarray(blk[g].transpose(0, 2, 1))  # C_F^T (H is symmetric)
        Z[:, o:o + 3] = Dinv[g - 1] @ (Yb[g] - CT @ Zn)
    return Z


def _aux_res_jac(aux, E, lay: Layout):
    """Residuals (K, R) and their Jacobian w.r.t. the auxiliaries (K, R, A) for
    fixed unit edges E (see :func:`edge_units`)."""
    K, A, R = lay.K, lay.n_aux, lay.n_res
    nv = aux[:, 0:3]
    r = np.empty((K, R))
    J = np.zeros((K, R, A))
    row = 0
    r[:, row] = np.einsum("kj,kj->k", nv, nv) - 1
    J[:, row, 0:3] = 2 * nv
    row += 1
    for key in ("cV", "cU"):
        u = E[key][0]
        r[:, row] = np.einsum("kj,kj->k", nv, u)
        J[:, row, 0:3] = u
        row += 1
    for gi, f in enumerate(lay.geo):
        o = 3 + 3 * gi
        b = aux[:, o:o + 3]
        r[:, row] = np.einsum("kj,kj->k", b, b) - 1
        J[:, row, o:o + 3] = 2 * b
        row += 1
        for s in (-1, +1):
            u = E[(f, s)][0]
            r[:, row] = np.einsum("kj,kj->k", b, u)
            J[:, row, o:o + 3] = u
            row += 1
        r[:, row] = np.einsum("kj,kj->k", nv, b)
        J[:, row, 0:3] = b
        J[:, row, o:o + 3] = nv
        row += 1
    for f in lay.asy:
        for s in (-1, +1):
            u = E[(f, s)][0]
            r[:, row] = np.einsum("kj,kj->k", nv, u)
            J[:, row, 0:3] = u
            row += 1
    return r, J


def fairness_per_vertex(P) -> float:
    """E_fair / (m n): sum over V, U, W of |2 p_i - p_prev - p_next|^2 (Eq. 8-9),
    unweighted, in input units squared, divided by the vertex count."""
    P = np.asarray(P, float)
    m, n, _ = P.shape
    X = P.reshape(-1, 3)
    tot = 0.0
    for f in W.FAMILIES:
        a, i, b = W.polyline_triples(m, n, f)
        d = 2 * X[i] - X[a] - X[b]
        tot += float(np.einsum("kj,kj->", d, d))
    return tot / (m * n)


def angle_errors(X, aux, lay: Layout):
    """Per-family angle errors in degrees at every interior vertex.

    Asymptotic F: asin|n^ . e| for e-, e+ (the larger of the two per vertex).
    Geodesic F: angle between n^ and the plane of e-, e+ (asin|n^ . unit(e- x e+)|),
    0 where the two edges are collinear: |e- x e+| < COLLINEAR (a turn below
    0.06 degrees), where the plane of the edges is not defined by the geometry
    and a tiny turn would show as an arbitrary angle. Returns {F: (K,) array}.
    """
    E = edge_units(X, lay)
    nh, _ = _unit(aux[:, 0:3])
    out = {}
    types = W.KINDS[lay.kind]
    for f in W.FAMILIES:
        em, ep = E[(f, -1)][0], E[(f, +1)][0]
        if types[f] == "A":
            s = np.maximum(np.abs(np.einsum("kj,kj->k", nh, em)),
                           np.abs(np.einsum("kj,kj->k", nh, ep)))
        else:
            c = np.cross(em, ep)
            cl = np.linalg.norm(c, axis=1)
            straight = cl < COLLINEAR
            pn = c / np.where(straight, 1.0, cl)[:, None]
            s = np.where(straight, 0.0, np.abs(np.einsum("kj,kj->k", nh, pn)))
        out[f] = np.degrees(np.arcsin(np.clip(s, 0.0, 1.0)))
    return out


@dataclass
class Evaluation:
    """What :func:`evaluate` reports about a web (positions only)."""

    kind: str
    rows: int
    cols: int
    E_c: float
    E_fair_per_vertex: float
    bbd: float
    angle_deg: dict  # {"V": {"max": .., "mean": ..}, "U": .., "W": ..}
    vertex_error: np.ndarray  # (m, n) largest angle error in degrees, 0 on the boundary
    vertex_E_c: np.ndarray  # (m, n) E_c contribution per vertex, 0 on the boundary
    aux: np.ndarray  # (K, A) minimizing auxiliaries
    diagonal: str = "main"
    E_c_other_diagonal: float | None = None

    def as_dict(self) -> dict:
        d = {
            "kind": self.kind, "rows": self.rows, "cols": self.cols,
            "vertices": self.rows * self.cols, "E_c": self.E_c,
            "E_fair_per_vertex": self.E_fair_per_vertex, "bbd": self.bbd,
            "angle_deg": self.angle_deg, "diagonal": self.diagonal,
        }
        if self.E_c_other_diagonal is not None:
            d["E_c_other_diagonal"] = self.E_c_other_diagonal
        return d


def _check_web(P):
    from .errors import InputError

    P = np.asarray(P, float)
    if P.ndim != 3 or P.shape[2] != 3:
        raise InputError(f"a web is an array of shape (rows, cols, 3), not {P.shape}")
    bad = ~np.isfinite(P).all(axis=2)
    if bad.any():
        r, c = map(int, np.argwhere(bad)[0])
        raise InputError(f"the web has a NaN or infinite coordinate at row {r}, column {c}")
    return P


def _evaluate_main(P, kind) -> Evaluation:
    P = _check_web(P)
    m, n, _ = P.shape
    lay = layout(kind, m, n)
    X = P.reshape(-1, 3)
    aux, e = minimize_aux(X, lay)
    ang = angle_errors(X, aux, lay) if lay.K else {f: np.zeros(0) for f in W.FAMILIES}
    vert_err = np.zeros(m * n)
    vert_E = np.zeros(m * n)
    if lay.K:
        vert_err[lay.S[:, 0]] = np.max(np.stack([ang[f] for f in W.FAMILIES]), axis=0)
        vert_E[lay.S[:, 0]] = e
    stats = {f: {"max": float(a.max()) if a.size else 0.0,
                 "mean": float(a.mean()) if a.size else 0.0} for f, a in ang.items()}
    return Evaluation(lay.kind, m, n, float(e.sum()), fairness_per_vertex(P), W.bbd(P),
                      stats, vert_err.reshape(m, n), vert_E.reshape(m, n), aux)


def evaluate(P, kind: str, diagonal: str = "main") -> Evaluation:
    """Evaluate a web P (m, n, 3) of kind ``kind``.

    ``diagonal``: ``"main"`` (W = (r,c)->(r+1,c+1)), ``"mirrored"``
    (W = (r,c)->(r+1,c-1); evaluated by reversing every row), or ``"auto"``:
    evaluate both and report the one with the lower E_c, with the other's E_c
    in ``E_c_other_diagonal`` (positive test of which diagonal the constraints hold
    on; the triangulation says nothing about it, and the paper's code mixes both).
    The auxiliaries are minimized per vertex with positions fixed, so E_c
    depends on positions only.
    """
    if diagonal == "main":
        return _evaluate_main(P, kind)
    if diagonal == "mirrored":
        ev = _evaluate_main(W.mirror(P), kind)
        ev.diagonal = "mirrored"
        ev.vertex_error = ev.vertex_error[:, ::-1]
        ev.vertex_E_c = ev.vertex_E_c[:, ::-1]
        return ev
    if diagonal != "auto":
        raise ValueError(f"diagonal must be main, mirrored or auto, not {diagonal!r}")
    a = _evaluate_main(P, kind)
    b = evaluate(P, kind, "mirrored")
    best, other = (a, b) if a.E_c <= b.E_c else (b, a)
    best.E_c_other_diagonal = other.E_c
    return best
