# SPDX-License-Identifier: GPL-3.0-or-later
"""The Gridshell tab of the 3D View sidebar: settings for a new web."""
import textwrap

import bpy


def scipy_problem():
    """The root package's SCIPY_PROBLEM, read at draw time (register() sets it)."""
    from .. import SCIPY_PROBLEM

    return SCIPY_PROBLEM


def draw_message(layout, text: str, icon: str = "NONE", width: int = 40) -> None:
    """Labels do not wrap: split a long message over several lines."""
    for i, line in enumerate(textwrap.wrap(text, width) or [""]):
        layout.label(text=line, icon=icon if i == 0 else "BLANK1")


def input_warnings(context):
    from ..operators import checks

    return checks.input_warnings(context)


class GridshellPanel:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Gridshell"

    @classmethod
    def poll(cls, context):
        return scipy_problem() is None


class GRIDSHELL_PT_main(bpy.types.Panel):
    bl_idname = "GRIDSHELL_PT_main"
    bl_label = "Gridshell Webs"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Gridshell"

    def draw(self, context):
        layout = self.layout
        problem = scipy_problem()
        if problem:
            col = layout.column()
            col.alert = True
            draw_message(col, problem, icon="ERROR")
            return
        gs = context.scene.gridshell
        layout.label(text="New Web", icon="MESH_GRID")
        row = layout.row()
        row.prop(gs, "kind", expand=True)
        col = layout.column(align=True)
        col.prop(gs, "curve")
        col.prop(gs, "curve2")
        col.prop(gs, "guide")
        col = layout.column(align=True)
        col.prop(gs, "cols")
        col.prop(gs, "rows")
        layout.row().prop(gs, "faces", expand=True)
        warnings = input_warnings(context)
        if warnings:
            box = layout.box()
            box.alert = True
            for w in warnings:
                draw_message(box, w, icon="ERROR")
        row = layout.row()
        row.scale_y = 1.4
        row.operator("gridshell.build_web", icon="MOD_LATTICE")
        row = layout.row(align=True)
        row.menu("GRIDSHELL_MT_presets", text=bpy.types.GRIDSHELL_MT_presets.bl_label)
        row.operator("gridshell.preset_add", text="", icon="ADD")
        row.operator("gridshell.preset_add", text="", icon="REMOVE").remove_active = True
        row = layout.row(align=True)
        row.operator("gridshell.load_design", text="Load Design", icon="FILEBROWSER")
        row.operator("gridshell.save_design", text="Save Design", icon="FILE_TICK")


class GRIDSHELL_PT_first_strip(GridshellPanel, bpy.types.Panel):
    bl_idname = "GRIDSHELL_PT_first_strip"
    bl_label = "First Strip"
    bl_parent_id = "GRIDSHELL_PT_main"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        gs = context.scene.gridshell
        col = self.layout.column(align=True)
        col.prop(gs, "flip_side")
        col.prop(gs, "width_start")
        col.prop(gs, "width_end")
        col.prop(gs, "tilt_start")
        col.prop(gs, "tilt_end")


class GRIDSHELL_PT_solver(GridshellPanel, bpy.types.Panel):
    bl_idname = "GRIDSHELL_PT_solver"
    bl_label = "Solver"
    bl_parent_id = "GRIDSHELL_PT_main"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        gs = context.scene.gridshell
        col = self.layout.column(align=True)
        col.prop(gs, "iterations")
        col.prop(gs, "tolerance")
        col = self.layout.column(align=True)
        col.prop(gs, "lambda_fair")
        col.prop(gs, "lambda_appro")
        col.prop(gs, "lambda_guide")
