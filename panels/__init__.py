# SPDX-License-Identifier: GPL-3.0-or-later
"""Sidebar panels (see README.md)."""
import bpy

from .main import GRIDSHELL_PT_first_strip, GRIDSHELL_PT_main, GRIDSHELL_PT_solver
from .web import GRIDSHELL_PT_slats, GRIDSHELL_PT_web
from .design import GRIDSHELL_PT_design
from .fabrication import GRIDSHELL_PT_fabrication

#: Panel classes, registered in this order (parents before children) and
#: unregistered in reverse.
classes = (GRIDSHELL_PT_main, GRIDSHELL_PT_first_strip, GRIDSHELL_PT_solver,
           GRIDSHELL_PT_web, GRIDSHELL_PT_slats, GRIDSHELL_PT_fabrication, GRIDSHELL_PT_design)


def register() -> None:
    for cls in classes:
        bpy.utils.register_class(cls)


def unregister() -> None:
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
