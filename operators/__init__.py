# SPDX-License-Identifier: GPL-3.0-or-later
"""Operators: thin glue between Blender data and ``solver`` (see README.md)."""
import bpy

from . import export_web, import_web, props
from .build_web import GRIDSHELL_OT_build_web
from .design_file import (GRIDSHELL_MT_presets, GRIDSHELL_OT_load_design, GRIDSHELL_OT_preset_add,
                          GRIDSHELL_OT_save_design)
from .export_web import GRIDSHELL_OT_export_web
from .extract_slats import GRIDSHELL_OT_extract_slats
from .import_web import GRIDSHELL_OT_import_web
from .optimize import GRIDSHELL_OT_optimize
from .propagate import GRIDSHELL_OT_propagate
from .reset import GRIDSHELL_OT_reset
from .resolve import GRIDSHELL_OT_resolve
from . import drag_tool, live_guide, runner
from .drag_vertex import GRIDSHELL_OT_drag_vertex
from .polish import GRIDSHELL_OT_polish
from .resolve_edits import GRIDSHELL_OT_resolve_edits
from . import export_fabrication, fab_props
from .export_fabrication import GRIDSHELL_OT_export_fabrication
from .fabrication_trim import GRIDSHELL_OT_fabrication_trim
from .flat_slats import GRIDSHELL_OT_show_flat_slats
from .offending_faces import GRIDSHELL_OT_select_offending_faces
from . import object_menu

#: Operator (and menu) classes, registered in this order and unregistered in reverse.
classes = (
    GRIDSHELL_OT_build_web,
    GRIDSHELL_OT_propagate,
    GRIDSHELL_OT_optimize,
    GRIDSHELL_OT_resolve,
    GRIDSHELL_OT_reset,
    GRIDSHELL_OT_extract_slats,
    GRIDSHELL_OT_import_web,
    GRIDSHELL_OT_export_web,
    GRIDSHELL_OT_save_design,
    GRIDSHELL_OT_load_design,
    GRIDSHELL_OT_preset_add,
    GRIDSHELL_MT_presets,
    GRIDSHELL_OT_export_fabrication,
    GRIDSHELL_OT_show_flat_slats,
    GRIDSHELL_OT_fabrication_trim,
    GRIDSHELL_OT_select_offending_faces,
    GRIDSHELL_OT_drag_vertex,
    GRIDSHELL_OT_polish,
    GRIDSHELL_OT_resolve_edits,
    object_menu.GRIDSHELL_MT_object,
)

#: (menu, draw function) pairs: File > Import / Export.
MENUS = (
    ("TOPBAR_MT_file_import", import_web.menu_func),
    ("TOPBAR_MT_file_export", export_web.menu_func),
    ("TOPBAR_MT_file_export", export_fabrication.menu_func),
    ("VIEW3D_MT_object", object_menu.menu_func),  # Object > Gridshell (F3 finds what menus hold)
)


def register() -> None:
    props.register()
    fab_props.register()
    for cls in classes:
        bpy.utils.register_class(cls)
    live_guide.register()
    runner.register()
    drag_tool.register()
    for menu, func in MENUS:
        getattr(bpy.types, menu).append(func)


def unregister() -> None:
    drag_tool.unregister()
    runner.unregister()
    live_guide.unregister()
    for menu, func in MENUS:
        getattr(bpy.types, menu).remove(func)
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
    fab_props.unregister()
    props.unregister()
