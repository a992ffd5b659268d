# SPDX-License-Identifier: GPL-3.0-or-later
"""Reset: the active web as it was after the last Build Web or Re-solve."""
from __future__ import annotations

import time

import bpy

from . import webmesh, webstate
from .base import active_web, poll_active_web
from .runner import error_line


class GRIDSHELL_OT_reset(bpy.types.Operator):
    """Restore the active web to its state after the last Build Web, Re-solve or Import Web OBJ (rows included)"""

    bl_idname = "gridshell.reset"
    bl_label = "Reset"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return poll_active_web(cls, context)

    def execute(self, context):
        t0 = time.perf_counter()
        obj = active_web(context)
        try:
            session = webstate.load_session(obj, reset=True)
        except Exception as exc:  # noqa: BLE001
            self.report({"ERROR"}, error_line(exc))
            return {"CANCELLED"}
        m, n = session.shape
        if webmesh.has_grid(obj.data, m, n, obj.gridshell.faces):
            webmesh.write_coords(obj.data, session.P)  # the user's data stays as it is
        else:  # another size, or a topology edit to repair
            webmesh.write_geometry(obj.data, session.P, obj.gridshell.faces)
        webstate.store(obj, session, reset=False)
        webstate.evaluate_and_show(obj, None, time.perf_counter() - t0)
        obj.gridshell.status = "reset"
        self.report({"INFO"}, "Reset " + webstate.summary(obj))
        return {"FINISHED"}
