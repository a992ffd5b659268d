# SPDX-License-Identifier: GPL-3.0-or-later
"""Export Fabrication: the command line's five cut files for the active web.

``bpy.ops.gridshell.export_fabrication(directory=DIR)`` writes slats.csv,
nodes.csv, slats.svg, slats.dxf and report.json into DIR: the same files as
``python -m solver fabricate WEB.obj --unit-scale S --out DIR`` for the web as
Export Web OBJ writes it (world coordinates), with S the scene's Unit Scale
and the other flags from the web's Fabrication settings (or from the
operator's same-named properties when a script sets them). All files are
written or none.
"""
from __future__ import annotations

import os

import bpy
from bpy.props import BoolProperty, StringProperty

from . import fabrication_common as FC
from . import webstate
from .base import active_web, poll_active_web
from .runner import error_line


class GRIDSHELL_OT_export_fabrication(FC.FabricationOverrides, bpy.types.Operator):
    """Write the active web's cut files (slats.csv, nodes.csv, slats.svg, slats.dxf, report.json) into a directory"""

    bl_idname = "gridshell.export_fabrication"
    bl_label = "Export Fabrication"
    # UNDO: the web's settings remember the directory and the report summary
    bl_options = {"REGISTER", "UNDO"}

    directory: StringProperty(name="Directory", subtype="DIR_PATH", default="",
                              description="Directory to write the five files into (created if "
                                          "its parent exists)")
    filter_folder: BoolProperty(default=True, options={"HIDDEN", "SKIP_SAVE"})

    @classmethod
    def poll(cls, context):
        # it only reads the web: one linked from the architect's file can be cut
        return poll_active_web(cls, context, read_only=True)

    def invoke(self, context, event):
        web = active_web(context)
        if not self.directory:
            last = FC.settings(web).directory
            if last:
                self.directory = last
            elif bpy.data.filepath:
                self.directory = os.path.join(os.path.dirname(bpy.data.filepath),
                                              bpy.path.clean_name(web.name) + "_fabrication", "")
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def draw(self, context):
        web = active_web(context)
        if web is not None:
            from ..panels.fabrication import draw_settings

            draw_settings(self.layout, FC.settings(web))

    def execute(self, context):
        web = active_web(context)
        try:
            fab, P = FC.compute(context, web, FC.fabricate_params(self, web))
            texts = FC.all_texts(fab, P)  # everything built before anything is written
            out = FC.write_files(self.directory, texts)
        except Exception as exc:  # noqa: BLE001 - one line, nothing written
            self.report({"ERROR"}, error_line(exc))
            return {"CANCELLED"}
        note = ""
        if webstate.linked_from(web):
            # its settings belong to the library: the summary is not kept
            note = " (the web is linked: its panel keeps no summary)"
        else:
            pg = FC.settings(web)
            pg.directory = self.directory
            FC.store_summary(web, fab, f"exported to {out}")
        self.report({FC.report_level(fab)}, f"wrote {len(texts)} fabrication files of '{web.name}' to {out}: "
                              + FC.summary_line(fab) + note)
        return {"FINISHED"}


def menu_func(self, context):
    self.layout.operator(GRIDSHELL_OT_export_fabrication.bl_idname,
                         text="Gridshell Fabrication (cut files)")
