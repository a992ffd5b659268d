"""solver.curves: resampling, frames, curve checks, inflection detection."""
from pathlib import Path

import numpy as np
import pytest

from solver import curves, objio
from solver.errors import InputError

ROOT = Path(__file__).resolve().parents[2]
from tests.refdata import ref  # noqa: E402


def ref_curve(name):
    return objio.read_curve_obj(ref(name))


def rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q


def helix(k=60, turns=1.5, R=1.0, pitch=0.4):
    t = np.linspace(0, 2 * np.pi * turns, k)
    return np.stack([R * np.cos(t), R * np.sin(t), pitch * t], axis=1)


def s_curve(k=41, z=None):
    t = np.linspace(-2, 2, k)
    return np.stack([t, np.sin(t), np.zeros_like(t) if z is None else z(t)], axis=1)


# --------------------------------------------------------------------------- lengths, resampling

def on_polyline(X, Y):
    """Arc lengths of X's vertices and of Y's points measured along X; asserts
    that every point of Y lies on an edge of X."""
    A, d = X[:-1], np.diff(X, axis=0)
    tt = np.clip(np.einsum("ijk,jk->ij", Y[:, None] - A[None], d) / np.sum(d * d, 1), 0, 1)
    dist = np.linalg.norm(Y[:, None] - (A[None] + tt[..., None] * d[None]), axis=2)
    j = dist.argmin(axis=1)
    assert dist.min(axis=1).max() < 1e-14
    sX = curves.arc_length(X)
    return sX, sX[j] + tt[np.arange(len(Y)), j] * np.linalg.norm(d[j], axis=1)


def test_arc_length_and_length():
    X = np.array([[0, 0, 0], [3, 4, 0], [3, 4, 2.0]])
    np.testing.assert_array_equal(curves.arc_length(X), [0, 5, 7])
    assert curves.length(X) == 7.0


def test_resample_polyline_exact():
    X = np.array([[0, 0, 0], [1, 0, 0], [1, 3, 0.0]])  # length 4
    Y = curves.resample(X, 5)
    np.testing.assert_allclose(Y, [[0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 2, 0], [1, 3, 0]], atol=1e-15)
    e = np.linalg.norm(np.diff(curves.resample(X, 9), axis=0), axis=1)
    np.testing.assert_allclose(e, 0.5, atol=1e-15)


def test_resample_keeps_endpoints_and_is_on_curve():
    X = helix(23)
    Y = curves.resample(X, 57)
    assert Y.shape == (57, 3)
    np.testing.assert_array_equal(Y[0], X[0])
    np.testing.assert_array_equal(Y[-1], X[-1])
    # Linear interpolation: every point lies on an edge of X, at arc lengths
    # (measured along X) that are equally spaced.
    sX, sY = on_polyline(X, Y)
    np.testing.assert_allclose(np.diff(sY), sX[-1] / 56, rtol=1e-12)
    # Resampling an already equally spaced polyline (a circle arc) is the identity.
    a = np.linspace(0, 2, 17)
    C = np.stack([np.cos(a), np.sin(a), 0 * a], 1)
    np.testing.assert_allclose(curves.resample(C, 17), C, atol=1e-14)


def test_resample_zero_length_edges_and_errors():
    X = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 0], [2, 0, 0], [2, 0, 0.0]])
    Y = curves.resample(X, 3)
    np.testing.assert_allclose(Y, [[0, 0, 0], [1, 0, 0], [2, 0, 0]], atol=1e-15)
    assert np.isfinite(Y).all()
    with pytest.raises(InputError, match="zero length"):
        curves.resample(np.zeros((4, 3)), 5)
    with pytest.raises(InputError, match="at least 2"):
        curves.resample(X, 1)
    with pytest.raises(InputError, match="at least 2"):
        curves.resample(X, 3.5)


def test_resample_reference_curve5():
    X = ref_curve("curve5.obj")
    assert abs(curves.length(X) - 2.058452) < 1e-6  # reference-spec §6
    Y = curves.resample(X, 36)
    e = np.linalg.norm(np.diff(Y, axis=0), axis=1)
    assert e.max() / e.min() < 1.001  # equal chords (the curve is fine enough)
    sX, sY = on_polyline(X, Y)
    np.testing.assert_allclose(np.diff(sY), sX[-1] / 35, rtol=1e-12)
    # curve5's own edges are not equal (0.045 .. 0.102), so resampling moves points.
    e0 = np.linalg.norm(np.diff(X, axis=0), axis=1)
    assert e0.max() / e0.min() > 2


# --------------------------------------------------------------------------- frames

def test_frames_circle_exact():
    # Circle of radius 2 in the plane z = 1, counter-clockwise, equal edges.
    a = np.linspace(0, 2, 9)
    X = np.stack([2 * np.cos(a), 2 * np.sin(a), np.ones_like(a)], axis=1)
    T, N, B = curves.frames(X)
    radial = -X.copy()
    radial[:, 2] = 0
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    # Equal edges: N is the inner bisector = towards the centre, T the tangent.
    np.testing.assert_allclose(N[1:-1], radial[1:-1], atol=1e-14)
    tang = np.stack([-np.sin(a), np.cos(a), 0 * a], axis=1)
    np.testing.assert_allclose(T[1:-1], tang[1:-1], atol=1e-14)
    # Paper sign: b = (p_{i+1}-p_i) x (p_i-p_{i-1}) is -z for a counter-clockwise circle.
    np.testing.assert_allclose(B, np.tile([0, 0, -1.0], (9, 1)), atol=1e-14)
    np.testing.assert_allclose(curves.binormals(X), B, atol=1e-14)


def test_frames_orthonormal_and_match_paper_definitions():
    X = helix(40) @ rotation(1).T
    T, N, B = curves.frames(X)
    for F in (T, N, B):
        np.testing.assert_allclose(np.linalg.norm(F, axis=1), 1, atol=1e-14)
    assert np.abs(np.sum(T * N, 1)).max() < 1e-14
    assert np.abs(np.sum(T * B, 1)).max() < 1e-14
    assert np.abs(np.sum(N * B, 1)).max() < 1e-14
    np.testing.assert_allclose(np.cross(T, N), -B, atol=1e-14)  # left-handed (paper sign)
    e = np.diff(X, axis=0)
    u = e / np.linalg.norm(e, axis=1, keepdims=True)
    bis = u[1:] - u[:-1]
    np.testing.assert_allclose(N[1:-1], bis / np.linalg.norm(bis, axis=1, keepdims=True), atol=1e-13)
    b = np.cross(e[1:], e[:-1])
    np.testing.assert_allclose(B[1:-1], b / np.linalg.norm(b, axis=1, keepdims=True), atol=1e-13)
    # Ends copy their neighbours (frames re-orthogonalize against T: rounding only).
    Bn = curves.binormals(X)
    np.testing.assert_array_equal(Bn[0], Bn[1])
    np.testing.assert_array_equal(Bn[-1], Bn[-2])
    np.testing.assert_allclose(B[[0, -1]], B[[1, -2]], atol=1e-15)
    np.testing.assert_allclose(T[0], u[0], atol=1e-15)


def test_binormals_fill_straight_stretch():
    # Arc, straight stretch (collinear vertices 3..5), arc: straight vertices copy a neighbour.
    X = np.array([[0, 1, 0], [0.5, 0.3, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0], [4, 0, 0],
                  [4.5, 0.3, 0], [5, 1, 0.0]])
    B = curves.binormals(X)
    assert np.isfinite(B).all()
    np.testing.assert_allclose(np.linalg.norm(B, axis=1), 1, atol=1e-15)
    assert np.abs(B[:, :2]).max() < 1e-15  # all along +-z
    T, N, B2 = curves.frames(X)
    assert np.isfinite(N).all() and np.isfinite(T).all()
    # A straight line everywhere gets a fixed perpendicular unit vector.
    L = np.outer(np.arange(5.0), [1, 2, 3])
    BL = curves.binormals(L)
    assert np.abs(BL @ np.array([1, 2, 3])).max() < 1e-14
    np.testing.assert_allclose(np.linalg.norm(BL, axis=1), 1)


# --------------------------------------------------------------------------- check_curve

def test_check_curve_accepts_reference_and_good_curves():
    X = curves.check_curve(ref_curve("curve5.obj"), "V_0")
    assert X.dtype == np.float64
    curves.check_curve(ref_curve("guideCurve.obj"), "guide")
    curves.check_curve(helix(4), "V_0")
    curves.check_curve(s_curve())


@pytest.mark.parametrize("X,pattern", [
    (helix(3), r"V_0 has only 3 points: give at least 4"),
    (np.insert(helix(10), 6, helix(10)[5], axis=0), r"points 5 and 6 coincide"),
    (np.outer(np.linspace(0, 1, 7), [1, 2, 3]) + 5, r"V_0 is straight"),
    (np.vstack([helix(10, turns=0.9), helix(10, turns=0.9)[:1]]), r"V_0 is closed"),
    (np.where(np.arange(30)[:, None] == 12, np.nan, helix(10 * 3)), r"NaN or infinite coordinate at point 12"),
    (np.zeros((5, 2)), r"shape"),
])
def test_check_curve_rejects(X, pattern):
    with pytest.raises(InputError, match=pattern) as e:
        curves.check_curve(X, "V_0")
    assert "\n" not in str(e.value)


def test_check_curve_tolerances():
    # Nearly straight but clearly bent (sagitta 1e-3 of the length) is fine;
    # a sagitta of 1e-9 is straight.
    t = np.linspace(-1, 1, 11)
    for sag, bad in [(1e-3, False), (1e-9, True)]:
        X = np.stack([t, sag * (1 - t * t), 0 * t], axis=1)
        if bad:
            with pytest.raises(InputError, match="straight"):
                curves.check_curve(X)
        else:
            curves.check_curve(X)
    with pytest.raises(InputError, match="cyclic"):
        curves.check_curve(helix(10), cyclic=True)
    # Closed within 1e-9 of the size still counts as closed; 1e-6 apart does not.
    C = helix(12, turns=0.95)
    C[-1] = C[0] + 1e-11
    with pytest.raises(InputError, match="closed"):
        curves.check_curve(C)
    C[-1] = C[0] + 1e-6
    curves.check_curve(C)
    assert curves.check_curve(helix(6), min_points=6).shape == (6, 3)
    with pytest.raises(InputError, match="at least 7"):
        curves.check_curve(helix(6), min_points=7)


# --------------------------------------------------------------------------- inflections

def test_curve5_has_no_inflection():
    X = ref_curve("curve5.obj")
    assert curves.inflections(X).size == 0
    curves.check_no_inflection(X, "V_0")
    assert curves.inflections(curves.resample(X, 100)).size == 0
    assert curves.inflections(ref_curve("guideCurve.obj")).size == 0


@pytest.mark.parametrize("k", [40, 41, 200])
def test_planar_s_curve_flagged_at_middle(k):
    X = s_curve(k) @ rotation(k).T
    idx = curves.inflections(X)
    assert idx.size == 1
    assert abs(idx[0] - (k - 1) / 2) <= 1  # inflection at t = 0


def test_3d_s_curves_flagged():
    # (t, sin t, 0.3 t^3): the curvature vector vanishes at t = 0 (x'' = (0, -sin t, 1.8 t)).
    X = s_curve(41, z=lambda t: 0.3 * t ** 3) @ rotation(5).T
    idx = curves.inflections(X)
    assert idx.size == 1 and abs(idx[0] - 20) <= 1
    # Twisted: x = (t, t + t^3/2, t^4 + t^5/2) has x''(0) = 0 while its osculating
    # plane turns fast on either side (binormal ~ (12t^2, -12t^2, 3t)).
    t = np.linspace(-1, 1, 41)
    Y = np.stack([t, t + t ** 3 / 2, t ** 4 + t ** 5 / 2], axis=1) @ rotation(6).T
    idx = curves.inflections(Y)
    assert idx.size == 1 and abs(idx[0] - 20) <= 1
    with pytest.raises(InputError, match=r"^V_0 has an inflection near vertex (19|20|21): AAG webs need a "
                                         r"first curve without inflections \(paper §3.3\)"):
        curves.check_no_inflection(Y, "V_0")


def test_two_inflections_and_messages():
    t = np.linspace(0, 3 * np.pi, 90)  # sin on [0, 3pi]: inflections at pi and 2pi
    X = np.stack([t, np.sin(t), 0 * t], axis=1)
    idx = curves.inflections(X)
    assert idx.size == 2
    np.testing.assert_allclose(t[idx], [np.pi, 2 * np.pi], atol=0.05)
    with pytest.raises(InputError, match=r"guide has an inflection near vertex \d+ \(and 1 more\): guides"):
        curves.check_no_inflection(X, "guide", reason="guides must not have inflections")


def test_inflection_across_straight_stretch():
    # Arc left, straight segment, arc right: the flip happens across the straight part.
    a = np.linspace(0, 1, 8)
    left = np.stack([np.sin(a), 1 - np.cos(a), 0 * a], 1)
    end = left[-1]
    d = (left[-1] - left[-2]) / np.linalg.norm(left[-1] - left[-2])
    mid = end + np.outer(np.arange(1, 6) * 0.12, d)
    right = mid[-1] + (left[1:] * [1, -1, 1]) @ np.array([[d[0], d[1], 0], [-d[1], d[0], 0], [0, 0, 1]])
    X = np.vstack([left, mid, right])
    idx = curves.inflections(X)
    assert idx.size == 1 and 7 <= idx[0] <= 12


def test_no_false_inflections():
    for X in (helix(80), helix(15, turns=2.5), s_curve(41)[:20], curves.resample(helix(30), 300)):
        assert curves.inflections(X).size == 0, X.shape
    # Circular arc with 1e-7 noise (what 6-decimal OBJ export does) stays clean.
    a = np.linspace(0, 2, 50)
    X = np.stack([np.cos(a), np.sin(a), 0.1 * a], 1)
    X += np.random.default_rng(0).uniform(-5e-7, 5e-7, X.shape)
    assert curves.inflections(X).size == 0
    # Fewer than 4 points cannot show a flip.
    assert curves.inflections(s_curve(3)).size == 0
    # Straight: nothing defined, nothing flagged.
    assert curves.inflections(np.outer(np.arange(6.0), [1, 1, 0])).size == 0


def test_inflections_vectorized_scale():
    """No per-vertex Python loop: as many Python lines run for 200 001 points as
    for 2 001 (counted, not timed: a timed test fails on a busy machine, and
    speed figures belong in bench/)."""
    from tests.vectorized import python_lines

    def run(N):
        t = np.linspace(-2, 2, N)
        X = np.stack([t, np.sin(t), 0 * t], 1)
        out = {}
        n = python_lines(lambda: out.update(idx=curves.inflections(X), f=curves.frames(X),
                                            r=curves.resample(X, N // 4)))
        return n, out["idx"]

    n_small, _ = run(2_001)
    n_big, idx = run(200_001)
    assert n_big <= 1.1 * n_small + 10
    assert idx.size == 1 and abs(idx[0] - 100_000) <= 2


@pytest.mark.parametrize("scale,msg", [(1e60, "coordinates up to 3.77e\\+60"), (1e-60, "spans only")])
def test_coordinates_beyond_the_computable_range_are_rejected(scale, msg):
    """Far outside 1e-50 .. 1e50, squares of products of lengths overflow or
    underflow: a clear message instead of a false "points coincide"."""
    X = helix() * scale
    with pytest.raises(InputError, match=msg + ".*rescale"):
        curves.check_curve(X, name="V_0")
    curves.check_curve(helix() * 1e40)
    curves.check_curve(helix() * 1e-40)


def test_curve_that_turns_back_is_rejected_naming_the_point():
    """Point 3 equal to point 1: the polyline reverses at point 2 and the web
    grown from it folds (flipped quads reported as converged)."""
    X = helix(12)
    X[3] = X[1]
    with pytest.raises(InputError, match=r"V_0 turns back on itself at point 2 \(by 180 degrees") as e:
        curves.check_curve(X, "V_0")
    assert "\n" not in str(e.value)
    # a sharp corner of 171 degrees is refused, one of 169 accepted
    for turn, bad in ((171.0, True), (169.0, False)):
        a = np.radians(turn)  # the second edge turns by `turn` from the first
        p2 = np.array([1 + np.cos(a), np.sin(a), 0.0])
        Y = np.array([[0, 0, 0], [1, 0, 0], p2, p2 + [0.0, 1.0, 0.3]])
        if bad:
            with pytest.raises(InputError, match="turns back on itself at point 1 \\(by 171 degrees"):
                curves.check_curve(Y, "V_0")
        else:
            curves.check_curve(Y, "V_0")


@pytest.mark.parametrize("scale", [0.0, 1.0])
def test_coincident_points_are_named_as_such(scale):
    """All points equal (or an object scale of 0): not a unit problem, so no
    "rescale it"."""
    X = helix() * scale + (0.0 if scale else 2.5)
    if scale:
        X[:] = X[0]
    with pytest.raises(InputError, match=r"^all points of V_0 coincide") as e:
        curves.check_curve(X, "V_0")
    assert "rescale" not in str(e.value)
    with pytest.raises(InputError, match=r"^all points of the web coincide"):
        curves.check_web(np.zeros((3, 4, 3)))


def grid_web(m=5, n=6):
    r, c = np.meshgrid(np.arange(m, dtype=float), np.arange(n, dtype=float), indexing="ij")
    return np.stack([c, r, 0.1 * (c - 2.5) ** 2 + 0.05 * r * r], axis=2)


def test_check_web_refuses_zero_length_edges_and_lines():
    P = grid_web()
    assert curves.check_web(P).dtype == np.float64
    Q = P.copy()
    Q[2, 4] = Q[2, 3]
    with pytest.raises(InputError, match=r"zero-length row edge: vertex 16 \(row 2, column 4\) coincides "
                                         r"with vertex 15 \(row 2, column 3\)"):
        curves.check_web(Q)
    Q = P.copy()
    Q[3, 0] = Q[2, 0]
    with pytest.raises(InputError, match=r"zero-length column edge: vertex 18 \(row 3, column 0\) coincides "
                                         r"with vertex 12 \(row 2, column 0\)"):
        curves.check_web(Q)
    t = np.linspace(0, 1, 30).reshape(5, 6)
    with pytest.raises(InputError, match="lie on one line"):
        curves.check_web(np.stack([t, 2 * t, -t + 1], axis=2))
    with pytest.raises(InputError, match="NaN or infinite coordinate at vertex 7 \\(row 1, column 1\\)"):
        Q = P.copy()
        Q[1, 1, 2] = np.inf
        curves.check_web(Q)
    with pytest.raises(InputError, match="coordinates up to"):
        curves.check_web(P * 1e300)
    for name in ("GGG.obj", "AAG.obj", "AGG.obj"):
        curves.check_web(objio.read_web_obj(ref(name), cols=36)[0])


def test_a_jittered_point_of_a_dense_curve_is_no_turn_back_once_resampled():
    """The turn-back test applies to the curve the web is built on. A dense
    digitized curve with one point stepped back (noise) resamples to a clean
    curve with --cols, so it builds; used as given (no --cols) it is refused."""
    from solver import design as DS

    s = np.linspace(0, np.pi / 2, 400)
    A = np.stack([3 * np.cos(s), 3 * np.sin(s), 0.5 * s], 1)
    A[200] = A[199] - 0.1 * (A[200] - A[199])
    X = DS._read_curve(A, 36, "V_0")
    assert X.shape == (36, 3)
    curves.check_curve(X, "V_0")
    with pytest.raises(InputError, match="turns back on itself at point 199"):
        DS._read_curve(A, None, "V_0")


@pytest.mark.parametrize("corner", [((5, 11), (4, 10)), ((5, 10), (4, 11))])
def test_check_web_refuses_a_zero_length_diagonal(corner):
    """A W edge of zero length passed the row and column checks: evaluate
    printed E_c 1.15 and 89° errors, design rejected every step."""
    from solver.curves import check_web

    m, n = 10, 14
    r, c = np.meshgrid(np.arange(m), np.arange(n), indexing="ij")
    P = np.stack([c * 0.3 + 0.1 * r, r * 0.25, 0.05 * np.sin(c + r)], axis=-1).astype(float)
    check_web(P)
    (r1, c1), (r0, c0) = corner
    P[r1, c1] = P[r0, c0]
    with pytest.raises(InputError, match=rf"zero-length diagonal: vertex {r1 * n + c1} \(row {r1}, "
                                         rf"column {c1}\) coincides with vertex {r0 * n + c0}"):
        check_web(P)
