"""solver.strip: first strips from one curve (paper §3.1, §3.2) and from two curves."""
from pathlib import Path

import numpy as np
import pytest

from solver import objio
from solver import strip as ST
from solver.errors import InputError
from solver.web import mirror, reference_length
from tests import analytic as an

ROOT = Path(__file__).resolve().parents[2]
from tests.refdata import ref  # noqa: E402



def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def twisted_curve(n=20):
    """A fair curve with curvature and torsion (no inflection): a conical spiral."""
    t = np.linspace(0.0, 2.5, n)
    return np.stack([(1 + 0.3 * t) * np.cos(t), (1 + 0.3 * t) * np.sin(t), 0.4 * t + 0.1 * t ** 2], axis=1)


def raw_binormals(X):
    e = np.diff(X, axis=0)
    return unit(np.cross(e[1:], e[:-1]))  # paper sign, inner vertices 1..n-2


def parts(S):
    """Edge midpoints, unit edges, edge lengths and apex offsets of a strip (2, n, 3)."""
    X, Q = S
    mid = 0.5 * (X[1:] + X[:-1])
    e = X[1:] - X[:-1]
    L = np.linalg.norm(e, axis=1)
    return mid, e / L[:, None], L, Q[1:] - mid


CURVES = {
    "twisted": twisted_curve(),
    "cylinder-helix": an.cylinder_ggg(3, 15, 0.1)[0],
    "catenoid-meridian": an.catenoid_aag(3, 15, 0.1)[0],
}


# --------------------------------------------------------------------------- basic shape

@pytest.mark.parametrize("kind", ["GGG", "AGG", "AAG"])
@pytest.mark.parametrize("name", sorted(CURVES))
def test_equilateral_for_width_one_tilt_zero(kind, name):
    X = CURVES[name]
    S = ST.first_strip(X, kind)
    assert S.shape == (2, len(X), 3)
    np.testing.assert_array_equal(S[0], X)
    _, _, L, _ = parts(S)
    Q = S[1]
    # triangle (p_{c-1}, p_c, q_c): both transversal edges as long as the V_0 edge
    np.testing.assert_allclose(np.linalg.norm(Q[1:] - X[1:], axis=1), L, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(Q[1:] - X[:-1], axis=1), L, rtol=1e-12)


@pytest.mark.parametrize("kind", ["GGG", "AAG"])
@pytest.mark.parametrize("name", sorted(CURVES))
def test_ggg_aag_apex_along_average_binormal(kind, name):
    """Rectifying plane: the apex offset is parallel to b_{c-1} + b_c (sign-consistent)."""
    X = CURVES[name]
    mid, T, L, off = parts(ST.first_strip(X, kind))
    B = ST.consistent_binormals(X)
    b = unit(B[:-1] + B[1:])
    d = off / np.linalg.norm(off, axis=1)[:, None]
    np.testing.assert_allclose(np.linalg.norm(np.cross(d, b), axis=1), 0, atol=1e-12)
    assert np.all(np.sum(d * b, axis=1) > 0)  # default side: the paper's binormal sign
    np.testing.assert_allclose(np.sum(d * T, axis=1), 0, atol=1e-12)
    # Triangle normal is orthogonal to the binormal: the triangle contains b.
    tri_n = unit(np.cross(T, d))
    np.testing.assert_allclose(np.sum(tri_n * b, axis=1), 0, atol=1e-12)


@pytest.mark.parametrize("name", sorted(CURVES))
def test_agg_apex_in_osculating_plane(name):
    """AGG: V_0 asymptotic, so its binormal is the surface normal; the triangle
    lies in the osculating plane: the apex offset is orthogonal to b_{c-1} + b_c
    and to the edge, pointing along (p_{c-1} - p_c) × ν."""
    X = CURVES[name]
    mid, T, L, off = parts(ST.first_strip(X, "AGG"))
    B = ST.consistent_binormals(X)
    nu = unit(B[:-1] + B[1:])
    d = off / np.linalg.norm(off, axis=1)[:, None]
    np.testing.assert_allclose(np.sum(d * nu, axis=1), 0, atol=1e-12)
    np.testing.assert_allclose(np.sum(d * T, axis=1), 0, atol=1e-12)
    np.testing.assert_allclose(d, unit(np.cross(-T, nu)), atol=1e-12)
    # the osculating plane of V_0 at p_c contains the apex offset, up to the
    # averaging of two binormals: |d . b_c| is small
    assert np.abs(np.sum(d * B[1:], axis=1)).max() < 0.1


@pytest.mark.parametrize("kind", ["GGG", "AGG", "AAG"])
def test_column_zero_is_a_parallelogram(kind):
    X = twisted_curve()
    S = ST.first_strip(X, kind, width_start=0.7, width_end=1.3, tilt_start=10, tilt_end=-20)
    np.testing.assert_allclose(S[1, 0], S[1, 1] - (X[1] - X[0]), atol=1e-14)


def test_consistent_binormals_do_not_zigzag():
    """A planar S curve: the raw binormals flip at the inflection, the strip does not."""
    t = np.linspace(-2, 2.1, 25)
    X = np.stack([t, np.sin(1.5 * t), 0.0 * t], axis=1)
    raw = raw_binormals(X)
    assert (raw[:, 2] > 0).any() and (raw[:, 2] < 0).any()
    B = ST.consistent_binormals(X)
    assert np.all(np.sum(B[1:] * B[:-1], axis=1) > 0.999)
    for kind in ("GGG", "AAG", "AGG"):
        _, _, _, off = parts(ST.first_strip(X, kind))
        d = unit(off)
        assert np.all(np.sum(d[1:] * d[:-1], axis=1) > 0.9), kind


def test_consistent_binormals_keep_paper_sign_without_inflection():
    X = twisted_curve()
    np.testing.assert_allclose(ST.consistent_binormals(X)[1:-1], raw_binormals(X), atol=1e-12)


# --------------------------------------------------------------------------- options

@pytest.mark.parametrize("kind", ["GGG", "AGG", "AAG"])
def test_flip_side_mirrors_the_apex_through_the_edge(kind):
    X = twisted_curve()
    mid, _, _, off = parts(ST.first_strip(X, kind))
    mid2, _, _, off2 = parts(ST.first_strip(X, kind, flip_side=True))
    np.testing.assert_allclose(off2, -off, atol=1e-13)


@pytest.mark.parametrize("kind", ["GGG", "AGG", "AAG"])
def test_width_interpolates_linearly_in_arc_length(kind):
    X = twisted_curve(30)
    _, _, L, off0 = parts(ST.first_strip(X, kind))
    _, _, _, off = parts(ST.first_strip(X, kind, width_start=0.5, width_end=2.0))
    w = np.linalg.norm(off, axis=1) / (np.sqrt(3) / 2 * L)
    assert w[0] == pytest.approx(0.5, rel=1e-12, abs=0)
    assert w[-1] == pytest.approx(2.0, rel=1e-12, abs=0)
    s = np.concatenate([[0], np.cumsum(L)])
    m = 0.5 * (s[1:] + s[:-1])
    np.testing.assert_allclose(w, 0.5 + 1.5 * (m - m[0]) / (m[-1] - m[0]), rtol=1e-12)
    # width changes only the length of the offset, not its direction
    np.testing.assert_allclose(unit(off), unit(off0), atol=1e-12)


@pytest.mark.parametrize("kind", ["GGG", "AGG", "AAG"])
def test_tilt_rotates_about_the_edge(kind):
    X = twisted_curve(30)
    _, T, L, off0 = parts(ST.first_strip(X, kind))
    _, _, _, off = parts(ST.first_strip(X, kind, tilt_start=30.0, tilt_end=-10.0))
    # length and orthogonality to the edge kept
    np.testing.assert_allclose(np.linalg.norm(off, axis=1), np.linalg.norm(off0, axis=1), rtol=1e-12)
    np.testing.assert_allclose(np.sum(off * T, axis=1), 0, atol=1e-12)
    d0, d = unit(off0), unit(off)
    signed = np.degrees(np.arctan2(np.sum(np.cross(d0, d) * T, axis=1), np.sum(d0 * d, axis=1)))
    assert signed[0] == pytest.approx(30.0, abs=1e-9)  # right-hand rule about unit(p_c - p_{c-1})
    assert signed[-1] == pytest.approx(-10.0, abs=1e-9)
    assert np.all(np.diff(signed) < 0)  # linear in arc length, decreasing here


def test_scale_and_translation_covariance():
    X = twisted_curve()
    for kind in ("GGG", "AGG", "AAG"):
        for pl in (("binormal", "ruling") if kind != "AGG" else ("binormal",)):
            S = ST.first_strip(X, kind, placement=pl, width_start=0.8, tilt_end=15)
            S2 = ST.first_strip(3.0 * X + [1, -2, 5], kind, placement=pl, width_start=0.8, tilt_end=15)
            np.testing.assert_allclose(S2, 3.0 * S + [1, -2, 5], atol=1e-12)


# --------------------------------------------------------------------------- ruling placement

def rectifying_normals(X):
    e = unit(np.diff(X, axis=0))
    t = unit(e[:-1] + e[1:])
    return unit(np.cross(t, ST.consistent_binormals(X)[1:-1]))


@pytest.mark.parametrize("kind", ["GGG", "AAG"])
def test_ruling_apex_on_both_rectifying_planes(kind):
    """placement='ruling': q_c lies in the rectifying planes at p_{c-1} and p_c
    (inner edges, where both planes are the curve's), at the equilateral height
    along the binormal direction d (Eq. 21)."""
    X = twisted_curve(25)
    S = ST.first_strip(X, kind, placement="ruling")
    Q = S[1]
    nu = rectifying_normals(X)  # at vertices 1..n-2
    c = np.arange(2, len(X) - 1)  # edges (c-1, c) with both ends inner
    L = np.linalg.norm(X[c] - X[c - 1], axis=1)
    np.testing.assert_allclose(np.sum(nu[c - 1] * (Q[c] - X[c]), axis=1) / L, 0, atol=1e-12)
    np.testing.assert_allclose(np.sum(nu[c - 2] * (Q[c] - X[c - 1]), axis=1) / L, 0, atol=1e-12)
    mid, T, Lall, off_b = parts(ST.first_strip(X, kind))
    d = unit(off_b)
    _, _, _, off_r = parts(S)
    # up to the foot point's offset from the edge midpoint, which is O(h²)
    np.testing.assert_allclose(np.sum(off_r * d, axis=1), np.sqrt(3) / 2 * Lall, rtol=5e-3)


def test_ruling_placement_follows_the_cylinder_rulings():
    """On a helix of the cylinder (a geodesic with torsion) the rectifying
    developable is the cylinder: 'ruling' apexes go along the axis (to O(h)),
    'binormal' apexes along the helix binormal, 14° off for this helix."""
    angles = {"binormal": [], "ruling": []}
    for h in (0.1, 0.05, 0.025):
        X = an.cylinder_ggg(3, 14, h)[0]
        for pl in angles:
            _, _, _, off = parts(ST.first_strip(X, "GGG", placement=pl))
            angles[pl].append(np.degrees(np.arccos(np.abs(unit(off)[:, 2]))).max())
    np.testing.assert_allclose(angles["binormal"], np.degrees(np.arctan(0.25)), atol=0.05)
    r = np.array(angles["ruling"])
    assert r[0] < 2.0 and np.all(r[:-1] / r[1:] > 1.8)  # first order in h


def test_ruling_falls_back_on_straight_stretches():
    """Where V_0 is straight the rectifying planes coincide: binormal placement there."""
    t = np.linspace(0, 1, 12)
    X = np.stack([t, 0 * t, 0 * t], axis=1)
    X[8:, 1] = 0.3 * (t[8:] - t[7]) ** 2  # straight, then bending
    X[8:, 2] = 0.1 * (t[8:] - t[7]) ** 3
    S = ST.first_strip(X, "AAG", placement="ruling")
    Sb = ST.first_strip(X, "AAG")
    assert np.isfinite(S).all()
    np.testing.assert_allclose(S[1, 1:6], Sb[1, 1:6], atol=1e-12)


# --------------------------------------------------------------------------- reference data

def test_agg_strip_close_to_reference_strip():
    """AGG.obj is the paper code's first strip of curve5 in the mirrored
    orientation; mirrored into ours its row 0 is curve5 reversed. Ours differs
    from the code's construction only at the extrapolated column 0 and by the
    optimization that produced the file (row 0 moved by 0.0012)."""
    X = objio.read_curve_obj(ref("curve5.obj"))
    A, _ = objio.read_web_obj(ref("AGG.obj"), cols=36)
    Am = mirror(A)
    assert np.abs(Am[0] - X[::-1]).max() < 2e-3
    S = ST.first_strip(X[::-1], "AGG")
    h = reference_length(X)
    d = np.linalg.norm(S[1] - Am[1], axis=1) / h
    # measured: mean 0.031, max 0.24 (at the extrapolated column 0), 0.20 elsewhere
    assert d.mean() < 0.05
    assert d[1:].max() < 0.3
    # the other side is far off: the default side is the reference's
    S2 = ST.first_strip(X[::-1], "AGG", flip_side=True)
    assert (np.linalg.norm(S2[1] - Am[1], axis=1) / h).mean() > 1.0


def test_ggg_strip_of_curve5_is_equilateral():
    X = objio.read_curve_obj(ref("curve5.obj"))
    S = ST.first_strip(X, "GGG")
    L = np.linalg.norm(np.diff(X, axis=0), axis=1)
    np.testing.assert_allclose(np.linalg.norm(S[1, 1:] - X[1:], axis=1), L, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(S[1, 1:] - X[:-1], axis=1), L, rtol=1e-12)


# --------------------------------------------------------------------------- errors

def test_bad_input():
    X = twisted_curve()
    with pytest.raises(ValueError):
        ST.first_strip(X, "XYZ")
    with pytest.raises(InputError):
        ST.first_strip(X, "GGG", width_start=0.0)
    with pytest.raises(InputError):
        ST.first_strip(X, "GGG", width_end=-1.0)
    with pytest.raises(InputError):
        ST.first_strip(X, "GGG", tilt_start=90.0)
    with pytest.raises(InputError):
        ST.first_strip(X, "GGG", tilt_end=float("nan"))
    with pytest.raises(ValueError):
        ST.first_strip(X, "AGG", placement="ruling")
    with pytest.raises(ValueError):
        ST.first_strip(X, "AAG", placement="sideways")
    with pytest.raises(InputError):
        ST.first_strip(X[:2], "GGG")
    with pytest.raises(InputError):
        ST.first_strip(np.stack([np.linspace(0, 1, 5)] * 3, axis=1), "GGG")  # straight
    Y = X.copy()
    Y[3] = np.nan
    with pytest.raises(InputError):
        ST.first_strip(Y, "GGG")
    Y = X.copy()
    Y[4] = Y[3]
    with pytest.raises(InputError):
        ST.first_strip(Y, "GGG")  # repeated point


# --------------------------------------------------------------------------- two curves

def test_strip_from_two_curves_same_count():
    X = twisted_curve()
    Y = X + [0, 0, 0.3]
    S = ST.strip_from_two_curves(X, Y)
    assert S.shape == (2, len(X), 3)
    np.testing.assert_array_equal(S[0], X)
    np.testing.assert_array_equal(S[1], Y)
    S[0, 0] = 99.0
    assert X[0, 0] != 99.0  # copies


def test_strip_from_two_curves_resamples_v1_by_arc_length():
    X = twisted_curve(20)
    t = np.linspace(0, 1, 7) ** 2  # uneven spacing on a straight segment
    Y = np.stack([t, 0 * t + 1, 0 * t], axis=1)
    S = ST.strip_from_two_curves(X, Y)
    assert S.shape == (2, 20, 3)
    np.testing.assert_allclose(S[1, 0], Y[0])
    np.testing.assert_allclose(S[1, -1], Y[-1])
    np.testing.assert_allclose(np.diff(S[1, :, 0]), 1 / 19, atol=1e-12)


def test_strip_from_two_curves_bad_input():
    X = twisted_curve()
    with pytest.raises(InputError):
        ST.strip_from_two_curves(X, X[:, :2])
    with pytest.raises(InputError):
        ST.strip_from_two_curves(X[:1], X)
    Y = X.copy()
    Y[2, 1] = np.inf
    with pytest.raises(InputError):
        ST.strip_from_two_curves(X, Y)


def test_strip_from_two_curves_rejects_v1_on_v0():
    """A V_1 point on V_0 leaves a triangle without its U or W edge."""
    X = twisted_curve()
    with pytest.raises(InputError, match="V_1 point 0 lies on V_0 .*U edge"):
        ST.strip_from_two_curves(X, X)
    Y = X + [0, 0, 0.3]
    Y[5] = X[4]  # on the W edge's other end
    with pytest.raises(InputError, match="V_1 point 5 lies on V_0 .*W edge"):
        ST.strip_from_two_curves(X, Y)
