"""solver.objio: web and curve OBJ files (formats of issue 2, "Command line")."""
from pathlib import Path

import numpy as np
import pytest

from solver import objio
from solver.errors import InputError
from solver.web import quad_faces

ROOT = Path(__file__).resolve().parents[2]
from tests.refdata import ref  # noqa: E402



def tricky_web(m=5, n=7, seed=0):
    """Floats whose decimal forms are long: random, tiny, huge, subnormal, -0.0."""
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(m, n, 3)) * 10.0 ** rng.integers(-12, 12, size=(m, n, 3))
    P[0, 0] = [-0.0, 5e-324, 1.7976931348623157e308]
    P[0, 1] = [0.1, 1 / 3, np.nextafter(1.0, 2.0)]
    return P


# --------------------------------------------------------------------------- reference files

@pytest.mark.parametrize("name,m", [("GGG.obj", 42), ("AAG.obj", 42), ("AGG.obj", 2)])
def test_reference_webs_load(name, m):
    P, h = objio.read_web_obj(ref(name), cols=36)
    assert P.shape == (m, 36, 3) and P.dtype == np.float64
    assert h == {"kind": None, "rows": None, "cols": None}
    assert np.isfinite(P).all()
    # Vertex order of the file: vertex i = r*36 + c; the faces in the file are
    # exactly quad_faces (reference-spec §1.3), so their vertices are neighbours.
    text = ref(name).read_text().splitlines()
    faces = np.array([[int(t) for t in l.split()[1:]] for l in text if l.startswith("f ")]) - 1
    np.testing.assert_array_equal(faces, quad_faces(m, 36))
    first = [float(t) for t in next(l for l in text if l.startswith("v ")).split()[1:]]
    np.testing.assert_array_equal(P[0, 0], first)


def test_reference_web_needs_cols_and_checks_count():
    p = ref("GGG.obj")
    with pytest.raises(InputError, match="no '# gridshell-web' header.*--cols"):
        objio.read_web_obj(p)
    with pytest.raises(InputError, match=r"web has 1512 vertices, not rows × cols with cols=35"):
        objio.read_web_obj(p, cols=35)
    P, h = objio.read_web_obj(p, cols=36, kind="ggg")
    assert h["kind"] == "GGG"


def test_reference_bbd_matches_spec():
    # reference-spec §6: bounding-box diagonals 4.182051 / 3.962808 / 1.905212.
    from solver.web import bbd
    for name, want in [("GGG.obj", 4.182051), ("AAG.obj", 3.962808), ("AGG.obj", 1.905212)]:
        P, _ = objio.read_web_obj(ref(name), cols=36)
        assert abs(bbd(P) - want) < 1e-6


def test_reference_curves_load():
    X = objio.read_curve_obj(ref("curve5.obj"))  # has mtllib, o, l lines
    assert X.shape == (36, 3)
    np.testing.assert_array_equal(X[0], [-0.339483, -1.068188, -0.365203])
    G = objio.read_curve_obj(ref("guideCurve.obj"))  # bare v lines
    assert G.shape == (13, 3)
    np.testing.assert_array_equal(G[0], X[0])  # reference-spec §1.3: g_0 = curve5[0]


# --------------------------------------------------------------------------- round trips

def test_web_round_trip_bit_exact(tmp_path):
    P = tricky_web()
    f = tmp_path / "w.obj"
    objio.write_web_obj(f, P, "aag")
    Q, h = objio.read_web_obj(f)
    assert h == {"kind": "AAG", "rows": 5, "cols": 7}
    assert Q.shape == P.shape
    np.testing.assert_array_equal(Q.view(np.uint64), P.view(np.uint64))  # bit-exact, -0.0 too
    lines = f.read_text().splitlines()
    assert lines[0] == "# gridshell-web kind=AAG rows=5 cols=7"
    assert sum(l.startswith("v ") for l in lines) == 35
    faces = np.array([[int(t) for t in l.split()[1:]] for l in lines if l.startswith("f ")])
    np.testing.assert_array_equal(faces - 1, quad_faces(5, 7))
    assert faces[0].tolist() == [1, 2, 9, 8]  # (rn+c, rn+c+1, (r+1)n+c+1, (r+1)n+c), 1-based


def test_reference_round_trip(tmp_path):
    P, _ = objio.read_web_obj(ref("AAG.obj"), cols=36)
    f = tmp_path / "aag.obj"
    objio.write_web_obj(f, P, "AAG")
    Q, h = objio.read_web_obj(f, kind="AAG", cols=36)
    assert np.array_equal(P, Q) and h["rows"] == 42


def test_curve_round_trip_bit_exact(tmp_path):
    X = tricky_web(1, 11, seed=3)[0]
    f = tmp_path / "c.obj"
    objio.write_curve_obj(f, X)
    Y = objio.read_curve_obj(f)
    np.testing.assert_array_equal(Y.view(np.uint64), X.view(np.uint64))
    segs = [l for l in f.read_text().splitlines() if l.startswith("l ")]
    assert segs[0] == "l 1 2" and segs[-1] == "l 10 11" and len(segs) == 10


def test_ignores_faces_lines_comments_and_other_statements(tmp_path):
    f = tmp_path / "x.obj"
    f.write_text("# 6 vertices, 2 faces\nmtllib a.mtl\no Thing\n"
                 "v 0 0 0\nvn 0 0 1\nvt 0.5 0.5\nv 1 0 0 0.2 0.3 0.4\nv 2 0 0\n"
                 "# comment\n\nv 0 1 0\nv 1 1 0\nv 2 1 0\nf 1 2 5 4\nl 1 2\ns off\n")
    P, h = objio.read_web_obj(f, cols=3)
    assert P.shape == (2, 3, 3)
    np.testing.assert_array_equal(P[1, 2], [2, 1, 0])
    np.testing.assert_array_equal(P[0, 1], [1, 0, 0])  # colour components ignored
    assert objio.read_curve_obj(f).shape == (6, 3)


# --------------------------------------------------------------------------- bad input

def one_line(exc):
    msg = str(exc.value)
    assert "\n" not in msg and msg
    return msg


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="not found") as e:
        objio.read_web_obj(tmp_path / "nope.obj", cols=3)
    assert "nope.obj" in one_line(e)
    with pytest.raises(InputError, match="not found"):
        objio.read_curve_obj(tmp_path / "nope.obj")
    with pytest.raises(InputError, match="directory"):
        objio.read_curve_obj(tmp_path)


@pytest.mark.parametrize("bad", ["nan", "inf", "-inf", "NaN"])
def test_nonfinite_names_line(tmp_path, bad):
    f = tmp_path / "x.obj"
    f.write_text(f"# c\nv 0 0 0\nv 1 0 0\nv 1 {bad} 0\nv 0 1 0\n")
    with pytest.raises(InputError, match=r"line 4: vertex 2 has a NaN or infinite") as e:
        objio.read_curve_obj(f)
    one_line(e)
    with pytest.raises(InputError, match=r"line 4"):
        objio.read_web_obj(f, cols=2)


def test_malformed_vertex_lines(tmp_path):
    f = tmp_path / "x.obj"
    f.write_text("v 0 0 0\nv 1 0\n")
    with pytest.raises(InputError, match="line 2: a 'v' line needs x y z"):
        objio.read_curve_obj(f)
    f.write_text("v 0 0 0\nv 1 zero 0\n")
    with pytest.raises(InputError, match="line 2: coordinate is not a number"):
        objio.read_curve_obj(f)
    f.write_text("# only comments\nl 1 2\n")
    with pytest.raises(InputError, match="no 'v' lines"):
        objio.read_curve_obj(f)
    f.write_bytes(b"v 0 0 0\n\xff\xfe\x00\n")
    with pytest.raises(InputError, match="not a text OBJ"):
        objio.read_curve_obj(f)


def test_header_checks(tmp_path):
    f = tmp_path / "w.obj"
    P = tricky_web(3, 4)
    objio.write_web_obj(f, P, "GGG")
    with pytest.raises(InputError, match="holds a GGG web.*kind AAG"):
        objio.read_web_obj(f, kind="AAG")
    with pytest.raises(InputError, match="cols=5 contradicts the header"):
        objio.read_web_obj(f, cols=5)
    assert objio.read_web_obj(f, cols=4, kind="GGG")[0].shape == (3, 4, 3)
    with pytest.raises(InputError, match="unknown web kind"):
        objio.read_web_obj(f, kind="XYZ")
    # Header says 3 x 4 but a vertex line is missing.
    lines = f.read_text().splitlines()
    f.write_text("\n".join(l for i, l in enumerate(lines) if i != 5) + "\n")
    with pytest.raises(InputError, match=r"web has 11 vertices, not rows × cols = 3 × 4"):
        objio.read_web_obj(f)
    f.write_text("# gridshell-web kind=GGG rows=x cols=2\nv 0 0 0\nv 1 0 0\n")
    with pytest.raises(InputError, match="line 1: header rows='x' is not an integer"):
        objio.read_web_obj(f)
    f.write_text("# gridshell-web kind=QQQ rows=1 cols=2\nv 0 0 0\nv 1 0 0\n")
    with pytest.raises(InputError, match="line 1: unknown web kind"):
        objio.read_web_obj(f)
    f.write_text("# gridshell-web rows=1 cols=2\nv 0 0 0\nv 1 0 0\n")  # kind optional
    assert objio.read_web_obj(f, kind="AGG")[1] == {"kind": "AGG", "rows": 1, "cols": 2}


def test_bad_cols(tmp_path):
    f = tmp_path / "x.obj"
    f.write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nv 3 0 0\n")
    for cols in (0, 1, -2, 2.5, "two"):
        with pytest.raises(InputError):
            objio.read_web_obj(f, cols=cols)
    assert objio.read_web_obj(f, cols=2)[0].shape == (2, 2, 3)


def test_write_refuses_nan_and_leaves_no_file(tmp_path):
    P = tricky_web(3, 4)
    P[2, 1, 0] = np.nan
    f = tmp_path / "w.obj"
    with pytest.raises(InputError, match=r"vertex 9 \(row 2, column 1\)"):
        objio.write_web_obj(f, P, "GGG")
    X = P[2].copy()
    with pytest.raises(InputError, match="point 1"):
        objio.write_curve_obj(tmp_path / "c.obj", X)
    assert list(tmp_path.iterdir()) == []


def test_write_keeps_old_file_on_error_and_no_temp_files(tmp_path):
    f = tmp_path / "w.obj"
    P = tricky_web(3, 4)
    objio.write_web_obj(f, P, "GGG")
    before = f.read_bytes()
    with pytest.raises(InputError):
        objio.write_web_obj(f, np.full((3, 4, 3), np.inf), "GGG")
    with pytest.raises(InputError, match="unknown web kind"):
        objio.write_web_obj(f, P, "GG")
    with pytest.raises(InputError, match="shape"):
        objio.write_web_obj(f, P[0], "GGG")
    assert f.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["w.obj"]
    with pytest.raises(InputError, match="does not exist"):
        objio.write_web_obj(tmp_path / "no" / "w.obj", P, "GGG")


def test_write_failure_during_replace_leaves_no_temp(tmp_path, monkeypatch):
    def boom(src, dst):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(objio.os, "replace", boom)
    with pytest.raises(InputError, match="No space left"):
        objio.write_web_obj(tmp_path / "w.obj", tricky_web(2, 2), "AGG")
    assert list(tmp_path.iterdir()) == []


def test_byte_order_mark_is_not_part_of_the_first_line(tmp_path):
    """A UTF-8 BOM glued onto the first line hid its 'v' (a 36-point curve
    read as 35) or the web header."""
    X = tricky_web(1, 6)[0]
    f = tmp_path / "c.obj"
    f.write_bytes(b"\xef\xbb\xbf" + "".join("v %r %r %r\n" % tuple(p) for p in X.tolist()).encode())
    assert np.array_equal(objio.read_curve_obj(f), X)
    w = tmp_path / "w.obj"
    P = tricky_web(3, 4)
    objio.write_web_obj(w, P, "AAG")
    w.write_bytes(b"\xef\xbb\xbf" + w.read_bytes())
    Q, h = objio.read_web_obj(w)  # no --cols needed: the header is seen
    assert np.array_equal(Q, P) and h == {"kind": "AAG", "rows": 3, "cols": 4}


def test_written_files_get_the_umask_mode(tmp_path):
    """Written like any other file (0666 less the umask), not mkstemp's 0600."""
    import os
    import stat
    old = os.umask(0o027)
    try:
        objio.write_web_obj(tmp_path / "w.obj", tricky_web(2, 2), "GGG")
        objio.write_curve_obj(tmp_path / "c.obj", tricky_web(1, 3)[0])
        objio.atomic_write(tmp_path / "r.json", "{}\n")
    finally:
        os.umask(old)
    for name in ("w.obj", "c.obj", "r.json"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o640, name
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.obj", "r.json", "w.obj"]


def test_headerless_message_names_the_flag_and_blenders_field(tmp_path):
    f = tmp_path / "x.obj"
    f.write_text("v 0 0 0\nv 1 0 0\n")
    with pytest.raises(InputError) as e:
        objio.read_web_obj(f)
    msg = one_line(e)
    assert "row length" in msg and "--cols N" in msg and "Columns in Blender's Import Web OBJ" in msg
