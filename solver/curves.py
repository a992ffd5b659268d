"""Polyline utilities for designer curves (V_0, V_1, guide curves).

A curve is a float array ``X`` of shape (k, 3): points p_0 .. p_{k-1} in curve
order, in the modelling unit. Everything here is vectorized over the points.

Discrete Frenet frame (paper §2, "Discrete curves"), with unit edges
e_i = unit(p_{i+1} - p_i):

* tangent         t_i   = unit(e_{i-1} + e_i),
* principal normal n^p_i = unit(e_i - e_{i-1})  (points to the centre of curvature),
* binormal        b_i   = unit((p_{i+1} - p_i) × (p_i - p_{i-1})).

The binormal sign is the paper's and the reference code's (``PolyOpt::init``):
it is the *negative* of the textbook Frenet binormal, so (t, n^p, b) is a
left-handed frame, t × n^p = -b and n^p = t × b. The sign matters only for which
side a first strip goes by default; it does not enter any energy (all squared).
"""
from __future__ import annotations

import numpy as np

from .errors import InputError

#: Curves closer than this (relative to their size) count as closed / repeated.
CLOSE_TOL = 1e-9
#: Coordinates the solver computes with: products of four lengths (normals
#: from cross products, their squares) must neither overflow nor underflow
#: in double precision. Inputs of 1e-70 .. 1e70 across were measured to give
#: the same webs as unit-sized ones; beyond about 1e100 the fold check and
#: the repeated-point test fail (false "coincide" / "folds over" messages).
MAX_COORD = 1e50
MIN_SIZE = 1e-50
#: A curve that turns by more than this at a vertex (degrees; 180 = the
#: polyline reverses) doubles back on itself: its first strip and every row
#: grown from it fold there (flipped quads that the solver calls converged).
MAX_TURN_DEG = 170.0


def _as_curve(X, name="curve", min_points=1):
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != 3:
        raise InputError(f"{name} has shape {X.shape}: a curve is a (points, 3) array")
    if len(X) < min_points:
        raise InputError(f"{name} has {points_text(len(X))}: give at least {min_points}")
    return X


def points_text(k: int) -> str:
    """'no points', 'only 1 point', 'only 3 points'."""
    return "no points" if k == 0 else f"only {k} point{'' if k == 1 else 's'}"


def _unit(v, axis=-1):
    """Unit vectors and norms; zero vectors stay zero (no NaN)."""
    L = np.linalg.norm(v, axis=axis, keepdims=True)
    return np.divide(v, L, out=np.zeros_like(v), where=L > 0), L[..., 0]


def _size(X):
    """Diagonal of the axis-aligned bounding box of the points (the curve's size)."""
    return float(np.linalg.norm(X.max(axis=0) - X.min(axis=0)))


def _turning(X):
    """Per inner vertex j = 1..k-2: ``cr`` = e_{j-1} × e_j of the *unit* edges
    (shape (k-2, 3), the textbook Frenet direction) and ``s`` = |cr| = sin of the
    turning angle, i.e. the cross product relative to the edge lengths."""
    u, _ = _unit(np.diff(X, axis=0))
    cr = np.cross(u[:-1], u[1:])
    return cr, np.linalg.norm(cr, axis=1)


# --------------------------------------------------------------------------- lengths

def arc_length(X):
    """Cumulative arc length at each point, shape (k,): s_0 = 0, s_{k-1} = length."""
    X = _as_curve(X)
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(X, axis=0), axis=1))])


def length(X):
    """Total length of the polyline (float, modelling unit)."""
    return float(arc_length(X)[-1])


def resample(X, count):
    """Resample polyline ``X`` (k, 3) to ``count`` points equally spaced in arc
    length along the polyline (linear interpolation on its edges).

    The first and last points are kept exactly. Zero-length edges are harmless.
    Returns shape (count, 3). InputError for count < 2 or a curve of zero length.
    """
    X = _as_curve(X, min_points=2)
    if int(count) != count or count < 2:
        raise InputError(f"cannot resample to {count!r} points: give an integer of at least 2")
    count = int(count)
    if not np.isfinite(X).all():
        raise InputError("cannot resample a curve with NaN or infinite coordinates")
    s = arc_length(X)
    total = s[-1]
    if not total > 0:
        raise InputError("cannot resample a curve of zero length: all its points coincide")
    t = np.linspace(0.0, total, count)
    # Segment j holds s_j <= t < s_{j+1}; side="right" skips zero-length edges.
    j = np.clip(np.searchsorted(s, t, side="right") - 1, 0, len(X) - 2)
    seg = s[j + 1] - s[j]
    f = np.divide(t - s[j], seg, out=np.zeros_like(t), where=seg > 0)
    out = X[j] + f[:, None] * (X[j + 1] - X[j])
    out[0], out[-1] = X[0], X[-1]
    return out


# --------------------------------------------------------------------------- frames

def binormals(X, eps=1e-10):
    """Unit binormals per point, shape (k, 3), paper sign
    b_j = unit((p_{j+1} - p_j) × (p_j - p_{j-1})) for 1 <= j <= k-2.

    Ends copy their neighbour (b_0 = b_1, b_{k-1} = b_{k-2}). Where the curve is
    straight at j (sin of the turning angle <= ``eps``) the binormal is
    undefined and is copied from the nearest vertex where it is defined (the
    reference code used (0, 0, 1), which makes strips jump). A curve straight
    everywhere gets one fixed unit vector perpendicular to its chord.
    Needs k >= 3.
    """
    X = _as_curve(X, min_points=3)
    cr, s = _turning(X)
    k = len(X)
    valid = np.flatnonzero(s > eps)
    if valid.size == 0:
        d, _ = _unit(X[-1] - X[0])
        axis = np.eye(3)[int(np.argmin(np.abs(d)))]
        b, _ = _unit(np.cross(d, axis))
        return np.tile(b, (k, 1))
    b_in = -cr / s[:, None].clip(min=np.finfo(float).tiny)  # paper sign = -Frenet
    # Nearest valid inner vertex (index into 0..k-3) for every point 0..k-1.
    inner = np.clip(np.arange(k) - 1, 0, k - 3)
    pos = np.searchsorted(valid, inner)
    left = valid[np.clip(pos - 1, 0, valid.size - 1)]
    right = valid[np.clip(pos, 0, valid.size - 1)]
    near = np.where(np.abs(inner - left) <= np.abs(right - inner), left, right)
    return b_in[near]


def frames(X, eps=1e-10):
    """Discrete Frenet frames (paper §2): ``(T, N, B)``, each shape (k, 3), unit.

    T_i = unit(e_{i-1} + e_i) (ends: the end edge), B from :func:`binormals`
    made exactly orthogonal to T, N = T × B = unit(e_i - e_{i-1}) wherever the
    curve bends (pointing to the centre of curvature). Orthonormal at every point.
    """
    X = _as_curve(X, min_points=3)
    u, _ = _unit(np.diff(X, axis=0))
    T = np.concatenate([u[:1], u[:-1] + u[1:], u[-1:]], axis=0)
    T, L = _unit(T)
    # Hairpin (e_i = -e_{i-1}) or zero edges: fall back to the outgoing edge.
    fallback = np.concatenate([u, u[-1:]], axis=0)
    T = np.where((L > 1e-12)[:, None], T, fallback)
    B = binormals(X, eps)
    B, _ = _unit(B - np.sum(B * T, axis=1, keepdims=True) * T)
    N = np.cross(T, B)
    return T, N, B


# --------------------------------------------------------------------------- checks

def inflections(X, threshold_deg=60.0, straight_tol=1e-2):
    """Vertices near which the discrete curvature vector flips, sorted int array.

    The discrete binormal at inner vertex j is unit(e_{j-1} × e_j). Vertices where
    the polyline is nearly straight (sin of the turning angle below
    ``straight_tol`` times the largest one on the curve, or exactly zero) have an
    ill-defined binormal and are skipped; the binormals of successive remaining
    vertices are compared. A flip is b · b' < -cos(threshold_deg) (the binormal
    turns by more than 180° - threshold). A flip spread over two steps (a lone
    sideways binormal between two opposite ones, as torsion near a 3D inflection
    can give) is caught by also comparing every second remaining binormal.

    The reported vertex is the middle of a skipped straight stretch, the flatter
    of two adjacent vertices, or the sideways vertex of a two-step flip.
    Smooth curves of one bending sense (arcs, helices, curve5.obj) give none.
    """
    X = _as_curve(X)
    if len(X) < 4:
        return np.zeros(0, dtype=int)
    cr, s = _turning(X)
    smax = float(s.max())
    if not smax > 0:
        return np.zeros(0, dtype=int)
    keep = np.flatnonzero(s > max(straight_tol * smax, 1e-12))  # indices into inner vertices
    if keep.size < 2:
        return np.zeros(0, dtype=int)
    b = cr[keep] / s[keep, None]
    lim = -np.cos(np.radians(threshold_deg))
    d1 = np.sum(b[:-1] * b[1:], axis=1)
    f1 = d1 < lim
    a, c = keep[:-1][f1], keep[1:][f1]
    one = np.where(c - a > 1, (a + c) // 2, np.where(s[a] <= s[c], a, c))
    if keep.size >= 3:
        d2 = np.sum(b[:-2] * b[2:], axis=1)
        f2 = (d2 < lim) & ~f1[:-1] & ~f1[1:]
        two = keep[1:-1][f2]
    else:
        two = np.zeros(0, dtype=int)
    return np.unique(np.concatenate([one, two])).astype(int) + 1  # inner index -> vertex index


def check_no_inflection(X, name="curve", reason=None, **kwargs):
    """InputError naming the first inflection vertex of ``X``, if it has one.

    ``reason`` says why it matters; the default is the AAG requirement (paper
    §3.3). Keyword arguments go to :func:`inflections`. Returns ``X`` as float.
    """
    X = _as_curve(X, name)
    idx = inflections(X, **kwargs)
    if idx.size:
        why = reason or "AAG webs need a first curve without inflections (paper §3.3)"
        more = f" (and {idx.size - 1} more)" if idx.size > 1 else ""
        raise InputError(
            f"{name} has an inflection near vertex {int(idx[0])}{more}: {why}; "
            f"edit the curve so it bends to one side only, or use a part of it")
    return X


def _beyond(x, limit) -> str:
    """x (> limit) with enough digits to show that it is above the limit."""
    for digits in (3, 6, 9, 17):
        t = f"{x:.{digits}g}"
        if float(t) > limit:
            return t
    return repr(x)


def check_magnitude(X, name="curve"):
    """InputError unless the finite points X (..., 3) lie within |x| <= MAX_COORD
    and span at least MIN_SIZE (the range the solver computes with)."""
    X = np.asarray(X, dtype=np.float64).reshape(-1, 3)
    if X.size == 0:
        return
    big = float(np.abs(X).max())
    if big > MAX_COORD:
        raise InputError(f"{name} has coordinates up to {_beyond(big, MAX_COORD)}, beyond the {MAX_COORD:.0e} the "
                         "solver computes with: rescale it (change the modelling unit)")
    size = float(np.abs(X.max(axis=0) - X.min(axis=0)).max())
    if size == 0:  # not a scale problem: rescaling cannot separate them
        raise InputError(f"all points of {name} coincide: give distinct points (an object "
                         "scale of 0 collapses them)")
    if size < MIN_SIZE:
        raise InputError(f"{name} spans only {size:.3g}, below the {MIN_SIZE:.0e} the solver "
                         "computes with: rescale it (change the modelling unit)")


def check_curve(X, name="curve", min_points=4, cyclic=False, straight_tol=1e-6, turn_back=True,
                straight_why="a web needs a curved first curve", fewer_hint=""):
    """Validate a designer curve (k, 3); return it as a float64 array.

    InputError (one line, naming the point) for: a wrong shape; NaN or inf;
    fewer than ``min_points`` points; coordinates outside the range the
    solver computes with (:func:`check_magnitude`); two consecutive points
    that coincide (within 1e-9 of the curve's size); a curve that turns back
    on itself (turning angle above MAX_TURN_DEG at a point); a closed curve
    (first point equals the last within 1e-9 of its size, or
    ``cyclic=True``); a straight curve (every point within ``straight_tol`` ×
    size of one line). ``turn_back=False`` skips the turn-back test: for a
    dense curve that is resampled before use, where one jittered point may
    step back without the resampled curve doing so (the caller checks that).
    ``fewer_hint`` ends the too-few-points message (how the caller's user
    can get more points).
    """
    X = _as_curve(X, name)
    bad = ~np.isfinite(X).all(axis=1)
    if bad.any():
        raise InputError(f"{name} has a NaN or infinite coordinate at point {int(np.argmax(bad))}: fix the curve")
    k = len(X)
    if k < min_points:
        raise InputError(f"{name} has {points_text(k)}: give at least {min_points}{fewer_hint}")
    check_magnitude(X, name)
    size = _size(X)
    if cyclic:
        raise InputError(f"{name} is a cyclic (closed) curve: the solver needs an open curve; cut it open")
    e = np.linalg.norm(np.diff(X, axis=0), axis=1)
    rep = e <= CLOSE_TOL * size
    if rep.any():
        j = int(np.argmax(rep))
        raise InputError(f"{name} repeats a point: points {j} and {j + 1} coincide; remove one of them")
    u = np.diff(X, axis=0) / e[:, None]
    back = np.sum(u[:-1] * u[1:], axis=1) < np.cos(np.radians(MAX_TURN_DEG))
    if turn_back and back.any():
        j = int(np.argmax(back)) + 1
        turn = float(np.degrees(np.arccos(np.clip(np.dot(u[j - 1], u[j]), -1.0, 1.0))))
        raise InputError(
            f"{name} turns back on itself at point {j} (by {turn:.0f} degrees, more than "
            f"{MAX_TURN_DEG:.0f}): the web would fold there; remove or move that point")
    if np.linalg.norm(X[-1] - X[0]) <= CLOSE_TOL * size:
        raise InputError(
            f"{name} is closed (its last point {k - 1} equals its first): the solver needs an open curve; "
            f"remove the last point or cut the curve open")
    Y = X - X.mean(axis=0)
    # Distance of every point from the best-fit line (principal axis).
    axis = np.linalg.svd(Y, full_matrices=False)[2][0]
    dist = np.linalg.norm(Y - np.outer(Y @ axis, axis), axis=1)
    if dist.max() <= straight_tol * size:
        raise InputError(
            f"{name} is straight (all {k} points on one line): {straight_why}; bend it")
    return X


def check_web(P, name="the web", straight_tol=1e-6):
    """Validate a web or strip P (m, n, 3) given as input; return it as float64.

    InputError (one line) for: a wrong shape; NaN or inf; coordinates
    outside the range the solver computes with (:func:`check_magnitude`);
    two neighbouring vertices of a row or a column, or two opposite corners
    of a quad, that coincide (within 1e-9 of the web's size: a zero-length
    edge, on which the energy's unit edges are undefined, so every solver
    step is rejected); all points
    within ``straight_tol`` × size of one line (no surface at all). The
    vertex is named by index i = r·n + c, row and column.
    """
    P = np.asarray(P, dtype=np.float64)
    if P.ndim != 3 or P.shape[2] != 3:
        raise InputError(f"{name} has shape {P.shape}: a web is a (rows, cols, 3) array")
    m, n = P.shape[:2]
    X = P.reshape(-1, 3)
    bad = ~np.isfinite(X).all(axis=1)
    if bad.any():
        j = int(np.argmax(bad))
        raise InputError(f"{name} has a NaN or infinite coordinate at vertex {j} "
                         f"(row {j // n}, column {j % n}): fix the web")
    check_magnitude(X, name)
    tol = CLOSE_TOL * _size(X)
    for axis, what, (dr, dc) in ((1, "row", (0, 1)), (0, "column", (1, 0))):
        if P.shape[axis] < 2:
            continue
        e = np.linalg.norm(np.diff(P, axis=axis), axis=2)
        zero = e <= tol
        if zero.any():
            r, c = np.unravel_index(int(np.argmax(zero)), zero.shape)
            r2, c2 = r + dr, c + dc
            raise InputError(
                f"{name} has a zero-length {what} edge: vertex {r2 * n + c2} (row {r2}, column {c2}) "
                f"coincides with vertex {r * n + c} (row {r}, column {c}); move or remove it")
    if m >= 2 and n >= 2:
        # the W diagonals, of either orientation (the diagonal test comes later):
        # a quad with two opposite corners on one point has no W edge or no plane
        for (r0, c0), (r1, c1) in (((0, 0), (1, 1)), ((0, 1), (1, 0))):
            a = P[r0:m - 1 + r0, c0:n - 1 + c0]
            b = P[r1:m - 1 + r1, c1:n - 1 + c1]
            zero = np.linalg.norm(b - a, axis=2) <= tol
            if zero.any():
                r, c = np.unravel_index(int(np.argmax(zero)), zero.shape)
                i, j = (r + r0) * n + c + c0, (r + r1) * n + c + c1
                raise InputError(
                    f"{name} has a zero-length diagonal: vertex {j} (row {j // n}, column "
                    f"{j % n}) coincides with vertex {i} (row {i // n}, column {i % n}), the "
                    "opposite corner of their quad; move one of them")
    Y = X - X.mean(axis=0)
    axis = np.linalg.eigh(Y.T @ Y)[1][:, -1]  # principal axis (3 x 3: cheap for any web)
    dist = np.linalg.norm(Y - np.outer(Y @ axis, axis), axis=1)
    if dist.max() <= straight_tol * _size(X):
        raise InputError(f"all {len(X)} points of {name} lie on one line: a web needs a surface; "
                         "check the file (or its --cols)")
    return P
