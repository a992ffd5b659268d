# SPDX-License-Identifier: GPL-3.0-or-later
"""Fabrication: cut-file settings of the active web, its buttons and the last report."""
import bpy

from .main import GridshellPanel, draw_message
from .web import active_web


def draw_settings(layout, pg) -> None:
    """The web's fabrication settings (the panel and the file browser)."""
    col = layout.column(align=True)
    col.prop(pg, "every")
    row = col.row(align=True)
    row.prop(pg, "auto_width", text="", icon="AUTO")
    sub = row.row(align=True)
    sub.enabled = not pg.auto_width
    sub.prop(pg, "width")
    row = col.row(align=True)
    row.prop(pg, "auto_thickness", text="", icon="AUTO")
    sub = row.row(align=True)
    sub.enabled = not pg.auto_thickness
    sub.prop(pg, "thickness")
    col = layout.column(align=True)
    col.prop(pg, "use_material")
    sub = col.column(align=True)
    sub.enabled = pg.use_material
    sub.prop(pg, "youngs_modulus")
    sub.prop(pg, "allowable_stress")
    layout.prop(pg, "shift")
    layout.prop(pg, "trim")


def length_text(value: float, context=None) -> str:
    """A length in scene units as the scene shows lengths (unit system and
    Unit Scale: "40.78 m", "5.93 cm", 133.8'); a plain number with no unit
    system."""
    scene = getattr(context or bpy.context, "scene", None)
    us = getattr(scene, "unit_settings", None)
    if us is None or us.system == "NONE":
        return f"{value:.4g}"
    try:
        return bpy.utils.units.to_string(us.system, "LENGTH", value * us.scale_length, precision=4,
                                         split_unit=us.use_separate).strip()
    except Exception:  # noqa: BLE001 - a label must draw
        return f"{value:.4g}"


def draw_summary(layout, pg, context=None) -> None:
    box = layout.box()
    if not pg.has_report:
        box.label(text="No fabrication report yet", icon="INFO")
        return
    box.label(text=f"{pg.slats} slats ({pg.family_counts}), {pg.nodes} nodes", icon="MOD_WIREFRAME")
    box.label(text=f"Total length {length_text(pg.total_length, context)}, "
                   f"width {length_text(pg.used_width, context)}")
    if pg.worst_deviation_slat:
        box.label(text=f"Worst deviation {length_text(pg.worst_deviation, context)} "
                       f"({100 * pg.worst_deviation_fraction:.2g}% of width), {pg.worst_deviation_slat}")
    if pg.has_stress:
        box.label(text=f"Worst stress {pg.worst_stress:.3g} MPa, {pg.worst_stress_slat}")
        if pg.failures:
            col = box.column()
            col.alert = True
            draw_message(col, f"{pg.failures} slats over the allowable stress: {pg.failure_ids}",
                         icon="ERROR")
        else:
            box.label(text="All slats within the allowable stress", icon="CHECKMARK")
    else:
        box.label(text="No material: stress not checked")
    if pg.flipped_faces or pg.intersecting_pairs:
        col = box.column()
        col.alert = True
        col.label(text=f"{pg.flipped_faces} flipped faces, {pg.intersecting_pairs} "
                       "self-intersecting pairs", icon="ERROR")
    else:
        box.label(text="No flipped or self-intersecting faces", icon="CHECKMARK")
    if pg.slat_collisions:
        col = box.column()
        col.alert = True
        col.label(text=f"{pg.slat_collisions} pairs of slats collide away from their nodes",
                  icon="ERROR")
    draw_message(box, pg.report_source, icon="FILE_FOLDER" if pg.report_source.startswith("exported")
                 else "OUTLINER_COLLECTION")


class GRIDSHELL_PT_fabrication(GridshellPanel, bpy.types.Panel):
    bl_idname = "GRIDSHELL_PT_fabrication"
    bl_label = "Fabrication"
    bl_parent_id = "GRIDSHELL_PT_web"
    bl_options = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context):
        return super().poll(context) and active_web(context) is not None

    def draw(self, context):
        obj = active_web(context)
        pg = obj.gridshell.fabrication
        layout = self.layout
        draw_settings(layout, pg)
        row = layout.row(align=True)
        row.operator("gridshell.fabrication_trim", text="Trim from Selection", icon="SELECT_SET")
        row.operator("gridshell.fabrication_trim", text="", icon="X").clear = True
        col = layout.column(align=True)
        col.operator("gridshell.show_flat_slats", icon="MESH_GRID")
        col.operator("gridshell.export_fabrication", icon="EXPORT")
        col.operator("gridshell.select_offending_faces", icon="ERROR")
        draw_summary(layout, pg, context)
