# SPDX-License-Identifier: GPL-3.0-or-later
"""Save and load the settings as the command line's JSON design file, and
Blender presets of the same settings."""
from __future__ import annotations

import json
import os

import bpy
from bpy.props import StringProperty
from bl_operators.presets import AddPresetBase
from bpy_extras.io_utils import ExportHelper, ImportHelper

from ..solver import design as DS
from ..solver import objio
from ..solver.errors import InputError
from .build_web import design_from_settings
from .runner import error_line

#: design key -> scene.gridshell property
SETTING_OF_KEY = {"kind": "kind", "cols": "cols", "rows": "rows", "iterations": "iterations",
                  "tolerance": "tolerance", "lambda-fair": "lambda_fair",
                  "lambda-appro": "lambda_appro", "lambda-guide": "lambda_guide",
                  "flip-side": "flip_side", "width-start": "width_start", "width-end": "width_end",
                  "tilt-start": "tilt_start", "tilt-end": "tilt_end"}


def save_design(gs, path) -> dict:
    d = design_from_settings(gs)
    objio.atomic_write(path, json.dumps(d, indent=1, sort_keys=True) + "\n")
    return d


def check_design(d: dict) -> None:
    """The command line's own checks of a design file's values
    (:func:`solver.design.normalize`), so that Load Design refuses what
    ``python -m solver design --config`` refuses. A design file for the panel
    need not name an input or a row count: stand-ins fill those for the check."""
    probe = {k.replace("_", "-"): v for k, v in d.items()}
    DS.file_flags(probe)  # the command line's output flags, checked as it checks them
    for key in DS.PATH_KEYS:
        probe.pop(key, None)
    for key, standin in (("kind", "GGG"), ("rows", 2)):  # absent or null: the panel keeps its own
        if probe.get(key) is None:
            probe[key] = standin
    probe["curve"] = "design-file-check.obj"  # never read: normalize only checks values
    DS.normalize(probe)


def _check_ranges(gs, values: dict) -> None:
    """InputError for a value outside the panel setting's range (Blender
    would clamp it silently: cols 2 would become 4)."""
    props = gs.bl_rna.properties
    for prop, v in values.items():
        rna = props[prop]
        if rna.type not in ("INT", "FLOAT") or isinstance(v, bool):
            continue
        key = next(k for k, p in SETTING_OF_KEY.items() if p == prop)
        if rna.type == "INT" and float(v) != int(float(v)):
            raise InputError(f"{key} must be a whole number, not {v!r}")
        if not rna.hard_min <= float(v) <= rna.hard_max:
            raise InputError(f"{key} {v!r} is outside the range of the panel's setting "
                             f"({rna.hard_min:g} to {rna.hard_max:g})")


def apply_design(gs, d: dict) -> list:
    """Set the settings from a design dict (command-line keys). Returns the
    keys that were not applied (inputs such as curve paths, solver-only keys).
    InputError for an unknown key or a bad value."""
    from .props import DEFAULT_WEIGHTS

    check_design(d)
    skipped = []
    values = {}
    for k, v in d.items():
        key = k.replace("_", "-")
        if key in DS.FILE_ONLY_KEYS:  # the command line's output flags: nothing to set here
            skipped.append(key)
            continue
        if key not in DS.DEFAULTS:
            raise InputError(f"unknown design key {k!r}")
        if key not in SETTING_OF_KEY:
            if v is not None and key != "config":
                skipped.append(key)
            continue
        prop = SETTING_OF_KEY[key]
        if v is None:
            if prop in DEFAULT_WEIGHTS:
                values[prop] = DEFAULT_WEIGHTS[prop]
            continue
        values[prop] = v
    if "kind" in values:
        values["kind"] = str(values["kind"]).upper()
        if values["kind"] not in ("GGG", "AGG", "AAG"):
            raise InputError(f"kind must be one of GGG, AGG, AAG, not {d.get('kind')!r}")
    _check_ranges(gs, values)
    old = {p: getattr(gs, p) for p in values}
    try:
        for prop, v in values.items():
            cur = getattr(gs, prop)
            setattr(gs, prop, type(cur)(v) if not isinstance(cur, str) else v)
    except (TypeError, ValueError) as exc:
        for prop, v in old.items():
            setattr(gs, prop, v)
        raise InputError(f"bad value in the design file: {exc}") from None
    for prop in DEFAULT_WEIGHTS:  # a weight the file leaves out is "not given": the default
        key = "lambda-" + prop.split("_")[1]
        if key not in d and key.replace("-", "_") not in d:
            setattr(gs, prop, DEFAULT_WEIGHTS[prop])
    return skipped


class GRIDSHELL_OT_save_design(bpy.types.Operator, ExportHelper):
    """Save the settings as a JSON design file (the command line's --config format)"""

    bl_idname = "gridshell.save_design"
    bl_label = "Save Design"
    bl_options = {"REGISTER"}

    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})

    def execute(self, context):
        try:
            save_design(context.scene.gridshell, self.filepath)
        except InputError as exc:  # atomic_write: one line naming the file
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Saved the design to {self.filepath}")
        return {"FINISHED"}


class GRIDSHELL_OT_load_design(bpy.types.Operator, ImportHelper):
    """Load the settings from a JSON design file (the command line's --config format)"""

    bl_idname = "gridshell.load_design"
    bl_label = "Load Design"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})

    def execute(self, context):
        try:
            skipped = apply_design(context.scene.gridshell, DS.load_config(self.filepath))
        except Exception as exc:  # noqa: BLE001
            self.report({"ERROR"}, error_line(exc))
            return {"CANCELLED"}
        msg = f"loaded the design {os.path.basename(self.filepath)}"
        if skipped:
            msg += f" (not settings here, ignored: {', '.join(skipped)})"
        self.report({"INFO"}, msg)
        return {"FINISHED"}


#: scene.gridshell settings a preset stores (the design file's settings).
PRESET_VALUES = [f"gs.{p}" for p in SETTING_OF_KEY.values()] + ["gs.faces"]


class GRIDSHELL_MT_presets(bpy.types.Menu):
    """Blender's preset menu for the Gridshell settings (presets are
    ``scripts/presets/gridshell_webs/*.py`` in the user folder, applied by
    ``script.execute_preset``, added and removed with ``gridshell.preset_add``)."""

    bl_idname = "GRIDSHELL_MT_presets"
    bl_label = "Gridshell Presets"
    preset_subdir = "gridshell_webs"
    preset_operator = "script.execute_preset"
    preset_add_operator = "gridshell.preset_add"
    draw = bpy.types.Menu.draw_preset


class GRIDSHELL_OT_preset_add(AddPresetBase, bpy.types.Operator):
    """Add the current Gridshell settings as a preset, or remove one"""

    bl_idname = "gridshell.preset_add"
    bl_label = "Add Gridshell Preset"
    preset_menu = "GRIDSHELL_MT_presets"
    preset_subdir = "gridshell_webs"
    preset_defines = ["gs = bpy.context.scene.gridshell"]
    preset_values = PRESET_VALUES
