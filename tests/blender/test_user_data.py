"""The user's own data and objects survive our operators (a QA pass found
each of these broken): mesh data on a web across Propagate and Reset, webs
moved as a whole, linked webs, shape keys, renames and Edit Mode during a
modal job, a guide left behind by a moved web."""
from __future__ import annotations

import os
import sys
from types import SimpleNamespace

import numpy as np
import pytest

import bpy

from gs_helpers import (GUIDE, MODULE, ReportingStandIn, build, check_consistent, configure, make_curve,
                        solver, stored_P, view3d, web_array)


def runner():
    return sys.modules[f"{MODULE}.operators.runner"]


def add_user_data(web):
    """A UV map, a material index, smooth shading, a seam, a vertex group and
    an own attribute, each with values that differ per element."""
    me = web.data
    uv = me.uv_layers.new(name="MyUV")
    k = len(me.loops)
    uv.data.foreach_set("uv", np.arange(2 * k, dtype=np.float32) / k)
    web.data.materials.append(bpy.data.materials.new("A"))
    web.data.materials.append(bpy.data.materials.new("B"))
    mi = (np.arange(len(me.polygons)) % 2).astype(np.int32)
    me.polygons.foreach_set("material_index", mi)
    sm = np.arange(len(me.polygons)) % 3 == 0
    me.polygons.foreach_set("use_smooth", sm)
    me.edges[5].use_seam = True
    seam = tuple(sorted(me.edges[5].vertices))
    vg = web.vertex_groups.new(name="Supports")
    vg.add([0, 1, 2], 0.25, "REPLACE")
    vg.add([20], 0.75, "REPLACE")
    a = me.attributes.new("my_load", "FLOAT", "POINT")
    a.data.foreach_set("value", np.arange(len(me.vertices), dtype=np.float32))
    me.update()
    return {"uv": np.arange(2 * k, dtype=np.float32) / k, "mi": mi, "smooth": sm, "seam": seam}


def check_user_data(web, ref, old_faces, old_loops, old_verts):
    me = web.data
    uv = np.empty(2 * len(me.loops), np.float32)
    me.uv_layers["MyUV"].data.foreach_get("uv", uv)
    mi = np.empty(len(me.polygons), np.int32)
    me.polygons.foreach_get("material_index", mi)
    sm = np.empty(len(me.polygons), bool)
    me.polygons.foreach_get("use_smooth", sm)
    # the first rows' faces: triangles are all first halves, then all second halves
    m, n = web.gridshell.rows, web.gridshell.cols
    q0 = old_faces // 2
    q1 = (m - 1) * (n - 1)
    new_of_old = np.concatenate([np.arange(q0), q1 + np.arange(q0)])
    assert np.array_equal(mi[new_of_old], ref["mi"][:old_faces])
    assert np.array_equal(sm[new_of_old], ref["smooth"][:old_faces])
    loops = (new_of_old[:, None] * 3 + np.arange(3)).ravel()
    assert np.array_equal(uv.reshape(-1, 2)[loops], ref["uv"].reshape(-1, 2)[:old_loops])
    seams = [tuple(sorted(e.vertices)) for e in me.edges if e.use_seam]
    assert seams == [ref["seam"]]
    vg = web.vertex_groups["Supports"]
    w = {v.index: g.weight for v in me.vertices for g in v.groups if g.group == vg.index}
    assert w == pytest.approx({0: 0.25, 1: 0.25, 2: 0.25, 20: 0.75})
    load = np.empty(len(me.vertices), np.float32)
    me.attributes["my_load"].data.foreach_get("value", load)
    assert np.array_equal(load[:old_verts], np.arange(old_verts, dtype=np.float32))
    assert not load[old_verts:].any()


def test_propagate_and_reset_keep_the_users_mesh_data():
    web = build(curve=make_curve(), kind="GGG")
    me = web.data
    ref = add_user_data(web)
    faces, loops, verts = len(me.polygons), len(me.loops), len(me.vertices)
    assert bpy.ops.gridshell.propagate(rows=2) == {"FINISHED"}
    assert web.gridshell.rows == 8
    check_consistent(web, 8)
    check_user_data(web, ref, faces, loops, verts)
    assert bpy.ops.gridshell.reset() == {"FINISHED"}  # back to 6 rows: a rebuild
    assert web.gridshell.rows == 6
    check_user_data(web, ref, faces, loops, verts)
    assert bpy.ops.gridshell.reset() == {"FINISHED"}  # same size: coordinates only
    check_user_data(web, ref, faces, loops, verts)


def _select(web):
    for o in bpy.context.selected_objects:
        o.select_set(False)
    web.select_set(True)
    bpy.context.view_layer.objects.active = web


def test_a_web_moved_as_a_whole_stays_where_it_was_put():
    """Apply Transform after moving, turning and scaling the web: Re-solve
    and Reset used to pull it back to its old place (its stored targets).
    Now they do on the moved web what they do on a copy left in place."""
    web = build(curve=make_curve(), kind="GGG")
    twin = web.copy()
    twin.data = web.data.copy()
    bpy.context.scene.collection.objects.link(twin)
    web.location = (10.0, -2.0, 1.0)
    web.rotation_euler = (0.0, 0.0, np.pi / 2)
    web.scale = (1.5, 1.5, 1.5)
    bpy.context.view_layer.update()
    M = np.array(web.matrix_world)
    with bpy.context.temp_override(active_object=web, selected_editable_objects=[web],
                                   selected_objects=[web], object=web):
        bpy.ops.object.transform_apply(location=True, rotation=True, scale=True)

    def moved(obj):
        return web_array(obj).reshape(-1, 3) @ M[:3, :3].T + M[:3, 3]

    assert np.abs(web_array(web).reshape(-1, 3) - moved(twin)).max() < 1e-4
    for op in (lambda: bpy.ops.gridshell.resolve(), lambda: bpy.ops.gridshell.propagate(rows=2),
               lambda: bpy.ops.gridshell.reset()):
        for obj in (twin, web):
            _select(obj)
            assert op() == {"FINISHED"}
        # the same web, where the user put it (it was pulled back 10 m)
        assert np.abs(web_array(web).reshape(-1, 3) - moved(twin)).max() < 1e-3
    assert web.gridshell.rows == 6 and web.gridshell.E_c < 1e-6


def test_an_edit_of_some_vertices_is_still_an_edit():
    web = build(curve=make_curve(), kind="GGG")
    co = web_array(web).reshape(-1, 3)
    co[40] += (0.0, 0.0, 0.05)
    web.data.vertices.foreach_set("co", co.astype(np.float32).ravel())
    web.data.update()
    mod = sys.modules[f"{MODULE}.operators.webstate"]
    assert not mod.follow_whole_moves(web)
    assert np.abs(stored_P(web).reshape(-1, 3)[40] - co[40]).max() > 0.04


def _linked(tmp_path, idb, store, attr):
    """``idb`` written to a library file, removed here and linked back."""
    lib, name = str(tmp_path / "lib.blend"), idb.name
    bpy.data.libraries.write(lib, {idb}, fake_user=True)
    store.remove(idb)
    with bpy.data.libraries.load(lib, link=True) as (src, dst):
        setattr(dst, attr, [name])
    return getattr(dst, attr)[0]


def test_a_linked_web_is_refused(tmp_path):
    web = build(curve=make_curve(), kind="GGG")
    web.gridshell.fabrication.trim = "V:0:4,U:1:9,W:-3:8"
    linked = _linked(tmp_path, web, bpy.data.objects, "objects")
    bpy.context.scene.collection.objects.link(linked)
    bpy.context.view_layer.objects.active = linked
    assert linked.library is not None
    for op in (bpy.ops.gridshell.reset, bpy.ops.gridshell.propagate, bpy.ops.gridshell.resolve,
               bpy.ops.gridshell.extract_slats, bpy.ops.gridshell.fabrication_trim):
        with pytest.raises(RuntimeError, match="linked from"):
            op()
    # Trim from Selection changed the linked web's settings in memory (lost on save)
    trim = linked.gridshell.fabrication.trim
    assert trim == "V:0:4,U:1:9,W:-3:8"
    with pytest.raises(RuntimeError, match="linked from"):
        bpy.ops.gridshell.fabrication_trim(clear=True)
    assert linked.gridshell.fabrication.trim == trim
    mod = sys.modules[f"{MODULE}.operators.webstate"]
    with pytest.raises(mod.InputError, match="make it local"):
        mod.load_session(linked)


def test_a_linked_web_exports(tmp_path):
    """Export Web OBJ and Export Fabrication only read the web: a web linked
    from the architect's file can be exported and cut (they were refused
    with the operators that change it). Nothing of the web changes."""
    web = build(curve=make_curve(), kind="GGG")
    P = web_array(web).copy()
    linked = _linked(tmp_path, web, bpy.data.objects, "objects")
    bpy.context.scene.collection.objects.link(linked)
    bpy.context.view_layer.objects.active = linked
    state = dict(linked["gridshell_state"].to_dict())
    assert bpy.ops.gridshell.export_web(filepath=str(tmp_path / "w.obj")) == {"FINISHED"}
    Q, header = solver().objio.read_web_obj(str(tmp_path / "w.obj"))
    np.testing.assert_allclose(Q, P, rtol=0, atol=1e-6)
    assert header["kind"] == "GGG"
    out = tmp_path / "cut"
    assert bpy.ops.gridshell.export_fabrication(directory=str(out)) == {"FINISHED"}
    assert {"slats.csv", "nodes.csv", "slats.svg", "slats.dxf", "report.json"} <= set(os.listdir(out))
    assert not linked.gridshell.fabrication.has_report  # the library's settings are left alone
    assert linked["gridshell_state"].to_dict().keys() == state.keys()
    np.testing.assert_array_equal(web_array(linked), P)


def test_a_web_with_shape_keys_is_refused():
    web = build(curve=make_curve(), kind="GGG")
    web.shape_key_add(name="Basis")
    before = web_array(web).copy()
    with pytest.raises(RuntimeError, match="shape keys"):
        bpy.ops.gridshell.optimize(iterations=2)
    assert np.array_equal(web_array(web), before)
    mod = sys.modules[f"{MODULE}.operators.webstate"]
    with pytest.raises(mod.InputError, match="shape keys"):
        mod.load_session(web)


TIMER = SimpleNamespace(type="TIMER", value="NOTHING", ctrl=False, oskey=False, shift=False)
ESC = SimpleNamespace(type="ESC", value="PRESS", ctrl=False, oskey=False, shift=False)


def _drive(cls, op, events):
    win, area, region, _ = view3d()
    out = []
    with bpy.context.temp_override(window=win, area=area, region=region):
        for ev in events:
            out.append(cls.modal(op, bpy.context, ev))
            if out[-1] not in ({"RUNNING_MODAL"}, {"PASS_THROUGH"}):
                break
    return out


def _propagating(monkeypatch, rows, steps):
    """A web with a Propagate job of ``rows`` rows, ``steps`` steps into it
    (one solver step per TIMER event): (web, job, stand-in, operator class)."""
    monkeypatch.setattr(runner(), "STEP_BUDGET", 0.0)
    web = build(curve=make_curve(), kind="GGG")
    job = sys.modules[f"{MODULE}.operators.propagate"].make_propagate_job(bpy.context, rows)
    op = ReportingStandIn(_job=job, _timer=None)
    cls = bpy.types.GRIDSHELL_OT_propagate
    _drive(cls, op, [TIMER] * steps)
    return web, job, op, cls


def test_a_rename_during_a_modal_job_is_followed(monkeypatch):
    web, job, op, cls = _propagating(monkeypatch, 2, 3)
    web.name = "Renamed Web"
    res = _drive(cls, op, [TIMER] * 2000)
    assert res[-1] == {"FINISHED"}, op.reports
    assert web.gridshell.rows == 8
    check_consistent(web, 8)
    assert not runner().RUNNING


def test_edit_mode_during_a_modal_job_pauses_it(monkeypatch):
    web, job, op, cls = _propagating(monkeypatch, 2, 3)
    shown = len(web.data.vertices)
    with bpy.context.temp_override(active_object=web, object=web):
        bpy.ops.object.mode_set(mode="EDIT")
    units = job.units
    res = _drive(cls, op, [TIMER] * 5)
    assert res == [{"RUNNING_MODAL"}] * 5 and job.units == units  # waits
    with bpy.context.temp_override(active_object=web, object=web):
        bpy.ops.object.mode_set(mode="OBJECT")
    assert len(web.data.vertices) == shown
    res = _drive(cls, op, [TIMER] * 2000)
    assert res[-1] == {"FINISHED"}, op.reports
    check_consistent(web, 8)


def test_esc_in_edit_mode_stops_the_job_and_keeps_the_web(monkeypatch):
    web, job, op, cls = _propagating(monkeypatch, 3, 30)
    with bpy.context.temp_override(active_object=web, object=web):
        bpy.ops.object.mode_set(mode="EDIT")
    res = _drive(cls, op, [ESC])
    assert res == [{"FINISHED"}], op.reports
    assert web.mode == "OBJECT"
    check_consistent(web, web.gridshell.rows)
    assert 6 <= web.gridshell.rows <= 9


def test_resolve_refuses_a_guide_left_behind_by_a_moved_web():
    guide = make_curve("Guide", pts=GUIDE)
    web = build(curve=make_curve(), guide=guide, kind="AGG")
    web.location = (5.0, 0.0, 0.0)
    bpy.context.view_layer.update()
    with bpy.context.temp_override(active_object=web, selected_editable_objects=[web],
                                   selected_objects=[web], object=web):
        bpy.ops.object.transform_apply(location=True, rotation=False, scale=False)
    before = web_array(web).copy()
    with pytest.raises(RuntimeError, match="starts .* from the end of V_0"):
        bpy.ops.gridshell.resolve()
    assert np.array_equal(web_array(web), before)
    guide.location = (5.0, 0.0, 0.0)  # the guide moved along: fine again
    bpy.context.view_layer.update()
    assert bpy.ops.gridshell.resolve() == {"FINISHED"}


def _extract(web):
    _select(web)
    assert bpy.ops.gridshell.extract_slats() == {"FINISHED"}


def test_extract_slats_never_deletes_the_users_copies():
    """Ownership went by the web's name in a custom property that Blender
    copies: a Shift+D copy of a slat object, a duplicated slats collection
    and the slats of a renamed web were deleted by the next Extract Slats."""
    web = build(curve=make_curve(), kind="GGG")
    _extract(web)
    coll = bpy.data.collections["Arc Web Slats"]
    ours = sorted(o.name for o in coll.objects)
    mine = coll.objects[0].copy()  # Shift+D of a slat object: same collection
    mine.name = "My tuned slat"
    coll.objects.link(mine)
    dup = coll.copy()  # a duplicated collection, renamed by the user
    dup.name = "Arc Web Slats (v1 keep)"
    bpy.context.scene.collection.children.link(dup)
    _extract(web)
    assert "My tuned slat" in {o.name for o in coll.objects}
    assert sorted(o.name for o in coll.objects if o.name != "My tuned slat") == ours
    assert set(dup.objects) and dup.name == "Arc Web Slats (v1 keep)"
    # rename the web, build another from the same curve: it has the old name
    web.name = "Web A"
    web_b = build(curve=bpy.data.objects["Arc"], kind="GGG")
    assert web_b.name == "Arc Web"
    _extract(web_b)
    assert set(coll.objects) >= {bpy.data.objects[n] for n in ours}  # A's slats stay
    assert len([c for c in bpy.data.collections if c.name.startswith("Arc Web Slats")]) == 3
    # the renamed web still finds its own collection
    _extract(web)
    assert len([c for c in bpy.data.collections if c.name.startswith("Arc Web Slats")]) == 3
    assert "My tuned slat" in {o.name for o in coll.objects}


def test_build_into_a_linked_active_collection_goes_to_the_scene(tmp_path):
    linked = _linked(tmp_path, bpy.data.collections.new("LibColl"), bpy.data.collections,
                     "collections")
    bpy.context.scene.collection.children.link(linked)
    layer = bpy.context.view_layer.layer_collection.children[linked.name]
    bpy.context.view_layer.active_layer_collection = layer
    assert bpy.context.collection == linked
    n_obj, n_me = len(bpy.data.objects), len(bpy.data.meshes)
    web = build(curve=make_curve(), kind="GGG")
    assert web.users_collection == (bpy.context.scene.collection,)
    assert (len(bpy.data.objects), len(bpy.data.meshes)) == (n_obj + 2, n_me + 1)  # curve + web


def test_a_scripted_drag_out_of_reach_warns_like_the_interactive_one():
    web = build(curve=make_curve(), kind="GGG")
    mod = sys.modules[f"{MODULE}.operators.drag_vertex"]
    op = ReportingStandIn(vertex=40, target=(1e3, 0.0, 0.0), approximate=True, iterations=3)
    assert mod.scripted_drag(op, bpy.context) == {"FINISHED"}
    kind, msg = op.reports[-1]
    assert kind == "WARNING" and "out of reach" in msg
    bpy.ops.gridshell.reset()
    op = ReportingStandIn(vertex=40, target=tuple(web_array(web).reshape(-1, 3)[40] + 1e-4),
                          approximate=True, iterations=3)
    assert mod.scripted_drag(op, bpy.context) == {"FINISHED"}
    assert op.reports[-1][0] == "INFO", op.reports


def test_a_nan_weight_on_a_web_is_refused_by_name():
    web = build(curve=make_curve(), kind="GGG")
    web.gridshell.lambda_fair = float("nan")
    before = web_array(web).copy()
    with pytest.raises(RuntimeError, match="λ_fair is nan"):
        bpy.ops.gridshell.resolve()
    assert np.array_equal(web_array(web), before)


def test_a_curve_in_another_scene_is_named_so():
    other = bpy.data.scenes.new("Other")
    cu = make_curve("Far")
    bpy.context.scene.collection.objects.unlink(cu)
    other.collection.objects.link(cu)
    bpy.context.scene.gridshell.curve = cu
    try:
        with pytest.raises(RuntimeError, match=r"'Far' is not in the scene \(it is in scene "
                                               r"'Other'\)"):
            bpy.ops.gridshell.build_web()
    finally:
        bpy.context.scene.gridshell.curve = None
        bpy.data.scenes.remove(other)


def test_a_curve_left_out_of_the_depsgraph_gets_a_note():
    """A curve disabled in viewports is not evaluated: its modifiers were
    silently ignored."""
    cu = make_curve()
    cu.modifiers.new("Wave", "WAVE")
    cu.hide_viewport = True
    bpy.context.view_layer.update()
    web = build(curve=cu, kind="GGG")
    assert "hidden from the viewport or in an excluded collection" in web.gridshell.warning
    cu.hide_viewport = False
    bpy.context.view_layer.update()
    web2 = build(curve=cu, kind="GGG")
    assert "hidden from the viewport" not in web2.gridshell.warning


def test_a_non_uniform_scale_on_a_web_is_warned_about():
    web = build(curve=make_curve(), kind="GGG")
    assert "transform:" not in web.gridshell.warning
    web.scale = (1.0, 1.0, 2.0)
    bpy.context.view_layer.update()
    assert bpy.ops.gridshell.optimize(iterations=1) == {"FINISHED"}
    assert "transform: the web object's scale is not uniform" in web.gridshell.warning
    web.scale = (2.0, 2.0, 2.0)  # a similarity: angles are the same in world space
    bpy.context.view_layer.update()
    assert bpy.ops.gridshell.optimize(iterations=1) == {"FINISHED"}
    assert "transform:" not in web.gridshell.warning


def test_user_data_follows_flipped_normals_and_a_repaired_topology():
    """Faces and corners were mapped by index: after Flip Normals 260 of 390
    UV corners moved to other vertices; a Reset repairing a mesh with another
    corner count raised IndexError half way through the rebuild."""
    web = build(curve=make_curve(), kind="GGG")
    me = web.data
    uv = me.uv_layers.new(name="MyUV")
    cv = np.empty(len(me.loops), np.int64)
    me.loops.foreach_get("vertex_index", cv)
    per_vertex = np.stack([cv * 0.01, cv * 0.02], axis=1).astype(np.float32)  # uv of its vertex
    uv.data.foreach_set("uv", per_vertex.ravel())
    with bpy.context.temp_override(active_object=web, object=web):
        bpy.ops.object.mode_set(mode="EDIT")
        bpy.ops.mesh.select_all(action="SELECT")
        bpy.ops.mesh.flip_normals()
        bpy.ops.object.mode_set(mode="OBJECT")
    assert bpy.ops.gridshell.propagate(rows=1) == {"FINISHED"}
    cv = np.empty(len(me.loops), np.int64)
    me.loops.foreach_get("vertex_index", cv)
    got = np.empty(2 * len(me.loops), np.float32)
    me.uv_layers["MyUV"].data.foreach_get("uv", got)
    got = got.reshape(-1, 2)
    old = cv < 6 * 14
    old_faces = np.repeat(np.arange(len(me.polygons)), 3)
    # corners of faces within the old rows carry their vertex's uv
    in_old = np.zeros(len(me.polygons), bool)
    vs = cv.reshape(-1, 3)
    in_old[(vs < 6 * 14).all(axis=1)] = True
    sel = in_old[old_faces] & old
    assert sel.sum() == 2 * 13 * 5 * 3
    assert np.allclose(got[sel], np.stack([cv[sel] * 0.01, cv[sel] * 0.02], axis=1), atol=1e-6)
    # another corner count with the same vertex and face counts: Reset repairs it
    bpy.ops.gridshell.reset()
    with bpy.context.temp_override(active_object=web, object=web):
        bpy.ops.object.mode_set(mode="EDIT")
        bpy.ops.mesh.select_all(action="DESELECT")
        bpy.ops.object.mode_set(mode="OBJECT")
    me.polygons[0].select = True
    with bpy.context.temp_override(active_object=web, object=web):
        bpy.ops.object.mode_set(mode="EDIT")
        bpy.ops.mesh.delete(type="ONLY_FACE")
        bpy.ops.mesh.select_all(action="DESELECT")
        bpy.ops.object.mode_set(mode="OBJECT")
    assert len(me.polygons) == 2 * 13 * 5 - 1
    assert bpy.ops.gridshell.reset() == {"FINISHED"}
    check_consistent(web, 6)
    assert "MyUV" in me.uv_layers


def test_moves_of_flat_and_mirrored_webs_are_followed_and_tiny_edits_are_edits():
    mod = sys.modules[f"{MODULE}.operators.webstate"]
    rng = np.random.default_rng(5)
    X = rng.standard_normal((40, 3))
    X[:, 2] = 0.0  # flat: a rotation and a reflection fit alike
    for k in range(20):
        Q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
        Y = 1.7 * X @ Q.T + rng.standard_normal(3) * 100
        s, R, t, res = solver().web.similarity(X, Y)
        assert res < 1e-9 and s == pytest.approx(1.7)
    web = build(curve=make_curve(), kind="GGG")
    P0 = stored_P(web).reshape(-1, 3)
    web.scale = (-1.0, 1.0, 1.0)  # a mirror, then applied
    bpy.context.view_layer.update()
    with bpy.context.temp_override(active_object=web, selected_editable_objects=[web],
                                   selected_objects=[web], object=web):
        bpy.ops.object.transform_apply(location=False, rotation=False, scale=True)
    mirrored = P0 * (-1.0, 1.0, 1.0)
    assert mod.follow_whole_moves(web)
    assert np.abs(stored_P(web).reshape(-1, 3) - mirrored).max() < 1e-5
    # Re-solve Keeping Edits sees no edit in a whole move
    with pytest.raises(sys.modules[f"{MODULE}.operators.resolve_edits"].NothingMoved):
        sys.modules[f"{MODULE}.operators.resolve_edits"].make_resolve_edits_job(bpy.context, 5)
    assert bpy.ops.gridshell.resolve() == {"FINISHED"}
    assert np.abs(web_array(web).reshape(-1, 3)[:14] - mirrored[:14]).max() < 1e-3
    assert max(web.gridshell.angle_max) < 0.5
    # a one-vertex edit of 1e-5 of the web's size is an edit, not a move
    co = web_array(web).reshape(-1, 3)
    size = np.linalg.norm(co.max(0) - co.min(0))
    co[40] += (0.0, 0.0, 1e-5 * size)
    web.data.vertices.foreach_set("co", co.astype(np.float32).ravel())
    web.data.update()
    assert not mod.follow_whole_moves(web)


def test_esc_before_polishs_first_step_stops_cleanly():
    build(curve=make_curve(), kind="GGG")
    job = sys.modules[f"{MODULE}.operators.polish"].make_polish_job(bpy.context, 10, 1e-9)
    op = ReportingStandIn(_job=job, _timer=None)
    res = _drive(bpy.types.GRIDSHELL_OT_polish, op, [ESC])
    assert res == [{"FINISHED"}], op.reports
    assert op.reports[-1][1].startswith("Stopped: Polished in 0 iterations")


def test_resolve_keeps_a_guide_when_v0s_end_was_dragged():
    """The guide-start check compared with V_0's end only: a drag of that
    end (approximation off) made Re-solve refuse the unmoved guide."""
    guide = make_curve("Guide", pts=GUIDE)
    web = build(curve=make_curve(), guide=guide, kind="AGG")
    mod = sys.modules[f"{MODULE}.operators.webstate"]
    st = web["gridshell_state"]
    P = np.array(st["P"].to_list()).reshape(-1, 3)
    size = np.linalg.norm(P[:14].max(0) - P[:14].min(0))
    co = web_array(web).reshape(-1, 3)
    col = int(st["guide_column"])
    co[col] += (0.0, 0.05 * size, 0.0)  # V_0's guided end moved by 5 % of V_0
    web.data.vertices.foreach_set("co", co.astype(np.float32).ravel())
    web.data.update()
    assert not mod.follow_whole_moves(web)
    assert bpy.ops.gridshell.resolve() == {"FINISHED"}


def test_slats_from_before_the_pointers_are_adopted_not_duplicated():
    web = build(curve=make_curve(), kind="GGG")
    _extract(web)
    coll = bpy.data.collections["Arc Web Slats"]
    for idb in [coll, *coll.objects]:  # as the earlier version left them
        for k in ("gridshell_slats_web", "gridshell_own_name"):
            del idb[k]
    _extract(web)
    assert [c.name for c in bpy.data.collections if c.name.startswith("Arc Web Slats")] == \
        ["Arc Web Slats"]
    assert sorted(o.name for o in coll.objects) == ["Arc Web Slats U", "Arc Web Slats V",
                                                    "Arc Web Slats W"]


@pytest.mark.parametrize("how", ["exclude", "hide_viewport"])
def test_a_curve_never_evaluated_is_read_from_its_points(how):
    """A curve disabled in viewports, or in an excluded collection, from the
    start has no evaluated mesh: it was called "empty (it evaluates to no
    points)". Its points are read, modifiers left out, with the note."""
    coll = bpy.data.collections.new("Drafts")
    bpy.context.scene.collection.children.link(coll)
    cu = make_curve("Draft")
    bpy.context.scene.collection.objects.unlink(cu)
    coll.objects.link(cu)
    bpy.context.view_layer.update()  # evaluated once, then left out
    if how == "exclude":
        bpy.context.view_layer.layer_collection.children["Drafts"].exclude = True
    else:
        cu.hide_viewport = True
    web = build(curve=cu, kind="GGG")
    assert "hidden from the viewport or in an excluded collection" in web.gridshell.warning
    ref = build(curve=make_curve("Shown"), kind="GGG")
    assert np.abs(web_array(web) - web_array(ref)).max() < 1e-6


def test_a_curve_emptied_by_its_modifier_is_refused_even_when_eye_hidden():
    """Only a curve the depsgraph leaves out (disabled in viewports, in an
    excluded collection) is read from its splines' points: one whose
    modifier deletes its geometry is refused, also when hidden with the eye
    icon (H), whose objects are still evaluated."""
    cu = make_curve("Emptied")
    mod = cu.modifiers.new("Empty", "NODES")
    mod.node_group = bpy.data.node_groups.new("Nothing", "GeometryNodeTree")  # no output: no geometry
    for hidden in (False, True):
        cu.hide_set(hidden)
        bpy.context.view_layer.update()
        configure(curve=cu, kind="GGG")
        with pytest.raises(RuntimeError, match="is empty"):
            bpy.ops.gridshell.build_web()


def test_the_reset_point_keeps_the_approximation_targets():
    """The reset point's approximation positions were stored as the first
    entries of P instead of the approximation targets: Reset (after a drag
    had grown the set) then pulled V_0 towards other vertices' places."""
    web = build(curve=make_curve(), kind="GGG")
    st = web["gridshell_state"]
    assert int(st["reset_has_appro"]) == 1
    assert list(st["reset_appro_ids"]) == list(st["appro_ids"])
    assert np.array_equal(np.array(st["reset_appro_pos"].to_list()), np.array(st["appro_pos"].to_list()))
    session = sys.modules[f"{MODULE}.operators.webstate"].load_session(web, reset=True)
    assert np.array_equal(np.asarray(session.appro_pos).reshape(-1),
                          np.array(st["appro_pos"].to_list()))
    # and after a drag grew the set, Reset goes back to the built targets
    appro_ids, appro_pos = list(st["appro_ids"]), np.array(st["appro_pos"].to_list())
    v = 3 * 14 + 7
    target = tuple(web_array(web).reshape(-1, 3)[v] + (0.0, 0.0, 0.08))
    assert bpy.ops.gridshell.drag_vertex(vertex=v, target=target) == {"FINISHED"}
    assert v in list(web["gridshell_state"]["appro_ids"])
    assert bpy.ops.gridshell.reset() == {"FINISHED"}
    st = web["gridshell_state"]
    assert list(st["appro_ids"]) == appro_ids
    assert np.array_equal(np.array(st["appro_pos"].to_list()), appro_pos)
