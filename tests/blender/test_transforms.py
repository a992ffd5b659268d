"""Object transforms that were not applied: the web operators read their
inputs in the right frame (world for Build Web, the web's mesh coordinates
for the guide of Re-solve and Live Guide), and the panel warns about a
transform that is not a similarity, a shear from a parent included."""
from __future__ import annotations

import numpy as np

import bpy
from mathutils import Vector

from gs_helpers import GUIDE, build, configure, make_curve, solver, stored_P, web_array

LOC = (5.0, 0.0, 0.0)
ROT = (0.3, -0.2, 0.7)


def world(obj, pts):
    M = np.array(obj.matrix_world)
    return np.asarray(pts, float) @ M[:3, :3].T + M[:3, 3]


def mesh_of(obj, pts_world):
    """World points in ``obj``'s mesh (object) coordinates."""
    Minv = np.linalg.inv(np.array(obj.matrix_world))
    return np.asarray(pts_world, float) @ Minv[:3, :3].T + Minv[:3, 3]


def guide_points(web):
    return np.array(web["gridshell_state"]["guide_points"].to_list()).reshape(-1, 3)


def test_resolve_reads_the_guide_in_the_moved_webs_mesh_coordinates():
    """Web and guide moved and turned together, the transform not applied:
    the guide was taken into the web's mesh coordinates with the web's
    matrix instead of its inverse, so it landed over 9 m from V_0's end and
    Re-solve refused ("the guide curve 'G' starts ... from the end of V_0")
    (Live Guide read it the same way)."""
    web = build(curve=make_curve(), guide=make_curve("G", pts=GUIDE), kind="AGG")
    g = bpy.data.objects["G"]
    G0 = guide_points(web).copy()
    for ob in (web, g):
        ob.location, ob.rotation_euler = LOC, ROT
    bpy.context.view_layer.update()
    assert bpy.ops.gridshell.resolve() == {"FINISHED"}
    web = bpy.data.objects[web.name]
    ref = mesh_of(web, world(g, np.array(GUIDE, np.float32)))
    size = solver().web.bbd(stored_P(web))
    G = guide_points(web)
    assert G.shape == ref.shape
    assert np.abs(G - ref).max() < 1e-6 * size
    assert np.abs(G - G0).max() < 1e-6 * size  # the same guide as before the move


def grid_mesh(name, P):
    """A plain grid mesh object (row-major vertices, U, V and a diagonal)."""
    m, n = P.shape[:2]
    i = np.arange(m * n).reshape(m, n)
    edges = ([(a, b) for r in range(m) for a, b in zip(i[r, :-1], i[r, 1:])]
             + [(a, b) for r in range(m - 1) for a, b in zip(i[r], i[r + 1])]
             + [(a, b) for r in range(m - 1) for a, b in zip(i[r, :-1], i[r + 1, 1:])])
    me = bpy.data.meshes.new(name)
    me.from_pydata(P.reshape(-1, 3).tolist(), [tuple(map(int, e)) for e in edges], [])
    ob = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(ob)
    return ob


def build_from(src, rows):
    configure(kind="GGG", rows=rows, iterations=0)
    bpy.context.scene.gridshell.curve = None
    bpy.context.view_layer.objects.active = src
    assert bpy.ops.gridshell.build_web() == {"FINISHED"}
    return bpy.context.active_object


def test_build_from_a_moved_mesh_strip_starts_at_its_world_position():
    """A 2-row grid mesh strip with a location and rotation: its mesh
    coordinates were read without the object transform, so the web grew
    from where the strip would be untransformed."""
    base = web_array(build(curve=make_curve(), kind="GGG", rows=2))
    strip = grid_mesh("Strip", base)
    strip.location, strip.rotation_euler = LOC, ROT
    bpy.context.view_layer.update()
    expect = world(strip, base.reshape(-1, 3)).reshape(base.shape)
    web = build_from(strip, rows=4)
    assert np.allclose(np.array(web.matrix_world), np.eye(4))
    P = web_array(web)
    size = solver().web.bbd(P)
    assert np.abs(P[:2] - expect).max() < 1e-5 * size


def test_build_from_a_moved_web_starts_at_its_world_position():
    """An existing web object with a location and rotation as the source:
    its stored web was taken with an identity matrix, so the new web lay
    where the old one was before it was moved."""
    old = build(curve=make_curve(), kind="GGG", rows=3)
    old.location, old.rotation_euler = LOC, ROT
    bpy.context.view_layer.update()
    expect = world(old, stored_P(old).reshape(-1, 3)).reshape(3, 14, 3)
    web = build_from(old, rows=5)
    assert web != old and np.allclose(np.array(web.matrix_world), np.eye(4))
    P = web_array(web)
    size = solver().web.bbd(P)
    assert np.abs(P[:3] - expect).max() < 1e-5 * size


def test_a_parent_shearing_the_web_is_warned_about():
    """A web under a parent scaled (1, 1, 2) and turned so that its world
    matrix shears it (its columns equally long but not orthogonal): the
    check looked only at the diagonal of the metric and gave no warning,
    though the exported web's angles are not the ones shown."""
    web = build(curve=make_curve(), kind="GGG")
    assert "transform:" not in web.gridshell.warning
    parent = bpy.data.objects.new("Parent", None)
    bpy.context.scene.collection.objects.link(parent)
    parent.scale = (1.0, 1.0, 2.0)
    parent.rotation_euler = (0.0, 0.0, np.pi / 4)
    web.parent = parent
    # the web's (1, 1, 1) along the parent's z: every column of the world
    # matrix is sqrt(2) long, and each pair is 60 degrees apart
    web.rotation_euler = Vector((1, 1, 1)).rotation_difference(Vector((0, 0, 1))).to_euler()
    bpy.context.view_layer.update()
    A = np.array(web.matrix_world)[:3, :3]
    G = A.T @ A
    assert np.allclose(np.diag(G), 2.0) and np.abs(G - 2.0 * np.eye(3)).max() > 0.5
    assert bpy.ops.gridshell.optimize(iterations=1) == {"FINISHED"}
    assert "transform: the web object's scale is not uniform" in web.gridshell.warning
    # the parent's own scale, with the web not turned in it, is warned about too
    web.rotation_euler = (0.0, 0.0, 0.0)
    bpy.context.view_layer.update()
    assert bpy.ops.gridshell.optimize(iterations=1) == {"FINISHED"}
    assert "transform: the web object's scale is not uniform" in web.gridshell.warning
    parent.scale = (2.0, 2.0, 2.0)  # a similarity: no warning
    bpy.context.view_layer.update()
    assert bpy.ops.gridshell.optimize(iterations=1) == {"FINISHED"}
    assert "transform:" not in web.gridshell.warning
