"""Panel draw functions against a recording layout."""
from __future__ import annotations

import types

import bpy
import pytest

from gs_helpers import S_CURVE, RecordingLayout, build, configure, make_curve


def draw(name, context=None):
    layout = RecordingLayout()
    cls = getattr(bpy.types, name)
    cls.draw(types.SimpleNamespace(layout=layout), context or bpy.context)
    return layout


def test_panels_are_in_the_gridshell_tab():
    for name in ("GRIDSHELL_PT_main", "GRIDSHELL_PT_first_strip", "GRIDSHELL_PT_solver",
                 "GRIDSHELL_PT_web", "GRIDSHELL_PT_slats"):
        cls = getattr(bpy.types, name)
        assert (cls.bl_space_type, cls.bl_region_type, cls.bl_category) == ("VIEW_3D", "UI", "Gridshell")


def test_main_panel_shows_every_setting():
    layout = draw("GRIDSHELL_PT_main")
    for p in ("kind", "curve", "curve2", "guide", "cols", "rows", "faces"):
        assert p in layout.props()
    assert {"gridshell.build_web", "gridshell.load_design", "gridshell.save_design",
            "gridshell.preset_add"} <= set(layout.ops())
    strip = draw("GRIDSHELL_PT_first_strip").props()
    assert strip == ["flip_side", "width_start", "width_end", "tilt_start", "tilt_end"]
    solver = draw("GRIDSHELL_PT_solver").props()
    assert solver == ["iterations", "tolerance", "lambda_fair", "lambda_appro", "lambda_guide"]


def test_aag_inflection_warning():
    configure(curve=make_curve("S", pts=S_CURVE), kind="AAG")
    text = " ".join(draw("GRIDSHELL_PT_main").texts())
    assert "inflection" in text
    bpy.context.scene.gridshell.kind = "GGG"
    assert "inflection" not in " ".join(draw("GRIDSHELL_PT_main").texts())
    configure(curve=make_curve("Arc"), kind="AAG")
    assert "inflection" not in " ".join(draw("GRIDSHELL_PT_main").texts())


def test_active_web_panel_shows_the_results():
    assert not bpy.types.GRIDSHELL_PT_web.poll(bpy.context)  # no web yet
    web = build(curve=make_curve(), kind="AGG")
    assert bpy.types.GRIDSHELL_PT_web.poll(bpy.context)
    layout = draw("GRIDSHELL_PT_web")
    text = "\n".join(layout.texts())
    pg = web.gridshell
    assert "AGG web, 6 × 14 vertices" in text
    assert f"E_c {pg.E_c:.3g}" in text
    assert ("Converged" if pg.converged else "Not converged") in text
    assert f"V (A): max {pg.angle_max[0]:.3g}°" in text and "U (G)" in text and "W (G)" in text
    assert f"Fairness {pg.fairness:.3g}" in text
    assert " s, " in text and "iterations" in text
    pg.status = "tolerance"  # the solver's word for it was shown as it is
    assert "iterations, stopped at the tolerance" in "\n".join(draw("GRIDSHELL_PT_web").texts())
    assert {"gridshell.propagate", "gridshell.optimize", "gridshell.resolve",
            "gridshell.reset"} <= set(layout.ops())
    assert {"lambda_fair", "lambda_appro", "lambda_guide", "iterations", "tolerance"} <= set(layout.props())
    slats = draw("GRIDSHELL_PT_slats")
    assert "gridshell.extract_slats" in slats.ops() and "gridshell.export_web" in slats.ops()


def test_a_note_is_drawn_as_information_not_as_an_error():
    """'V_0 was reversed so the guide leans with its column' was drawn in red
    with the error icon beside the real warnings."""
    web = build(curve=make_curve(), kind="GGG")
    web.gridshell.warning = "\n".join(["Note: V_0 was reversed so the guide leans with its column",
                                       "growth stopped: at 8 rows a quad folds over"])
    calls = [c for c in draw("GRIDSHELL_PT_web").calls if c[0] == "label"]
    first = {c[1].split(" ")[0]: c[2] for c in calls if c[2] in ("INFO", "ERROR")}
    assert first.get("Note:") == "INFO" and first.get("growth") == "ERROR", calls


def test_edited_topology_is_flagged_in_the_panel():
    web = build(curve=make_curve(), kind="GGG")
    web.data.vertices.add(2)
    assert "topology edited" in " ".join(draw("GRIDSHELL_PT_web").texts())


def test_blender_presets_save_and_restore_the_settings():
    """Blender's preset machinery: AddPresetBase writes a preset of the
    settings, script.execute_preset applies it, remove_name deletes it."""
    import os
    configure(kind="AAG", rows=9, cols=17, lambda_fair=3e-4, faces="QUADS")
    assert bpy.ops.gridshell.preset_add(name="Tall AAG") == {"FINISHED"}
    path = bpy.utils.preset_find("Tall AAG", "gridshell_webs", display_name=True)
    assert path and os.path.exists(path)
    configure(kind="GGG", rows=5, cols=12, lambda_fair=1e-4, faces="TRIS")
    assert bpy.ops.script.execute_preset(filepath=path, menu_idname="GRIDSHELL_MT_presets") == {"FINISHED"}
    gs = bpy.context.scene.gridshell
    assert (gs.kind, gs.rows, gs.cols, gs.faces) == ("AAG", 9, 17, "QUADS")
    assert gs.lambda_fair == pytest.approx(3e-4)
    assert bpy.ops.gridshell.preset_add(name="Tall AAG", remove_name=True) == {"FINISHED"}
    assert not os.path.exists(path)


def test_the_design_panel_says_when_the_sliders_are_not_this_webs():
    """Guide Angle and Rotation are the scene's: set for another web, the
    panel says which alignment this web's guide follows."""
    from gs_helpers import GUIDE

    build(curve=make_curve(), guide=make_curve("G", pts=GUIDE), kind="AGG")
    gs = bpy.context.scene.gridshell

    def hint():
        return [c for c in draw("GRIDSHELL_PT_design").calls
                if c[0] == "label" and "guide follows" in c[1]]

    assert hint() == []
    gs.guide_angle = 15.0
    (h,) = hint()
    assert "follows 0° and 0°" in h[1] and h[2] == "INFO"
    gs.guide_angle = 0.0
