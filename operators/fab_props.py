# SPDX-License-Identifier: GPL-3.0-or-later
"""Fabrication settings and the last report of a web: ``obj.gridshell.fabrication``.

A :class:`FabricationSettings` group hung on ``props.GridshellWeb`` at
register time (``GridshellWeb.fabrication = PointerProperty(...)``), so each
web keeps its own cut-file settings and the summary of its last fabrication
run, without touching ``props.py``. Plain bpy; no solver import.

The settings are what **Export Fabrication** and **Show Flat Slats** use
unless a script passes the same-named operator property (see
``fabrication_common.fabricate_params``). ``auto_width`` / ``auto_thickness``
stand for the command line's omitted ``--width`` / ``--thickness`` (a quarter
of the slat spacing, a tenth of the width); ``use_material`` for ``--material``.
"""
import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty

SHIFT_ITEMS = (
    ("NONE", "None", "Every node is a crossing of all kept families"),
    ("V", "V", "Shift the V slats by half a node spacing (two slats per node)"),
    ("U", "U", "Shift the U slats by half a node spacing (two slats per node)"),
    ("W", "W", "Shift the W slats by half a node spacing (two slats per node)"),
)


class FabricationSettings(bpy.types.PropertyGroup):
    """Cut-file settings of one web and the summary of its last fabrication run."""

    every: IntProperty(name="Every", default=1, min=1, soft_max=10,
                       description="Keep every k-th polyline of each family (the kept families "
                                   "still meet at nodes)")
    auto_width: BoolProperty(name="Auto Width", default=True,
                             description="Slat width a quarter of the tangential slats' spacing")
    # positive minimums: 0 passed the field and was then refused by the export
    width: FloatProperty(name="Width", default=0.05, min=1e-6, soft_max=1.0, precision=4,
                         unit="LENGTH", description="Slat width, scene units (below the spacing "
                                                    "of the tangential slats)")
    auto_thickness: BoolProperty(name="Auto Thickness", default=True,
                                 description="Slat thickness a tenth of the width")
    thickness: FloatProperty(name="Thickness", default=0.005, min=1e-6, soft_max=0.1, precision=4,
                             unit="LENGTH", description="Slat thickness, scene units")
    use_material: BoolProperty(name="Material", default=False,
                               description="Check the bending stress against an allowable stress")
    youngs_modulus: FloatProperty(name="E (GPa)", default=11.0, min=1e-3, soft_max=250.0,
                                  precision=2, description="Young's modulus, GPa")
    allowable_stress: FloatProperty(name="σ allow (MPa)", default=24.0, min=1e-3, soft_max=500.0,
                                    precision=2, description="Allowable bending stress, MPa")
    shift: EnumProperty(name="Shift", items=SHIFT_ITEMS, default="NONE",
                        description="Node schedule with one family shifted by half a node "
                                    "spacing (paper §1)")
    trim: StringProperty(name="Trim", default="",
                         description="Keep index ranges, e.g. V:2:30,U:3:20,W:-5:5 (empty: no trim)")
    directory: StringProperty(name="Directory", subtype="DIR_PATH", default="",
                              description="Where the last export wrote its files")

    # ------------------------------------------------------- the last report
    has_report: BoolProperty(name="Has Report", default=False)
    report_source: StringProperty(name="Source", description="What made the last report")
    slats: IntProperty(name="Slats", default=0, min=0)
    nodes: IntProperty(name="Nodes", default=0, min=0)
    family_counts: StringProperty(name="Per Family", description="Slats per family, e.g. V 4, U 12")
    total_length: FloatProperty(name="Total Length", default=0.0, unit="LENGTH")
    used_width: FloatProperty(name="Used Width", default=0.0, unit="LENGTH")
    worst_deviation_slat: StringProperty(name="Worst Deviation Slat")
    worst_deviation: FloatProperty(name="Worst Deviation", default=0.0, precision=6, unit="LENGTH")
    worst_deviation_fraction: FloatProperty(name="Of Width", default=0.0, precision=6)
    has_stress: BoolProperty(name="Has Stress", default=False)
    worst_stress_slat: StringProperty(name="Worst Stress Slat")
    worst_stress: FloatProperty(name="Worst Stress (MPa)", default=0.0, precision=3)
    failures: IntProperty(name="Failures", default=0, min=0)
    failure_ids: StringProperty(name="Failing Slats", description="Ids of the slats over the allowable stress")
    flipped_faces: IntProperty(name="Flipped Faces", default=0, min=0)
    intersecting_pairs: IntProperty(name="Self-Intersections", default=0, min=0)
    slat_collisions: IntProperty(name="Slat Collisions", default=0, min=0,
                                 description="Pairs of slats that collide away from the nodes they share")


classes = (FabricationSettings,)


def register() -> None:
    """After ``props.register()`` (GridshellWeb must be registered)."""
    from .props import GridshellWeb
    from bpy.props import PointerProperty

    for cls in classes:
        bpy.utils.register_class(cls)
    GridshellWeb.fabrication = PointerProperty(type=FabricationSettings)


def unregister() -> None:
    """Before ``props.unregister()``."""
    from .props import GridshellWeb

    try:
        del GridshellWeb.fabrication
    except AttributeError:
        pass
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
