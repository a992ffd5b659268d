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
* **Slat collisions** (:func:`slat_collisions`): pairs of slats whose ribbons
  cross (or come closer than a tolerance) away from the nodes they share,
  with the same broad phase (:func:`_box_pairs`) and narrow phase
  (:func:`_triangles_cross`) over all ribbon triangles at once.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import web as W


#: Quads on either side whose normals orient a strip's quad (see
#: :func:`_strip_flipped`): a fold of up to 2 * STRIP_WINDOW - 1 quads is seen.
STRIP_WINDOW = 3


def reference_normals(P):
    """Orientation reference (m, n, 3), unit: c_V x c_U at the interior
    vertices, copied outwards to the boundary rows and columns. Needs an
    interior vertex (for a strip see :func:`_strip_flipped`)."""
    P = np.asarray(P, float)
    m, n, _ = P.shape
    if m < 3 or n < 3:
        raise ValueError(f"a {m} x {n} web has no interior vertex")
    ref = np.cross(P[1:-1, 2:] - P[1:-1, :-2], P[2:, 1:-1] - P[:-2, 1:-1])
    ref = np.pad(ref, ((1, 1), (1, 1), (0, 0)), mode="edge")
    L = np.linalg.norm(ref, axis=-1, keepdims=True)
    return np.divide(ref, L, out=np.zeros_like(ref), where=L > 0)


def _strip_flipped(nf, Q):
    """A strip's (one row or column of quads) flipped triangles: those whose
    normal points against the summed unit normals of the STRIP_WINDOW quads
    on either side. One mean normal for the whole strip, as before, called
    every quad at the far end of a strip that twists by more than 90
    degrees flipped (curve5's first strip turns by 165). nf: (2Q, 3)
    triangle normals, quad q's at q and Q + q (:func:`solver.web.tri_faces`)."""
    qn = nf[:Q] + nf[Q:]
    L = np.linalg.norm(qn, axis=1, keepdims=True)
    qn = np.divide(qn, L, out=np.zeros_like(qn), where=L > 0)
    c = np.concatenate([np.zeros((1, 3)), np.cumsum(qn, axis=0)])
    j = np.arange(Q)
    lo, hi = np.maximum(j - STRIP_WINDOW, 0), np.minimum(j + STRIP_WINDOW + 1, Q)
    ref = c[hi] - c[lo] - qn  # the window without the quad itself
    ref = np.concatenate([ref, ref])
    has = np.einsum("ij,ij->i", ref, ref) > 0  # a lone quad has nothing to disagree with
    return has & (np.einsum("ij,ij->i", nf, ref) <= 0)


def flipped_faces(P):
    """Sorted 0-based quad indices with a flipped or degenerate triangle.

    P: (m, n, 3) vertex positions (any unit); returns an int array (k,) of
    quad indices q = r (n-1) + c."""
    P = np.asarray(P, float)
    m, n, _ = P.shape
    T = W.tri_faces(m, n)
    X = P.reshape(-1, 3)
    nf = np.cross(X[T[:, 1]] - X[T[:, 0]], X[T[:, 2]] - X[T[:, 0]])
    e = np.linalg.norm(np.diff(P, axis=1), axis=-1).mean()
    area2 = np.linalg.norm(nf, axis=1)
    if m < 3 or n < 3:
        flipped = _strip_flipped(nf, (m - 1) * (n - 1))
    else:
        ref = reference_normals(P).reshape(-1, 3)[T].sum(axis=1)
        flipped = np.einsum("ij,ij->i", nf, ref) <= 0
    bad = flipped | (area2 < 1e-12 * e * e)
    q = np.nonzero(bad)[0] % ((m - 1) * (n - 1))
    return np.unique(q)


def _group_index_pairs(keys):
    """For keys sorted ascending (K,), all index pairs (i, j), i < j, with
    keys[i] == keys[j] (vectorized: one step per offset j - i present)."""
    start = np.r_[0, np.nonzero(np.diff(keys))[0] + 1] if len(keys) else np.zeros(0, int)
    size = np.diff(np.r_[start, len(keys)])
    out = []
    for s in range(1, int(size.max()) if len(size) else 0):
        g = size > s
        if not g.any():
            break
        st, sz = start[g], size[g]
        cnt = sz - s
        base = np.repeat(st, cnt) + (np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt))
        out.append(np.stack([base, base + s], axis=1))
    if not out:
        return np.zeros((0, 2), int)
    return np.concatenate(out)


def _pairs_in_groups(keys, ids):
    """All pairs (a, b), a < b, of ids that share a key (vectorized)."""
    order = np.lexsort((ids, keys))
    keys, ids = keys[order], ids[order]
    ij = _group_index_pairs(keys)
    if not len(ij):
        return np.zeros((0, 2), int)
    pr = np.stack([ids[ij[:, 0]], ids[ij[:, 1]]], axis=1)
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


def _segment_cross(A, B, T0, T1, T2, eps=1e-12):
    """Row-wise segment A->B against triangle (T0, T1, T2) (Moeller-Trumbore):
    (hit (N,) bool, t (N,) the crossing's parameter along A->B)."""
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
    hit = ok & (u >= -tol) & (v >= -tol) & (u + v <= 1 + tol) & (t >= -tol) & (t <= 1 + tol)
    return hit, t


def _segment_hits(A, B, T0, T1, T2, eps=1e-12):
    """Does segment A->B cross triangle (T0, T1, T2)? Row-wise, (N,) bool."""
    return _segment_cross(A, B, T0, T1, T2, eps)[0]


def _box_pairs(lo, hi):
    """Broad phase: pairs (K, 2) of box indices, a < b, unique, whose
    axis-aligned boxes [lo, hi] (F, 3) overlap. Each box goes into every
    cell of a uniform grid that it meets; pairs sharing a cell come from
    sorting the cell keys.

    The cell is twice the median box extent, but at least an eighth of the
    largest (so no box meets more than 9 x 9 x 9 cells). A cell as large as
    the largest box, as before, put hundreds of triangles in one cell where
    a web's rows widen (an AGG web from curve5: 16 000 candidate pairs and
    130 ms per check, 12 % of the design's time)."""
    ext = (hi - lo).max(axis=1) if len(lo) else np.zeros(0)
    if not len(ext) or not ext.max() > 0:
        return np.zeros((0, 2), int)
    h = max(2.0 * float(np.median(ext)), float(ext.max()) / 8.0)
    origin = lo.min(axis=0)
    clo = np.floor((lo - origin) / h).astype(np.int64)
    chi = np.floor((hi - origin) / h).astype(np.int64)
    dims = chi.max(axis=0) + 1
    span = chi - clo + 1  # (F, 3) cells per axis
    cnt = span.prod(axis=1)
    ids = np.repeat(np.arange(len(lo)), cnt)
    k = np.arange(ids.size) - np.repeat(np.cumsum(cnt) - cnt, cnt)  # cell number in its box
    sy, sz = span[ids, 1], span[ids, 2]
    c = clo[ids] + np.stack([k // (sy * sz), (k // sz) % sy, k % sz], axis=1)
    key = (c[:, 0] * dims[1] + c[:, 1]) * dims[2] + c[:, 2]
    pairs = _pairs_in_groups(key, ids)
    if not len(pairs):
        return pairs
    a, b = pairs[:, 0], pairs[:, 1]
    overlap = ((lo[a] <= hi[b]) & (lo[b] <= hi[a])).all(axis=1)
    return pairs[overlap]


def _plane_separated(V1, V2, size, margin=0.0):
    """Row-wise: does one triangle lie wholly on one side of the other's plane,
    every vertex farther from it than ``margin`` plus 1e-7 ``size`` (the pair's
    extent, so that touching pairs go on to the exact tests)? Such pairs
    neither cross nor come within ``margin``: a cheap early out."""
    out = np.zeros(len(V1), bool)
    for X1, X2 in ((V1, V2), (V2, V1)):
        nrm = np.cross(X1[:, 1] - X1[:, 0], X1[:, 2] - X1[:, 0])
        L = np.linalg.norm(nrm, axis=1)
        d = np.einsum("ikj,ij->ik", X2 - X1[:, :1], nrm)  # signed distances x |nrm|
        lim = ((margin + 1e-7 * size) * L)[:, None]
        out |= (L > 0) & ((d > lim).all(axis=1) | (d < -lim).all(axis=1))
    return out


def _triangles_cross(V1, V2):
    """Narrow phase, row-wise over triangle pairs V1, V2 (N, 3, 3): every edge
    of each against the other (:func:`_segment_cross`). Returns (hit (N,)
    bool, point (N, 3)): the mean of the edge crossings, a point of the
    pair's intersection segment (NaN where there is no hit)."""
    N = len(V1)
    cnt = np.zeros(N)
    acc = np.zeros((N, 3))
    for (X1, X2) in ((V1, V2), (V2, V1)):
        for i, j in ((0, 1), (1, 2), (2, 0)):
            A, B = X1[:, i], X1[:, j]
            h, t = _segment_cross(A, B, X2[:, 0], X2[:, 1], X2[:, 2])
            cnt += h
            acc[h] += A[h] + t[h, None] * (B[h] - A[h])
    hit = cnt > 0
    pt = np.full((N, 3), np.nan)
    pt[hit] = acc[hit] / cnt[hit, None]
    return hit, pt


def _dot(a, b):
    return np.einsum("ij,ij->i", a, b)


def _segments_closest(P1, Q1, P2, Q2):
    """Closest points of segments P1Q1 and P2Q2, row-wise (Ericson, Real-Time
    Collision Detection 5.1.9): (C1 (N, 3), C2 (N, 3))."""
    d1, d2, r = Q1 - P1, Q2 - P2, P1 - P2
    a, e, f = _dot(d1, d1), _dot(d2, d2), _dot(d2, r)
    c, b = _dot(d1, r), _dot(d1, d2)
    tiny = 1e-300
    denom = a * e - b * b
    s = np.where(denom > 1e-12 * np.maximum(a * e, tiny),
                 np.clip(np.divide(b * f - c * e, denom, out=np.zeros_like(a), where=denom > 0), 0, 1), 0.0)
    t = np.divide(b * s + f, e, out=np.zeros_like(a), where=e > tiny)
    lo, hi = t < 0, t > 1
    t = np.clip(t, 0, 1)
    s_lo = np.clip(np.divide(-c, a, out=np.zeros_like(a), where=a > tiny), 0, 1)
    s_hi = np.clip(np.divide(b - c, a, out=np.zeros_like(a), where=a > tiny), 0, 1)
    s = np.where(lo, s_lo, np.where(hi, s_hi, s))
    s = np.where(e > tiny, s, s_lo)  # second segment a point: t = 0
    return P1 + s[:, None] * d1, P2 + t[:, None] * d2


def _point_face(X, T0, T1, T2):
    """Distance (N,) from X to triangle (T0, T1, T2) where X projects into the
    triangle's interior (inf elsewhere: the edges cover the rest), and the
    foot of the perpendicular (N, 3)."""
    e1, e2 = T1 - T0, T2 - T0
    nrm = np.cross(e1, e2)
    L = np.linalg.norm(nrm, axis=1)
    nu = np.divide(nrm, L[:, None], out=np.zeros_like(nrm), where=L[:, None] > 0)
    w = X - T0
    h = _dot(w, nu)
    foot = X - h[:, None] * nu
    # barycentric coordinates of the foot
    d00, d01, d11 = _dot(e1, e1), _dot(e1, e2), _dot(e2, e2)
    w = foot - T0
    d20, d21 = _dot(w, e1), _dot(w, e2)
    den = d00 * d11 - d01 * d01
    ok = den > 1e-24 * d00 * d11
    v = np.divide(d11 * d20 - d01 * d21, den, out=np.zeros_like(den), where=ok)
    u = np.divide(d00 * d21 - d01 * d20, den, out=np.zeros_like(den), where=ok)
    inside = ok & (v >= 0) & (u >= 0) & (u + v <= 1)
    return np.where(inside, np.abs(h), np.inf), foot


def _triangles_distance(V1, V2):
    """Distance (N,) between triangles V1, V2 (N, 3, 3) that do not cross,
    row-wise, and the midpoint (N, 3) of its closest points: the least of the
    9 edge-edge and 6 vertex-face distances."""
    N = len(V1)
    best = np.full(N, np.inf)
    mid = np.zeros((N, 3))
    edges = ((0, 1), (1, 2), (2, 0))
    for i, j in edges:
        for k, l in edges:
            C1, C2 = _segments_closest(V1[:, i], V1[:, j], V2[:, k], V2[:, l])
            d = np.linalg.norm(C1 - C2, axis=1)
            better = d < best
            best[better] = d[better]
            mid[better] = 0.5 * (C1[better] + C2[better])
    for X1, X2 in ((V1, V2), (V2, V1)):
        for i in range(3):
            d, foot = _point_face(X1[:, i], X2[:, 0], X2[:, 1], X2[:, 2])
            better = d < best
            best[better] = d[better]
            mid[better] = 0.5 * (X1[better, i] + foot[better])
    return best, mid


def _triangle_boxes(V):
    return V.min(axis=1), V.max(axis=1)


def self_intersections(P):
    """Pairs of 0-based quad indices (K, 2), sorted and unique, whose triangles
    cross (triangles sharing a vertex are never tested)."""
    P = np.asarray(P, float)
    m, n, _ = P.shape
    T = W.tri_faces(m, n)
    X = P.reshape(-1, 3)
    V = X[T]  # (F, 3, 3)
    lo, hi = _triangle_boxes(V)
    pairs = _box_pairs(lo, hi)
    if not len(pairs):
        return np.zeros((0, 2), int)
    a, b = pairs[:, 0], pairs[:, 1]
    share = (T[a][:, :, None] == T[b][:, None, :]).any(axis=(1, 2))
    a, b = a[~share], b[~share]
    ext = (hi - lo).max(axis=1)
    sep = _plane_separated(V[a], V[b], ext[a] + ext[b])
    a, b = a[~sep], b[~sep]
    hit, _ = _triangles_cross(V[a], V[b])
    Q = (m - 1) * (n - 1)
    qp = np.stack([a[hit] % Q, b[hit] % Q], axis=1)
    qp.sort(axis=1)
    qp = qp[qp[:, 0] != qp[:, 1]]
    return _unique_pairs(qp)


def check_web(P):
    """{"flipped_faces": [quad, ...], "self_intersections": [[quad, quad], ...]}.

    P: (m, n, 3) vertex positions (any unit); quads are 0-based indices
    q = r (n-1) + c, as plain lists (JSON-ready)."""
    return {"flipped_faces": flipped_faces(P).tolist(),
            "self_intersections": self_intersections(P).tolist()}


# --------------------------------------------------------------------------- between slats

class SlatCollision(NamedTuple):
    """Two slats whose ribbons cross (or come closer than the tolerance) away
    from their shared nodes: ids ``a`` and ``b`` (in the input order),
    ``location`` (x, y, z) one of the offending points (the one nearest the
    mean of all of them), ``hits`` the number of offending triangle pairs."""

    a: str
    b: str
    location: tuple
    hits: int


def _slat_list(ribbons):
    if isinstance(ribbons, dict):
        fams = [f for f in W.FAMILIES if f in ribbons] + [f for f in ribbons if f not in W.FAMILIES]
        return [s for f in fams for s in ribbons[f]]
    return list(ribbons)


def _ribbon_size(s):
    """(width, thickness) of a ribbon from its vertices (2 or 4 per station)."""
    V = np.asarray(s.vertices, float)
    k = len(s.centerline)
    per = len(V) // max(k, 1)
    w = float(np.linalg.norm(V[1::per] - V[0::per], axis=1).max()) if k else 0.0
    t = float(np.linalg.norm(V[2::per] - V[1::per], axis=1).max()) if per >= 4 else 0.0
    return w, t


def _ribbon_surface(s):
    """(vertices, quads) of a slat's ribbon surface: the flat ribbon as it is,
    and of a solid one (4 vertices per station) its face a_i b_i, the surface
    the box stands on (its thickness is what ``tol`` stands for)."""
    V = np.asarray(s.vertices, float)
    k = len(s.centerline)
    if k >= 2 and len(V) == 4 * k:
        V = V.reshape(k, 4, 3)[:, :2].reshape(-1, 3)
        i = np.arange(k - 1)
        return V, np.stack([2 * i, 2 * i + 2, 2 * i + 3, 2 * i + 1], axis=1)
    return V, np.asarray(s.faces, np.int64).reshape(-1, 4)


def _node_table(slats, tol, node_radius, slack):
    """Shared nodes of slat pairs: (codes (K,) sorted, a * S + b with a < b the
    slat numbers; points (K, 3); radii (K,)). A vertex that two slats pass
    through is a shared node; its radius is ``node_radius`` or, by default,
    ``slack`` times the farthest point of the two ribbons' overlap there (the
    rhombus of two strips of widths wa, wb crossing at angle theta:
    sqrt(wa^2 + wb^2 + 2 wa wb |cos theta|) / (2 sin theta)), grown by
    ``tol / sin theta``."""
    S = len(slats)
    verts, owner, pos = [], [], []
    tang, pts, width = [], [], np.zeros(S)
    for j, s in enumerate(slats):
        X = np.asarray(s.centerline, float)
        t = np.empty_like(X)
        if len(X) >= 2:
            t[1:-1] = X[2:] - X[:-2]
            t[0], t[-1] = X[1] - X[0], X[-1] - X[-2]
        else:
            t[:] = 0.0
        L = np.linalg.norm(t, axis=1, keepdims=True)
        tang.append(np.divide(t, L, out=np.zeros_like(t), where=L > 0))
        pts.append(X)
        nv = np.asarray(s.nodes, np.int64)
        verts.append(nv)
        owner.append(np.full(len(nv), j))
        pos.append(np.arange(len(nv)))
        w, th = _ribbon_size(s)
        width[j] = w + th
    verts, owner, pos = np.concatenate(verts), np.concatenate(owner), np.concatenate(pos)
    tang, pts = np.concatenate(tang), np.concatenate(pts)
    flat = np.cumsum([0] + [len(s.centerline) for s in slats])[:-1][owner] + pos  # row into tang / pts
    order = np.lexsort((owner, verts))
    ij = _group_index_pairs(verts[order])
    i, j = order[ij[:, 0]], order[ij[:, 1]]
    keep = owner[i] != owner[j]
    i, j = i[keep], j[keep]
    a, b = owner[i], owner[j]
    swap = a > b
    i, j = np.where(swap, j, i), np.where(swap, i, j)
    a, b = owner[i], owner[j]
    X = pts[flat[i]]
    if node_radius is not None:
        R = np.full(len(a), float(node_radius))
    else:
        ta, tb = tang[flat[i]], tang[flat[j]]
        cos = np.abs(_dot(ta, tb))
        sin = np.maximum(np.linalg.norm(np.cross(ta, tb), axis=1), 1e-6)
        wa, wb = width[a], width[b]
        R = slack * (0.5 * np.sqrt(wa * wa + wb * wb + 2 * wa * wb * cos) + tol) / sin
    code = a.astype(np.int64) * S + b
    o = np.argsort(code, kind="stable")
    return code[o], X[o], R[o]


def _lookup(table, query):
    """All matches of query (Q,) in the sorted table (K,): (query index,
    table index) arrays, one row per match."""
    first = np.searchsorted(table, query, "left")
    cnt = np.searchsorted(table, query, "right") - first
    qi = np.repeat(np.arange(len(query)), cnt)
    ti = np.repeat(first, cnt) + (np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt))
    return qi, ti


def slat_collisions(ribbons, tol=0.0, node_radius=None, slack=1.25):
    """Pairs of slats whose ribbons collide away from their shared nodes.

    ``ribbons``: the slats of :func:`solver.slats.extract_slats` (the dict
    {family: [Slat, ...]} or any sequence of them). Each ribbon surface (of
    its width; of a solid slat the face it stands on) is split into two
    triangles per quad. Two slats collide where their ribbon triangles cross
    (:func:`_triangles_cross`, the web check's narrow phase), or, with ``tol``
    > 0 (the thickness, optional), where they come closer than ``tol``
    (triangle-triangle distance: 9 edge-edge and 6 vertex-face distances),
    which also catches ribbons lying on one another in a plane. The distance
    is isotropic: side by side, slats closer than ``tol`` across their width
    count too (``fabricate`` therefore checks with ``tol`` = 0).

    Slats of different families cross at their shared nodes by design: an
    offending point within the node radius of a node both slats pass through
    is not reported (radius: ``node_radius`` if given, else the extent of the
    two ribbons' overlap at that node, see :func:`_node_table`, times
    ``slack``). Everything else is: same-family neighbours touching because
    the width exceeds the spacing, slats of a folded or self-intersecting web,
    slats of different families meeting where they share no node. Triangles of
    one slat are never tested against each other.

    Broad phase: the web check's uniform grid (:func:`_box_pairs`) over all
    ribbon triangles at once (boxes grown by ``tol`` / 2). Vectorized; no loop
    over slats or pairs beyond gathering each slat's arrays.

    Returns a list of :class:`SlatCollision` (a, b, location, hits), one per
    colliding pair, ordered by the slats' input order.
    """
    slats = _slat_list(ribbons)
    tol = float(tol)
    if not (np.isfinite(tol) and tol >= 0):
        raise ValueError(f"tolerance must be a non-negative number, not {tol!r}")
    if len(slats) < 2:
        return []
    tris, lab = [], []
    for j, s in enumerate(slats):
        V, F = _ribbon_surface(s)
        if not len(F):
            continue
        T = np.concatenate([F[:, [0, 1, 2]], F[:, [0, 2, 3]]])
        tris.append(V[T])
        lab.append(np.full(len(T), j))
    if not tris:
        return []
    Vt, lab = np.concatenate(tris), np.concatenate(lab)
    lo, hi = _triangle_boxes(Vt)
    pairs = _box_pairs(lo - 0.5 * tol, hi + 0.5 * tol)
    pairs = pairs[lab[pairs[:, 0]] != lab[pairs[:, 1]]]
    if not len(pairs):
        return []
    ta, tb = pairs[:, 0], pairs[:, 1]
    S = len(slats)
    ncode, nX, nR = _node_table(slats, tol, node_radius, slack)
    # a pair with one triangle wholly inside the radius of a node both slats
    # share can only give expected points (its points lie in that triangle and
    # the ball is convex): drop it before the narrow phase
    ab = np.sort(lab[pairs], axis=1)
    hix, ent = _lookup(ncode, ab[:, 0].astype(np.int64) * S + ab[:, 1])
    far = np.minimum(np.linalg.norm(Vt[ta[hix]] - nX[ent][:, None], axis=2).max(axis=1),
                     np.linalg.norm(Vt[tb[hix]] - nX[ent][:, None], axis=2).max(axis=1))
    inside = np.bincount(hix[far <= nR[ent]], minlength=len(ta)) > 0
    ta, tb = ta[~inside], tb[~inside]
    ext = (hi - lo).max(axis=1)
    sep = _plane_separated(Vt[ta], Vt[tb], ext[ta] + ext[tb], tol)
    ta, tb = ta[~sep], tb[~sep]
    if not len(ta):
        return []
    hit, pt = _triangles_cross(Vt[ta], Vt[tb])
    if tol > 0:
        miss = np.nonzero(~hit)[0]
        d, mid = _triangles_distance(Vt[ta[miss]], Vt[tb[miss]])
        near = d < tol
        hit[miss[near]] = True
        pt[miss[near]] = mid[near]
    ta, tb, pt = ta[hit], tb[hit], pt[hit]
    if not len(ta):
        return []
    a, b = lab[ta], lab[tb]
    a, b = np.minimum(a, b), np.maximum(a, b)
    code = a.astype(np.int64) * S + b
    # expected crossings: within the radius of a node both slats pass through
    hix, ent = _lookup(ncode, code)
    close = np.linalg.norm(pt[hix] - nX[ent], axis=1) <= nR[ent]
    expected = np.bincount(hix[close], minlength=len(code)) > 0
    code, pt = code[~expected], pt[~expected]
    if not len(code):
        return []
    uc, inv, hits = np.unique(code, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    centre = np.stack([np.bincount(inv, weights=pt[:, k]) for k in range(3)], axis=1) / hits[:, None]
    dist = np.linalg.norm(pt - centre[inv], axis=1)
    o = np.lexsort((dist, inv))
    rep = o[np.r_[0, np.nonzero(np.diff(inv[o]))[0] + 1]]
    out = []
    for c, h, r in zip(uc.tolist(), hits.tolist(), rep.tolist()):
        out.append(SlatCollision(slats[c // S].id, slats[c % S].id, tuple(float(x) for x in pt[r]), int(h)))
    return out


#: A web whose points lie within this fraction of its size of one plane is flat.
FLAT_TOL = 1e-9


def flat_web_note(P, kind: str) -> str:
    """A note when web ``P`` (m, n, 3) lies in a plane, else "". An AGG web on a
    planar first curve is the plane itself (every curve of a plane is
    asymptotic): correct, but no gridshell, and said nowhere."""
    X = np.asarray(P, float).reshape(-1, 3)
    if len(X) < 4:
        return ""
    Y = X - X.mean(axis=0)
    size = float(np.linalg.norm(Y.max(axis=0) - Y.min(axis=0)))
    if not size > 0:
        return ""
    normal = np.linalg.svd(Y, full_matrices=False)[2][-1]
    if float(np.abs(Y @ normal).max()) > FLAT_TOL * size:
        return ""
    why = (" (V is asymptotic, and on a planar V_0 the web is the plane itself)"
           if kind == "AGG" else "")
    return (f"note: the {kind} web is flat{why}: bend V_0 out of its plane to get a curved "
            "gridshell")
