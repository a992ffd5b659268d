# SPDX-License-Identifier: GPL-3.0-or-later
"""Interactive design of the active web (issue 4): dragging, isometric
editing and Polish, Re-solve Keeping Edits, guide steering."""
import bpy

from .main import GridshellPanel, draw_message
from .web import active_web


class GRIDSHELL_PT_design(GridshellPanel, bpy.types.Panel):
    bl_idname = "GRIDSHELL_PT_design"
    bl_label = "Design"
    bl_parent_id = "GRIDSHELL_PT_web"

    @classmethod
    def poll(cls, context):  # as its parent: its draw needs an active web
        return super().poll(context) and active_web(context) is not None

    def draw(self, context):
        obj = active_web(context)
        pg = obj.gridshell
        gs = context.scene.gridshell
        layout = self.layout

        col = layout.column(align=True)
        # the drag needs the viewport's mouse: the button activates the tool
        op = col.operator("wm.tool_set_by_id", text="Drag Web Vertex", icon="VIEW_PAN")
        op.name = "gridshell.drag_vertex_tool"
        pins = obj.get("gridshell_pins")
        if pins is not None and len(pins):
            col.label(text=f"{len(pins)} pinned vertices (Shift-click to unpin)", icon="PINNED")
        row = layout.row(align=True)
        sub = row.row(align=True)
        sub.active = pg.kind == "GGG"
        sub.prop(gs, "isometric")
        row.operator("gridshell.polish", icon="SHADERFX")
        if gs.isometric and pg.kind != "GGG":
            draw_message(layout, "Isometric editing is for GGG webs", icon="INFO")
        layout.operator("gridshell.resolve_edits", icon="EDITMODE_HLT")

        st = obj.get("gridshell_state")
        if st is not None and "guide_points" in st:
            box = layout.box()
            box.label(text="Guide Curve", icon="CURVE_DATA")
            box.prop(gs, "live_guide")
            col = box.column(align=True)
            col.prop(gs, "guide_angle")
            col.prop(gs, "guide_rotation")
            from ..operators.props import alignment_differs  # lazily: panels load without the solver

            if alignment_differs(pg, gs):
                # the sliders are the scene's: set for another web, they are not this one's
                draw_message(box, f"This web's guide follows {pg.guide_angle_used:g}° and "
                                  f"{pg.guide_rotation_used:g}°: Re-solve aligns it with these",
                             icon="INFO")
            box.operator("gridshell.resolve", icon="FILE_REFRESH")
