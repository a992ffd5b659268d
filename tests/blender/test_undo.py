"""Undo and redo of the web operators where Blender's undo steps are not
the usual whole-file ones: an operator run from Edit Mode, and the redo
panel of an interactive drag."""
from __future__ import annotations

import sys

import bmesh
import numpy as np

import bpy

from gs_helpers import MODULE, build, check_consistent, coords, make_curve


def state_P(obj):
    return np.array(obj["gridshell_state"]["P"].to_list()).reshape(-1, 3)


def mesh_now(obj):
    """The mesh coordinates, Edit Mode changes included."""
    obj.update_from_editmode()
    return coords(obj)


def move_in_edit_mode(obj, vid, dz):
    bpy.ops.object.mode_set(mode="EDIT")
    bm = bmesh.from_edit_mesh(obj.data)
    bm.verts.ensure_lookup_table()
    bm.verts[vid].co.z += dz
    bmesh.update_edit_mesh(obj.data)
    bpy.ops.ed.undo_push(message="Move")  # what G in Edit Mode pushes


def test_undo_of_resolve_keeping_edits_in_edit_mode_restores_its_state():
    """Blender 4.2's Edit Mode undo step restores the mesh only: the state
    kept the undone re-solve, so the next Re-solve Keeping Edits took all 84
    vertices for edits and gave another web. Now the state follows the
    mesh back (and forward again on redo), and re-running the operator, as
    the redo panel does, gives the first run's web."""
    web = build(curve=make_curve(), kind="GGG")
    name = web.name
    bpy.ops.ed.undo_push(message="built")
    vid = 3 * 14 + 6
    move_in_edit_mode(web, vid, 0.1)
    edited = mesh_now(bpy.data.objects[name])
    held0 = len(bpy.data.objects[name]["gridshell_state"]["appro_ids"])
    assert bpy.ops.gridshell.resolve_edits("EXEC_DEFAULT", True, iterations=20) == {"FINISHED"}
    assert bpy.context.mode == "EDIT_MESH"
    web = bpy.data.objects[name]
    first = mesh_now(web)
    assert np.abs(first - edited).max() > 1e-3  # the web followed the edit
    assert bpy.ops.ed.undo() == {"FINISHED"}
    web = bpy.data.objects[name]
    np.testing.assert_array_equal(mesh_now(web), edited)
    # the next solve sees one edited vertex, not every vertex
    assert bpy.ops.gridshell.resolve_edits("EXEC_DEFAULT", True, iterations=20) == {"FINISHED"}
    web = bpy.data.objects[name]
    again = mesh_now(web)
    assert np.abs(again - first).max() <= 1e-6
    assert len(web["gridshell_state"]["appro_ids"]) == held0 + 1
    # undo, then redo: the re-solved web and its state come back together
    assert bpy.ops.ed.undo() == {"FINISHED"}
    assert bpy.ops.ed.redo() == {"FINISHED"}
    web = bpy.data.objects[name]
    np.testing.assert_array_equal(mesh_now(web), again)
    bpy.ops.object.mode_set(mode="OBJECT")
    web = bpy.data.objects[name]
    assert bpy.ops.gridshell.optimize("EXEC_DEFAULT", iterations=3) == {"FINISHED"}
    web = bpy.data.objects[name]
    np.testing.assert_allclose(state_P(web), coords(web), rtol=0, atol=1e-6)
    assert np.abs(coords(web) - again).max() <= 1e-3  # optimizing the re-solved web, not another one
    check_consistent(web, 6)


def test_several_edit_mode_re_solves_undo_and_redo_one_by_one():
    """Only one replaced state was kept: after two re-solves in Edit Mode,
    the third undo (back to the first edit) left the state of the first
    re-solve, and the next re-solve took every vertex for an edit again
    (Blender 4.2). The whole history of Edit Mode steps is kept."""
    web = build(curve=make_curve(), kind="GGG")
    name = web.name
    bpy.ops.ed.undo_push(message="built")
    move_in_edit_mode(web, 3 * 14 + 6, 0.1)
    edit1 = mesh_now(bpy.data.objects[name])
    held0 = len(bpy.data.objects[name]["gridshell_state"]["appro_ids"])
    assert bpy.ops.gridshell.resolve_edits("EXEC_DEFAULT", True, iterations=20) == {"FINISHED"}
    first = mesh_now(bpy.data.objects[name])
    move_in_edit_mode(bpy.data.objects[name], 2 * 14 + 9, -0.08)
    edit2 = mesh_now(bpy.data.objects[name])
    assert bpy.ops.gridshell.resolve_edits("EXEC_DEFAULT", True, iterations=20) == {"FINISHED"}
    second = mesh_now(bpy.data.objects[name])
    W = sys.modules[f"{MODULE}.operators.webstate"]
    for expect in (edit2, first, edit1):
        assert bpy.ops.ed.undo() == {"FINISHED"}
        np.testing.assert_array_equal(mesh_now(bpy.data.objects[name]), expect)
    # redo all three: the state follows the mesh up the history again
    for expect in (first, edit2, second):
        assert bpy.ops.ed.redo() == {"FINISHED"}
        np.testing.assert_array_equal(mesh_now(bpy.data.objects[name]), expect)
    web = bpy.data.objects[name]
    W.follow_edit_mode_undo(web, mesh_now(web))
    np.testing.assert_allclose(state_P(web), second, rtol=0, atol=1e-6)
    for _ in range(3):
        assert bpy.ops.ed.undo() == {"FINISHED"}
    np.testing.assert_array_equal(mesh_now(bpy.data.objects[name]), edit1)
    # back at the first edit: one moved vertex, and the first run's web
    assert bpy.ops.gridshell.resolve_edits("EXEC_DEFAULT", True, iterations=20) == {"FINISHED"}
    web = bpy.data.objects[name]
    assert np.abs(mesh_now(web) - first).max() <= 1e-6
    assert len(web["gridshell_state"]["appro_ids"]) == held0 + 1
    bpy.ops.object.mode_set(mode="OBJECT")


def plain(value):
    """An ID property (group, array or value) as plain Python data."""
    if hasattr(value, "to_dict"):
        return {k: plain(value[k]) for k in value.keys()}
    if hasattr(value, "to_list"):
        return value.to_list()
    return value


def web_snapshot(name):
    """(mesh coordinates, stored state, shown results) of web ``name``."""
    web = bpy.data.objects[name]
    pg = web.gridshell
    shown = (pg.rows, pg.cols, pg.E_c, pg.status, pg.warning, pg.iterations_done)
    return coords(web), plain(web["gridshell_state"]), shown


def test_undo_of_a_scripted_drag_gives_back_the_web_before_it():
    """Drag Web Vertex without "UNDO" in bl_options pushed no undo step:
    Ctrl+Z after a drag went back past the step before it (here the
    Propagate: 6 rows again), and redo could not bring the drag back."""
    web = build(curve=make_curve(), kind="GGG")
    name = web.name
    bpy.ops.ed.undo_push(message="built")
    # True: push the operator's undo step, as a click does (scripts push none)
    assert bpy.ops.gridshell.propagate("EXEC_DEFAULT", True, rows=1) == {"FINISHED"}
    co0, st0, shown0 = web_snapshot(name)
    assert shown0[0] == 7
    v = 4 * 14 + 7
    target = tuple(co0[v] + (0.0, 0.0, 0.05))
    assert bpy.ops.gridshell.drag_vertex("EXEC_DEFAULT", True, vertex=v, target=target) == {"FINISHED"}
    co1, st1, _ = web_snapshot(name)
    assert np.abs(co1 - co0).max() > 1e-3 and st1 != st0
    assert bpy.ops.ed.undo() == {"FINISHED"}
    co, st, shown = web_snapshot(name)
    np.testing.assert_array_equal(co, co0)
    assert st == st0 and shown == shown0
    assert bpy.ops.ed.redo() == {"FINISHED"}
    co, st, _ = web_snapshot(name)
    np.testing.assert_array_equal(co, co1)
    assert st == st1


def test_undo_of_trim_from_selection_gives_back_the_trim_before_it():
    """Trim from Selection without "UNDO" pushed no undo step: Ctrl+Z went
    back past the trim set before it (to no trim at all)."""
    web = build(curve=make_curve(), kind="GGG")
    name = web.name
    bpy.ops.ed.undo_push(message="built")
    web.gridshell.fabrication.trim = "V:0:3,U:1:12,W:-2:9"
    bpy.ops.ed.undo_push(message="typed a trim")
    co0, st0, _ = web_snapshot(name)
    m, n = web.gridshell.rows, web.gridshell.cols
    sel = np.zeros(m * n, dtype=bool)
    sel[[1 * n + 2, 4 * n + 9, 2 * n + 5]] = True
    web.data.vertices.foreach_set("select", sel)
    assert bpy.ops.gridshell.fabrication_trim("EXEC_DEFAULT", True) == {"FINISHED"}
    assert bpy.data.objects[name].gridshell.fabrication.trim == "V:1:4,U:2:9,W:1:5"
    assert bpy.ops.ed.undo() == {"FINISHED"}
    web = bpy.data.objects[name]
    assert web.gridshell.fabrication.trim == "V:0:3,U:1:12,W:-2:9"
    co, st, _ = web_snapshot(name)
    np.testing.assert_array_equal(co, co0)
    assert st == st0
    assert bpy.ops.ed.redo() == {"FINISHED"}
    assert bpy.data.objects[name].gridshell.fabrication.trim == "V:1:4,U:2:9,W:1:5"


#: Operators that change nothing in the file: Save Design and Export Web OBJ
#: only write a file, Add Preset only writes (or removes) a preset file in
#: the user's scripts folder. (Export Fabrication writes files but also stores
#: the directory and the report summary in the web's settings: it undoes.)
NO_UNDO = {"save_design", "export_web", "preset_add"}
#: Every other operator changes the file and must push an undo step.
WITH_UNDO = {"build_web", "propagate", "optimize", "polish", "resolve", "resolve_edits", "reset",
             "drag_vertex", "select_offending_faces", "extract_slats", "show_flat_slats",
             "fabrication_trim", "export_fabrication", "import_web", "load_design"}


def test_every_operator_that_changes_data_pushes_an_undo_step():
    """An operator without "UNDO" in bl_options pushes no undo step: Ctrl+Z
    after it undid it together with the step before (Drag Web Vertex and
    Trim from Selection had lost it)."""
    ops = {name[len("GRIDSHELL_OT_"):]: getattr(bpy.types, name)
           for name in dir(bpy.types) if name.startswith("GRIDSHELL_OT_")}
    # a new operator must be sorted into one of the two lists
    assert set(ops) == WITH_UNDO | NO_UNDO
    missing = sorted(n for n in WITH_UNDO if "UNDO" not in ops[n].bl_options)
    assert missing == []
