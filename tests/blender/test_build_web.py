"""Build Web on real scenes: curve types, transforms, faces, attributes, bad input."""
from __future__ import annotations

import numpy as np
import pytest

import bpy

from gs_helpers import (ARC, GUIDE, S_CURVE, attribute, build, configure, datablock_counts,
                        make_curve, solver, web_array)

TRANSFORM = dict(location=(1.0, -2.0, 0.5), rotation=(0.3, -0.2, 0.7), scale=(1.5, 1.5, 1.5))


def world(obj, pts):
    M = np.array(obj.matrix_world)
    return np.asarray(pts, float) @ M[:3, :3].T + M[:3, 3]


@pytest.mark.parametrize("kind", ["GGG", "AGG", "AAG"])
def test_poly_curve_with_transform_matches_the_solver(kind):
    """A POLY curve evaluates to its control points: the web must be exactly
    what the solver's own design run makes of the world-space points."""
    cu = make_curve("Arc", "POLY", **TRANSFORM)
    web = build(curve=cu, kind=kind)
    assert web.name == "Arc Web"
    assert np.allclose(np.array(web.matrix_world), np.eye(4))
    assert (web.gridshell.kind, web.gridshell.rows, web.gridshell.cols) == (kind, 6, 14)
    S = solver()
    pts = np.array(ARC, np.float32).astype(float)  # Blender stores control points in float32
    session, report = S.design.run({"kind": kind, "curve": world(cu, pts), "cols": 14, "rows": 6})
    P = web_array(web)
    assert P.shape == session.P.shape
    size = S.web.bbd(session.P)
    assert np.abs(P - session.P).max() < 1e-6 * size
    # the stored double-precision state is the solver's result itself
    stored = np.array(web["gridshell_state"]["P"].to_list()).reshape(P.shape)
    assert np.abs(stored - session.P).max() < 1e-12 * size
    assert web.gridshell.converged == report["converged"]


@pytest.mark.parametrize("spline", ["POLY", "NURBS", "BEZIER"])
def test_transform_is_applied(spline):
    """Building from a moved, rotated, scaled curve gives the moved web of the
    untransformed curve (the web conditions are similarity invariant)."""
    plain = make_curve("Plain", spline)
    moved = make_curve("Moved", spline, **TRANSFORM)
    w0 = web_array(build(curve=plain, kind="GGG"))
    w1 = web_array(build(curve=moved, kind="GGG"))
    expected = world(moved, w0.reshape(-1, 3)).reshape(w0.shape)
    size = solver().web.bbd(w1)
    assert np.abs(w1 - expected).max() < 1e-4 * size
    # first row starts and ends at the curve's world end points
    ends = world(moved, [ARC[0], ARC[-1]])
    assert np.linalg.norm(w1[0, 0] - ends[0]) < 0.02 * size
    assert np.linalg.norm(w1[0, -1] - ends[1]) < 0.02 * size
    assert bpy.context.active_object.name == "Moved Web"


def test_topology_and_family_attributes():
    web = build(curve=make_curve(), kind="AGG", faces="TRIS")
    me = web.data
    m, n = 6, 14
    assert len(me.vertices) == m * n
    assert len(me.polygons) == 2 * (m - 1) * (n - 1)
    F = np.array([p.vertices[:] for p in me.polygons])
    # every triangle is half of a quad split along the W diagonal (a, a+n+1)
    a = F.min(axis=1)
    assert all((f == [x, x + 1, x + n + 1]).all() or (f == [x, x + n + 1, x + n]).all()
               for f, x in zip(F, a))
    ed = np.array([e.vertices[:] for e in me.edges])
    ed.sort(axis=1)
    d = ed[:, 1] - ed[:, 0]
    V, U, Wd = (attribute(me, f"gridshell_{f}") for f in "VUW")
    assert V.sum() == m * (n - 1) and U.sum() == n * (m - 1) and Wd.sum() == (m - 1) * (n - 1)
    assert (d[V] == 1).all() and (d[U] == n).all() and (d[Wd] == n + 1).all()
    assert not (V & U).any() and not (V & Wd).any() and not (U & Wd).any()
    assert (V | U | Wd).all()
    # vertex i = r * cols + c: row 0 is the resampled curve, equally spaced
    P = web_array(web)
    steps = np.linalg.norm(np.diff(P[0], axis=0), axis=1)
    assert steps.std() < 0.02 * steps.mean()


def test_quads():
    web = build(curve=make_curve(), kind="GGG", faces="QUADS")
    me = web.data
    assert len(me.polygons) == 5 * 13
    assert all(len(p.vertices) == 4 for p in me.polygons)
    assert web.gridshell.faces == "QUADS"
    assert attribute(me, "gridshell_V").sum() == 6 * 13
    assert attribute(me, "gridshell_U").sum() == 14 * 5


@pytest.mark.parametrize("kind", ["GGG", "AAG"])
def test_stored_results_are_the_solvers_evaluation_of_the_mesh(kind):
    web = build(curve=make_curve(), kind=kind)
    S = solver()
    ev = S.evaluate(web_array(web), kind)
    pg = web.gridshell
    assert pg.E_c == pytest.approx(ev.E_c, rel=0.01, abs=0)
    assert pg.converged == (ev.E_c <= pg.tolerance)
    assert pg.fairness == pytest.approx(ev.E_fair_per_vertex, rel=1e-4, abs=0)
    for i, f in enumerate("VUW"):
        assert pg.angle_max[i] == pytest.approx(ev.angle_deg[f]["max"], rel=1e-3, abs=1e-6)
        assert pg.angle_mean[i] == pytest.approx(ev.angle_deg[f]["mean"], rel=1e-3, abs=1e-6)
    err = attribute(web.data, "gridshell_error").reshape(6, 14)
    assert np.allclose(err, ev.vertex_error, rtol=1e-4, atol=1e-5)
    assert (err[0] == 0).all() and (err[-1] == 0).all() and (err[:, 0] == 0).all()
    assert err[1:-1, 1:-1].max() > 0
    col = web.data.color_attributes.active_color
    assert col.name == "gridshell_error_color"
    assert (col.domain, col.data_type) == ("POINT", "FLOAT_COLOR")
    assert pg.seconds > 0 and pg.is_web and pg.source == "Arc"


def test_second_curve_and_guide_inputs():
    """curve2 and guide reach the solver: same web as the solver's own run."""
    S = solver()
    f32 = lambda pts: np.array(pts, np.float32).astype(float)  # noqa: E731
    V1 = [(x - 0.15 * np.sin(i / 2), y + 0.3, z + 0.2) for i, (x, y, z) in enumerate(ARC)]
    G = GUIDE
    web = build(curve=make_curve("V0"), curve2=make_curve("V1", pts=V1), kind="GGG")
    cu2 = S.curves.resample(f32(V1), 14)
    ref, _ = S.design.run({"kind": "GGG", "curve": f32(ARC), "curve2": cu2, "cols": 14, "rows": 6})
    assert np.abs(web_array(web) - ref.P).max() < 1e-5
    bpy.context.scene.gridshell.curve2 = None
    web = build(curve=bpy.data.objects["V0"], guide=make_curve("G", pts=G), kind="AGG")
    ref, _ = S.design.run({"kind": "AGG", "curve": f32(ARC), "guide": f32(G), "cols": 14, "rows": 6})
    assert web.gridshell.rows == 6 and ref.P.shape == (6, 14, 3)
    assert np.abs(web_array(web) - ref.P).max() < 1e-5
    assert "guide_points" in web["gridshell_state"]


def test_design_is_stored_as_json_with_cli_keys():
    import json

    web = build(curve=make_curve(), kind="AAG", lambda_fair=0.001)
    d = json.loads(web.gridshell.design)
    assert d["kind"] == "AAG" and d["cols"] == 14 and d["rows"] == 6
    assert d["curve"] == "Arc"
    assert d["lambda-fair"] == pytest.approx(0.001)
    assert d["lambda-appro"] is None  # left at the default: not "given"


def test_build_from_a_grid_mesh_strip():
    """A plain 2-row grid mesh (vertex order row-major) is a first strip."""
    base = web_array(build(curve=make_curve(), kind="GGG", rows=2))
    me = bpy.data.meshes.new("Strip")
    me.from_pydata(base.reshape(-1, 3).tolist(),
                   [(c, c + 1) for c in range(13)] + [(14 + c, 15 + c) for c in range(13)]
                   + [(c, c + 14) for c in range(14)] + [(c, c + 15) for c in range(13)], [])
    strip = bpy.data.objects.new("Strip", me)
    bpy.context.scene.collection.objects.link(strip)
    configure(kind="GGG", rows=5)
    bpy.context.scene.gridshell.curve = None
    bpy.context.view_layer.objects.active = strip
    assert bpy.ops.gridshell.build_web() == {"FINISHED"}
    web = bpy.context.active_object
    assert web.name == "Strip Web" and web.gridshell.rows == 5
    assert np.allclose(web_array(web)[0], base[0], atol=1e-2)


# --- bad input: an error, and nothing new in the file ------------------------

def _expect_error(match):
    before = datablock_counts()
    with pytest.raises(RuntimeError, match=match):
        bpy.ops.gridshell.build_web()
    assert datablock_counts() == before


def test_empty_curve():
    configure(curve=make_curve("Empty", pts=None))
    _expect_error("empty")


def test_two_point_curve():
    configure(curve=make_curve("Two", pts=[(0, 0, 0), (1, 0, 0)]))
    _expect_error("only 2 points")


def test_mesh_where_a_curve_is_expected():
    me = bpy.data.meshes.new("Box")
    me.from_pydata([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)], [], [(0, 1, 2, 3)])
    box = bpy.data.objects.new("Box", me)
    bpy.context.scene.collection.objects.link(box)
    configure(curve=box)  # Python bypasses the pointer's poll
    _expect_error("not a curve")


def test_mesh_that_is_not_a_grid_as_active_object():
    bpy.ops.mesh.primitive_cube_add()
    configure(curve=None)
    _expect_error("not a row-major grid")


def test_aag_curve_with_an_inflection():
    configure(curve=make_curve("S", pts=S_CURVE), kind="AAG")
    _expect_error("inflection")


def test_cyclic_curve():
    configure(curve=make_curve("Loop", cyclic=True))
    _expect_error("cyclic")


def test_straight_curve():
    configure(curve=make_curve("Line", pts=[(0, 0, 0), (1, 0, 0), (2, 0, 0), (3, 0, 0)]))
    _expect_error("straight")


def test_no_curve_at_all():
    """Build Web is greyed with the fix (it was enabled, then failed)."""
    configure(curve=None)
    bpy.context.view_layer.objects.active = None
    assert not bpy.types.GRIDSHELL_OT_build_web.poll(bpy.context)
    _expect_error("Set Curve in the Gridshell panel, or make a curve the active object")
    empty = bpy.data.objects.new("E", None)
    bpy.context.scene.collection.objects.link(empty)
    bpy.context.view_layer.objects.active = empty
    assert not bpy.types.GRIDSHELL_OT_build_web.poll(bpy.context)
    bpy.context.view_layer.objects.active = make_curve()
    assert bpy.types.GRIDSHELL_OT_build_web.poll(bpy.context)


def test_bad_guide_is_refused_before_anything_is_made():
    configure(curve=make_curve(), guide=make_curve("G", pts=S_CURVE), kind="AGG")
    _expect_error("inflection")


def test_bevelled_curve_uses_its_centre_line():
    plain = make_curve("Plain", "BEZIER")
    bev = make_curve("Bev", "BEZIER")
    bev.data.bevel_depth = 0.05
    w0 = web_array(build(curve=plain))
    w1 = web_array(build(curve=bev))
    assert np.allclose(w0, w1, atol=1e-6)
    assert bev.data.bevel_depth == pytest.approx(0.05)  # the user's curve is untouched


def test_guide_far_from_tangent_is_warned_about():
    """Paper Fig. 19: a guide whose binormals stand off the surface."""
    bad = [(0, 0, 0), (-0.2, 0.3, 0.0), (-0.3, 0.7, 0.0), (-0.3, 1.2, 0.0)]
    good = GUIDE
    web = build(curve=make_curve(), guide=make_curve("Bad", pts=bad), kind="AGG")
    assert "Fig. 19" in web.gridshell.warning
    web = build(curve=bpy.data.objects["Arc"], guide=make_curve("Good", pts=good), kind="AGG")
    assert web.gridshell.rows == 6  # a web the check can judge (4 rows at least)
    assert "Fig. 19" not in web.gridshell.warning


def test_build_that_stops_early_reports_a_warning(capfd):
    """A guide leaving ARC along +y folds the first strip by row 6: Build Web
    keeps the last clean web and its report is a warning saying so."""
    folding = [(0, 0, 0), (0.0, 0.3, 0.3), (0.0, 0.5, 0.7), (0.0, 0.55, 1.2)]
    capfd.readouterr()
    web = build(curve=make_curve(), guide=make_curve("G", pts=folding), kind="AGG")
    printed = capfd.readouterr()
    assert web.gridshell.rows < 6
    report = [l for l in (printed.out + printed.err).splitlines() if l.startswith("Warning: built")]
    assert len(report) == 1 and "growth stopped:" in report[0] and "folds over" in report[0]
    assert "growth stopped:" in web.gridshell.warning
