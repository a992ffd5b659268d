# SPDX-License-Identifier: GPL-3.0-or-later
"""Polish: return an isometrically edited GGG web to an accurate GGG web
(paper Fig. 13 c-d) and report how far polishing moved it."""
from __future__ import annotations

import time

import numpy as np

import bpy
from bpy.props import FloatProperty, IntProperty

from ..solver import iso as ISO
from . import webmesh, webstate
from .base import active_web, poll_active_web
from .runner import error_line


class GRIDSHELL_OT_polish(bpy.types.Operator):
    """Return the active GGG web to an accurate GGG web with the full energy (after isometric dragging) and report the largest displacement this caused"""

    bl_idname = "gridshell.polish"
    bl_label = "Polish"
    bl_options = {"REGISTER", "UNDO"}

    iterations: IntProperty(name="Iterations", default=ISO.POLISH_ITERATIONS, min=0, soft_max=500,
                            description="Levenberg-Marquardt iterations at most")
    tolerance: FloatProperty(name="Tolerance", default=ISO.POLISH_TOLERANCE, min=0.0, precision=8,
                             step=0.0001, description="Stop when E_c is at most this")

    @classmethod
    def poll(cls, context):
        if not poll_active_web(cls, context):
            return False
        kind = active_web(context).gridshell.kind
        if kind != "GGG":
            # isometric editing (and so Polish) is GGG only: grey the button out
            cls.poll_message_set(f"Polish follows isometric editing of GGG webs; this web is {kind} "
                                 "(use Optimize)")
            return False
        return True

    def execute(self, context):
        t0 = time.perf_counter()
        obj = active_web(context)
        try:
            session = webstate.load_session(obj)
            rep = ISO.polish(session, self.iterations, self.tolerance)
        except Exception as exc:  # noqa: BLE001 - bad input or a failed solve: web untouched
            self.report({"ERROR"}, "Polish: " + error_line(exc))
            return {"CANCELLED"}
        if not np.all(np.isfinite(session.P)):
            self.report({"ERROR"}, "Polish: the solver produced non-finite coordinates; nothing was kept")
            return {"CANCELLED"}
        webmesh.write_coords(obj.data, session.P)
        webstate.store(obj, session, reset=False)
        webstate.evaluate_and_show(obj, session, time.perf_counter() - t0)
        pg = obj.gridshell
        pg.status = (f"polished: moved at most {rep['max_displacement_rel']:.2e} of the "
                     "bounding-box diagonal")
        msg = (f"polished in {rep['iterations']} iterations: E_c {rep['E_c_before']:.3g} → "
               f"{rep['E_c']:.3g}; largest displacement {rep['max_displacement']:.4g} = "
               f"{rep['max_displacement_rel']:.3e} of the bounding-box diagonal")
        short = self.tolerance > 0 and not rep["E_c"] <= self.tolerance
        if short:  # not an accurate GGG web yet: say so, not just "polished"
            msg += (f"; E_c is still above the tolerance {self.tolerance:g}: Polish again or give "
                    "it more iterations")
            pg.status = "polish stopped above the tolerance: " + pg.status.split(": ", 1)[1]
        self.report({"WARNING"} if short else {"INFO"}, msg)
        return {"FINISHED"}
