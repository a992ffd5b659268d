# SPDX-License-Identifier: GPL-3.0-or-later
"""Export Web OBJ: the active web in the solver's web OBJ layout (no axis conversion)."""
from __future__ import annotations

import numpy as np

import bpy
from bpy.props import StringProperty
from bpy_extras.io_utils import ExportHelper

from ..solver import objio
from . import readers, webstate
from .base import active_web, poll_active_web
from .runner import error_line


def web_positions(obj) -> np.ndarray:
    """The web in world coordinates, full precision (the stored doubles while
    the mesh shows them, else the mesh's coordinates)."""
    P = webstate.load_session(obj, read_only=True).P  # a linked web exports too
    M = readers.world_matrix(obj)
    readers.check_scale(obj, M)
    if not np.array_equal(M, np.eye(4)):
        P = readers.to_world(P.reshape(-1, 3), M).reshape(P.shape)
    return P


class GRIDSHELL_OT_export_web(bpy.types.Operator, ExportHelper):
    """Export the active web as a web OBJ the solver's command line reads"""

    bl_idname = "gridshell.export_web"
    bl_label = "Export Web OBJ"
    bl_options = {"REGISTER"}

    filename_ext = ".obj"
    filter_glob: StringProperty(default="*.obj", options={"HIDDEN"})

    @classmethod
    def poll(cls, context):
        return poll_active_web(cls, context, read_only=True)

    def invoke(self, context, event):
        if not self.filepath:
            self.filepath = bpy.path.clean_name(active_web(context).name) + self.filename_ext
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        obj = active_web(context)
        try:
            P = web_positions(obj)
            objio.write_web_obj(self.filepath, P, obj.gridshell.kind)
        except Exception as exc:  # noqa: BLE001
            self.report({"ERROR"}, error_line(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Wrote {obj.gridshell.kind} web {P.shape[0]} × {P.shape[1]} "
                              f"to {self.filepath}")
        return {"FINISHED"}


def menu_func(self, context):
    self.layout.operator(GRIDSHELL_OT_export_web.bl_idname, text="Gridshell Web (.obj)")
