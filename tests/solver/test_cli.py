"""python -m solver: the command line scripts depend on (issue 2, "Command line").

Runs the module as a subprocess from the repository root with this
interpreter. Checks the outputs and their format, --config and overrides,
--quiet, evaluate on the reference files, and that every bad input the issue
lists exits with code 2, one line on stderr, no traceback and no file.
"""
import io
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from solver import objio
from solver.errors import InputError

ROOT = Path(__file__).resolve().parents[2]
from tests.refdata import ref as _ref  # noqa: E402

JSON_KEYS = {"kind", "rows", "cols", "vertices", "E_c", "E_fair_per_vertex", "bbd", "angle_deg",
             "diagonal", "reversed", "converged", "iterations", "seconds", "weights", "history"}
EVAL_KEYS = {"kind", "rows", "cols", "vertices", "E_c", "E_fair_per_vertex", "bbd", "angle_deg",
             "diagonal"}


def ref(name):
    return str(_ref(name))


def solver(*args, timeout=120):
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "solver", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout, env=env)


def last_json(stdout):
    lines = [l for l in stdout.splitlines() if l.strip()]
    assert lines, "no output on stdout"
    obj = json.loads(lines[-1])
    assert isinstance(obj, dict)
    return obj


def check_angle_deg(a):
    assert set(a) == {"V", "U", "W"}
    for f in "VUW":
        assert set(a[f]) == {"max", "mean"}
        assert 0 <= a[f]["mean"] <= a[f]["max"] < 90


def write_curve(path, X):
    with open(path, "w") as fh:
        for p in X:
            fh.write("v %r %r %r\n" % tuple(float(t) for t in p))


# --------------------------------------------------------------------------- design


@pytest.fixture(scope="module")
def ggg_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    out, rep = d / "W.obj", d / "R.json"
    p = solver("design", "--kind", "GGG", "--curve", ref("curve5.obj"), "--rows", 6,
               "--out", out, "--report", rep, "--json")
    return p, out, rep


def test_design_writes_web_report_and_json(ggg_run):
    p, out, rep = ggg_run
    assert p.returncode == 0, p.stderr
    assert out.is_file() and rep.is_file()
    j = last_json(p.stdout)
    assert JSON_KEYS <= set(j)
    r = json.loads(rep.read_text())
    assert JSON_KEYS <= set(r) and "design" in r
    assert r["E_c"] == j["E_c"] and r["iterations"] == j["iterations"]
    assert j["kind"] == "GGG" and j["rows"] == 6 and j["cols"] == 36 and j["vertices"] == 216
    check_angle_deg(j["angle_deg"])
    assert j["diagonal"] == "main" and j["reversed"] is False
    assert isinstance(j["converged"], bool) and j["converged"] == (j["E_c"] <= 1e-5)
    assert j["iterations"] == len(j["history"]) > 0
    assert set(j["seconds"]) >= {"propagation", "optimization", "total"}
    assert all(isinstance(v, (int, float)) and v >= 0 for v in j["seconds"].values())
    assert j["weights"]["lambda_fair"] == 1e-4 and j["weights"]["lambda_appro"] == 1.0
    assert j["weights"]["lambda_guide"] == 0.1
    assert j["E_c"] <= 1e-5 and j["E_fair_per_vertex"] <= 1e-4
    for h in j["history"]:
        assert {"E_c", "damping"} <= set(h)
    # the JSON goes only to the last line; progress goes to stderr
    assert p.stderr.strip()


def test_written_obj_format(ggg_run):
    p, out, _ = ggg_run
    lines = out.read_text().splitlines()
    assert lines[0].split() == ["#", "gridshell-web", "kind=GGG", "rows=6", "cols=36"]
    v = [l for l in lines if l.startswith("v ")]
    f = [l for l in lines if l.startswith("f ")]
    assert len(v) == 216 and len(f) == 5 * 35
    # 1-based quads (rn+c, rn+c+1, (r+1)n+c+1, (r+1)n+c), row-major
    n = 36
    assert f[0].split()[1:] == ["1", "2", str(n + 2), str(n + 1)]
    r, c = 4, 34
    i = r * n + c + 1
    assert f[r * 35 + c].split()[1:] == [str(i), str(i + 1), str(i + n + 1), str(i + n)]
    # full precision: more than the 6 decimals of %f
    assert max(len(t.split(".")[-1]) for t in v[0].split()[1:]) > 8


def test_report_equals_evaluate_of_written_obj(ggg_run):
    p, out, rep = ggg_run
    r = json.loads(rep.read_text())
    e = solver("evaluate", out, "--json")
    assert e.returncode == 0, e.stderr
    j = last_json(e.stdout)
    assert EVAL_KEYS <= set(j)
    assert j["kind"] == "GGG"  # from the header
    assert j["diagonal"] == "main"
    assert j["E_c"] == pytest.approx(r["E_c"], rel=1e-2, abs=0)
    assert j["E_fair_per_vertex"] == pytest.approx(r["E_fair_per_vertex"], rel=1e-2, abs=0)
    assert j["bbd"] == pytest.approx(r["bbd"], rel=1e-9, abs=0)


def test_design_record_repeats_the_run(ggg_run, tmp_path):
    """The report's design is a --config that repeats the run."""
    _, out, rep = ggg_run
    r = json.loads(rep.read_text())
    d = r["design"]
    assert d["kind"] == "GGG" and d["rows"] == 6 and d["curve"] == os.path.abspath(ref("curve5.obj"))
    cfg = tmp_path / "D.json"
    d = dict(d, out=str(tmp_path / "W2.obj"), report=None)
    cfg.write_text(json.dumps(d))
    p = solver("design", "--config", cfg, "--json", "--quiet")
    assert p.returncode == 0, p.stderr
    assert last_json(p.stdout)["E_c"] == pytest.approx(r["E_c"], rel=1e-9, abs=0)
    A, _ = objio.read_web_obj(out)
    B, _ = objio.read_web_obj(tmp_path / "W2.obj")
    np.testing.assert_allclose(A, B, rtol=0, atol=1e-12)


def test_config_file_and_flag_override(tmp_path):
    cfg = tmp_path / "design.json"
    cfg.write_text(json.dumps({"kind": "GGG", "curve": ref("curve5.obj"), "rows": 8,
                               "lambda-fair": 2e-4, "iterations": 3, "optimize-every": 2,
                               "out": str(tmp_path / "cfg.obj")}))
    out = tmp_path / "flag.obj"
    p = solver("design", "--config", cfg, "--rows", 5, "--lambda-fair", 3e-4, "--out", out,
               "--json", "--quiet")
    assert p.returncode == 0, p.stderr
    j = last_json(p.stdout)
    assert j["rows"] == 5  # flag beats the file
    assert j["weights"]["lambda_fair"] == 3e-4
    assert out.is_file() and not (tmp_path / "cfg.obj").exists()
    # the file's other keys were used
    # a cap of 3 per round, growing 3 rows optimizing every 2: rounds after rows 4, 5, then the polish
    assert j["iterations"] <= 3 * (2 + 4)
    assert all(h.get("rows", 5) in (4, 5) for h in j["history"])
    assert objio.read_web_obj(out)[0].shape == (5, 36, 3)


def test_config_with_unknown_key_is_bad_input(tmp_path):
    cfg = tmp_path / "design.json"
    cfg.write_text(json.dumps({"kind": "GGG", "curve": ref("curve5.obj"), "rows": 4,
                               "lamda-fair": 1e-4}))
    out = tmp_path / "W.obj"
    p = solver("design", "--config", cfg, "--out", out)
    assert_bad_input(p, out)
    assert "lamda-fair" in p.stderr


def test_quiet_prints_nothing_on_stderr(tmp_path):
    out = tmp_path / "W.obj"
    p = solver("design", "--kind", "AAG", "--curve", ref("curve5.obj"), "--rows", 4,
               "--out", out, "--quiet", "--json")
    assert p.returncode == 0, p.stderr
    assert p.stderr == ""
    assert last_json(p.stdout)["kind"] == "AAG"
    assert out.is_file()


def test_design_agg_with_guide_reports_reversed(tmp_path):
    out = tmp_path / "W.obj"
    p = solver("design", "--kind", "AGG", "--curve", ref("curve5.obj"), "--guide",
               ref("guideCurve.obj"), "--rows", 5, "--out", out, "--json", "--quiet")
    assert p.returncode == 0, p.stderr
    j = last_json(p.stdout)
    assert j["reversed"] is True and j["kind"] == "AGG"
    assert out.read_text().splitlines()[0].split()[2] == "kind=AGG"


# --------------------------------------------------------------------------- evaluate


def test_evaluate_ggg_reference():
    p = solver("evaluate", ref("GGG.obj"), "--cols", 36, "--kind", "GGG", "--json")
    assert p.returncode == 0, p.stderr
    j = last_json(p.stdout)
    assert EVAL_KEYS <= set(j)
    assert j["rows"] == 42 and j["cols"] == 36 and j["vertices"] == 1512
    assert j["diagonal"] == "main"
    assert j["E_fair_per_vertex"] == pytest.approx(4.4158e-5, rel=1e-3, abs=0)
    assert 1.5e-7 <= j["E_c"] <= 6e-7
    assert j["bbd"] == pytest.approx(4.182051, rel=1e-5, abs=0)
    check_angle_deg(j["angle_deg"])
    # human-readable form too
    q = solver("evaluate", ref("GGG.obj"), "--cols", 36, "--kind", "GGG")
    assert q.returncode == 0 and "E_c" in q.stdout and "main" in q.stdout


@pytest.mark.parametrize("args", [
    [ref("curve5.obj"), "--cols", 36, "--kind", "AAG"],  # a curve read as a 1-row web
    [ref("GGG.obj"), "--cols", 2, "--kind", "GGG"],      # 756 rows of 2
])
def test_evaluate_refuses_what_is_not_a_web(args):
    """A 1-row 'web' or rows of 2 vertices: E_c read 0.0, which looks like a
    perfect web."""
    p = solver("evaluate", *args, "--json")
    assert_bad_input(p)
    assert "at least 2 rows of 4 vertices" in p.stderr and p.stdout.strip() == ""


def test_evaluate_of_a_strip_says_its_e_c_is_zero_by_construction():
    """The paper's 2-row AGG strip: fairness and bbd are worth reporting (a
    design with --rows 2 writes such strips); E_c has no interior vertex."""
    p = solver("evaluate", ref("AGG.obj"), "--cols", 36, "--kind", "AGG", "--diagonal", "mirrored",
               "--json")
    assert p.returncode == 0, p.stderr
    j = last_json(p.stdout)
    assert j["E_c"] == 0.0 and j["E_fair_per_vertex"] > 0 and j["bbd"] > 0
    assert "no interior vertices" in p.stderr and "by construction" in p.stderr


def test_evaluate_refuses_degenerate_webs(tmp_path):
    P, _ = objio.read_web_obj(ref("GGG.obj"), cols=36)
    cases = {"huge": (P * 1e300, "coordinates up to"),
             "dup": (np.where(np.arange(36)[None, :, None] == 5, P[:, 4:5], P), "zero-length row edge"),
             "line": (np.broadcast_to(np.linspace(0, 1, 42 * 36).reshape(42, 36, 1), (42, 36, 3)),
                      "one line")}
    for name, (Q, words) in cases.items():
        f = tmp_path / f"{name}.obj"
        objio.write_web_obj(f, Q, "GGG")
        p = solver("evaluate", f, "--json")
        assert_bad_input(p)
        assert words in p.stderr, (name, p.stderr)


def test_evaluate_aag_mirrored(tmp_path):
    P, _ = objio.read_web_obj(ref("AAG.obj"), cols=36)
    f = tmp_path / "M.obj"
    objio.write_web_obj(f, P[:, ::-1], "AAG")
    p = solver("evaluate", f, "--json")
    assert p.returncode == 0, p.stderr
    j = last_json(p.stdout)
    assert j["diagonal"] == "mirrored"
    assert 2.5e-5 <= j["E_c"] <= 1e-4  # the paper's AAG web: about 5e-5
    # our header says main, which design and fabricate follow: the note says so
    assert "header says" in p.stderr and "rows reversed" in p.stderr


def test_evaluate_without_kind_is_bad_input():
    p = solver("evaluate", ref("AGG.obj"), "--cols", 36)
    assert_bad_input(p)


def test_evaluate_kind_mismatch_is_bad_input(ggg_run):
    _, out, _ = ggg_run
    p = solver("evaluate", out, "--kind", "AAG")
    assert_bad_input(p)


# --------------------------------------------------------------------------- bad input


def assert_bad_input(p, *outputs):
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    lines = p.stderr.splitlines()
    assert len(lines) == 1, p.stderr
    assert "Traceback" not in p.stderr
    assert len(lines[0]) > 10
    for f in outputs:
        assert not Path(f).exists(), f"{f} was written"


@pytest.fixture(scope="module")
def bad(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    C = objio.read_curve_obj(ref("curve5.obj"))
    G = objio.read_curve_obj(ref("guideCurve.obj"))
    write_curve(d / "three.obj", C[:3])
    write_curve(d / "repeat.obj", np.insert(C, 10, C[10], axis=0))
    t = np.linspace(0, 1, 12)
    write_curve(d / "straight.obj", np.stack([t, 2 * t, -t], axis=1))
    a = np.linspace(0, 2 * np.pi, 20)
    write_curve(d / "cyclic.obj", np.stack([np.cos(a), np.sin(a), 0.1 * np.sin(a)], axis=1))
    x = np.linspace(-1, 1, 30)
    write_curve(d / "sshape.obj", np.stack([x, 0.3 * np.sin(np.pi * x), 0 * x], axis=1))
    # a guide from curve5's first point, along guideCurve's chord, with an S bend
    s = np.linspace(0, 1, 13)
    ch = G[-1] - G[0]
    perp = np.cross(ch, [0.0, 0.0, 1.0])
    perp /= np.linalg.norm(perp)
    write_curve(d / "guide_s.obj", G[0] + s[:, None] * ch + 0.15 * np.sin(2 * np.pi * s)[:, None] * perp)
    write_curve(d / "guide_off.obj", G + np.array([0.3, 0.0, 0.0]))
    lines = Path(ref("curve5.obj")).read_text().splitlines()
    k = [i for i, l in enumerate(lines) if l.startswith("v ")][5]
    lines[k] = "v nan 0.1 0.2"
    (d / "nan.obj").write_text("\n".join(lines) + "\n")
    W = Path(ref("GGG.obj")).read_text().splitlines()
    v = [l for l in W if l.startswith("v ")]
    (d / "short.obj").write_text("# gridshell-web kind=GGG rows=42 cols=36\n" + "\n".join(v[:-1]) + "\n")
    v2 = list(v)
    v2[100] = "v 0.1 inf 0.3"
    (d / "webnan.obj").write_text("\n".join(v2) + "\n")
    return d


CURVE5 = "<curve5>"
GUIDE = "<guide>"
GGGOBJ = "<GGG.obj>"

#: case -> (arguments, words the one-line message must contain, lower case)
BAD_DESIGN = {
    "fewer than 4 points": (["--kind", "GGG", "--curve", "three.obj", "--rows", 4], ["3 points"]),
    "repeated points": (["--kind", "GGG", "--curve", "repeat.obj", "--rows", 4], ["repeat", "10"]),
    "straight curve": (["--kind", "GGG", "--curve", "straight.obj", "--rows", 4], ["straight"]),
    "cyclic curve": (["--kind", "GGG", "--curve", "cyclic.obj", "--rows", 4], ["closed"]),
    "AAG inflection": (["--kind", "AAG", "--curve", "sshape.obj", "--rows", 4], ["inflection", "vertex"]),
    "guide inflection": (["--kind", "AGG", "--curve", CURVE5, "--guide", "guide_s.obj", "--rows", 4],
                         ["guide", "inflection"]),
    "guide off V_0": (["--kind", "AGG", "--curve", CURVE5, "--guide", "guide_off.obj", "--rows", 4],
                      ["guide", "end"]),
    "guide for GGG off V_0": (["--kind", "GGG", "--curve", CURVE5, "--guide", "guide_off.obj",
                               "--rows", 4], ["guide", "end"]),
    "guide for AAG": (["--kind", "AAG", "--curve", CURVE5, "--guide", GUIDE, "--rows", 4],
                      ["guide", "aag"]),
    "NaN in curve": (["--kind", "GGG", "--curve", "nan.obj", "--rows", 4], ["nan", "vertex 5"]),
    "inf in web": (["--kind", "GGG", "--web", "webnan.obj", "--cols", 36, "--rows", 42],
                   ["infinite", "vertex 100"]),
    "missing file": (["--kind", "GGG", "--curve", "missing.obj", "--rows", 4], ["missing.obj"]),
    "missing guide": (["--kind", "AGG", "--curve", CURVE5, "--guide", "missing.obj", "--rows", 4],
                      ["missing.obj"]),
    "count not rows x cols": (["--kind", "GGG", "--web", GGGOBJ, "--cols", 37, "--rows", 42],
                              ["1512", "37"]),
    "header count mismatch": (["--kind", "GGG", "--web", "short.obj", "--rows", 42],
                              ["1511", "42", "36"]),
    "fewer rows than input": (["--kind", "GGG", "--web", GGGOBJ, "--cols", 36, "--rows", 40],
                              ["40", "42"]),
    "unknown kind": (["--kind", "XYZ", "--curve", CURVE5, "--rows", 4], ["kind"]),
    "no rows": (["--kind", "GGG", "--curve", CURVE5], ["rows"]),
}


def resolve(args, d):
    out = []
    for a in args:
        if a == CURVE5:
            a = ref("curve5.obj")
        elif a == GUIDE:
            a = ref("guideCurve.obj")
        elif a == GGGOBJ:
            a = ref("GGG.obj")
        elif isinstance(a, str) and a.endswith(".obj"):
            a = str(d / a)
        out.append(a)
    return out


@pytest.mark.parametrize("case", list(BAD_DESIGN))
def test_design_bad_input(case, bad):
    args, words = BAD_DESIGN[case]
    out, rep = bad / f"out-{case}.obj", bad / f"out-{case}.json"
    p = solver("design", *resolve(args, bad), "--out", out, "--report", rep, "--json")
    assert_bad_input(p, out, rep)
    assert not [f.name for f in bad.iterdir() if f.name.startswith(f"out-{case}")]  # no temp files
    assert p.stdout.strip() == ""
    msg = p.stderr.lower()
    for w in words:
        assert w in msg, (w, p.stderr)


def test_curve5_is_not_flagged_for_aag(tmp_path):
    """The inflection check must not flag curve5 (issue 2)."""
    out = tmp_path / "W.obj"
    p = solver("design", "--kind", "AAG", "--curve", ref("curve5.obj"), "--rows", 3,
               "--iterations", 0, "--out", out, "--quiet")
    assert p.returncode == 0, p.stderr
    assert out.is_file()


@pytest.mark.parametrize("case", ["missing", "count", "header", "nan"])
def test_evaluate_bad_input(case, bad):
    args = {"missing": [bad / "missing.obj", "--kind", "GGG"],
            "count": [ref("GGG.obj"), "--cols", 37, "--kind", "GGG"],
            "header": [bad / "short.obj"],
            "nan": [bad / "webnan.obj", "--cols", 36, "--kind", "GGG"]}[case]
    p = solver("evaluate", *args, "--json")
    assert_bad_input(p)
    assert p.stdout.strip() == ""


def test_no_out_is_bad_input():
    p = solver("design", "--kind", "GGG", "--curve", ref("curve5.obj"), "--rows", 4)
    assert_bad_input(p)


def test_out_of_memory_is_one_line(tmp_path):
    """A web too large for the machine (here: 240 000 columns, within MAX_VERTICES, under a 2.5 GB
    address-space limit) exits with code 2 and one line naming the fix, no
    traceback, no file."""
    resource = pytest.importorskip("resource")
    t = np.linspace(0, 3, 40)
    curve = tmp_path / "c.obj"
    write_curve(curve, np.stack([t, np.sin(t), 0.2 * t * t], axis=1))
    out = tmp_path / "W.obj"
    limit = 2500 * 1024 * 1024

    def cap():
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    p = subprocess.run([sys.executable, "-m", "solver", "design", "--kind", "GGG",
                        "--curve", str(curve), "--cols", "240000", "--rows", "4",
                        "--out", str(out)], cwd=ROOT, capture_output=True, text=True,
                       timeout=300, env=env, preexec_fn=cap)
    assert p.returncode == 2, p.stderr[-2000:]
    lines = [l for l in p.stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and "out of memory" in lines[0] and "--cols" in lines[0], p.stderr
    assert not out.exists()


# --------------------------------------------------------------------------- outputs, warnings


def quick(*more):
    """A design that takes well under a second (3 rows, propagation only)."""
    return ["design", "--kind", "GGG", "--curve", ref("curve5.obj"), "--rows", 3, "--iterations", 0,
            *more]


def test_bad_out_and_report_are_found_before_the_run(tmp_path):
    """--report in a missing directory crashed after writing the web; a
    directory as --report left a stray .tmp; a bad --out showed only at the end."""
    out = tmp_path / "W.obj"
    cases = [(["--out", out, "--report", tmp_path / "no" / "r.json"], "does not exist"),
             (["--out", out, "--report", tmp_path], "is a directory"),
             (["--out", tmp_path / "no" / "W.obj"], "does not exist"),
             (["--out", tmp_path], "is a directory"),
             (["--out", out, "--report", out], "same file")]
    for args, words in cases:
        p = solver(*quick(*args))
        assert_bad_input(p, out)
        assert words in p.stderr, (args, p.stderr)
    assert list(tmp_path.iterdir()) == []  # no web, no stray temporary file


def test_outputs_must_not_overwrite_inputs(tmp_path):
    C = objio.read_curve_obj(ref("curve5.obj"))
    curve = tmp_path / "c.obj"
    write_curve(curve, C)
    before = curve.read_bytes()
    cfg = tmp_path / "d.json"
    cfg.write_text(json.dumps({"kind": "GGG", "curve": str(curve), "rows": 3, "iterations": 0}))
    for args, flag, src in [(["--curve", curve, "--out", curve], "--out", "--curve"),
                            (["--curve", curve, "--out", tmp_path / "W.obj", "--report", curve],
                             "--report", "--curve"),
                            (["--config", cfg, "--out", tmp_path / "W.obj", "--report", cfg],
                             "--report", "--config"),
                            (["--config", cfg, "--out", tmp_path / "." / "d.json"], "--out", "--config")]:
        p = solver("design", "--kind", "GGG", "--rows", 3, "--iterations", 0, *args)
        assert_bad_input(p, tmp_path / "W.obj")
        assert f"{flag} " in p.stderr and f"the {src} input" in p.stderr, p.stderr
    assert curve.read_bytes() == before and json.loads(cfg.read_text())["rows"] == 3
    # --out may replace the web it continues (growing in place), not its report
    W = tmp_path / "W.obj"
    objio.write_web_obj(W, objio.read_web_obj(ref("GGG.obj"), cols=36)[0][:4], "GGG")
    p = solver("design", "--web", W, "--rows", 4, "--iterations", 0, "--out", W, "--report", W)
    assert_bad_input(p)
    p = solver("design", "--web", W, "--rows", 5, "--iterations", 0, "--out", W)
    assert p.returncode == 0, p.stderr
    assert objio.read_web_obj(W)[0].shape == (5, 36, 3)


def test_design_writes_web_and_report_together(tmp_path, monkeypatch, capsys):
    """The web was written before the report: a report that could not be
    written (here its path became a folder during the run) left a new web
    beside an old report, with exit 1. Now neither is replaced."""
    from solver import cli, design
    out, rep = tmp_path / "W.obj", tmp_path / "R.json"
    out.write_text("old web\n")
    real_run = design.run

    def run_then_block(*a, **k):
        result = real_run(*a, **k)
        rep.mkdir()  # the user made a folder of that name meanwhile
        return result
    monkeypatch.setattr(design, "run", run_then_block)
    assert cli.main([str(a) for a in quick("--out", out, "--report", rep, "--quiet")]) == cli.EXIT_BAD_INPUT
    assert "R.json" in capsys.readouterr().err
    assert out.read_text() == "old web\n"
    assert sorted(os.listdir(tmp_path)) == ["R.json", "W.obj"]  # no temporary file left


def test_atomic_write_all_replaces_nothing_when_one_file_fails(tmp_path):
    a, b = tmp_path / "a.txt", tmp_path / "b"
    a.write_text("old\n")
    b.mkdir()
    with pytest.raises(InputError, match="it is a directory"):
        objio.atomic_write_all([(a, "new\n"), (b, "x\n")])
    assert a.read_text() == "old\n" and sorted(os.listdir(tmp_path)) == ["a.txt", "b"]
    objio.atomic_write_all([(a, "new\n"), (tmp_path / "c.txt", "c\n")])
    assert a.read_text() == "new\n" and (tmp_path / "c.txt").read_text() == "c\n"


def test_report_has_the_usual_file_mode(tmp_path):
    import stat
    out, rep = tmp_path / "W.obj", tmp_path / "R.json"
    p = subprocess.run([sys.executable, "-m", "solver", *map(str, quick("--out", out, "--report", rep,
                                                                        "--quiet"))],
                       cwd=ROOT, capture_output=True, text=True, timeout=120,
                       preexec_fn=lambda: os.umask(0o022))
    assert p.returncode == 0, p.stderr
    assert stat.S_IMODE(out.stat().st_mode) == 0o644 and stat.S_IMODE(rep.stat().st_mode) == 0o644
    assert json.loads(rep.read_text())["rows"] == 3


@pytest.mark.parametrize("cfg,key", [({"curve": ["x"]}, "curve"), ({"web": 5, "curve": None}, "web"),
                                      ({"out": 3}, "out"), ({"iterations": None}, "iterations"),
                                      ({"flip-side": "false"}, "flip-side"), ({"rows": 4.7}, "rows"),
                                      ({"rows": True}, "rows")])
def test_config_values_of_the_wrong_type_are_bad_input(tmp_path, cfg, key):
    d = {"kind": "GGG", "curve": ref("curve5.obj"), "rows": 3, **cfg}
    f = tmp_path / "d.json"
    f.write_text(json.dumps({k: v for k, v in d.items() if not (k == "curve" and v is None)}))
    out = tmp_path / "W.obj"
    p = solver("design", "--config", f, *(["--out", out] if key != "out" else []))  # flags win
    assert_bad_input(p, out)
    assert p.stderr.startswith(f"error: {key} must"), p.stderr


def test_no_flip_side_switches_off_the_config_files_flip_side(tmp_path):
    f = tmp_path / "d.json"
    f.write_text(json.dumps({"kind": "GGG", "curve": ref("curve5.obj"), "rows": 3, "iterations": 0,
                             "flip-side": True}))
    runs = {}
    for flag in ([], ["--no-flip-side"], ["--flip-side"]):
        out = tmp_path / f"W{len(runs)}.obj"
        p = solver("design", "--config", f, *flag, "--out", out, "--json", "--quiet")
        assert p.returncode == 0, p.stderr
        runs[" ".join(flag)] = (last_json(p.stdout)["design"]["flip-side"], objio.read_web_obj(out)[0])
    assert runs[""][0] is True and runs["--flip-side"][0] is True and runs["--no-flip-side"][0] is False
    assert np.array_equal(runs[""][1], runs["--flip-side"][1])
    assert not np.allclose(runs[""][1][1], runs["--no-flip-side"][1][1])


def test_warnings_print_with_quiet(tmp_path):
    """--quiet silences progress only: an ignored option is still named."""
    out = tmp_path / "W.obj"
    p = solver(*quick("--guide-angle", 10, "--lambda-guide", 0.3, "--diagonal", "mirrored", "--sweeps", 4,
                      "--out", out, "--quiet"))
    assert p.returncode == 0, p.stderr
    lines = p.stderr.splitlines()
    assert [l.split()[1] for l in lines] == ["--guide-angle", "--lambda-guide", "--diagonal", "--sweeps"]
    assert all(l.startswith("warning: ") for l in lines) and out.is_file()


def test_optimize_every_zero_is_bad_input(tmp_path):
    out = tmp_path / "W.obj"
    p = solver(*quick("--optimize-every", 0, "--out", out))
    assert_bad_input(p, out)
    assert "optimize-every must be at least 1" in p.stderr


def test_design_takes_the_kind_from_the_web_header(tmp_path):
    """The issue: "--kind may come from the header (a mismatch is an error)"."""
    P, _ = objio.read_web_obj(ref("AAG.obj"), cols=36)
    W = tmp_path / "aag.obj"
    objio.write_web_obj(W, P[:5], "AAG")
    out = tmp_path / "W.obj"
    p = solver("design", "--web", W, "--rows", 6, "--iterations", 0, "--out", out, "--json", "--quiet")
    assert p.returncode == 0, p.stderr
    assert last_json(p.stdout)["kind"] == "AAG" and objio.read_web_obj(out)[1]["kind"] == "AAG"
    p = solver("design", "--web", W, "--kind", "GGG", "--rows", 6, "--out", tmp_path / "X.obj")
    assert_bad_input(p, tmp_path / "X.obj")


def test_strip_input_says_which_diagonal_it_assumed(tmp_path):
    out = tmp_path / "W.obj"
    p = solver("design", "--kind", "AGG", "--strip", ref("AGG.obj"), "--cols", 36, "--rows", 2,
               "--iterations", 0, "--out", out, "--quiet")
    assert p.returncode == 0, p.stderr
    lines = p.stderr.splitlines()
    assert len(lines) == 1 and "main diagonal" in lines[0] and "--diagonal mirrored" in lines[0]


def test_degenerate_web_input_is_bad_input(tmp_path):
    P, _ = objio.read_web_obj(ref("AAG.obj"), cols=36)
    Q = P.copy()
    Q[11, 5] = Q[11, 4]
    W = tmp_path / "dup.obj"
    objio.write_web_obj(W, Q, "AAG")
    out = tmp_path / "W.obj"
    p = solver("design", "--web", W, "--rows", 42, "--out", out)
    assert_bad_input(p, out)
    assert "vertex 401 (row 11, column 5)" in p.stderr


def test_growth_stopped_is_reported_with_quiet(tmp_path, monkeypatch):
    """The "growth stopped" line is a warning too (in-process, with a session
    whose growth stops at once)."""
    from solver import cli
    from solver import session as SS

    def stop_at_once(self, rows, before=False):
        self.stopped = "growth stopped: test"
        yield ("stopped", self.stopped)

    monkeypatch.setattr(SS.WebSession, "grow_steps", stop_at_once)
    out = tmp_path / "W.obj"
    import contextlib
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        assert cli.main([str(a) for a in quick("--out", out, "--quiet")]) == 0
    assert err.getvalue().splitlines() == ["growth stopped: test"]


def test_bad_input_after_an_ignored_option_is_still_one_line(tmp_path):
    """Warnings about the design wait until its input is accepted: --flip-side
    means nothing for --web, but the error (no row length) is the one line."""
    out = tmp_path / "W.obj"
    p = solver("design", "--kind", "GGG", "--web", ref("GGG.obj"), "--flip-side", "--rows", 42,
               "--out", out)
    assert_bad_input(p, out)
    assert "row length" in p.stderr
    # accepted, the warning is printed (with --quiet too)
    p = solver("design", "--kind", "GGG", "--web", ref("GGG.obj"), "--cols", 36, "--flip-side",
               "--rows", 42, "--iterations", 0, "--out", out, "--quiet")
    assert p.returncode == 0, p.stderr
    assert "--flip-side" in p.stderr


def test_strip_notes_only_where_they_say_something(tmp_path):
    """The assumed-diagonal note is for strips without our header (ours are
    always on the main diagonal); reversing V_0 for the guide reorders the
    output's columns, so it is said even with --quiet."""
    strip = tmp_path / "S.obj"
    p = solver(*quick("--rows", 2, "--out", strip))
    assert p.returncode == 0, p.stderr
    p = solver("design", "--kind", "GGG", "--strip", strip, "--rows", 2, "--iterations", 0,
               "--out", tmp_path / "W.obj")
    assert p.returncode == 0 and "diagonal" not in p.stderr, p.stderr
    p = solver("design", "--kind", "AGG", "--curve", ref("curve5.obj"), "--guide",
               ref("guideCurve.obj"), "--rows", 2, "--iterations", 0, "--out", tmp_path / "A.obj",
               "--quiet")
    assert p.returncode == 0 and "reversed V_0" in p.stderr, p.stderr


def test_an_overflowing_number_in_a_design_file_is_bad_input(tmp_path):
    cfg = tmp_path / "d.json"
    cfg.write_text('{"kind": "GGG", "rows": 4, "tolerance": 1' + "0" * 400 + "}")
    p = solver("design", "--config", cfg, "--curve", ref("curve5.obj"), "--out", tmp_path / "W.obj")
    assert_bad_input(p, tmp_path / "W.obj")
    assert "tolerance" in p.stderr


def test_fabricate_warns_about_a_folded_web_and_its_colliding_slats(tmp_path):
    """The cut files of a folded web are written (report.json lists the
    problems) but it exited 0 without a word; --json left 'checks' out."""
    P, _ = objio.read_web_obj(ref("GGG.obj"), cols=36)
    Q = P.copy()
    Q[20, 18] = P[23, 18]  # pushed past row 22: flipped faces, crossing slats
    f = tmp_path / "fold.obj"
    objio.write_web_obj(f, Q, "GGG")
    p = solver("fabricate", f, "--every", 1, "--width", 0.01, "--out", tmp_path / "cut", "--json")
    assert p.returncode == 0, p.stderr
    j = last_json(p.stdout)
    assert j["checks"]["flipped_faces"] and j["checks"]["slat_collisions"]
    assert "folds over or crosses itself" in p.stderr and "slats collide" in p.stderr
    clean = solver("fabricate", ref("GGG.obj"), "--kind", "GGG", "--cols", 36, "--every", 3,
                   "--width", 0.04, "--out", tmp_path / "ok")
    assert clean.returncode == 0 and "warning" not in clean.stderr, clean.stderr


def test_fabricate_warns_about_an_implausible_unit_scale(tmp_path):
    """--unit-scale 1e-6 on a metre web cut 2-micrometre slats without a word."""
    p = solver("fabricate", ref("GGG.obj"), "--kind", "GGG", "--cols", 36, "--every", 3,
               "--unit-scale", 1e-6, "--width", 0.04, "--out", tmp_path / "dust")
    assert p.returncode == 0 and "check the unit scale" in p.stderr, p.stderr


def test_an_ignored_option_from_a_design_file_says_where_it_came_from(tmp_path):
    cfg = tmp_path / "d.json"
    cfg.write_text(json.dumps({"kind": "GGG", "width-start": 0.8, "rows": 3, "iterations": 0}))
    out = tmp_path / "W.obj"
    objio.write_web_obj(out, objio.read_web_obj(ref("GGG.obj"), cols=36)[0][:3], "GGG")
    p = solver("design", "--config", cfg, "--web", out, "--out", tmp_path / "X.obj")
    assert p.returncode == 0, p.stderr
    assert "--width-start is ignored with --web" in p.stderr and f"(set in {cfg})" in p.stderr
    p = solver("design", "--config", cfg, "--web", out, "--width-start", 0.9, "--out", tmp_path / "X.obj")
    assert "--width-start is ignored" in p.stderr and "set in" not in p.stderr, p.stderr


def test_every_option_has_help_with_the_defaults_it_quotes():
    """`python -m solver design --help` listed a dozen flags (the weights, the
    first strip's width and tilt, the step rule) with no word on what they
    do or what they default to."""
    from solver import cli
    from solver import design as DS
    from solver.optimize import Weights

    parser = cli.build_parser()
    subs = next(a for a in parser._actions if a.dest == "command").choices
    assert set(subs) == {"design", "evaluate", "fabricate"}
    for name, sub in subs.items():
        for action in sub._actions:
            assert action.help, f"{name} {action.option_strings or action.dest} has no help text"
    helps = {a.dest: a.help for a in subs["design"]._actions}
    w = Weights()
    assert f"default {w.fair:g}" in helps["lambda_fair"]
    assert f"default {w.appro:g}" in helps["lambda_appro"]
    assert f"default {w.guide:g}" in helps["lambda_guide"]
    assert f"default {DS.DEFAULTS['iterations']}" in helps["iterations"]
    assert f"default {DS.DEFAULTS['tolerance']:g}" in helps["tolerance"]
    assert f"default {DS.DEFAULTS['sweeps']}" in helps["sweeps"]
    assert DS.DEFAULTS["width-start"] == 1.0 and DS.DEFAULTS["tilt-start"] == 0.0
    out = solver("design", "--help")
    assert out.returncode == 0 and "λ_fair" in out.stdout and "degrees" in out.stdout


def test_fabricate_refuses_a_unit_scale_whose_cut_sheet_overflows(tmp_path):
    """--unit-scale 1e306 wrote inf and nan into slats.svg and slats.dxf, exit 0."""
    out = tmp_path / "cut"
    r = solver("fabricate", ref("GGG.obj"), "--cols", 36, "--kind", "GGG", "--unit-scale", "1e306",
               "--out", out)
    assert r.returncode == 2 and "overflow" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not out.exists()


@pytest.mark.parametrize("case", ["inner", "boundary", "line"])
def test_fabricate_checks_the_web_as_evaluate_does(tmp_path, case):
    """Two coincident vertices printed a NumPy RuntimeWarning and wrote NaN-free
    but meaningless cut files with exit 0 (inner) or only a flipped-face
    warning (boundary); a web on one line said "slat width must be a
    positive number, not 0.0" although no width was given. Now they are
    refused like evaluate and design refuse them."""
    P, _ = objio.read_web_obj(ref("GGG.obj"), cols=36)
    if case == "inner":
        P[3, 11] = P[3, 10]
    elif case == "boundary":
        P[0, 1] = P[0, 0]
    else:
        t = np.linspace(0.0, 1.0, P.shape[0] * P.shape[1]).reshape(P.shape[:2])
        P = np.stack([t, 2 * t, 3 * t], axis=-1)
    f = tmp_path / "bad.obj"
    objio.write_web_obj(f, P, "GGG")
    out = tmp_path / "cut"
    p = solver("fabricate", f, "--out", out)
    assert_bad_input(p, out)
    assert "bad.obj" in p.stderr
    assert ("zero-length" in p.stderr) if case != "line" else ("line" in p.stderr), p.stderr
    assert "RuntimeWarning" not in p.stderr and "slat width" not in p.stderr


def test_a_read_only_out_directory_is_refused_before_the_work(tmp_path, monkeypatch):
    """fabricate found a read-only --out only when writing, after the work,
    and said just "Permission denied". (Permissions are simulated: the tests
    may run as root, whom they do not stop.)"""
    from solver import outdir

    real = os.access
    ro = tmp_path / "ro"
    ro.mkdir()
    monkeypatch.setattr(os, "access", lambda p, mode: False if Path(p) == ro else real(p, mode))
    with pytest.raises(InputError, match="permission denied.*choose a directory"):
        outdir.check(str(ro / "cut"))  # a new directory in a read-only one
    with pytest.raises(InputError, match="permission denied"):
        outdir.check(str(ro))  # an existing read-only directory
    assert outdir.check(str(tmp_path / "ok")) == str(tmp_path / "ok")


def test_a_report_saved_elsewhere_repeats_a_run_given_relative_flags(tmp_path):
    """Flags' paths were recorded as typed ('../shared/data/curve5.obj'),
    while a design file's paths are read from its own folder: the report's
    design, saved in another folder, could not find the curve."""
    work = tmp_path / "work"
    work.mkdir()
    write_curve(work / "c.obj", objio.read_web_obj(ref("GGG.obj"), cols=36)[0][0])
    p = subprocess.run([sys.executable, "-m", "solver", "design", "--kind", "GGG", "--curve", "c.obj",
                        "--rows", "3", "--iterations", "0", "--out", "w.obj", "--report", "r.json",
                        "--quiet"], cwd=work, capture_output=True, text=True, timeout=120,
                       env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert p.returncode == 0, p.stderr
    d = json.loads((work / "r.json").read_text())["design"]
    assert (d["curve"], d["out"], d["report"]) == tuple(str(work / f) for f in ("c.obj", "w.obj", "r.json"))
    saved = tmp_path / "elsewhere" / "d.json"
    saved.parent.mkdir()
    saved.write_text(json.dumps(dict(d, out="w2.obj", report=None)))
    q = solver("design", "--config", saved, "--quiet")
    assert q.returncode == 0, q.stderr
    np.testing.assert_allclose(objio.read_web_obj(saved.parent / "w2.obj")[0],
                               objio.read_web_obj(work / "w.obj")[0], rtol=0, atol=1e-12)


def test_paths_in_a_design_file_are_taken_from_its_folder(tmp_path):
    """{"curve": "arch.obj"} beside the design file failed from any other
    directory ("curve file 'arch.obj' not found"): the file's paths were
    taken from the current directory. Flags still are."""
    sub = tmp_path / "cfg" / "sub"
    sub.mkdir(parents=True)
    X, _ = objio.read_web_obj(ref("GGG.obj"), cols=36)
    write_curve(sub / "arch.obj", X[0])
    (sub / "d.json").write_text(json.dumps({"kind": "GGG", "rows": 4, "curve": "arch.obj",
                                            "out": "arch_web.obj", "report": "r.json"}))
    p = solver("design", "--config", sub / "d.json", "--quiet")  # run from the repository root
    assert p.returncode == 0, p.stderr
    assert (sub / "arch_web.obj").exists() and (sub / "r.json").exists()
    rep = json.loads((sub / "r.json").read_text())
    assert rep["design"]["curve"] == str(sub / "arch.obj")  # the report names the file it read
    # the report's design repeats the run from anywhere
    again = tmp_path / "again.json"
    again.write_text(json.dumps(dict(rep["design"], out=str(tmp_path / "w2.obj"), report=None)))
    q = solver("design", "--config", again, "--quiet")
    assert q.returncode == 0, q.stderr
    P1, _ = objio.read_web_obj(sub / "arch_web.obj")
    P2, _ = objio.read_web_obj(tmp_path / "w2.obj")
    np.testing.assert_array_equal(P1, P2)


@pytest.mark.parametrize("text, what", [
    ('{"kind": "GGG", "rows": 4, "rows": 5}', "'rows' twice"),
    ('{"kind": "GGG", "lambda_fair": 1e-3, "lambda-fair": 1e-4}', "as 'lambda_fair' and 'lambda-fair'"),
])
def test_a_key_given_twice_in_a_design_file_is_refused(tmp_path, text, what):
    """Both were taken silently, the last one winning."""
    cfg = tmp_path / "d.json"
    cfg.write_text(text)
    p = solver("design", "--config", cfg, "--curve", ref("curve5.obj"), "--out", tmp_path / "W.obj")
    assert_bad_input(p, tmp_path / "W.obj")
    assert what in p.stderr and "keep one" in p.stderr


def test_json_may_be_set_in_a_design_file(tmp_path):
    """--json is a design option the README lists; a design file refused it
    as an unknown key."""
    cfg = tmp_path / "d.json"
    cfg.write_text(json.dumps({"kind": "GGG", "rows": 3, "json": True, "quiet": True}))
    p = solver("design", "--config", cfg, "--curve", ref("curve5.obj"), "--cols", 20,
               "--out", tmp_path / "W.obj")
    assert p.returncode == 0, p.stderr
    assert last_json(p.stdout)["rows"] == 3
    cfg.write_text(json.dumps({"kind": "GGG", "rows": 3, "json": "yes"}))
    p = solver("design", "--config", cfg, "--curve", ref("curve5.obj"), "--out", tmp_path / "X.obj")
    assert_bad_input(p, tmp_path / "X.obj")
    assert "'json' must be true or false" in p.stderr


def test_a_header_less_web_asks_for_its_row_length_and_kind_at_once(tmp_path):
    P, _ = objio.read_web_obj(ref("GGG.obj"), cols=36)
    f = tmp_path / "bare.obj"
    f.write_text("".join("v %r %r %r\n" % tuple(p) for p in P.reshape(-1, 3)))
    p = solver("evaluate", f)
    assert_bad_input(p)
    assert "--cols N" in p.stderr and "--kind GGG, AGG or AAG" in p.stderr
    p = solver("evaluate", f, "--kind", "GGG")  # the kind given: only the row length is asked for
    assert_bad_input(p)
    assert "--cols N" in p.stderr and "--kind" not in p.stderr


def test_a_straight_guide_is_refused_for_what_a_guide_needs(tmp_path):
    """It said "a web needs a curved first curve" about the guide."""
    g = tmp_path / "g.obj"
    write_curve(g, np.outer(np.linspace(0, 1, 8), [0.0, 0.0, 1.0]))
    p = solver("design", "--kind", "AGG", "--curve", ref("curve5.obj"), "--guide", g, "--rows", 4,
               "--out", tmp_path / "W.obj")
    assert_bad_input(p, tmp_path / "W.obj")
    assert "guide curve is straight" in p.stderr and "binormals" in p.stderr
    assert "first curve" not in p.stderr


def test_a_mistyped_size_is_refused_at_once(tmp_path):
    """--cols 1000000 ran for minutes (5 GB and growing) without a word."""
    for args in (("--cols", 1000000, "--rows", 3), ("--cols", 20, "--rows", 10 ** 7)):
        p = solver("design", "--kind", "GGG", "--curve", ref("curve5.obj"), *args,
                   "--out", tmp_path / "W.obj", timeout=30)
        assert_bad_input(p, tmp_path / "W.obj")
        assert "check --" in p.stderr


def test_import_solver_loads_no_numpy_until_used():
    """The package's names load on first use, so `python -m solver` can word
    a Ctrl+C that comes while NumPy and SciPy load."""
    code = ("import sys, solver; a = 'numpy' in sys.modules; solver.WebSession; "
            "print(a, 'numpy' in sys.modules)")
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert p.stdout.split() == ["False", "True"], p.stderr


def test_ctrl_c_while_loading_is_one_line(monkeypatch, capsys):
    """Ctrl+C in the first 0.3 s (while NumPy and SciPy load) printed a
    traceback ending in KeyboardInterrupt, or NumPy's long ImportError. The
    import is made to raise it here, in-process: a real signal's timing
    depends on the machine."""
    import importlib.abc

    import solver.__main__ as M

    class Interrupting(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name == "solver.cli":
                raise KeyboardInterrupt
            return None

    import solver

    monkeypatch.delitem(sys.modules, "solver.cli", raising=False)
    monkeypatch.delattr(solver, "cli", raising=False)
    monkeypatch.setattr(sys, "meta_path", [Interrupting()] + sys.meta_path)
    assert M._run() == 130
    assert capsys.readouterr().err.strip() == "error: interrupted"


def test_ctrl_c_while_threadpoolctl_looks_for_blas_is_an_interrupt(monkeypatch):
    """threadpoolctl finds BLAS through a ctypes callback, where a Ctrl+C
    was printed as a traceback and swallowed: the command ran on and exited
    0 (about 1 in 30 signals at 0.25 s). The controller is now made with the
    interrupt held back and passed on once it is made."""
    import signal

    from solver import _blas

    done = []

    class Controller:  # stands in for threadpoolctl's: the signal lands inside
        def __init__(self):
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):  # Python runs the handler between bytecodes
                pass
            done.append(True)

    monkeypatch.setattr(_blas, "ThreadpoolController", Controller)
    monkeypatch.setattr(_blas, "_controller", None)
    monkeypatch.setenv("GRIDSHELL_BLAS_THREADS", "1")
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            _blas.blas_threads()
    finally:
        signal.signal(signal.SIGINT, previous)
    assert done == [True]  # made to the end, the interrupt after it

    class Failing(Controller):  # the scan fails after the signal: the interrupt still comes
        def __init__(self):
            super().__init__()
            raise OSError("no libraries")
    monkeypatch.setattr(_blas, "ThreadpoolController", Failing)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            _blas.blas_threads()
        # an ignored SIGINT stays ignored, and the scan's own error comes through
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        with pytest.raises(OSError):
            _blas.blas_threads()
        assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)


def test_ctrl_c_during_a_command_is_exit_130(monkeypatch, capsys):
    """An interrupt after the import (in the work itself) is main()'s to
    word: exit 130 and one line, not 1."""
    from solver import cli

    def interrupted(args):
        raise KeyboardInterrupt
    monkeypatch.setattr(cli, "cmd_evaluate", interrupted)
    assert cli.main(["evaluate", "w.obj"]) == 130
    assert capsys.readouterr().err.strip() == "error: interrupted"


def test_ctrl_c_on_the_command_line_is_one_line():
    """The same through a real signal (a smoke test: where the signal lands
    depends on the machine's speed)."""
    import signal
    import time

    p = subprocess.Popen([sys.executable, "-m", "solver", "evaluate", ref("GGG.obj"), "--kind",
                          "GGG", "--cols", "36"], cwd=ROOT, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    time.sleep(0.2)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    if p.returncode == -signal.SIGINT:
        return  # before the interpreter took over SIGINT (a very slow start): nothing of ours ran
    assert p.returncode in (130, 0), err  # 0: it finished first
    assert "Traceback" not in err and "IMPORTANT" not in err, err


def test_an_interrupt_inside_an_import_error_is_an_interrupt():
    import solver.__main__ as M

    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise ImportError("IMPORTANT: PLEASE READ THIS")
    except ImportError as exc:
        assert M._interrupted(exc)
    assert not M._interrupted(ImportError("no module named x"))


def test_an_interrupt_that_numpy_turns_into_an_import_error_is_an_interrupt(monkeypatch, capsys):
    """Ctrl+C while SciPy's C extensions import NumPy: NumPy prints the
    KeyboardInterrupt and raises "numpy._core.multiarray failed to import"
    with no link back to it, which came out as a traceback and exit 1 (seen
    once in CI). The SIGINT handler's flag tells it from a broken install."""
    import signal

    import solver
    import solver.__main__ as M

    class NumpyLike:
        def find_spec(self, name, path=None, target=None):
            if name == "solver.cli":
                try:
                    M._on_sigint(signal.SIGINT, None)  # what the real signal runs
                except KeyboardInterrupt:
                    pass  # NumPy's import_array prints it and goes on to...
                raise ImportError("numpy._core.multiarray failed to import")
            return None

    monkeypatch.setattr(M, "SIGINT_SEEN", False)
    monkeypatch.delitem(sys.modules, "solver.cli", raising=False)
    monkeypatch.delattr(solver, "cli", raising=False)
    monkeypatch.setattr(sys, "meta_path", [NumpyLike()] + sys.meta_path)
    old = signal.getsignal(signal.SIGINT)
    try:
        assert M._run() == 130
    finally:
        signal.signal(signal.SIGINT, old)
    assert capsys.readouterr().err.strip() == "error: interrupted"
    # without a Ctrl+C the same import error is not an interrupt
    monkeypatch.setattr(M, "SIGINT_SEEN", False)

    class Broken:
        def find_spec(self, name, path=None, target=None):
            if name == "solver.cli":
                raise ImportError("numpy._core.multiarray failed to import")
            return None

    monkeypatch.setattr(sys, "meta_path", [Broken()] + sys.meta_path[1:])
    try:
        with pytest.raises(ImportError):
            M._run()
    finally:
        signal.signal(signal.SIGINT, old)


def test_a_bent_three_point_curve_is_enough_when_resampled(tmp_path):
    """Blender's reader takes 3 points, then the solver asked for 4 and
    pointed at --cols, although the curve was being resampled to --cols."""
    c = tmp_path / "c.obj"
    write_curve(c, [(0, 0, 0), (1, 0, 0.5), (2, 0.3, 0)])
    p = solver("design", "--kind", "GGG", "--curve", c, "--cols", 14, "--rows", 3, "--quiet",
               "--out", tmp_path / "W.obj")
    assert p.returncode == 0, p.stderr
    P, _ = objio.read_web_obj(tmp_path / "W.obj")
    assert P.shape == (3, 14, 3)
    p = solver("design", "--kind", "GGG", "--curve", c, "--rows", 3, "--out", tmp_path / "X.obj")
    assert_bad_input(p, tmp_path / "X.obj")  # without resampling, 4 points are needed
    assert "at least 4" in p.stderr and "--cols" in p.stderr


def test_a_closed_stdout_ends_quietly(tmp_path):
    """``evaluate ... | head`` where the reader has gone before the output:
    exit 141 (as a tool killed by SIGPIPE) without the BrokenPipeError
    traceback Python prints by default."""
    web = tmp_path / "web.obj"
    from solver import objio
    from tests import analytic
    objio.write_web_obj(web, analytic.cylinder_ggg(6, 8), "GGG")
    r, w = os.pipe()
    os.close(r)  # nobody will read
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    try:
        p = subprocess.run([sys.executable, "-m", "solver", "evaluate", str(web)], cwd=ROOT,
                           stdout=w, stderr=subprocess.PIPE, text=True, timeout=120, env=env)
    finally:
        os.close(w)
    assert p.returncode == 141, p.stderr
    assert p.stderr == ""


def test_a_stderr_closed_at_start_is_no_crash(tmp_path):
    """Started with stderr closed (``2>&-``), sys.stderr is None: holding
    the import's stderr back wrote to None (exit 1, nothing printed)."""
    web = tmp_path / "web.obj"
    from solver import objio
    from tests import analytic
    objio.write_web_obj(web, analytic.cylinder_ggg(6, 8), "GGG")
    p = subprocess.run(f'"{sys.executable}" -m solver evaluate "{web}" --json 2>&-', shell=True,
                       cwd=ROOT, stdout=subprocess.PIPE, text=True, timeout=120)
    assert p.returncode == 0 and json.loads(p.stdout)["kind"] == "GGG"


def test_a_stdout_closed_at_start_is_no_crash(tmp_path):
    """Started with stdout closed (``1>&-``), sys.stdout is None and the
    final flush raised AttributeError (exit 1, a traceback)."""
    web = tmp_path / "web.obj"
    from solver import objio
    from tests import analytic
    objio.write_web_obj(web, analytic.cylinder_ggg(6, 8), "GGG")
    p = subprocess.run(f'"{sys.executable}" -m solver evaluate "{web}" --json 1>&-', shell=True,
                       cwd=ROOT, stderr=subprocess.PIPE, text=True, timeout=120)
    assert (p.returncode, p.stderr) == (0, "")


def test_evaluate_auto_takes_the_diagonal_design_and_fabricate_take(tmp_path):
    """A flat header-less web satisfies both diagonals to rounding: auto said
    "mirrored" (the raw lower E_c) where design --web, fabricate and Import
    Web OBJ take it as main. The paper's AAG web with its rows reversed stays mirrored."""
    from tests import analytic as an

    flat = tmp_path / "flat.obj"
    P = an.plane_web(8, 11)
    flat.write_text("".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in P.reshape(-1, 3).tolist()))
    p = solver("evaluate", flat, "--cols", 11, "--kind", "GGG", "--json")
    assert p.returncode == 0, p.stderr
    j = last_json(p.stdout)
    assert j["diagonal"] == "main" and j["E_c"] < 1e-20 and j["E_c_other_diagonal"] < 1e-20
    if not os.path.exists(ref("AAG.obj")):
        pytest.skip("reference data not present")
    Q, _ = objio.read_web_obj(ref("AAG.obj"), cols=36)
    mirrored = tmp_path / "mirrored.obj"
    mirrored.write_text("".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in Q[:, ::-1].reshape(-1, 3).tolist()))
    p = solver("evaluate", mirrored, "--cols", 36, "--kind", "AAG", "--json")
    j = last_json(p.stdout)
    assert j["diagonal"] == "mirrored" and j["E_c"] < 0.5 * j["E_c_other_diagonal"]
    assert "header" not in p.stderr  # no header: nothing to contradict


def test_a_header_without_kind_is_not_called_missing(tmp_path):
    P, _ = objio.read_web_obj(ref("GGG.obj"), cols=36) if os.path.exists(ref("GGG.obj")) else (None, None)
    if P is None:
        pytest.skip("reference data not present")
    f = tmp_path / "nokind.obj"
    f.write_text("# gridshell-web rows=42 cols=36\n"
                 + "".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in P.reshape(-1, 3).tolist()))
    for cmd in (["evaluate", f], ["fabricate", f, "--out", tmp_path / "o"]):
        p = solver(*cmd)
        assert_bad_input(p)
        assert "names no kind=" in p.stderr and "no gridshell-web header" not in p.stderr
