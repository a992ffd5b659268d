# SPDX-License-Identifier: GPL-3.0-or-later
"""What the solver operators share: polls, execute/invoke/modal around a Job."""
from __future__ import annotations

from . import runner, webmesh, webstate
from .runner import error_line


def active_web(context):
    obj = getattr(context, "active_object", None)
    return obj if webstate.is_web(obj) else None


def poll_active_web(cls, context, read_only: bool = False) -> bool:
    """An active web in Object Mode that can be worked on (:func:`poll_workable`);
    ``read_only``: an operator that only reads the web (an export) also
    takes a web linked from a library."""
    obj = active_web(context)
    if obj is None:
        cls.poll_message_set("Select a Gridshell web (make it the active object)")
        return False
    if context.mode != "OBJECT":
        cls.poll_message_set("Switch to Object Mode")
        return False
    if read_only:
        if runner.is_running(obj):
            cls.poll_message_set("The solver is working on this web (Esc stops it)")
            return False
        return True
    return poll_workable(cls, obj)


def poll_workable(cls, obj) -> bool:
    """The web can be worked on now: local (not linked from a library) and
    no solver job running on it; else False with the poll message."""
    linked = webstate.linked_from(obj)
    if linked:
        cls.poll_message_set(f"The web is linked from {linked}: make it local to work on it")
        return False
    if runner.is_running(obj):
        cls.poll_message_set("The solver is working on this web (Esc stops it)")
        return False
    return True


def restore_start(context, job) -> None:
    """Fail callback of jobs on an existing web: show the web as it was
    (not while the web is in Edit Mode, whose exit rewrites the mesh)."""
    obj = job.obj()
    if obj is not None and obj.mode == "OBJECT":
        webmesh.show_web(obj.data, job.P0, obj.gridshell.faces)


class SolverOperator:
    """Mixin: ``make_job(context)`` returns a :class:`runner.Job` (or raises
    InputError before changing anything); execute runs it synchronously,
    invoke modally with a timer (see ``runner``)."""

    def _job_or_report(self, context):
        try:
            return self.make_job(context)
        except Exception as exc:  # noqa: BLE001 - bad input: one line, nothing created
            self.report({"ERROR"}, error_line(exc))
            return None

    def execute(self, context):
        job = self._job_or_report(context)
        if job is None:
            return {"CANCELLED"}
        return runner.run_sync(self, context, job)

    def invoke(self, context, event):
        job = self._job_or_report(context)
        if job is None:
            return {"CANCELLED"}
        if context.window is None:
            return runner.run_sync(self, context, job)
        return runner.start_modal(self, context, job)

    def modal(self, context, event):
        return runner.modal_event(self, context, event)
