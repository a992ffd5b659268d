"""Interactive design (issue 4): Drag Web Vertex driven with stand-in events,
Polish, Re-solve Keeping Edits, Live Guide and the guide sliders."""
from __future__ import annotations

import sys
from types import SimpleNamespace

import numpy as np
import pytest

import bpy

from gs_helpers import (GUIDE, MODULE, RecordingLayout, ReportingStandIn, build, check_consistent, make_curve,
                        stored_P, view3d, web_array)



def mod(name):
    return sys.modules[f"{MODULE}.operators.{name}"]


def ev(type_, value="NOTHING", x=0.0, y=0.0, shift=False, ctrl=False):
    return SimpleNamespace(type=type_, value=value, mouse_region_x=x, mouse_region_y=y,
                           shift=shift, ctrl=ctrl, alt=False, oskey=False)


class StandIn(ReportingStandIn):
    """Plays the drag operator instance (its properties and report)."""

    def __init__(self, **kw):
        props = dict(approximate=True, iterations=3, radius=60.0, vertex=-1, target=(0.0, 0.0, 0.0))
        super().__init__(**{**props, **kw})


def override():
    win, area, region, _ = view3d()
    return bpy.context.temp_override(window=win, area=area, region=region)


def screen_xy(web, v):
    """Region pixel position of web vertex v (bpy_extras, the reference)."""
    from bpy_extras import view3d_utils

    _, _, region, rv3d = view3d()
    co = web.matrix_world @ web.data.vertices[v].co
    p = view3d_utils.location_3d_to_region_2d(region, rv3d, co)
    return float(p.x), float(p.y)


def co32(obj):
    co = np.empty(len(obj.data.vertices) * 3, np.float32)
    obj.data.vertices.foreach_get("co", co)
    return co


def drive(op, events, first=None):
    """begin() (invoke without the modal handler), then modal() per event."""
    cls = bpy.types.GRIDSHELL_OT_drag_vertex
    out = []
    with override():
        r = mod("drag_vertex").begin(op, bpy.context, first)
        out.append(r)
        for e in events:
            if "RUNNING_MODAL" not in r:
                break
            r = cls.modal(op, bpy.context, e)
            out.append(r)
    return out


@pytest.fixture(autouse=True)
def no_running_leftovers():
    yield
    sys.modules[f"{MODULE}.operators.runner"].RUNNING.clear()
    bpy.context.scene.gridshell.live_guide = False


V = 4 * 14 + 7  # an interior vertex of the 6 x 14 test web


# ---------------------------------------------------------------------------
# pick and view plane against bpy_extras
# ---------------------------------------------------------------------------

def test_pick_and_view_plane_agree_with_view3d_utils():
    from bpy_extras import view3d_utils

    web = build(curve=make_curve(), kind="GGG")
    web.location = (0.3, -0.2, 0.1)  # a transform: picking works in mesh coordinates
    bpy.context.view_layer.update()
    DR = sys.modules[f"{MODULE}.solver.drag"]
    _, _, region, rv3d = view3d()
    M = mod("drag_vertex").local_matrix(rv3d, web)
    P = web_array(web)
    xy, _ = DR.project(P.reshape(-1, 3), M, (region.width, region.height))
    ref = np.array([screen_xy(web, v) for v in range(len(web.data.vertices))])
    assert np.abs(xy - ref).max() < 1e-3
    assert DR.pick_vertex(P, M, (region.width, region.height), ref[V] + 0.4) == V
    mouse = ref[V] + (25.0, -10.0)
    anchor = web.matrix_world @ web.data.vertices[V].co
    q_ref = np.array(view3d_utils.region_2d_to_location_3d(region, rv3d, mouse, anchor))
    q = DR.view_plane_point(P.reshape(-1, 3)[V], M, (region.width, region.height), mouse)
    q_world = np.array(web.matrix_world) @ np.append(q, 1.0)
    # mathutils works in float32: agreement to its precision at view distance ~18
    assert np.abs(q_world[:3] - q_ref).max() < 1e-4 * rv3d.view_distance * 5
    # and exactly (double precision): under the mouse, at the anchor's depth
    back, w = DR.project(q, M, (region.width, region.height))
    assert np.abs(back[0] - mouse).max() < 1e-6
    _, w_anchor = DR.project(P.reshape(-1, 3)[V], M, (region.width, region.height))
    assert np.allclose(M[2] @ np.append(q, 1) / w[0], M[2] @ np.append(P.reshape(-1, 3)[V], 1) / w_anchor[0])


# ---------------------------------------------------------------------------
# the modal drag
# ---------------------------------------------------------------------------

def test_press_move_release_drags_and_commits():
    web = build(curve=make_curve(), kind="GGG")
    P0 = web_array(web).copy()
    x, y = screen_xy(web, V)
    op = StandIn()
    moves = [ev("MOUSEMOVE", x=x + 6 * k, y=y + 4 * k) for k in range(1, 6)]
    res = drive(op, [ev("LEFTMOUSE", "PRESS", x, y)] + moves + [ev("LEFTMOUSE", "RELEASE", x + 30, y + 20)])
    assert res[0] == {"RUNNING_MODAL"}  # invoked from the panel: waits for a press
    assert res[1:-1] == [{"RUNNING_MODAL"}] * 6
    assert res[-1] == {"FINISHED"}
    P = web_array(web)
    assert np.abs(P - P0).max() > 1e-3
    # the dragged vertex followed the mouse (on screen)
    assert np.hypot(*(np.array(screen_xy(web, V)) - (x + 30, y + 20))) < 15
    check_consistent(web, 6)  # mesh, stored state and results agree
    assert web.gridshell.status == "drag"
    assert op.reports[-1][0] == "INFO" and "dragged vertex" in op.reports[-1][1]
    assert not sys.modules[f"{MODULE}.operators.runner"].RUNNING
    # the stored state continues: Propagate after a drag (paper Fig. 14)
    assert bpy.ops.gridshell.propagate(rows=1) == {"FINISHED"}
    check_consistent(web, 7)


@pytest.mark.parametrize("stop", [ev("ESC", "PRESS"), ev("RIGHTMOUSE", "PRESS")], ids=["esc", "rmb"])
def test_cancel_restores_the_mesh_bit_for_bit(stop):
    web = build(curve=make_curve(), kind="AGG")
    before, state = co32(web).copy(), stored_P(web).copy()
    attrs = web.data.attributes["gridshell_error"].data
    err = np.array([a.value for a in attrs])
    x, y = screen_xy(web, V)
    op = StandIn()
    press = ev("LEFTMOUSE", "PRESS", x, y)  # the toolbar tool: the click invokes
    res = drive(op, [ev("MOUSEMOVE", x=x + 20, y=y + 15), ev("MOUSEMOVE", x=x + 40, y=y + 30), stop],
                first=press)
    assert res[:3] == [{"RUNNING_MODAL"}] * 3 and res[-1] == {"CANCELLED"}
    assert np.array_equal(co32(web), before)  # bit for bit
    assert np.array_equal(stored_P(web), state)
    assert np.array_equal(np.array([a.value for a in web.data.attributes["gridshell_error"].data]), err)


def test_mesh_moves_during_the_drag_and_ctrl_z_is_blocked():
    web = build(curve=make_curve(), kind="GGG")
    before = co32(web).copy()
    x, y = screen_xy(web, V)
    op = StandIn()
    res = drive(op, [ev("MOUSEMOVE", x=x + 30, y=y), ev("Z", "PRESS", ctrl=True)],
                first=ev("LEFTMOUSE", "PRESS", x, y))
    assert res == [{"RUNNING_MODAL"}] * 3
    assert not np.array_equal(co32(web), before)  # written back live
    with override():
        assert bpy.types.GRIDSHELL_OT_drag_vertex.modal(op, bpy.context, ev("ESC", "PRESS")) == {"CANCELLED"}
    assert np.array_equal(co32(web), before)


def test_shift_click_pins_and_pinned_vertices_hold():
    web = build(curve=make_curve(), kind="GGG")
    pin = 3 * 14 + 9
    px, py = screen_xy(web, pin)
    op = StandIn()
    # the tool: a Shift-click pins and finishes (one undo step)
    assert drive(op, [], first=ev("LEFTMOUSE", "PRESS", px, py, shift=True)) == [{"FINISHED"}]
    assert list(web["gridshell_pins"]) == [pin]
    before = co32(web).reshape(-1, 3)[pin].copy()
    x, y = screen_xy(web, V)
    op = StandIn()
    res = drive(op, [ev("MOUSEMOVE", x=x + 25, y=y + 25), ev("LEFTMOUSE", "RELEASE", x + 25, y + 25)],
                first=ev("LEFTMOUSE", "PRESS", x, y))
    assert res[-1] == {"FINISHED"}
    assert np.array_equal(co32(web).reshape(-1, 3)[pin], before)
    # in a running modal (panel button), Shift-click toggles without finishing;
    # Esc takes the drag's pin changes back with it (it kept them, with no
    # undo step, while saying the web was as it was)
    op = StandIn()
    res = drive(op, [ev("LEFTMOUSE", "PRESS", px, py, shift=True), ev("ESC", "PRESS")])
    assert res == [{"RUNNING_MODAL"}, {"RUNNING_MODAL"}, {"CANCELLED"}]
    assert list(web["gridshell_pins"]) == [pin]
    # a drag committed after the toggle keeps it
    x, y = screen_xy(web, V)
    res = drive(StandIn(), [ev("LEFTMOUSE", "PRESS", px, py, shift=True), ev("LEFTMOUSE", "PRESS", x, y),
                            ev("MOUSEMOVE", x=x + 5, y=y + 5), ev("LEFTMOUSE", "RELEASE", x + 5, y + 5)])
    assert res[-1] == {"FINISHED"}
    assert "gridshell_pins" not in web
    # and so does a click released without a move (FINISHED: its undo step holds the pin)
    x, y = screen_xy(web, V)
    px, py = screen_xy(web, pin)  # the drag above moved the web
    res = drive(StandIn(), [ev("LEFTMOUSE", "PRESS", px, py, shift=True), ev("LEFTMOUSE", "PRESS", x, y),
                            ev("LEFTMOUSE", "RELEASE", x, y)])
    assert res[-1] == {"FINISHED"}
    assert list(web["gridshell_pins"]) == [pin]


def test_several_pins_are_all_kept_and_unpinning_leaves_none_behind():
    """Each Shift-click adds its vertex (an ID property array assigned over an
    existing one kept its old length: only the first pin was stored)."""
    web = build(curve=make_curve(), kind="GGG")
    pins = [3 * 14 + 9, 2 * 14 + 4, 4 * 14 + 11]
    for k, p in enumerate(pins):
        px, py = screen_xy(web, p)
        assert drive(StandIn(), [], first=ev("LEFTMOUSE", "PRESS", px, py, shift=True)) == [{"FINISHED"}]
        assert list(web["gridshell_pins"]) == sorted(pins[:k + 1])
    px, py = screen_xy(web, pins[1])  # unpin the middle one
    assert drive(StandIn(), [], first=ev("LEFTMOUSE", "PRESS", px, py, shift=True)) == [{"FINISHED"}]
    assert list(web["gridshell_pins"]) == sorted([pins[0], pins[2]])
    before = co32(web).reshape(-1, 3)[[pins[0], pins[2]]].copy()
    x, y = screen_xy(web, V)
    res = drive(StandIn(), [ev("MOUSEMOVE", x=x + 25, y=y + 25), ev("LEFTMOUSE", "RELEASE", x + 25, y + 25)],
                first=ev("LEFTMOUSE", "PRESS", x, y))
    assert res[-1] == {"FINISHED"}
    assert np.array_equal(co32(web).reshape(-1, 3)[[pins[0], pins[2]]], before)


def test_a_drag_far_out_of_reach_is_committed_with_a_warning():
    """No NaN and no crash for a mouse thousands of pixels away, but the web
    is no longer near a GGG web: the commit says so (it said INFO)."""
    web = build(curve=make_curve(), kind="GGG")
    x, y = screen_xy(web, V)
    op = StandIn()
    res = drive(op, [ev("MOUSEMOVE", x=x + 3000, y=y + 3000),
                     ev("LEFTMOUSE", "RELEASE", x + 3000, y + 3000)], first=ev("LEFTMOUSE", "PRESS", x, y))
    assert res[-1] == {"FINISHED"}
    assert np.isfinite(co32(web)).all()
    kind, msg = op.reports[-1]
    assert kind == "WARNING" and "out of reach" in msg and "undo" in msg, op.reports
    # an ordinary drag stays INFO
    web = build(curve=make_curve("A2"), kind="GGG")
    x, y = screen_xy(web, V)
    op = StandIn()
    drive(op, [ev("MOUSEMOVE", x=x + 5, y=y + 5), ev("LEFTMOUSE", "RELEASE", x + 5, y + 5)],
          first=ev("LEFTMOUSE", "PRESS", x, y))
    assert op.reports[-1][0] == "INFO", op.reports


def test_a_short_drag_that_breaks_one_node_warns(capfd):
    """A 5 cm scripted pull of one vertex against two pins left a 71° angle
    error at one node with E_c 0.003 (E_c sums over the web, below the
    1e-2 it was judged by): reported as INFO."""
    web = build(curve=make_curve(), kind="GGG")
    assert bpy.ops.gridshell.propagate(rows=1) == {"FINISHED"}
    sys.modules[f"{MODULE}.operators.drag_vertex"].store_pins(web, [2 * 14 + 3, 4 * 14 + 10])
    P = web_array(web)
    capfd.readouterr()
    bpy.ops.gridshell.drag_vertex(vertex=3 * 14 + 7, target=tuple(P[3, 7] + (0.0, 0.0, 0.05)))
    out = capfd.readouterr()
    text = out.out + out.err
    assert max(web.gridshell.angle_max) > 30 and web.gridshell.E_c < 1e-2
    assert "Warning: dragged vertex" in text and "out of reach" in text, text


def test_a_click_away_from_the_web_passes_through():
    web = build(curve=make_curve(), kind="GGG")
    before = co32(web).copy()
    op = StandIn(radius=5.0)
    res = drive(op, [], first=ev("LEFTMOUSE", "PRESS", 2.0, 2.0))
    assert res == [{"CANCELLED", "PASS_THROUGH"}]
    assert np.array_equal(co32(web), before)


def test_non_web_object_is_refused():
    me = bpy.data.meshes.new("Plane")
    me.from_pydata([(0, 0, 0), (1, 0, 0), (1, 1, 0)], [], [(0, 1, 2)])
    obj = bpy.data.objects.new("Plane", me)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    before = co32(obj).copy()
    op = StandIn()
    assert drive(op, []) == [{"CANCELLED"}]  # the operator run without a click
    assert op.reports == [("ERROR", "Drag Web Vertex: 'Plane' is not a Gridshell web; "
                                    "select a web built by Build Web")]
    # the toolbar tool's click on a non-web passes through, so it selects (it
    # was swallowed with an error, and the web could not be clicked back)
    op = StandIn()
    assert drive(op, [], first=ev("LEFTMOUSE", "PRESS", 10, 10)) == [{"PASS_THROUGH"}]
    assert op.reports == []
    assert np.array_equal(co32(obj), before)
    with pytest.raises(RuntimeError, match="not a Gridshell web"):
        bpy.ops.gridshell.drag_vertex(vertex=0, target=(0, 0, 1))


def test_web_with_deleted_vertices_is_refused_untouched():
    import bmesh

    web = build(curve=make_curve(), kind="GGG")
    bm = bmesh.new()
    bm.from_mesh(web.data)
    bm.verts.ensure_lookup_table()
    bmesh.ops.delete(bm, geom=[bm.verts[5], bm.verts[6]], context="VERTS")
    bm.to_mesh(web.data)
    bm.free()
    press_is_refused(web, "topology was edited", "82 vertices")


def press_is_refused(web, *words):
    """A press on the web is cancelled with an ERROR naming ``words`` and
    leaves the mesh as it was."""
    before = co32(web).copy()
    x, y = screen_xy(web, V)
    op = StandIn()
    assert drive(op, [], first=ev("LEFTMOUSE", "PRESS", x, y)) == [{"CANCELLED"}]
    kind, msg = op.reports[-1]
    assert kind == "ERROR" and all(w in msg for w in words), msg
    assert np.array_equal(co32(web), before)


def test_web_with_reordered_vertices_is_refused_untouched():
    """Sort Elements > Randomize keeps the vertex count: the scrambled
    coordinates were taken as the user's edit and solved into a broken web."""
    import bmesh

    web = build(curve=make_curve(), kind="GGG")
    bm = bmesh.new()
    bm.from_mesh(web.data)
    order = np.random.default_rng(3).permutation(len(bm.verts))
    bm.verts.ensure_lookup_table()
    rank = {v: int(order[i]) for i, v in enumerate(bm.verts)}
    bm.verts.sort(key=lambda v: rank[v])
    bm.to_mesh(web.data)
    bm.free()
    press_is_refused(web, "no longer form its 6 × 14 grid")
    with pytest.raises(RuntimeError, match="no longer form"):
        bpy.ops.gridshell.propagate(rows=1)
    assert bpy.ops.gridshell.reset() == {"FINISHED"}  # Reset rebuilds the grid


def test_propagate_keeps_a_committed_drag_and_reset_forgets_it():
    web = build(curve=make_curve(), kind="GGG")
    n0 = len(web["gridshell_state"]["appro_ids"])
    start = web_array(web).reshape(-1, 3)[V].copy()
    target = tuple(start + (0.0, 0.0, 0.15))
    assert bpy.ops.gridshell.drag_vertex(vertex=V, target=target, iterations=10) == {"FINISHED"}
    edited = web_array(web).reshape(-1, 3)[V].copy()
    assert V in list(web["gridshell_state"]["appro_ids"])
    assert bpy.ops.gridshell.propagate(rows=1) == {"FINISHED"}
    moved = np.linalg.norm(web_array(web).reshape(-1, 3)[V] - edited)
    assert moved < 0.05 * np.linalg.norm(edited - start), moved
    check_consistent(web, 7)
    assert bpy.ops.gridshell.reset() == {"FINISHED"}
    assert len(web["gridshell_state"]["appro_ids"]) == n0 and V not in list(web["gridshell_state"]["appro_ids"])
    assert np.allclose(web_array(web).reshape(-1, 3)[V], start, atol=1e-6)


def test_a_mesh_edited_during_a_drag_is_not_called_restored():
    """A script (or timer) adds a vertex while the drag runs: the next move
    fails; the press-time coordinates no longer fit, so the message must not
    say 'the web is as it was'."""
    import bmesh

    web = build(curve=make_curve(), kind="GGG")
    x, y = screen_xy(web, V)
    op = StandIn()
    res = drive(op, [ev("MOUSEMOVE", x=x + 5, y=y + 5)], first=ev("LEFTMOUSE", "PRESS", x, y))
    assert res[-1] == {"RUNNING_MODAL"}
    bm = bmesh.new()
    bm.from_mesh(web.data)
    bm.verts.new((0.0, 0.0, 9.0))
    bm.to_mesh(web.data)
    bm.free()
    with override():
        r = bpy.types.GRIDSHELL_OT_drag_vertex.modal(op, bpy.context, ev("MOUSEMOVE", x=x + 9, y=y + 9))
    assert r == {"CANCELLED"}
    kind, msg = op.reports[-1]
    assert kind == "ERROR" and "was edited during the drag" in msg and "as it was" not in msg, msg


def test_reset_of_a_file_from_before_the_reset_approximation_set():
    """A .blend saved before the reset point kept its approximation set:
    Reset falls back to the current set, without the ids of rows it removes
    (a held drag on such a row made every later solve fail)."""
    web = build(curve=make_curve(), kind="GGG")
    st = web["gridshell_state"]
    for key in ("reset_has_appro", "reset_appro_ids", "reset_appro_pos"):
        if key in st:
            del st[key]
    assert bpy.ops.gridshell.propagate(rows=2) == {"FINISHED"}
    last = 7 * 14 + 6
    target = tuple(web_array(web).reshape(-1, 3)[last] + (0.0, 0.0, 0.05))
    assert bpy.ops.gridshell.drag_vertex(vertex=last, target=target) == {"FINISHED"}
    assert last in list(web["gridshell_state"]["appro_ids"])
    assert bpy.ops.gridshell.reset() == {"FINISHED"}
    assert web.gridshell.rows == 6
    assert max(web["gridshell_state"]["appro_ids"]) < 6 * 14
    assert bpy.ops.gridshell.propagate(rows=1) == {"FINISHED"}
    check_consistent(web, 7)


def test_scripted_drag_runs_one_drag_step():
    web = build(curve=make_curve(), kind="GGG")
    target = tuple(web_array(web).reshape(-1, 3)[V] + (0.0, 0.0, 0.15))
    assert bpy.ops.gridshell.drag_vertex(vertex=V, target=target) == {"FINISHED"}
    assert np.linalg.norm(web_array(web).reshape(-1, 3)[V] - target) < 0.1
    check_consistent(web, 6)
    with pytest.raises(RuntimeError, match="interactive"):
        bpy.ops.gridshell.drag_vertex()


def test_the_redo_panel_offers_nothing_for_a_mouse_drag():
    """Adjust Last Operation re-runs the operator with its properties: for a
    drag made with the mouse (vertex -1) that only failed ("invoke it in a 3D
    View") and Blender redid the old drag, so the panel offers no settings
    there; a scripted drag keeps its adjustable properties."""
    draw = bpy.types.GRIDSHELL_OT_drag_vertex.draw
    layout = RecordingLayout()
    draw(SimpleNamespace(layout=layout, vertex=-1), bpy.context)
    assert layout.props() == [] and any("cannot be adjusted" in c[1] for c in layout.calls)
    layout = RecordingLayout()
    op = bpy.ops.gridshell.drag_vertex.get_rna_type()  # only for the property names
    assert {"vertex", "target", "iterations", "approximate"} <= {p.identifier for p in op.properties}
    fake = SimpleNamespace(layout=layout, vertex=V, bl_rna=op)
    draw(fake, bpy.context)
    assert layout.props() == ["vertex", "target", "iterations", "approximate"]


# ---------------------------------------------------------------------------
# isometric dragging and Polish
# ---------------------------------------------------------------------------

def test_isometric_drag_then_polish():
    S = sys.modules[f"{MODULE}.solver"]
    ISO = sys.modules[f"{MODULE}.solver.iso"]
    web = build(curve=make_curve(), kind="GGG")
    bpy.context.scene.gridshell.isometric = True
    P0 = web_array(web).copy()
    x, y = screen_xy(web, V)
    op = StandIn()
    moves = [ev("MOUSEMOVE", x=x + 2 * k, y=y + k) for k in range(1, 5)]
    res = drive(op, moves + [ev("LEFTMOUSE", "RELEASE", x + 8, y + 4)], first=ev("LEFTMOUSE", "PRESS", x, y))
    assert res[-1] == {"FINISHED"}
    assert op._tool.isometric and "isometry kept within" in op.reports[-1][1]
    P1 = web_array(web).copy()
    assert np.abs(P1 - P0).max() > 1e-4
    assert type(op._tool.drag.solver).__name__ == "IsoDragSolver"  # E_iso, not E_c
    assert np.isfinite(max(ISO.iso_deviation(P1, P0).values()))
    assert web.gridshell.status == "isometric drag"
    assert bpy.ops.gridshell.polish(iterations=30) == {"FINISHED"}
    ev_ = S.evaluate(web_array(web), "GGG")
    assert ev_.E_c <= 1e-5
    assert web.gridshell.status.startswith("polished: moved at most")
    check_consistent(web, 6)


def test_polish_that_stops_above_the_tolerance_says_so():
    """It reported 'polished' at E_c 1.3e-5 with the tolerance at 1e-5."""
    web = build(curve=make_curve(), kind="GGG")
    assert bpy.ops.gridshell.polish(iterations=1, tolerance=1e-30) == {"FINISHED"}
    assert web.gridshell.status.startswith("polish stopped above the tolerance: moved at most")
    assert bpy.ops.gridshell.polish(iterations=30) == {"FINISHED"}
    assert web.gridshell.status.startswith("polished: moved at most")


def test_polish_refuses_non_ggg_webs():
    web = build(curve=make_curve(), kind="AGG")
    before = co32(web).copy()
    with pytest.raises(RuntimeError, match="GGG"):
        bpy.ops.gridshell.polish(iterations=5)
    assert np.array_equal(co32(web), before)


# ---------------------------------------------------------------------------
# Re-solve Keeping Edits
# ---------------------------------------------------------------------------

def test_resolve_edits_keeps_moved_vertices():
    web = build(curve=make_curve(), kind="GGG")
    P0 = web_array(web).copy()
    target = P0.reshape(-1, 3)[V] + (0.0, 0.0, 0.12)
    web.data.vertices[V].co = target  # as G in Edit Mode leaves it
    assert bpy.ops.gridshell.resolve_edits(iterations=15) == {"FINISHED"}
    P = web_array(web)
    assert np.linalg.norm(P.reshape(-1, 3)[V] - target) < 0.03
    assert np.abs(np.delete(P.reshape(-1, 3) - P0.reshape(-1, 3), V, axis=0)).max() > 1e-4  # the web followed
    assert web.gridshell.status == "edits kept"
    check_consistent(web, 6)
    # nothing moved since: a warning, nothing changed
    assert bpy.ops.gridshell.resolve_edits() == {"CANCELLED"}


def test_resolve_edits_in_edit_mode():
    import bmesh

    web = build(curve=make_curve(), kind="GGG")
    target = web_array(web).reshape(-1, 3)[V] + (0.0, 0.1, 0.0)
    bpy.ops.object.mode_set(mode="EDIT")
    bm = bmesh.from_edit_mesh(web.data)
    bm.verts.ensure_lookup_table()
    bm.verts[V].co = target
    bmesh.update_edit_mesh(web.data)
    assert bpy.ops.gridshell.resolve_edits() == {"FINISHED"}
    assert bpy.context.mode == "EDIT_MESH"
    bpy.ops.object.mode_set(mode="OBJECT")
    assert np.linalg.norm(web_array(web).reshape(-1, 3)[V] - target) < 0.03
    check_consistent(web, 6)


def test_resolve_edits_refuses_edited_topology():
    web = build(curve=make_curve(), kind="GGG")
    web.data.vertices.add(1)
    before = co32(web).copy()
    with pytest.raises(RuntimeError, match="topology was edited"):
        bpy.ops.gridshell.resolve_edits()
    assert np.array_equal(co32(web), before)


# ---------------------------------------------------------------------------
# guide steering: Live Guide and the sliders
# ---------------------------------------------------------------------------

@pytest.fixture
def guided():
    web = build(curve=make_curve(), guide=make_curve("G", pts=GUIDE), kind="AGG")
    assert web.gridshell.rows == 6 and "growth stopped" not in web.gridshell.warning
    return web, bpy.data.objects["G"]


@pytest.fixture
def no_handler(monkeypatch):
    """The plain function alone: the registered handler is taken out."""
    LG = mod("live_guide")
    hs = bpy.app.handlers.depsgraph_update_post
    if LG.on_depsgraph_update in hs:
        hs.remove(LG.on_depsgraph_update)
    yield LG
    if LG.on_depsgraph_update not in hs:
        hs.append(LG.on_depsgraph_update)


def live(LG, state, now):
    ctx = bpy.context
    return LG.live_update(ctx.scene, ctx.view_layer, ctx.evaluated_depsgraph_get(), now=now, state=state)


def test_live_guide_resolves_after_a_guide_edit_throttled(guided, no_handler):
    LG = no_handler
    web, g = guided
    state = LG.LiveState()
    assert live(LG, state, 100.0) == ("off", "")
    bpy.context.scene.gridshell.live_guide = True
    assert live(LG, state, 100.0)[0] == "unchanged"  # the web already follows this guide
    P0 = co32(web).copy()
    g.data.splines[0].points[3].co = (0.86, -0.76, 0.4, 1.0)
    status, msg = live(LG, state, 100.0)
    assert status == "solved" and "re-solved" in msg
    assert not np.array_equal(co32(web), P0)
    st = web["gridshell_state"]
    assert np.allclose(np.array(st["guide_points"].to_list()).reshape(-1, 3)[3], (0.86, -0.76, 0.4), atol=1e-6)
    check_consistent(web, web.gridshell.rows)
    t = 100.0
    for _ in range(LG.MAX_ROUNDS):  # follow-up rounds (timers) until the web settles
        if not state.more:
            break
        # the interval counts from the end of the last re-solve (from its start,
        # a re-solve longer than the interval let the next follow right away)
        assert state.last_time > t
        assert live(LG, state, state.last_time + 0.9 * LG.MIN_INTERVAL)[0] == "throttled"
        t = state.last_time + LG.MIN_INTERVAL
        assert live(LG, state, t)[0] == "solved"
    assert not state.more
    assert live(LG, state, state.last_time + 0.01)[0] == "unchanged"
    g.data.splines[0].points[3].co = (0.88, -0.75, 0.44, 1.0)
    t = state.last_time
    assert live(LG, state, t + 0.1)[0] == "throttled"  # within MIN_INTERVAL of the last solve
    assert live(LG, state, t + 0.1 + LG.MIN_INTERVAL)[0] == "solved"


def test_live_guide_follows_the_guide_while_it_is_the_active_object(guided, no_handler):
    """Editing the guide makes it the active object (its Edit Mode needs
    that): Live Guide answered 'no_web' until the web was active again."""
    LG = no_handler
    web, g = guided
    state = LG.LiveState()
    bpy.context.scene.gridshell.live_guide = True
    assert live(LG, state, 100.0)[0] == "unchanged"
    bpy.context.view_layer.objects.active = g
    P0 = co32(web).copy()
    g.data.splines[0].points[3].co = (0.86, -0.76, 0.4, 1.0)
    status, msg = live(LG, state, 101.0)
    assert status == "solved" and f"'{web.name}'" in msg
    assert not np.array_equal(co32(web), P0)
    check_consistent(web, web.gridshell.rows)
    other = make_curve("Unrelated")
    bpy.context.view_layer.objects.active = other
    assert live(LG, state, 102.0)[0] == "no_web"


def test_live_guide_with_a_deleted_guide_reports_and_leaves_the_mesh(guided, no_handler):
    LG = no_handler
    web, g = guided
    state = LG.LiveState()
    bpy.context.scene.gridshell.live_guide = True
    assert live(LG, state, 10.0)[0] == "unchanged"
    before, P = co32(web).copy(), stored_P(web).copy()
    bpy.data.objects.remove(g)
    status, msg = live(LG, state, 20.0)
    assert status == "error"
    assert "guide curve 'G'" in msg and "deleted" in msg and "unchanged" in msg
    assert np.array_equal(co32(web), before) and np.array_equal(stored_P(web), P)
    assert "Live Guide:" in web.gridshell.warning
    assert live(LG, state, 30.0)[0] == "unchanged"  # reported once
    # Re-solve keeps the stored guide and says so
    assert bpy.ops.gridshell.resolve() == {"FINISHED"}


def test_live_guide_handler_follows_depsgraph_updates(guided):
    LG = mod("live_guide")
    LG.STATE.reset()
    web, g = guided
    bpy.context.scene.gridshell.live_guide = True
    bpy.context.view_layer.update()
    before = co32(web).copy()
    g.data.splines[0].points[3].co = (0.86, -0.76, 0.4, 1.0)
    g.data.update_tag()
    bpy.context.view_layer.update()  # runs depsgraph_update_post
    assert not np.array_equal(co32(web), before)
    assert web.gridshell.status.startswith("live guide")
    bpy.context.scene.gridshell.live_guide = False
    LG.STATE.reset()


def test_guide_angle_and_rotation_steer_resolve(guided):
    web, g = guided
    st = web["gridshell_state"]
    G0 = np.array(st["guide_points"].to_list()).reshape(-1, 3)
    P0 = web_array(web).copy()
    gs = bpy.context.scene.gridshell
    gs.guide_angle, gs.guide_rotation = 15.0, 10.0
    assert bpy.ops.gridshell.resolve() == {"FINISHED"}
    G1 = np.array(web["gridshell_state"]["guide_points"].to_list()).reshape(-1, 3)
    assert G1.shape == G0.shape and np.abs(G1 - G0).max() > 1e-3
    assert np.allclose(G1[0], P0[0, int(web["gridshell_state"]["guide_column"])], atol=1e-6)
    assert np.abs(web_array(web) - P0).max() > 1e-4
    check_consistent(web, web.gridshell.rows)


def test_design_panel_shows_the_interactive_tools(guided):
    web, _ = guided
    layout = RecordingLayout()
    bpy.types.GRIDSHELL_PT_design.draw(SimpleNamespace(layout=layout), bpy.context)
    assert {"wm.tool_set_by_id", "gridshell.polish", "gridshell.resolve_edits",
            "gridshell.resolve"} <= set(layout.ops())
    assert {"isometric", "live_guide", "guide_angle", "guide_rotation"} <= set(layout.props())
    cls = bpy.types.GRIDSHELL_PT_design
    assert (cls.bl_space_type, cls.bl_region_type, cls.bl_parent_id) == ("VIEW_3D", "UI", "GRIDSHELL_PT_web")


def test_the_sidebar_button_activates_the_drag_tool():
    """The Design panel's button ran the modal drag from the sidebar region,
    which refused ("works in the 3D View: run it with the mouse over a 3D
    View"). The button activates the toolbar tool; the operator run from the
    sidebar (F3) does the same."""
    web = build(curve=make_curve(), kind="GGG")
    win, area, region, _ = view3d()
    ui = next(r for r in area.regions if r.type == "UI")
    with bpy.context.temp_override(window=win, area=area, region=region):
        assert bpy.ops.wm.tool_set_by_id(name="builtin.select_box") == {"FINISHED"}
    op = StandIn()
    with bpy.context.temp_override(window=win, area=area, region=ui):
        assert mod("drag_vertex").begin(op, bpy.context, None) == {"CANCELLED"}
        tool = bpy.context.workspace.tools.from_space_view3d_mode("OBJECT")
        assert tool.idname == "gridshell.drag_vertex_tool"
    assert op.reports[-1][0] == "INFO" and "tool active" in op.reports[-1][1]
    assert not sys.modules[f"{MODULE}.operators.runner"].RUNNING
    layout = RecordingLayout()
    bpy.types.GRIDSHELL_PT_design.draw(SimpleNamespace(layout=layout), bpy.context)
    i = layout.ops().index("wm.tool_set_by_id")
    assert [c for c in layout.calls if c[0] == "operator"][i][2] == "Drag Web Vertex"
    with bpy.context.temp_override(window=win, area=area, region=region):
        bpy.ops.wm.tool_set_by_id(name="builtin.select_box")


def test_drag_tool_is_in_the_toolbar():
    win, area, region, _ = view3d()
    with bpy.context.temp_override(window=win, area=area, region=region):
        assert bpy.ops.wm.tool_set_by_id(name="gridshell.drag_vertex_tool") == {"FINISHED"}
        tool = bpy.context.workspace.tools.from_space_view3d_mode("OBJECT")
        assert tool.idname == "gridshell.drag_vertex_tool"
        props = tool.operator_properties("gridshell.drag_vertex")
        assert props.iterations == 3 and props.approximate
        assert bpy.ops.wm.tool_set_by_id(name="builtin.select_box") == {"FINISHED"}


def test_disabling_the_addon_mid_drag_restores_the_web():
    """Disabling the add-on (or Reload Scripts) frees a modal operator without
    its cancel(): the drag's web stayed marked as busy until Blender
    restarted, so every operator refused it, and kept the drag's last
    coordinates. The drag now ends as Esc ends it."""
    import addon_utils

    web = build(curve=make_curve(), kind="GGG")
    before = co32(web)
    x, y = screen_xy(web, V)
    op = StandIn()
    res = drive(op, [ev("LEFTMOUSE", "PRESS", x, y)] + [ev("MOUSEMOVE", x=x + 8 * k, y=y) for k in (1, 2)])
    assert res[-1] == {"RUNNING_MODAL"} and np.abs(co32(web) - before).max() > 1e-4
    addon_utils.disable(MODULE)
    addon_utils.enable(MODULE, default_set=True)
    runner = sys.modules[f"{MODULE}.operators.runner"]
    assert not runner.RUNNING and not runner.LIVE
    assert np.array_equal(co32(web), before)
    assert bpy.ops.gridshell.propagate(rows=1) == {"FINISHED"}
    check_consistent(web, 7)


def test_clicking_another_web_does_not_realign_its_guide(no_handler):
    """Guide Angle and Rotation are the scene's, shared by its webs. With Live
    Guide on, merely making a second web active re-solved it with the angle
    set for the first (its stored guide moved by 0.3). A click no longer
    re-solves; Re-solve does re-align, and says so."""
    LG = no_handler
    gs = bpy.context.scene.gridshell
    a = build(curve=make_curve("A"), guide=make_curve("GA", pts=GUIDE), kind="AGG")
    b = build(curve=make_curve("B"), guide=make_curve("GB", pts=GUIDE), kind="AGG")
    vl = bpy.context.view_layer
    state = LG.LiveState()
    gs.live_guide = True
    vl.objects.active = a
    assert live(LG, state, 100.0)[0] == "unchanged"
    gs.guide_angle = 10.0
    assert live(LG, state, 200.0)[0] == "solved"
    assert a.gridshell.guide_angle_used == pytest.approx(10.0)
    B0 = co32(b).copy()
    guide_b = np.array(b["gridshell_state"]["guide_points"].to_list())
    vl.objects.active = b
    assert live(LG, state, 300.0)[0] == "unchanged"
    assert np.array_equal(co32(b), B0)
    assert np.array_equal(np.array(b["gridshell_state"]["guide_points"].to_list()), guide_b)
    # a slider change on the active web is followed
    gs.guide_angle = 12.0
    assert live(LG, state, 400.0)[0] == "solved"
    assert b.gridshell.guide_angle_used == pytest.approx(12.0)
    assert not np.array_equal(co32(b), B0)
    gs.live_guide = False
    # Re-solve re-aligns A with the sliders (12, where A follows 10) and notes it
    vl.objects.active = a
    note, realigned = LG.refresh_for_resolve(bpy.context, a, mod("webstate").load_session(a))
    assert realigned
    assert "Guide Angle 12°" in note and "before: 10°" in note
    assert bpy.ops.gridshell.resolve() == {"FINISHED"}
    assert a.gridshell.guide_angle_used == pytest.approx(12.0)
    assert LG.refresh_for_resolve(bpy.context, a, mod("webstate").load_session(a)) == ("", True)
    # with its guide deleted, Re-solve keeps the stored guide: not re-aligned, nor recorded so
    bpy.data.objects.remove(bpy.data.objects["GA"])
    gs.guide_angle = 20.0
    assert bpy.ops.gridshell.resolve() == {"FINISHED"}
    assert a.gridshell.guide_angle_used == pytest.approx(12.0)


def test_live_guide_switched_off_while_settling_forgets_the_follow_ups(guided, no_handler):
    """Switched off while the web was still settling, the web's status said
    "settling" for good, and switched on again Live Guide re-solved a web
    nobody had edited."""
    LG = no_handler
    web, g = guided
    state = LG.LiveState()
    gs = bpy.context.scene.gridshell
    gs.live_guide = True
    assert live(LG, state, 100.0)[0] == "unchanged"
    g.data.splines[0].points[3].co = (0.86, -0.76, 0.4, 1.0)
    assert live(LG, state, 100.0)[0] == "solved"
    assert state.more and web.gridshell.status == "live guide (settling)"
    gs.live_guide = False
    assert live(LG, state, 200.0) == ("off", "")
    assert not state.more and web.gridshell.status == "live guide"
    P = co32(web).copy()
    gs.live_guide = True
    assert live(LG, state, 300.0)[0] == "unchanged"
    assert np.array_equal(co32(web), P)
    gs.live_guide = False


def test_live_guide_follows_a_shared_guide_on_every_web(no_handler, monkeypatch):
    """Two webs steered by one guide curve: an edit of it re-solved only the
    first; the second waited until it was clicked."""
    LG = no_handler
    # every round runs its ITERATIONS: with the time budget, how far a round
    # got depended on the machine's speed, and the two webs differed by
    # 2.4e-4 when another process was busy
    monkeypatch.setattr(LG, "BUDGET", 1e9)
    g = make_curve("G", pts=GUIDE)
    a = build(curve=make_curve(), guide=g, kind="AGG")
    b = build(curve=make_curve("Arc2"), guide=g, kind="AGG")
    gs = bpy.context.scene.gridshell
    state = LG.LiveState()
    gs.live_guide = True
    vl = bpy.context.view_layer
    vl.objects.active = g
    A0, B0 = co32(a).copy(), co32(b).copy()
    assert np.array_equal(A0, B0)
    g.data.splines[0].points[3].co = (0.86, -0.76, 0.4, 1.0)
    t, solved = 100.0, []
    for _ in range(4 * LG.MAX_ROUNDS):
        status, msg = live(LG, state, t)
        if status == "solved":
            solved.append(msg.split("'")[1])
        elif status == "unchanged":
            break
        t = max(t, state.last_time) + LG.MIN_INTERVAL
    assert {a.name, b.name} <= set(solved)
    assert not np.array_equal(co32(a), A0) and not np.array_equal(co32(b), B0)
    assert np.abs(co32(a) - co32(b)).max() < 1e-5  # the same web for the same guide
    assert LG._others_waiting(bpy.context.scene, vl, state) is False
    gs.live_guide = False


def test_a_drag_that_folds_the_web_is_warned_about():
    """On an AAG web a 36-pixel drag folds a quad at the far end of the first
    strip while E_c stays small: it was reported as a plain success."""
    MC = sys.modules[f"{MODULE}.solver.meshcheck"]
    web = build(curve=make_curve(), kind="AAG")
    assert len(MC.flipped_faces(stored_P(web))) == 0
    x, y = screen_xy(web, V)
    op = StandIn()
    moves = [ev("MOUSEMOVE", x=x + 6 * k, y=y + 4 * k) for k in range(1, 6)]
    res = drive(op, moves + [ev("LEFTMOUSE", "RELEASE", x + 30, y + 20)], first=ev("LEFTMOUSE", "PRESS", x, y))
    assert res[-1] == {"FINISHED"}
    flipped = MC.flipped_faces(stored_P(web))
    assert len(flipped) > 0  # the case: this drag does fold the web
    kind, msg = op.reports[-1]
    assert kind == "WARNING" and "folded the web" in msg and f"quad {int(min(flipped))}" in msg, op.reports


def test_in_between_mouse_moves_do_not_each_solve():
    """The positions Blender queues between two MOUSEMOVE events (a tablet's,
    or those that arrive while a solve runs) each ran a full solve, putting
    the web ever further behind the mouse; the next MOUSEMOVE has the latest."""
    web = build(curve=make_curve(), kind="GGG")
    x, y = screen_xy(web, V)
    op = StandIn()
    res = drive(op, [ev("INBETWEEN_MOUSEMOVE", x=x + 3, y=y + 2), ev("INBETWEEN_MOUSEMOVE", x=x + 6, y=y + 4)],
                first=ev("LEFTMOUSE", "PRESS", x, y))
    assert res == [{"RUNNING_MODAL"}] * 3
    assert op._tool.drag is None or op._tool.drag.moves == 0
    P0 = co32(web).copy()
    cls = bpy.types.GRIDSHELL_OT_drag_vertex
    with override():
        assert cls.modal(op, bpy.context, ev("MOUSEMOVE", x=x + 9, y=y + 6)) == {"RUNNING_MODAL"}
        assert op._tool.drag.moves == 1 and not np.array_equal(co32(web), P0)
        assert cls.modal(op, bpy.context, ev("ESC", "PRESS")) == {"CANCELLED"}


def test_polish_that_leaves_a_large_angle_error_says_so():
    """An isometric drag of a boundary corner, then Polish: E_c reached 6e-6
    (below the tolerance) and it said "polished", with 39 degrees of angle
    error left at one node."""
    web = build(curve=make_curve(), kind="GGG")
    corner = 5 * 14 + 13
    gs = bpy.context.scene.gridshell
    gs.isometric = True
    try:
        x, y = screen_xy(web, corner)
        moves = [ev("MOUSEMOVE", x=x + 5 * k, y=y + 10 * k / 3) for k in range(1, 7)]
        res = drive(StandIn(), moves + [ev("LEFTMOUSE", "RELEASE", x + 30, y + 20)],
                    first=ev("LEFTMOUSE", "PRESS", x, y))
        assert res[-1] == {"FINISHED"}
    finally:
        gs.isometric = False
    job = mod("polish").make_polish_job(bpy.context, 30, 1e-5)
    while not job.advance(budget=1e9):
        pass
    job.show()
    job.finish_cb(bpy.context, job)
    assert web.gridshell.E_c <= 1e-5  # below the tolerance: "polished" by E_c alone
    assert max(web.gridshell.angle_max) > mod("polish").POLISH_ANGLE_LIMIT  # the case
    assert job.finish_level == "WARNING" and "angle error" in job.finish_message
    # an ordinary polish stays INFO
    web2 = build(curve=make_curve("Arc2"), kind="GGG")
    job = mod("polish").make_polish_job(bpy.context, 30, 1e-5)
    while not job.advance(budget=1e9):
        pass
    job.show()
    job.finish_cb(bpy.context, job)
    assert job.finish_level == "INFO" and "angle error" not in job.finish_message


def test_switching_live_guide_off_forgets_the_follow_ups_at_once():
    """The switch sends no depsgraph update, so the handler never saw it: a
    web stayed "settling" and its follow-up rounds waited for the next on."""
    LG = mod("live_guide")
    web = build(curve=make_curve(), kind="GGG")
    gs = bpy.context.scene.gridshell
    gs.live_guide = True
    web.gridshell.status = "live guide (settling)"
    LG.STATE.more[web.name] = 3
    gs.live_guide = False  # the property's update callback
    assert not LG.STATE.more and web.gridshell.status == "live guide"


# ---------------------------------------------------------------------------
# mutation-pass tests: pins in Re-solve Keeping Edits, Live Guide's busy
# state and slider order, the DragTool's A key and pick radius
# ---------------------------------------------------------------------------

def test_resolve_edits_holds_the_stored_pins():
    """Re-solve Keeping Edits ignored the pins stored on the web
    (``gridshell_pins``): a pinned vertex next to the edit moved with it."""
    web = build(curve=make_curve(), kind="GGG")
    pin = 4 * 14 + 9
    mod("drag_vertex").store_pins(web, [pin])
    before = co32(web).reshape(-1, 3).copy()
    web.data.vertices[V].co = web_array(web).reshape(-1, 3)[V] + (0.0, 0.0, 0.12)
    assert bpy.ops.gridshell.resolve_edits(iterations=10) == {"FINISHED"}
    after = co32(web).reshape(-1, 3)
    assert np.array_equal(after[pin], before[pin])
    assert np.abs(after[V + 14] - before[V + 14]).max() > 1e-3  # the web did follow the edit
    check_consistent(web, 6)


def test_live_guide_waits_while_the_web_is_in_edit_mode(guided, no_handler):
    """With the web in Edit Mode, Live Guide re-solved it under the user's
    edit (Edit Mode's mesh overwrites it on leaving): it must answer 'busy'
    and leave the web, then follow once back in Object Mode."""
    LG = no_handler
    web, g = guided
    state = LG.LiveState()
    bpy.context.scene.gridshell.live_guide = True
    assert live(LG, state, 100.0)[0] == "unchanged"
    st = web["gridshell_state"]
    P, G = stored_P(web).copy(), np.array(st["guide_points"].to_list())
    bpy.context.view_layer.objects.active = web
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        g.data.splines[0].points[3].co = (0.86, -0.76, 0.4, 1.0)
        assert live(LG, state, 200.0) == ("busy", "")
        st = web["gridshell_state"]
        assert np.array_equal(stored_P(web), P)
        assert np.array_equal(np.array(st["guide_points"].to_list()), G)
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")
    assert live(LG, state, 300.0)[0] == "solved"


def test_live_guide_aligns_with_angle_and_rotation_as_resolve_does(no_handler):
    """Live Guide passed Guide Angle as the rotation and Guide Rotation as the
    angle: with Angle 10° and Rotation 0° its guide differed from the one
    Re-solve aligns with the same sliders."""
    LG = no_handler
    gs = bpy.context.scene.gridshell
    a = build(curve=make_curve("A"), guide=make_curve("GA", pts=GUIDE), kind="AGG")
    b = build(curve=make_curve("B"), guide=make_curve("GB", pts=GUIDE), kind="AGG")
    assert np.array_equal(stored_P(a), stored_P(b))
    G_built = np.array(b["gridshell_state"]["guide_points"].to_list())
    vl = bpy.context.view_layer
    state = LG.LiveState()
    gs.live_guide = True
    vl.objects.active = a
    assert live(LG, state, 100.0)[0] == "unchanged"
    gs.guide_angle, gs.guide_rotation = 10.0, 0.0
    assert live(LG, state, 200.0)[0] == "solved"
    gs.live_guide = False
    vl.objects.active = b
    assert bpy.ops.gridshell.resolve() == {"FINISHED"}
    ga = np.array(a["gridshell_state"]["guide_points"].to_list())
    gb = np.array(b["gridshell_state"]["guide_points"].to_list())
    L = float(a["gridshell_state"]["L"])
    assert ga.shape == gb.shape and np.abs(ga - gb).max() <= 1e-9 * L
    assert np.abs(gb - G_built).max() > 1e-3  # the sliders did realign it


def _tool(web, **kw):
    DL = mod("drag_logic")
    _, _, region, rv3d = view3d()
    session = mod("webstate").load_session(web)
    M = mod("drag_vertex").local_matrix(rv3d, web)
    return DL, DL.DragTool(session, M, (region.width, region.height), **kw)


def test_the_a_key_mid_drag_switches_the_solvers_approximation():
    """The A key during a drag switched the tool's flag and the header text,
    but not the running solver: the first strip stayed held to its targets."""
    DR = sys.modules[f"{MODULE}.solver.drag"]
    web = build(curve=make_curve(), kind="GGG")
    DL, tool = _tool(web, approximate=True, iterations=3)
    x, y = screen_xy(web, 14 + 6)  # row 1: the first strip's approximation pulls on it
    assert tool.handle("LEFTMOUSE", "PRESS", mouse=(x, y)) == DL.STARTED
    v = tool.vertex
    assert tool.handle("A", "PRESS") == DL.APPROX
    assert tool.approximate is False and tool.drag.approximate is False
    mouse = (x + 25.0, y + 15.0)
    target = tool.target(mouse)
    assert tool.handle("MOUSEMOVE", mouse=mouse) == DL.MOVED
    ref_session = mod("webstate").load_session(web)  # the web itself is untouched by the tool
    ref = DR.Drag(ref_session, v, [], approximate=False, iterations=3)
    ref.move(target)
    L = float(ref_session.L)
    assert np.abs(tool.session.P - ref_session.P).max() <= 1e-9 * max(L, 1.0)
    on = DR.Drag(mod("webstate").load_session(web), v, [], approximate=True, iterations=3)
    assert np.abs(on.move(target) - ref_session.P).max() > 1e-6  # the switch matters here


def test_pick_radius_zero_means_any_distance():
    """Pick Radius 0 is documented as "any distance": it picked nothing (only
    vertices within 0 pixels counted), so a click off the web never dragged."""
    DR = sys.modules[f"{MODULE}.solver.drag"]
    web = build(curve=make_curve(), kind="GGG")
    far = (-4000.0, -3000.0)
    for radius in (0, 0.0, None):
        _, tool = _tool(web, radius=radius)
        want = DR.pick_vertex(tool.session.P, tool.matrix, tool.region_size, far, None)
        assert want is not None and tool.pick(far) == want, radius
    _, tool = _tool(web, radius=5.0)
    assert tool.pick(far) is None
