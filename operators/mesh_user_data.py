# SPDX-License-Identifier: GPL-3.0-or-later
"""The user's own data on a web mesh, kept across a rebuild of its geometry.

Propagate and Reset change the number of rows, so the web's mesh gets new
geometry (``webmesh.write_geometry``), and ``Mesh.clear_geometry`` drops
every attribute and the vertex groups with it: UV maps, material indices,
smooth shading, seams and sharp edges, vertex group weights, the user's own
attributes. :func:`capture` reads them before, :func:`restore` writes them
back after, on the vertices, edges, faces and face corners that both webs
have (rows stay where they are: growth appends rows after the last one, a
Reset to fewer rows drops the last ones): vertices by index, edges by their
two vertices, faces by their vertex sets and corners by (face, vertex), so
a reordering of faces or corners (Flip Normals, Sort Elements) is followed.
New elements get the defaults.
"""
from __future__ import annotations

import numpy as np

#: data_type -> (foreach field, values per element, NumPy dtype)
_FIELDS = {
    "FLOAT": ("value", 1, np.float32), "INT": ("value", 1, np.int32),
    "INT8": ("value", 1, np.int32), "BOOLEAN": ("value", 1, bool),
    "FLOAT_VECTOR": ("vector", 3, np.float32), "FLOAT2": ("vector", 2, np.float32),
    "INT32_2D": ("value", 2, np.int32), "FLOAT_COLOR": ("color", 4, np.float32),
    "BYTE_COLOR": ("color", 4, np.float32), "QUATERNION": ("value", 4, np.float32),
}
#: Blender's own topology layers (rebuilt by the new geometry) and seams,
#: which are kept through ``MeshEdge.use_seam`` (a hidden attribute in 4.2)
_SKIP = {"position", ".edge_verts", ".corner_vert", ".corner_edge", ".uv_seam", "uv_seam"}
#: our attributes, written again after every rebuild
_OURS = "gridshell_"


class UserData:
    """What :func:`capture` read: ``attrs`` [(name, domain, data_type, values
    (count, width))], ``seams`` (E,) bool, ``edges`` (E, 2) vertex pairs,
    ``groups`` [(name, weights (V,) with NaN where not a member)], the active
    UV map's name and the grid it was read from (m, n, faces)."""

    def __init__(self, m, n, faces):
        self.m, self.n, self.faces = m, n, faces
        self.attrs, self.groups = [], []
        self.seams = self.edges = None
        self.active_uv = self.render_uv = None
        self.corner_vert = self.loop_start = self.loop_total = None

    def __bool__(self):
        return bool(self.attrs or self.groups or (self.seams is not None and self.seams.any()))


def _owner(me):
    import bpy

    for obj in bpy.data.objects:
        if obj.data == me:
            return obj
    return None


def capture(me, n: int, faces: str) -> UserData | None:
    """Read the user's data of mesh ``me`` if it holds a web of ``n`` columns
    (vertex count a multiple of n); None otherwise (nothing to map). Faces
    and corners are mapped later by their vertices, not their indices (a
    Flip Normals or Sort Elements reorders them)."""
    nv = len(me.vertices)
    if n <= 0 or nv == 0 or nv % n:
        return None
    m = nv // n
    ud = UserData(m, n, faces)
    nl = len(me.loops)
    ud.corner_vert = np.empty(nl, dtype=np.int64)
    me.loops.foreach_get("vertex_index", ud.corner_vert)
    ud.loop_start = np.empty(len(me.polygons), dtype=np.int64)
    me.polygons.foreach_get("loop_start", ud.loop_start)
    ud.loop_total = np.empty(len(me.polygons), dtype=np.int64)
    me.polygons.foreach_get("loop_total", ud.loop_total)
    for a in me.attributes:
        if a.name in _SKIP or a.name.startswith(_OURS) or a.name.startswith("."):
            continue
        f = _FIELDS.get(a.data_type)
        if f is None or a.domain not in ("POINT", "EDGE", "FACE", "CORNER"):
            continue
        field, width, dtype = f
        vals = np.empty(len(a.data) * width, dtype=dtype)
        a.data.foreach_get(field, vals)
        ud.attrs.append((a.name, a.domain, a.data_type, vals.reshape(len(a.data), width)))
    ne = len(me.edges)
    ed = np.empty(ne * 2, dtype=np.int64)
    me.edges.foreach_get("vertices", ed)
    ud.edges = ed.reshape(-1, 2)
    seams = np.empty(ne, dtype=bool)
    me.edges.foreach_get("use_seam", seams)
    ud.seams = seams
    if me.uv_layers.active is not None:
        ud.active_uv = me.uv_layers.active.name
    for uv in me.uv_layers:
        if uv.active_render:
            ud.render_uv = uv.name
    obj = _owner(me)
    if obj is not None and len(obj.vertex_groups):
        w = np.full((len(obj.vertex_groups), nv), np.nan)
        for v in me.vertices:  # no foreach access to deform weights
            for g in v.groups:
                w[g.group, v.index] = g.weight
        ud.groups = [(vg.name, w[vg.index]) for vg in obj.vertex_groups]
    return ud


def _face_vertices(corner_vert, loop_start, loop_total):
    """(F, 4) sorted vertex ids per face (-1 padding for triangles); faces
    that are neither triangles nor quads get -2 everywhere (unmatched)."""
    F = len(loop_start)
    V = np.full((F, 4), -2, dtype=np.int64)
    for k in (3, 4):
        sel = loop_total == k
        if sel.any():
            idx = loop_start[sel, None] + np.arange(k)
            V[sel] = -1
            V[sel, :k] = np.sort(corner_vert[idx], axis=1)
    return V


def _face_keys(old_V, new_V):
    """Integer keys of the rows of old_V and new_V (equal rows, equal keys;
    -1 for unmatched faces)."""
    both = np.concatenate([old_V, new_V])
    _, inv = np.unique(both, axis=0, return_inverse=True)
    inv = inv.ravel().astype(np.int64)
    inv[both[:, 0] == -2] = -1
    return inv[: len(old_V)], inv[len(old_V):]


def _lookup(old_keys, new_keys):
    """For every old key, the index of the same key among new_keys or -1."""
    if len(new_keys) == 0:
        return np.full(len(old_keys), -1)
    order = np.argsort(new_keys)
    pos = np.clip(np.searchsorted(new_keys[order], old_keys), 0, len(new_keys) - 1)
    hit = (new_keys[order][pos] == old_keys) & (old_keys >= 0)
    return np.where(hit, order[pos], -1)


def _face_of_corner(loop_start, loop_total, n_corners):
    """(n_corners,) the face each corner belongs to (-1: none)."""
    out = np.full(n_corners, -1, dtype=np.int64)
    faces = np.repeat(np.arange(len(loop_start)), loop_total)
    offs = np.arange(len(faces)) - np.repeat(np.cumsum(loop_total) - loop_total, loop_total)
    out[np.repeat(loop_start, loop_total) + offs] = faces
    return out


def _corner_map(ud: UserData, me, nv):
    """(old face -> new face, old corner -> new corner), -1 where gone: faces
    by their vertex sets, corners by (face, vertex)."""
    cv = np.empty(len(me.loops), dtype=np.int64)
    me.loops.foreach_get("vertex_index", cv)
    ls = np.empty(len(me.polygons), dtype=np.int64)
    me.polygons.foreach_get("loop_start", ls)
    lt = np.empty(len(me.polygons), dtype=np.int64)
    me.polygons.foreach_get("loop_total", lt)
    nvk = max(nv, ud.m * ud.n)
    k_old, k_new = _face_keys(_face_vertices(ud.corner_vert, ud.loop_start, ud.loop_total),
                              _face_vertices(cv, ls, lt))
    fmap = _lookup(k_old, k_new)
    # corner key: (new face index, vertex)
    new_key = _face_of_corner(ls, lt, len(cv)) * (nvk + 1) + cv
    old_face_of = _face_of_corner(ud.loop_start, ud.loop_total, len(ud.corner_vert))
    f_new = np.where(old_face_of >= 0, fmap[np.maximum(old_face_of, 0)], -1)
    old_key = np.where(f_new >= 0, f_new * (nvk + 1) + ud.corner_vert, -1)
    return fmap, _lookup(old_key, new_key)


def _edge_map(old_edges, new_edges, nv):
    """Old edge index -> new edge index (-1: gone), by their vertex pairs."""
    def key(e):
        a, b = np.sort(e, axis=1).T
        return a * (nv + 1) + b
    return _lookup(key(old_edges), key(new_edges))


def restore(me, ud: UserData | None, m1: int) -> None:
    """Write what :func:`capture` read back onto ``me``, now an m1-row web of
    the same columns and faces."""
    if not ud:
        return
    n = ud.n
    nv = m1 * n
    vmap = np.where(np.arange(ud.m * n) < nv, np.arange(ud.m * n), -1)
    fmap, lmap = _corner_map(ud, me, nv)
    ne = len(me.edges)
    ed = np.empty(ne * 2, dtype=np.int64)
    me.edges.foreach_get("vertices", ed)
    emap = _edge_map(ud.edges, ed.reshape(-1, 2), max(nv, ud.m * n))  # keys unique for both
    maps = {"POINT": (vmap, nv), "EDGE": (emap, ne),
            "FACE": (fmap, len(me.polygons)), "CORNER": (lmap, len(me.loops))}
    for name, domain, data_type, vals in ud.attrs:
        field, width, dtype = _FIELDS[data_type]
        mp, count = maps[domain]
        if len(mp) != len(vals):
            continue  # the captured layer does not match its domain: leave it
        attr = me.attributes.get(name)
        if attr is None:
            attr = me.attributes.new(name, data_type, domain)
        out = np.zeros((count, width), dtype=dtype)
        if data_type == "FLOAT_COLOR" or data_type == "BYTE_COLOR":
            out[:] = 1.0  # Blender's default colour: white
        keep = mp >= 0
        out[mp[keep]] = vals[keep]
        attr.data.foreach_set(field, out.ravel())
    if ud.seams is not None and ud.seams.any():
        seams = np.zeros(ne, dtype=bool)
        keep = emap >= 0
        seams[emap[keep]] = ud.seams[keep]
        me.edges.foreach_set("use_seam", seams)
    if ud.active_uv is not None and ud.active_uv in me.uv_layers:
        me.uv_layers.active = me.uv_layers[ud.active_uv]
    if ud.render_uv is not None and ud.render_uv in me.uv_layers:
        me.uv_layers[ud.render_uv].active_render = True
    if ud.groups:
        obj = _owner(me)
        if obj is not None:
            for name, w in ud.groups:
                vg = obj.vertex_groups.get(name) or obj.vertex_groups.new(name=name)
                w = w[: min(len(w), nv)]
                member = np.flatnonzero(~np.isnan(w))
                for value in np.unique(w[member]):  # one call per distinct weight
                    idx = member[w[member] == value]
                    vg.add(idx.tolist(), float(value), "REPLACE")
    me.update()
