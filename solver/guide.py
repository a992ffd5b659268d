"""Guide curves (paper §3.2 "Curve guided AGG generation", Eq. 17-19).

A guide curve G steers the boundary column of the web through one end of
V_0. It must start at that end; :func:`align_guide` moves and rotates it
there as the paper describes (§3.2; its code's ``TransRotateAGG``):
its first edge is turned into the plane spanned by V_0's tangent t and
principal normal N at that end (the tangent plane when V_0 is asymptotic,
AGG), at ``angle`` degrees from N towards t (inward); then it is rotated about
that first edge by ``rotation`` degrees (right-hand rule). For GGG, whose V_0
is a geodesic, the plane is the rectifying plane span(t, b).

Lean. With the main diagonal, row 1's vertex (1, 0) hangs beyond V_0's first
point and (1, n-1) over V_0's last edge: the boundary column leans outward at
the first point and inward at the last. A guide must lean the same way as
the column it steers; :func:`attach_guide` says when V_0 has to be reversed
for that.
"""
from __future__ import annotations

import numpy as np

from .errors import InputError


def _unit(v):
    return v / np.linalg.norm(v)


def _end_frame(V0, end: int):
    """(point, inward unit tangent t, unit binormal b, principal normal N) of
    V_0 at end 0 (first point) or -1 (last point)."""
    V0 = np.asarray(V0, float)
    if end == 0:
        p, q, r = V0[0], V0[1], V0[2]
    else:
        p, q, r = V0[-1], V0[-2], V0[-3]
    t = _unit(q - p)
    # polyline binormal at the vertex next to the end, with the paper's and
    # the reference code's sign: (p_{j-1} - p_j) x (p_{j+1} - p_j)
    b = np.cross(p - q, r - q)
    if np.linalg.norm(b) < 1e-12 * np.linalg.norm(q - p) ** 2:
        raise InputError("V_0 is straight at its end: a guide curve cannot be aligned there")
    b = _unit(b)
    N = _unit(np.cross(b, t))
    return p, t, b, N


def _rotation(a, b):
    """Rotation matrix taking unit vector a onto unit vector b (Rodrigues)."""
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if c < -1 + 1e-12:  # opposite: rotate by pi about any axis orthogonal to a
        axis = _unit(np.cross(a, [1.0, 0, 0]) if abs(a[0]) < 0.9 else np.cross(a, [0, 1.0, 0]))
        return 2 * np.outer(axis, axis) - np.eye(3)
    Vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + Vx + Vx @ Vx / (1 + c)


def align_guide(G, V0, kind: str, angle: float = 0.0, rotation: float = 0.0):
    """Move G to the end of V_0 nearer to G's first point and rotate it there.

    G: (k, 3) guide polyline, V0: (n, 3) first curve, kind: 'AGG' or 'GGG',
    angle, rotation in degrees (the rotation right-handed about the turned
    first edge's direction). Returns the aligned (k, 3) polyline.
    """
    G = np.asarray(G, float)
    V0 = np.asarray(V0, float)
    end = 0 if np.linalg.norm(G[0] - V0[0]) <= np.linalg.norm(G[0] - V0[-1]) else -1
    p, t, b, N = _end_frame(V0, end)
    base = N if kind == "AGG" else b
    th = np.radians(angle)
    a = _unit(np.cos(th) * base + np.sin(th) * t)
    R = _rotation(_unit(G[1] - G[0]), a)
    X = (G - G[0]) @ R.T
    ph = np.radians(rotation)
    Ra = (np.cos(ph) * np.eye(3) + (1 - np.cos(ph)) * np.outer(a, a)
          + np.sin(ph) * np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]]))
    return X @ Ra.T + p


def attach_guide(G, V0, tol: float = 1e-6):
    """Which end of V_0 the guide starts at, and whether V_0 must be reversed.

    Returns ``(reverse, column_after)``: reverse V_0 when the guide leans
    against the boundary column at its end (see module docstring); the guide
    then steers column ``column_after`` (0 or n-1) of the web built on the
    (possibly reversed) curve. Raises InputError if G does not start at an end
    of V_0 within ``tol`` times V_0's size.
    """
    G = np.asarray(G, float)
    V0 = np.asarray(V0, float)
    size = float(np.linalg.norm(V0.max(axis=0) - V0.min(axis=0)))
    d0 = np.linalg.norm(G[0] - V0[0])
    d1 = np.linalg.norm(G[0] - V0[-1])
    if min(d0, d1) > tol * size:
        raise InputError(
            f"the guide curve starts {min(d0, d1):.4g} away from V_0's ends: move its first "
            "point onto an end of V_0 (on the command line --guide-angle/--guide-rotation "
            "can turn it there)")
    end = 0 if d0 <= d1 else -1
    inward = _unit(V0[1] - V0[0]) if end == 0 else _unit(V0[-2] - V0[-1])
    leans_in = float(np.dot(G[1] - G[0], inward)) > 0
    # first point: column leans outward; last point: inward
    reverse = leans_in if end == 0 else not leans_in
    at_first_after = (end == 0) != reverse
    return reverse, (0 if at_first_after else len(V0) - 1)


#: A guide binormal further than this from the web's tangent plane is worth a
#: warning (paper Fig. 19: such a guide fights the web).
GUIDE_MAX_DEG = 45.0


def binormal_angle(P, kind: str, guide) -> float | None:
    """How far the guide's binormals lie off the web's tangent plane along
    the guided column (paper Fig. 19), in degrees: the largest over the
    column's inner vertices of asin |n . b|, with n the web's normal at the
    inner column next to the guided one (boundary vertices carry none) and b
    the guide polyline's binormal at its point nearest to the vertex.

    P: (m, n, 3) web; guide: an ``optimize.Guide`` (``points`` (G, 3),
    ``column``). None when it cannot be told: no guide, a web under 4 x 4,
    a guide of fewer than 3 points. The AGG condition wants it small; above
    :data:`GUIDE_MAX_DEG` the guide and the web disagree."""
    from . import curves as CV
    from . import slats as SL

    P = np.asarray(P, float)
    if guide is None or P.shape[0] < 4 or P.shape[1] < 4:
        return None
    G = np.asarray(guide.points, float)
    if len(G) < 3:
        return None
    col = int(guide.column)
    inner = 1 if col == 0 else P.shape[1] - 2
    N = SL.inner_normals(P, kind)[1:-1, inner]
    B = CV.binormals(G)
    X = P[1:-1, col]
    nearest = np.argmin(np.linalg.norm(X[:, None, :] - G[None, :, :], axis=2), axis=1)
    s = np.abs(np.einsum("ij,ij->i", N, B[nearest]))
    return float(np.degrees(np.arcsin(np.clip(s, 0, 1))).max())
