# SPDX-License-Identifier: GPL-3.0-or-later
"""The Gridshell tab of the 3D View sidebar."""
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
        layout.label(text="Gridshell Webs")
