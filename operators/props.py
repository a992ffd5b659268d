# SPDX-License-Identifier: GPL-3.0-or-later
"""Settings and per-web state as PropertyGroups (no solver import: plain bpy).

* ``scene.gridshell`` (:class:`GridshellSettings`): the settings of a *new* web,
  named as in the README's scripting interface. Defaults are the solver's.
* ``obj.gridshell`` (:class:`GridshellWeb`): what a web object carries: its
  kind and size, the solver settings it continues with (Propagate, Optimize,
  Re-solve read them from here), and the results shown in the panel. The
  arrays needed to rebuild the solver session (positions in double precision,
  approximation targets, guide, reset positions, auxiliaries) are ID
  properties in ``obj["gridshell_state"]`` (see ``webstate.py``).
"""
import bpy
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, FloatVectorProperty,
                       IntProperty, PointerProperty, StringProperty)

KIND_ITEMS = (
    ("GGG", "GGG", "Three geodesic families (V, U, W)"),
    ("AGG", "AGG", "Asymptotic V, geodesic U and W"),
    ("AAG", "AAG", "Geodesic V, asymptotic U and W (first curve without inflections)"),
)
FACE_ITEMS = (
    ("TRIS", "Triangles", "Triangles, each quad split along the W diagonal"),
    ("QUADS", "Quads", "Quads (the W family runs along their v0-v2 diagonals)"),
)

#: The solver's default weights (solver.optimize.Weights). A weight left at its
#: default counts as "not given", so the final polish may lower λ_appro and
#: λ_guide as the command line does when the flag is not given.
DEFAULT_WEIGHTS = {"lambda_fair": 1e-4, "lambda_appro": 1.0, "lambda_guide": 0.1}


def _is_curve(_self, obj):
    return obj is not None and obj.type == "CURVE"


def _weight_props(prefix_doc=""):
    return {
        "lambda_fair": FloatProperty(
            name="λ_fair", default=DEFAULT_WEIGHTS["lambda_fair"], min=0.0, soft_max=1.0,
            precision=6, step=0.001,
            description=f"{prefix_doc}Weight of the fairness energy (paper Eq. 8-9)"),
        "lambda_appro": FloatProperty(
            name="λ_appro", default=DEFAULT_WEIGHTS["lambda_appro"], min=0.0, soft_max=10.0,
            precision=4,
            description=f"{prefix_doc}Weight pulling V_0 (web built from a curve) or the first "
                        "strip (built from a strip or web) to its input (paper Eq. 10). Left at "
                        "1, the final polish lowers it x0.1 per round, at most 3 times, while "
                        "E_c is above the tolerance, as the command line does"),
        "lambda_guide": FloatProperty(
            name="λ_guide", default=DEFAULT_WEIGHTS["lambda_guide"], min=0.0, soft_max=10.0,
            precision=4,
            description=f"{prefix_doc}Weight of the guide curve (paper Eq. 17-18). Left at 0.1, "
                        "the final polish lowers it like λ_appro"),
    }


def alignment_differs(pg, gs) -> bool:
    """The scene's Guide Angle or Rotation (``gs``, scene.gridshell) differ
    from the alignment the web's guide follows (``pg``, obj.gridshell):
    set for another web, Re-solve would re-align this one."""
    return (abs(gs.guide_angle - pg.guide_angle_used) > 1e-6
            or abs(gs.guide_rotation - pg.guide_rotation_used) > 1e-6)


def _live_guide_switched(self, context):
    """Switched off, Live Guide drops the follow-up rounds of a web still
    settling: the switch itself sends no depsgraph update, so nothing else
    would see it, and switched on again they re-solved a web nobody edited."""
    if not self.live_guide:
        from . import live_guide

        live_guide.forget_follow_ups()


class GridshellSettings(bpy.types.PropertyGroup):
    """Settings for a new web (``scene.gridshell``)."""

    kind: EnumProperty(name="Type", items=KIND_ITEMS, default="GGG",
                       description="Which families are geodesic (G) or asymptotic (A)")
    curve: PointerProperty(name="Curve", type=bpy.types.Object, poll=_is_curve,
                           description="First curve V_0 (poly, NURBS or Bézier; modifiers and "
                                       "transform applied). Empty: the active object")
    curve2: PointerProperty(name="Second Curve", type=bpy.types.Object, poll=_is_curve,
                            description="Optional second curve V_1 (the first strip is V_0, V_1)")
    guide: PointerProperty(name="Guide Curve", type=bpy.types.Object, poll=_is_curve,
                           description="Optional guide curve steering a boundary column (GGG, AGG)")
    cols: IntProperty(name="Columns", default=36, min=4, soft_max=400,
                      description="Vertices per row: the curve is resampled by arc length to this")
    rows: IntProperty(name="Rows", default=12, min=2, soft_max=400,
                      description="Total rows of a new web (2 = the first strip only)")
    iterations: IntProperty(name="Iterations", default=20, min=0, soft_max=1000,
                            description="Solver iterations per optimization round (0: propagate only)")
    tolerance: FloatProperty(name="Tolerance", default=1e-5, min=0.0, precision=8, step=0.0001,
                             description="The final polish stops when E_c is at most this, "
                                         "rounds while growing when the energy settles (0: every "
                                         "round runs all its iterations)")
    lambda_fair: _weight_props()["lambda_fair"]
    lambda_appro: _weight_props()["lambda_appro"]
    lambda_guide: _weight_props()["lambda_guide"]
    flip_side: BoolProperty(name="Flip Side", default=False,
                            description="Build the first strip on the other side of V_0")
    width_start: FloatProperty(name="Width Start", default=1.0, min=0.01, soft_max=5.0,
                               description="First strip: triangle height factor at the start "
                                           "(1 = equilateral)")
    width_end: FloatProperty(name="Width End", default=1.0, min=0.01, soft_max=5.0,
                             description="First strip: triangle height factor at the end")
    tilt_start: FloatProperty(name="Tilt Start", default=0.0, min=-89.0, max=89.0,
                              description="First strip: tilt of the triangles at the start, degrees")
    tilt_end: FloatProperty(name="Tilt End", default=0.0, min=-89.0, max=89.0,
                            description="First strip: tilt of the triangles at the end, degrees")
    faces: EnumProperty(name="Faces", items=FACE_ITEMS, default="TRIS",
                        description="Faces of new web meshes")
    # interactive design (issue 4): Drag Web Vertex, Live Guide, Re-solve
    isometric: BoolProperty(name="Isometric", default=False,
                            description="GGG webs: Drag Web Vertex holds every quad's diagonal "
                                        "lengths and their dot product (paper Eq. 24) instead "
                                        "of the web energy; Polish afterwards")
    live_guide: BoolProperty(name="Live Guide", default=False, update=_live_guide_switched,
                             description="After each edit of the active web's guide curve, "
                                         "optimize the web briefly (at most 10 iterations per "
                                         "round, throttled); the Reset point stays")
    guide_angle: FloatProperty(name="Guide Angle", default=0.0, min=-89.0, max=89.0,
                               description="Angle of the guide's first edge from V_0's "
                                           "principal normal (AGG) or binormal (GGG) towards "
                                           "V_0's tangent, degrees (paper §3.2); with Guide "
                                           "Rotation also 0: the guide as drawn")
    guide_rotation: FloatProperty(name="Guide Rotation", default=0.0, min=-180.0, max=180.0,
                                  description="Rotation of the guide about its first edge, "
                                              "degrees (paper §3.2)")


class GridshellWeb(bpy.types.PropertyGroup):
    """State of a web object (``obj.gridshell``)."""

    is_web: BoolProperty(name="Is Web", default=False,
                         description="This object is a Gridshell web made by this add-on")
    kind: EnumProperty(name="Type", items=KIND_ITEMS, default="GGG")
    rows: IntProperty(name="Rows", default=0, min=0)
    cols: IntProperty(name="Columns", default=0, min=0)
    faces: EnumProperty(name="Faces", items=FACE_ITEMS, default="TRIS")
    source: StringProperty(name="Source", description="Name of the object or file the web was built from")
    design: StringProperty(name="Design", description="The design (JSON, command-line keys)")
    # the guide curve object itself: a pointer follows renames, a name could
    # pick up an unrelated curve given the old name
    guide_object: PointerProperty(name="Guide Curve", type=bpy.types.Object,
                                  description="The guide curve this web was built with")
    guide_linked: BoolProperty(name="Guide Linked", default=False,
                               description="The guide is known by pointer (webs built before: by name)")
    # the scene's Guide Angle and Rotation as this web's guide was last aligned
    # with them (Re-solve, Live Guide): the sliders are the scene's, shared by
    # its webs, so a Re-solve of another web says when it re-aligns the guide
    guide_angle_used: FloatProperty(name="Guide Angle Used", default=0.0, options={"HIDDEN"})
    guide_rotation_used: FloatProperty(name="Guide Rotation Used", default=0.0, options={"HIDDEN"})
    # solver settings used by Propagate / Optimize / Re-solve
    iterations: IntProperty(name="Iterations", default=20, min=0, soft_max=1000,
                            description="Solver iterations per optimization round")
    tolerance: FloatProperty(name="Tolerance", default=1e-5, min=0.0, precision=8, step=0.0001,
                             description="Optimize stops when E_c is at most this (0: run every "
                                         "iteration); Propagate's rounds run until the energy "
                                         "settles (0: every iteration)")
    lambda_fair: _weight_props("This web: ")["lambda_fair"]
    lambda_appro: _weight_props("This web: ")["lambda_appro"]
    lambda_guide: _weight_props("This web: ")["lambda_guide"]
    # results (positions only: the solver's evaluate of the mesh)
    E_c: FloatProperty(name="E_c", default=0.0, precision=10,
                       description="Web energy E_c of the mesh: E_ggg, E_agg or E_aag "
                                   "(paper Eq. 6-7), unit-free")
    converged: BoolProperty(name="Converged", default=False,
                            description="E_c is at most the tolerance")
    fairness: FloatProperty(name="Fairness", default=0.0, precision=10,
                            description="E_fair per vertex (unweighted, scene units²)")
    angle_max: FloatVectorProperty(name="Max Angle Error", size=3, default=(0.0, 0.0, 0.0),
                                   description="Largest angle error per family V, U, W, degrees")
    angle_mean: FloatVectorProperty(name="Mean Angle Error", size=3, default=(0.0, 0.0, 0.0),
                                    description="Mean angle error per family V, U, W, degrees")
    iterations_done: IntProperty(name="Iterations Done", default=0, min=0)
    seconds: FloatProperty(name="Time", default=0.0, precision=3, unit="TIME_ABSOLUTE",
                           description="Seconds the last operation took")
    status: StringProperty(name="Status", description="How the last optimization stopped")
    warning: StringProperty(name="Warning", description="The web's warnings, one per line (input, growth "
                                       "stopped, self-intersections, precision, guide)")
    # what the panel's buttons pass to the operators (kept with the web)
    add_rows: IntProperty(name="Add Rows", default=1, min=1, soft_max=100,
                          description="Rows Propagate adds")
    add_iterations: IntProperty(name="Optimize Iterations", default=20, min=1, soft_max=1000,
                                description="Iterations Optimize runs")
    slat_every: IntProperty(name="Every", default=1, min=1, soft_max=10,
                            description="Keep every k-th polyline of each family as a slat")
    slat_width: FloatProperty(name="Width", default=0.0, min=0.0, soft_max=1.0, unit="LENGTH",
                              description="Slat width in scene units (0: a quarter of V_0's "
                                          "mean edge length)")
    slat_thickness: FloatProperty(name="Thickness", default=0.0, min=0.0, soft_max=0.1,
                                  unit="LENGTH",
                                  description="Slat thickness (scene units); 0: flat ribbons")


classes = (GridshellSettings, GridshellWeb)


def register() -> None:
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Scene.gridshell = PointerProperty(type=GridshellSettings)
    bpy.types.Object.gridshell = PointerProperty(type=GridshellWeb)


def unregister() -> None:
    del bpy.types.Object.gridshell
    del bpy.types.Scene.gridshell
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
