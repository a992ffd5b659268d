# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender data in: curves and grid meshes as NumPy arrays (world coordinates).

Never changes the objects it reads. Every problem raises
:class:`solver.errors.InputError` with one line naming the object.
"""
from __future__ import annotations

import numpy as np

import bpy

from ..solver.errors import InputError


def world_matrix(obj) -> np.ndarray:
    return np.array(obj.matrix_world, dtype=np.float64)


def to_world(co: np.ndarray, M: np.ndarray) -> np.ndarray:
    return co @ M[:3, :3].T + M[:3, 3]


def is_in_scene(obj, scene) -> bool:
    """Whether ``obj`` is linked into ``scene`` (by the scenes using it, not
    by name: a library object may share the name)."""
    return any(s == scene for s in obj.users_scene)


def in_scene(obj, scene, role: str = "curve") -> None:
    """InputError unless ``obj`` is in ``scene``. The Delete key unlinks an
    object from the scene, but a pointer property (the panel's Curve or
    Guide field) keeps it alive in ``bpy.data``: it then evaluates to
    nothing, and the message must say deleted, not empty."""
    if scene is not None and not is_in_scene(obj, scene):
        where = [s.name for s in obj.users_scene]
        raise InputError(f"the {role} '{obj.name}' is not in the scene "
                         + (f"(it is in scene {', '.join(repr(w) for w in where)})" if where
                            else "(deleted?)")
                         + ": pick another curve, or link it into this scene")


def check_scale(obj, M: np.ndarray) -> None:
    """InputError when the object's transform flattens it (a scale of 0 on
    some axis). For a web's export and fabrication: a flattened web is no
    web. Curves may be flattened (a planar curve is fine); if they collapse
    to a line or a point, the solver's checks say so."""
    A = M[:3, :3]
    if not np.isfinite(A).all() or abs(np.linalg.det(A)) <= 1e-12 * max(np.abs(A).max(), 1e-300) ** 3:
        raise InputError(f"'{obj.name}' has a scale of 0 on some axis: set its scale (N panel, "
                         "Item > Scale) to non-zero values")


def _mesh_arrays(me):
    nv, ne = len(me.vertices), len(me.edges)
    co = np.empty(nv * 3, dtype=np.float64)
    me.vertices.foreach_get("co", co)
    ed = np.empty(ne * 2, dtype=np.int64)
    me.edges.foreach_get("vertices", ed)
    return co.reshape(nv, 3), ed.reshape(ne, 2), len(me.polygons)


def _evaluated_curve_mesh(obj, depsgraph):
    """(co, edges, n_faces) of the depsgraph-evaluated curve (modifiers applied)."""
    ev = obj.evaluated_get(depsgraph)
    try:
        me = ev.to_mesh()
        return _mesh_arrays(me) if me is not None else (np.zeros((0, 3)), np.zeros((0, 2), int), 0)
    finally:
        ev.to_mesh_clear()


def _centerline_mesh(obj):
    """The curve's centre line when bevel/extrude turn it into a surface: a
    temporary copy of its data with bevel and extrude off (modifiers are not
    applied to it). The copy is ours and removed again."""
    data = obj.data.copy()
    tmp = None
    try:
        data.bevel_depth = 0.0
        data.extrude = 0.0
        data.bevel_object = None
        if hasattr(data, "bevel_mode"):
            data.bevel_mode = "ROUND"
        tmp = bpy.data.objects.new("gridshell_tmp_centerline", data)
        me = tmp.to_mesh()
        try:
            return _mesh_arrays(me)
        finally:
            tmp.to_mesh_clear()
    finally:
        if tmp is not None:
            bpy.data.objects.remove(tmp)
        bpy.data.curves.remove(data)


def first_polyline(co: np.ndarray, edges: np.ndarray):
    """Points of the first spline of an evaluated curve mesh, whether it is
    closed, and how many separate pieces the mesh has: (points, cyclic,
    pieces). Vertices come spline by spline, the first spline running 0, 1,
    ... as long as edges (i, i+1) exist (a closing edge (0, k-1) marks it
    cyclic). A modifier that renumbers the vertices (Subdivision Surface)
    breaks that run inside the piece: the piece's edge chain is followed
    instead (it was read as 1 point). Raises InputError for a piece that
    branches."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(co)
    if n == 0:
        return co, False, 0
    edges = np.asarray(edges, np.int64).reshape(-1, 2)
    A = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    S = (A + A.T).tocsr()  # symmetric adjacency, duplicate edges summed
    S.data[:] = 1.0
    pieces, labels = connected_components(S, directed=False)
    piece = np.flatnonzero(labels == labels[0])
    # the run 0, 1, ..., k-1 of edges (i, i+1), without a Python loop per edge
    lo, hi = edges.min(axis=1), edges.max(axis=1)
    step = np.zeros(n, bool)  # step[i]: the edge (i, i+1) exists
    step[lo[hi - lo == 1]] = True
    k = int(np.argmin(step)) + 1 if not step[:n - 1].all() else n
    if k == piece.size:  # the usual case: the first piece is vertices 0 .. k-1 in order
        return co[:k], bool(k > 2 and S[0, k - 1]), pieces
    deg = np.diff(S.indptr)
    cyclic = bool(piece.size > 2 and np.all(deg[piece] == 2))
    return _walk_piece(co, S, deg, piece), cyclic, pieces


def _walk_piece(co, S, deg, piece):
    """The piece's vertices in the order of its edge chain (S: symmetric
    adjacency, deg: its vertex degrees): from vertex 0 when it is an end,
    else from the end behind it, so that the chain runs through vertex 0
    towards vertex 1 (the curve's own direction)."""
    if np.any(deg[piece] > 2):
        raise InputError("the curve's modifiers make it branch (a vertex with more than two "
                         "neighbours): apply or remove them")

    def walk(start, prev=-1):
        order, cur = [start], start
        while True:
            nb = S.indices[S.indptr[cur]:S.indptr[cur + 1]]
            nxt = [int(v) for v in nb if v != prev and v != cur]
            if not nxt or nxt[0] == start:
                return order
            prev, cur = cur, nxt[0]
            order.append(cur)

    start = 0
    if deg[0] == 2:
        # vertex 0 inside the chain (a merged Mirror): start at the end
        # behind it, so that the curve still runs from 0 towards 1
        nb0 = [int(v) for v in S.indices[S.indptr[0]:S.indptr[1]]]
        ahead = 1 if 1 in nb0 else nb0[0]
        behind = [v for v in nb0 if v != ahead][0]
        start = walk(behind, prev=0)[-1]
    return co[np.array(walk(start))]


def _hidden(obj, depsgraph) -> bool:
    """Disabled in viewports or in an excluded collection (not in the view
    layer), the cases the depsgraph leaves out: not a modifier that deleted
    its geometry, nor the eye icon (H), whose objects are still evaluated."""
    if obj.hide_viewport:
        return True
    vl = getattr(depsgraph, "view_layer", None)
    return vl is not None and vl.objects.get(obj.name) != obj


def read_curve(obj, depsgraph, role: str = "curve", min_points: int = 3):
    """World-space polyline (k, 3) of the first spline of curve object ``obj``
    as Blender evaluates it (POLY, NURBS, Bézier; modifiers, resolution and
    transform applied). Returns (points, notes) where notes lists things the
    user may want to know (other splines ignored, bevel ignored)."""
    if obj is None:
        raise InputError(f"no {role}: pick a curve object")
    if obj.type != "CURVE":
        what = obj.type.lower().replace("_", " ")
        article = "an" if what[:1] in "aeiou" else "a"
        raise InputError(f"'{obj.name}' is {article} {what} object, not a curve: "
                         f"pick a curve object as the {role}")
    in_scene(obj, depsgraph.scene, role)
    notes = []
    data = obj.data
    if len(data.splines) == 0:
        raise InputError(f"curve '{obj.name}' is empty (no splines): draw a curve first")
    evaluated = getattr(obj.evaluated_get(depsgraph), "is_evaluated", True)
    co, edges, nfaces = _evaluated_curve_mesh(obj, depsgraph)
    # disabled in viewports or in an excluded collection: the depsgraph
    # leaves it out (or, once a property points at it, evaluates it to
    # nothing), so its modifiers and constraints are not applied and its
    # placement is the one it had when last evaluated
    left_out = (len(co) == 0 and (not evaluated or _hidden(obj, depsgraph))
                and any(len(sp.points) + len(sp.bezier_points) for sp in data.splines))
    if not evaluated or left_out:
        notes.append(f"'{obj.name}' is hidden from the viewport or in an excluded collection: "
                     "its modifiers and constraints are not applied (show it to use them)")
    if left_out:  # its splines' own points (it was called "empty (it evaluates to no points)")
        (co, edges, _), nfaces = _centerline_mesh(obj), 0
    if nfaces:
        co, edges, _ = _centerline_mesh(obj)
        notes.append(f"'{obj.name}': bevel/extrude ignored, centre line used"
                     + (" (its modifiers are not applied)" if len(obj.modifiers) else ""))
    if len(data.splines) > 1:
        notes.append(f"'{obj.name}': only its first spline is used ({len(data.splines)} splines)")
    try:
        pts, cyclic, pieces = first_polyline(co, edges)
    except InputError as exc:
        raise InputError(f"curve '{obj.name}': {exc}") from None
    if pieces > len(data.splines):
        # Array or Mirror without merging: the web was built on the first
        # piece only, without a word
        notes.append(f"'{obj.name}': its modifiers make {pieces} separate pieces; only the "
                     "first is used (merge them, e.g. Array's Merge, to use the whole chain)")
    if cyclic or data.splines[0].use_cyclic_u:
        raise InputError(f"curve '{obj.name}' is cyclic (closed): the {role} must be an open curve; "
                         "turn off Cyclic or cut it open")
    if len(pts) == 0:
        raise InputError(f"curve '{obj.name}' is empty (it evaluates to no points): draw a curve first")
    if len(pts) < min_points:
        raise InputError(f"curve '{obj.name}' has only {len(pts)} point{'s' if len(pts) != 1 else ''}: "
                         f"the {role} needs a bent curve of at least {min_points} points")
    X = to_world(pts, world_matrix(obj))
    if not np.all(np.isfinite(X)):
        raise InputError(f"curve '{obj.name}' has NaN or infinite coordinates")
    return X, notes


def grid_shape(obj):
    """(rows, cols) of a plain row-major grid mesh (vertex i = r*cols + c, as a
    grid primitive or an imported web has), from its topology. Raises
    InputError when the mesh is not such a grid."""
    me = obj.data
    nv = len(me.vertices)
    ed = np.empty(len(me.edges) * 2, dtype=np.int64)
    me.edges.foreach_get("vertices", ed)
    ed = np.sort(ed.reshape(-1, 2), axis=1)
    not_grid = InputError(
        f"'{obj.name}' is a mesh but not a row-major grid of vertices (like a web or a 2-row "
        f"strip): pick a curve, a web or a strip (a mesh line, e.g. an imported curve, becomes "
        f"a curve with Object > Convert > Curve)")
    if nv < 8 or len(ed) == 0:
        raise not_grid
    nbr0 = ed[ed[:, 0] == 0, 1]
    others = nbr0[nbr0 > 1]
    if 1 not in nbr0 or others.size == 0:
        raise not_grid
    n = int(others.min())
    if n < 4 or nv % n:
        raise not_grid
    d = ed[:, 1] - ed[:, 0]
    same_row = (ed[:, 0] // n) == (ed[:, 1] // n)
    ok = ((d == 1) & same_row) | (d == n) | ((d == n + 1) & ~same_row) | ((d == n - 1) & ~same_row)
    if not ok.all():
        raise not_grid
    return nv // n, n


def read_grid(obj):
    """World-space web (m, n, 3) of a grid mesh (see :func:`grid_shape`)."""
    m, n = grid_shape(obj)
    co = np.empty(m * n * 3, dtype=np.float64)
    obj.data.vertices.foreach_get("co", co)
    return to_world(co.reshape(-1, 3), world_matrix(obj)).reshape(m, n, 3)
