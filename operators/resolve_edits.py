# SPDX-License-Identifier: GPL-3.0-or-later
"""Re-solve Keeping Edits: vertices the user moved with Blender's own tools
(G, proportional editing, snapping in Edit Mode) become point targets of one
solver drag step (:func:`solver.drag.drag_step`); the rest of the web follows."""
from __future__ import annotations

import time

import numpy as np

import bpy
from bpy.props import IntProperty

from ..solver import drag as DR
from ..solver.errors import InputError
from . import runner, webmesh, webstate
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


class GRIDSHELL_OT_resolve_edits(bpy.types.Operator):
    """Re-solve the active web treating the vertices moved in Edit Mode (G, proportional editing, snapping) as targets"""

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
        if runner.is_running(obj):
            cls.poll_message_set("The solver is working on this web")
            return False
        return True

    def execute(self, context):
        obj = context.active_object
        edit = context.mode == "EDIT_MESH"
        if edit:  # the edits reach the mesh data, and our result the edit mesh, via Object Mode
            bpy.ops.object.mode_set(mode="OBJECT")
        try:
            return self._run(context, obj)
        finally:
            if edit:
                bpy.ops.object.mode_set(mode="EDIT")

    def _run(self, context, obj):
        t0 = time.perf_counter()
        try:
            ids, pos = moved_vertices(obj)
            if ids.size == 0:
                self.report({"WARNING"}, "Re-solve Keeping Edits: no vertex was moved since the last "
                                         "solve (move some in Edit Mode first)")
                return {"CANCELLED"}
            session = webstate.load_session(obj)  # starts from the edited mesh
            pins = [p for p in load_pins(obj) if p not in set(ids.tolist())]
            DR.drag_step(session, pins, (ids, pos), iterations=self.iterations)
            if not np.all(np.isfinite(session.P)):
                raise InputError("the solver produced non-finite coordinates; nothing was kept")
        except Exception as exc:  # noqa: BLE001 - the mesh keeps the user's edits untouched
            self.report({"ERROR"}, "Re-solve Keeping Edits: " + error_line(exc))
            return {"CANCELLED"}
        keep_edits(session, ids, pos)
        session.status = "edits kept"
        webmesh.write_coords(obj.data, session.P)
        webstate.store(obj, session, reset=False)
        webstate.evaluate_and_show(obj, None, time.perf_counter() - t0)
        obj.gridshell.status = "edits kept"
        d = float(np.linalg.norm(session.P.reshape(-1, 3)[ids] - pos, axis=1).max())
        self.report({"INFO"}, f"{ids.size} moved vertices kept as targets (within {d:.3g}): "
                              + webstate.summary(obj))
        return {"FINISHED"}
