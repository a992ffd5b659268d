"""Export Fabrication, Show Flat Slats, trim from selection, offending faces, the panel."""
from __future__ import annotations

import csv
import json
import os
import subprocess
import types

import numpy as np
import pytest

import bpy

from gs_helpers import RecordingLayout, addon, attribute, build, coords, datablock_counts, make_curve, \
    solver, stored_P

FILES = ("slats.csv", "nodes.csv", "slats.svg", "slats.dxf", "report.json")
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
VENV_PY = os.path.join(ROOT, ".venv", "bin", "python")
STRESS_ATTR = "gridshell_stress"


def web_of(kind="GGG", **kw):
    return build(curve=make_curve(), kind=kind, **kw)


def cli(args):
    """The installed extension's own command line, in-process: exit code."""
    import importlib

    return importlib.import_module(solver().__name__ + ".cli").main(["fabricate", *args])


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def export_obj(tmp_path, name="web.obj"):
    path = tmp_path / name
    assert bpy.ops.gridshell.export_web(filepath=str(path)) == {"FINISHED"}
    return path


def listing(d):
    return sorted(os.listdir(d)) if os.path.isdir(d) else None


@pytest.mark.parametrize("kind, settings, cli_args, scale, moved", [
    ("GGG", {}, [], 1.0, False),
    ("AAG", {"every": 2, "use_material": True, "youngs_modulus": 11.0, "allowable_stress": 24.0,
             "auto_width": False, "width": 0.03, "shift": "W"},
     ["--every", "2", "--material", "11.0,24.0", "--width", "0.03", "--shift", "W"], 0.01, True),
    ("AGG", {"use_material": True, "youngs_modulus": 11.0, "allowable_stress": 8.0,
             "auto_thickness": False, "thickness": 0.004, "trim": "V:1:4,U:2:11"},
     ["--material", "11.0,8.0", "--thickness", "0.004", "--trim", "V:1:4,U:2:11"], 1.0, False),
])
def test_export_writes_the_command_lines_files(tmp_path, kind, settings, cli_args, scale, moved):
    web = web_of(kind)
    if moved:  # world coordinates, as Export Web OBJ writes them
        web.location = (1.5, -2.0, 0.25)
        web.rotation_euler = (0.0, 0.0, 0.3)
        bpy.context.view_layer.update()
    bpy.context.scene.unit_settings.scale_length = scale
    fab = web.gridshell.fabrication
    for k, v in settings.items():
        setattr(fab, k, v)
    out = tmp_path / "blender"
    objects = datablock_counts()
    assert bpy.ops.gridshell.export_fabrication(directory=str(out)) == {"FINISHED"}
    assert datablock_counts() == objects  # no objects, only files
    assert listing(out) == sorted(FILES)
    obj = export_obj(tmp_path)
    ref = tmp_path / "cli"
    assert cli([str(obj), "--unit-scale", repr(scale), *cli_args, "--out", str(ref)]) == 0
    for name in FILES:  # the same solver on the same doubles: the same bytes
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name
    rep = json.loads((out / "report.json").read_text())
    assert rep["unit_scale"] == scale and rep["kind"] == kind
    if "use_material" in settings:
        assert rep["worst_stress"] is not None
        rows = read_csv(out / "slats.csv")
        assert all(r["stress"] and r["pass"] in ("true", "false") for r in rows)
    # the summary the panel shows
    assert fab.has_report and fab.slats == rep["counts"]["slats"] and fab.nodes == rep["counts"]["nodes"]
    assert fab.worst_deviation == pytest.approx(rep["worst_deviation"]["deviation"])
    assert fab.failures == len(rep["failures"])
    assert bpy.path.abspath(fab.directory) == bpy.path.abspath(str(out))


@pytest.mark.skipif(not os.path.exists(VENV_PY), reason="no .venv (solver environment)")
def test_export_agrees_with_the_command_line_subprocess(tmp_path):
    """The repository's CLI in its own environment (other NumPy/SciPy builds):
    the same rows and counts, numerically."""
    web = web_of("AGG")
    fab = web.gridshell.fabrication
    fab.use_material = True
    fab.every = 2
    out = tmp_path / "blender"
    assert bpy.ops.gridshell.export_fabrication(directory=str(out)) == {"FINISHED"}
    obj = export_obj(tmp_path)
    ref = tmp_path / "cli"
    r = subprocess.run([VENV_PY, "-m", "solver", "fabricate", str(obj), "--every", "2",
                        "--material", "11,24", "--out", str(ref)], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    a, b = read_csv(out / "slats.csv"), read_csv(ref / "slats.csv")
    assert [r["slat"] for r in a] == [r["slat"] for r in b]
    for ra, rb in zip(a, b):
        assert (ra["family"], ra["type"], ra["pass"]) == (rb["family"], rb["type"], rb["pass"])
        for key in ("length", "width", "stress"):
            assert float(ra[key]) == pytest.approx(float(rb[key]), rel=1e-6, abs=0)
        assert float(ra["deviation"]) == pytest.approx(float(rb["deviation"]), rel=1e-4, abs=1e-9)
    ja, jb = json.loads((out / "report.json").read_text()), json.loads((ref / "report.json").read_text())
    assert ja["counts"] == jb["counts"] and ja["failures"] == jb["failures"]
    assert ja["checks"] == jb["checks"]
    na, nb = read_csv(out / "nodes.csv"), read_csv(ref / "nodes.csv")
    assert [(r["node"], r["slats"]) for r in na] == [(r["node"], r["slats"]) for r in nb]


def _no_output(tmp_path, d):
    assert listing(d) is None or listing(d) == []
    leftovers = [p for p in tmp_path.rglob("*") if p.name.startswith(".fabricate-")]
    assert not leftovers


@pytest.mark.parametrize("kw, match", [
    ({"width": 50.0}, "spacing"),
    ({"every": 4}, "every 4 keeps"),
    ({"material": "eleven"}, "material"),
    ({"material": "11,-3"}, "positive"),
    ({"trim": "V:1"}, "trim"),
])
def test_bad_input_writes_nothing(tmp_path, kw, match):
    web = web_of("GGG")  # 6 rows: 4 inner rows
    P = stored_P(web)
    before = datablock_counts()
    for op in (bpy.ops.gridshell.export_fabrication, bpy.ops.gridshell.show_flat_slats):
        d = tmp_path / "out"
        args = dict(kw, directory=str(d)) if op is bpy.ops.gridshell.export_fabrication else kw
        with pytest.raises(RuntimeError, match=match):
            op(**args)
        _no_output(tmp_path, d)
        assert datablock_counts() == before
    assert not web.gridshell.fabrication.has_report
    assert np.array_equal(stored_P(web), P)


def test_bad_settings_are_reported_like_overrides(tmp_path):
    web = web_of("GGG")
    fab = web.gridshell.fabrication
    # a zero width, modulus or stress cannot be set (it passed the field and
    # was then refused by the export)
    fab.width, fab.thickness, fab.youngs_modulus, fab.allowable_stress = 0.0, 0.0, 0.0, 0.0
    assert min(fab.width, fab.thickness, fab.youngs_modulus, fab.allowable_stress) > 0
    fab.auto_width, fab.width = False, 50.0
    with pytest.raises(RuntimeError, match="spacing"):
        bpy.ops.gridshell.export_fabrication(directory=str(tmp_path / "out"))
    _no_output(tmp_path, tmp_path / "out")
    # an explicit operator value wins over the settings
    assert bpy.ops.gridshell.export_fabrication(directory=str(tmp_path / "out"), width=0.02) == {"FINISHED"}
    rows = read_csv(tmp_path / "out" / "slats.csv")
    assert {float(r["width"]) for r in rows} == {0.02}


def test_unwritable_directories(tmp_path):
    web_of("GGG")
    f = tmp_path / "a_file"
    f.write_text("keep")
    with pytest.raises(RuntimeError, match="not a directory"):
        bpy.ops.gridshell.export_fabrication(directory=str(f))
    assert f.read_text() == "keep"
    with pytest.raises(RuntimeError, match="does not exist"):
        bpy.ops.gridshell.export_fabrication(directory=str(tmp_path / "a_file" / "sub"))
    with pytest.raises(RuntimeError, match="does not exist"):
        bpy.ops.gridshell.export_fabrication(directory=str(tmp_path / "no" / "such"))
    with pytest.raises(RuntimeError, match="no output directory"):
        bpy.ops.gridshell.export_fabrication(directory="")
    assert sorted(os.listdir(tmp_path)) == ["a_file"]
    if os.geteuid() != 0:  # root writes anywhere
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        try:
            with pytest.raises(RuntimeError, match="cannot write"):
                bpy.ops.gridshell.export_fabrication(directory=str(ro))
            assert os.listdir(ro) == []
        finally:
            ro.chmod(0o700)


def test_no_active_web(tmp_path):
    web = web_of("GGG")
    make_curve("Other")
    bpy.context.view_layer.objects.active = bpy.data.objects["Other"]
    for op in (bpy.ops.gridshell.export_fabrication, bpy.ops.gridshell.show_flat_slats,
               bpy.ops.gridshell.select_offending_faces):
        assert not op.poll()
    with pytest.raises(RuntimeError, match="Gridshell web"):
        bpy.ops.gridshell.export_fabrication(directory=str(tmp_path / "out"))
    bpy.context.view_layer.objects.active = None
    with pytest.raises(RuntimeError):
        bpy.ops.gridshell.show_flat_slats()
    assert listing(tmp_path / "out") is None
    assert not [c for c in bpy.data.collections if "Flat" in c.name]
    assert not web.gridshell.fabrication.has_report


def flat_slat_lengths(obj):
    """Per slat of a flat family object: the length of the midpoint polyline
    of its rulings (vertices a_i, b_i interleaved, slat after slat)."""
    X = coords(obj)
    M = np.array(obj.matrix_world)
    Xw = X @ M[:3, :3].T + M[:3, 3]
    slat = attribute(obj.data, "gridshell_slat").astype(int)
    nfaces = np.bincount(slat)
    out, off = [], 0
    for nf in nfaces:
        k = nf + 1
        v = Xw[off:off + 2 * k]
        c = 0.5 * (v[0::2] + v[1::2])
        out.append(float(np.linalg.norm(np.diff(c, axis=0), axis=1).sum()))
        off += 2 * k
    assert off == len(X)
    return out, Xw


@pytest.mark.parametrize("kind, scale", [("GGG", 1.0), ("AAG", 0.001)])
def test_show_flat_slats(tmp_path, kind, scale):
    web = web_of(kind)
    bpy.context.scene.unit_settings.scale_length = scale
    fab = web.gridshell.fabrication
    fab.every = 2
    P = stored_P(web)
    assert bpy.ops.gridshell.show_flat_slats() == {"FINISHED"}
    assert fab.has_report and "Flat Slats" in fab.report_source
    assert bpy.ops.gridshell.export_fabrication(directory=str(tmp_path / "out")) == {"FINISHED"}
    rows = read_csv(tmp_path / "out" / "slats.csv")
    coll = bpy.data.collections[f"{web.name} Flat Slats"]
    objs = {o["gridshell_family"]: o for o in coll.objects}
    assert set(objs) == {r["family"] for r in rows} == {"V", "U", "W"}
    for fam, obj in objs.items():
        assert obj.type == "MESH" and obj.name == f"{web.name} Flat {fam}"
        want = [r for r in rows if r["family"] == fam]
        assert obj["gridshell_slat_ids"].split() == [r["slat"] for r in want]
        lengths, Xw = flat_slat_lengths(obj)
        csv_len = np.array([float(r["length"]) for r in want])
        assert np.allclose(lengths, csv_len, rtol=1e-6, atol=0)
        assert np.allclose(np.array(obj["gridshell_slat_lengths"].to_list()), csv_len, rtol=1e-8)
        assert np.ptp(Xw[:, 2]) == 0.0  # flat: z constant
        assert STRESS_ATTR not in obj.data.attributes  # no material
        node = attribute(obj.data, "gridshell_node").astype(bool)
        assert node.any()
        # beside the web, not on it
        assert Xw[:, 0].min() > P[..., 0].max()
    assert np.array_equal(stored_P(web), P)
    assert bpy.context.active_object == web


def test_flat_slats_stress_colour(tmp_path):
    web = web_of("AGG")
    fab = web.gridshell.fabrication
    fab.use_material, fab.youngs_modulus, fab.allowable_stress = True, 11.0, 8.0
    assert bpy.ops.gridshell.show_flat_slats() == {"FINISHED"}
    assert bpy.ops.gridshell.export_fabrication(directory=str(tmp_path / "out")) == {"FINISHED"}
    rows = {r["slat"]: r for r in read_csv(tmp_path / "out" / "slats.csv")}
    for obj in bpy.data.collections[f"{web.name} Flat Slats"].objects:
        me = obj.data
        assert STRESS_ATTR in me.attributes
        col = me.color_attributes["gridshell_stress_color"]
        assert (col.domain, col.data_type) == ("POINT", "FLOAT_COLOR")
        assert me.color_attributes.active_color.name == "gridshell_stress_color"
        rgba = np.zeros(len(me.vertices) * 4)
        col.data.foreach_get("color", rgba)
        assert np.isfinite(rgba).all() and len(np.unique(rgba.reshape(-1, 4), axis=0)) > 1
        stress = attribute(me, STRESS_ATTR)
        slat_face = attribute(me, "gridshell_slat").astype(int)
        ids = obj["gridshell_slat_ids"].split()
        peaks = np.array(obj["gridshell_slat_stress"].to_list())
        off = 0
        for i, sid in enumerate(ids):
            k = int((slat_face == i).sum()) + 1
            assert stress[off:off + 2 * k].max() == pytest.approx(float(rows[sid]["stress"]), rel=1e-5, abs=0)
            assert peaks[i] == pytest.approx(float(rows[sid]["stress"]), rel=1e-8, abs=0)
            off += 2 * k
    assert fab.has_stress and fab.worst_stress > 0


def test_show_flat_slats_again_replaces_our_objects_only():
    web = web_of("GGG")
    other = make_curve("Untouched")
    assert bpy.ops.gridshell.extract_slats(width=0.03) == {"FINISHED"}
    bpy.context.view_layer.objects.active = web
    assert bpy.ops.gridshell.show_flat_slats() == {"FINISHED"}
    coll = bpy.data.collections["Arc Web Flat Slats"]
    mine = bpy.data.objects.new("Mine", None)
    coll.objects.link(mine)
    extracted = sorted(o.name for o in bpy.data.collections["Arc Web Slats"].objects)
    n_meshes = len(bpy.data.meshes)
    v_before = len(bpy.data.objects["Arc Web Flat V"].data.vertices)
    assert bpy.ops.gridshell.show_flat_slats(every=2) == {"FINISHED"}
    names = sorted(o.name for o in coll.objects)
    assert names == ["Arc Web Flat U", "Arc Web Flat V", "Arc Web Flat W", "Mine"]
    assert len(bpy.data.objects["Arc Web Flat V"].data.vertices) < v_before  # the new layout
    assert len(bpy.data.meshes) == n_meshes  # old meshes removed, not orphaned
    assert sorted(o.name for o in bpy.data.collections["Arc Web Slats"].objects) == extracted
    assert bpy.data.objects["Untouched"] == other and "Mine" in bpy.data.objects
    assert len([c for c in bpy.data.collections if c.name.startswith("Arc Web Flat Slats")]) == 1


def test_trim_from_selection(tmp_path):
    web = web_of("GGG")
    m, n = web.gridshell.rows, web.gridshell.cols
    sel = np.zeros(m * n, dtype=bool)
    for r, c in ((1, 2), (4, 9), (2, 5)):
        sel[r * n + c] = True
    web.data.vertices.foreach_set("select", sel)
    assert bpy.ops.gridshell.fabrication_trim() == {"FINISHED"}
    fab = web.gridshell.fabrication
    assert fab.trim == "V:1:4,U:2:9,W:1:5"
    out = tmp_path / "out"
    assert bpy.ops.gridshell.export_fabrication(directory=str(out)) == {"FINISHED"}
    ref = tmp_path / "cli"
    assert cli([str(export_obj(tmp_path)), "--trim", fab.trim, "--out", str(ref)]) == 0
    assert (out / "slats.csv").read_bytes() == (ref / "slats.csv").read_bytes()
    assert bpy.ops.gridshell.fabrication_trim(clear=True) == {"FINISHED"}
    assert fab.trim == ""
    web.data.vertices.foreach_set("select", np.zeros(m * n, dtype=bool))
    with pytest.raises(RuntimeError, match="at least two"):
        bpy.ops.gridshell.fabrication_trim()


def test_offending_faces_are_selected_and_reported(tmp_path):
    web = web_of("GGG", rows=8)
    assert bpy.ops.gridshell.select_offending_faces() == {"FINISHED"}
    sel = np.zeros(len(web.data.polygons), dtype=bool)
    web.data.polygons.foreach_get("select", sel)
    assert not sel.any() and web.gridshell.fabrication.flipped_faces == 0
    # fold one inner vertex over its neighbour: flipped faces
    m, n = web.gridshell.rows, web.gridshell.cols
    X = coords(web)
    P = X.reshape(m, n, 3).copy()
    X[4 * n + 6] = P[4, 6] + 1.7 * (P[4, 7] - P[4, 6])
    web.data.vertices.foreach_set("co", X.astype(np.float32).reshape(-1))
    web.data.update()
    assert bpy.ops.gridshell.select_offending_faces() == {"FINISHED"}
    checks = solver().meshcheck.check_web(coords(web).reshape(m, n, 3))
    quads = set(checks["flipped_faces"]) | {q for p in checks["self_intersections"] for q in p}
    assert quads
    web.data.polygons.foreach_get("select", sel)
    Q = (m - 1) * (n - 1)
    assert set(np.nonzero(sel)[0].tolist()) == quads | {q + Q for q in quads}
    fab = web.gridshell.fabrication
    assert (fab.flipped_faces, fab.intersecting_pairs) == (len(checks["flipped_faces"]),
                                                           len(checks["self_intersections"]))
    # and the export's report names the same faces
    assert bpy.ops.gridshell.export_fabrication(directory=str(tmp_path / "out"), width=0.02) == {"FINISHED"}
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    assert rep["checks"]["flipped_faces"] == checks["flipped_faces"]
    # slat collisions reach the panel too (they were only in report.json)
    assert fab.slat_collisions == len(rep["checks"]["slat_collisions"])
    if fab.slat_collisions:
        assert "pairs of slats collide" in "\n".join(draw("GRIDSHELL_PT_fabrication").texts())


def test_a_warning_report_says_why(tmp_path, capfd):
    """An implausible unit scale made Export Fabrication's report a WARNING
    whose line named no problem (the unit-scale check was left out of it)."""
    web_of("GGG")
    bpy.context.scene.unit_settings.scale_length = 0.001  # a 3 m web taken as 3 mm
    capfd.readouterr()
    assert bpy.ops.gridshell.export_fabrication(directory=str(tmp_path / "out")) == {"FINISHED"}
    line = next(l for l in capfd.readouterr().out.splitlines() if "fabrication files" in l)
    assert line.startswith("Warning:") and "check the unit scale" in line and "Unit Scale" in line, line


def draw(name, context=None):
    layout = RecordingLayout()
    getattr(bpy.types, name).draw(types.SimpleNamespace(layout=layout), context or bpy.context)
    return layout


def test_fabrication_panel(tmp_path):
    cls = bpy.types.GRIDSHELL_PT_fabrication
    assert (cls.bl_space_type, cls.bl_region_type, cls.bl_category) == ("VIEW_3D", "UI", "Gridshell")
    assert cls.bl_parent_id == "GRIDSHELL_PT_web"
    assert not cls.poll(bpy.context)
    web = web_of("AGG")
    assert cls.poll(bpy.context)
    layout = draw("GRIDSHELL_PT_fabrication")
    assert {"every", "auto_width", "width", "auto_thickness", "thickness", "use_material",
            "youngs_modulus", "allowable_stress", "shift", "trim"} <= set(layout.props())
    assert {"gridshell.export_fabrication", "gridshell.show_flat_slats", "gridshell.fabrication_trim",
            "gridshell.select_offending_faces"} <= set(layout.ops())
    assert "No fabrication report yet" in layout.texts()
    fab = web.gridshell.fabrication
    fab.use_material, fab.allowable_stress = True, 1.0  # everything fails
    assert bpy.ops.gridshell.export_fabrication(directory=str(tmp_path / "out")) == {"FINISHED"}
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    text = "\n".join(draw("GRIDSHELL_PT_fabrication").texts())
    assert f"{rep['counts']['slats']} slats" in text and f"{rep['counts']['nodes']} nodes" in text
    assert "Worst deviation" in text and rep["worst_deviation"]["slat"] in text
    # lengths carry the scene's unit (they were bare numbers, also in Imperial)
    total = rep["total_length"]["all"]
    assert f"Total length {bpy.utils.units.to_string('METRIC', 'LENGTH', total, precision=4)}" in text
    assert " m, width " in text or " cm" in text or " mm" in text, text
    bpy.context.scene.unit_settings.system = "IMPERIAL"
    text_imperial = "\n".join(draw("GRIDSHELL_PT_fabrication").texts())
    assert "Total length" in text_imperial and "'" in text_imperial.split("Total length")[1][:15]
    bpy.context.scene.unit_settings.system = "NONE"
    assert f"Total length {total:.4g}," in "\n".join(draw("GRIDSHELL_PT_fabrication").texts())
    bpy.context.scene.unit_settings.system = "METRIC"
    assert f"Worst stress {rep['worst_stress']['stress_MPa']:.3g} MPa" in text
    assert f"{len(rep['failures'])} slats over the allowable" in text
    assert "No flipped or self-intersecting faces" in text
    # the file browser's side panel draws the same settings
    op_layout = RecordingLayout()
    bpy.types.GRIDSHELL_OT_export_fabrication.draw(types.SimpleNamespace(layout=op_layout), bpy.context)
    assert "youngs_modulus" in op_layout.props()


def test_export_menu_entry():
    mod = addon().operators.export_fabrication
    assert mod.menu_func in bpy.types.TOPBAR_MT_file_export._dyn_ui_initialize()
    layout = RecordingLayout()
    mod.menu_func(types.SimpleNamespace(layout=layout), bpy.context)
    assert layout.ops() == ["gridshell.export_fabrication"]


def test_no_active_web_is_one_clear_error_wherever_an_operator_meets_it():
    """Scripts can call operators' code with no active web (the polls stop
    the UI): the session loader and the fabrication settings both name the
    problem instead of failing on None."""
    ops = addon().operators
    err = solver().errors.InputError
    for call in (lambda: ops.webstate.load_session(None),
                 lambda: ops.fabrication_common.settings(None)):
        with pytest.raises(err, match="no active Gridshell web: select one"):
            call()


def test_a_thickness_override_alone_is_used_and_a_width_alone_leaves_the_thickness(tmp_path):
    """The operator's thickness override was taken only when a width was given
    too: ``thickness=0.008`` alone cut the auto thickness, and ``width=0.02``
    alone replaced the web's auto thickness (width / 10) by the operator's
    default 0.005."""
    web_of("GGG")
    reps = {}
    for key, kw in (("plain", {}), ("t", {"thickness": 0.008}), ("w", {"width": 0.02})):
        assert bpy.ops.gridshell.export_fabrication(directory=str(tmp_path / key), **kw) == {"FINISHED"}
        reps[key] = json.loads((tmp_path / key / "report.json").read_text())
    plain = reps["plain"]
    assert plain["thickness"] == pytest.approx(plain["width"] / 10.0, rel=1e-9, abs=0)  # the CLI's default
    assert reps["t"]["thickness"] == pytest.approx(0.008, rel=1e-6, abs=0)
    assert reps["t"]["width"] == pytest.approx(plain["width"], rel=1e-12, abs=0)  # the auto width stays
    assert reps["w"]["width"] == pytest.approx(0.02, rel=1e-6, abs=0)
    assert reps["w"]["thickness"] == pytest.approx(0.002, rel=1e-6, abs=0)  # auto: width / 10


def test_flat_slats_stress_colour_is_stress_over_the_allowable():
    """The colour of a flat slat vertex was its stress scaled by Young's
    modulus, not by the allowable stress: red did not mean "over the
    allowable"."""
    web = web_of("AGG")
    fab = web.gridshell.fabrication
    fab.use_material, fab.youngs_modulus, fab.allowable_stress = True, 11.0, 30.0
    assert bpy.ops.gridshell.show_flat_slats() == {"FINISHED"}
    webmesh = addon().operators.webmesh
    for obj in bpy.data.collections[f"{web.name} Flat Slats"].objects:
        me = obj.data
        stress = attribute(me, STRESS_ATTR)
        rgba = np.zeros(len(me.vertices) * 4)
        me.color_attributes["gridshell_stress_color"].data.foreach_get("color", rgba)
        want = webmesh.error_colors(stress / 30.0, top=1.0)
        assert np.abs(rgba.reshape(-1, 4) - want).max() < 1e-6, obj.name
        assert (stress < 30.0).any() and (stress > 0).any()  # not all clipped at red


def test_flat_slat_node_flags_mark_every_node(tmp_path):
    """The gridshell_node flags of the flat slats missed each slat's first
    node (a cut sheet's first drilling mark unflagged)."""
    web = web_of("GGG")
    web.gridshell.fabrication.every = 2
    assert bpy.ops.gridshell.show_flat_slats() == {"FINISHED"}
    assert bpy.ops.gridshell.export_fabrication(directory=str(tmp_path / "out")) == {"FINISHED"}
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    nodes_of = {s["slat"]: s["nodes"] for s in rep["slats"]}
    for obj in bpy.data.collections[f"{web.name} Flat Slats"].objects:
        node = attribute(obj.data, "gridshell_node").astype(bool)
        slat_face = attribute(obj.data, "gridshell_slat").astype(int)
        off = 0
        for i, sid in enumerate(obj["gridshell_slat_ids"].split()):
            k = int((slat_face == i).sum()) + 1
            assert int(node[off:off + 2 * k].sum()) == 2 * nodes_of[sid], (obj.name, sid)
            off += 2 * k
        assert off == len(node)


def test_extract_slats_default_width_is_a_quarter_of_v0s_mean_edge():
    """Extract Slats with no width (0) must use a quarter of V_0's mean edge
    length of the web in world coordinates; a mutant took another row or
    factor and the preview's ribbons disagreed with the documented default."""
    web = web_of("GGG")
    web.location, web.scale = (1.0, -0.5, 0.25), (1.5, 1.5, 1.5)
    bpy.context.view_layer.update()
    Pw = addon().operators.export_web.web_positions(web)
    width = 0.25 * solver().web.reference_length(Pw[0])
    ref = solver().slats.extract_slats(Pw, "GGG", width=width)
    assert bpy.ops.gridshell.extract_slats() == {"FINISHED"}
    for fam in ("V", "U", "W"):
        if not ref[fam]:
            continue
        obj = bpy.data.objects[f"{web.name} Slats {fam}"]
        want = np.concatenate([s.vertices for s in ref[fam]])
        X = coords(obj)
        M = np.array(obj.matrix_world)
        Xw = X @ M[:3, :3].T + M[:3, 3]
        assert Xw.shape == want.shape and np.abs(Xw - want).max() < 1e-5, fam
