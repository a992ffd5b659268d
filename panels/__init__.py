# SPDX-License-Identifier: GPL-3.0-or-later
"""Sidebar panels (see README.md)."""
import bpy

from .main import GRIDSHELL_PT_main

#: Panel classes, registered in this order (parents before children) and
#: unregistered in reverse.
classes = (GRIDSHELL_PT_main,)


def register() -> None:
    for cls in classes:
        bpy.utils.register_class(cls)


def unregister() -> None:
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
