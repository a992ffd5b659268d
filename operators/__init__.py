# SPDX-License-Identifier: GPL-3.0-or-later
"""Operators: thin glue between Blender data and ``solver`` (see README.md)."""
import bpy

#: Operator classes, registered in this order and unregistered in reverse.
classes = ()


def register() -> None:
    for cls in classes:
        bpy.utils.register_class(cls)


def unregister() -> None:
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
