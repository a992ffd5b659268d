# SPDX-License-Identifier: GPL-3.0-or-later
"""Long solver work, step by step: the logic behind the modal operators.

A :class:`Job` wraps a :class:`solver.WebSession` and one of its generators
(``grow_steps``, ``optimize_steps``, ``design.polish``). :meth:`Job.advance`
runs steps for a time budget and returns; after each step the session holds a
consistent web, and :meth:`Job.cancel` closes the generator, whose ``finally``
keeps the best state so far. Nothing here needs an event loop, so the tests
call it directly.

The operators use it in two ways (``SolverOperator`` in ``base.py``):

* ``execute``: :func:`run_sync` runs the job to the end (scripts, headless).
* ``invoke``: :func:`start_modal` adds a window timer; :func:`modal_event`
  handles each event: TIMER advances the job and shows the web, ESC stops
  keeping the last good state. It reads only ``op._job``, ``op._timer`` and
  ``op.report``, so a stand-in object can drive it in tests.
"""
from __future__ import annotations

import time

import numpy as np

import bpy
from bpy.app.handlers import persistent

from ..solver.errors import InputError
from . import webmesh

#: Keys (:func:`object_key`) of the web objects a modal job or a drag is
#: working on (their operators' polls refuse a second job on the same web).
RUNNING = set()

#: Seconds of solver work per timer event (the UI stays responsive).
STEP_BUDGET = 0.08
TIMER_INTERVAL = 0.02


def object_key(obj):
    """What identifies ``obj`` while Blender runs: its session_uid, which a
    rename keeps and no other object shares (a name can change mid-job, or
    belong to a linked object too)."""
    return int(obj.session_uid)


def find_object(key, name=None):
    """The object with :func:`object_key` ``key``, or None (deleted)."""
    if name is not None:  # the usual case, without a scan
        obj = bpy.data.objects.get(name)
        if obj is not None and obj.session_uid == key and obj.library is None:
            return obj
    for obj in bpy.data.objects:
        if obj.session_uid == key:
            return obj
    return None


def is_running(obj) -> bool:
    return obj is not None and object_key(obj) in RUNNING


#: Keys of the running jobs under which an undo or redo happened (Edit >
#: Undo and Undo History stay reachable while a job runs: only Ctrl+Z is
#: swallowed). The job then stops without writing: writing its session,
#: which started before the undo, brought back what had been undone.
UNDONE = set()


@persistent
def on_undo_redo(*_args) -> None:
    """``undo_pre`` / ``redo_pre`` handler: every running job is stopped at its
    next event, except one waiting while its web is in Edit Mode: an undo
    there steps through the user's edit-mode changes of the mesh the job
    showed, and stopping the job would leave that preview beside the old
    stored state (Propagate then refused the web as topology-edited)."""
    for key in RUNNING:
        obj = find_object(key)
        if obj is None or obj.mode == "OBJECT":
            UNDONE.add(key)


#: The live modal operators (solver jobs and drags) by web key, each with the
#: function that ends it cleanly. Disabling the
#: add-on (or Reload Scripts) frees a modal operator without calling its
#: cancel(), and this module outlives the disable: its key stayed in RUNNING,
#: so every operator refused that web until Blender restarted, with the
#: job's timer, progress bar and status text left behind.
LIVE = {}


def track(key, op, stop) -> None:
    """Note a live modal operator on the web ``key`` (:data:`LIVE`);
    ``stop(op, context)`` ends it and returns (level, message)."""
    RUNNING.add(key)
    LIVE[key] = (op, stop)


def untrack(key) -> None:
    RUNNING.discard(key)
    LIVE.pop(key, None)


def stop_all(context) -> list:
    """End every live modal operator as Esc would (a job keeps its best
    state, a drag restores the web) and forget them all; returns one line
    per operator for the console."""
    lines = []
    for key, (op, stop) in list(LIVE.items()):
        try:
            lines.append(stop(op, context)[1])
        except Exception as exc:  # noqa: BLE001 - the others must still stop
            lines.append(f"could not stop the work on a web cleanly ({type(exc).__name__}: {exc}); "
                         "Reset restores the web's stored state")
    LIVE.clear()
    RUNNING.clear()
    UNDONE.clear()
    return lines


def register() -> None:
    for handlers in (bpy.app.handlers.undo_pre, bpy.app.handlers.redo_pre):
        if on_undo_redo not in handlers:
            handlers.append(on_undo_redo)


def unregister() -> None:
    for line in stop_all(bpy.context):
        print(f"Gridshell Webs (disabled): {line}")
    for handlers in (bpy.app.handlers.undo_pre, bpy.app.handlers.redo_pre):
        if on_undo_redo in handlers:
            handlers.remove(on_undo_redo)


class Job:
    """One piece of long work on a web object.

    obj: the web object (kept as its :func:`object_key` and name and looked
    up again at every step: Python references go stale across undo, and a
    rename mid-job is followed); session: the WebSession; steps: a
    generator yielding ("row", m), ("iteration", record) or a record dict;
    total: expected number of units (rows for growth, iterations otherwise);
    unit: "row" or "iteration"; finish(context, job): writes the final state
    (called once, also after cancel); fail(context, job): undoes what the
    job showed when it raised (called instead of finish).
    """

    def __init__(self, obj, session, steps, *, total, unit, label, faces, finish, fail):
        self.obj_name = obj.name
        self.key = object_key(obj)
        self.session = session
        self.steps = steps
        self.total = max(int(total), 1)
        self.unit = unit
        self.label = label
        self.faces = faces
        self.finish_cb = finish
        self.fail_cb = fail
        self.done = False
        self.cancelled = False
        self.units = 0
        self.steps_taken = 0
        self.last = None
        #: what the job does once its counted units are done ("polishing"), or None
        self.phase = None
        self.phase_iterations = 0
        self.t0 = time.perf_counter()
        self.finish_message = label
        #: report level of finish_message: a finish callback sets "WARNING"
        #: when the job ended short of what was asked (growth stopped)
        self.finish_level = "INFO"
        self.P0 = session.P.copy()  # the web before the job (restored on failure)

    # -------------------------------------------------------------- stepping
    def _count(self, item):
        self.steps_taken += 1
        if item is None:  # a solver set up (optimize_steps' setup marker)
            return
        if isinstance(item, tuple):
            what, val = item
        else:
            what, val = "iteration", item
        if what == "phase":  # ("phase", "polishing"): work after the counted units
            self.phase = val
            return
        if what == "iteration":
            self.last = val
            if self.phase:
                self.phase_iterations += 1
        if what == self.unit:
            self.units += 1

    def advance(self, budget: float | None = None, max_steps: int | None = None) -> bool:
        """Run steps for about ``budget`` seconds (default :data:`STEP_BUDGET`;
        at least one step) or ``max_steps`` steps. True when the work is
        complete. Exceptions propagate."""
        if self.done:
            return True
        budget = STEP_BUDGET if budget is None else budget
        t_end = time.perf_counter() + budget
        k = 0
        for item in self.steps:
            self._count(item)
            k += 1
            if max_steps is not None and k >= max_steps:
                break
            if max_steps is None and time.perf_counter() >= t_end:
                break
        else:
            self.done = True
        if not np.all(np.isfinite(self.session.P)):
            raise InputError("the solver produced non-finite coordinates; nothing was kept")
        return self.done

    def cancel(self) -> None:
        """Stop: the generator's cleanup keeps the best state so far."""
        self.steps.close()
        self.cancelled = True
        self.done = True

    @property
    def progress(self) -> float:
        return min(self.units / self.total, 1.0)

    @property
    def seconds(self) -> float:
        return time.perf_counter() - self.t0

    def status_text(self) -> str:
        m, n = self.session.shape
        e = f", E_c {self.last['E_c']:.3g}" if self.last and "E_c" in self.last else ""
        if self.phase:  # the bar stood at 100 % with "8/8 rows" for 40 % of a build
            return (f"Gridshell: {self.label}: {self.phase}, iteration {self.phase_iterations}, "
                    f"{m} × {n}{e} (Esc: stop and keep)")
        return (f"Gridshell: {self.label} {self.units}/{self.total} {self.unit}s, "
                f"{m} × {n}{e} (Esc: stop and keep)")

    # -------------------------------------------------------------- showing
    def obj(self):
        """The web object (found by its key, so a rename mid-job is followed)."""
        obj = find_object(self.key, self.obj_name)
        if obj is not None:
            self.obj_name = obj.name
        return obj

    def show(self) -> None:
        """Write the session's current positions into the web mesh."""
        obj = self.obj()
        if obj is None:
            raise InputError(f"the web '{self.obj_name}' was deleted while the solver ran")
        webmesh.show_web(obj.data, self.session.P, self.faces)

    def paused(self) -> bool:
        """The web is in Edit Mode: its mesh cannot be written (Blender
        refuses, and leaving Edit Mode would overwrite it), so the job waits."""
        obj = self.obj()
        return obj is not None and obj.mode != "OBJECT"


def error_line(exc: Exception) -> str:
    """One line for the user: an InputError's own text, otherwise the type too."""
    if isinstance(exc, InputError):
        return str(exc)
    return f"solver failed ({type(exc).__name__}: {exc}); nothing was changed"


def run_sync(op, context, job: Job):
    """Run ``job`` to the end; the ``execute`` of a solver operator."""
    try:
        while not job.advance(budget=1e9):
            pass
        job.show()
    except Exception as exc:  # noqa: BLE001 - any failure: undo what was shown, one line
        job.fail_cb(context, job)
        op.report({"ERROR"}, error_line(exc))
        return {"CANCELLED"}
    job.finish_cb(context, job)
    op.report({job.finish_level}, job.finish_message)
    return {"FINISHED"}


def start_modal(op, context, job: Job):
    """Begin modal work (``invoke``): timer, progress, first preview."""
    op._job = job
    UNDONE.discard(job.key)  # an undo before this job started is not this job's
    track(job.key, op, stop_job)
    wm = context.window_manager
    op._timer = wm.event_timer_add(TIMER_INTERVAL, window=context.window)
    wm.progress_begin(0, 100)
    wm.modal_handler_add(op)
    _status(context, job.status_text())
    return {"RUNNING_MODAL"}


def _status(context, text):
    ws = getattr(context, "workspace", None)
    if ws is not None:
        ws.status_text_set(text)


def _cleanup(op, context):
    untrack(op._job.key)
    wm = context.window_manager
    timer = getattr(op, "_timer", None)
    if timer is not None:
        wm.event_timer_remove(timer)
        op._timer = None
    wm.progress_end()
    _status(context, None)
    area = getattr(context, "area", None)
    if area is not None:
        area.tag_redraw()


def modal_event(op, context, event):
    """Handle one event of a running solver operator (see module docstring)."""
    job: Job = op._job
    if job.key in UNDONE:
        # the undo restored the web as it was (mesh and state): keep that,
        # close the generator without showing or storing its session
        UNDONE.discard(job.key)
        job.cancel()
        _cleanup(op, context)
        op.report({"WARNING"}, f"Stopped: {job.label}: an undo or redo happened while it ran; "
                               "the web is as the undo left it")
        return {"CANCELLED"}
    try:
        if job.paused():
            if event.type == "ESC" and event.value == "PRESS":
                _leave_edit_mode(context, job.obj())
            elif event.type == "TIMER":
                _status(context, f"Gridshell: {job.label} paused: the web is in Edit Mode; "
                                 "leave it (Tab) to continue (Esc: stop and keep)")
                return {"RUNNING_MODAL"}
            else:
                return {"PASS_THROUGH"}
        if event.type == "ESC" and event.value == "PRESS":
            level, message = stop_job(op, context)
            op.report({level}, message)
            return {"FINISHED"} if level == "WARNING" else {"CANCELLED"}
        if event.type == "TIMER":
            done = job.advance()
            job.show()
            if done:
                _cleanup(op, context)
                job.finish_cb(context, job)
                op.report({job.finish_level}, job.finish_message)
                return {"FINISHED"}
            context.window_manager.progress_update(int(100 * job.progress))
            _status(context, job.status_text())
            area = getattr(context, "area", None)
            if area is not None:
                area.tag_redraw()
            return {"RUNNING_MODAL"}
    except Exception as exc:  # noqa: BLE001
        _cleanup(op, context)
        job.fail_cb(context, job)
        op.report({"ERROR"}, error_line(exc))
        return {"CANCELLED"}
    if event.type == "Z" and (event.ctrl or getattr(event, "oskey", False)):
        return {"RUNNING_MODAL"}  # no undo while the solver runs
    return {"PASS_THROUGH"}


def stop_job(op, context):
    """Stop ``op``'s job keeping its best state, as Esc does (also from
    :func:`stop_all`); returns (report level, message). A job waiting in
    Edit Mode first takes the web back to Object Mode, as Esc there does;
    a job whose web cannot be written undoes what it showed."""
    job: Job = op._job
    try:
        if job.paused():
            _leave_edit_mode(context, job.obj())
        job.cancel()
        job.show()
    except Exception as exc:  # noqa: BLE001 - e.g. the web was deleted
        _cleanup(op, context)
        job.fail_cb(context, job)
        return "ERROR", error_line(exc)
    _cleanup(op, context)
    job.finish_cb(context, job)
    return "WARNING", "Stopped: " + job.finish_message


def _leave_edit_mode(context, obj) -> None:
    """Back to Object Mode (Esc while the job waits in Edit Mode: the job's
    result must be written into the mesh; the user's edit-mode changes go
    into the mesh first and are then replaced by the solver's web)."""
    if obj is None or obj.mode == "OBJECT":
        return
    with context.temp_override(active_object=obj, object=obj):
        bpy.ops.object.mode_set(mode="OBJECT")
