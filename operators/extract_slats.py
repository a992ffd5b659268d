# SPDX-License-Identifier: GPL-3.0-or-later
"""Extract Slats: one mesh object per family in a collection "<web> Slats"."""
from __future__ import annotations

import numpy as np

import bpy
from bpy.props import FloatProperty, IntProperty

from ..solver import fabricate as FB
from ..solver import slats as SL
from ..solver import web as W
from . import webmesh
from .export_web import web_positions
from .base import active_web, poll_active_web
from .runner import error_line

#: ID property marking objects and collections this operator made.
MARK = "gridshell_slats_of"
#: ID pointer from our slat objects and collection to their web
KEY = "gridshell_slats_web"


def family_mesh(name, slats):
    """One mesh holding every slat of a family, each a separate connected
    ribbon, with the FACE INT attribute ``gridshell_slat`` (index in the
    family's list)."""
    verts = np.concatenate([s.vertices for s in slats], axis=0)
    offsets = np.cumsum([0] + [len(s.vertices) for s in slats[:-1]])
    faces = np.concatenate([s.faces + o for s, o in zip(slats, offsets)], axis=0)
    slat_of_face = np.concatenate([np.full(len(s.faces), i) for i, s in enumerate(slats)])
    me = bpy.data.meshes.new(name)
    webmesh.write_mesh(me, verts, faces)
    attr = me.attributes.new("gridshell_slat", "INT", "FACE")
    attr.data.foreach_set("value", slat_of_face.astype(np.int32))
    return me


class GRIDSHELL_OT_extract_slats(bpy.types.Operator):
    """Make slats from the active web's inner polylines: tangent slats for geodesic, upright slats standing normal to the surface for asymptotic families"""

    bl_idname = "gridshell.extract_slats"
    bl_label = "Extract Slats"
    bl_options = {"REGISTER", "UNDO"}

    every: IntProperty(name="Every", default=1, min=1, soft_max=10,
                       description="Keep every k-th polyline of each family (kept families still "
                                   "meet at nodes)")
    width: FloatProperty(name="Width", default=0.0, min=0.0, soft_max=1.0, unit="LENGTH",
                         description="Slat width in scene units (0: a quarter of V_0's mean edge "
                                     "length)")
    thickness: FloatProperty(name="Thickness", default=0.0, min=0.0, soft_max=0.1, unit="LENGTH",
                             description="Slat thickness in scene units (0: flat ribbons)")

    @classmethod
    def poll(cls, context):
        return poll_active_web(cls, context)

    def execute(self, context):
        web = active_web(context)
        try:
            # in world coordinates, as Export Fabrication cuts them: in the
            # web's own frame a scaled web (or parent) scaled the slats' width
            # and thickness too, and the preview disagreed with the cut files
            P = web_positions(web)
            width = self.width or 0.25 * W.reference_length(P[0])
            slats = SL.extract_slats(P, web.gridshell.kind, every=self.every, width=width,
                                     thickness=self.thickness)
            if not any(slats.values()):
                raise ValueError("no slats: the web has too few inner vertices")
            for fam in W.FAMILIES:  # before anything is made (an empty collection, a mesh)
                if slats[fam]:
                    webmesh.check_storable(np.concatenate([s.vertices for s in slats[fam]]),
                                           f"the mesh of the {fam} slats")
        except Exception as exc:  # noqa: BLE001
            self.report({"ERROR"}, error_line(exc))
            return {"CANCELLED"}
        overlap = overlap_warning(P, web.gridshell.kind, self.every, width)
        sparse = sparse_warning(P, self.every)
        coll = webmesh.owned_collection(context, web, f"{web.name} Slats", MARK, KEY)
        made = []
        for fam in W.FAMILIES:
            if not slats[fam]:
                continue
            name = f"{web.name} Slats {fam}"
            obj = bpy.data.objects.new(name, family_mesh(name, slats[fam]))  # world coordinates
            obj["gridshell_family"] = fam
            obj["gridshell_slat_ids"] = " ".join(s.id for s in slats[fam])
            obj["gridshell_slat_lengths"] = np.array([s.length for s in slats[fam]], dtype=np.float64)
            obj["gridshell_slat_type"] = slats[fam][0].type
            coll.objects.link(obj)
            webmesh.mark_ours(obj, KEY, MARK, web)
            made.append(f"{len(slats[fam])} {fam}")
        total = sum(s.length for f in W.FAMILIES for s in slats[f])
        self.report({"INFO"}, f"Extracted slats of '{web.name}' into '{coll.name}': "
                              f"{', '.join(made)}; total length {total:.3f}")
        # slats of an earlier run outside the collection (the user deleted
        # the collection but kept its objects): not ours to remove any more,
        # but new ones beside them (".001") were a silent surprise
        stray = [o.name for o in bpy.data.objects
                 if o.library is None and o.get(KEY) == web and coll not in o.users_collection]
        if stray:
            self.report({"INFO"}, f"Note: {len(stray)} earlier slat object{'s' if len(stray) > 1 else ''} "
                                  f"of '{web.name}' lie outside '{coll.name}' ('{stray[0]}'"
                                  f"{' ...' if len(stray) > 1 else ''}); they were left as they are")
        for warning in (overlap, sparse):
            if warning:
                self.report({"WARNING"}, warning)
        return {"FINISHED"}


def sparse_warning(P, every) -> str:
    """The warning when Every keeps fewer than two V rows or U columns
    (:func:`solver.fabricate.check_kept_lines`), else "". The slats are still
    made (a preview); Export Fabrication and Show Flat Slats refuse the same
    Every (theirs is the fabrication settings' own)."""
    m, n, _ = P.shape
    try:
        lines = SL.kept_lines(m, n, every)
    except Exception:  # noqa: BLE001 - a warning must never lose the slats
        return ""
    try:
        FB.check_kept_lines(lines, m, n, every)
    except ValueError as exc:
        return f"{exc}; Export Fabrication refuses the same Every"
    return ""


def overlap_warning(P, kind, every, width) -> str:
    """The warning when slats of this width overlap their neighbours (the
    fabrication check's spacing, :func:`solver.fabricate.slat_spacing`),
    else "". Extract Slats still makes them: they are a preview, and Export
    Fabrication refuses the width."""
    m, n, _ = P.shape
    try:
        lines = SL.kept_lines(m, n, every)
        spacing = FB.slat_spacing(P, lines, {}, every, W.geodesic_families(kind))
    except Exception:  # noqa: BLE001 - a warning must never lose the slats
        return ""
    if np.isfinite(spacing) and width >= spacing:
        return (f"slats {width:.4g} wide overlap: the tangential slats are {spacing:.4g} apart "
                "at the closest; use a smaller width or a larger Every (Export Fabrication "
                "refuses this width)")
    return ""
