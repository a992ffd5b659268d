# SPDX-License-Identifier: GPL-3.0-or-later
"""Select Offending Faces: the web's flipped and self-intersecting faces.

Runs :func:`solver.meshcheck.check_web` on the web and selects exactly the
faces it names (a TRIS web: both triangles of each offending quad), so Edit
Mode shows them; reports how many there are. Only the selection changes.
"""
from __future__ import annotations

import numpy as np

import bpy

from ..solver import meshcheck
from . import fabrication_common as FC
from . import webstate
from .base import active_web, poll_active_web
from .runner import error_line


class GRIDSHELL_OT_select_offending_faces(bpy.types.Operator):
    """Select the active web's flipped and self-intersecting faces (the fabrication mesh check)"""

    bl_idname = "gridshell.select_offending_faces"
    bl_label = "Select Offending Faces"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return poll_active_web(cls, context)

    def execute(self, context):
        web = active_web(context)
        try:
            P = webstate.load_session(web).P
            checks = meshcheck.check_web(P)
        except Exception as exc:  # noqa: BLE001
            self.report({"ERROR"}, error_line(exc))
            return {"CANCELLED"}
        m, n = P.shape[:2]
        me = web.data
        quads = FC.offending_quads(checks)
        polys = FC.mesh_faces_of_quads(quads, m, n, web.gridshell.faces)
        psel = np.zeros(len(me.polygons), dtype=bool)
        psel[polys[polys < len(psel)]] = True
        vsel = np.zeros(len(me.vertices), dtype=bool)
        if psel.any():
            loops = np.zeros(len(me.loops), dtype=np.int32)
            me.loops.foreach_get("vertex_index", loops)
            start = np.zeros(len(me.polygons), dtype=np.int32)
            total = np.zeros(len(me.polygons), dtype=np.int32)
            me.polygons.foreach_get("loop_start", start)
            me.polygons.foreach_get("loop_total", total)
            for s, t in zip(start[psel], total[psel]):
                vsel[loops[s:s + t]] = True
        ev = np.zeros(len(me.edges) * 2, dtype=np.int32)
        me.edges.foreach_get("vertices", ev)
        ev = ev.reshape(-1, 2)
        me.vertices.foreach_set("select", vsel)
        me.edges.foreach_set("select", vsel[ev].all(axis=1) if len(ev) else np.zeros(0, bool))
        me.polygons.foreach_set("select", psel)
        me.update()
        pg = FC.settings(web)
        pg.flipped_faces = len(checks["flipped_faces"])
        pg.intersecting_pairs = len(checks["self_intersections"])
        if not len(quads):
            self.report({"INFO"}, f"'{web.name}': no flipped or self-intersecting faces")
        else:
            shown = ", ".join(str(q) for q in quads[:12].tolist()) + (", …" if len(quads) > 12 else "")
            self.report({"WARNING"}, f"'{web.name}': {pg.flipped_faces} flipped faces, "
                                     f"{pg.intersecting_pairs} self-intersecting face pairs; "
                                     f"selected quads {shown}")
        return {"FINISHED"}
