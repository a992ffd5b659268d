# SPDX-License-Identifier: GPL-3.0-or-later
"""Show Flat Slats: the developed slats of the active web as flat meshes.

The cut sheet of Export Fabrication (``solver.cutfiles.layout``: one slat per
row, chords along +x, in slats.csv order) at true size in scene units, in the
world XY plane (z constant) beside the web: one mesh object per family,
"<web> Flat V" / "U" / "W", in a collection "<web> Flat Slats". Running it
again replaces only the objects it made.

Per family mesh, slat i of the family (``gridshell_slat_ids``) has vertices
a_0, b_0, a_1, b_1, ... (its two long edges; the centre line is their
midpoints, with the slat's edge lengths) and quads between consecutive
rulings. Attributes:

* ``gridshell_slat``: INT on FACE, the slat's index in the family;
* ``gridshell_node``: BOOLEAN on POINT, the ruling is at a node station;
* with a material, ``gridshell_stress``: FLOAT on POINT, the bending stress
  (MPa) at the ruling, E |kappa_weak| t / 2, and ``gridshell_stress_color``
  (FLOAT_COLOR on POINT, the active colour): stress / allowable on a blue -
  green - red ramp, red at the allowable stress and above.

Object ID properties: ``gridshell_flat_slats_of`` (the web), ``gridshell_family``,
``gridshell_slat_ids``, ``gridshell_slat_lengths``, ``gridshell_slat_deviations``
(scene units, float64) and, with a material, ``gridshell_slat_stress`` (MPa).
"""
from __future__ import annotations

import numpy as np

import bpy

from ..solver import cutfiles
from ..solver import fabricate as FB
from ..solver import web as W
from . import fabrication_common as FC
from . import webmesh
from .base import active_web, poll_active_web
from .runner import error_line

#: ID property marking the objects and the collection this operator made.
MARK = "gridshell_flat_slats_of"
#: ID pointer from our flat slat objects and collection to their web
KEY = "gridshell_flat_slats_web"
STRESS_ATTR = "gridshell_stress"
STRESS_COLOR_ATTR = "gridshell_stress_color"


def family_arrays(items, scale, E_allow=None, thickness=None):
    """Vertices (2K, 3), quads (F, 4), face slat index, node flags, stress
    (or None) for the layout items of one family; ``scale`` scene units per mm."""
    verts, faces, slat_of, node, stress = [], [], [], [], []
    off = 0
    for i, (s, O, _marks, _label) in enumerate(items):
        k = len(s.centre)
        a = O[:k] * scale
        b = O[2 * k - 1 - np.arange(k)] * scale
        v = np.empty((2 * k, 3))
        v[0::2, :2], v[1::2, :2] = a, b
        v[:, 2] = 0.0
        verts.append(v)
        j = np.arange(k - 1)
        faces.append(off + np.stack([2 * j, 2 * j + 2, 2 * j + 3, 2 * j + 1], axis=1))
        slat_of.append(np.full(k - 1, i))
        flag = np.zeros(k, bool)
        flag[s.node_pos] = True
        node.append(np.repeat(flag, 2))
        if E_allow is not None:
            sig = FB.bending_stress(s.bending, E_allow[0], thickness)  # the CSV's formula
            stress.append(np.repeat(sig, 2))
        off += 2 * k
    return (np.concatenate(verts), np.concatenate(faces), np.concatenate(slat_of),
            np.concatenate(node), None if E_allow is None else np.concatenate(stress))


def flat_mesh(name, verts, faces, slat_of, node, stress=None, allowable=None):
    me = bpy.data.meshes.new(name)
    webmesh.write_mesh(me, verts, faces)
    me.attributes.new("gridshell_slat", "INT", "FACE").data.foreach_set("value", slat_of.astype(np.int32))
    me.attributes.new("gridshell_node", "BOOLEAN", "POINT").data.foreach_set("value", node.astype(bool))
    if stress is not None:
        me.attributes.new(STRESS_ATTR, "FLOAT", "POINT").data.foreach_set(
            "value", stress.astype(np.float32))
        col = me.color_attributes.new(STRESS_COLOR_ATTR, "FLOAT_COLOR", "POINT")
        col.data.foreach_set("color", webmesh.error_colors(stress / allowable, top=1.0).reshape(-1))
        webmesh.show_colors(me, col)
    me.update()
    return me


def placement(web, P, gap):
    """World location of the sheet's origin: right of the web's bounding box
    (x), level with its lowest y and z."""
    X = P.reshape(-1, 3)
    lo, hi = X.min(axis=0), X.max(axis=0)
    return (float(hi[0] + gap), float(lo[1]), float(lo[2]))


class GRIDSHELL_OT_show_flat_slats(FC.FabricationOverrides, bpy.types.Operator):
    """Lay the active web's developed slats out flat beside it (the cut sheet at true size), coloured by bending stress with a material"""

    bl_idname = "gridshell.show_flat_slats"
    bl_label = "Show Flat Slats"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return poll_active_web(cls, context)

    def execute(self, context):
        web = active_web(context)
        try:
            fab, P = FC.compute(context, web, FC.fabricate_params(self, web))
            items, _size = cutfiles.layout(fab)
            scale = 1.0 / (fab.unit_scale * 1000.0)  # scene units per mm
            fams = {f: [it for it in items if it[0].family == f] for f in W.FAMILIES}
            arrays = {f: family_arrays(its, scale, fab.material, fab.thickness)
                      for f, its in fams.items() if its}
            loc = placement(web, P, 2.0 * max(fab.width, 5.0 * scale))
            for f, arr in arrays.items():
                if not np.all(np.isfinite(arr[0])):
                    raise ValueError(f"the flat {f} slats have non-finite coordinates")
                # before anything is made: a mesh writer that refuses them
                # later would leave an empty collection and mesh behind
                webmesh.check_storable(arr[0] + np.asarray(loc), f"the mesh of the flat {f} slats")
        except Exception as exc:  # noqa: BLE001 - one line, nothing created
            self.report({"ERROR"}, error_line(exc))
            return {"CANCELLED"}
        coll = webmesh.owned_collection(context, web, f"{web.name} Flat Slats", MARK, KEY)
        made = []
        for f, (verts, faces, slat_of, node, stress) in arrays.items():
            name = f"{web.name} Flat {f}"
            allow = fab.material[1] if fab.material is not None else None
            obj = bpy.data.objects.new(name, flat_mesh(name, verts, faces, slat_of, node, stress, allow))
            obj.location = loc
            sl = [it[0] for it in fams[f]]
            obj["gridshell_family"] = f
            obj["gridshell_slat_ids"] = " ".join(s.id for s in sl)
            obj["gridshell_slat_lengths"] = np.array([s.length for s in sl], dtype=np.float64)
            obj["gridshell_slat_deviations"] = np.array([s.deviation for s in sl], dtype=np.float64)
            if fab.material is not None:
                obj["gridshell_slat_stress"] = np.array([s.stress_MPa for s in sl], dtype=np.float64)
            coll.objects.link(obj)
            webmesh.mark_ours(obj, KEY, MARK, web)
            made.append(f"{len(sl)} {f}")
        FC.store_summary(web, fab, f"flat slats in '{coll.name}'")
        self.report({FC.report_level(fab)}, f"laid out the flat slats of '{web.name}' in '{coll.name}': "
                              + FC.summary_line(fab))
        return {"FINISHED"}
