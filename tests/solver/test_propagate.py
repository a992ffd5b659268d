"""solver.propagate: the next row of a web (paper §3.1 GGG, §3.2 AGG, §3.3 AAG).

Exact answers on the closed-form webs of tests/analytic.py: propagating from
rows 0..k-1 must predict row k. "Interior" columns are 2..n-3 (where every
kind has its full stencil and no end extrapolation is involved).
"""
from pathlib import Path

import numpy as np
import pytest

from solver import objio
from solver import propagate as PR
from solver import strip as ST
from solver.energy import evaluate
from solver.errors import InputError
from tests import analytic as an

ROOT = Path(__file__).resolve().parents[2]
from tests.refdata import ref  # noqa: E402



def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def prediction_error(P, kind, k, cols=slice(2, -2), **kw):
    """max over ``cols`` of |predicted row k - P[k]|, from rows 0..k-1."""
    q = PR.propagate_row(P[:k], kind, **kw)
    assert q.shape == P[k].shape
    assert np.isfinite(q).all()
    return np.linalg.norm(q - P[k], axis=1)[cols].max()


def rates(errors):
    e = np.asarray(errors)
    return e[:-1] / e[1:]


# --------------------------------------------------------------------------- GGG, exact

@pytest.mark.parametrize("normal", ["chord", "principal"])
@pytest.mark.parametrize("k", [2, 3, 5])
def test_ggg_plane_exact(normal, k):
    """Straight lines in a plane: every column, ends included, to rounding."""
    P = an.plane_web(8, 12, h=0.1, shear=0.3)
    q = PR.propagate_row(P[:k], "GGG", ggg_normal=normal)
    np.testing.assert_allclose(q, P[k], atol=1e-13)


@pytest.mark.parametrize("k", [2, 3, 6])
def test_ggg_cylinder_principal_exact(k):
    """The cylinder web is exactly GGG discretely; the principal normal of a
    uniformly sampled helix is radial, so Eq. 13-15 reproduce row k to rounding
    where the stencil is complete (columns 2..n-2)."""
    P = an.cylinder_ggg(8, 12, h=0.1, radius=1.0)
    assert prediction_error(P, "GGG", k, cols=slice(2, -1), ggg_normal="principal") < 1e-13


def test_ggg_cylinder_chord_second_order():
    """The code's chord normal uses the one-sided U edge v_c - s_c, which is
    not tangent to the cylinder (it leaves the tangent plane at half the U
    turning angle): the normal is off by O(h) and the prediction by O(h²).
    Measured errors 1.22e-3, 3.06e-4, 7.66e-5, 1.91e-5 (rate 4.00)."""
    e = [prediction_error(an.cylinder_ggg(8, 12, h), "GGG", 5, cols=slice(2, -1)) for h in
         (0.1, 0.05, 0.025, 0.0125)]
    assert e[0] < 2e-3
    assert np.all(rates(e) > 3.8)


@pytest.mark.parametrize("normal,min_rate", [("chord", 3.8), ("principal", 12.0)])
def test_ggg_sphere_converges(normal, min_rate):
    """Great circles by central projection: O(h²) with the chord normal, O(h⁴)
    with the principal normal (measured rates 4.0 and 14-16)."""
    e = [prediction_error(an.sphere_ggg(8, 12, h), "GGG", 5, cols=slice(2, -1), ggg_normal=normal)
         for h in (0.05, 0.025, 0.0125)]
    assert np.all(rates(e) > min_rate)


def test_ggg_principal_falls_back_on_straight_rows():
    """Straight rows have no principal normal; the chord estimate is used and
    the plane web stays exact (also for a row with a tiny numerical wobble)."""
    P = an.plane_web(6, 10)
    P[3, 4] += 1e-12
    q = PR.propagate_row(P[:4], "GGG", ggg_normal="principal")
    np.testing.assert_allclose(q, P[4], atol=1e-9)


# --------------------------------------------------------------------------- AGG, AAG, rates

DELTAS = (0.1, 0.05, 0.025)


def test_agg_helicoid_converges():
    """Helices (asymptotic rows) on the helicoid: the prediction error of the
    interior columns falls ~4x per halving of δ (measured 1.78e-2, 4.36e-3,
    1.08e-3, 2.71e-4 for δ = 0.2 ... 0.025: rate 4.0). The paper's one-sided
    normal unit((v_c - s_c) × (v_{c-1} - v_c)) is off by O(δ), which bounds the
    accuracy at O(δ²); the Eq. 16 adjustment itself converges to rounding."""
    e = [prediction_error(an.helicoid_agg(8, 14, d), "AGG", 5) for d in DELTAS]
    assert e[0] < 1e-2
    assert np.all(rates(e) >= 3.0)


def test_aag_catenoid_converges():
    """Meridians (geodesic rows) and θ ∓ t = const (asymptotic) on the catenoid:
    measured 2.7e-3, 3.4e-4, 4.2e-5 for δ = 0.1, 0.05, 0.025 (rate 8.1, 8.0:
    third order). Without the sweeps the start height alone gives 2.9e-4,
    3.2e-5, 3.9e-6 (also third order); the sweeps spread the larger O(δ³)
    error of the end columns (boundary values of the geodesic condition)."""
    e = [prediction_error(an.catenoid_aag(8, 14, d), "AAG", 5) for d in DELTAS]
    assert e[0] < 1e-2
    assert np.all(rates(e) >= 3.0)
    e0 = [prediction_error(an.catenoid_aag(8, 14, d), "AAG", 5, sweeps=0) for d in DELTAS]
    assert np.all(rates(e0) >= 3.0)


@pytest.mark.parametrize("kind,web", [("AGG", "helicoid"), ("AAG", "catenoid")])
def test_paper_method_beats_offset(kind, web):
    """Paper Fig. 16 / 20: the plain equilateral offset is first order at best
    (AAG: rate 2; measured 4.2e-2 at δ = 0.05 against 3.4e-4) — or, for AGG on
    this nearly equilateral web, the adjustment is what makes V_{k-1} satisfy
    the constraints: E_c at V_{k-1} drops by ≥ 5x."""
    d = 0.05
    P = an.helicoid_agg(8, 14, d) if web == "helicoid" else an.catenoid_aag(8, 14, d)
    if kind == "AAG":
        assert prediction_error(P, kind, 5) < 0.05 * prediction_error(P, kind, 5, method="offset")
    qp = PR.propagate_row(P[:5], kind)
    qo = PR.propagate_row(P[:5], kind, method="offset")
    ep = PR.propagation_error(np.concatenate([P[:5], qp[None]]), kind)
    eo = PR.propagation_error(np.concatenate([P[:5], qo[None]]), kind)
    assert ep < 0.2 * eo


def test_agg_sweeps_solve_eq16():
    """With fixed normals of V_{k-1} the Eq. 16 system of each vertex is
    linear and uncoupled: undamped, one sweep solves it; damped by 0.5 the
    residual falls like 0.5^sweeps."""
    P = an.helicoid_agg(8, 14, 0.05)
    v, s = P[4], P[3]
    N = PR._agg_normals(v, s)
    C = np.arange(2, 14)

    def eq16(q):
        a, b = unit(v[C] - s[C]), unit(v[C - 1] - s[C - 2])
        r1 = np.einsum("ij,ij->i", np.cross(unit(q[C] - v[C]), a), N[C])
        r2 = np.einsum("ij,ij->i", np.cross(unit(q[C] - v[C - 1]), b), N[C - 1])
        return np.sqrt(np.sum(r1 ** 2 + r2 ** 2))

    r0 = eq16(PR.propagate_row(P[:5], "AGG", sweeps=0))
    r1 = eq16(PR.propagate_row(P[:5], "AGG", sweeps=1, damping=1.0))
    r10 = eq16(PR.propagate_row(P[:5], "AGG", sweeps=10))
    assert r0 > 1e-3
    assert r1 < 1e-12
    assert 1e-4 * r0 < r10 < 3e-3 * r0


def test_aag_sweeps_make_the_new_row_geodesic():
    """Eq. 22: the sweeps lower det(n', ê⁻, ê⁺) of the new row (on a web that
    is not exactly AAG: the first propagation from curve5's ruling strip).
    Measured max / rms: 1.25e-1 / 2.5e-2 at the start height, 1.2e-2 / 6.4e-3
    after 10 sweeps, 7.5e-3 / 5.0e-3 after 20, 3.9e-4 rms after 1000: the
    condition is second order along the row, so Jacobi sweeps remove the
    rough part of the error fast and the smooth part slowly."""
    X = objio.read_curve_obj(ref("curve5.obj"))
    S = ST.first_strip(X, "AAG", placement="ruling")
    v = S[1]

    def geo(q):
        J = np.arange(2, len(q) - 1)
        npr = unit(np.cross(q[J] - v[J], q[J] - v[J - 1]))
        return np.abs(np.einsum("ij,ij->i", np.cross(unit(q[J] - q[J - 1]), unit(q[J + 1] - q[J])), npr))

    g = {sw: geo(PR.propagate_row(S, "AAG", sweeps=sw)) for sw in (0, 10, 20, 50, 1000)}
    rms = {sw: np.sqrt(np.mean(x ** 2)) for sw, x in g.items()}
    assert g[20].max() < 0.1 * g[0].max()
    assert rms[20] < 0.3 * rms[0]
    assert rms[50] < rms[20] < rms[10] < rms[0]
    # where they converge is the condition's zero (a sweep that took n' from
    # the wrong neighbour's edge converged to 3.4e-3, looking alike at 50)
    assert rms[1000] < 1e-3


# --------------------------------------------------------------------------- other side

@pytest.mark.parametrize("k", [2, 4])
def test_reverse_predicts_row_zero(k):
    """reverse=True grows before row 0. Index-space half turn: the complete
    stencil columns 2..n-2 of the turned web are columns 1..n-3 here."""
    P = an.cylinder_ggg(8, 12, 0.1)
    q = PR.propagate_row(P[1:k + 1], "GGG", ggg_normal="principal", reverse=True)
    assert np.linalg.norm(q - P[0], axis=1)[1:-2].max() < 1e-13


@pytest.mark.parametrize("kind", ["GGG", "AGG", "AAG"])
@pytest.mark.parametrize("method", ["paper", "offset"])
def test_reverse_is_the_half_turned_web(kind, method):
    P = an.helicoid_agg(6, 11, 0.1) if kind == "AGG" else an.catenoid_aag(6, 11, 0.1)
    q = PR.propagate_row(P, kind, method=method, reverse=True)
    q2 = PR.propagate_row(P[::-1, ::-1], kind, method=method)[::-1]
    np.testing.assert_array_equal(q, q2)
    W = PR.append_row(P, kind, method=method, reverse=True)
    assert W.shape == (7, 11, 3)
    np.testing.assert_array_equal(W[0], q)
    np.testing.assert_array_equal(W[1:], P)
    W = PR.append_row(P, kind, method=method)
    np.testing.assert_array_equal(W[:-1], P)
    np.testing.assert_array_equal(W[-1], PR.propagate_row(P, kind, method=method))


@pytest.mark.parametrize("kind,web", [("AGG", "helicoid"), ("AAG", "catenoid")])
def test_reverse_converges(kind, web):
    make = an.helicoid_agg if web == "helicoid" else an.catenoid_aag
    e = []
    for d in DELTAS:
        P = make(8, 14, d)
        q = PR.propagate_row(P[3:], kind, reverse=True)
        e.append(np.linalg.norm(q - P[2], axis=1)[2:-2].max())
    assert np.all(rates(e) >= 3.0)


# --------------------------------------------------------------------------- invariance, robustness

@pytest.mark.parametrize("kind", ["GGG", "AGG", "AAG"])
@pytest.mark.parametrize("method", ["paper", "offset"])
def test_scale_and_translation_covariance(kind, method):
    P = an.helicoid_agg(6, 12, 0.1) if kind == "AGG" else an.catenoid_aag(6, 12, 0.1)
    q = PR.propagate_row(P, kind, method=method)
    q2 = PR.propagate_row(2.5 * P + [3.0, -1.0, 0.5], kind, method=method)
    np.testing.assert_allclose(q2, 2.5 * q + [3.0, -1.0, 0.5], atol=1e-11)


@pytest.mark.parametrize("kind", ["GGG", "AGG", "AAG"])
@pytest.mark.parametrize("method", ["paper", "offset"])
def test_plane_stays_in_the_plane(kind, method):
    """In a plane the AAG lines L_c are undefined (all planes coincide) and
    straight rows have no binormal: every kind must fall back without NaN and
    keep the new row in the plane."""
    P = an.plane_web(5, 10)
    nrm = an.plane_web_normals(5, 10)[0, 0]
    q = PR.propagate_row(P, kind, method=method)
    assert np.isfinite(q).all()
    np.testing.assert_allclose((q - P[0, 0]) @ nrm, 0, atol=1e-13)
    # and it moves forward, by about one row
    step = np.linalg.norm(q - P[-1], axis=1) / np.linalg.norm(P[-1] - P[-2], axis=1)
    assert np.all((step > 0.5) & (step < 2.0))


def test_agg_plane_exact_undamped():
    """In a plane Eq. 16 intersects the U and W lines: exact after one full step."""
    P = an.plane_web(6, 10)
    q = PR.propagate_row(P[:4], "AGG", sweeps=2, damping=1.0)
    np.testing.assert_allclose(q[2:], P[4, 2:], atol=1e-13)


def test_degenerate_sauer_triangle_falls_back():
    """If the opposite angles leave no triangle (γ ≤ 0), the incoming U/W edge
    lengths are used: finite, forward, no blow-up."""
    P = an.plane_web(5, 10, shear=0.0)
    P[2, 5] += [0.0, -0.09, 0.0]  # pull one vertex of V_{k-2} to the row: α + β > π there
    q = PR.propagate_row(P[:4], "GGG")
    assert np.isfinite(q).all()
    assert np.linalg.norm(q - P[3], axis=1).max() < 3 * 0.1


@pytest.mark.parametrize("kind", ["GGG", "AGG", "AAG"])
def test_curve5_growth_paper_beats_offset(kind):
    """From curve5's first strip (ruling placement for AAG), four rows without
    optimization: the paper propagation leaves V_{k-1} far closer to the web
    constraints than the offset baseline (paper Fig. 16, 20). Measured E_c at
    V_1 after the first step: GGG 5.4e-3 / 4.6e-2, AGG 1.5e-3 / 7.8e-2,
    AAG 3.6e-3 / 9.9e-1 (paper / offset)."""
    X = objio.read_curve_obj(ref("curve5.obj"))
    S = ST.first_strip(X, kind, placement="ruling" if kind == "AAG" else "binormal")
    e = {}
    for method in ("paper", "offset"):
        W = PR.append_row(S, kind, method=method)
        e[method] = PR.propagation_error(W, kind)
    assert e["paper"] < 0.2 * e["offset"]
    assert e["paper"] < 1e-2


def test_rows_are_vectorized():
    """A row is a few vectorized NumPy passes (≈ 0.5 ms GGG, 2-5 ms AGG/AAG
    with 10 sweeps at 36 columns): as many Python lines run for 360 columns as
    for 36 (counted, not timed: a timed test fails on a busy machine)."""
    from tests.vectorized import python_lines

    def strip(n):
        u = np.linspace(0, 3, n)
        return ST.first_strip(np.stack([u, np.sin(u), 0.1 * u ** 2], 1), "GGG")

    S36, S360 = strip(36), strip(360)
    for kind in ("GGG", "AGG", "AAG"):
        small = python_lines(lambda: PR.propagate_row(S36, kind))
        big = python_lines(lambda: PR.propagate_row(S360, kind))
        assert big <= 1.1 * small + 10, (kind, small, big)


# --------------------------------------------------------------------------- propagation_error, errors

def test_propagation_error_is_row_ec():
    P = an.catenoid_aag(6, 10, 0.1)
    ev = evaluate(P, "AAG")
    assert PR.propagation_error(P, "AAG") == pytest.approx(float(ev.vertex_E_c[-2].sum()), rel=1e-9, abs=0)
    assert PR.propagation_error(P, "AAG", row=2) == pytest.approx(float(ev.vertex_E_c[2].sum()), rel=1e-9, abs=0)
    with pytest.raises(ValueError):
        PR.propagation_error(P, "AAG", row=-1)
    with pytest.raises(ValueError):
        PR.propagation_error(P, "AAG", row=0)


def test_bad_arguments():
    P = an.catenoid_aag(4, 8, 0.1)
    with pytest.raises(ValueError):
        PR.propagate_row(P, "XYZ")
    with pytest.raises(ValueError):
        PR.propagate_row(P, "AAG", method="magic")
    with pytest.raises(ValueError):
        PR.propagate_row(P, "GGG", ggg_normal="binormal")
    with pytest.raises(ValueError):
        PR.propagate_row(P, "AAG", aag_start="tall")
    with pytest.raises(ValueError):
        PR.propagate_row(P, "AGG", damping=0.0)
    with pytest.raises(ValueError):
        PR.propagate_row(P, "AGG", sweeps=-1)
    with pytest.raises(InputError):
        PR.propagate_row(P[:1], "GGG")
    with pytest.raises(InputError):
        PR.propagate_row(P[:, :3], "GGG")
    with pytest.raises(InputError):
        PR.propagate_row(P[..., :2], "GGG")
    Q = P.copy()
    Q[1, 2, 0] = np.nan
    with pytest.raises(InputError, match="row 1, column 2"):
        PR.propagate_row(Q, "GGG")


def test_equilateral_start_option():
    """aag_start='equilateral' (Eq. 21) is a worse one-step prediction than the
    previous strip's height (growth-stability notes): measured 4.3e-2 against
    3.4e-4 at δ = 0.05 (first order against third)."""
    P = an.catenoid_aag(8, 14, 0.05)
    e_eq = prediction_error(P, "AAG", 5, aag_start="equilateral")
    e_prev = prediction_error(P, "AAG", 5)
    assert e_prev < 0.1 * e_eq


def test_aag_start_height_never_puts_a_w_edge_on_a_point():
    """At column 1 the U-length start could land exactly on the previous
    row's extrapolated v_0 (a W edge of 3e-14 L from curve5's first strip),
    and the next solve broke down when rows were not optimized in between."""
    V0 = objio.read_curve_obj(ref("curve5.obj"))
    V0 = V0[0] if isinstance(V0, tuple) else V0
    P = ST.first_strip(V0, "AAG")
    L = np.linalg.norm(np.diff(V0, axis=0), axis=1).mean()
    for _ in range(4):  # propagation only
        q = PR.propagate_row(P, "AAG")
        P = np.concatenate([P, q[None]], axis=0)
        w = np.linalg.norm(P[1:, 1:] - P[:-1, :-1], axis=2)
        assert w.min() > 1e-3 * L
