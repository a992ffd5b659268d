# SPDX-License-Identifier: GPL-3.0-or-later
"""Polish: return an isometrically edited GGG web to an accurate GGG web
(paper Fig. 13 c-d) and report how far polishing moved it."""
from __future__ import annotations

import bpy
from bpy.props import FloatProperty, IntProperty

from ..solver import iso as ISO
from . import runner, webstate
from .base import SolverOperator, active_web, poll_active_web, restore_start


#: Largest angle error (degrees) a polished web may keep without a warning
#: (the level of drag_vertex.BROKEN_ANGLE, but absolute: Polish is to end accurate).
POLISH_ANGLE_LIMIT = 30.0


def make_polish_job(context, iterations: int, tolerance: float):
    """A :class:`runner.Job` polishing the active web: progress per
    iteration, Esc keeps the best state (a 100 x 100 web took 12 s)."""
    obj = active_web(context)
    session = webstate.load_session(obj)
    rep = {}
    steps = ISO.polish_steps(session, iterations, tolerance, report=rep, setup_marker=True)

    def finish(ctx, job):
        o = job.obj()
        webstate.store(o, session, reset=False)
        webstate.evaluate_and_show(o, session, job.seconds)
        pg = o.gridshell
        pg.status = (f"polished: moved at most {rep['max_displacement_rel']:.2e} of the "
                     "bounding-box diagonal")
        msg = (f"Polished in {rep['iterations']} iterations: E_c {rep['E_c_before']:.3g} → "
               f"{rep['E_c']:.3g}; largest displacement {rep['max_displacement']:.4g} = "
               f"{rep['max_displacement_rel']:.3e} of the bounding-box diagonal")
        if tolerance > 0 and not rep["E_c"] <= tolerance:
            # not an accurate GGG web yet: say so, not just "polished"
            msg += (f"; E_c is still above the tolerance {tolerance:g}: Polish again or give "
                    "it more iterations")
            pg.status = "polish stopped above the tolerance: " + pg.status.split(": ", 1)[1]
            job.finish_level = "WARNING"
        elif max(pg.angle_max) > POLISH_ANGLE_LIMIT:
            # E_c sums over the web: a corner dragged far polished to E_c 6e-6
            # and was "polished" with 39° of angle error left at one node
            msg += (f"; an angle error of {max(pg.angle_max):.3g}° remains (E_c sums over the "
                    "web): Polish again, Optimize, or undo (Ctrl+Z)")
            pg.status = "polished, with a large angle error: " + pg.status.split(": ", 1)[1]
            job.finish_level = "WARNING"
        job.finish_message = msg

    return runner.Job(obj, session, steps, total=max(iterations, 1), unit="iteration",
                      label="Polish", faces=obj.gridshell.faces, finish=finish,
                      fail=restore_start)


class GRIDSHELL_OT_polish(SolverOperator, bpy.types.Operator):
    """Return the active GGG web to an accurate GGG web with E_c (after isometric dragging) and report the largest displacement this caused (Esc stops and keeps the best state)"""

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

    def make_job(self, context):
        return make_polish_job(context, self.iterations, self.tolerance)
