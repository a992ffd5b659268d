"""Propagation: the next row V_k of a web from its last two rows (paper §3).

Conventions (``solver/web.py``): a web P has shape (m, n, 3); row r is V_r,
column c is U_c, W is the main diagonal (r, c) -> (r+1, c+1). Write
v = V_{k-1} = P[-1], s = V_{k-2} = P[-2] and q = V_k (the new row). The new
vertex q_c = (k, c) is joined by U to v_c and by W to v_{c-1}: it hangs under
the edge v_{c-1}-v_c. In the paper's indices p_i = v_c, p_{i-1} = v_{c-1},
p_{i+n} = q_c, p_{i-n} = s_c, and the previous W vertex of v_{c-1} is
p_{i-n-2} = s_{c-2} (Eq. 16).

Every rule is vectorized over the columns: arrays of shape (n, 3) or over the
column range that has a complete stencil. The only Python loops are over the
adjustment sweeps (AGG, AAG) and over the two or three end columns.

Which columns get the paper's rule (the others are extrapolated, see
:func:`_fill_ends`):

* GGG: c = 2..n-2 (needs s_{c-2} and the normal at v_c, defined for c <= n-2),
* AGG: c = 2..n-1 (the paper's normal is one-sided anyway),
* AAG: c = 1..n-1 on the line L_c; the geodesic adjustment for c = 2..n-2.

Also :func:`append_row` (returns the grown web) and :func:`propagation_error`
(E_c of the row the propagation is meant to fix).
"""
from __future__ import annotations

import numpy as np

from .errors import InputError
from .strip import SQRT3_2, _bends, _det, _dot, _unit, consistent_binormals
from .web import check_kind

METHODS = ("paper", "offset")
GGG_NORMALS = ("chord", "principal")
AAG_STARTS = ("previous", "equilateral")

#: Default damping of one adjustment sweep.
DAMPING = {"AGG": 0.5, "AAG": 0.7}

#: Sauer's triangle is used while its third angle γ lies in [GAMMA_MIN, π - GAMMA_MIN].
GAMMA_MIN = 0.1
#: |q0 - q1| (≈ turning angle, rad) below which the principal normal is undefined.
PRINCIPAL_EPS = 1e-7
#: AAG: sin of the angle between the planes P_c, P_{c-1} below which L_c is not used.
PLANES_EPS = 1e-3
#: AAG: L_c is not used when it is this close to parallel to the edge (|cos|).
LINE_EDGE_COS = 0.95
#: Largest move of a vertex in one sweep, in units of its edge length.
MAX_STEP = 1.0
#: AAG: a start height giving a W edge shorter than this (x the V edge) is
#: replaced by Eq. 21's equilateral one.
MIN_W_EDGE = 0.05


# --------------------------------------------------------------------------- helpers

def _as_web(P):
    P = np.asarray(P, dtype=np.float64)
    if P.ndim != 3 or P.shape[2] != 3:
        raise InputError(f"web has shape {P.shape}: a web is an (rows, cols, 3) array")
    m, n, _ = P.shape
    if m < 2:
        raise InputError(f"web has {m} row: propagation needs at least 2 rows (a strip)")
    if n < 4:
        raise InputError(f"web rows have {n} vertices: propagation needs at least 4")
    bad = ~np.isfinite(P).all(axis=2)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise InputError(f"web has a NaN or infinite coordinate at row {r}, column {c}")
    return P


def _reflect(x, nrm):
    """Reflect x (k, 3) in the plane orthogonal to the unit nrm (k, 3):
    x - 2 (x·n) n. For an incoming edge direction x this is the continuation
    for which n bisects x and minus the outgoing direction (paper Eq. 13):
    the tangential part of x is kept and its normal part flips. A zero normal
    leaves x unchanged (straight continuation)."""
    return x - 2.0 * _dot(x, nrm)[:, None] * nrm


def _angle(a, b):
    """Row-wise angle between a and b (k, 3), radians, robust near 0 and π."""
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), _dot(a, b))


def _fill_invalid(X, ok):
    """Replace the rows of X (k, 3) where ``ok`` is False by the nearest row
    where it is True (unchanged if none is)."""
    good = np.flatnonzero(ok)
    if good.size == 0 or good.size == len(X):
        return X
    idx = np.arange(len(X))
    pos = np.searchsorted(good, idx)
    left = good[np.clip(pos - 1, 0, good.size - 1)]
    right = good[np.clip(pos, 0, good.size - 1)]
    near = np.where(np.abs(idx - left) <= np.abs(right - idx), left, right)
    return X[near]


def _fill_ends(q, v, s, lo, hi):
    """Extrapolate the columns of q outside lo..hi in place (q (n, 3)).

    The paper's published code's "smoothCrossing": each end
    vertex is the average of its U extrapolation 2 v_c - s_c and its V
    extrapolation along the new row (2 q_{c-1} - q_{c-2} on the right,
    2 q_{c+1} - q_{c+2} on the left). The right end is filled first, then the
    left from the inside out, so each uses already known vertices; where the
    row is too short for a V extrapolation, the U extrapolation alone is used.
    (The paper extrapolates the first two along U only; averaging in the row
    direction keeps the new row smooth, and the notes found the choice of end
    scheme not decisive under the global optimization.) A loop over at most
    three end columns.
    """
    n = len(q)
    for c in range(hi + 1, n):
        U = 2.0 * v[c] - s[c]
        q[c] = 0.5 * (U + 2.0 * q[c - 1] - q[c - 2]) if c - 2 >= lo else U
    for c in range(lo - 1, -1, -1):
        U = 2.0 * v[c] - s[c]
        q[c] = 0.5 * (U + 2.0 * q[c + 1] - q[c + 2]) if c + 2 <= n - 1 else U
    return q


def _clip_step(step, h):
    """Limit the length of each move (k, 3) to MAX_STEP times h (k,)."""
    L = np.linalg.norm(step, axis=1)
    lim = MAX_STEP * h
    f = np.where(L > lim, lim / np.where(L > 0, L, 1.0), 1.0)
    return step * f[:, None]


def _chord_normals(v, s):
    """Vertex normals of V_{k-1} from the incoming U edge and the V chord
    (as the paper's published code estimates them):
    n_c = unit((v_c - s_c) × (v_{c+1} - v_{c-1})) for c = 1..n-2.
    Returns (n, 3); rows 0 and n-1 copy their neighbours; degenerate rows take
    the nearest valid one."""
    N = np.zeros_like(v)
    N[1:-1], L = _unit(np.cross(v[1:-1] - s[1:-1], v[2:] - v[:-2]))
    ok = np.zeros(len(v), dtype=bool)
    ok[1:-1] = L > 0
    N = _fill_invalid(N, ok)
    N[0], N[-1] = N[1], N[-2]
    return N


def _offset_directions(v, s):
    """Unit offset directions (n-1, 3), one per edge (c-1, c) of V_{k-1},
    pointing away from V_{k-2}: the average sign-consistent binormal of
    V_{k-1} (its rectifying plane), made orthogonal to the edge. Where the
    row is straight at both ends of the edge (binormal undefined) the
    tangent-plane direction orthogonal to the edge is used instead,
    unit(ν × e) with ν the chord normal (for a geodesic row the two agree)."""
    e = v[1:] - v[:-1]
    T, _ = _unit(e)
    B = consistent_binormals(v)
    d = B[:-1] + B[1:]
    bend = _bends(v)
    N = _chord_normals(v, s)
    alt = np.cross(N[:-1] + N[1:], e)
    use_alt = ~(bend[:-1] | bend[1:])
    d = np.where(use_alt[:, None], alt, d)
    d, _ = _unit(d - _dot(d, T)[:, None] * T)
    up = (v[1:] - s[1:]) + (v[:-1] - s[:-1])
    return d * np.where(_dot(d, up) < 0, -1.0, 1.0)[:, None]


def _offset_row(v, s, D):
    """Equilateral offset row: q_c = mid(v_{c-1}, v_c) + (√3/2)|e| D_{c-1} for
    c = 1..n-1, column 0 by :func:`_fill_ends`."""
    q = np.empty_like(v)
    h = np.linalg.norm(v[1:] - v[:-1], axis=1)
    q[1:] = 0.5 * (v[1:] + v[:-1]) + (SQRT3_2 * h)[:, None] * D
    return _fill_ends(q, v, s, 1, len(v) - 1)


# --------------------------------------------------------------------------- GGG

def _ggg_row(v, s, N):
    """One GGG prediction (paper §3.1, Eq. 13-15, Fig. 6) for the vertex
    normals N (n, 3) of V_{k-1} (rows 1..n-2 used); new row (n, 3)."""
    n = len(v)
    C = np.arange(2, n - 1)                       # full stencil
    u0 = v[C] - s[C]                              # U edge into v_c
    w0 = v[C - 1] - s[C - 2]                      # W edge into v_{c-1}
    dirU, _ = _unit(_reflect(u0, N[C]))
    dirW, _ = _unit(_reflect(w0, N[C - 1]))
    # Sauer's triangle (v_{c-1}, v_c, q_c): its angles at v_c and v_{c-1} equal
    # the vertical (opposite) angles of the existing stars (Eq. 12).
    alpha = _angle(v[C + 1] - v[C], s[C] - v[C])
    beta = _angle(v[C - 2] - v[C - 1], s[C - 2] - v[C - 1])
    gamma = np.pi - alpha - beta
    e = np.linalg.norm(v[C] - v[C - 1], axis=1)
    ok = (gamma > GAMMA_MIN) & (gamma < np.pi - GAMMA_MIN)
    sg = np.where(ok, np.sin(gamma), 1.0)
    # Law of sines: l_U is opposite the angle β at v_{c-1}, l_W opposite α.
    # Degenerate triangle: keep the incoming U and W edge lengths.
    lU = np.where(ok, e * np.sin(beta) / sg, np.linalg.norm(u0, axis=1))
    lW = np.where(ok, e * np.sin(alpha) / sg, np.linalg.norm(w0, axis=1))
    q = np.empty_like(v)
    q[C] = 0.5 * ((v[C] + lU[:, None] * dirU) + (v[C - 1] + lW[:, None] * dirW))   # Eq. 14-15
    return _fill_ends(q, v, s, 2, n - 2)


def _ggg(v, s, normal):
    """GGG propagation, new row (n, 3); ``normal`` as in :func:`propagate_row`."""
    if normal == "principal":
        # Eq. 13: n = unit(q0 - q1), the principal normal of V_{k-1}.
        q0, _ = _unit(v[1:-1] - v[:-2])
        q1, _ = _unit(v[2:] - v[1:-1])
        Np, Lp = _unit(q0 - q1)
        Nc = _chord_normals(v, s)[1:-1]
        # Straight rows have no principal normal: use the chord estimate there.
        N = np.zeros_like(v)
        N[1:-1] = np.where((Lp > PRINCIPAL_EPS)[:, None], Np, Nc)
        return _ggg_row(v, s, N)
    return _ggg_row(v, s, _chord_normals(v, s))


# --------------------------------------------------------------------------- AGG

def _agg_normals(v, s):
    """Surface normals at V_{k-1} for AGG (paper §3.2):
    n_c = unit((v_c - s_c) × (v_{c-1} - v_c)), and at c = 0 the one-sided
    unit((v_0 - s_0) × (v_0 - v_1)) (same orientation). Degenerate rows take
    the nearest valid one. Returns (n, 3)."""
    back = np.empty_like(v)
    back[1:] = v[:-1] - v[1:]
    back[0] = v[0] - v[1]
    N, L = _unit(np.cross(v - s, back))
    return _fill_invalid(N, L > 0)


def _agg_initial(v, s, N, C):
    """Equilateral first guess p'_{i+n} (paper §3.2) for the columns C:
    q' = mid + (√3/2)|e| d, d = unit((v_{c-1} - v_c) × n'), n' = unit(n_c + n_{c-1}),
    oriented away from V_{k-2}."""
    npr, _ = _unit(N[C] + N[C - 1])
    e = v[C - 1] - v[C]
    d, _ = _unit(np.cross(e, npr))
    up = (v[C] - s[C]) + (v[C - 1] - s[C - 1])
    d = d * np.where(_dot(d, up) < 0, -1.0, 1.0)[:, None]
    h = np.linalg.norm(e, axis=1)
    return 0.5 * (v[C] + v[C - 1]) + (SQRT3_2 * h)[:, None] * d


def _agg(v, s, sweeps, damping):
    """AGG propagation (paper §3.2, Eq. 16), new row (n, 3).

    Unknowns (t1, t2) of q'' = q' + t1 u' + t2 w', u' = q' - v_c,
    w' = q' - v_{c-1} (so q'' stays in the plane of the first triangle)::

        det(q'' - v_c,     v_c - s_c,         n_c)     = 0   (U geodesic at v_c)
        det(q'' - v_{c-1}, v_{c-1} - s_{c-2}, n_{c-1}) = 0   (W geodesic at v_{c-1})

    Since q'' - v_c = (1 + t1) u' + t2 w' and q'' - v_{c-1} = t1 u' + (1 + t2) w',
    this is the linear system [[g1, m12], [m21, g2]] (t1, t2) = -(g1, g2) with
    g1 = det(u', a, n_c), m12 = det(w', a, n_c), m21 = det(u', b, n_{c-1}),
    g2 = det(w', b, n_{c-1}), a, b the incoming U and W edges. All vertices are
    solved at once (Jacobi); each update is damped and its length bounded by
    MAX_STEP edge lengths. With the paper's fixed normals of V_{k-1} the
    vertices do not couple, so the sweeps converge to the exact solution of
    Eq. 16 like (1 - damping)^sweeps. A (nearly) singular system falls back to
    solving each equation for the variable it mainly depends on
    (t2 from the first, t1 from the second).
    """
    n = len(v)
    N = _agg_normals(v, s)
    C = np.arange(2, n)
    q = np.empty_like(v)
    qc = _agg_initial(v, s, N, C)
    a = v[C] - s[C]                                   # p_i - p_{i-n}
    b = v[C - 1] - s[C - 2]                           # p_{i-1} - p_{i-n-2}
    nc, nm = N[C], N[C - 1]
    h = np.linalg.norm(v[C] - v[C - 1], axis=1)
    # Scale each equation to O(1): t is dimensionless, u', w' ~ h.
    s1 = 1.0 / (np.linalg.norm(a, axis=1) * h)
    s2 = 1.0 / (np.linalg.norm(b, axis=1) * h)
    for _ in range(int(sweeps)):
        up, wp = qc - v[C], qc - v[C - 1]
        g1 = _det(up, a, nc) * s1
        m12 = _det(wp, a, nc) * s1
        m21 = _det(up, b, nm) * s2
        g2 = _det(wp, b, nm) * s2
        det = g1 * g2 - m12 * m21
        reg = np.abs(det) > 1e-8
        dd = np.where(reg, det, 1.0)
        t1 = np.where(reg, (-g1 * g2 + m12 * g2) / dd, 0.0)
        t2 = np.where(reg, (-g1 * g2 + m21 * g1) / dd, 0.0)
        # Singular: one equation per variable.
        t2 = np.where(~reg & (np.abs(m12) > 1e-4), -g1 / np.where(np.abs(m12) > 1e-4, m12, 1.0), t2)
        t1 = np.where(~reg & (np.abs(m21) > 1e-4), -g2 / np.where(np.abs(m21) > 1e-4, m21, 1.0), t1)
        step = t1[:, None] * up + t2[:, None] * wp
        qc = qc + damping * _clip_step(step, h)
    q[C] = qc
    return _fill_ends(q, v, s, 2, n - 1)


def _agg_offset(v, s):
    """Baseline of paper Fig. 16a: the equilateral first guess of §3.2 without
    the Eq. 16 adjustment (c = 1..n-1; column 0 extrapolated)."""
    n = len(v)
    N = _agg_normals(v, s)
    C = np.arange(1, n)
    q = np.empty_like(v)
    q[C] = _agg_initial(v, s, N, C)
    return _fill_ends(q, v, s, 1, n - 1)


# --------------------------------------------------------------------------- AAG

def _aag_lines(v, s):
    """Lines L_c = P_c ∩ P_{c-1} for c = 1..n-1 (paper §3.3, Fig. 10).

    P_c is the tangent plane at v_c of the A-net (planar vertex star), spanned
    by the U edge s_c -> v_c and the W edge s_{c-1} -> v_c: normal
    ν_c = unit((v_c - s_c) × (v_c - s_{c-1})), defined for c >= 1. Vertex v_0
    has no incoming W edge; its plane normal is extrapolated quadratically,
    ν_0 = unit(3 ν_1 - 3 ν_2 + ν_3), so that column 1 also gets a line. (The
    plain U/V extrapolation there is a poor guess, and column 1 is a boundary
    value of the geodesic sweeps, which carry its error into the row. On the
    catenoid test web this cuts the column-1 error by 2-3x against the plain
    extrapolation and makes E_c at V_{k-1} column 1 as small as elsewhere; the
    linear extrapolation 2 ν_1 - ν_2 is about 1.5x worse.)

    Returns (f, ell, h, b), each indexed by c - 1 (n-1 rows): foot points f,
    unit directions ell (oriented away from V_{k-2}: ell·b > 0), edge lengths
    h = |v_c - v_{c-1}|, and the tangent-plane direction b ⟂ edge, away from
    V_{k-2} (for a geodesic V_{k-1} its binormal), used by the equilateral
    start.

    Foot point: the point of L_c closest to the edge midpoint m_c (a vectorized
    choice instead of the sequential recursion Eq. 20; it only sets the origin
    of the parameter along L_c, the start height is set separately). For a
    geodesic row L_c passes within O(h²) of m_c.

    Guard: where the planes are nearly parallel (|ν_c × ν_{c-1}| < PLANES_EPS),
    L_c is nearly parallel to the edge, or the foot is more than an edge
    length from m_c, L_c is not trusted: the line through m_c along the
    tangent-plane direction orthogonal to the edge is used (the offset
    direction of the Fig. 20 baseline).
    """
    n = len(v)
    nu = np.zeros_like(v)
    nu[1:], L = _unit(np.cross(v[1:] - s[1:], v[1:] - s[:-1]))
    nu[1:] = _fill_invalid(nu[1:], L > 0)
    nu[0], _ = _unit(3.0 * nu[1] - 3.0 * nu[2] + nu[3])
    C = np.arange(1, n)
    A, Bn = nu[C], nu[C - 1]
    m = 0.5 * (v[C] + v[C - 1])
    e = v[C] - v[C - 1]
    T, h = _unit(e)
    up = v[C] - s[C]
    ell, sn = _unit(np.cross(A, Bn))
    # Closest point of {x : A·(x - v_c) = 0, Bn·(x - v_{c-1}) = 0} to m:
    # x = m + l1 A + l2 Bn with the 2×2 Gram system [[1, g], [g, 1]].
    g = _dot(A, Bn)
    r1 = _dot(A, v[C] - m)
    r2 = _dot(Bn, v[C - 1] - m)
    den = np.where(sn > PLANES_EPS, sn * sn, 1.0)
    l1 = (r1 - g * r2) / den
    l2 = (r2 - g * r1) / den
    f = m + l1[:, None] * A + l2[:, None] * Bn
    # Tangent-plane direction orthogonal to the edge, away from V_{k-2}.
    b, _ = _unit(np.cross(A + Bn, e))
    b, _ = _unit(b - _dot(b, T)[:, None] * T)
    b = b * np.where(_dot(b, up) < 0, -1.0, 1.0)[:, None]
    # Orient L_c along b, away from V_{k-2}. (The paper orients it along the
    # incoming U edge; where L_c is strongly tilted against the row, as on
    # twisted first curves, that test is ambiguous and can send q_c back.)
    ell = ell * np.where(_dot(ell, b) < 0, -1.0, 1.0)[:, None]
    bad = ((sn <= PLANES_EPS) | (np.abs(_dot(ell, T)) > LINE_EDGE_COS)
           | (np.linalg.norm(f - m, axis=1) > h))
    ell = np.where(bad[:, None], b, ell)
    f = np.where(bad[:, None], m, f)
    return f, ell, h, b


def _height_for_length(x, ell, length):
    """r >= 0 along the unit ell with |x + r ell| = length (x = f - parent);
    the closest approach -ell·x where no such r exists."""
    p = _dot(ell, x)
    disc = p * p - _dot(x, x) + length * length
    return -p + np.sqrt(np.maximum(disc, 0.0))


def _aag(v, s, sweeps, damping, start):
    """AAG propagation (paper §3.3, Eq. 20-22), new row (n, 3).

    q_c = f_c + r_c ell_c on L_c (c = 1..n-1, :func:`_aag_lines`). Start height:

    * ``"previous"`` (default): the U edge v_c q_c as long as the previous U
      edge s_c v_c, and the W edge v_{c-1} q_c as long as s_{c-2} v_{c-1}
      (average of the two r; U only at c = 1) — the previous strip's row height;
    * ``"equilateral"``: Eq. 21, the component of q - f along the binormal b
      of V_{k-1} equals (√3/2)|e|.

    Then ``sweeps`` Jacobi sweeps make V_k a discrete geodesic (Eq. 22) at
    c = 2..n-2: with n' = unit(u' × w') (the U and W edges arriving at q_c) and
    the neighbours q_{c±1} frozen, det(n', q_c - q_{c-1}, q_{c+1} - q_c) = 0 is
    linear in r_c, since (q - a) × (b - q) = (f - a) × (b - f) + r ell × (b - a).
    Updates are damped and bounded by MAX_STEP edge lengths. Columns 1 and
    n-1 keep their start heights: they are the two boundary values of this
    second-order condition along the row (their own geodesic conditions would
    need the extrapolated column 0 or a column n). Column 0 is extrapolated.
    """
    n = len(v)
    f, ell, h, bdir = _aag_lines(v, s)
    C = np.arange(1, n)
    if start == "equilateral":
        proj = np.abs(_dot(ell, bdir))
        r = SQRT3_2 * h / np.where(proj > 1e-3, proj, 1.0)
    else:
        rU = _height_for_length(f - v[C], ell, np.linalg.norm(v[C] - s[C], axis=1))
        rW = rU.copy()
        rW[1:] = _height_for_length(f[1:] - v[C[1:] - 1], ell[1:],
                                    np.linalg.norm(v[C[1:] - 1] - s[C[1:] - 2], axis=1))
        r = 0.5 * (rU + rW)
        # at c = 1 the U-length root can be the previous row's extrapolated
        # v_0 itself (it lies on L_1, as far from v_1 as s_1 is): a zero-length
        # W edge v_0 q_1, on which the next solve broke down (curve5: 3e-14 L
        # when rows were not optimized in between); take Eq. 21's start there
        qw = f + r[:, None] * ell
        flat = np.linalg.norm(qw - v[C - 1], axis=1) < MIN_W_EDGE * h
        if flat.any():
            proj = np.abs(_dot(ell, bdir))
            r = np.where(flat, SQRT3_2 * h / np.where(proj > 1e-3, proj, 1.0), r)
    q = np.empty_like(v)
    q[C] = f + r[:, None] * ell
    J = np.arange(2, n - 1)            # columns with both row neighbours
    j = J - 1                          # their index into f, ell, h, r
    for _ in range(int(sweeps)):
        qa, qb, qq = q[J - 1], q[J + 1], q[J]
        npr, _ = _unit(np.cross(qq - v[J], qq - v[J - 1]))        # Eq. 22, n'
        c0 = _det(f[j] - qa, qb - f[j], npr)
        c1 = _det(ell[j], qb - qa, npr)
        D = np.linalg.norm(qb - qa, axis=1)
        ok = np.abs(c1) > 1e-9 * D
        r_new = np.where(ok, -c0 / np.where(ok, c1, 1.0), r[j])
        dr = np.clip(r_new - r[j], -MAX_STEP * h[j], MAX_STEP * h[j])
        r[j] = r[j] + damping * dr
        q[J] = f[j] + r[j][:, None] * ell[j]
    return _fill_ends(q, v, s, 1, n - 1)


def _binormal_offset(v, s):
    """Baseline of paper Fig. 20 (left), used for GGG and AAG: offset along
    the binormals of V_{k-1} so that the triangles are equilateral."""
    return _offset_row(v, s, _offset_directions(v, s))


# --------------------------------------------------------------------------- public

def propagate_row(P, kind, method="paper", sweeps=10, ggg_normal="chord", *,
                  reverse=False, damping=None, aag_start="previous"):
    """The next row V_k of the web ``P``, shape (n, 3).

    Parameters
    ----------
    P : array (m, n, 3), m >= 2, n >= 4
        The web so far (rows V_0..V_{k-1}, k = m). Uses V_{k-1} and V_{k-2}.
    kind : {"GGG", "AGG", "AAG"}
    method : {"paper", "offset"}
        ``"paper"``: GGG §3.1 Eq. 13-15 (Sauer's triangle lengths), AGG §3.2
        Eq. 16, AAG §3.3 Eq. 20-22. ``"offset"``: the baselines of paper
        Fig. 16 / 20 — GGG and AAG: V_{k-1} offset along its binormals so that
        the triangles are equilateral; AGG: the equilateral first guess of
        §3.2 without the Eq. 16 adjustment.
    sweeps : int
        Adjustment sweeps for AGG and AAG (paper: 10-20). Ignored for GGG.
    ggg_normal : {"chord", "principal"}
        GGG surface normal at v_c. ``"chord"`` (reference code, default, more
        forgiving on unconverged rows): unit((v_c - s_c) × (v_{c+1} - v_{c-1})).
        ``"principal"`` (paper Eq. 13): the principal normal of V_{k-1}, with the
        chord estimate where the row is straight. The chord estimate uses a
        one-sided U edge, so it is off the surface normal by O(h) where the U
        curves bend; the principal normal is exact for a discrete geodesic row.
    reverse : bool
        Grow on the other side of V_0: the returned row goes *before* row 0
        (``np.concatenate([q[None], P])``). Implemented by turning the web by
        half a turn in index space, ``P[::-1, ::-1]`` — reversing only the rows
        would map the main diagonal to the mirrored one; reversing the columns
        too maps (r, c) -> (r+1, c+1) onto itself, keeps every family and its
        type — growing that web and reversing the new row back.
    damping : float in (0, 1], optional
        Factor applied to each sweep's update (default 0.5 for AGG, 0.7 for AAG).
    aag_start : {"previous", "equilateral"}
        AAG start height on L_c (see :func:`_aag`).

    Returns
    -------
    q : array (n, 3)
        The new row. Column-by-column rules and the extrapolated end columns
        are listed in the module docstring and :func:`_fill_ends`.
    """
    kind = check_kind(kind)
    P = _as_web(P)
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, not {method!r}")
    if ggg_normal not in GGG_NORMALS:
        raise ValueError(f"ggg_normal must be one of {GGG_NORMALS}, not {ggg_normal!r}")
    if aag_start not in AAG_STARTS:
        raise ValueError(f"aag_start must be one of {AAG_STARTS}, not {aag_start!r}")
    if int(sweeps) != sweeps or sweeps < 0:
        raise ValueError(f"sweeps must be a non-negative integer, not {sweeps!r}")
    if damping is None:
        damping = DAMPING.get(kind, 0.5)
    if not 0 < damping <= 1:
        raise ValueError(f"damping must lie in (0, 1], not {damping!r}")
    if reverse:
        R = np.ascontiguousarray(P[::-1, ::-1])
        q = propagate_row(R, kind, method, sweeps, ggg_normal, reverse=False,
                          damping=damping, aag_start=aag_start)
        return np.ascontiguousarray(q[::-1])
    v, s = P[-1], P[-2]
    if method == "offset":
        if kind == "AGG":
            return _agg_offset(v, s)
        return _binormal_offset(v, s)
    if kind == "GGG":
        return _ggg(v, s, ggg_normal)
    if kind == "AGG":
        return _agg(v, s, sweeps, damping)
    return _aag(v, s, sweeps, damping, aag_start)


def append_row(P, kind, reverse=False, **kwargs):
    """The web ``P`` (m, n, 3) grown by one row: shape (m+1, n, 3), the new row
    last, or first with ``reverse=True``. Keyword arguments go to
    :func:`propagate_row`."""
    P = _as_web(P)
    q = propagate_row(P, kind, reverse=reverse, **kwargs)
    if reverse:
        return np.concatenate([q[None], P], axis=0)
    return np.concatenate([P, q[None]], axis=0)


def propagation_error(P, kind, row=-2):
    """E_c (as :func:`solver.energy.evaluate` defines it) summed over
    the interior vertices of one row of the web P (m, n, 3), m >= 3.

    The default row -2 is V_{k-1} when P ends with a freshly propagated row
    V_k: the row whose constraints the propagation is meant to satisfy (paper
    Fig. 8: "E_agg evaluated on V_2"). The new row itself is on the boundary
    and carries no E_c. Returns a float (unit-free).
    """
    from .energy import evaluate  # lazy: the energy module is heavier

    P = np.asarray(P, dtype=np.float64)
    m = P.shape[0]
    r = row % m
    if not 1 <= r <= m - 2:
        raise ValueError(f"row {row} of a {m}-row web is a boundary row: it carries no E_c")
    return float(evaluate(P, kind).vertex_E_c[r].sum())
