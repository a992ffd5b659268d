# SPDX-License-Identifier: GPL-3.0-or-later
"""Object > Gridshell: the web operators in a menu of the 3D View. Blender's
F3 search lists only operators that are in a menu (the others need Developer
Extras), so without it Build Web, Propagate, Optimize and the rest could not
be searched for."""
from __future__ import annotations

import bpy


class GRIDSHELL_MT_object(bpy.types.Menu):
    bl_idname = "GRIDSHELL_MT_object"
    bl_label = "Gridshell"

    def draw(self, context):
        layout = self.layout
        layout.operator("gridshell.build_web", icon="MOD_LATTICE")
        layout.separator()
        for idname in ("gridshell.propagate", "gridshell.optimize", "gridshell.resolve",
                       "gridshell.reset", "gridshell.polish", "gridshell.resolve_edits"):
            layout.operator(idname)
        op = layout.operator("wm.tool_set_by_id", text="Drag Web Vertex", icon="VIEW_PAN")
        op.name = "gridshell.drag_vertex_tool"
        layout.separator()
        for idname in ("gridshell.extract_slats", "gridshell.show_flat_slats",
                       "gridshell.select_offending_faces", "gridshell.fabrication_trim",
                       "gridshell.export_fabrication"):
            layout.operator(idname)
        layout.separator()
        layout.operator("gridshell.import_web")
        layout.operator("gridshell.export_web")
        layout.operator("gridshell.save_design")
        layout.operator("gridshell.load_design")


def menu_func(self, context):
    self.layout.menu(GRIDSHELL_MT_object.bl_idname)
