"""The modal path, driven with stand-in events (timers never fire headless)."""
from __future__ import annotations

import sys
from types import SimpleNamespace

import numpy as np
import pytest

import bpy

from gs_helpers import (MODULE, ReportingStandIn, build, check_consistent, datablock_counts, make_curve,
                        view3d, web_array)


def ops_module(name):
    return sys.modules[f"{MODULE}.operators.{name}"]


def event(type_, value="NOTHING", ctrl=False):
    return SimpleNamespace(type=type_, value=value, ctrl=ctrl, oskey=False, shift=False, alt=False)


TIMER = event("TIMER")
ESC = event("ESC", "PRESS")


class StandIn(ReportingStandIn):
    """Plays the operator instance: what modal() reads and calls."""

    def __init__(self, job):
        super().__init__(_job=job, _timer=None)


def view3d_override():
    win, area, region, _ = view3d()
    return bpy.context.temp_override(window=win, area=area, region=region)


@pytest.fixture
def one_step_per_event(monkeypatch):
    """Budget 0: each TIMER event runs exactly one solver step."""
    monkeypatch.setattr(sys.modules[f"{MODULE}.operators.runner"], "STEP_BUDGET", 0.0)


def drive(cls, op, events):
    results = []
    with view3d_override():
        for ev in events:
            results.append(cls.modal(op, bpy.context, ev))
            if results[-1] != {"RUNNING_MODAL"} and results[-1] != {"PASS_THROUGH"}:
                break
    return results


def test_timer_events_grow_the_web_until_done(one_step_per_event):
    web = build(curve=make_curve(), kind="GGG")
    job = ops_module("propagate").make_propagate_job(bpy.context, 3)
    op = StandIn(job)
    cls = bpy.types.GRIDSHELL_OT_propagate
    shown = []
    with view3d_override():
        for _ in range(2000):
            r = cls.modal(op, bpy.context, TIMER)
            shown.append(len(web.data.vertices))
            if r != {"RUNNING_MODAL"}:
                break
    assert r == {"FINISHED"}
    # the mesh was redrawn while growing: 7, then 8 rows were shown before the end
    assert {7 * 14, 8 * 14, 9 * 14} <= set(shown)
    assert len(shown) > 3
    check_consistent(web, 9)
    assert op.reports[-1][0] == "INFO" and "added 3 rows" in op.reports[-1][1]


def test_esc_stops_and_keeps_the_last_good_state(one_step_per_event):
    web = build(curve=make_curve(), kind="AGG")
    job = ops_module("propagate").make_propagate_job(bpy.context, 5)
    op = StandIn(job)
    res = drive(bpy.types.GRIDSHELL_OT_propagate, op, [TIMER] * 4 + [ESC])
    assert res[:4] == [{"RUNNING_MODAL"}] * 4 and res[-1] == {"FINISHED"}
    rows = web.gridshell.rows
    assert 7 <= rows < 11
    check_consistent(web, rows)
    assert op.reports[-1][0] == "WARNING" and op.reports[-1][1].startswith("Stopped: ")


def test_other_events_pass_through_and_undo_is_blocked(one_step_per_event):
    build(curve=make_curve(), kind="GGG")
    job = ops_module("optimize").make_optimize_job(bpy.context, 5)
    op = StandIn(job)
    res = drive(bpy.types.GRIDSHELL_OT_optimize, op,
                [event("MOUSEMOVE"), event("Z", "PRESS", ctrl=True), ESC])
    assert res == [{"PASS_THROUGH"}, {"RUNNING_MODAL"}, {"FINISHED"}]


def test_modal_build_creates_the_web_and_esc_keeps_it(one_step_per_event):
    cu = make_curve()
    bpy.context.scene.gridshell.curve = cu
    bpy.context.scene.gridshell.cols, bpy.context.scene.gridshell.rows = 14, 8
    job = ops_module("build_web").make_build_job(bpy.context)
    web = bpy.data.objects["Arc Web"]
    assert len(web.data.vertices) == 2 * 14  # the first strip, shown at once
    op = StandIn(job)
    drive(bpy.types.GRIDSHELL_OT_build_web, op, [TIMER] * 6 + [ESC])
    rows = web.gridshell.rows
    assert 3 <= rows < 8
    check_consistent(web, rows)
    assert bpy.context.active_object == web


@pytest.mark.parametrize("away", ["scene", "exclude"])
def test_a_build_that_ends_out_of_sight_keeps_its_web(one_step_per_event, away):
    """The user switches scene, or excludes the web's collection, while Build
    Web runs: selecting the finished web then raised (it is not in the view
    layer), and the job removed it as a failed one."""
    cu = make_curve()
    gs = bpy.context.scene.gridshell
    gs.curve, gs.cols, gs.rows = cu, 14, 8
    home = bpy.context.window.scene
    job = ops_module("build_web").make_build_job(bpy.context)
    web = bpy.data.objects["Arc Web"]
    op = StandIn(job)
    drive(bpy.types.GRIDSHELL_OT_build_web, op, [TIMER] * 3)
    other = None
    if away == "scene":
        other = bpy.data.scenes.new("Elsewhere")
        bpy.context.window.scene = other
    else:
        coll = bpy.data.collections.new("Work")
        home.collection.children.link(coll)
        home.collection.objects.unlink(web)
        coll.objects.link(web)
        bpy.context.view_layer.layer_collection.children["Work"].exclude = True
    res = drive(bpy.types.GRIDSHELL_OT_build_web, op, [TIMER] * 3000)
    assert res[-1] == {"FINISHED"}, op.reports
    bpy.context.window.scene = home
    if away == "exclude":
        bpy.context.view_layer.layer_collection.children["Work"].exclude = False
    assert bpy.data.objects.get("Arc Web") == web
    check_consistent(web, 8)
    if other is not None:
        bpy.data.scenes.remove(other)


def test_a_failure_while_building_leaves_no_objects(one_step_per_event):
    cu = make_curve()
    bpy.context.scene.gridshell.curve = cu
    bpy.context.scene.gridshell.cols, bpy.context.scene.gridshell.rows = 14, 8
    before = datablock_counts()
    job = ops_module("build_web").make_build_job(bpy.context)
    InputError = sys.modules[f"{MODULE}.solver.errors"].InputError

    def broken():
        yield ("row", 3)
        raise InputError("propagation of row 3 failed (non-finite vertices)")

    job.steps = broken()
    op = StandIn(job)
    res = drive(bpy.types.GRIDSHELL_OT_build_web, op, [TIMER] * 3)
    assert res[-1] == {"CANCELLED"}
    assert op.reports[-1] == ("ERROR", "propagation of row 3 failed (non-finite vertices)")
    assert datablock_counts() == before


def test_a_failure_while_optimizing_restores_the_web(one_step_per_event):
    web = build(curve=make_curve(), kind="GGG")
    P0 = web_array(web).copy()
    job = ops_module("optimize").make_optimize_job(bpy.context, 5)

    def broken():
        job.session.P = job.session.P * np.nan
        yield {"E_c": 1.0}

    job.steps = broken()
    op = StandIn(job)
    res = drive(bpy.types.GRIDSHELL_OT_optimize, op, [TIMER] * 2)
    assert res[-1] == {"CANCELLED"}
    assert "non-finite" in op.reports[-1][1]
    assert np.array_equal(web_array(web), P0)  # no NaN reached the scene


def test_invoke_without_event_loop_runs_execute():
    build(curve=make_curve(), kind="GGG")
    assert bpy.ops.gridshell.propagate("INVOKE_DEFAULT", rows=1) == {"FINISHED"}
    assert bpy.context.active_object.gridshell.rows == 7


def test_a_running_web_refuses_a_second_job():
    web = build(curve=make_curve(), kind="GGG")
    runner = sys.modules[f"{MODULE}.operators.runner"]
    runner.RUNNING.add(runner.object_key(web))
    try:
        with pytest.raises(RuntimeError, match="poll"):
            bpy.ops.gridshell.optimize(iterations=1)
        web.name = "Renamed Web"  # a rename does not lift the guard
        with pytest.raises(RuntimeError, match="poll"):
            bpy.ops.gridshell.optimize(iterations=1)
    finally:
        runner.RUNNING.discard(runner.object_key(web))
    assert bpy.ops.gridshell.optimize(iterations=1) == {"FINISHED"}


def test_polish_runs_modally_with_progress_and_esc(one_step_per_event):
    """Polish ran synchronously (12 s without feedback on a 100 x 100 web)."""
    web = build(curve=make_curve(), kind="GGG")
    co = web_array(web).reshape(-1, 3)
    co[45] += (0.0, 0.0, 0.03)  # something to polish
    web.data.vertices.foreach_set("co", co.astype(np.float32).ravel())
    web.data.update()
    job = ops_module("polish").make_polish_job(bpy.context, 30, 1e-9)
    op = StandIn(job)
    cls = bpy.types.GRIDSHELL_OT_polish
    res = drive(cls, op, [TIMER] * 3 + [ESC])
    assert res[:3] == [{"RUNNING_MODAL"}] * 3 and res[-1] == {"FINISHED"}
    assert 1 <= job.units <= 4
    assert op.reports[-1][1].startswith("Stopped: Polished in ")
    check_consistent(web, 6)
    job = ops_module("polish").make_polish_job(bpy.context, 30, 1e-9)
    op = StandIn(job)
    res = drive(cls, op, [TIMER] * 200)
    assert res[-1] == {"FINISHED"} and web.gridshell.E_c <= 1e-8
    assert web.gridshell.status.startswith("polished: moved at most")


def test_resolve_keeping_edits_runs_as_a_job(one_step_per_event):
    """It ran synchronously (9 s without feedback at 100 x 100); now one
    iteration per step, and Esc keeps the best state with the edit held."""
    web = build(curve=make_curve(), kind="GGG")
    co = web_array(web).reshape(-1, 3)
    target = co[45] + (0.0, 0.0, 0.05)
    co[45] = target
    web.data.vertices.foreach_set("co", co.astype(np.float32).ravel())
    web.data.update()
    job = ops_module("resolve_edits").make_resolve_edits_job(bpy.context, 20)
    op = StandIn(job)
    runner = ops_module("runner")
    with view3d_override():
        res = [runner.modal_event(op, bpy.context, TIMER) for _ in range(3)]
        res.append(runner.modal_event(op, bpy.context, ESC))
    assert res[:3] == [{"RUNNING_MODAL"}] * 3 and res[-1] == {"FINISHED"}
    assert job.units == 3
    assert "moved vertices kept as targets" in op.reports[-1][1]
    check_consistent(web, 6)
    assert np.linalg.norm(web_array(web).reshape(-1, 3)[45] - target) < 0.01
    st = web["gridshell_state"]
    assert 45 in list(st["appro_ids"])  # held for later rounds
    with pytest.raises(ops_module("resolve_edits").NothingMoved):
        ops_module("resolve_edits").make_resolve_edits_job(bpy.context, 20)


def test_a_jobs_first_step_is_the_solver_setup(one_step_per_event):
    """The setup of a round (about one iteration's cost) now ends a step of
    its own: at 100 x 100 the first event blocked 1.7 s, now 0.9 s."""
    web = build(curve=make_curve(), kind="GGG")
    web.gridshell.tolerance = 0.0
    job = ops_module("optimize").make_optimize_job(bpy.context, 3)
    op = StandIn(job)
    res = drive(bpy.types.GRIDSHELL_OT_optimize, op, [TIMER])
    assert res == [{"RUNNING_MODAL"}] and job.steps_taken == 1 and job.units == 0
    res = drive(bpy.types.GRIDSHELL_OT_optimize, op, [TIMER] * 10)
    assert res[-1] == {"FINISHED"} and job.units == 3


def test_an_undo_while_a_job_runs_stops_it_without_writing(one_step_per_event):
    """Edit > Undo (or Undo History) stays reachable while a job runs: the
    job used to finish on its old session, bringing back the Propagate the
    user had just undone. Now it stops and leaves the web as the undo left it."""
    web = build(curve=make_curve(), kind="GGG")
    bpy.ops.ed.undo_push(message="built")
    bpy.ops.gridshell.propagate("EXEC_DEFAULT", True, rows=1)  # an undo step: 7 rows
    name = web.name
    runner = ops_module("runner")
    job = ops_module("propagate").make_propagate_job(bpy.context, 3)
    op = StandIn(job)
    runner.RUNNING.add(job.key)  # start_modal's bookkeeping (its timer needs a real window)
    try:
        assert drive(bpy.types.GRIDSHELL_OT_propagate, op, [TIMER] * 2) == [{"RUNNING_MODAL"}] * 2
        assert bpy.ops.ed.undo() == {"FINISHED"}  # back to 6 rows, mesh and state
        web = bpy.data.objects[name]
        before = web_array(web).copy()
        assert web.gridshell.rows == 6 and before.shape == (6, 14, 3)
        res = drive(bpy.types.GRIDSHELL_OT_propagate, op, [TIMER] * 5)
    finally:
        runner.RUNNING.discard(job.key)
    assert res == [{"CANCELLED"}]
    assert op.reports[-1][0] == "WARNING" and "undo" in op.reports[-1][1]
    web = bpy.data.objects[name]
    assert web.gridshell.rows == 6
    np.testing.assert_array_equal(web_array(web), before)
    check_consistent(web, 6)
    assert not runner.UNDONE and not runner.is_running(web)
    # the redo of the undone Propagate is still there
    assert bpy.ops.ed.redo() == {"FINISHED"}
    assert bpy.data.objects[name].gridshell.rows == 7


def test_an_undo_in_edit_mode_while_a_job_waits_does_not_stop_it(one_step_per_event):
    """An undo while the job waits in Edit Mode steps through the user's
    edit-mode changes of the mesh the job showed: stopping the job there
    left that preview (7 rows) beside the stored 6 rows, and Propagate then
    refused the web as topology-edited."""
    web = build(curve=make_curve(), kind="GGG")
    runner = ops_module("runner")
    job = ops_module("propagate").make_propagate_job(bpy.context, 2)
    op = StandIn(job)
    runner.RUNNING.add(job.key)
    try:
        drive(bpy.types.GRIDSHELL_OT_propagate, op, [TIMER] * 3)
        bpy.ops.object.mode_set(mode="EDIT")
        runner.on_undo_redo()  # what Blender's undo_pre calls
        assert job.key not in runner.UNDONE
        bpy.ops.object.mode_set(mode="OBJECT")
        runner.on_undo_redo()  # in Object Mode the undo restores the web: the job stops
        assert job.key in runner.UNDONE
        runner.UNDONE.discard(job.key)
        res = drive(bpy.types.GRIDSHELL_OT_propagate, op, [TIMER] * 200)
    finally:
        runner.RUNNING.discard(job.key)
        runner.UNDONE.discard(job.key)
    assert res[-1] == {"FINISHED"}
    check_consistent(bpy.data.objects[web.name], 8)


def test_disabling_the_addon_mid_job_stops_it_and_keeps_the_best_state(one_step_per_event):
    """Disabling the add-on (or Reload Scripts) frees a modal operator without
    its cancel(): the web stayed marked as busy until Blender restarted
    (Propagate, Optimize and Reset refused it) and kept the job's preview
    beside the old stored state. The job now stops as Esc stops it."""
    import addon_utils

    web = build(curve=make_curve(), kind="GGG")
    runner = ops_module("runner")
    job = ops_module("propagate").make_propagate_job(bpy.context, 5)
    op = StandIn(job)
    runner.track(job.key, op, runner.stop_job)  # what start_modal does besides the window's timer
    res = drive(bpy.types.GRIDSHELL_OT_propagate, op, [TIMER] * 12)
    assert res[-1] == {"RUNNING_MODAL"}
    shown = len(web.data.vertices) // 14
    assert 6 < shown < 11
    addon_utils.disable(MODULE)
    addon_utils.enable(MODULE, default_set=True)
    runner = ops_module("runner")
    assert not runner.RUNNING and not runner.LIVE
    rows = web.gridshell.rows
    assert 6 < rows < 11  # the rows grown so far were kept, as Esc keeps them
    check_consistent(web, rows)
    assert bpy.ops.gridshell.propagate(rows=1) == {"FINISHED"}
    check_consistent(web, rows + 1)


def test_esc_on_resolve_leaves_the_reset_point(one_step_per_event):
    """Esc on Re-solve, even before its first iteration, made the web of that
    moment (two rows propagated since the build) the Reset point."""
    web = build(curve=make_curve(), kind="GGG")
    assert bpy.ops.gridshell.propagate(rows=2) == {"FINISHED"}
    job = ops_module("resolve").make_resolve_job(bpy.context)
    op = StandIn(job)
    res = drive(bpy.types.GRIDSHELL_OT_resolve, op, [TIMER, ESC])
    assert res[-1] == {"FINISHED"}
    assert "Reset point stays" in op.reports[-1][1]
    check_consistent(web, 8)
    assert bpy.ops.gridshell.reset() == {"FINISHED"}
    check_consistent(web, 6)
    # a finished Re-solve still moves it
    assert bpy.ops.gridshell.propagate(rows=1) == {"FINISHED"}
    assert bpy.ops.gridshell.resolve() == {"FINISHED"}
    assert bpy.ops.gridshell.reset() == {"FINISHED"}
    check_consistent(web, 7)


def test_build_web_says_when_it_polishes():
    """After the last row the bar stood at 100 % with "Build Web 8/8 rows" for
    about 40 % of a build, while the final polish ran."""
    gs = bpy.context.scene.gridshell
    gs.curve, gs.cols, gs.rows = make_curve(), 14, 8
    job = ops_module("build_web").make_build_job(bpy.context)
    texts = []
    while not job.advance(max_steps=1):
        texts.append(job.status_text())
    rows = [t for t in texts if "rows," in t]
    polish = [t for t in texts if "polishing" in t]
    assert rows and polish and texts.index(polish[0]) > texts.index(rows[-1])
    assert "Build Web: polishing, iteration" in polish[-1]
    job.cancel()


def _drag_event(type_, value="NOTHING", x=0.0, y=0.0):
    return SimpleNamespace(type=type_, value=value, mouse_region_x=x, mouse_region_y=y,
                           shift=False, ctrl=False, alt=False, oskey=False)


def test_an_interactive_drag_does_not_move_the_reset_point():
    """The modal drag's commit stored the web as a new Reset point: Reset
    after a mouse drag brought back the dragged web, not the built one."""
    from bpy_extras import view3d_utils

    web = build(curve=make_curve(), kind="GGG")
    st = web["gridshell_state"]
    P0 = np.array(st["P"].to_list())
    appro0 = np.array(st["appro_pos"].to_list())
    v = 4 * 14 + 7
    _, _, region, rv3d = view3d()
    p = view3d_utils.location_3d_to_region_2d(region, rv3d, web.matrix_world @ web.data.vertices[v].co)
    x, y = float(p.x), float(p.y)
    op = ReportingStandIn(approximate=True, iterations=3, radius=60.0, vertex=-1, target=(0.0, 0.0, 0.0))
    cls = bpy.types.GRIDSHELL_OT_drag_vertex
    events = [_drag_event("MOUSEMOVE", x=x + 8 * k, y=y + 5 * k) for k in range(1, 4)]
    events.append(_drag_event("LEFTMOUSE", "RELEASE", x + 24, y + 15))
    with view3d_override():
        res = [ops_module("drag_vertex").begin(op, bpy.context, _drag_event("LEFTMOUSE", "PRESS", x, y))]
        for e in events:
            res.append(cls.modal(op, bpy.context, e))
    assert res[-1] == {"FINISHED"} and res[:-1] == [{"RUNNING_MODAL"}] * 4, op.reports
    assert np.abs(np.array(web["gridshell_state"]["P"].to_list()) - P0).max() > 1e-3  # it dragged
    assert bpy.ops.gridshell.reset() == {"FINISHED"}
    st = web["gridshell_state"]
    assert np.array_equal(np.array(st["P"].to_list()), P0)
    assert np.array_equal(np.array(st["appro_pos"].to_list()), appro0)
    check_consistent(web, 6)
