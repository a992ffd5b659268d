# SPDX-License-Identifier: GPL-3.0-or-later
"""Optimize: more solver iterations on the active web."""
from __future__ import annotations

import bpy
from bpy.props import IntProperty

from . import runner, webstate
from .base import SolverOperator, active_web, poll_active_web, restore_start


def make_optimize_job(context, iterations: int):
    obj = active_web(context)
    session = webstate.load_session(obj)

    def finish(ctx, job):
        o = job.obj()
        webstate.store(o, session, reset=False)
        webstate.evaluate_and_show(o, session, job.seconds)
        job.finish_message = (f"{session.iterations} iterations ({session.status or 'stopped'}): "
                              + webstate.summary(o))

    return runner.Job(obj, session, session.optimize_steps(iterations, setup_marker=True),
                      total=iterations,
                      unit="iteration", label="Optimize", faces=obj.gridshell.faces,
                      finish=finish, fail=restore_start)


class GRIDSHELL_OT_optimize(SolverOperator, bpy.types.Operator):
    """Run more solver iterations on the active web (Esc stops and keeps the best state)"""

    bl_idname = "gridshell.optimize"
    bl_label = "Optimize"
    bl_options = {"REGISTER", "UNDO"}

    iterations: IntProperty(name="Iterations", default=20, min=1, soft_max=1000,
                            description="Solver iterations to run at most")

    @classmethod
    def poll(cls, context):
        return poll_active_web(cls, context)

    def make_job(self, context):
        return make_optimize_job(context, self.iterations)
