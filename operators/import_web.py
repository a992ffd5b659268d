# SPDX-License-Identifier: GPL-3.0-or-later
"""Import Web OBJ: the solver's web OBJ layout exactly (order and coordinates
as they are, no axis conversion), as a new web object."""
from __future__ import annotations

import os
import time

import bpy
from bpy.props import EnumProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from ..solver import curves as CV
from ..solver import design as DS
from ..solver import objio
from ..solver import web as W
from ..solver.errors import InputError
from . import webmesh, webstate
from .props import KIND_ITEMS
from .runner import error_line


def import_web(context, filepath, cols=None, kind=None, faces=None, notes=None):
    """Read ``filepath`` and make a web object; returns it. InputError on a bad
    file (nothing is created then). A web whose W runs on the mirrored
    diagonal (r, c) -> (r+1, c-1), as the paper's AGG.obj, has its rows
    reversed into the main orientation every operator assumes (optimizing
    it as it was would pull it towards the wrong diagonal); ``notes`` (a
    list) gets a line saying so."""
    gs = context.scene.gridshell
    P, header = objio.read_web_obj(filepath, cols=cols, kind=kind)
    kind = header["kind"] or kind
    if kind is None:
        why = ("no gridshell-web header" if header.get("rows") is None
               else "its gridshell-web header names no kind=")
        raise InputError(f"'{os.path.basename(filepath)}' does not say which kind of web it "
                         f"is ({why}): choose GGG, AGG or AAG as Type")
    base = os.path.basename(filepath)
    m, n = P.shape[:2]
    if m < 2 or n < 4:  # named in the dialog's terms, not as an array shape
        said = (f"its header says {m} × {n}" if header.get("rows") is not None
                else f"Columns {n} makes it {m} × {n}")
        raise InputError(f"'{base}': {said} (rows × columns), but a web or strip has at least 2 "
                         "rows of 4 vertices" + ("" if header.get("rows") is not None
                                                 else ": check Columns, the length of one row"))
    CV.check_web(P, name=f"'{base}'")
    P, diagonal = DS.orient_web(P, W.check_kind(kind), "auto", header)  # a 2-row strip: main
    if diagonal == "mirrored" and notes is not None:
        notes.append(f"Note: W runs on the mirrored diagonal in '{base}': its rows were reversed, "
                     f"so column c of the file is column {P.shape[1] - 1} - c of the web")
    d = DS.normalize({"kind": kind, "web": P, "rows": P.shape[0], "diagonal": "main",
                      "iterations": gs.iterations, "tolerance": gs.tolerance})
    session, _ = DS.build_session(d)
    faces = faces or gs.faces
    name = os.path.splitext(os.path.basename(filepath))[0] or "Web"
    obj = webmesh.new_web_object(context, name, session.P, faces)
    try:
        pg = obj.gridshell
        pg.is_web = True
        pg.kind = session.kind
        pg.faces = faces
        pg.source = os.path.basename(filepath)
        pg.design = webstate.design_json(d, {"web": filepath})
        pg.iterations, pg.tolerance = gs.iterations, gs.tolerance
        pg.lambda_fair, pg.lambda_appro, pg.lambda_guide = gs.lambda_fair, gs.lambda_appro, gs.lambda_guide
        webstate.store(obj, session, reset=True)
    except Exception:
        webmesh.remove_object(obj)  # half made: ours, so it goes (nothing of the user's)
        raise
    return obj


class GRIDSHELL_OT_import_web(bpy.types.Operator, ImportHelper):
    """Import a web OBJ as written by the solver (vertex order and coordinates as they are)"""

    bl_idname = "gridshell.import_web"
    bl_label = "Import Web OBJ"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ".obj"
    filter_glob: StringProperty(default="*.obj", options={"HIDDEN"})
    cols: IntProperty(name="Columns", default=0, min=0,
                      description="Row length for files without a gridshell-web header (0: from the header)")
    kind: EnumProperty(name="Type", items=(("FILE", "From File", "The kind in the file's header"),)
                       + KIND_ITEMS, default="FILE",
                       description="Web kind (needed for files without a gridshell-web header)")

    def execute(self, context):
        t0 = time.perf_counter()
        notes = []
        obj = None
        try:
            obj = import_web(context, self.filepath, cols=self.cols or None,
                             kind=None if self.kind == "FILE" else self.kind, notes=notes)
            webstate.evaluate_and_show(obj, None, time.perf_counter() - t0)
        except Exception as exc:  # noqa: BLE001
            if obj is not None:  # half made: ours, so it goes (nothing of the user's)
                webmesh.remove_object(obj)
            self.report({"ERROR"}, error_line(exc))
            return {"CANCELLED"}
        for line in notes:
            self.report({"INFO"}, line)
        self.report({"INFO"}, f"Imported {webstate.summary(obj)} from {self.filepath}")
        return {"FINISHED"}


def menu_func(self, context):
    self.layout.operator(GRIDSHELL_OT_import_web.bl_idname, text="Gridshell Web (.obj)")
