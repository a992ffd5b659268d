"""Flipped-triangle and self-intersection checks on a web (no bpy, vectorized).

The web ``P`` (m, n, 3) is triangulated as :func:`solver.web.tri_faces` does:
quad q = r (n-1) + c (the order of :func:`solver.web.quad_faces`, i.e. of the
``f`` lines of a web OBJ, 0-based) splits along its W diagonal into triangle
q and triangle q + (m-1)(n-1). Offending faces are reported as **quad
indices** (0-based) so that Blender can select the OBJ faces directly.

* **Flipped**: a triangle whose normal points against the web's orientation
  there (the reference is ``c_V x c_U`` at the nearest interior vertex, the
  orientation :func:`solver.slats.inner_normals` uses), or that is degenerate
  (area below 1e-12 of the mean edge length squared).
* **Self-intersecting**: two triangles with no common vertex whose interiors
  cross. Broad phase: each triangle's bounding box goes into the cells of a
  uniform grid (cell = the largest triangle box extent, so a box meets at most
  2 x 2 x 2 cells); pairs sharing a cell are found by sorting cell keys. Narrow
  phase: a segment-triangle test (Moeller-Trumbore) of every edge of each
  triangle against the other, vectorized over all candidate pairs. Exactly
  coplanar overlaps (measure zero for a web) are not reported.
"""
from __future__ import annotations

import numpy as np

from . import web as W


def reference_normals(P):
    """Orientation reference (m, n, 3), unit: c_V x c_U at the interior
    vertices, copied outwards to the boundary rows and columns. A web with
    no interior vertex (a 2-row strip) uses the mean quad normal everywhere."""
    P = np.asarray(P, float)
    m, n, _ = P.shape
    if m < 3 or n < 3:
        q = np.cross(P[:-1, 1:] - P[:-1, :-1], P[1:, :-1] - P[:-1, :-1]).reshape(-1, 3).sum(axis=0)
        return np.broadcast_to(q / max(np.linalg.norm(q), 1e-300), P.shape).copy()
    ref = np.cross(P[1:-1, 2:] - P[1:-1, :-2], P[2:, 1:-1] - P[:-2, 1:-1])
    ref = np.pad(ref, ((1, 1), (1, 1), (0, 0)), mode="edge")
    L = np.linalg.norm(ref, axis=-1, keepdims=True)
    return np.divide(ref, L, out=np.zeros_like(ref), where=L > 0)


def flipped_faces(P):
    """Sorted 0-based quad indices with a flipped or degenerate triangle."""
    P = np.asarray(P, float)
    m, n, _ = P.shape
    T = W.tri_faces(m, n)
    X = P.reshape(-1, 3)
    nf = np.cross(X[T[:, 1]] - X[T[:, 0]], X[T[:, 2]] - X[T[:, 0]])
    R = reference_normals(P).reshape(-1, 3)
    ref = R[T].sum(axis=1)
    e = np.linalg.norm(np.diff(P, axis=1), axis=-1).mean()
    area2 = np.linalg.norm(nf, axis=1)
    bad = (np.einsum("ij,ij->i", nf, ref) <= 0) | (area2 < 1e-12 * e * e)
    q = np.nonzero(bad)[0] % ((m - 1) * (n - 1))
    return np.unique(q)


def _pairs_in_groups(keys, ids):
    """All pairs (a, b), a < b, of ids that share a key (vectorized)."""
    order = np.lexsort((ids, keys))
    keys, ids = keys[order], ids[order]
    start = np.r_[0, np.nonzero(np.diff(keys))[0] + 1]
    size = np.diff(np.r_[start, len(keys)])
    out = []
    # pair (i, i + s) inside each group, for every offset s present
    for s in range(1, int(size.max()) if len(size) else 0):
        g = size > s
        if not g.any():
            break
        st, sz = start[g], size[g]
        cnt = sz - s
        base = np.repeat(st, cnt) + (np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt))
        out.append(np.stack([ids[base], ids[base + s]], axis=1))
    if not out:
        return np.zeros((0, 2), int)
    pr = np.concatenate(out)
    pr.sort(axis=1)
    pr = pr[pr[:, 0] != pr[:, 1]]
    return _unique_pairs(pr)


def _unique_pairs(pr):
    """Unique rows of an int pair array (K, 2), via one int64 key."""
    if not len(pr):
        return np.zeros((0, 2), int)
    big = int(pr.max()) + 1
    key = np.unique(pr[:, 0].astype(np.int64) * big + pr[:, 1])
    return np.stack([key // big, key % big], axis=1)


def _segment_hits(A, B, T0, T1, T2, eps=1e-12):
    """Does segment A->B cross triangle (T0, T1, T2)? Row-wise, (N,) bool."""
    d = B - A
    e1, e2 = T1 - T0, T2 - T0
    p = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, p)
    scale = np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1) * np.linalg.norm(d, axis=1)
    ok = np.abs(det) > eps * scale
    inv = np.divide(1.0, det, out=np.zeros_like(det), where=ok)
    s = A - T0
    u = np.einsum("ij,ij->i", s, p) * inv
    q = np.cross(s, e1)
    v = np.einsum("ij,ij->i", d, q) * inv
    t = np.einsum("ij,ij->i", e2, q) * inv
    tol = 1e-9
    return ok & (u >= -tol) & (v >= -tol) & (u + v <= 1 + tol) & (t >= -tol) & (t <= 1 + tol)


def self_intersections(P):
    """Pairs of 0-based quad indices (K, 2), sorted and unique, whose triangles
    cross (triangles sharing a vertex are never tested)."""
    P = np.asarray(P, float)
    m, n, _ = P.shape
    T = W.tri_faces(m, n)
    X = P.reshape(-1, 3)
    V = X[T]  # (F, 3, 3)
    lo, hi = V.min(axis=1), V.max(axis=1)
    h = float((hi - lo).max())
    if not h > 0:
        return np.zeros((0, 2), int)
    origin = lo.min(axis=0)
    clo = np.floor((lo - origin) / h).astype(np.int64)
    chi = np.floor((hi - origin) / h).astype(np.int64)
    dims = chi.max(axis=0) + 2
    keys, ids = [], []
    F = len(T)
    for dx in (0, 1):
        for dy in (0, 1):
            for dz in (0, 1):
                c = clo + np.array([dx, dy, dz])
                inside = (c <= chi).all(axis=1)
                key = (c[:, 0] * dims[1] + c[:, 1]) * dims[2] + c[:, 2]
                keys.append(key[inside])
                ids.append(np.arange(F)[inside])
    pairs = _pairs_in_groups(np.concatenate(keys), np.concatenate(ids))
    if not len(pairs):
        return np.zeros((0, 2), int)
    a, b = pairs[:, 0], pairs[:, 1]
    overlap = ((lo[a] <= hi[b]) & (lo[b] <= hi[a])).all(axis=1)
    share = (T[a][:, :, None] == T[b][:, None, :]).any(axis=(1, 2))
    keep = overlap & ~share
    a, b = a[keep], b[keep]
    hit = np.zeros(len(a), bool)
    for (X1, X2) in ((V[a], V[b]), (V[b], V[a])):
        for i, j in ((0, 1), (1, 2), (2, 0)):
            hit |= _segment_hits(X1[:, i], X1[:, j], X2[:, 0], X2[:, 1], X2[:, 2])
    Q = (m - 1) * (n - 1)
    qp = np.stack([a[hit] % Q, b[hit] % Q], axis=1)
    qp.sort(axis=1)
    qp = qp[qp[:, 0] != qp[:, 1]]
    return _unique_pairs(qp)


def check_web(P):
    """{"flipped_faces": [quad, ...], "self_intersections": [[quad, quad], ...]}."""
    return {"flipped_faces": flipped_faces(P).tolist(),
            "self_intersections": self_intersections(P).tolist()}
