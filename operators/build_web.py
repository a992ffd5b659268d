# SPDX-License-Identifier: GPL-3.0-or-later
"""Build Web: a new web object from the settings in ``scene.gridshell``."""
from __future__ import annotations

import numpy as np

import bpy

from ..solver import design as DS
from ..solver import meshcheck as MC
from ..solver.errors import InputError
from . import checks, readers, runner, webmesh, webstate
from .base import SolverOperator

#: Settings saved by operator presets (scene.gridshell, not the object pointers).
PRESET_KEYS = ("kind", "cols", "rows", "iterations", "tolerance", "lambda_fair", "lambda_appro",
               "lambda_guide", "flip_side", "width_start", "width_end", "tilt_start", "tilt_end",
               "faces")


def f32(x: float) -> float:
    """The shortest decimal that is the same single-precision number: Blender
    keeps float properties in float32, so 0.002 reads back as
    0.0020000000949949026; a design file should say 0.002."""
    return float(str(np.float32(x)))


def design_from_settings(gs) -> dict:
    """The design dict (command-line keys) of the settings, without inputs.
    Weights at the solver's default are left out (not given), as the command
    line does when their flags are absent."""
    w, given = webstate.weights_and_given(gs)
    d = {"kind": gs.kind, "cols": gs.cols, "rows": gs.rows, "iterations": gs.iterations,
         "tolerance": f32(gs.tolerance), "flip-side": bool(gs.flip_side),
         "width-start": f32(gs.width_start), "width-end": f32(gs.width_end),
         "tilt-start": f32(gs.tilt_start), "tilt-end": f32(gs.tilt_end)}
    for attr in ("fair", "appro", "guide"):
        if attr in given:
            d[f"lambda-{attr}"] = f32(getattr(w, attr))
    return d


def source_object(context):
    gs = context.scene.gridshell
    src = gs.curve if gs.curve is not None else getattr(context, "active_object", None)
    if src is None:
        raise InputError(NO_CURVE)
    return src


NO_CURVE = "no curve: set Curve in the Gridshell panel or make a curve the active object"


def gather_inputs(context):
    """(design dict with input arrays, object names, notes, source object).
    Reads Blender data only; raises InputError for bad input."""
    gs = context.scene.gridshell
    dg = context.evaluated_depsgraph_get()
    src = source_object(context)
    d = design_from_settings(gs)
    names, notes = {}, []
    if src.type == "MESH" and gs.curve is None:
        if webstate.is_web(src):
            P = readers.to_world(webstate.load_session(src).P.reshape(-1, 3),
                                 readers.world_matrix(src)).reshape(-1, src.gridshell.cols, 3)
        else:
            P = readers.read_grid(src)
        # Always the "web" key: design.build_session's strip check does not take
        # arrays; for 2 rows both keys mean the same (approximate the strip).
        d["web"] = P
        d.pop("cols")
        names["web"] = src.name
        if gs.curve2 is not None:
            notes.append("the second curve is ignored when building from a mesh")
    else:
        X, more = readers.read_curve(src, dg, "first curve V_0")
        notes += more
        d["curve"] = X
        names["curve"] = src.name
        if gs.curve2 is not None:
            X2, more = readers.read_curve(gs.curve2, dg, "second curve V_1")
            from ..solver import curves as CV
            d["curve2"] = CV.resample(X2, gs.cols)
            names["curve2"] = gs.curve2.name
            notes += more
    if gs.guide is not None:
        G, more = readers.read_curve(gs.guide, dg, "guide curve")
        d["guide"] = G
        names["guide"] = gs.guide.name
        notes += more
    return d, names, notes, src


def make_build_job(context, faces=None):
    """Check the inputs, create the web object (first strip or input web) and
    return the Job that grows and polishes it. Raises InputError before
    creating anything when the input is bad."""
    gs = context.scene.gridshell
    faces = faces or gs.faces
    design, names, notes, src = gather_inputs(context)
    d = DS.normalize(design)
    session, info = DS.build_session(d)
    m0 = session.shape[0]
    grow = d["rows"] - m0
    if grow < 0:
        raise InputError(f"rows {d['rows']} is fewer than the {m0} rows '{src.name}' already has")
    obj = webmesh.new_web_object(context, f"{src.name} Web", session.P, faces)
    pg = obj.gridshell
    pg.is_web = True
    pg.kind = session.kind
    pg.faces = faces
    pg.source = src.name
    pg.design = webstate.design_json(d, names)
    pg.guide_object, pg.guide_linked = gs.guide, gs.guide is not None
    pg.iterations, pg.tolerance = d["iterations"], d["tolerance"]
    pg.lambda_fair, pg.lambda_appro, pg.lambda_guide = gs.lambda_fair, gs.lambda_appro, gs.lambda_guide
    pg.warning = webstate.WARNING_SEP.join(notes)
    webstate.store(obj, session, reset=True)

    def steps():
        yield from session.grow_steps(grow)
        if d["iterations"] > 0:
            yield ("phase", "polishing")
            for rec in DS.polish(session, setup_marker=True):
                yield ("setup", 0) if rec is None else ("iteration", rec)
        if info.get("reversed"):
            notes.append("Note: V_0 was reversed so the guide leans with its column")

    def finish(ctx, job):
        o = job.obj()
        webstate.store(o, session, reset=True)
        webstate.evaluate_and_show(o, session, job.seconds)
        try:
            gw = checks.guide_warning(session.P, session.kind, session.guide)
        except Exception:  # noqa: BLE001 - a check must not lose the web
            gw = ""
        if gw:
            notes.append(gw)
        flat = MC.flat_web_note(session.P, session.kind)
        if flat:
            notes.append("Note: " + flat[len("note: "):])
        own = [p for p in webstate.warning_parts(o.gridshell) if p.startswith(webstate.OWN_WARNINGS)]
        o.gridshell.warning = webstate.WARNING_SEP.join(notes + own)
        webmesh.select_only(ctx, o)
        job.finish_message = "built " + webstate.summary(o)
        for note in notes:
            job.finish_message += "; " + (note[0].lower() + note[1:] if note.lower().startswith("note:")
                                          else f"note: {note}")
        if session.stopped:
            job.finish_message += f"; {session.stopped}"
            job.finish_level = "WARNING"

    def fail(ctx, job):
        o = job.obj()
        if o is not None:
            webmesh.remove_object(o)

    return runner.Job(obj, session, steps(), total=max(grow, 1), unit="row",
                      label="Build Web", faces=faces, finish=finish, fail=fail)


class GRIDSHELL_OT_build_web(SolverOperator, bpy.types.Operator):
    """Build a web from the curve (or strip/web mesh) and settings in the Gridshell panel"""

    bl_idname = "gridshell.build_web"
    bl_label = "Build Web"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if context.mode != "OBJECT":
            cls.poll_message_set("Switch to Object Mode")
            return False
        gs = context.scene.gridshell
        active = getattr(context, "active_object", None)
        if gs.curve is None and (active is None or active.type not in ("CURVE", "MESH")):
            # greyed with the fix instead of failing when pressed
            cls.poll_message_set("Set Curve in the Gridshell panel, or make a curve the active object")
            return False
        return True

    def make_job(self, context):
        return make_build_job(context)
