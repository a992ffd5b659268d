# SPDX-License-Identifier: GPL-3.0-or-later
"""Re-solve: optimize the whole active web again with its (edited) weights."""
from __future__ import annotations

import bpy

from . import live_guide, runner, webstate
from .base import SolverOperator, active_web, poll_active_web, restore_start


def make_resolve_job(context):
    obj = active_web(context)
    session = webstate.load_session(obj)
    # the guide as its curve now is, with the panel's angle and rotation (issue 4)
    guide_note, realigned = live_guide.refresh_for_resolve(context, obj, session)

    def steps():
        # tolerance 0: optimize the total energy with the (possibly changed)
        # weights until it stalls, even when E_c is already below tolerance
        for rec in session.optimize_steps(obj.gridshell.iterations, tolerance=0.0,
                                          setup_marker=True):
            yield ("setup", 0) if rec is None else ("iteration", rec)

    def finish(ctx, job):
        o = job.obj()
        # a Re-solve stopped with Esc keeps its best state, but only a
        # finished one is the new Reset point (Esc before the first
        # iteration moved it to the unsolved web)
        webstate.store(o, session, reset=not job.cancelled)
        if realigned:  # not with a deleted guide: the stored one is kept as it was
            live_guide.record_alignment(o, ctx.scene)
        webstate.evaluate_and_show(o, session, job.seconds)
        job.finish_message = "re-solved " + webstate.summary(o)
        if job.cancelled:
            job.finish_message += "; the Reset point stays where it was"
        live_guide.set_guide_warning(o, session)
        if guide_note:
            job.finish_message += f"; note: {guide_note}"

    total = max(obj.gridshell.iterations, 1)
    return runner.Job(obj, session, steps(), total=total, unit="iteration",
                      label="Re-solve", faces=obj.gridshell.faces, finish=finish,
                      fail=restore_start)


class GRIDSHELL_OT_resolve(SolverOperator, bpy.types.Operator):
    """Optimize the whole active web again with its current weights (up to its iterations, until the energy stalls), re-reading its guide curve with Guide Angle and Rotation, and make the result the Reset point"""

    bl_idname = "gridshell.resolve"
    bl_label = "Re-solve"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return poll_active_web(cls, context)

    def make_job(self, context):
        return make_resolve_job(context)
