# SPDX-License-Identifier: GPL-3.0-or-later
"""What Export Fabrication and Show Flat Slats share (an adapter to ``solver``).

* :class:`FabricationOverrides`: operator properties named like the command
  line's flags (``every``, ``width``, ``thickness``, ``material``, ``trim``,
  ``shift``). A property a caller *sets* overrides the web's
  ``obj.gridshell.fabrication`` settings; one left unset is taken from them.
  So ``bpy.ops.gridshell.export_fabrication(directory=d, width=0.02)`` is
  the command line's ``--width 0.02``, and the panel's button uses the
  settings. (Width and thickness have a minimum of 1e-6, which Blender
  clamps to: a zero cannot be given, unlike ``--width 0``, an error.)
* :func:`compute`: the web in world coordinates, full precision (exactly what
  Export Web OBJ writes), through :func:`solver.fabricate.fabricate` with the
  scene's unit scale. The normals are left to the solver (the auxiliary
  normals minimizing E_c for these positions), as the command line computes
  them from the OBJ: the files are the command line's for that OBJ.
* :func:`write_files`: the five texts into a directory, all or nothing
  (as ``solver.cli.cmd_fabricate``).
* :func:`store_summary`: the report's figures into the settings (the panel).
"""
from __future__ import annotations

import numpy as np

import bpy
from bpy.props import EnumProperty, FloatProperty, IntProperty, StringProperty

from ..solver import cutfiles, outdir
from ..solver import fabricate as FAB
from ..solver.errors import InputError
from . import webstate
from .export_web import web_positions

OVERRIDE_SHIFT_ITEMS = (
    ("NONE", "None", "No shifted family"),
    ("V", "V", "Shift the V slats by half a node spacing"),
    ("U", "U", "Shift the U slats by half a node spacing"),
    ("W", "W", "Shift the W slats by half a node spacing"),
)

OVERRIDES = ("every", "width", "thickness", "material", "trim", "shift")


class FabricationOverrides:
    """Mixin of the fabrication operators: the command line's flags. Used only
    when set by the caller (``self.properties.is_property_set``)."""

    every: IntProperty(name="Every", default=1, min=1, soft_max=10, options={"SKIP_SAVE"},
                       description="Keep every k-th polyline (default: the web's setting)")
    width: FloatProperty(name="Width", default=0.05, min=1e-6, precision=4, unit="LENGTH",
                         options={"SKIP_SAVE"},
                         description="Slat width, scene units (default: the web's setting)")
    thickness: FloatProperty(name="Thickness", default=0.005, min=1e-6, precision=4,
                             unit="LENGTH", options={"SKIP_SAVE"},
                             description="Slat thickness, scene units (default: the web's setting)")
    material: StringProperty(name="Material", default="", options={"SKIP_SAVE"},
                             description="Young's modulus (GPa) and allowable stress (MPa), e.g. "
                                         "11,24 (default: the web's setting)")
    trim: StringProperty(name="Trim", default="", options={"SKIP_SAVE"},
                         description="Index ranges to keep, e.g. V:2:30,U:3:20,W:-5:5 (default: "
                                     "the web's setting)")
    shift: EnumProperty(name="Shift", items=OVERRIDE_SHIFT_ITEMS, default="NONE",
                        options={"SKIP_SAVE"},
                        description="Family shifted by half a node spacing (default: the web's setting)")


def settings(web):
    if web is None:  # called from a script without an active web
        raise InputError(webstate.NO_ACTIVE_WEB)
    return web.gridshell.fabrication


def clean(x) -> float:
    """A float property's value as the user typed it: Blender keeps FloatProperty
    values in single precision, so 0.03 arrives as 0.029999999329; the shortest
    decimal that rounds to the same float32 gives back 0.03 (what the command
    line would be given)."""
    x = float(x)
    if not np.isfinite(x):
        return x
    return float(str(np.float32(x)))


def fabricate_params(op, web) -> dict:
    """Keyword arguments of ``solver.fabricate.fabricate`` (besides P, kind)."""
    pg = settings(web)
    is_set = op.properties.is_property_set
    p = {
        "every": int(pg.every),
        "width": None if pg.auto_width else clean(pg.width),
        "thickness": None if pg.auto_thickness else clean(pg.thickness),
        "material": (clean(pg.youngs_modulus), clean(pg.allowable_stress)) if pg.use_material else None,
        "trim": pg.trim.strip() or None,
        "shift": None if pg.shift == "NONE" else pg.shift,
    }
    if is_set("every"):
        p["every"] = int(op.every)
    if is_set("width"):
        p["width"] = clean(op.width)
    if is_set("thickness"):
        p["thickness"] = clean(op.thickness)
    if is_set("material"):
        p["material"] = op.material.strip() or None
    if is_set("trim"):
        p["trim"] = op.trim.strip() or None
    if is_set("shift"):
        p["shift"] = None if op.shift == "NONE" else op.shift
    return p


def unit_scale(context) -> float:
    """Metres per scene unit (the scene's Unit Scale, as typed: see :func:`clean`)."""
    return clean(context.scene.unit_settings.scale_length)


def compute(context, web, params):
    """(fab, P): the Fabrication of the web in world coordinates, and P.
    Raises InputError (one line) for bad input, before anything changes."""
    P = web_positions(web)
    fab = FAB.fabricate(P, web.gridshell.kind, unit_scale=unit_scale(context), **params)
    if not fab.slats:
        raise InputError("no slats: the web (or its trim) has too few inner vertices")
    return fab, P


def write_files(directory: str, texts: dict) -> str:
    """Write ``texts`` ({name: text}) into ``directory`` (Blender's // paths
    allowed), all or nothing (:func:`solver.outdir.write`). Returns the
    absolute directory; InputError (one line) otherwise."""
    if not directory:
        raise InputError("no output directory: choose a directory to export into")
    return outdir.write(bpy.path.abspath(directory), texts)


def all_texts(fab, P) -> dict:
    return cutfiles.all_files(fab, P)


def store_summary(web, fab, source: str) -> dict:
    """Copy the report's counts and worst figures into the web's settings."""
    pg = settings(web)
    rep = fab.report()
    pg.has_report = True
    pg.report_source = source
    pg.slats = int(rep["counts"]["slats"])
    pg.nodes = int(rep["counts"]["nodes"])
    pg.family_counts = ", ".join(f"{f} {rep['counts'][f]}" for f in ("V", "U", "W") if rep["counts"][f])
    pg.total_length = float(rep["total_length"]["all"])
    pg.used_width = float(fab.width)
    wd = rep["worst_deviation"]
    pg.worst_deviation_slat = wd["slat"] if wd else ""
    pg.worst_deviation = float(wd["deviation"]) if wd else 0.0
    pg.worst_deviation_fraction = float(wd["fraction_of_width"]) if wd else 0.0
    ws = rep["worst_stress"]
    pg.has_stress = ws is not None
    pg.worst_stress_slat = ws["slat"] if ws else ""
    pg.worst_stress = float(ws["stress_MPa"]) if ws else 0.0
    pg.failures = len(rep["failures"])
    pg.failure_ids = " ".join(rep["failures"])
    pg.flipped_faces = len(fab.checks.get("flipped_faces", []))
    pg.intersecting_pairs = len(fab.checks.get("self_intersections", []))
    pg.slat_collisions = len(fab.checks.get("slat_collisions", []))
    return rep


def summary_line(fab) -> str:
    """One line for the operator's INFO report."""
    rep = fab.report()
    c = rep["counts"]
    parts = [f"{c['slats']} slats ({', '.join(f'{f} {c[f]}' for f in 'VUW' if c[f])}), {c['nodes']} nodes"]
    wd = rep["worst_deviation"]
    if wd:
        parts.append(f"worst deviation {wd['deviation']:.3g} ({100 * wd['fraction_of_width']:.2g}% of "
                     f"the width) on {wd['slat']}")
    ws = rep["worst_stress"]
    if ws:
        parts.append(f"worst stress {ws['stress_MPa']:.3g} MPa on {ws['slat']}, "
                     f"{len(rep['failures'])} over the allowable")
    ch = fab.checks
    bad = len(ch.get("flipped_faces", [])) + len(ch.get("self_intersections", []))
    if bad:
        parts.append(f"{len(ch.get('flipped_faces', []))} flipped faces, "
                     f"{len(ch.get('self_intersections', []))} self-intersecting face pairs")
    if ch.get("slat_collisions"):
        parts.append(f"{len(ch['slat_collisions'])} pairs of slats collide away from their nodes")
    if fab.shift:
        parts.append(f"shift {fab.shift} in nodes.csv only: the cut sheets keep the unshifted node marks")
    if ch.get("loose_slats"):
        parts.append(f"loose (fewer than 2 nodes): {' '.join(ch['loose_slats'])}")
    scale = fab.unit_scale_warning()
    if scale:  # the report is a WARNING then: say why (report_level)
        parts.append(scale + " (Scene Properties > Units > Unit Scale)")
    return "; ".join(parts)


def report_level(fab) -> str:
    """WARNING when the checks found the slats unbuildable, else INFO."""
    return "WARNING" if fab.check_warnings() else "INFO"


def offending_quads(checks) -> np.ndarray:
    """Sorted quad indices named by the mesh checks (flipped or intersecting)."""
    q = list(checks.get("flipped_faces", []))
    for a, b in checks.get("self_intersections", []):
        q += [a, b]
    return np.unique(np.array(q, dtype=np.int64))


def mesh_faces_of_quads(quads, m: int, n: int, faces: str) -> np.ndarray:
    """Web mesh polygon indices of quad indices (``solver.meshcheck``): the
    quad itself (QUADS), or its two triangles q and q + (m-1)(n-1) (TRIS)."""
    quads = np.asarray(quads, dtype=np.int64)
    if faces == "QUADS":
        return quads
    return np.concatenate([quads, quads + (m - 1) * (n - 1)])
