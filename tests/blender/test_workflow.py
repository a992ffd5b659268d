"""Propagate, Optimize, Re-solve, Reset on the active web; save and reopen."""
from __future__ import annotations

import numpy as np
import pytest

import bpy

from gs_helpers import build, check_consistent, coords, make_curve, solver, stored_P, web_array


@pytest.mark.parametrize("kind", ["GGG", "AGG", "AAG"])
def test_propagate_adds_rows_in_place(kind):
    web = build(curve=make_curve(), kind=kind)
    name = web.name
    first = web_array(web)
    assert bpy.ops.gridshell.propagate(rows=2) == {"FINISHED"}
    web = bpy.context.active_object
    assert web.name == name and len(bpy.data.objects) == 2
    check_consistent(web, 8)
    # the old rows move only a little (the whole web is re-optimized)
    assert np.abs(web_array(web)[:6] - first).max() < 0.05 * solver().web.bbd(first)


def test_optimize_does_not_increase_the_energy():
    """Optimize runs LM steps that lower the total energy. On this nearly
    exact AGG web (E_c 7e-12) it trades some E_c for fairness: E_c stays
    orders of magnitude below the tolerance (1e-5) while fairness falls."""
    web = build(curve=make_curve(), kind="AGG", iterations=2, tolerance=0.0)
    e0, f0 = web.gridshell.E_c, web.gridshell.fairness
    assert bpy.ops.gridshell.optimize(iterations=5) == {"FINISHED"}
    check_consistent(web, 6)
    assert web.gridshell.E_c <= max(e0 * 1.01, 1e-8)
    assert web.gridshell.fairness <= f0 * 1.001
    assert web.gridshell.iterations_done > 0


def test_resolve_uses_the_webs_weights_and_reset_restores_it():
    web = build(curve=make_curve(), kind="GGG")
    built = stored_P(web)
    assert bpy.ops.gridshell.propagate(rows=1) == {"FINISHED"}
    assert web.gridshell.rows == 7
    assert bpy.ops.gridshell.reset() == {"FINISHED"}
    check_consistent(web, 6)
    assert np.array_equal(stored_P(web), built)
    # much more fairness: a different, smoother web, which becomes the reset point
    f0 = web.gridshell.fairness
    web.gridshell.lambda_fair = 0.5
    assert bpy.ops.gridshell.resolve() == {"FINISHED"}
    check_consistent(web, 6)
    assert web.gridshell.fairness < f0
    resolved = stored_P(web)
    assert bpy.ops.gridshell.propagate(rows=1) == {"FINISHED"}
    assert bpy.ops.gridshell.reset() == {"FINISHED"}
    assert np.array_equal(stored_P(web), resolved)


def test_operators_need_an_active_web():
    make_curve()
    bpy.context.view_layer.objects.active = bpy.data.objects["Arc"]
    for op in (bpy.ops.gridshell.propagate, bpy.ops.gridshell.optimize,
               bpy.ops.gridshell.resolve, bpy.ops.gridshell.reset):
        with pytest.raises(RuntimeError, match="poll"):
            op()


def test_edited_topology_is_reported():
    web = build(curve=make_curve(), kind="GGG")
    n_before = len(web.data.vertices)
    web.data.vertices.add(1)
    with pytest.raises(RuntimeError, match="topology was edited"):
        bpy.ops.gridshell.propagate(rows=1)
    assert len(web.data.vertices) == n_before + 1  # nothing changed by the failed call
    assert bpy.ops.gridshell.reset() == {"FINISHED"}
    check_consistent(web, 6)


def test_moved_vertices_are_taken_from_the_mesh():
    web = build(curve=make_curve(), kind="GGG")
    web.data.vertices[3 * 14 + 5].co.z += 0.05
    assert bpy.ops.gridshell.optimize(iterations=5) == {"FINISHED"}
    check_consistent(web, 6)


def test_save_reopen_and_continue(tmp_path):
    """build -> propagate -> optimize -> save -> reopen -> propagate gives the
    same web as continuing without the round trip through the file."""
    web = build(curve=make_curve(), kind="AAG")
    assert bpy.ops.gridshell.propagate(rows=1) == {"FINISHED"}
    assert bpy.ops.gridshell.optimize(iterations=3) == {"FINISHED"}
    path = str(tmp_path / "web.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    assert bpy.ops.gridshell.propagate(rows=2) == {"FINISHED"}
    direct = stored_P(bpy.context.active_object)

    bpy.ops.wm.open_mainfile(filepath=path)
    web = bpy.data.objects["Arc Web"]
    assert web.gridshell.is_web and web.gridshell.rows == 7 and web.gridshell.kind == "AAG"
    bpy.context.view_layer.objects.active = web
    assert bpy.ops.gridshell.propagate(rows=2) == {"FINISHED"}
    check_consistent(web, 9)
    assert np.array_equal(stored_P(web), direct)


def test_objects_we_did_not_create_are_untouched():
    bpy.ops.wm.read_homefile()  # the default scene: Cube, Camera, Light
    cube = bpy.data.objects["Cube"]

    def snapshot():
        out = {}
        for o in bpy.data.objects:
            if o.gridshell.is_web:
                continue
            out[o.name] = (o.type, o.data.name if o.data else None,
                           np.array(o.matrix_world).tolist(), sorted(o.keys()),
                           [m.name for m in o.modifiers], [c.name for c in o.users_collection],
                           coords(o).tolist() if o.type == "MESH" else None)
        return out

    cu = make_curve()
    before = snapshot()
    mesh_before = (len(cube.data.vertices), len(cube.data.attributes), len(cube.data.polygons))
    build(curve=cu, kind="GGG")
    bpy.ops.gridshell.propagate(rows=1)
    bpy.ops.gridshell.optimize(iterations=2)
    bpy.ops.gridshell.resolve()
    bpy.ops.gridshell.reset()
    assert snapshot() == before
    assert (len(cube.data.vertices), len(cube.data.attributes), len(cube.data.polygons)) == mesh_before
    assert not cube.gridshell.is_web
