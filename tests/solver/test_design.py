"""solver.design: a whole run from a curve, two curves or a web to a report.

Checks against the spec (issue 2, "First strips, propagation, guide curves"
and "Command line"): modest designs from curve5 for every kind reach the
accuracy targets, the report agrees with evaluate, the guide reverses V_0,
--rows semantics, design validation, two-curve input, the full design in
the report, and unit independence.
"""
from pathlib import Path

import numpy as np
import pytest

from solver import curves as CV
from solver import design as DS
from solver import energy as EN
from solver import objio
from solver import web as W
from solver.errors import InputError

ROOT = Path(__file__).resolve().parents[2]
from tests.refdata import ref as _ref  # noqa: E402

ROWS = 10


def ref(name):
    return str(_ref(name))


def curve5():
    return objio.read_curve_obj(ref("curve5.obj"))


def dist_to_polyline(p, G):
    a, d = G[:-1], np.diff(G, axis=0)
    t = np.clip(np.einsum("psj,sj->ps", p[:, None] - a[None], d) / np.einsum("sj,sj->s", d, d), 0, 1)
    foot = a[None] + t[..., None] * d[None]
    return np.linalg.norm(p[:, None] - foot, axis=2).min(axis=1)


REPORT_KEYS = {"kind", "rows", "cols", "vertices", "E_c", "E_fair_per_vertex", "bbd", "angle_deg",
               "diagonal", "reversed", "converged", "iterations", "seconds", "weights", "history",
               "design"}


_cache = {}


def designed(kind):
    """One 10-row design per kind from curve5 (AGG with guideCurve.obj), shared by tests."""
    if kind not in _cache:
        d = {"kind": kind, "curve": ref("curve5.obj"), "rows": ROWS}
        if kind == "AGG":
            d["guide"] = ref("guideCurve.obj")
        _cache[kind] = DS.run(d)
    return _cache[kind]


@pytest.mark.parametrize("kind", ["GGG", "AAG", "AGG"])
def test_design_from_curve5(kind):
    s, rep = designed(kind)
    P = s.P
    assert P.shape == (ROWS, 36, 3)
    assert np.isfinite(P).all()
    ev = EN.evaluate(P, kind)
    assert ev.E_c <= 1e-5
    assert ev.E_fair_per_vertex <= 1e-4
    assert rep["E_c"] == pytest.approx(ev.E_c, rel=1e-2, abs=0)
    assert rep["E_fair_per_vertex"] == pytest.approx(ev.E_fair_per_vertex, rel=1e-2, abs=0)
    assert REPORT_KEYS <= set(rep)
    assert rep["kind"] == kind and rep["rows"] == ROWS and rep["cols"] == 36
    assert rep["vertices"] == ROWS * 36
    assert rep["converged"] == (rep["E_c"] <= 1e-5)
    assert rep["iterations"] > 0 and rep["iterations"] == len(rep["history"])
    assert set(rep["seconds"]) >= {"propagation", "optimization", "total"}
    assert rep["seconds"]["total"] >= rep["seconds"]["optimization"] >= 0
    assert rep["bbd"] == pytest.approx(W.bbd(P), rel=1e-12, abs=0)
    # no blow-up in size: the web stays of the order of the curve
    assert rep["bbd"] < 5 * W.bbd(curve5())
    # row 0 still approximates V_0 (reversed if the report says so)
    C = curve5()
    row0 = P[0][::-1] if rep["reversed"] else P[0]
    assert np.linalg.norm(row0 - C, axis=1).max() < 0.05 * W.reference_length(C)
    # the web is on the main diagonal: the diagonal test agrees
    assert EN.evaluate(P, kind, "auto").diagonal == "main"


def test_agg_guide_reverses_and_steers():
    """guideCurve.obj starts at curve5's first point and leans inward, so V_0
    is reversed (issue 2) and the guide steers the column at V_0's (new)
    last end."""
    s, rep = designed("AGG")
    assert rep["reversed"] is True
    C = curve5()
    G = objio.read_curve_obj(ref("guideCurve.obj"))
    L = W.reference_length(C)
    np.testing.assert_allclose(s.P[0, -1], C[0], atol=0.05 * L)
    col = s.P[:, -1]
    assert dist_to_polyline(col, G).max() < 0.05 * L
    # the other boundary column is not on the guide
    assert dist_to_polyline(s.P[1:, 0], G).min() > 1.0 * L


@pytest.mark.parametrize("kind", ["GGG", "AAG"])
def test_no_guide_no_reversal(kind):
    _, rep = designed(kind)
    assert rep["reversed"] is False


def test_rows_equal_to_input_only_optimizes():
    P, _ = objio.read_web_obj(ref("GGG.obj"), cols=36)
    P = P[:8].copy()
    e0 = EN.evaluate(P, "GGG").E_c
    s, rep = DS.run({"kind": "GGG", "web": P, "rows": 8, "iterations": 5, "tolerance": 0})
    assert s.P.shape == (8, 36, 3)
    assert rep["seconds"]["propagation"] == 0.0
    # every polish round is capped by --iterations (4 rounds at most)
    assert 0 < rep["iterations"] <= 5 * (DS.POLISH_ROUNDS + 1)
    assert all(h.get("rows", 8) == 8 for h in rep["history"])
    assert rep["E_c"] <= 0.5 * e0
    assert rep["converged"] is False  # tolerance 0
    assert rep["approximate"] == "strip"  # the default for web input
    np.testing.assert_allclose(s.P[:2], P[:2], atol=0.05 * W.reference_length(P[0]))


def test_polish_rule_auto_is_lm_and_gn_can_be_forced():
    """--optimizer auto polishes a finished web with LM (adaptive damping,
    only accepted steps lowering the energy); 'gn' keeps the fixed damping."""
    P, _ = objio.read_web_obj(ref("AAG.obj"), cols=36)
    P = P[:6].copy()
    d = {"kind": "AAG", "web": P, "rows": 6, "iterations": 4, "tolerance": 0}
    _, lm = DS.run(d)
    _, gn = DS.run(dict(d, optimizer="gn"))
    damp_lm = [h["damping"] for h in lm["history"]]
    damp_gn = [h["damping"] for h in gn["history"]]
    assert len(set(damp_lm)) > 1
    assert len(set(damp_gn)) == 1
    assert lm["E_c"] < EN.evaluate(P, "AAG").E_c


def test_polish_of_the_papers_aag_web_reaches_the_target():
    """The paper's finished AAG web through the command-line path (--web,
    --rows equal to its rows, default weights and tolerance 1e-5): the polish
    reaches E_c <= 1e-5 (five times better than the paper's 4.9e-5) within
    its first round, at the paper's weights (before geodesic acceleration:
    50 iterations over three rounds, λ_appro lowered to 0.01), holding the strip."""
    P, _ = objio.read_web_obj(ref("AAG.obj"), cols=36)
    s, rep = DS.run({"kind": "AAG", "web": ref("AAG.obj"), "cols": 36, "rows": 42})
    assert rep["approximate"] == "strip"
    assert rep["converged"] and rep["E_c"] <= 1e-5
    assert rep["E_c"] == pytest.approx(EN.evaluate(s.P, "AAG").E_c, rel=1e-12, abs=0)
    assert 0 < rep["iterations"] <= DS.DEFAULTS["iterations"]
    assert all(h["accepted"] for h in rep["history"])
    assert rep["E_fair_per_vertex"] <= 1.35 * EN.evaluate(P, "AAG").E_fair_per_vertex
    np.testing.assert_allclose(s.P[:2], P[:2], atol=0.01 * W.reference_length(P[0]))


def test_zero_iterations_propagates_only():
    s, rep = DS.run({"kind": "GGG", "curve": ref("curve5.obj"), "rows": 4, "iterations": 0})
    assert s.P.shape == (4, 36, 3) and np.isfinite(s.P).all()
    assert rep["iterations"] == 0 and rep["history"] == []


def test_rows_fewer_than_input_is_an_input_error():
    P, _ = objio.read_web_obj(ref("GGG.obj"), cols=36)
    with pytest.raises(InputError) as ei:
        DS.run({"kind": "GGG", "web": P[:6].copy(), "rows": 5})
    assert "\n" not in str(ei.value) and "5" in str(ei.value)
    with pytest.raises(InputError):
        DS.run({"kind": "GGG", "curve": ref("curve5.obj"), "rows": 1})


BAD_DESIGNS = [
    ({"kind": "GGG", "curve": "c.obj", "rows": 5, "colour": "red"}, "colour"),
    ({"kind": "XYZ", "curve": "c.obj", "rows": 5}, "kind"),
    ({"curve": "c.obj", "rows": 5}, "kind"),
    ({"kind": "GGG", "curve": "c.obj"}, "rows"),
    ({"kind": "GGG", "curve": "c.obj", "rows": "many"}, "rows"),
    ({"kind": "GGG", "curve": "c.obj", "rows": -3}, "rows"),
    ({"kind": "GGG", "curve": "c.obj", "rows": 5, "cols": 3}, "cols"),
    ({"kind": "GGG", "curve": "c.obj", "rows": 5, "tolerance": "tiny"}, "tolerance"),
    ({"kind": "GGG", "curve": "c.obj", "rows": 5, "tolerance": float("nan")}, "tolerance"),
    ({"kind": "GGG", "curve": "c.obj", "rows": 5, "lambda-fair": -1e-4}, "lambda-fair"),
    ({"kind": "GGG", "curve": "c.obj", "rows": 5, "diagonal": "sideways"}, "diagonal"),
    ({"kind": "GGG", "curve": "c.obj", "rows": 5, "optimizer": "adam"}, "optimizer"),
    ({"kind": "GGG", "curve": "c.obj", "rows": 5, "approximate": "all"}, "approximate"),
    ({"kind": "GGG", "curve": "c.obj", "rows": 5, "propagation": "magic"}, "propagation"),
    ({"kind": "GGG", "curve": "c.obj", "web": "w.obj", "rows": 5}, "input"),
    ({"kind": "GGG", "rows": 5}, "input"),
    ({"kind": "GGG", "strip": "s.obj", "curve2": "c2.obj", "rows": 5}, "curve2"),
    ({"kind": "AAG", "curve": "c.obj", "guide": "g.obj", "rows": 5}, "AAG"),
    ({"kind": "AGG", "curve": "c.obj", "energy": "angle", "rows": 5}, "GGG"),
]


@pytest.mark.parametrize("design,word", BAD_DESIGNS)
def test_normalize_rejects_bad_designs(design, word):
    with pytest.raises(InputError) as ei:
        DS.normalize(design)
    msg = str(ei.value)
    assert msg and "\n" not in msg
    assert word.lower() in msg.lower()


def test_normalize_fills_defaults_and_accepts_underscores():
    d = DS.normalize({"kind": "ggg", "curve": "c.obj", "rows": "7", "lambda_fair": "2e-4",
                      "flip_side": True})
    assert d["kind"] == "GGG" and d["rows"] == 7
    assert d["lambda-fair"] == 2e-4 and d["flip-side"] is True
    assert set(d) == set(DS.DEFAULTS)
    assert d["tolerance"] == 1e-5 and d["diagonal"] == "auto" and d["optimizer"] == "auto"


def test_report_carries_the_design_and_repeats():
    s, rep = designed("GGG")
    des = rep["design"]
    assert set(DS.DEFAULTS) - {"quiet"} <= set(des)
    assert des["kind"] == "GGG" and des["rows"] == ROWS
    assert des["curve"] == ref("curve5.obj")
    s2, rep2 = DS.run(des)
    np.testing.assert_allclose(s2.P, s.P, rtol=0, atol=1e-12)
    assert rep2["E_c"] == pytest.approx(rep["E_c"], rel=1e-9, abs=0)


def binormal_offset(C, dist):
    e1, e2 = C[1:-1] - C[:-2], C[2:] - C[1:-1]
    b = np.cross(e1, e2)
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    b = np.concatenate([b[:1], b, b[-1:]])
    return C + dist * b


@pytest.mark.parametrize("kind", ["GGG", "AAG"])
def test_design_from_curve5_and_an_offset_copy(kind):
    """curve5 and an offset copy (V_1 = V_0 + 0.06 b, b the discrete
    binormal, about one edge length): an accurate web through both. The
    designer's V_1 decides the web's fairness, so only a blow-up is ruled
    out there (the 1e-4 target is checked on the paper's own rows below)."""
    C = curve5()
    C2 = binormal_offset(C, 0.06)
    s, rep = DS.run({"kind": kind, "curve": C, "curve2": C2, "rows": 8})
    assert s.P.shape == (8, 36, 3) and np.isfinite(s.P).all()
    ev = EN.evaluate(s.P, kind)
    assert ev.E_c <= 1e-5
    assert ev.E_fair_per_vertex <= 5e-4
    assert rep["E_c"] == pytest.approx(ev.E_c, rel=1e-2, abs=0)
    L = W.reference_length(C)
    assert np.linalg.norm(s.P[0] - C, axis=1).max() < 0.05 * L
    assert rep["approximate"] == "curve"  # V_0 only, so V_1 may move (issue 2)
    # the strip is made of the two curves: without optimization, rows 0 and 1
    # are V_0 and V_1
    s0, _ = DS.run({"kind": kind, "curve": C, "curve2": C2, "rows": 3, "iterations": 0})
    np.testing.assert_allclose(s0.P[0], C, atol=1e-12)
    np.testing.assert_allclose(s0.P[1], C2, atol=1e-12)


@pytest.mark.parametrize("kind", ["GGG", "AAG"])
def test_a_second_curve_drawn_backwards_is_paired_end_to_end(kind):
    """V_1 drawn from V_0's end to its start was paired point by point: the
    strip crossed itself (U edges 3.6 -> 0.3 -> 3.3) and was reported as
    converged. It is reversed, with a note, and gives the same web."""
    C = curve5()
    C2 = binormal_offset(C, 0.06)
    notes = []
    s0, _ = DS.run({"kind": kind, "curve": C, "curve2": C2, "rows": 3, "iterations": 0})
    s1, _ = DS.run({"kind": kind, "curve": C, "curve2": C2[::-1].copy(), "rows": 3,
                    "iterations": 0}, warn=notes.append)
    np.testing.assert_array_equal(s1.P, s0.P)
    assert any("V_1 runs the other way" in n for n in notes), notes
    notes.clear()
    DS.run({"kind": kind, "curve": C, "curve2": C2, "rows": 3, "iterations": 0}, warn=notes.append)
    assert not any("V_1" in n for n in notes)


@pytest.mark.parametrize("kind", ["GGG", "AAG"])
def test_design_from_the_papers_first_two_rows(kind):
    """V_0, V_1 = rows 0 and 1 of the paper's web (paper Fig. 21)."""
    P, _ = objio.read_web_obj(ref(f"{kind}.obj"), cols=36)
    s, rep = DS.run({"kind": kind, "curve": P[0], "curve2": P[1], "rows": 8})
    ev = EN.evaluate(s.P, kind)
    assert ev.E_c <= 1e-5 and ev.E_fair_per_vertex <= 1e-4
    np.testing.assert_allclose(s.P[0], P[0], atol=0.05 * W.reference_length(P[0]))


@pytest.mark.parametrize("kind", ["GGG", "AGG"])
def test_design_is_scale_invariant(kind):
    C = curve5()
    d = {"kind": kind, "rows": 6}
    if kind == "AGG":
        G = objio.read_curve_obj(ref("guideCurve.obj"))
        a = DS.run(dict(d, curve=C, guide=G))
        b = DS.run(dict(d, curve=1000 * C, guide=1000 * G))
    else:
        a = DS.run(dict(d, curve=C))
        b = DS.run(dict(d, curve=1000 * C))
    (sa, ra), (sb, rb) = a, b
    assert rb["E_c"] == pytest.approx(ra["E_c"], rel=0.03, abs=0)
    assert rb["E_fair_per_vertex"] == pytest.approx(1e6 * ra["E_fair_per_vertex"], rel=0.03, abs=0)
    assert rb["reversed"] == ra["reversed"]
    np.testing.assert_allclose(sb.P, 1000 * sa.P, rtol=0, atol=1e-3 * W.bbd(sb.P))


def test_agg_held_strip_fixes_the_web_in_its_domain_of_dependence():
    """Why the held paper strip cannot be grown fair (the xfail below): in an
    AGG web, V asymptotic makes the normal at (r, c) the binormal of V_r, and
    the U chord, U and W osculating-plane conditions are then three equations
    for the three coordinates of each new vertex (r+1, c), c >= 2 (paper Eq.
    1-5). So a held strip leaves no freedom in its domain of dependence
    (c >= r+1); only the end columns are free (fairness sets them). Growing
    from the held first two rows of a fair AGG web reproduces that web there
    (measured: to 0.025 L, while the end region differs by up to 0.65 L)."""
    rows = 12
    # λ_fair 1e-3 for both: the fairer web; the continuation amplifies
    # differences about 1.25x per row, more so with less fairness
    fair, _ = DS.run({"kind": "AGG", "strip": ref("AGG.obj"), "cols": 36, "lambda-fair": 1e-3,
                      "diagonal": "mirrored", "rows": rows, "approximate": "curve"})
    A = fair.P
    held, rep = DS.run({"kind": "AGG", "strip": A[:2].copy(), "rows": rows, "lambda-fair": 1e-3})
    assert rep["approximate"] == "strip"
    B = held.P
    assert B.shape == A.shape
    L = W.reference_length(A[0])
    for X in (A, B):
        ev = EN.evaluate(X, "AGG")
        assert ev.E_c <= 1e-5 and ev.E_fair_per_vertex <= 1e-4
    dist = np.linalg.norm(B - A, axis=2) / L
    r, c = np.meshgrid(np.arange(rows), np.arange(36), indexing="ij")
    assert dist[:2].max() < 0.01  # the strip is held
    assert dist[c >= r + 1].max() < 0.05


@pytest.mark.parametrize("approximate", [
    pytest.param(None, marks=pytest.mark.xfail(strict=True, reason=(
        "AGG grown from the paper's strip AGG.obj held (the --strip default, λ_appro 1, "
        "linear) is the strip's exact continuation (test above), whose row spacing grows "
        "1.25-1.3x per row (U edges 0.64 -> 3.73 L at column 18 by row 8; curve5's strip at "
        "71 columns grows alike per arc length: geometry, not discretization): E_fair/|V| "
        "1.2e-3, bbd 3.2 at 10 rows; asked for 42 rows it crosses itself at 22 and keeps "
        "18, bbd 27.9. Growth rule, sweeps, iterations, LM and offset propagation give the "
        "same web (0.003 L). Only moving V_1 helps, which λ_appro 1 forbids; approximating "
        "V_0 only passes at 10 rows (2.2e-5, bbd 2.03) and reaches 42 rows, but with bbd "
        "11.1 and E_fair/|V| 7.0e-4 (2026-12-13)"))),
    "curve",
])
def test_agg_from_the_papers_strip(approximate):
    """Issue 2: growth is stable 'from curve5 and from the paper's strips,
    with no blow-up in size'. AGG.obj is in the mirrored orientation."""
    P, _ = objio.read_web_obj(ref("AGG.obj"), cols=36)
    d = {"kind": "AGG", "strip": ref("AGG.obj"), "cols": 36, "diagonal": "mirrored", "rows": 10}
    if approximate:
        d["approximate"] = approximate
    s, rep = DS.run(d)
    assert s.P.shape == (10, 36, 3) and np.isfinite(s.P).all()
    np.testing.assert_allclose(s.P[0], P[0, ::-1], atol=0.05 * W.reference_length(P[0]))
    ev = EN.evaluate(s.P, "AGG")
    assert ev.E_c <= 1e-5
    assert ev.bbd <= 1.5 * W.bbd(P)
    assert ev.E_fair_per_vertex <= 1e-4


def test_design_takes_a_web_in_the_mirrored_orientation():
    """A 3+ row web in the mirrored orientation is detected and converted
    (diagonal auto) and reported as such."""
    P, _ = objio.read_web_obj(ref("AAG.obj"), cols=36)
    Q = W.mirror(P[:6])
    s, rep = DS.run({"kind": "AAG", "web": Q, "rows": 6, "iterations": 2})
    assert rep["diagonal"] == "mirrored"
    assert EN.evaluate(s.P, "AAG", "auto").diagonal == "main"
    np.testing.assert_allclose(s.P[0], P[0], atol=0.05 * W.reference_length(P[0]))


def test_report_gives_the_weights_of_the_last_polish_round():
    """The polish lowers λ_appro (x 0.1 per round, 3 rounds at most) when the
    user did not set it; ``final_weights`` says what the last round used,
    ``weights`` what the design started with. A given λ_appro stays."""
    from tests import analytic as an

    P = an.cylinder_ggg(8, 9, h=0.1)
    P = P + np.random.default_rng(3).normal(scale=1e-3, size=P.shape)
    _, rep = DS.run({"kind": "GGG", "web": P, "rows": 8, "tolerance": 0, "iterations": 2})
    assert rep["weights"]["lambda_appro"] == 1.0
    assert rep["final_weights"]["lambda_appro"] == pytest.approx(1e-3, rel=1e-12, abs=0)
    assert rep["final_weights"]["lambda_fair"] == 1e-4
    _, rep = DS.run({"kind": "GGG", "web": P, "rows": 8, "tolerance": 0, "iterations": 2,
                     "lambda-appro": 0.5})
    assert rep["final_weights"]["lambda_appro"] == 0.5


def test_report_checks_name_flipped_quads():
    """The report's ``checks`` lists the web's flipped quads and crossing
    pairs, boundary included (a fold along a guided column keeps E_c small),
    and the log warns; a clean web has empty lists and no warning."""
    from solver import meshcheck as MC
    from tests import analytic

    P = analytic.cylinder_ggg(6, 8, h=0.1, radius=1.0)
    logs = []
    _, rep = DS.run({"kind": "GGG", "web": P, "rows": 6, "iterations": 0}, log=logs.append)
    assert rep["checks"] == {"flipped_faces": [], "self_intersections": []}
    assert not [l for l in logs if l.startswith("warning")]
    Q = P.copy()
    # push a corner vertex through its quad: quad 0 flips
    Q[0, 0] = Q[1, 1] + 0.5 * (Q[1, 1] - Q[0, 0])
    assert MC.flipped_faces(Q).size
    logs = []
    _, rep = DS.run({"kind": "GGG", "web": Q, "rows": 6, "iterations": 0}, log=logs.append)
    assert rep["checks"] == MC.check_web(Q)
    assert 0 in rep["checks"]["flipped_faces"]
    warn = [l for l in logs if l.startswith("warning")]
    assert len(warn) == 1 and f"{len(rep['checks']['flipped_faces'])} flipped quads" in warn[0]


@pytest.mark.parametrize("scale", [1e-40, 1e40])
def test_design_at_extreme_scales(scale):
    """Inside the computable range (solver.curves.MAX_COORD), even 1e+-40
    scales give the unit-sized design."""
    t = np.linspace(0, 1, 16)
    C = np.stack([t, 0.3 * np.sin(3 * t), 0.2 * t ** 2], axis=1)
    sa, ra = DS.run({"kind": "GGG", "curve": C, "rows": 5})
    sb, rb = DS.run({"kind": "GGG", "curve": scale * C, "rows": 5})
    assert rb["rows"] == ra["rows"] == 5
    assert rb["E_c"] == pytest.approx(ra["E_c"], rel=1e-3, abs=1e-14)
    np.testing.assert_allclose(sb.P / scale, sa.P, atol=1e-6 * W.bbd(sa.P))
    with pytest.raises(InputError, match="rescale"):
        DS.run({"kind": "GGG", "curve": 1e60 * C, "rows": 5})
    with pytest.raises(InputError, match="the web has coordinates up to"):
        DS.run({"kind": "GGG", "strip": 1e60 * sa.P[:2], "rows": 5})


def test_align_guide_places_and_turns_the_guide_rigidly():
    """--guide-angle/--guide-rotation (reference-spec §4): the guide is moved
    to the nearer end of V_0, its first edge turned to cos θ N + sin θ t (N the
    principal normal for AGG, t the inward tangent), then rotated about that
    edge; a rigid motion, so edge lengths and turning angles are kept."""
    from solver import guide as GD
    C = curve5()
    G = objio.read_curve_obj(ref("guideCurve.obj")) + [0.3, -0.2, 0.1]  # off V_0
    for angle, rotation in ((70.0, 0.0), (-30.0, 45.0), (0.0, 180.0)):
        A = GD.align_guide(G, C, "AGG", angle, rotation)
        np.testing.assert_allclose(A[0], C[0], atol=1e-12)
        t = (C[1] - C[0]) / np.linalg.norm(C[1] - C[0])
        b = np.cross(C[0] - C[1], C[2] - C[1])
        b /= np.linalg.norm(b)
        N = np.cross(b, t)
        e = (A[1] - A[0]) / np.linalg.norm(A[1] - A[0])
        th = np.radians(angle)
        np.testing.assert_allclose(e, np.cos(th) * N + np.sin(th) * t, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(np.diff(A, axis=0), axis=1),
                                   np.linalg.norm(np.diff(G, axis=0), axis=1), rtol=1e-12)
        # pairwise distances of all points: rigid
        D = lambda X: np.linalg.norm(X[:, None] - X[None], axis=2)  # noqa: E731
        np.testing.assert_allclose(D(A), D(G), atol=1e-12)
    # the rotation turns the rest of the guide about the first edge
    A0, A1 = GD.align_guide(G, C, "AGG", 70.0, 0.0), GD.align_guide(G, C, "AGG", 70.0, 90.0)
    np.testing.assert_allclose(A1[:2], A0[:2], atol=1e-12)
    assert np.linalg.norm(A1[2:] - A0[2:], axis=1).max() > 0.1 * W.reference_length(C)
    # right-handed about the first edge's direction a: +90° takes v to a x v + (a . v) a
    a = (A0[1] - A0[0]) / np.linalg.norm(A0[1] - A0[0])
    v = A0 - A0[0]
    np.testing.assert_allclose(A1 - A1[0], np.cross(a, v) + np.outer(v @ a, a), atol=1e-12)


def test_strip_input_takes_the_guide_alignment():
    """--guide-angle/--guide-rotation align the guide to a strip's V_0 too
    (they were honoured for curve input only, while the message for a guide
    off V_0's ends offered them). AGG.obj's V_0 lies 1.4e-3 from curve5's, so
    guideCurve.obj as placed is refused and aligned it is taken."""
    d = {"kind": "AGG", "strip": ref("AGG.obj"), "cols": 36, "diagonal": "mirrored",
         "guide": ref("guideCurve.obj"), "rows": 2, "iterations": 0}
    with pytest.raises(InputError, match="guide-angle"):
        DS.build_session(DS.normalize(d))
    s, _ = DS.build_session(DS.normalize(dict(d, **{"guide-angle": 70.0})))
    G = s.guide.points
    np.testing.assert_allclose(G[0], s.P[0, s.guide.column], atol=1e-12)
    raw = objio.read_curve_obj(ref("guideCurve.obj"))
    np.testing.assert_allclose(np.linalg.norm(np.diff(G, axis=0), axis=1),
                               np.linalg.norm(np.diff(raw, axis=0), axis=1), rtol=1e-12)


# --------------------------------------------------------------------------- design file types

C5 = "curve5.obj"  # only normalized, never read

WRONG_TYPES = [
    ({"curve": ["x"]}, "curve", "file path"),
    ({"guide": ["x"]}, "guide", "file path"),
    ({"curve": None, "web": 5}, "web", "file path"),
    ({"curve": None, "web": [1, 2, 3]}, "web", "file path"),
    ({"curve": None, "strip": {"a": 1}}, "strip", "file path"),
    ({"out": 3}, "out", "file path"),
    ({"report": 5}, "report", "file path"),
    ({"iterations": None}, "iterations", "null"),
    ({"tolerance": None}, "tolerance", "null"),
    ({"sweeps": None}, "sweeps", "null"),
    ({"optimize-every": None}, "optimize-every", "null"),
    ({"propagation": None}, "propagation", "null"),
    ({"flip-side": "false"}, "flip-side", "true or false"),
    ({"flip-side": 1}, "flip-side", "true or false"),
    ({"quiet": "yes"}, "quiet", "true or false"),
    ({"rows": 4.7}, "rows", "whole number"),
    ({"cols": 4.5}, "cols", "whole number"),
    ({"rows": True}, "rows", "whole number"),
    ({"lambda-fair": True}, "lambda-fair", "number"),
    ({"lambda-fair": [1e-4]}, "lambda-fair", "number"),
    ({"kind": 7}, "kind", "one of"),
    ({"optimize-every": 0}, "optimize-every", "at least 1"),
]


@pytest.mark.parametrize("change,key,expected", WRONG_TYPES)
def test_normalize_names_the_key_and_type_of_a_wrong_value(change, key, expected):
    """Wrong JSON types in a design file were tracebacks ("web": 5), or taken
    silently ("flip-side": "false" flipped the side, "rows": 4.7 became 4)."""
    d = {"kind": "GGG", "curve": C5, "rows": 5, **change}
    d = {k: v for k, v in d.items() if not (k == "curve" and v is None)}
    with pytest.raises(InputError) as ei:
        DS.normalize(d)
    msg = str(ei.value)
    assert "\n" not in msg and msg.startswith(key) and expected in msg, msg
    if expected != "at least 1":
        with pytest.raises(InputError):
            DS.check_types(change)  # what Blender's Load Design can call on the file alone


def test_normalize_accepts_integral_floats_and_json_booleans():
    d = DS.normalize({"kind": "GGG", "curve": C5, "rows": 4.0, "cols": 36.0, "flip-side": False,
                      "quiet": True, "lambda-guide": None, "tolerance": 0})
    assert d["rows"] == 4 and isinstance(d["rows"], int) and d["cols"] == 36
    assert d["flip-side"] is False and d["quiet"] is True and d["tolerance"] == 0.0
    # Python callers may give point lists as well as arrays
    d = DS.normalize({"kind": "GGG", "curve": curve5().tolist(), "rows": 4})
    assert isinstance(d["curve"], np.ndarray) and d["curve"].shape == (36, 3)


def test_kind_comes_from_a_web_files_header(tmp_path):
    P, _ = objio.read_web_obj(ref("AAG.obj"), cols=36)
    f = tmp_path / "aag.obj"
    objio.write_web_obj(f, P[:4], "AAG")
    assert DS.normalize({"web": str(f), "rows": 4})["kind"] == "AAG"
    assert DS.normalize({"strip": str(f), "rows": 4})["kind"] == "AAG"
    with pytest.raises(InputError, match="holds an AAG web .*kind GGG"):  # a mismatch is an error
        DS.run({"kind": "GGG", "web": str(f), "rows": 4, "iterations": 0})
    g = tmp_path / "plain.obj"
    g.write_text("".join("v %r %r %r\n" % tuple(p) for p in P[:4].reshape(-1, 3).tolist()))
    with pytest.raises(InputError, match="no web kind"):
        DS.normalize({"web": str(g), "rows": 4, "cols": 36})
    with pytest.raises(InputError, match="not found"):
        DS.normalize({"web": str(tmp_path / "nope.obj"), "rows": 4})


def test_ignored_options_are_named():
    base = {"kind": "AAG", "curve": C5, "rows": 5}
    assert DS.ignored_options(DS.normalize(base)) == []
    w = DS.ignored_options(DS.normalize({**base, "kind": "GGG", "guide-angle": 10, "guide-rotation": 5,
                                         "lambda-guide": 0.2, "diagonal": "mirrored", "sweeps": 3}))
    assert [l.split()[1] for l in w] == ["--guide-angle", "--guide-rotation", "--lambda-guide",
                                         "--diagonal", "--sweeps"]
    assert all(l.startswith("warning: ") and "ignored" in l for l in w)
    w = DS.ignored_options(DS.normalize({"kind": "AAG", "web": "w.obj", "rows": 5, "flip-side": True,
                                         "width-start": 0.5, "width-end": 1.0, "tilt-start": 2.0}))
    assert [l.split()[1] for l in w] == ["--flip-side", "--width-start", "--tilt-start"]
    assert all("with --web" in l for l in w)
    w = DS.ignored_options(DS.normalize({**base, "curve2": "c2.obj", "tilt-end": 3.0}))
    assert len(w) == 1 and "--tilt-end is ignored with --curve2" in w[0]
    w = DS.ignored_options(DS.normalize({**base, "propagation": "offset", "sweeps": 20}))
    assert len(w) == 1 and "--sweeps" in w[0] and "offset" in w[0]


def test_run_warns_even_without_progress_log():
    """--quiet (log=None) hid the flipped-quad warning; warnings go to warn."""
    from tests import analytic

    Q = analytic.cylinder_ggg(6, 8, h=0.1, radius=1.0)
    Q[0, 0] = Q[1, 1] + 0.5 * (Q[1, 1] - Q[0, 0])
    warns = []
    DS.run({"kind": "GGG", "web": Q, "rows": 6, "iterations": 0, "guide-angle": 3.0},
           log=None, warn=warns.append)
    assert warns[0] == "warning: --guide-angle is ignored without --guide"
    assert len(warns) == 2 and "flipped quads" in warns[1]


def test_build_session_refuses_degenerate_webs_and_strips():
    """A web with two coincident neighbours ran with every LM step rejected
    (damping 1e133) and exited 0; an all-collinear one gave E_c 1360."""
    P, _ = objio.read_web_obj(ref("GGG.obj"), cols=36)
    Q = P[:6].copy()
    Q[3, 5] = Q[3, 4]
    with pytest.raises(InputError, match=r"zero-length row edge: vertex 113 \(row 3, column 5\)"):
        DS.run({"kind": "GGG", "web": Q, "rows": 6})
    Q = P[:6].copy()
    Q[4] = Q[3]
    with pytest.raises(InputError, match=r"zero-length column edge: vertex 144 \(row 4, column 0\)"):
        DS.run({"kind": "GGG", "web": Q, "rows": 6})
    t = np.linspace(0, 1, 6 * 36).reshape(6, 36, 1)
    with pytest.raises(InputError, match="one line"):
        DS.run({"kind": "GGG", "web": t * [[[1.0, 2.0, 3.0]]], "rows": 6})
    S, _ = objio.read_web_obj(ref("AGG.obj"), cols=36)
    S = S.copy()
    S[1, 7] = S[0, 7]
    with pytest.raises(InputError, match=r"zero-length column edge: vertex 43 \(row 1, column 7\)"):
        DS.run({"kind": "AGG", "web": S, "rows": 3})


def test_strip_input_notes_the_assumed_diagonal():
    S, _ = objio.read_web_obj(ref("AGG.obj"), cols=36)
    warns = []
    _, rep = DS.run({"kind": "AGG", "strip": ref("AGG.obj"), "cols": 36, "rows": 2, "iterations": 0},
                    warn=warns.append)
    assert rep["diagonal"] == "main"
    assert len(warns) == 1 and warns[0].startswith("note: ") and "--diagonal mirrored" in warns[0]
    warns = []
    DS.run({"kind": "AGG", "strip": ref("AGG.obj"), "cols": 36, "rows": 2, "iterations": 0,
            "diagonal": "main"}, warn=warns.append)
    assert warns == []


def test_single_precision_far_from_the_origin_costs_angle_accuracy():
    """The README's figures for Blender's float32 mesh: a web of 0.28 edges
    (the Blender tests' arc, 14 columns) rounded to float32 at an offset of
    0, 100 and 1000 measures 0.04, 0.6 and 14 degrees of largest angle error
    (0.02 unrounded)."""
    t = np.linspace(0.0, 1.2, 13)
    arc = np.stack([np.round(3 * np.sin(t), 4), np.round(3 * (1 - np.cos(t)), 4),
                    np.round(0.4 * t, 4)], axis=1)
    s, _ = DS.run({"kind": "GGG", "curve": arc, "cols": 14, "rows": 6})
    assert 0.25 < np.linalg.norm(np.diff(s.P[0], axis=0), axis=1).mean() < 0.3
    worst = {}
    for off in (0.0, 100.0, 1000.0):
        Q = (s.P + [off, 0.0, 0.0]).astype(np.float32).astype(np.float64)
        ev = EN.evaluate(Q, "GGG")
        worst[off] = max(ev.angle_deg[f]["max"] for f in "VUW")
    assert worst[0.0] < 0.06 and 0.4 < worst[100.0] < 0.9 and 9 < worst[1000.0] < 20, worst


def test_growth_stopped_message_fits_the_design():
    """With a guide the stop message used to advise 'steer with a guide
    curve'; it now says to adjust the guide given (the AGG strip held as
    built folds within 6 rows: a quick stop)."""
    d = {"kind": "AGG", "curve": ref("curve5.obj"), "guide": ref("guideCurve.obj"),
         "rows": 12, "approximate": "strip"}
    s, rep = DS.run(d)
    assert rep["stopped"] and rep["rows"] < 12
    assert "adjust the guide curve" in rep["stopped"]
    assert "steer with a guide curve" not in rep["stopped"]


def test_a_wrong_shaped_array_input_names_the_shape_it_needs():
    with pytest.raises(InputError, match=r"curve must be a file path \(a string\) or an array of "
                                         r"shape \(points, 3\), not an array of shape \(36, 2\)"):
        DS.run({"kind": "GGG", "curve": np.zeros((36, 2)), "rows": 4})
    with pytest.raises(InputError, match=r"shape \(rows, cols, 3\)"):
        DS.run({"kind": "GGG", "web": np.zeros((5, 6, 2)), "rows": 5})


def test_a_two_row_design_does_not_pretend_to_polish():
    """It logged 'polish: lowered λ_appro …' three times and reported lowered
    final weights for a strip, which has nothing to optimize."""
    lines = []
    s, rep = DS.run({"kind": "GGG", "curve": ref("curve5.obj"), "rows": 2}, log=lines.append)
    assert not [l for l in lines if l.startswith("polish:")]
    assert rep["final_weights"] == rep["weights"]


def test_a_dense_guide_is_its_shape_not_its_sampling():
    """guideCurve.obj sampled at 10 000 single-precision points (a NURBS at
    resolution 64 in Blender gives thousands) was refused: 'the guide curve
    has an inflection near vertex 1005 (and 496 more)', float32 noise on
    tiny edges. It is resampled, and steers as the original does."""
    G = objio.read_curve_obj(ref("guideCurve.obj"))
    # the guide's quadratic fit: a smooth plane curve of one bending sense
    t0 = np.linspace(0.0, 1.0, len(G))
    coef = [np.polyfit(t0, G[:, k], 2) for k in range(3)]

    def fit(n):
        t = np.linspace(0.0, 1.0, n)
        g = np.stack([np.polyval(c, t) for c in coef], axis=1)
        return g - g[0] + G[0]

    dense = fit(10000).astype(np.float32).astype(np.float64)
    with pytest.raises(InputError, match="inflection"):
        CV.check_no_inflection(dense, name="guide curve")  # what the old check saw
    d = {"kind": "AGG", "curve": ref("curve5.obj"), "rows": 6}
    s1, _ = DS.run(dict(d, guide=dense))
    s0, _ = DS.run(dict(d, guide=fit(50)))
    L = W.reference_length(s0.P[0])
    assert np.abs(s1.P - s0.P).max() < 0.02 * L
    assert len(s1.guide.points) == DS.GUIDE_MAX_POINTS


def test_a_flat_web_is_said_to_be_flat():
    """AGG on a planar first curve gives the plane itself, reported as
    converged with nothing said."""
    t = np.linspace(0.0, 1.0, 9)
    planar = np.stack([4 * t, np.sin(np.pi * t), 0 * t], axis=1)
    notes = []
    s, _ = DS.run({"kind": "AGG", "curve": planar, "cols": 14, "rows": 4}, warn=notes.append)
    assert np.ptp(s.P[..., 2]) < 1e-9  # the plane
    assert any("AGG web is flat" in n and "bend V_0" in n for n in notes), notes
    notes.clear()
    DS.run({"kind": "AGG", "curve": curve5(), "rows": 4}, warn=notes.append)
    assert not any("flat" in n for n in notes), notes


def test_design_messages_name_the_flags():
    """Messages said 'cols must be at least 4', 'width_start=0.0' and
    '2 points: give at least 4 (or have it resampled: --cols N)' even with
    --cols given; and '1 points'."""
    arc = np.stack([np.cos(np.linspace(0, 1.5, 3)), np.sin(np.linspace(0, 1.5, 3)), np.zeros(3)], axis=1)
    cases = [({"curve": arc[:2]}, "V_0 has only 2 points: give at least 4 (or have it resampled: --cols N)"),
             ({"curve": arc[:2], "cols": 12}, "V_0 has only 2 points: give at least 3"),
             ({"curve": arc[:1]}, "V_0 has only 1 point: give at least 4 (or"),
             ({"curve": arc, "cols": 3}, "--cols must be at least 4, not 3"),
             ({"curve": arc, "cols": 8, "rows": 1}, "--rows must be at least 2 (the first strip, V_0 and V_1), not 1"),
             ({"curve": arc, "cols": 8, "lambda-fair": -0.5}, "--lambda-fair must not be negative, not -0.5"),
             ({"curve": arc, "cols": 8, "width-start": 0}, "--width-start must be positive"),
             ({"curve": arc, "cols": 8, "tilt-end": 95}, "--tilt-end must lie strictly between -90 and 90 "
                                                          "degrees, not 95")]
    for design, words in cases:
        with pytest.raises(InputError) as e:
            DS.run({"kind": "GGG", "rows": 3, "iterations": 0, **design})
        assert words in str(e.value), (design, str(e.value))
        if "cols" in design:
            assert "resampled" not in str(e.value)  # --cols is given already


def test_api_misuse_gets_input_errors():
    """A calling program's wrong values got TypeError/AttributeError from deep
    inside (np.isfinite('abc'), [].items()); now one-line InputErrors."""
    from solver import fabricate as F
    from solver import web
    from tests import analytic as an
    with pytest.raises(InputError, match="a design is a dict of option names and values, not list"):
        DS.normalize([("kind", "GGG")])
    with pytest.raises(InputError, match="unknown web kind 'xyz': use one of GGG, AGG, AAG"):
        web.check_kind("xyz")
    P = an.cylinder_ggg(12, 14)
    for kw, words in ((dict(width="abc"), "slat width must be a positive number, not 'abc'"),
                      (dict(unit_scale=None), "unit scale must be a positive number of metres"),
                      (dict(thickness=-1), "slat thickness must be a positive number, not -1"),
                      (dict(width="0.002"), "slat width must be a positive number, not '0.002'"),
                      (dict(thickness=True), "slat thickness must be a positive number, not True"),
                      (dict(width=10 ** 400), "slat width must be a positive number, not 1000")):
        with pytest.raises(InputError, match=words):
            F.fabricate(P, "GGG", check=False, **kw)
    assert F.fabricate(P, "GGG", check=False, width=np.array(0.01)).width == 0.01  # a 0-d array is a number


def test_clearly_mirrored_needs_the_margin_and_the_floor():
    """design.clearly_mirrored, the one rule design, evaluate and fabricate
    use: mirrored only when its E_c is below half the main one's and the main
    one's is above MIRROR_FLOOR (the test through a plane depended on
    rounding luck to tell a changed margin or floor)."""
    from types import SimpleNamespace as NS

    def ev(mirrored, main):
        return NS(diagonal="mirrored", E_c=mirrored, E_c_other_diagonal=main)
    assert DS.clearly_mirrored(ev(0.4, 1.0))
    assert not DS.clearly_mirrored(ev(0.6, 1.0))  # lower, but not by the margin
    assert not DS.clearly_mirrored(ev(1e-14, 5e-13))  # both hold: rounding, not a diagonal
    assert DS.clearly_mirrored(ev(1e-14, 5e-12))
    assert not DS.clearly_mirrored(NS(diagonal="main", E_c=0.1, E_c_other_diagonal=1.0))
    assert not DS.clearly_mirrored(NS(diagonal="mirrored", E_c=0.1, E_c_other_diagonal=None))
