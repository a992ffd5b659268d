"""solver.energy: E_c residuals and Jacobians, evaluation, reported figures.

Checks against the spec (issue 2, "Energies and reported figures"):
Jacobians against central finite differences, E_c of a one-vertex web
computed by hand from the issue's formula, exact zeros on exact webs, the
discretization rate on the smooth closed-form webs, the diagonal test, the
reference files' fairness figures (reference-spec §6), angle errors on a
hand-built vertex, and unit independence.
"""
from pathlib import Path

import numpy as np
import pytest

from solver import energy as EN
from solver import objio
from solver import web as W
from tests import analytic as an

ROOT = Path(__file__).resolve().parents[2]
from tests.refdata import ref  # noqa: E402

KINDS = ("GGG", "AGG", "AAG")



def ref_web(name):
    P, _ = objio.read_web_obj(ref(name), cols=36)
    return P


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def random_web(m, n, seed, h=0.1):
    """A curved lattice with random noise of 0.25 h: no degenerate edges,
    no straight polylines, every family bent differently."""
    rng = np.random.default_rng(seed)
    P = an.plane_web(m, n, h=h, shear=0.3)
    x, y = P[..., 0], P[..., 1]
    P[..., 2] += 0.8 * x * x - 0.5 * x * y + 0.3 * y * y
    return P + rng.normal(scale=0.25 * h, size=P.shape)


# --------------------------------------------------------------------------- Jacobians


def dense_position_jacobian(Jp, lay):
    """Scatter Jp (K, R, 7, 3) into the dense d r / d X, shape (K*R, 3N)."""
    K, R = lay.K, lay.n_res
    N = lay.m * lay.n
    J = np.zeros((K, R, N, 3))
    k = np.repeat(np.arange(K), 7)
    s = np.tile(np.arange(7), K)
    np.add.at(J, (k, slice(None), lay.S.ravel()), Jp[k, :, s, :])
    return J.reshape(K * R, 3 * N)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("seed", [0, 1])
def test_position_jacobian_matches_finite_differences(kind, seed):
    m, n = 5, 6
    P = random_web(m, n, seed)
    X = P.reshape(-1, 3).copy()
    lay = EN.layout(kind, m, n)
    rng = np.random.default_rng(100 + seed)
    aux = rng.normal(size=(lay.K, lay.n_aux))
    r, Jp, Ja = EN.residuals(X, aux, lay)
    assert r.shape == (lay.K, lay.n_res)
    assert Jp.shape == (lay.K, lay.n_res, 7, 3)
    J = dense_position_jacobian(Jp, lay)
    eps = 1e-6
    Jfd = np.zeros_like(J)
    for j in range(X.size):
        Xp, Xm = X.copy(), X.copy()
        Xp.flat[j] += eps
        Xm.flat[j] -= eps
        rp = EN.residuals(Xp, aux, lay, jac=False)
        rm = EN.residuals(Xm, aux, lay, jac=False)
        Jfd[:, j] = ((rp - rm) / (2 * eps)).ravel()
    scale = np.abs(Jfd).max()
    assert scale > 1.0  # the check is not vacuous
    np.testing.assert_allclose(J, Jfd, rtol=0, atol=1e-6 * scale)


@pytest.mark.parametrize("kind", KINDS)
def test_aux_jacobian_matches_finite_differences(kind):
    m, n = 5, 6
    P = random_web(m, n, 7)
    X = P.reshape(-1, 3)
    lay = EN.layout(kind, m, n)
    assert lay.n_aux == 3 + 3 * len(W.geodesic_families(kind))
    aux = np.random.default_rng(3).normal(size=(lay.K, lay.n_aux))
    r, Jp, Ja = EN.residuals(X, aux, lay)
    assert Ja.shape == (lay.K, lay.n_res, lay.n_aux)
    eps = 1e-6
    # the auxiliaries of vertex k enter only vertex k's residuals, so a
    # column of every vertex can be perturbed at once
    for a in range(lay.n_aux):
        ap, am = aux.copy(), aux.copy()
        ap[:, a] += eps
        am[:, a] -= eps
        fd = (EN.residuals(X, ap, lay, jac=False) - EN.residuals(X, am, lay, jac=False)) / (2 * eps)
        np.testing.assert_allclose(Ja[:, :, a], fd, rtol=0, atol=1e-7)


def test_aux_jacobian_is_local():
    """Perturbing one vertex's auxiliaries changes only its own residuals."""
    m, n = 5, 6
    lay = EN.layout("GGG", m, n)
    X = random_web(m, n, 2).reshape(-1, 3)
    aux = np.random.default_rng(4).normal(size=(lay.K, lay.n_aux))
    r0 = EN.residuals(X, aux, lay, jac=False)
    aux[5] += 0.1
    r1 = EN.residuals(X, aux, lay, jac=False)
    changed = np.flatnonzero(np.abs(r1 - r0).max(axis=1) > 0)
    assert changed.tolist() == [5]


# --------------------------------------------------------------------------- E_c by hand


def hand_terms(P, kind, nv, b):
    """The issue's E_c terms at the one interior vertex (1, 1) of a 3x3 web.

    E_n = (|n|^2-1)^2 + (n.c_V)^2 + (n.c_U)^2; per geodesic F: (n.b_F)^2 +
    (|b_F|^2-1)^2 + (b_F.e-)^2 + (b_F.e+)^2; per asymptotic F:
    (n.e-)^2 + (n.e+)^2. Returns the list of the individual squared terms.
    """
    p = P[1, 1]
    cV = unit(P[1, 2] - P[1, 0])
    cU = unit(P[2, 1] - P[0, 1])
    nb = {"V": (P[1, 0], P[1, 2]), "U": (P[0, 1], P[2, 1]), "W": (P[0, 0], P[2, 2])}
    terms = [(nv @ nv - 1) ** 2, (nv @ cV) ** 2, (nv @ cU) ** 2]
    for f, t in W.KINDS[kind].items():
        em = unit(p - nb[f][0])
        ep = unit(nb[f][1] - p)
        if t == "G":
            bf = b[f]
            terms += [(nv @ bf) ** 2, (bf @ bf - 1) ** 2, (bf @ em) ** 2, (bf @ ep) ** 2]
        else:
            terms += [(nv @ em) ** 2, (nv @ ep) ** 2]
    return terms


@pytest.mark.parametrize("kind", KINDS)
def test_E_c_by_hand_one_interior_vertex(kind):
    P = np.array([
        [[0.0, 0.0, 0.00], [1.0, 0.1, 0.20], [2.1, 0.0, 0.70]],
        [[0.2, 1.0, 0.10], [1.1, 1.2, 0.45], [2.0, 1.1, 0.90]],
        [[0.3, 2.0, 0.50], [1.2, 2.1, 0.80], [2.2, 2.2, 1.60]],
    ])
    nv = np.array([0.15, -0.35, 0.95])
    b = {"V": np.array([0.1, 0.9, -0.3]), "U": np.array([0.8, 0.05, 0.4]),
         "W": np.array([-0.6, 0.7, 0.2])}
    lay = EN.layout(kind, 3, 3)
    assert lay.K == 1 and lay.S[0, 0] == 4
    aux = np.concatenate([nv] + [b[f] for f in lay.geo])[None]
    r = EN.residuals(P.reshape(-1, 3), aux, lay, jac=False)
    terms = hand_terms(P, kind, nv, b)
    assert r.shape == (1, len(terms))
    # term by term (as multisets: the terms are all distinct here) and in total
    np.testing.assert_allclose(np.sort(r[0] ** 2), np.sort(terms), rtol=1e-12, atol=1e-15)
    assert np.float64(np.sum(r ** 2)) == pytest.approx(sum(terms), rel=1e-12, abs=0)
    assert min(terms) > 1e-6  # every term is exercised


def test_minimize_aux_matches_brute_force_on_one_vertex():
    """E_c reported by evaluate is min over (n, b_F) of the hand formula:
    no auxiliary found by a generic minimizer from random starts beats it."""
    from scipy.optimize import minimize

    P = random_web(3, 3, 11, h=1.0)
    for kind in KINDS:
        lay = EN.layout(kind, 3, 3)
        ev = EN.evaluate(P, kind)
        geo = lay.geo

        def f(a):
            nv = a[:3]
            b = {g: a[3 + 3 * i: 6 + 3 * i] for i, g in enumerate(geo)}
            return sum(hand_terms(P, kind, nv, b))

        rng = np.random.default_rng(5)
        best = min(minimize(f, rng.normal(size=lay.n_aux), method="BFGS",
                            options={"gtol": 1e-12}).fun for _ in range(6))
        assert ev.E_c <= best * (1 + 1e-6) + 1e-14
        assert ev.E_c == pytest.approx(f(ev.aux[0]), rel=1e-10, abs=0)


# --------------------------------------------------------------------------- exact zeros


@pytest.mark.parametrize("kind", KINDS)
def test_plane_web_is_exact_for_every_kind(kind):
    P = an.plane_web(6, 7, h=0.1, shear=0.3)
    lay = EN.layout(kind, 6, 7)
    aux, e = EN.minimize_aux(P.reshape(-1, 3), lay)
    assert e.shape == (lay.K,)
    assert e.sum() <= 1e-20
    ev = EN.evaluate(P, kind)
    assert ev.E_c <= 1e-20
    # the minimizing normal is the plane's normal
    nrm = an.plane_web_normals(6, 7)[1:-1, 1:-1].reshape(-1, 3)
    nh = unit(ev.aux[:, :3])
    assert np.abs(np.abs(np.einsum("kj,kj->k", nh, nrm)) - 1).max() < 1e-9
    assert np.abs(np.linalg.norm(ev.aux[:, :3], axis=1) - 1).max() < 1e-9
    for f in W.FAMILIES:
        assert ev.angle_deg[f]["max"] <= 1e-6


def test_cylinder_web_is_exact_ggg():
    P = an.cylinder_ggg(7, 8, h=0.1)
    lay = EN.layout("GGG", 7, 8)
    _, e = EN.minimize_aux(P.reshape(-1, 3), lay)
    assert e.sum() <= 1e-20
    ev = EN.evaluate(P, "GGG")
    assert ev.E_c <= 1e-20
    assert ev.vertex_E_c.shape == (7, 8)
    assert ev.vertex_E_c.max() <= 1e-20
    nrm = an.cylinder_ggg_normals(7, 8)[1:-1, 1:-1].reshape(-1, 3)
    assert np.abs(np.abs(np.einsum("kj,kj->k", unit(ev.aux[:, :3]), nrm)) - 1).max() < 1e-9
    for f in W.FAMILIES:
        assert ev.angle_deg[f]["max"] <= 1e-6
        assert ev.angle_deg[f]["mean"] <= 1e-6
    assert ev.vertex_error.max() <= 1e-6


def test_cylinder_is_not_an_exact_aag_or_agg_web():
    """The exact zero is specific: on the same cylinder web, the A families'
    constraints fail (helices on a cylinder are not asymptotic)."""
    P = an.cylinder_ggg(7, 8, h=0.1)
    for kind in ("AGG", "AAG"):
        assert EN.evaluate(P, kind).E_c > 1e-6


# --------------------------------------------------------------------------- refinement


def refinement(web, kind, base, levels=4):
    """E_c per interior vertex on the same surface patch with the step halved
    each level (the patch's extent is fixed: (m-1) h constant)."""
    out = []
    for k in range(levels):
        h = base / 2 ** k
        m = 4 * 2 ** k + 1
        P = web(m, m, h)
        out.append(EN.evaluate(P, kind).E_c / ((m - 2) ** 2))
    return np.array(out)


@pytest.mark.parametrize("name,web,kind", [
    ("sphere", an.sphere_ggg, "GGG"),
    ("catenoid", an.catenoid_aag, "AAG"),
    ("helicoid", an.helicoid_agg, "AGG"),
])
def test_E_c_falls_at_the_discretization_rate(name, web, kind):
    """The residuals are O(h^2) on these smooth webs (tests/analytic.py), so
    the per-vertex E_c falls like h^4 or faster: halving h divides it by at
    least ~8 at every level, and the observed order on the finest pair lies
    in [3.5, 7]."""
    e = refinement(web, kind, 0.1)
    assert np.all(e > 0) and np.all(np.isfinite(e))
    ratios = e[:-1] / e[1:]
    assert np.all(ratios >= 8.0), (name, e, ratios)
    order = np.log2(ratios[-1])
    assert 3.5 <= order <= 7.0, (name, e, order)
    assert e[0] < 1e-6  # and it is small to begin with


# --------------------------------------------------------------------------- diagonal test


@pytest.mark.parametrize("name,P,kind", [
    ("catenoid", an.catenoid_aag(9, 11, 0.08), "AAG"),
    ("helicoid", an.helicoid_agg(9, 11, 0.08), "AGG"),
])
def test_auto_diagonal_on_closed_form_webs(name, P, kind):
    a = EN.evaluate(P, kind, "auto")
    assert a.diagonal == "main"
    assert a.E_c == pytest.approx(EN.evaluate(P, kind, "main").E_c, rel=1e-12, abs=0)
    assert a.E_c_other_diagonal > 1e3 * a.E_c
    Q = W.mirror(P)
    b = EN.evaluate(Q, kind, "auto")
    assert b.diagonal == "mirrored"
    assert b.E_c == pytest.approx(a.E_c, rel=1e-9, abs=0)
    assert b.E_c_other_diagonal == pytest.approx(a.E_c_other_diagonal, rel=1e-9, abs=0)
    # per-vertex figures come back in the input's column order
    np.testing.assert_allclose(b.vertex_E_c, a.vertex_E_c[:, ::-1], rtol=1e-9, atol=1e-300)
    np.testing.assert_allclose(b.vertex_error, a.vertex_error[:, ::-1], rtol=1e-9, atol=1e-12)
    assert b.as_dict()["diagonal"] == "mirrored"


def test_sphere_ggg_holds_on_both_diagonals():
    """On the sphere (and the cylinder) every lattice line is a geodesic, so
    the anti-diagonal is a GGG family too: the diagonal test has nothing to
    tell apart there and both E_c are of the same (small) size."""
    P = an.sphere_ggg(9, 9, 0.05)
    a = EN.evaluate(P, "GGG", "auto")
    assert a.E_c < 1e-7 and a.E_c_other_diagonal < 1e-7
    assert 0.2 < a.E_c / a.E_c_other_diagonal < 5


@pytest.mark.parametrize("name", ["GGG", "AAG"])
def test_auto_diagonal_on_reference_webs(name):
    P = ref_web(f"{name}.obj")
    a = EN.evaluate(P, name, "auto")
    assert a.diagonal == "main"  # reference-spec §6: the constrained family is D0
    assert a.E_c_other_diagonal > 1e3 * a.E_c  # §6: 1e4-1e5 times larger
    b = EN.evaluate(W.mirror(P), name, "auto")
    assert b.diagonal == "mirrored"
    assert b.E_c == pytest.approx(a.E_c, rel=1e-6, abs=0)


def test_evaluate_rejects_unknown_diagonal():
    with pytest.raises(ValueError):
        EN.evaluate(an.plane_web(4, 4), "GGG", "sideways")


# --------------------------------------------------------------------------- reference figures


@pytest.mark.parametrize("name,fair", [("GGG", 4.4158e-5), ("AAG", 2.7329e-5)])
def test_reference_fairness_per_vertex(name, fair):
    """reference-spec §6: uniform 2p_i - p_prev - p_next over V, U and the
    main diagonal, divided by |V|."""
    ev = EN.evaluate(ref_web(f"{name}.obj"), name)
    assert ev.E_fair_per_vertex == pytest.approx(fair, rel=1e-3, abs=0)
    assert ev.rows == 42 and ev.cols == 36


def test_reference_strip_fairness():
    """AGG.obj (2 rows: V only) — reference-spec §6: 1.7278e-5; evaluated in
    the main orientation after reversing its rows, the figure is the same."""
    P, _ = objio.read_web_obj(ref("AGG.obj"), cols=36)
    assert P.shape == (2, 36, 3)
    assert EN.fairness_per_vertex(P) == pytest.approx(1.7278e-5, rel=1e-3, abs=0)
    assert EN.fairness_per_vertex(W.mirror(P)) == pytest.approx(1.7278e-5, rel=1e-3, abs=0)
    assert EN.evaluate(P, "AGG").E_c == 0.0  # no interior vertex


def test_reference_E_c_levels():
    """Issue 2: the paper's GGG web scores about 3e-7; its AAG web about
    5e-5 (the 1e-5 target is 'five times better than the paper's AAG web')."""
    g = EN.evaluate(ref_web("GGG.obj"), "GGG").E_c
    a = EN.evaluate(ref_web("AAG.obj"), "AAG").E_c
    assert 1.5e-7 <= g <= 6e-7
    assert 2.5e-5 <= a <= 1e-4
    assert ref_web("GGG.obj").shape == (42, 36, 3)
    assert W.bbd(ref_web("GGG.obj")) == pytest.approx(4.182051, rel=1e-5, abs=0)  # §6
    assert W.bbd(ref_web("AAG.obj")) == pytest.approx(3.962808, rel=1e-5, abs=0)


def test_fairness_by_hand():
    """E_fair / (m n) on a flat 3x3 lattice (all second differences zero)
    with one displaced vertex d. At the centre (1,1) it is the middle of the
    row-1 V triple, the column-1 U triple and the only W triple: 3 |2d|^2.
    At the corner (0,0) it is an end of the row-0 V triple, the column-0 U
    triple and the W triple: 3 |d|^2. Both over 9 vertices."""
    d = np.array([0.1, -0.2, 0.3])
    P = an.plane_web(3, 3, h=1.0, shear=0.0)
    assert EN.fairness_per_vertex(P) < 1e-30
    P[1, 1] += d
    assert EN.fairness_per_vertex(P) == pytest.approx(3 * 4 * (d @ d) / 9, rel=1e-12, abs=0)
    Q = an.plane_web(3, 3, h=1.0, shear=0.0)
    Q[0, 0] += d
    assert EN.fairness_per_vertex(Q) == pytest.approx(3 * (d @ d) / 9, rel=1e-12, abs=0)


# --------------------------------------------------------------------------- angle errors


def hand_vertex(theta, bend=0.3):
    """3x3 web around the vertex (1,1) at the origin, all in z = 0 except the
    V neighbours, lifted by `bend` (the V polyline bends in the plane x = 0).
    U runs along x, W along (1, 1, 0)/sqrt2. Auxiliary normal
    n = (sin theta, 0, cos theta): tilted by theta from z towards x."""
    P = np.zeros((3, 3, 3))
    P[1, 1] = (0, 0, 0)
    P[1, 0], P[1, 2] = (0, -1, bend), (0, 1, bend)  # V
    P[0, 1], P[2, 1] = (-1, 0, 0), (1, 0, 0)  # U
    P[0, 0], P[2, 2] = (-1, -1, 0), (1, 1, 0)  # W
    P[0, 2], P[2, 0] = (-1, 1, 0), (1, -1, 0)
    nv = np.array([np.sin(theta), 0.0, np.cos(theta)])
    return P, nv


@pytest.mark.parametrize("deg", [0.5, 3.0, 17.0])
def test_angle_errors_on_hand_built_vertex(deg):
    th = np.radians(deg)
    P, nv = hand_vertex(th)
    X = P.reshape(-1, 3)
    # AAG: U and W asymptotic, V geodesic
    lay = EN.layout("AAG", 3, 3)
    aux = np.concatenate([nv, [1.0, 0.0, 0.0]])[None]
    ang = EN.angle_errors(X, aux, lay)
    # asymptotic: asin |n^ . e|; U edges are along x: n^ . e = sin theta
    assert ang["U"][0] == pytest.approx(deg, rel=1e-9, abs=0)
    # W edges along (1,1,0)/sqrt2: asin(sin theta / sqrt2)
    assert ang["W"][0] == pytest.approx(np.degrees(np.arcsin(np.sin(th) / np.sqrt(2))), rel=1e-9)
    # geodesic V: its osculating plane is x = 0, the angle between n^ and it is theta
    assert ang["V"][0] == pytest.approx(deg, rel=1e-9, abs=0)
    # GGG: U and W straight (collinear edges): 0 by definition; V as above
    lay = EN.layout("GGG", 3, 3)
    aux = np.concatenate([nv, np.zeros(9)])[None]
    ang = EN.angle_errors(X, aux, lay)
    assert ang["U"][0] == 0.0 and ang["W"][0] == 0.0
    assert ang["V"][0] == pytest.approx(deg, rel=1e-9, abs=0)
    # the length of the auxiliary normal does not matter (n^ is normalized)
    ang2 = EN.angle_errors(X, 3.7 * aux, lay)
    assert ang2["V"][0] == pytest.approx(deg, rel=1e-9, abs=0)


def test_angle_errors_asymptotic_takes_larger_edge():
    """The reported A angle is over both edges: bend U so e- and e+ differ."""
    th = np.radians(2.0)
    P, nv = hand_vertex(th)
    P[2, 1] = (1, 0, -np.tan(np.radians(5.0)))  # e+ dips by 5 degrees
    lay = EN.layout("AAG", 3, 3)
    aux = np.concatenate([nv, [1.0, 0.0, 0.0]])[None]
    ang = EN.angle_errors(P.reshape(-1, 3), aux, lay)
    ep = unit(P[2, 1] - P[1, 1])
    want = np.degrees(np.arcsin(abs(unit(nv) @ ep)))
    assert want > 2.5
    assert ang["U"][0] == pytest.approx(want, rel=1e-9, abs=0)


def test_evaluate_reports_angle_stats():
    P = an.catenoid_aag(9, 11, 0.08)
    ev = EN.evaluate(P, "AAG")
    lay = EN.layout("AAG", 9, 11)
    ang = EN.angle_errors(P.reshape(-1, 3), ev.aux, lay)
    for f in W.FAMILIES:
        assert ev.angle_deg[f]["max"] == pytest.approx(ang[f].max(), rel=1e-12, abs=0)
        assert ev.angle_deg[f]["mean"] == pytest.approx(ang[f].mean(), rel=1e-12, abs=0)
    assert ev.vertex_error[0].max() == 0 and ev.vertex_error[:, -1].max() == 0
    assert ev.vertex_error[1:-1, 1:-1].max() == pytest.approx(
        max(ev.angle_deg[f]["max"] for f in W.FAMILIES), rel=1e-12, abs=0)
    # the asymptotic U, W angles are of the order of the O(delta^2) angle
    assert 0 < ev.angle_deg["U"]["max"] < 0.1
    d = ev.as_dict()
    assert d["vertices"] == 99 and set(d["angle_deg"]) == {"V", "U", "W"}
    assert d["E_c"] == ev.E_c


# --------------------------------------------------------------------------- units


@pytest.mark.parametrize("name,make,kind", [
    ("catenoid", lambda: an.catenoid_aag(9, 11, 0.08), "AAG"),
    ("helicoid", lambda: an.helicoid_agg(9, 11, 0.08), "AGG"),
    ("sphere", lambda: an.sphere_ggg(9, 11, 0.08), "GGG"),
    ("GGG.obj", lambda: ref_web("GGG.obj"), "GGG"),
])
def test_scale_invariance(name, make, kind):
    P = make()
    a = EN.evaluate(P, kind)
    b = EN.evaluate(7.3 * P + np.array([1.0, -2.0, 30.0]), kind)
    assert a.E_c > 0
    assert b.E_c == pytest.approx(a.E_c, rel=1e-9, abs=0)
    assert b.E_fair_per_vertex == pytest.approx(7.3 ** 2 * a.E_fair_per_vertex, rel=1e-9, abs=0)
    assert b.bbd == pytest.approx(7.3 * a.bbd, rel=1e-12, abs=0)
    for f in W.FAMILIES:
        assert b.angle_deg[f]["max"] == pytest.approx(a.angle_deg[f]["max"], rel=1e-6, abs=1e-9)


def test_inv3_and_arrow_solve_against_numpy():
    """The closed-form 3x3 inverses and the arrowhead solve used to eliminate
    the auxiliaries agree with LAPACK; singular blocks raise."""
    rng = np.random.default_rng(7)
    M = rng.normal(size=(50, 3, 3))
    np.testing.assert_allclose(EN.inv3(M), np.linalg.inv(M), rtol=1e-9, atol=1e-9)
    with pytest.raises(np.linalg.LinAlgError):
        EN.inv3(np.zeros((2, 3, 3)))
    for G in (1, 2, 3):  # AAG, AGG, GGG auxiliary layouts
        A = 3 + 3 * G
        J = rng.normal(size=(40, A + 4, A))
        H = J.transpose(0, 2, 1) @ J
        mask = np.ones((A, A), bool)  # binormal blocks do not couple to each other
        for g in range(G):
            for h in range(G):
                if g != h:
                    mask[3 + 3 * g:6 + 3 * g, 3 + 3 * h:6 + 3 * h] = False
        H = H * mask + np.eye(A)
        Y = rng.normal(size=(40, A, 5))
        np.testing.assert_allclose(EN.arrow_solve(H, Y), np.linalg.solve(H, Y), rtol=1e-8, atol=1e-10)
