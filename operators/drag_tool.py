# SPDX-License-Identifier: GPL-3.0-or-later
"""The Drag Web Vertex tool in the 3D View toolbar (Object Mode), so that
dragging web vertices does not fight normal click selection: with the tool
active, a click runs ``gridshell.drag_vertex`` (click-drag: drag, Shift-click:
pin/unpin, a click away from the web passes through)."""
from __future__ import annotations

import bpy


class GRIDSHELL_WT_drag_vertex(bpy.types.WorkSpaceTool):
    bl_space_type = "VIEW_3D"
    bl_context_mode = "OBJECT"
    bl_idname = "gridshell.drag_vertex_tool"
    bl_label = "Drag Web Vertex"
    bl_description = ("Drag a vertex of the active Gridshell web; the web re-solves live.\n"
                      "Shift-click: pin or unpin a vertex. Right click or Esc: cancel")
    bl_icon = "ops.transform.translate"
    bl_widget = None
    bl_keymap = (
        ("gridshell.drag_vertex", {"type": "LEFTMOUSE", "value": "PRESS"}, None),
        ("gridshell.drag_vertex", {"type": "LEFTMOUSE", "value": "PRESS", "shift": True}, None),
    )

    def draw_settings(context, layout, tool):
        gs = context.scene.gridshell
        layout.prop(gs, "isometric")
        props = tool.operator_properties("gridshell.drag_vertex")
        layout.prop(props, "approximate")
        layout.prop(props, "iterations")


_registered = []


def register() -> None:
    try:
        bpy.utils.register_tool(GRIDSHELL_WT_drag_vertex, after={"builtin.transform"},
                                separator=True, group=False)
    except Exception as exc:  # noqa: BLE001 - the operator still works without the toolbar button
        print(f"Gridshell: the Drag Web Vertex toolbar tool could not be registered ({exc})")
        return
    _registered.append(GRIDSHELL_WT_drag_vertex)


def unregister() -> None:
    while _registered:
        bpy.utils.unregister_tool(_registered.pop())
