# SPDX-License-Identifier: GPL-3.0-or-later
"""Propagate: add rows to the active web in place."""
from __future__ import annotations

import bpy
from bpy.props import IntProperty

from . import runner, webstate
from .base import SolverOperator, active_web, poll_active_web, restore_start


def make_propagate_job(context, rows: int):
    obj = active_web(context)
    session = webstate.load_session(obj)
    m0 = session.shape[0]

    def finish(ctx, job):
        o = job.obj()
        webstate.store(o, session, reset=False)
        webstate.evaluate_and_show(o, session, job.seconds)
        job.finish_message = f"added {session.shape[0] - m0} rows: " + webstate.summary(o)
        if session.stopped:
            job.finish_message += f"; {session.stopped}"
            job.finish_level = "WARNING"

    return runner.Job(obj, session, session.grow_steps(rows), total=rows, unit="row",
                      label="Propagate", faces=obj.gridshell.faces, finish=finish,
                      fail=restore_start)


class GRIDSHELL_OT_propagate(SolverOperator, bpy.types.Operator):
    """Add rows to the active web, optimizing after each (Esc stops and keeps the rows so far)"""

    bl_idname = "gridshell.propagate"
    bl_label = "Propagate"
    bl_options = {"REGISTER", "UNDO"}

    rows: IntProperty(name="Rows", default=1, min=1, soft_max=100,
                      description="Rows to add to the web")

    @classmethod
    def poll(cls, context):
        return poll_active_web(cls, context)

    def make_job(self, context):
        return make_propagate_job(context, self.rows)
