"""What users do that the add-on must answer clearly (found by a QA pass):
webs far from the world origin, linked duplicates, objects deleted with the
Delete key (unlinked, still in bpy.data), design files the command line
refuses, Polish on a web it cannot polish, flattened objects."""
from __future__ import annotations

import json
import sys

import numpy as np
import pytest

import bpy

from gs_helpers import (GUIDE, MODULE, build, configure, coords, datablock_counts, make_curve,
                        stored_P)


def mod(name):
    return sys.modules[f"{MODULE}.operators.{name}"]


def unlink(obj):
    """What the Delete key does to an object a pointer property still uses:
    it leaves the scene but stays in bpy.data."""
    for coll in list(obj.users_collection):
        coll.objects.unlink(obj)


# --- far from the world origin -----------------------------------------------

def test_a_web_far_from_the_origin_warns_about_single_precision():
    """The mesh holds world coordinates in float32 (issue 3: identity
    transform). 10 km out they are rounded to 1e-3, which on this arc's
    0.3 edges adds tens of degrees of angle error: the panel says so and names
    the accurate stored web; near the origin it says nothing."""
    near = build(curve=make_curve("Near"), kind="GGG")
    assert "single precision" not in near.gridshell.warning
    far = build(curve=make_curve("Far", location=(1.0e4, 0.0, 0.0)), kind="GGG")
    pg = far.gridshell
    parts = mod("webstate").warning_parts(pg)
    msg = next(p for p in parts if p.startswith("single precision:"))
    assert "from the world origin" in msg and "near the world origin" in msg
    # the stored doubles are the same web as near the origin, moved
    np.testing.assert_allclose(stored_P(far) - [1.0e4, 0.0, 0.0], stored_P(near), atol=1e-8)
    assert max(pg.angle_max) > max(near.gridshell.angle_max) + mod("webstate").ROUNDING_DEG


# --- linked duplicates ---------------------------------------------------------

def test_a_linked_duplicate_is_refused_and_both_webs_stay():
    web = build(curve=make_curve(), kind="GGG")
    dup = web.copy()  # Alt+D: a new object on the same mesh, with the same state
    bpy.context.scene.collection.objects.link(dup)
    before = coords(web).copy()
    for obj in (dup, web):
        bpy.context.view_layer.objects.active = obj
        with pytest.raises(RuntimeError, match="linked duplicate"):
            bpy.ops.gridshell.propagate(rows=1)
        with pytest.raises(RuntimeError, match="Make Single User"):
            bpy.ops.gridshell.reset()
    assert np.array_equal(coords(web), before)
    # once single-user, each continues on its own
    dup.data = web.data.copy()
    bpy.context.view_layer.objects.active = dup
    assert bpy.ops.gridshell.propagate(rows=1) == {"FINISHED"}
    assert dup.gridshell.rows == web.gridshell.rows + 1
    assert np.array_equal(coords(web), before)


# --- objects deleted with the Delete key ---------------------------------------

def test_build_web_names_a_deleted_curve():
    cu = make_curve("Arch")
    configure(kind="GGG")
    bpy.context.scene.gridshell.curve = cu
    unlink(cu)
    before = datablock_counts()
    with pytest.raises(RuntimeError, match=r"'Arch' is not in the scene \(deleted\?\)"):
        bpy.ops.gridshell.build_web()
    assert datablock_counts() == before


def test_live_guide_notices_a_guide_deleted_with_the_delete_key():
    web = build(curve=make_curve(), guide=make_curve("G", pts=GUIDE), kind="AGG")
    LG = mod("live_guide")
    key = LG.guide_key(web, bpy.context.scene)
    unlink(bpy.data.objects["G"])
    assert LG.guide_key(web, bpy.context.scene) != key
    assert LG.guide_key(web, bpy.context.scene)[0] == "missing"


def test_live_guide_says_a_guide_moved_to_another_scene_is_there():
    """It said "was deleted" (Re-solve said, rightly, not in the scene)."""
    web = build(curve=make_curve(), guide=make_curve("G", pts=GUIDE), kind="AGG")
    LG = mod("live_guide")
    ctx = bpy.context
    state = LG.LiveState()
    ctx.scene.gridshell.live_guide = True
    try:
        assert LG.live_update(ctx.scene, ctx.view_layer, ctx.evaluated_depsgraph_get(),
                              now=10.0, state=state)[0] == "unchanged"
        other = bpy.data.scenes.new("Elsewhere")
        g = bpy.data.objects["G"]
        other.collection.objects.link(g)
        ctx.scene.collection.objects.unlink(g)
        status, msg = LG.live_update(ctx.scene, ctx.view_layer, ctx.evaluated_depsgraph_get(),
                                     now=20.0, state=state)
        assert status == "error"
        assert "is not in the scene 'Scene'" in msg and "was deleted" not in msg
        bpy.data.objects.remove(g)
        status, msg = LG.live_update(ctx.scene, ctx.view_layer, ctx.evaluated_depsgraph_get(),
                                     now=30.0, state=state)
        assert status == "error" and "was deleted" in msg
        bpy.data.scenes.remove(other)
    finally:
        ctx.scene.gridshell.live_guide = False


def test_a_straight_guide_is_told_what_a_guide_needs():
    """Re-solve and Live Guide told a straight guide "a web needs a curved
    first curve"."""
    web = build(curve=make_curve(), guide=make_curve("G", pts=GUIDE), kind="AGG")
    g = bpy.data.objects["G"]
    for i, p in enumerate(g.data.splines[0].points):
        p.co = (0.3 * i, -0.3 * i, 0.0, 1.0)
    bpy.context.view_layer.update()
    LG = mod("live_guide")
    with pytest.raises(Exception, match="straight.*binormals"):
        LG.fresh_guide(web, mod("webstate").load_session(web), bpy.context.evaluated_depsgraph_get())


def test_resolve_after_the_guide_was_deleted_keeps_the_stored_guide():
    web = build(curve=make_curve(), guide=make_curve("G", pts=GUIDE), kind="AGG")
    g = bpy.data.objects["G"]
    guide_before = np.array(web["gridshell_state"]["guide_points"].to_list())
    unlink(g)  # the panel's Guide field still points to it
    assert bpy.data.objects.get("G") is not None
    LG = mod("live_guide")
    # out of the scene but in the file (also a guide appended without being
    # placed): said so, not just "deleted"
    with pytest.raises(LG.GuideMissing, match="not in the scene 'Scene' .*link it into the scene"):
        LG.fresh_guide(web, mod("webstate").load_session(web), bpy.context.evaluated_depsgraph_get())
    assert bpy.ops.gridshell.resolve() == {"FINISHED"}
    assert np.array_equal(np.array(web["gridshell_state"]["guide_points"].to_list()), guide_before)


def test_warnings_with_semicolons_are_replaced_whole():
    """Warnings are kept one per line: the Live Guide message contains "; ",
    and splitting on that left its second half behind after a Re-solve."""
    WS = mod("webstate")
    pg = build(curve=make_curve(), kind="GGG").gridshell
    pg.warning = ""
    WS.replace_warnings(pg, ("Live Guide:",), ["Live Guide: the guide was deleted; the web is unchanged "
                                               "(turn Live Guide off)", "other note"])
    assert WS.warning_parts(pg)[0].endswith("(turn Live Guide off)")
    WS.replace_warnings(pg, ("Live Guide:",), [])
    assert WS.warning_parts(pg) == ["other note"]


# --- design files ---------------------------------------------------------------

@pytest.mark.parametrize("content, word", [
    ('{"kind": "GGG", "cols": 2}', "cols"),
    ('{"kind": "GGG", "lambda-fair": NaN}', "lambda-fair"),
    ('{"kind": "GGG", "rows": -5}', "rows"),
    ('{"kind": "GGG", "rows": 1}', "rows"),
    ('{"kind": "GGG", "cols": 20.7}', "cols"),
    ('{"kind": "GGG", "tolerance": -1}', "tolerance"),
    ('{"kind": "GGG", "tilt-start": 95}', "tilt-start"),
    ('{"kind": "GGG", "flip-side": "false"}', "flip-side"),
])
def test_load_design_refuses_what_the_command_line_refuses(tmp_path, content, word):
    gs = configure(kind="AAG", rows=9, cols=20)
    before = {k: getattr(gs, k) for k in ("kind", "rows", "cols", "lambda_fair", "tolerance")}
    f = tmp_path / "bad.json"
    f.write_text(content)
    with pytest.raises(RuntimeError, match=word):
        bpy.ops.gridshell.load_design(filepath=str(f))
    assert {k: getattr(gs, k) for k in before} == before


def test_load_design_takes_a_file_without_kind_or_rows(tmp_path):
    """A design file need not set every setting: null or absent keeps the panel's."""
    gs = configure(kind="AAG", rows=9, cols=20)
    f = tmp_path / "part.json"
    f.write_text('{"rows": null, "kind": null, "cols": 24}')
    assert bpy.ops.gridshell.load_design(filepath=str(f)) == {"FINISHED"}
    assert (gs.kind, gs.rows, gs.cols) == ("AAG", 9, 24)


def test_save_design_writes_the_numbers_the_user_typed(tmp_path):
    configure(kind="GGG", lambda_fair=0.002, tolerance=1e-5, width_start=0.7)
    path = tmp_path / "d.json"
    assert bpy.ops.gridshell.save_design(filepath=str(path)) == {"FINISHED"}
    text = path.read_text()
    d = json.loads(text)
    assert d["lambda-fair"] == 0.002 and d["tolerance"] == 1e-05 and d["width-start"] == 0.7
    assert "0.0020000000949949026" not in text


# --- Polish and flattened objects ---------------------------------------------

@pytest.mark.parametrize("kind", ["AGG", "AAG"])
def test_polish_is_greyed_out_on_webs_it_cannot_polish(kind):
    build(curve=make_curve(), kind=kind)
    assert not bpy.ops.gridshell.polish.poll()
    build(curve=make_curve("G2"), kind="GGG")
    assert bpy.ops.gridshell.polish.poll()


def test_a_curve_scaled_to_zero_is_named_and_a_flattened_one_builds():
    """Scale 0 on every axis collapses the curve: the message says its points
    coincide (it said 'rescale it'). Flattened on one axis (S Z 0) it is a
    planar curve, which makes a good web."""
    cu = make_curve("Point", scale=(0.0, 0.0, 0.0))
    configure(kind="GGG")
    bpy.context.scene.gridshell.curve = cu
    before = datablock_counts()
    with pytest.raises(RuntimeError, match="coincide"):
        bpy.ops.gridshell.build_web()
    assert datablock_counts() == before
    web = build(curve=make_curve("Flat", scale=(1.0, 0.0, 1.0)), kind="GGG")
    assert web.gridshell.converged
    assert np.abs(coords(web)[:14, 1]).max() < 1e-3  # V_0 (approximated) lies in y = 0


def test_a_web_scaled_to_zero_is_not_exported(tmp_path):
    web = build(curve=make_curve(), kind="GGG")
    web.scale = (1.0, 1.0, 0.0)
    with pytest.raises(RuntimeError, match="scale of 0"):
        bpy.ops.gridshell.export_web(filepath=str(tmp_path / "w.obj"))
    assert not (tmp_path / "w.obj").exists()



def test_the_guide_is_followed_through_a_rename_and_not_replaced_by_its_old_name():
    """The guide was found by name: renamed, its edits were ignored, and an
    unrelated curve given the old name silently steered the web."""
    web = build(curve=make_curve(), guide=make_curve("G", pts=GUIDE), kind="AGG")
    g = bpy.data.objects["G"]
    LG = mod("live_guide")
    g.name = "Renamed guide"
    assert LG.guide_object(web) == g and LG.guide_name(web) == "Renamed guide"
    impostor = make_curve("G", pts=[(0.0, 0.0, 0.0), (1.0, 0.5, 0.0), (2.0, 0.4, 0.3), (3.0, 0.0, 1.0)])
    assert impostor.name == "G"
    assert LG.guide_object(web) == g
    key = LG.guide_key(web, bpy.context.scene)
    g.data.splines[0].points[3].co = (0.86, -0.76, 0.4, 1.0)  # the real guide edited
    assert LG.guide_key(web, bpy.context.scene) != key
    assert bpy.ops.gridshell.resolve() == {"FINISHED"}
    G = np.array(web["gridshell_state"]["guide_points"].to_list()).reshape(-1, 3)
    assert np.allclose(G[3], (0.86, -0.76, 0.4), atol=1e-6)


def test_messages_for_objects_that_are_not_curves():
    """'E' is a empty object; a mesh line (an imported curve) got no hint
    that Convert > Curve makes it usable."""
    R = mod("readers")
    empty = bpy.data.objects.new("E", None)
    bpy.context.scene.collection.objects.link(empty)
    with pytest.raises(R.InputError, match="'E' is an empty object, not a curve"):
        R.read_curve(empty, bpy.context.evaluated_depsgraph_get(), "curve")
    me = bpy.data.meshes.new("Line")
    me.from_pydata([(i, 0.1 * i * i, 0) for i in range(12)], [(i, i + 1) for i in range(11)], [])
    line = bpy.data.objects.new("Line", me)
    bpy.context.scene.collection.objects.link(line)
    with pytest.raises(R.InputError, match="Object > Convert > Curve"):
        R.grid_shape(line)


def _evaluated_chain(cu):
    """The evaluated curve's points in edge-chain order from vertex 0 (the reference)."""
    dg = bpy.context.evaluated_depsgraph_get()
    ev = cu.evaluated_get(dg)
    me = ev.to_mesh()
    try:
        co = np.array([v.co[:] for v in me.vertices])
        nb = {i: [] for i in range(len(co))}
        for e in me.edges:
            a, b = e.vertices
            nb[a].append(b)
            nb[b].append(a)
    finally:
        ev.to_mesh_clear()
    order, prev = [0], None
    while True:
        nxt = [v for v in nb[order[-1]] if v != prev]
        if not nxt:
            break
        prev = order[-1]
        order.append(nxt[0])
    return co[order]


def test_a_curve_whose_modifier_renumbers_it_is_read_along_its_chain():
    """A Subdivision Surface modifier on a 13-point curve evaluates to 25
    points in another vertex order: it was read as 'only 1 point'."""
    R = mod("readers")
    cu = make_curve("Sub")
    cu.modifiers.new("s", "SUBSURF")
    bpy.context.view_layer.update()
    X, notes = R.read_curve(cu, bpy.context.evaluated_depsgraph_get(), "curve")
    ref = _evaluated_chain(cu)
    assert len(X) == len(ref) > 13
    np.testing.assert_allclose(X, ref, atol=1e-6)  # world = local here
    build(curve=cu, kind="GGG")


def test_modifier_pieces_beyond_the_first_are_named():
    """Array (no merge) makes 3 pieces: the web used the first silently."""
    R = mod("readers")
    cu = make_curve("Arr")
    m = cu.modifiers.new("a", "ARRAY")
    m.count = 3
    bpy.context.view_layer.update()
    X, notes = R.read_curve(cu, bpy.context.evaluated_depsgraph_get(), "curve")
    assert len(X) == 13
    assert any("3 separate pieces" in n and "only the first" in n for n in notes), notes
    m.use_merge_vertices = True
    m.use_relative_offset = False
    m.use_constant_offset = True
    from gs_helpers import ARC
    m.constant_offset_displace = tuple(np.array(ARC[-1]) - np.array(ARC[0]))
    bpy.context.view_layer.update()
    X, notes = R.read_curve(cu, bpy.context.evaluated_depsgraph_get(), "curve")
    assert len(X) == 37 and not any("pieces" in n for n in notes), (len(X), notes)
