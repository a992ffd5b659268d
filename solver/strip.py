"""First strips: the two rows V_0, V_1 a web grows from.

Conventions (``solver/web.py``): a web is an array of shape (m, n, 3), row r is
the polyline V_r, column c the U polyline, W the main diagonal
(r, c) -> (r+1, c+1). In a strip the vertex (1, c) is joined by U to (0, c)
and by W to (0, c-1): it hangs under the edge (0, c-1)-(0, c) of V_0, which
is the paper's triangle p_i p_{i-1} p_{i+n} (§3.1 inset, Fig. 7), with
p_i = (0, c), p_{i-1} = (0, c-1), p_{i+n} = (1, c).

* :func:`first_strip` builds V_1 from one curve V_0 (paper §3.1 "Choosing the
  initial strip" for GGG and AAG, §3.3 "Choosing the first strip"; §3.2
  "Choosing the initial strip" for AGG).
* :func:`strip_from_two_curves` stacks two given curves (paper Fig. 21).

All positions are in the modelling unit of the input; angles in degrees.
"""
from __future__ import annotations

import numpy as np

from . import curves as _curves
from .errors import InputError
from .web import check_kind

SQRT3_2 = np.sqrt(3.0) / 2.0

#: sin of the turning angle below which a polyline counts as straight at a vertex.
STRAIGHT_EPS = 1e-10


# --------------------------------------------------------------------------- helpers
# Shared with solver/propagate.py (private, vectorized over the points).

def _unit(X):
    """Row-wise unit vectors and norms of X (..., 3); zero vectors stay zero."""
    L = np.sqrt(np.einsum("...k,...k->...", X, X))
    return np.divide(X, L[..., None], out=np.zeros_like(X), where=L[..., None] > 0), L


def _dot(a, b):
    return np.einsum("...k,...k->...", a, b)


def _det(a, b, c):
    """Row-wise det(a, b, c) = (a × b) · c, each (..., 3)."""
    return _dot(np.cross(a, b), c)


def _bends(X, eps=STRAIGHT_EPS):
    """(k,) bool: True at inner vertices 1..k-2 where the polyline X (k, 3) turns
    (sin of the turning angle > eps); False at the two ends and where straight."""
    u, _ = _unit(np.diff(X, axis=0))
    s = np.linalg.norm(np.cross(u[:-1], u[1:]), axis=1)
    out = np.zeros(len(X), dtype=bool)
    out[1:-1] = s > eps
    return out


def consistent_binormals(X):
    """Discrete binormals of the polyline X (k, 3), k >= 3, with consistent signs.

    b_j = unit((p_{j+1} - p_j) × (p_j - p_{j-1})) (paper §2 "Discrete curves",
    the paper's sign), ends copied from their neighbours, straight vertices
    from the nearest bending one (:func:`solver.curves.binormals`). The raw
    binormal flips where the curve passes an inflection or where a nearly
    straight stretch wobbles; a strip built on it would zigzag. So each b_j is
    negated where b_j · b_{j-1} < 0 (cumulatively along the curve). The overall
    sign is then the one that agrees with the raw (paper-sign) binormals on the
    larger part of the curve, weighted by the turning, so a curve without
    inflections keeps exactly the paper's sign. Returns (k, 3) unit vectors.
    """
    B = _curves.binormals(X, eps=STRAIGHT_EPS)
    d = _dot(B[1:], B[:-1])
    flip = np.concatenate([[1.0], np.cumprod(np.where(d < 0, -1.0, 1.0))])
    u, _ = _unit(np.diff(X, axis=0))
    turn = np.zeros(len(X))
    turn[1:-1] = np.linalg.norm(np.cross(u[:-1], u[1:]), axis=1)
    if np.sum(flip * turn) < 0:
        flip = -flip
    return B * flip[:, None]


def _rotate_about(d, axis, theta):
    """Rotate the vectors d (k, 3) about the unit vectors axis (k, 3) by the
    angles theta (k,) in radians, right-hand rule (Rodrigues)."""
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    return d * c + np.cross(axis, d) * s + axis * (_dot(axis, d)[:, None] * (1.0 - c))


def _edge_parameter(X):
    """Linear parameter in [0, 1] along the curve for every edge (c-1, c),
    c = 1..k-1, shape (k-1,): arc length of the edge midpoint, measured from
    the first edge's midpoint to the last one's, so the first and last
    triangles get exactly the start and end values."""
    s = _curves.arc_length(X)
    mid = 0.5 * (s[:-1] + s[1:])
    span = mid[-1] - mid[0]
    if not span > 0:
        return np.zeros(len(mid))
    return (mid - mid[0]) / span


def _check_float(x, name):
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise InputError(f"{name}={x!r} is not a number") from None
    if not np.isfinite(v):
        raise InputError(f"{name}={x!r} is not finite")
    return v


# --------------------------------------------------------------------------- first strips

PLACEMENTS = ("binormal", "ruling")

#: "ruling" placement: planes closer than this (sin of their angle) are parallel.
RULING_PLANES_EPS = 1e-3
#: "ruling" placement: rulings tilted further than this from the binormal
#: (cos of the angle) fall back to the binormal.
RULING_MIN_COS = 0.3


def first_strip(curve, kind, flip_side=False, width_start=1.0, width_end=1.0,
                tilt_start=0.0, tilt_end=0.0, *, placement="binormal"):
    """First strip (rows V_0, V_1) of a web of ``kind`` from one curve V_0.

    Parameters
    ----------
    curve : array (n, 3)
        V_0, n >= 3 points in curve order (modelling unit). Checked with
        :func:`solver.curves.check_curve` (no NaN, no repeated points, not
        closed, not straight).
    kind : {"GGG", "AGG", "AAG"}
    flip_side : bool
        Build V_1 on the other side (negates the offset direction d).
    width_start, width_end : float > 0
        Height factor w of the triangles, interpolated linearly in arc length
        from the first edge to the last; w = 1 gives equilateral triangles.
    tilt_start, tilt_end : float, degrees, |tilt| < 90
        Tilt θ of the triangles, interpolated like the width: d is rotated by θ
        about the edge direction unit(p_c - p_{c-1}) (right-hand rule).
    placement : {"binormal", "ruling"}, keyword only
        GGG and AAG only. ``"binormal"`` (default): the paper's text (§3.1, and
        §3.3 for AAG), described below. ``"ruling"``: the paper's *code* for
        AAG (its ``AAGPlanIntersect``): the apex lies on the
        line R_c where the rectifying planes of V_0 at p_{c-1} and p_c meet
        (the ruling of the discrete rectifying developable; for a geodesic
        V_0 these planes are the surface's tangent planes, so R_c is the
        direction conjugate to V_0), at the equilateral height (√3/2)|e| w_c
        measured along d_c (as in paper Eq. 21), then tilted like d. This makes the
        half vertex stars of V_0 planar, as the A-net construction of AAG
        propagation (:func:`solver.propagate.propagate_row`) does for every
        later row, and from a ``"binormal"`` strip of a twisted curve
        (curve5.obj) its first rows come out strongly distorted. Edges where
        the planes are nearly parallel (straight stretch), the ruling is tilted
        by more than acos(RULING_MIN_COS) from d, or it passes more than an
        edge length from the edge midpoint use the binormal placement.

    Returns
    -------
    P : array (2, n, 3)
        ``P[0]`` is V_0 (a copy of ``curve``), ``P[1]`` is V_1.

    Construction, for every edge (c-1, c) of V_0, c = 1..n-1::

        p_(1,c) = (p_{c-1} + p_c)/2 + (√3/2) |p_c - p_{c-1}| w_c d_c

    * GGG, AAG (paper §3.1 "Choosing the initial strip"; §3.3 reuses it):
      V_0 should be close to a geodesic, so the triangle lies in the discrete
      rectifying plane of V_0, spanned by the edge and the average binormal:
      d_c = unit(b_{c-1} + b_c) with b the sign-consistent discrete binormals
      (:func:`consistent_binormals`).
    * AGG (paper §3.2 "Choosing the initial strip", Fig. 7): V_0 is asymptotic,
      so its binormal is the surface normal ν; the triangle lies in the
      discrete osculating plane: ν_c = unit(b_{c-1} + b_c),
      d_c = unit((p_{c-1} - p_c) × ν_c). (The paper's text says the normals are
      the *principal* normals of V_0 there, which would put the triangle in the
      rectifying plane; its code, and the AGG.obj strip, use the binormal, as
      here.)

    Both b_{c-1} and b_c are orthogonal to the edge (c-1, c), so d_c ⟂ edge and
    the triangle (p_{c-1}, p_c, p_(1,c)) is equilateral for w = 1, θ = 0 (d is
    re-orthogonalized to the edge anyway, for rounding).

    Vertex (1, 0) hangs under no edge. It is extrapolated as a parallelogram:
    p_(1,0) = p_(1,1) - (p_1 - p_0), so the U edge at column 0 is parallel to the
    one at column 1 and the first V_1 edge is parallel to the first V_0 edge.
    """
    kind = check_kind(kind)
    if placement not in PLACEMENTS:
        raise ValueError(f"placement must be one of {PLACEMENTS}, not {placement!r}")
    if placement == "ruling" and kind == "AGG":
        raise ValueError("placement='ruling' is for GGG and AAG strips (V_0 geodesic), not AGG")
    X = _curves.check_curve(curve, name="first curve V_0", min_points=3)
    X = np.array(X, dtype=np.float64, copy=True)
    ws, we = _check_float(width_start, "width_start"), _check_float(width_end, "width_end")
    ts, te = _check_float(tilt_start, "tilt_start"), _check_float(tilt_end, "tilt_end")
    # named as the command line and a design file name them (Blender's
    # Width/Tilt Start/End sliders cannot leave these ranges)
    for flag, w in (("--width-start", ws), ("--width-end", we)):
        if not w > 0:
            raise InputError(f"{flag} must be positive (a factor of the first strip's triangle "
                             f"height), not {w:g}")
    for flag, t in (("--tilt-start", ts), ("--tilt-end", te)):
        if not abs(t) < 90:
            raise InputError(f"{flag} must lie strictly between -90 and 90 degrees, not {t:g}")

    B = consistent_binormals(X)
    E = X[1:] - X[:-1]                      # edge (c-1, c) at index c-1
    T, L = _unit(E)
    nu, _ = _unit(B[:-1] + B[1:])           # sign-consistent, so no cancellation
    if kind == "AGG":
        d = np.cross(-E, nu)                # (p_{c-1} - p_c) × ν: osculating plane
    else:
        d = nu                              # binormal: rectifying plane
    d, _ = _unit(d - _dot(d, T)[:, None] * T)
    if flip_side:
        d = -d
    lam = _edge_parameter(X)
    w = ws + lam * (we - ws)
    theta = np.radians(ts + lam * (te - ts))
    mid = 0.5 * (X[:-1] + X[1:])
    offset = (SQRT3_2 * L * w)[:, None] * d
    if placement == "ruling":
        offset = _ruling_offsets(X, B, mid, T, L, d, offset)
    Q = np.empty_like(X)
    Q[1:] = mid + _rotate_about(offset, T, theta)
    Q[0] = Q[1] - (X[1] - X[0])
    return np.stack([X, Q])


def _ruling_offsets(X, B, mid, T, L, d, offset):
    """Apex offsets from the edge midpoints (n-1, 3) for placement="ruling"
    (see :func:`first_strip`); ``offset`` holds the binormal ones, used where
    the ruling is not trusted. The rectifying plane at the inner vertex p_j
    has the normal ν_j = unit(t_j × b_j) (the principal normal, made
    sign-consistent through b), t_j the edge bisector. At the two ends the
    plane is not defined by the curve; ν is extrapolated linearly,
    ν_0 = unit(2 ν_1 - ν_2) (so is ν_0 of the AAG propagation). On curve5.obj
    this keeps four unoptimized AAG propagation rows at E_c ≈ 1e-3 per row,
    against growth to E_c ≈ 3 with ν_0 = unit(t_0 × b_0) from the end edge.
    Needs n >= 4 for the extrapolation; n = 3 copies the middle normal."""
    u, _ = _unit(np.diff(X, axis=0))
    t, _ = _unit(u[:-1] + u[1:])
    nu = np.empty_like(X)
    nu[1:-1], _ = _unit(np.cross(t, B[1:-1]))
    if len(X) >= 4:
        nu[0], _ = _unit(2.0 * nu[1] - nu[2])
        nu[-1], _ = _unit(2.0 * nu[-2] - nu[-3])
    else:
        nu[0] = nu[-1] = nu[1]
    A, Bn = nu[1:], nu[:-1]                      # planes at p_c and p_{c-1}
    ell, sn = _unit(np.cross(A, Bn))
    ell = ell * np.where(_dot(ell, d) < 0, -1.0, 1.0)[:, None]
    # Point of the line closest to the midpoint (2×2 Gram system, as in
    # solver.propagate._aag_lines).
    g = _dot(A, Bn)
    r1 = _dot(A, X[1:] - mid)
    r2 = _dot(Bn, X[:-1] - mid)
    den = np.where(sn > RULING_PLANES_EPS, sn * sn, 1.0)
    f = mid + ((r1 - g * r2) / den)[:, None] * A + ((r2 - g * r1) / den)[:, None] * Bn
    cos = _dot(ell, d)
    height = np.linalg.norm(offset, axis=1)       # (√3/2)|e| w along d (as in Eq. 21)
    ruled = f - mid + (height / np.where(cos > 0, cos, 1.0))[:, None] * ell
    bad = ((sn <= RULING_PLANES_EPS) | (cos < RULING_MIN_COS)
           | (np.linalg.norm(f - mid, axis=1) > L))
    return np.where(bad[:, None], offset, ruled)


def _resample(X, count):
    """Resample X (k, 3) to ``count`` points equally spaced in arc length."""
    return _curves.resample(X, count)


def strip_from_two_curves(V0, V1):
    """Strip from two given curves (paper Fig. 21), shape (2, n, 3).

    ``V0`` (n, 3) is used as given; ``V1`` (k, 3) becomes row 1, resampled by
    arc length to n points (first and last points kept) if k != n. The curves
    are used in the given order: V1[0] should be near V0[0], and vertex
    (1, c) is joined by U to (0, c) and by W to (0, c-1), so V1 should lie
    roughly half an edge "ahead" of V0 for well-shaped triangles (as in
    :func:`first_strip`). Raises InputError for bad shapes, NaN, fewer than 2
    points, a V1 of zero length, or a V1 point on V0 (a U or W edge of
    length 0).
    """
    A = np.asarray(V0, dtype=np.float64)
    Bc = np.asarray(V1, dtype=np.float64)
    for name, X in (("V0", A), ("V1", Bc)):
        if X.ndim != 2 or X.shape[1] != 3:
            raise InputError(f"{name} has shape {X.shape}: a curve is a (points, 3) array")
        if len(X) < 2:
            raise InputError(f"{name} has {_curves.points_text(len(X))}: give at least 2")
        bad = ~np.isfinite(X).all(axis=1)
        if bad.any():
            raise InputError(f"{name} has a NaN or infinite coordinate at point {int(np.argmax(bad))}")
    if len(Bc) != len(A):
        Bc = _resample(Bc, len(A))
    # every triangle of the strip needs its U edge (1, c)-(0, c) and its W
    # edge (1, c)-(0, c-1): a V_1 point on V_0 leaves a degenerate triangle
    size = max(_curves._size(A), 1e-300)
    u = np.linalg.norm(Bc - A, axis=1)
    w = np.linalg.norm(Bc[1:] - A[:-1], axis=1)
    for what, d, off in (("U", u, 0), ("W", w, 1)):
        bad = d <= _curves.CLOSE_TOL * size
        if bad.any():
            c = int(np.argmax(bad)) + off
            raise InputError(f"V_1 point {c} lies on V_0 (its {what} edge to V_0 has length 0): "
                             "the first strip needs V_1 beside V_0; move V_1 away from V_0")
    return np.stack([A.copy(), np.array(Bc, dtype=np.float64, copy=True)])
