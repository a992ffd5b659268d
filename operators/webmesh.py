# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender data out: web meshes, their family edge attributes and error colours.

A web mesh has vertex i = r*cols + c (``solver.web``), triangles split along
the W diagonal v0-v2 (``solver.web.tri_faces``) or quads, and the attributes

* ``gridshell_V``, ``gridshell_U``, ``gridshell_W``: BOOLEAN on EDGE, marking
  each family's edges (with quad faces the W diagonals are not mesh edges, so
  ``gridshell_W`` is all False),
* ``gridshell_error``: FLOAT on POINT, the vertex's largest angle error in
  degrees (0 on the boundary),
* ``gridshell_error_color``: FLOAT_COLOR on POINT, the same on a blue-red ramp
  over 0 .. :data:`ERROR_COLOR_MAX_DEG` (the active colour attribute).
"""
from __future__ import annotations

import re

import numpy as np

import bpy

from ..solver import web as W
from ..solver.errors import InputError
from . import mesh_user_data as UD

FAMILY_ATTRS = {"V": "gridshell_V", "U": "gridshell_U", "W": "gridshell_W"}
ERROR_ATTR = "gridshell_error"
ERROR_COLOR_ATTR = "gridshell_error_color"
#: Angle error (degrees) shown as full red; 0 is blue.
ERROR_COLOR_MAX_DEG = 1.0


def face_array(m: int, n: int, faces: str) -> np.ndarray:
    return W.tri_faces(m, n) if faces == "TRIS" else W.quad_faces(m, n)


#: The largest coordinate a Blender mesh stores (32-bit floats).
FLOAT32_MAX = float(np.finfo(np.float32).max)


def check_storable(P, what: str = "the web") -> np.ndarray:
    """``P`` (..., 3) as float32, the type Blender stores vertex coordinates
    in; InputError if a coordinate is not finite there. The solver accepts
    coordinates up to 1e50 (``solver.curves.MAX_COORD``), float32 only up to
    3.4e38: written unchecked, such a web became inf in the scene. Every
    writer here checks first, before it touches the mesh."""
    X = np.asarray(P, dtype=np.float64)
    big = float(np.max(np.abs(X))) if X.size else 0.0
    if not np.isfinite(big) or big > FLOAT32_MAX:
        raise InputError(f"{what} has coordinates up to {big:.3g}, beyond the {FLOAT32_MAX:.3g} "
                         "a Blender mesh stores (32-bit floats): scale the input down")
    return X.astype(np.float32)


def write_mesh(me, verts: np.ndarray, faces: np.ndarray) -> None:
    """Fill the empty mesh ``me`` with vertices (N, 3) and faces (F, k) of one
    size k. Fast path: foreach_set, no Python loops (a 90k-vertex grid in
    0.07 s, against 0.2-0.3 s for from_pydata). InputError (the mesh
    untouched) if a coordinate does not fit Blender's float32."""
    co = check_storable(verts, "the mesh")
    faces = np.asarray(faces)
    me.vertices.add(len(verts))
    me.vertices.foreach_set("co", co.reshape(-1))
    me.loops.add(faces.size)
    me.loops.foreach_set("vertex_index", faces.reshape(-1).astype(np.int32))
    me.polygons.add(len(faces))
    me.polygons.foreach_set("loop_start", (np.arange(len(faces)) * faces.shape[1]).astype(np.int32))
    me.update(calc_edges=True)


def write_geometry(me, P: np.ndarray, faces: str = "TRIS") -> None:
    """Replace the geometry of mesh ``me`` by web ``P`` (m, n, 3) with the
    family edge attributes. The user's data on the rows both webs have (UV
    maps, materials, shading, seams, vertex groups, own attributes) is kept
    (:mod:`mesh_user_data`)."""
    P = np.asarray(P, dtype=np.float64)
    check_storable(P)  # before the old geometry is cleared
    m, n = P.shape[:2]
    try:
        kept = UD.capture(me, n, faces)
    except Exception:  # noqa: BLE001 - the user's extras must never block the web
        kept = None
    me.clear_geometry()
    write_mesh(me, P.reshape(-1, 3), face_array(m, n, faces))
    write_family_attributes(me, n)
    try:
        UD.restore(me, kept, m)
    except Exception as exc:  # noqa: BLE001
        print(f"Gridshell: could not restore the mesh's own data: {exc}")


def family_masks(edges: np.ndarray, n: int) -> dict:
    """Boolean (E,) masks of the V, U and W edges among ``edges`` (E, 2)."""
    a, b = np.sort(edges, axis=1).T
    d = b - a
    same_row = (a // n) == (b // n)
    return {"V": (d == 1) & same_row, "U": d == n, "W": (d == n + 1) & ~same_row}


def write_family_attributes(me, n: int) -> None:
    masks = edge_masks(me, n)
    for fam, name in FAMILY_ATTRS.items():
        attr = me.attributes.get(name)
        if attr is None or attr.domain != "EDGE" or attr.data_type != "BOOLEAN":
            if attr is not None:
                me.attributes.remove(attr)
            attr = me.attributes.new(name, "BOOLEAN", "EDGE")
        attr.data.foreach_set("value", masks[fam])


def write_coords(me, P: np.ndarray) -> None:
    """Move the vertices of a mesh that already has the web's topology
    (InputError, the mesh untouched, if a coordinate does not fit float32)."""
    me.vertices.foreach_set("co", check_storable(P).reshape(-1))
    me.update()


def edge_masks(me, n: int) -> dict:
    """:func:`family_masks` of the mesh's own edges (n columns)."""
    ed = np.empty(len(me.edges) * 2, dtype=np.int64)
    me.edges.foreach_get("vertices", ed)
    return family_masks(ed.reshape(-1, 2), n)


def has_grid(me, m: int, n: int, faces: str) -> bool:
    """The mesh is the m x n web's grid: its vertex and face counts, and
    its edges exactly the web's V, U (and, with triangles, W) edges."""
    if len(me.vertices) != m * n or len(me.polygons) != len(face_array(m, n, faces)):
        return False
    k = edge_masks(me, n)
    nw = (m - 1) * (n - 1) if faces == "TRIS" else 0
    return bool((k["V"] | k["U"] | k["W"]).all() and k["V"].sum() == m * (n - 1)
                and k["U"].sum() == (m - 1) * n and k["W"].sum() == nw
                and len(me.edges) == m * (n - 1) + (m - 1) * n + nw)


def show_web(me, P: np.ndarray, faces: str) -> None:
    """Coordinates in place when the size matches, new geometry otherwise."""
    m, n = P.shape[:2]
    if len(me.vertices) == m * n and len(me.polygons) == len(face_array(m, n, faces)):
        write_coords(me, P)
    else:
        write_geometry(me, P, faces)


def read_coords(me) -> np.ndarray:
    """(N, 3) float64 of the mesh's (float32) vertex coordinates."""
    co = np.empty(len(me.vertices) * 3, dtype=np.float64)
    me.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


def error_colors(err: np.ndarray, top: float = ERROR_COLOR_MAX_DEG) -> np.ndarray:
    """RGBA (N, 4) float32: blue (0) - cyan - green - yellow - red (>= top)."""
    t = np.clip(np.asarray(err, float) / top, 0.0, 1.0)
    stops = np.array([[0.05, 0.15, 0.9], [0.0, 0.8, 0.9], [0.1, 0.8, 0.1],
                      [0.95, 0.85, 0.0], [0.9, 0.05, 0.05]])
    x = t * (len(stops) - 1)
    i = np.minimum(x.astype(int), len(stops) - 2)
    f = (x - i)[:, None]
    rgb = stops[i] * (1 - f) + stops[i + 1] * f
    return np.concatenate([rgb, np.ones((len(t), 1))], axis=1).astype(np.float32)


def write_errors(me, vertex_error: np.ndarray) -> None:
    """``gridshell_error`` and its colour attribute (made active)."""
    err = np.asarray(vertex_error, dtype=np.float64).reshape(-1)
    attr = me.attributes.get(ERROR_ATTR)
    if attr is None or attr.domain != "POINT" or attr.data_type != "FLOAT":
        if attr is not None:
            me.attributes.remove(attr)
        attr = me.attributes.new(ERROR_ATTR, "FLOAT", "POINT")
    attr.data.foreach_set("value", err.astype(np.float32))
    col = me.color_attributes.get(ERROR_COLOR_ATTR)
    if col is None or col.domain != "POINT" or col.data_type != "FLOAT_COLOR":
        if col is not None:
            me.color_attributes.remove(col)
        col = me.color_attributes.new(ERROR_COLOR_ATTR, "FLOAT_COLOR", "POINT")
    col.data.foreach_set("color", error_colors(err).reshape(-1))
    show_colors(me, col)
    me.update()


def show_colors(me, col) -> None:
    """Make the colour attribute ``col`` the one shown and rendered."""
    me.color_attributes.active_color = col
    try:
        me.color_attributes.render_color_index = me.color_attributes.active_color_index
    except (AttributeError, TypeError):  # not in every Blender version
        pass


def new_web_object(context, name: str, P: np.ndarray, faces: str):
    """A new mesh object ``name`` holding web P (world coordinates, identity
    transform), linked to the active collection, made active and selected."""
    coll = getattr(context, "collection", None)
    if coll is None or coll.library is not None or getattr(coll, "override_library", None):
        coll = context.scene.collection  # a linked collection takes no new objects
    check_storable(P)  # nothing is created for a web Blender cannot store
    me = bpy.data.meshes.new(name)
    write_geometry(me, P, faces)
    obj = bpy.data.objects.new(name, me)
    coll.objects.link(obj)
    select_only(context, obj)
    return obj


def select_only(context, obj) -> None:
    """Make ``obj`` the active, only selected object (selection is view-layer
    state, not object data). An object outside the context's view layer (the
    user switched scene while a job ran, or excluded its collection) is
    left unselected: Blender refuses to select it, and that refusal at the
    end of a Build Web job removed the finished web as a failed one."""
    vl = context.view_layer
    try:
        obj.select_set(True)
    except RuntimeError:  # not in this view layer (a new object is, before its list updates)
        return
    for o in context.selected_objects:
        if o != obj:
            o.select_set(False)
    vl.objects.active = obj


def remove_object(obj) -> None:
    """Remove an object *we created* and its mesh."""
    me = obj.data if obj.type == "MESH" else None
    bpy.data.objects.remove(obj)
    if me is not None and me.users == 0:
        bpy.data.meshes.remove(me)


#: Our output objects and collections carry their own name under this key:
#: Blender copies ID properties to a Shift+D copy or a duplicated collection,
#: which then has another name, so a copy the user made is never taken for ours.
OWN_NAME = "gridshell_own_name"


#: ... and the web's name when we made them: see :func:`_renamed_by_clash`.
OWN_WEB = "gridshell_own_web"
#: The suffix Blender adds to a name that is taken (".001").
_CLASH_SUFFIX = re.compile(r"\.\d{3,}")


def _renamed_by_clash(idb, key, web) -> bool:
    """Blender renamed this output and its web for a name clash, as an append
    into a file that has their names does ("Arc Web.001", "Arc Web Slats
    U.001"): both names are the ones we stamped plus a ".NNN" suffix, the
    web has no output under the stamped name, and no second output carries
    the same stamp (a Shift+D copy also gets a suffix, but beside its
    original or its renamed original: then neither is taken)."""
    own, w0 = idb.get(OWN_NAME), idb.get(OWN_WEB)
    if not (isinstance(own, str) and isinstance(w0, str)):
        return False
    if not (idb.name.startswith(own) and _CLASH_SUFFIX.fullmatch(idb.name[len(own):])
            and web.name.startswith(w0) and _CLASH_SUFFIX.fullmatch(web.name[len(w0):])):
        return False
    store = bpy.data.collections if isinstance(idb, bpy.types.Collection) else bpy.data.objects
    original = store.get(own)
    if original is not None and original.get(key) == web:
        return False  # the original is there: this is a copy of it
    # a copy made of the renamed output looks the same: with two, keep both
    twins = sum(1 for o in store if o.get(key) == web and o.get(OWN_NAME) == own)
    return twins == 1


def _ours(idb, key, web) -> bool:
    """``idb`` is an output of ours for ``web``: local, pointing to the web
    (an ID pointer: it follows renames of the web, and a copy of the web does
    not inherit it), and still under the name we gave it (or renamed with
    its web for a name clash, :func:`_renamed_by_clash`)."""
    return (idb.library is None and idb.get(key) == web
            and (idb.get(OWN_NAME) == idb.name or _renamed_by_clash(idb, key, web)))


def mark_ours(idb, key, mark, web) -> None:
    """Mark an object or collection we just made for ``web`` (``mark``: the
    web's name, for people reading the custom properties): the pointer to
    the web, the name we gave it and the web's name then."""
    idb[mark] = web.name
    idb[key] = web
    idb[OWN_NAME] = idb.name
    idb[OWN_WEB] = web.name


def _in_scene(coll, scene) -> bool:
    return coll == scene.collection or coll in scene.collection.children_recursive


def output_parent(context, web):
    """Where our output collections go: the web's first collection in this
    scene that is local, else the scene's own collection."""
    scene = context.scene
    for c in web.users_collection:
        if c.library is None and _in_scene(c, scene):
            return c
    return scene.collection


def owned_collection(context, web, name, mark, key):
    """The collection that holds the outputs ``key`` of ``web``: ours from an
    earlier run (:func:`_ours`; its objects of ours are removed, anything
    else in it, copies of ours included, is left alone), or a new one beside
    the web in this scene."""
    for coll in bpy.data.collections:
        if _ours(coll, key, web):
            for o in list(coll.objects):
                if _ours(o, key, web):
                    remove_object(o)
            if not _in_scene(coll, context.scene):
                output_parent(context, web).children.link(coll)
            return coll
    for coll in bpy.data.collections:
        # made before the pointers existed (the web's name only): adopt it
        # and replace its unstamped objects, as that version did
        if (coll.library is None and coll.get(key) is None and coll.get(mark) == web.name
                and coll.name.startswith(name)):
            for o in list(coll.objects):
                if o.get(key) is None and o.get(mark) == web.name:
                    remove_object(o)
            mark_ours(coll, key, mark, web)
            return coll
    coll = bpy.data.collections.new(name)
    mark_ours(coll, key, mark, web)
    output_parent(context, web).children.link(coll)
    return coll
