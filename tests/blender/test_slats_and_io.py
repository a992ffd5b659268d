"""Extract Slats, Import/Export Web OBJ, design files."""
from __future__ import annotations

import json
import sys

import numpy as np
import pytest

import bpy

from gs_helpers import ARC, MODULE, attribute, build, check_consistent, configure, coords, datablock_counts, \
    make_curve, solver, stored_P, web_array


def islands(me):
    """Connected face sets of a mesh (by shared vertices)."""
    parent = list(range(len(me.vertices)))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for e in me.edges:
        a, b = find(e.vertices[0]), find(e.vertices[1])
        parent[a] = b
    return [find(p.vertices[0]) for p in me.polygons]


@pytest.mark.parametrize("every", [1, 2])
def test_extract_slats(every):
    web = build(curve=make_curve(), kind="AAG", rows=8, cols=16)
    P = stored_P(web)
    assert bpy.ops.gridshell.extract_slats(every=every, width=0.05) == {"FINISHED"}
    coll = bpy.data.collections["Arc Web Slats"]
    objs = {o["gridshell_family"]: o for o in coll.objects}
    assert set(objs) == {"V", "U", "W"}
    ref = solver().slats.extract_slats(P, "AAG", every=every, width=0.05)
    for fam, obj in objs.items():
        me = obj.data
        assert obj.name == f"Arc Web Slats {fam}"
        slat = attribute(me, "gridshell_slat").astype(int)
        assert len(slat) == len(me.polygons)
        k = len(ref[fam])
        assert sorted(set(slat.tolist())) == list(range(k))
        # each slat is one connected ribbon, and different slats are separate
        isl = np.array(islands(me))
        for i in range(k):
            assert len(set(isl[slat == i])) == 1
        assert len(set(isl.tolist())) == k
        lengths = np.array(obj["gridshell_slat_lengths"].to_list())
        assert np.allclose(lengths, [s.length for s in ref[fam]])
        assert obj["gridshell_slat_ids"].split() == [s.id for s in ref[fam]]
        verts = np.concatenate([s.vertices for s in ref[fam]])
        assert np.abs(coords(obj) - verts).max() < 1e-5
    # the web itself is untouched
    assert np.array_equal(stored_P(web), P)
    assert bpy.context.active_object == web


def test_slats_of_a_scaled_web_have_the_width_asked_for():
    """The slat objects copied the web's world matrix: with the web scaled 2x
    (or under a scaled parent) they were twice as wide and thick as asked,
    while Export Fabrication cut the asked width along the world geometry."""
    web = build(curve=make_curve(), kind="AAG", rows=8, cols=16)
    parent = bpy.data.objects.new("Frame", None)
    bpy.context.scene.collection.objects.link(parent)
    parent.scale = (1.5, 1.5, 1.5)
    web.parent = parent
    web.scale = (2.0, 2.0, 2.0)
    web.rotation_euler = (0.3, 0.0, 0.7)
    bpy.context.view_layer.update()
    bpy.context.view_layer.objects.active = web
    assert bpy.ops.gridshell.extract_slats(every=1, width=0.03, thickness=0.004) == {"FINISHED"}
    M = np.array(web.matrix_world)
    Pw = stored_P(web).reshape(-1, 3) @ M[:3, :3].T + M[:3, 3]
    ref = solver().slats.extract_slats(Pw.reshape(8, 16, 3), "AAG", every=1, width=0.03,
                                       thickness=0.004)
    for obj in bpy.data.collections["Arc Web Slats"].objects:
        fam = obj["gridshell_family"]
        Mo = np.array(obj.matrix_world)
        X = coords(obj) @ Mo[:3, :3].T + Mo[:3, 3]  # where the slat is in the scene
        verts = np.concatenate([sl.vertices for sl in ref[fam]])
        assert np.abs(X - verts).max() < 1e-5 * 6  # float32 mesh at 3x scale
        lengths = np.array(obj["gridshell_slat_lengths"].to_list())
        assert np.allclose(lengths, [sl.length for sl in ref[fam]])


def test_extract_slats_again_replaces_our_slats_only():
    web = build(curve=make_curve(), kind="GGG")
    bpy.ops.gridshell.extract_slats(width=0.03)
    coll = bpy.data.collections["Arc Web Slats"]
    mine = bpy.data.objects.new("Mine", None)
    coll.objects.link(mine)
    bpy.context.view_layer.objects.active = web
    bpy.ops.gridshell.extract_slats(width=0.03, thickness=0.01)
    names = sorted(o.name for o in coll.objects)
    assert names == ["Arc Web Slats U", "Arc Web Slats V", "Arc Web Slats W", "Mine"]
    solid = bpy.data.objects["Arc Web Slats V"].data
    assert len(solid.vertices) == 4 * 12 * 4  # 4 inner rows x 12 inner vertices x 4 corners


def test_extract_slats_bad_width_creates_nothing():
    build(curve=make_curve(), kind="GGG", rows=3)  # one inner row only: too small
    before = datablock_counts()
    with pytest.raises(RuntimeError, match="too few inner vertices"):
        bpy.ops.gridshell.extract_slats(width=0.03)
    assert datablock_counts() == before


def test_export_is_the_solvers_writer_bit_for_bit(tmp_path):
    web = build(curve=make_curve(), kind="AGG")
    out = tmp_path / "out.obj"
    assert bpy.ops.gridshell.export_web(filepath=str(out)) == {"FINISHED"}
    ref = tmp_path / "ref.obj"
    solver().objio.write_web_obj(str(ref), stored_P(web), "AGG")
    assert out.read_bytes() == ref.read_bytes()


def test_import_export_round_trip(tmp_path):
    S = solver()
    P = S.design.run({"kind": "AAG", "curve": np.array(ARC), "cols": 12, "rows": 5})[0].P
    src = tmp_path / "AAG web.obj"
    S.objio.write_web_obj(str(src), P, "AAG")
    assert bpy.ops.gridshell.import_web(filepath=str(src)) == {"FINISHED"}
    web = bpy.context.active_object
    assert web.name == "AAG web" and web.gridshell.kind == "AAG"
    check_consistent(web, 5, 12)
    assert np.array_equal(stored_P(web), P)
    assert np.abs(web_array(web) - P).max() < 1e-6
    out = tmp_path / "again.obj"
    assert bpy.ops.gridshell.export_web(filepath=str(out)) == {"FINISHED"}
    assert out.read_bytes() == src.read_bytes()
    # and an imported web continues like any other
    assert bpy.ops.gridshell.propagate(rows=1) == {"FINISHED"}
    check_consistent(web, 6, 12)


def test_import_a_web_on_the_mirrored_diagonal(tmp_path):
    """A web file whose W runs (r, c) -> (r+1, c-1) (the paper's AGG.obj) was
    imported as it was, so every operator took the wrong diagonal (its E_c
    shown as 0.3, Optimize pulling it off its surface). It is imported in
    the main orientation, with a note."""
    S = solver()
    P = S.design.run({"kind": "AAG", "curve": np.array(ARC), "cols": 12, "rows": 5})[0].P
    src = tmp_path / "mirrored.obj"
    S.objio.write_web_obj(str(src), S.web.mirror(P), "AAG")
    src.write_text(src.read_text().split("\n", 1)[1])  # header-less, as the paper's files are
    notes = []
    mod = sys.modules[MODULE + ".operators.import_web"]
    web = mod.import_web(bpy.context, str(src), cols=12, kind="AAG", notes=notes)
    mod.webstate.evaluate_and_show(web, None, 0.0)  # as the operator does
    check_consistent(web, 5, 12)
    assert np.array_equal(stored_P(web), P)
    assert len(notes) == 1 and "mirrored diagonal" in notes[0] and "column 11 - c" in notes[0]
    assert S.energy.evaluate(stored_P(web), "AAG").E_c < 1e-8
    # a file in the main orientation gets no note
    main = tmp_path / "main.obj"
    S.objio.write_web_obj(str(main), P, "AAG")
    notes = []
    assert np.array_equal(stored_P(mod.import_web(bpy.context, str(main), notes=notes)), P)
    assert notes == []


def test_import_headerless_file_needs_cols_and_kind(tmp_path):
    S = solver()
    P = S.design.run({"kind": "GGG", "curve": np.array(ARC), "cols": 10, "rows": 4})[0].P
    f = tmp_path / "plain.obj"
    f.write_text("# 40 vertices\n" + "".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in P.reshape(-1, 3).tolist()))
    before = datablock_counts()
    with pytest.raises(RuntimeError, match="--cols|row length"):
        bpy.ops.gridshell.import_web(filepath=str(f))
    with pytest.raises(RuntimeError, match="which kind"):
        bpy.ops.gridshell.import_web(filepath=str(f), cols=10)
    assert datablock_counts() == before
    assert bpy.ops.gridshell.import_web(filepath=str(f), cols=10, kind="GGG") == {"FINISHED"}
    assert np.array_equal(stored_P(bpy.context.active_object), P)


def test_import_messages_speak_the_dialogs_terms(tmp_path):
    """Import Web OBJ's errors named command-line flags only (--kind,
    --cols), an array shape ("got shape (180, 2, 3)") and said "no header"
    for a header that names no kind."""
    S = solver()
    P = S.design.run({"kind": "GGG", "curve": np.array(ARC), "cols": 12, "rows": 4})[0].P
    ours = tmp_path / "ours.obj"
    S.objio.write_web_obj(str(ours), P, "GGG")
    plain = tmp_path / "plain.obj"
    plain.write_text("".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in P.reshape(-1, 3).tolist()))
    nokind = tmp_path / "nokind.obj"
    nokind.write_text("# gridshell-web rows=4 cols=12\n" + plain.read_text())
    before = datablock_counts()
    for kw, words in ((dict(filepath=str(ours), kind="AAG"), "Type: From File"),
                      (dict(filepath=str(ours), cols=6), "Columns 0"),
                      (dict(filepath=str(plain), cols=2, kind="GGG"), "check Columns"),
                      (dict(filepath=str(nokind)), "names no kind=")):
        with pytest.raises(RuntimeError, match=words) as exc:
            bpy.ops.gridshell.import_web(**kw)
        assert "shape (" not in str(exc.value)
    assert datablock_counts() == before


def test_import_missing_file(tmp_path):
    before = datablock_counts()
    with pytest.raises(RuntimeError, match="not found"):
        bpy.ops.gridshell.import_web(filepath=str(tmp_path / "nope.obj"))
    assert datablock_counts() == before


def test_a_web_beyond_float32_is_refused_not_written_as_inf(tmp_path):
    """The solver takes coordinates up to 1e50, a Blender mesh only float32
    (3.4e38): a 1e39 web was written as inf into the scene, then Import
    Web OBJ raised a traceback and left the half-made object."""
    S = solver()
    P = S.design.run({"kind": "GGG", "curve": np.array(ARC), "cols": 8, "rows": 4})[0].P
    f = tmp_path / "big.obj"
    S.objio.write_web_obj(str(f), P * 1e39 / np.abs(P).max(), "GGG")
    before = datablock_counts()
    with pytest.raises(RuntimeError, match="32-bit floats"):
        bpy.ops.gridshell.import_web(filepath=str(f))
    assert datablock_counts() == before
    # every writer checks before it touches the mesh
    web = build(curve=make_curve(), kind="GGG", rows=4, cols=8)
    co = coords(web)
    wm = sys.modules[f"{MODULE}.operators.webmesh"]
    for write in (wm.write_coords, lambda me, Q: wm.write_geometry(me, Q, "TRIS")):
        with pytest.raises(Exception, match="32-bit floats"):
            write(web.data, stored_P(web) * 1e39)
        assert np.array_equal(coords(web), co) and all(np.isfinite(coords(web)).ravel())


def test_slats_beyond_float32_are_refused_before_anything_is_made():
    """Extract Slats on a web scaled to 2e38 in the scene raised a traceback
    from the mesh writer and left an empty collection and a mesh behind."""
    web = build(curve=make_curve(), kind="AAG", rows=8, cols=16)
    web.scale = (2e38, 2e38, 2e38)
    bpy.context.view_layer.update()
    before = datablock_counts()
    with pytest.raises(RuntimeError,
                       match="the mesh of the [VUW] slats has coordinates up to .*32-bit floats") as e:
        bpy.ops.gridshell.extract_slats()
    assert "Traceback" not in str(e.value)
    with pytest.raises(RuntimeError) as e:
        bpy.ops.gridshell.show_flat_slats()
    assert "Traceback" not in str(e.value)
    assert datablock_counts() == before


@pytest.mark.parametrize("step", ["store", "evaluate_and_show"])
def test_a_failed_import_leaves_no_half_made_object(tmp_path, monkeypatch, step):
    """The object made before the web's state was stored stayed in the
    scene when storing it failed (only a failed evaluation removed it)."""
    S = solver()
    P = S.design.run({"kind": "GGG", "curve": np.array(ARC), "cols": 8, "rows": 4})[0].P
    f = tmp_path / "w.obj"
    S.objio.write_web_obj(str(f), P, "GGG")
    webstate = sys.modules[f"{MODULE}.operators.webstate"]

    def fail(*a, **k):
        raise ValueError("simulated failure")
    monkeypatch.setattr(webstate, step, fail)
    before = datablock_counts()
    with pytest.raises(RuntimeError, match="simulated failure"):
        bpy.ops.gridshell.import_web(filepath=str(f))
    assert datablock_counts() == before


def test_file_menu_entries():
    import sys
    from gs_helpers import MODULE
    ops = sys.modules[f"{MODULE}.operators"]
    for menu, func in ops.MENUS:
        assert func in getattr(bpy.types, menu)._dyn_ui_initialize()


def test_design_file_round_trip_and_cli_keys(tmp_path):
    configure(kind="AAG", rows=9, cols=20, iterations=7, tolerance=1e-6, lambda_fair=0.002,
              flip_side=True, width_start=0.8, tilt_end=5.0)
    path = tmp_path / "design.json"
    assert bpy.ops.gridshell.save_design(filepath=str(path)) == {"FINISHED"}
    d = json.loads(path.read_text())
    assert d["kind"] == "AAG" and d["rows"] == 9 and d["flip-side"] is True
    assert d["lambda-fair"] == pytest.approx(0.002) and "lambda-appro" not in d
    S = solver()
    S.design.normalize({**d, "curve": np.zeros((5, 3))})  # the command line accepts it
    bpy.ops.wm.read_homefile(use_empty=True)
    gs = bpy.context.scene.gridshell
    assert gs.kind == "GGG"
    assert bpy.ops.gridshell.load_design(filepath=str(path)) == {"FINISHED"}
    assert (gs.kind, gs.rows, gs.cols, gs.iterations) == ("AAG", 9, 20, 7)
    assert gs.lambda_fair == pytest.approx(0.002) and gs.lambda_appro == pytest.approx(1.0)
    assert gs.flip_side and gs.width_start == pytest.approx(0.8) and gs.tilt_end == pytest.approx(5.0)
    bad = tmp_path / "bad.json"
    bad.write_text('{"kind": "GGG", "colour": 3}')
    with pytest.raises(RuntimeError, match="unknown design key"):
        bpy.ops.gridshell.load_design(filepath=str(bad))
    # the command line's output flag 'json' is accepted as it is there (and not applied)
    out_flag = tmp_path / "json.json"
    out_flag.write_text('{"kind": "AGG", "json": true, "quiet": true}')
    assert bpy.ops.gridshell.load_design(filepath=str(out_flag)) == {"FINISHED"}
    assert gs.kind == "AGG"
    out_flag.write_text('{"kind": "AGG", "json": "yes"}')
    with pytest.raises(RuntimeError, match="'json' must be true or false"):
        bpy.ops.gridshell.load_design(filepath=str(out_flag))


def test_a_self_intersecting_web_is_warned_about(tmp_path):
    """Issue 3: the panel warns about a self-intersecting web (and the
    warning goes once the web is clean again)."""
    S = solver()
    P = S.design.run({"kind": "GGG", "curve": np.array(ARC), "cols": 12, "rows": 6,
                      "iterations": 5})[0].P
    folded = P.copy()
    # push an inner vertex through the web far enough that its faces cross others
    nrm = np.cross(P[3, 6] - P[3, 4], P[4, 5] - P[2, 5])
    folded[3, 5] = P[3, 5] - 3.0 * np.linalg.norm(P[3, 6] - P[3, 5]) * nrm / np.linalg.norm(nrm)
    folded[2:5, 4:7] = folded[2:5, 4:7][::-1, ::-1]
    assert len(S.meshcheck.self_intersections(folded)) + len(S.meshcheck.flipped_faces(folded)) > 0
    src = tmp_path / "folded.obj"
    S.objio.write_web_obj(str(src), folded, "GGG")
    assert bpy.ops.gridshell.import_web(filepath=str(src)) == {"FINISHED"}
    web = bpy.context.active_object
    assert "self-intersection:" in web.gridshell.warning
    clean = tmp_path / "clean.obj"
    S.objio.write_web_obj(str(clean), P, "GGG")
    assert bpy.ops.gridshell.import_web(filepath=str(clean)) == {"FINISHED"}
    assert "self-intersection:" not in bpy.context.active_object.gridshell.warning


def test_propagate_stops_on_a_crossing_and_keeps_the_clean_web(tmp_path, capfd):
    """Growth that would wrap a web round a tight cylinder onto itself stops
    with a panel warning, and the mesh shows the web of the last clean check
    (no inner crossings or flipped quads), consistent with its stored state."""
    import importlib.util
    from pathlib import Path

    S = solver()
    # the repository's closed-form webs, loaded by path so that the
    # repository's own solver package never shadows the installed one
    spec = importlib.util.spec_from_file_location(
        "gs_analytic", Path(__file__).resolve().parents[1] / "analytic.py")
    analytic = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(analytic)
    P = analytic.cylinder_ggg(3, 10, h=0.1, radius=0.5)
    src = tmp_path / "rolled.obj"
    S.objio.write_web_obj(str(src), P, "GGG")
    assert bpy.ops.gridshell.import_web(filepath=str(src)) == {"FINISHED"}
    web = bpy.context.active_object
    web.gridshell.iterations = 0  # propagation only: it wraps round at ~27 rows
    capfd.readouterr()
    assert bpy.ops.gridshell.propagate(rows=40) == {"FINISHED"}
    rows = web.gridshell.rows
    # the operator's own report is a warning that says why (background
    # Blender prints reports), not only the panel
    printed = capfd.readouterr()
    report = [l for l in (printed.out + printed.err).splitlines() if l.startswith("Warning: added")]
    assert len(report) == 1 and f"added {rows - 3} rows" in report[0]
    assert "growth stopped:" in report[0]
    assert 10 < rows < 43
    check_consistent(web, rows, 10)
    assert "growth stopped:" in web.gridshell.warning
    assert f"kept the {rows} rows" in web.gridshell.warning
    Q = web_array(web)
    assert len(S.session._inner_pairs(S.meshcheck.self_intersections(Q), rows, 10)) == 0
    assert len(S.session._inner_quads(S.meshcheck.flipped_faces(Q), rows, 10)) == 0


def test_extract_slats_warns_when_slats_overlap(capfd):
    """Slats wider than their spacing are still made (a preview), with a
    warning naming the spacing; narrower ones get none."""
    web = build(curve=make_curve(), kind="AAG", rows=8, cols=16)
    P = stored_P(web)
    S = solver()
    lines = S.slats.kept_lines(8, 16, 1)
    spacing = S.fabricate.slat_spacing(P, lines, {}, 1, ["V"])  # AAG: V is the geodesic family
    warn = sys.modules[f"{MODULE}.operators.extract_slats"].overlap_warning
    assert warn(P, "AAG", 1, 0.5 * spacing) == ""
    msg = warn(P, "AAG", 1, 1.1 * spacing)
    assert f"{spacing:.4g} apart" in msg and "Export Fabrication refuses" in msg
    capfd.readouterr()
    assert bpy.ops.gridshell.extract_slats(width=1.1 * spacing) == {"FINISHED"}
    printed = capfd.readouterr()  # background Blender prints operator reports
    assert f"Warning: {msg}" in printed.out + printed.err
    assert len(bpy.data.collections["Arc Web Slats"].objects) == 3


def test_extract_slats_warns_when_every_keeps_one_line(capfd):
    """Every 20 on an 8 x 16 web made one slat per family without a word,
    while Export Fabrication refuses it."""
    build(curve=make_curve(), kind="AAG", rows=8, cols=16)
    capfd.readouterr()
    assert bpy.ops.gridshell.extract_slats(every=20) == {"FINISHED"}
    printed = capfd.readouterr().out
    assert ("Warning: every 20 keeps only 1 V row: the web has 6 inner rows, at least 21 are needed"
            in printed), printed
    assert "lower Every (--every); Export Fabrication refuses the same Every" in printed
    capfd.readouterr()
    assert bpy.ops.gridshell.extract_slats(every=2) == {"FINISHED"}
    assert "keeps only" not in capfd.readouterr().out


def test_appended_slats_renamed_for_a_name_clash_are_still_the_webs(tmp_path):
    """A web appended with its slats into a file whose own web and slats have
    the same names gets '... Slats U.001' and so on: they no longer carried
    the name we gave them, so Extract Slats on the appended web left them
    and made a second set. The web's list of its outputs follows the
    renames; a Shift+D copy of a slat is still the user's."""
    web = build(curve=make_curve(), kind="AAG", rows=8, cols=16)
    assert bpy.ops.gridshell.extract_slats(every=2) == {"FINISHED"}
    coll = bpy.data.collections["Arc Web Slats"]
    lib = str(tmp_path / "lib.blend")
    bpy.data.libraries.write(lib, {web, coll, *coll.objects}, fake_user=False)
    # the same file appended into itself: every name clashes
    with bpy.data.libraries.load(lib, link=False) as (src, dst):
        dst.objects = ["Arc Web"]
        dst.collections = ["Arc Web Slats"]
    app, app_coll = dst.objects[0], dst.collections[0]
    bpy.context.scene.collection.objects.link(app)
    bpy.context.scene.collection.children.link(app_coll)
    assert app.name != "Arc Web" and app_coll.name != "Arc Web Slats"
    old = set(app_coll.objects)
    assert old and all(o.name.endswith(".001") for o in old)
    own_slats = set(coll.objects)
    for o in bpy.context.selected_objects:
        o.select_set(False)
    bpy.context.view_layer.objects.active = app
    assert bpy.ops.gridshell.extract_slats(every=2) == {"FINISHED"}
    mine = [o for o in bpy.data.objects if o.get("gridshell_slats_web") == app]
    assert len(mine) == 3 and not (set(mine) & old)  # replaced, not doubled
    assert set(app_coll.objects) == set(mine)  # in its own collection
    assert set(coll.objects) == own_slats  # the file's own web keeps its slats
    # a Shift+D copy of the new slats, and of the file's own, stays the user's
    copies = [mine[0].copy(), next(iter(own_slats)).copy()]
    for c in copies:
        app_coll.objects.link(c)
    assert bpy.ops.gridshell.extract_slats(every=2) == {"FINISHED"}
    assert all(c.name in bpy.data.objects for c in copies)
    assert len([o for o in bpy.data.objects if o.get("gridshell_slats_web") == app]) == 4
    assert set(coll.objects) == own_slats


def test_extract_slats_names_earlier_slats_left_outside_its_collection():
    """The user deleted the slats collection but kept its objects (the
    Outliner's Delete moves them to the parent): the next Extract made
    ".001" copies beside them without a word."""
    from gs_helpers import ReportingStandIn

    web = build(curve=make_curve(), kind="AAG", rows=8, cols=16)
    assert bpy.ops.gridshell.extract_slats(width=0.05) == {"FINISHED"}
    coll = bpy.data.collections["Arc Web Slats"]
    kept = list(coll.objects)
    for o in kept:
        bpy.context.scene.collection.objects.link(o)
    bpy.data.collections.remove(coll)
    op = ReportingStandIn(every=1, width=0.05, thickness=0.0)
    assert bpy.types.GRIDSHELL_OT_extract_slats.execute(op, bpy.context) == {"FINISHED"}
    notes = [m for k, m in op.reports if "left as they are" in m]
    assert len(notes) == 1 and f"{len(kept)} earlier slat objects" in notes[0]
    assert all(o.name in bpy.data.objects for o in kept)  # the user's now: not removed
