# SPDX-License-Identifier: GPL-3.0-or-later
"""Re-solve Keeping Edits: vertices the user moved with Blender's own tools
(G, proportional editing, snapping in Edit Mode) become point targets of one
solver drag step (:func:`solver.drag.drag_step`); the rest of the web follows."""
from __future__ import annotations

import numpy as np

import bpy
from bpy.props import IntProperty

from ..solver import drag as DR
from ..solver.errors import InputError
from . import runner, webmesh, webstate
from .base import poll_workable, restore_start
from .drag_vertex import load_pins
from .runner import error_line


def moved_vertices(obj) -> tuple:
    """(ids, positions) of the vertices whose mesh coordinates differ from the
    stored solver state (compared in the mesh's float32, so rounding alone
    never counts as a move). InputError if the topology was edited."""
    st = obj.get(webstate.STATE_KEY)
    if st is None or "P" not in st:
        raise InputError(f"'{obj.name}' has no stored solver state: build a new web from its curve")
    m, n = int(st["rows"]), int(st["cols"])
    co = webmesh.read_coords(obj.data)
    if len(co) != m * n:
        raise InputError(f"web '{obj.name}' has {len(co)} vertices, not rows × cols = {m} × {n} = "
                         f"{m * n}: its topology was edited; use Reset or build a new web")
    P = np.array(st["P"].to_list(), float).reshape(-1, 3)
    moved = np.any(co.astype(np.float32) != P.astype(np.float32), axis=1)
    ids = np.flatnonzero(moved)
    return ids, co[ids]


def keep_edits(session, ids, positions=None) -> None:
    """The vertices the user moved are held where the user put them
    (``positions``; :meth:`solver.session.WebSession.hold`), so Optimize and
    Propagate do not pull them back (several edits at once leave the solve
    short of some of them: holding the solved place kept that compromise)."""
    session.hold(ids, positions)


class NothingMoved(Exception):
    """No vertex differs from the stored state: nothing to re-solve."""


def make_resolve_edits_job(context, iterations: int, from_edit_mode: bool = False):
    """A :class:`runner.Job`: the drag step of Re-solve Keeping Edits, one
    iteration per step (progress, Esc keeps the best state so far; 20
    iterations took 9 s on a 100 x 100 web). The web must be in Object Mode.
    ``from_edit_mode``: the operator started in Edit Mode, where Blender 4.2's
    undo restores the mesh only, so the replaced state is kept for it
    (:func:`webstate.follow_edit_mode_undo`)."""
    obj = context.active_object
    webstate.check_writable(obj)
    webstate.follow_edit_mode_undo(obj)  # an undone Edit Mode re-solve: its state goes too
    webstate.follow_whole_moves(obj)  # a move of the whole web is no edit of every vertex
    undo = webstate.edit_mode_undo_record(obj, webmesh.read_coords(obj.data)) if from_edit_mode else None
    ids, pos = moved_vertices(obj)
    if ids.size == 0:
        raise NothingMoved("Re-solve Keeping Edits: no vertex was moved since the last solve "
                           "(move some in Edit Mode first)")
    session = webstate.load_session(obj)  # starts from the edited mesh
    pins = [p for p in load_pins(obj) if p not in set(ids.tolist())]
    drag = DR.Drag(session, ids, pins, iterations=1)

    def steps():
        for k in range(iterations):
            drag.move(pos)
            yield dict(drag.record, iteration=k + 1)

    def finish(ctx, job):
        o = job.obj()
        drag.commit(keep_edits=False)
        keep_edits(session, ids, pos)
        session.status = "edits kept"
        webstate.store(o, session, reset=False, alt=undo)
        webstate.evaluate_and_show(o, None, job.seconds)
        o.gridshell.status = "edits kept"
        d = float(np.linalg.norm(session.P.reshape(-1, 3)[ids] - pos, axis=1).max())
        job.finish_message = (f"{ids.size} moved vertices kept as targets (within {d:.3g}): "
                              + webstate.summary(o))

    return runner.Job(obj, session, steps(), total=iterations, unit="iteration",
                      label="Re-solve Keeping Edits", faces=obj.gridshell.faces, finish=finish,
                      fail=restore_start)  # the mesh keeps the user's edits


class GRIDSHELL_OT_resolve_edits(bpy.types.Operator):
    """Re-solve the active web treating the vertices moved in Edit Mode (G, proportional editing, snapping) as targets (Esc stops and keeps the best state)"""

    bl_idname = "gridshell.resolve_edits"
    bl_label = "Re-solve Keeping Edits"
    bl_options = {"REGISTER", "UNDO"}

    iterations: IntProperty(name="Iterations", default=20, min=1, soft_max=200,
                            description="Solver iterations (damped Gauss-Newton, warm started)")

    @classmethod
    def poll(cls, context):
        obj = getattr(context, "active_object", None)
        if not webstate.is_web(obj):
            cls.poll_message_set("Select a Gridshell web (make it the active object)")
            return False
        if context.mode not in ("OBJECT", "EDIT_MESH"):
            cls.poll_message_set("Switch to Object Mode or Edit Mode")
            return False
        return poll_workable(cls, obj)

    def _start(self, context):
        """Leave Edit Mode (the edits reach the mesh data, and our result the
        edit mesh, through Object Mode) and make the job; None after a report."""
        self._edit = context.mode == "EDIT_MESH"
        obj = context.active_object
        self._web_key = runner.object_key(obj) if obj is not None else None
        self._web_name = obj.name if obj is not None else None
        if self._edit:
            bpy.ops.object.mode_set(mode="OBJECT")
        try:
            return make_resolve_edits_job(context, self.iterations, from_edit_mode=self._edit)
        except NothingMoved as exc:
            self.report({"WARNING"}, str(exc))
        except Exception as exc:  # noqa: BLE001 - the mesh keeps the user's edits untouched
            self.report({"ERROR"}, "Re-solve Keeping Edits: " + error_line(exc))
        self._back_to_edit(context)
        return None

    def _back_to_edit(self, context):
        """Back to Edit Mode on the web (not on whatever the user made active
        meanwhile), if the operator started there."""
        if getattr(self, "_edit", False) and self._web_key is not None:
            obj = runner.find_object(self._web_key, self._web_name)
            if obj is not None and obj.mode == "OBJECT" and obj == context.view_layer.objects.active:
                with context.temp_override(active_object=obj, object=obj):
                    bpy.ops.object.mode_set(mode="EDIT")

    def execute(self, context):
        job = self._start(context)
        if job is None:
            return {"CANCELLED"}
        try:
            return runner.run_sync(self, context, job)
        finally:
            self._back_to_edit(context)

    def invoke(self, context, event):
        job = self._start(context)
        if job is None:
            return {"CANCELLED"}
        if context.window is None:
            try:
                return runner.run_sync(self, context, job)
            finally:
                self._back_to_edit(context)
        return runner.start_modal(self, context, job)

    def modal(self, context, event):
        result = runner.modal_event(self, context, event)
        if "RUNNING_MODAL" not in result and "PASS_THROUGH" not in result:
            self._back_to_edit(context)
        return result
