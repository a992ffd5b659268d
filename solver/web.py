"""Web conventions shared by every part of the solver.

A *web* is a float array ``P`` of shape ``(m, n, 3)``:

* row ``r`` (``P[r]``) is the polyline V_r; row 0 is the first curve V_0,
* column ``c`` (``P[:, c]``) is the U polyline U_c,
* the W polylines are the main diagonals ``(r, c) -> (r+1, c+1)``.

Vertex index ``i = r*n + c`` (row-major, the order of ``P.reshape(-1, 3)``).
Input in the other diagonal orientation ("mirrored": ``(r, c) -> (r+1, c-1)``)
is converted by reversing every row (:func:`mirror`), never by a second code
path.

Web types (paper Eq. 6-7): each family is geodesic ``"G"`` or asymptotic ``"A"``.
"""
from __future__ import annotations

import numpy as np

from .errors import InputError

FAMILIES = ("V", "U", "W")

#: Step (dr, dc) from a vertex to its successor along each family.
STEP = {"V": (0, 1), "U": (1, 0), "W": (1, 1)}

#: Family types per web kind, in FAMILIES order (V, U, W).
KINDS = {
    "GGG": {"V": "G", "U": "G", "W": "G"},
    "AGG": {"V": "A", "U": "G", "W": "G"},
    "AAG": {"V": "G", "U": "A", "W": "A"},
}


def check_kind(kind: str) -> str:
    """Return ``kind`` upper-cased, or raise InputError (a ValueError) naming
    the valid kinds: a kind is the user's choice (a flag, a file header)."""
    k = str(kind).upper()
    if k not in KINDS:
        raise InputError(f"unknown web kind {kind!r}: use one of {', '.join(KINDS)}")
    return k


def geodesic_families(kind: str) -> tuple:
    """Families that carry a binormal auxiliary b_F (type G), in V, U, W order."""
    t = KINDS[check_kind(kind)]
    return tuple(f for f in FAMILIES if t[f] == "G")


def asymptotic_families(kind: str) -> tuple:
    """Families constrained by E_a (type A), in V, U, W order."""
    t = KINDS[check_kind(kind)]
    return tuple(f for f in FAMILIES if t[f] == "A")


def mirror(P: np.ndarray) -> np.ndarray:
    """Reverse every row: maps the mirrored diagonal convention onto the main one
    (and back). Returns a new array of the same shape."""
    return np.ascontiguousarray(np.asarray(P)[:, ::-1])


def interior_rc(m: int, n: int):
    """Row and column indices (each shape (K,)) of the interior vertices
    1 <= r <= m-2, 1 <= c <= n-2, in vertex-index order."""
    r, c = np.meshgrid(np.arange(1, m - 1), np.arange(1, n - 1), indexing="ij")
    return r.ravel(), c.ravel()


def stencil(m: int, n: int):
    """Flat vertex indices around each interior vertex.

    Returns a dict with key ``"i"`` (shape (K,)) and, for each family F,
    ``(F, -1)`` and ``(F, +1)``: the previous and next vertex along F.
    Every interior vertex has all six neighbours.
    """
    r, c = interior_rc(m, n)
    out = {"i": r * n + c}
    for f, (dr, dc) in STEP.items():
        out[(f, -1)] = (r - dr) * n + (c - dc)
        out[(f, +1)] = (r + dr) * n + (c + dc)
    return out


def polyline_triples(m: int, n: int, family: str):
    """(prev, mid, next) flat indices of every inner vertex of every F polyline,
    including those on the web boundary (used by fairness, Eq. 8-9).

    V: 1 <= c <= n-2 on every row; U: 1 <= r <= m-2 on every column;
    W: interior vertices only (a W polyline's inner vertices are interior).
    """
    if family == "V":
        r, c = np.meshgrid(np.arange(m), np.arange(1, n - 1), indexing="ij")
    elif family == "U":
        r, c = np.meshgrid(np.arange(1, m - 1), np.arange(n), indexing="ij")
    elif family == "W":
        r, c = np.meshgrid(np.arange(1, m - 1), np.arange(1, n - 1), indexing="ij")
    else:
        raise ValueError(f"unknown family {family!r}")
    dr, dc = STEP[family]
    r, c = r.ravel(), c.ravel()
    return (r - dr) * n + (c - dc), r * n + c, (r + dr) * n + (c + dc)


def quad_faces(m: int, n: int) -> np.ndarray:
    """0-based quads (rn+c, rn+c+1, (r+1)n+c+1, (r+1)n+c), shape ((m-1)(n-1), 4),
    row-major. v0-v2 is the W (main) diagonal."""
    r, c = np.meshgrid(np.arange(m - 1), np.arange(n - 1), indexing="ij")
    a = (r * n + c).ravel()
    return np.stack([a, a + 1, a + n + 1, a + n], axis=1)


def tri_faces(m: int, n: int) -> np.ndarray:
    """0-based triangles, each quad split along its W diagonal v0-v2,
    shape (2(m-1)(n-1), 3)."""
    q = quad_faces(m, n)
    return np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]], axis=0)


def reference_length(curve: np.ndarray) -> float:
    """Mean edge length of a polyline (k, 3): the unit in which position
    residuals (fairness, approximation, guide, targets) are measured, so that
    results do not depend on the modelling unit."""
    e = np.diff(np.asarray(curve, float), axis=0)
    return float(np.linalg.norm(e, axis=1).mean())


def bbd(P: np.ndarray) -> float:
    """Diagonal of the axis-aligned bounding box of the vertices.

    P: (m, n, 3) or (N, 3) positions; the result is in their unit."""
    X = np.asarray(P, float).reshape(-1, 3)
    return float(np.linalg.norm(X.max(axis=0) - X.min(axis=0)))


def similarity(X, Y):
    """The orthogonal map R (3, 3) (a rotation, or a reflection: a mirrored
    web is as much a web), scale s and translation t (3,) that best map
    points X (N, 3) onto Y (N, 3) in least squares (orthogonal Procrustes,
    Y ~ s X R^T + t), and the largest distance left, in Y's unit:
    (s, R, t, residual). For a flat web both a rotation and a reflection
    fit; either serves, since the web's conditions are dot products, which
    both keep."""
    X, Y = np.asarray(X, float), np.asarray(Y, float)
    mx, my = X.mean(axis=0), Y.mean(axis=0)
    A, B = X - mx, Y - my
    U, S, Vt = np.linalg.svd(A.T @ B)
    R = Vt.T @ U.T
    var = float((A * A).sum())
    s = float(S.sum() / var) if var > 0 else 1.0
    t = my - s * (R @ mx)
    res = float(np.linalg.norm(Y - (s * X @ R.T + t), axis=1).max())
    return s, R, t, res
