# SPDX-License-Identifier: GPL-3.0-or-later
"""Trim from Selection: the fabrication trim picked on the web (paper Fig. 28).

The selected web vertices (Edit Mode or Object Mode) give the trim
``V:rlo:rhi,U:clo:chi,W:wlo:whi``: the ranges of their rows r, columns c and
diagonals c - r (vertex i = r * cols + c), i.e. the smallest trim keeping
every selected vertex. Only the web's Fabrication settings change.
"""
from __future__ import annotations

import numpy as np

import bpy
from bpy.props import BoolProperty

from . import fabrication_common as FC
from . import runner, webstate
from .base import active_web


def trim_of_selection(sel: np.ndarray, m: int, n: int) -> str:
    idx = np.nonzero(sel)[0]
    r, c = np.divmod(idx, n)
    w = c - r
    return f"V:{r.min()}:{r.max()},U:{c.min()}:{c.max()},W:{w.min()}:{w.max()}"


class GRIDSHELL_OT_fabrication_trim(bpy.types.Operator):
    """Set the fabrication trim to the rows, columns and diagonals of the selected web vertices (or clear it)"""

    bl_idname = "gridshell.fabrication_trim"
    bl_label = "Trim from Selection"
    bl_options = {"REGISTER", "UNDO"}

    clear: BoolProperty(name="Clear", default=False, options={"SKIP_SAVE"},
                        description="Remove the trim instead")

    @classmethod
    def poll(cls, context):
        web = active_web(context)
        if web is None:
            cls.poll_message_set("Select a Gridshell web (make it the active object)")
            return False
        if context.mode not in ("OBJECT", "EDIT_MESH"):
            cls.poll_message_set("Switch to Object Mode or Edit Mode")
            return False
        linked = webstate.linked_from(web)
        if linked:  # its settings cannot be saved (the other web operators refuse alike)
            cls.poll_message_set(f"The web is linked from {linked}: make it local to work on it")
            return False
        if runner.is_running(web):
            cls.poll_message_set("The solver is working on this web (Esc stops it)")
            return False
        return True

    def execute(self, context):
        web = active_web(context)
        if web is None:  # a script without an active web (the poll stops the UI)
            self.report({"ERROR"}, webstate.NO_ACTIVE_WEB)
            return {"CANCELLED"}
        linked = webstate.linked_from(web)
        if linked:  # a script bypasses the poll
            self.report({"ERROR"}, f"web '{web.name}' is linked from {linked}: make it local first "
                                   "(Object > Relations > Make Local) to change its settings")
            return {"CANCELLED"}
        pg = FC.settings(web)
        if self.clear:
            pg.trim = ""
            self.report({"INFO"}, f"'{web.name}': no fabrication trim")
            return {"FINISHED"}
        if web.mode == "EDIT":
            web.update_from_editmode()
        me = web.data
        m, n = web.gridshell.rows, web.gridshell.cols
        if len(me.vertices) != m * n:
            self.report({"ERROR"}, f"Web '{web.name}' has {len(me.vertices)} vertices, not "
                                   f"rows × cols = {m} × {n}: its topology was edited")
            return {"CANCELLED"}
        sel = np.zeros(len(me.vertices), dtype=bool)
        me.vertices.foreach_get("select", sel)
        if sel.sum() < 2:
            self.report({"ERROR"}, "Select at least two web vertices spanning the part to keep")
            return {"CANCELLED"}
        pg.trim = trim_of_selection(sel, m, n)
        self.report({"INFO"}, f"'{web.name}': fabrication trim {pg.trim}")
        return {"FINISHED"}
