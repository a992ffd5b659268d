# SPDX-License-Identifier: GPL-3.0-or-later
"""The active web: its results, its solver settings and what to do next."""
import bpy

from .main import GridshellPanel, draw_message

#: Family types per kind (as solver.web.KINDS), for the labels only.
TYPES = {"GGG": "GGG", "AGG": "AGG", "AAG": "GAA"}


def active_web(context):
    obj = getattr(context, "active_object", None)
    if obj is not None and obj.type == "MESH" and obj.gridshell.is_web:
        return obj
    return None


#: The solver's stop reasons (``Solver.status``) in words; other statuses
#: ("drag", "edits kept", "growth stopped", ...) are shown as they are.
STATUS_TEXT = {
    "tolerance": "stopped at the tolerance",
    "max_iterations": "all iterations run",
    "no_progress": "no step lowers the energy",
    "rtol": "the energy settled",
    "breakdown": "the solver broke down (best state kept)",
    "callback": "stopped",
}

class GRIDSHELL_PT_web(GridshellPanel, bpy.types.Panel):
    bl_idname = "GRIDSHELL_PT_web"
    bl_label = "Active Web"

    @classmethod
    def poll(cls, context):
        return super().poll(context) and active_web(context) is not None

    def draw(self, context):
        obj = active_web(context)
        pg = obj.gridshell
        layout = self.layout
        box = layout.box()
        box.label(text=f"{obj.name}", icon="OUTLINER_OB_MESH")
        box.label(text=f"{pg.kind} web, {pg.rows} × {pg.cols} vertices, "
                        f"{'quads' if pg.faces == 'QUADS' else 'triangles'}")
        if len(obj.data.vertices) != pg.rows * pg.cols:
            col = box.column()
            col.alert = True
            draw_message(col, f"The mesh has {len(obj.data.vertices)} vertices, not "
                              f"{pg.rows} × {pg.cols}: topology edited; Reset restores it",
                         icon="ERROR")
        row = box.row()
        row.label(text=f"E_c {pg.E_c:.3g}")
        row.label(text="Converged" if pg.converged else "Not converged",
                  icon="CHECKMARK" if pg.converged else "X")
        box.label(text=f"Fairness {pg.fairness:.3g} per vertex (units²)")
        types = TYPES[pg.kind]
        for i, fam in enumerate("VUW"):
            box.label(text=f"{fam} ({types[i]}): max {pg.angle_max[i]:.3g}°, "
                           f"mean {pg.angle_mean[i]:.3g}°")
        status = STATUS_TEXT.get(pg.status, pg.status)
        box.label(text=f"{pg.seconds:.2f} s, {pg.iterations_done} iterations"
                       + (f", {status}" if status else ""), icon="TIME")
        if pg.warning:
            col = layout.column()
            from ..operators import webstate  # lazily: panels load without the solver

            for part in webstate.warning_parts(pg):
                # a note ("Note: V_0 was reversed ...") informs; it is no error
                note = part.lower().startswith("note:")
                sub = col.column()
                sub.alert = not note
                draw_message(sub, part, icon="INFO" if note else "ERROR")

        col = layout.column(align=True)
        col.prop(pg, "iterations")
        col.prop(pg, "tolerance")
        col = layout.column(align=True)
        col.prop(pg, "lambda_fair")
        col.prop(pg, "lambda_appro")
        col.prop(pg, "lambda_guide")

        row = layout.row(align=True)
        row.prop(pg, "add_rows", text="Add Rows")
        row.operator("gridshell.propagate", icon="ADD").rows = pg.add_rows
        row = layout.row(align=True)
        row.prop(pg, "add_iterations", text="Optimize Iterations")
        row.operator("gridshell.optimize", icon="PLAY").iterations = pg.add_iterations
        row = layout.row(align=True)
        row.operator("gridshell.resolve", icon="FILE_REFRESH")
        row.operator("gridshell.reset", icon="LOOP_BACK")

        space = getattr(context, "space_data", None)
        shading = getattr(space, "shading", None)
        if shading is not None and shading.type == "SOLID":
            layout.prop(shading, "color_type", text="Color")


class GRIDSHELL_PT_slats(GridshellPanel, bpy.types.Panel):
    bl_idname = "GRIDSHELL_PT_slats"
    bl_label = "Slats"
    bl_parent_id = "GRIDSHELL_PT_web"

    @classmethod
    def poll(cls, context):  # as its parent: its draw needs an active web
        return super().poll(context) and active_web(context) is not None

    def draw(self, context):
        pg = active_web(context).gridshell
        col = self.layout.column(align=True)
        col.prop(pg, "slat_every")
        col.prop(pg, "slat_width")
        col.prop(pg, "slat_thickness")
        op = self.layout.operator("gridshell.extract_slats", icon="MOD_SOLIDIFY")
        op.every, op.width, op.thickness = pg.slat_every, pg.slat_width, pg.slat_thickness
        self.layout.operator("gridshell.export_web", icon="EXPORT")
