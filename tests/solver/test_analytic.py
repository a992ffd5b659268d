"""The closed-form webs of tests/analytic.py satisfy what their docstrings claim."""
import numpy as np
import pytest
from scipy.integrate import quad

from solver.web import mirror, polyline_triples
from tests import analytic as an


def triples(P, family):
    """(prev, mid, next) points of every inner vertex of every F polyline, each (K, 3)."""
    m, n = P.shape[:2]
    X = P.reshape(-1, 3)
    a, b, c = polyline_triples(m, n, family)
    return X[a], X[b], X[c], b


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def asym_residual(P, N, family):
    """max over inner vertices of |(n, e^-)|, |(n, e^+)| with unit edges (Eq. 1)."""
    a, b, c, i = triples(P, family)
    n = N.reshape(-1, 3)[i]
    return max(np.abs(np.sum(n * unit(c - b), 1)).max(), np.abs(np.sum(n * unit(b - a), 1)).max())


def geo_residual(P, N, family):
    """max |(n, b)| with b the unit discrete binormal (Eq. 4 with the true normal)."""
    a, b, c, i = triples(P, family)
    n = N.reshape(-1, 3)[i]
    return np.abs(np.sum(n * unit(np.cross(c - b, b - a)), 1)).max()


def chord_residual(P, N):
    """max |(n, unit chord)| over the V and U chords p_{i+1} - p_{i-1}, p_{i+n} - p_{i-n} (E_n)."""
    out = 0.0
    for f in ("V", "U"):
        a, b, c, i = triples(P, f)
        out = max(out, np.abs(np.sum(N.reshape(-1, 3)[i] * unit(c - a), 1)).max())
    return out


def rate(coarse, fine):
    """Observed order of a residual under halving the step."""
    return np.log2(coarse / fine)


ALL = {
    "plane": (an.plane_web, an.plane_web_normals, {}),
    "cylinder": (an.cylinder_ggg, an.cylinder_ggg_normals, {"radius": 1.7}),
    "sphere": (an.sphere_ggg, an.sphere_ggg_normals, {}),
    "catenoid": (an.catenoid_aag, an.catenoid_aag_normals, {}),
    "helicoid": (an.helicoid_agg, an.helicoid_agg_normals, {}),
}


@pytest.mark.parametrize("name", sorted(ALL))
def test_shapes_and_unit_normals(name):
    web, normals, kw = ALL[name]
    P, N = web(9, 7, **kw), normals(9, 7, **kw)
    assert P.shape == N.shape == (9, 7, 3)
    assert P.dtype == np.float64 and np.isfinite(P).all()
    np.testing.assert_allclose(np.linalg.norm(N, axis=-1), 1, atol=1e-15)
    # Normals are orthogonal to the surface: chords are tangent up to O(h^2).
    assert chord_residual(P, N) < 0.01
    # Distinct vertices (no degenerate lattice).
    X = P.reshape(-1, 3)
    d = np.linalg.norm(X[:, None] - X[None], axis=2) + np.eye(len(X))
    assert d.min() > 1e-3


# --------------------------------------------------------------------------- plane

def test_plane_web():
    P, N = an.plane_web(6, 8), an.plane_web_normals(6, 8)
    np.testing.assert_allclose(P[..., 2], 0.2 * P[..., 0] + 0.1 * P[..., 1], atol=1e-15)
    for f in ("V", "U", "W"):
        a, b, c, _ = triples(P, f)
        assert np.abs(a + c - 2 * b).max() < 1e-15  # straight: geodesic
        assert asym_residual(P, N, f) < 1e-15     # in the plane: asymptotic
    # Shear: the U step is h*(shear, 1) in (x, y), the V step h*(1, 0).
    np.testing.assert_allclose(P[1, 0, :2] - P[0, 0, :2], [0.03, 0.1], atol=1e-15)
    np.testing.assert_allclose(P[0, 1, :2] - P[0, 0, :2], [0.1, 0.0], atol=1e-15)


# --------------------------------------------------------------------------- cylinder

# tol: the discrete binormal of the finer, flatter web is rounding-limited (its
# second differences are ~1e-5 of the coordinates).
@pytest.mark.parametrize("R,h,tol", [(1.0, 0.1, 1e-12), (2.5, 0.03, 1e-10)])
def test_cylinder_exact_discrete_ggg(R, h, tol):
    P = an.cylinder_ggg(15, 12, h=h, radius=R)
    N = an.cylinder_ggg_normals(15, 12, h=h, radius=R)
    np.testing.assert_allclose(np.hypot(P[..., 0], P[..., 1]), R, rtol=1e-15)
    for f in ("V", "U", "W"):
        a, b, c, i = triples(P, f)
        D = a + c - 2 * b
        nD = np.linalg.norm(D, axis=1)
        assert nD.min() > 1e-4 * h  # not a ruling: the helix really bends
        radial = N.reshape(-1, 3)[i]
        # Second differences are radial (and point inwards): exact discrete geodesics.
        # (Absolute bound in units of the step: D is a difference of O(R) positions.)
        assert np.abs(np.cross(D, radial)).max() < 1e-12 * h
        assert (np.linalg.norm(np.cross(D, radial), axis=1) / nD).max() < 1e-10
        assert np.abs(D[:, 2]).max() < 1e-14
        assert (np.sum(D * radial, 1) < 0).all()
        assert geo_residual(P, N, f) < tol
        # Uniform arc-length sampling: all edges of a family have one length.
        e = np.linalg.norm(c - b, axis=1)
        assert np.ptp(e) < 1e-13
    # Chords are tangent, so the radial normal also zeroes E_n.
    assert chord_residual(P, N) < 1e-13
    # The discrete normal from the two chords is the true one.
    nd = unit(np.cross(P[1:-1, 2:] - P[1:-1, :-2], P[2:, 1:-1] - P[:-2, 1:-1]))
    assert np.abs(np.abs(np.sum(nd * N[1:-1, 1:-1], -1)) - 1).max() < 1e-12


# --------------------------------------------------------------------------- sphere

def test_sphere_great_circles():
    P, N = an.sphere_ggg(21, 17), an.sphere_ggg_normals(21, 17)
    np.testing.assert_allclose(np.linalg.norm(P, axis=-1), 1, rtol=1e-15)
    for f in ("V", "U", "W"):
        a, b, c, _ = triples(P, f)
        # Three consecutive vertices and the centre are coplanar: great circle.
        assert np.abs(np.linalg.det(np.stack([a, b, c], axis=1))).max() < 1e-16
        # Hence the discrete osculating plane contains the radial normal.
        assert geo_residual(P, N, f) < 1e-12
        # The whole polyline lies in one plane through the centre.
    for c in range(17):
        col = P[:, c]
        assert np.linalg.svd(col, compute_uv=False)[2] < 1e-14


def test_sphere_chords_converge_second_order():
    r1 = chord_residual(an.sphere_ggg(11, 9, h=0.1), an.sphere_ggg_normals(11, 9, h=0.1))
    r2 = chord_residual(an.sphere_ggg(21, 17, h=0.05), an.sphere_ggg_normals(21, 17, h=0.05))
    r3 = chord_residual(an.sphere_ggg(41, 33, h=0.025), an.sphere_ggg_normals(41, 33, h=0.025))
    assert 1e-5 < r1 < 0.05  # not exact (uneven spacing along the circles) ...
    assert 1.8 < rate(r1, r2) < 2.2 and 1.8 < rate(r2, r3) < 2.2  # ... but O(h^2)


# --------------------------------------------------------------------------- catenoid

def test_catenoid_parameter_identities():
    m, n, d = 42, 36, 0.05
    P = an.catenoid_aag(m, n, delta=d, theta0=0.3)
    theta, t = np.arctan2(P[..., 1], P[..., 0]), P[..., 2]
    np.testing.assert_allclose(np.hypot(P[..., 0], P[..., 1]), np.cosh(t), rtol=1e-15)  # on the catenoid
    # Rows: meridians, theta constant.
    assert np.abs(theta - theta[:, :1]).max() < 1e-14
    # Columns: theta - t constant; main diagonals: theta + t constant.
    q = theta - t
    assert np.abs(q - q[:1]).max() < 1e-12
    np.testing.assert_allclose(q[0], q[0, 0] + d * np.arange(n), atol=1e-12)
    s = theta + t
    assert np.abs(s[1:, 1:] - s[:-1, :-1]).max() < 1e-12
    # Centred on the throat: t symmetric about 0.
    assert abs(t.max() + t.min()) < 1e-12 and 1.0 < t.max() < 1.6
    np.testing.assert_allclose(theta[:, 0], 0.3 + d / 2 * np.arange(m), atol=1e-14)


def _catenoid_smooth_check(k):
    """N . x'' along theta = t + k and theta = -t + k by a 4th-order finite difference."""
    out = []
    for sgn in (+1, -1):
        s = np.linspace(-1.2, 1.2, 9)[:, None]
        hh = 1e-3
        def x(tt):
            th = sgn * tt + k
            return np.concatenate([np.cosh(tt) * np.cos(th), np.cosh(tt) * np.sin(th), tt], axis=1)
        xpp = (-x(s + 2 * hh) + 16 * x(s + hh) - 30 * x(s) + 16 * x(s - hh) - x(s - 2 * hh)) / (12 * hh * hh)
        th = sgn * s + k
        Nn = np.concatenate([np.cos(th), np.sin(th), -np.sinh(s)], axis=1) / np.cosh(s)
        out.append(np.abs(np.sum(Nn * xpp, 1)).max() / np.linalg.norm(xpp, axis=1).max())
    return out


def test_catenoid_asymptotic_curves_smooth():
    # Normal curvature II(x', x') = N . x'' vanishes along theta -+ t = const ...
    assert max(_catenoid_smooth_check(0.7)) < 1e-8
    # ... but not along the meridians: the check can fail.
    s = np.linspace(-1, 1, 5)
    xpp = np.stack([np.cosh(s), 0 * s, 0 * s], 1)  # theta = 0 meridian, x'' = (cosh t, 0, 0)
    Nn = np.stack([np.ones_like(s), 0 * s, -np.sinh(s)], 1) / np.cosh(s)[:, None]
    assert np.abs(np.sum(Nn * xpp, 1)).min() > 0.5


def test_catenoid_discrete():
    P, N = an.catenoid_aag(21, 18, delta=0.1), an.catenoid_aag_normals(21, 18, delta=0.1)
    # Meridians: exact discrete geodesics.
    assert geo_residual(P, N, "V") < 1e-12
    # Asymptotic families: O(delta^2) under refinement; the mirrored diagonal is not asymptotic.
    res = []
    for m, n, d in [(21, 18, 0.1), (41, 35, 0.05), (81, 69, 0.025)]:
        P, N = an.catenoid_aag(m, n, delta=d), an.catenoid_aag_normals(m, n, delta=d)
        res.append([asym_residual(P, N, "U"), asym_residual(P, N, "W"),
                    asym_residual(mirror(P), mirror(N), "W")])
    res = np.array(res)
    assert res[0, :2].max() < 0.02
    # The mirrored diagonal (r, c) -> (r+1, c-1) is not asymptotic: its residual
    # only falls like O(delta) (every edge tends to a tangent), far above U and W.
    assert (1.0 / 1.2 < res[:-1, 2] / res[1:, 2] / 2).all() and (res[:-1, 2] / res[1:, 2] / 2 < 1.2).all()
    assert res[-1, 2] > 20 * res[-1, :2].max()
    res = res[:, :2]
    assert (1.8 < rate(res[0], res[1])).all() and (rate(res[0], res[1]) < 2.2).all()
    assert (1.8 < rate(res[1], res[2])).all() and (rate(res[1], res[2]) < 2.2).all()


# --------------------------------------------------------------------------- helicoid

@pytest.mark.parametrize("pitch,C", [(1.0, 0.5), (0.7, 0.69), (2.0, 0.1)])
def test_helicoid_psi_closed_form(pitch, C):
    f = lambda s: an.helicoid_psi_prime(s, pitch, C)
    for u in (1e-4, 0.3, 1.0, 3.7, 25.0):
        q = quad(f, 0, u, epsabs=0, epsrel=1e-13, limit=200)[0]
        assert abs(an.helicoid_psi(u, pitch, C) - q) <= 1e-12 * abs(q)
        assert an.helicoid_psi(-u, pitch, C) == -an.helicoid_psi(u, pitch, C)  # odd
    u = np.linspace(-30, 30, 2001)
    assert (np.diff(an.helicoid_psi(u, pitch, C)) > 0).all()  # increasing
    lim = an.helicoid_psi_limit(pitch, C)
    assert abs(an.helicoid_psi(1e9, pitch, C) - lim) < 1e-8 * lim
    # Derivative of the closed form is the integrand.
    for u0 in (-2.0, 0.0, 0.4):
        hh = 1e-5
        fd = (an.helicoid_psi(u0 + hh, pitch, C) - an.helicoid_psi(u0 - hh, pitch, C)) / (2 * hh)
        assert abs(fd - f(u0)) < 1e-7 * f(u0)
    with pytest.raises(ValueError):
        an.helicoid_psi(1.0, pitch, pitch)  # C must stay below the pitch


def _psi_second(u, h, C):
    g = u * u + h * h
    return -C * u * (2 * g - C * C) / (g * (g - C * C)) ** 1.5


def _geodesic_defect(u, alpha, sign, h, C, scale=1.0):
    """|det[x', x'', N]| / |x'|^3 along v = scale*sign*Psi(u) + alpha (0 for a geodesic:
    x'' must lie in span(x', N)). Uses only the surface and dv/du, not Clairaut."""
    v = scale * sign * an.helicoid_psi(u, h, C) + alpha
    vp = scale * sign * an.helicoid_psi_prime(u, h, C)
    vpp = scale * sign * _psi_second(u, h, C)
    cv, sv = np.cos(v), np.sin(v)
    xu = np.stack([cv, sv, 0 * u], 1)
    xv = np.stack([-u * sv, u * cv, h + 0 * u], 1)
    xuv = np.stack([-sv, cv, 0 * u], 1)
    xvv = np.stack([-u * cv, -u * sv, 0 * u], 1)
    x1 = xu + vp[:, None] * xv
    x2 = 2 * vp[:, None] * xuv + vpp[:, None] * xv + (vp ** 2)[:, None] * xvv  # x_uu = 0
    N = unit(np.cross(xu, xv))
    det = np.sum(np.cross(x1, x2) * N, 1)
    return np.abs(det).max() / np.linalg.norm(x1, axis=1).min() ** 3


def test_helicoid_geodesics_smooth():
    h, C = 1.0, 0.5
    u = np.linspace(-3, 3, 61)
    for sign in (+1, -1):
        assert _geodesic_defect(u, 0.4, sign, h, C) < 1e-14
    # Control: v = 1.5 Psi(u) is not a geodesic, and the check sees it.
    assert _geodesic_defect(u, 0.4, +1, h, C, scale=1.5) > 1e-2


def test_helicoid_parameter_identities():
    m, n, d, h, C = 42, 36, 0.05, 1.0, 0.5
    P = an.helicoid_agg(m, n, delta=d, pitch=h, C=C)
    u, v = an.helicoid_params(m, n, delta=d, pitch=h, C=C)
    # Positions are the helicoid at (u, v).
    np.testing.assert_allclose(P, np.stack([u * np.cos(v), u * np.sin(v), h * v], -1), atol=1e-15)
    # Rows: u constant (helices); Psi(u_r) hits its target to rounding (brentq per row).
    assert (u == u[:, :1]).all()
    target = -(np.arange(m) - (m - 1) / 2) * d / 2
    assert np.abs(an.helicoid_psi(u[:, 0], h, C) - target).max() < 1e-15
    np.testing.assert_allclose(u[:, 0], -u[::-1, 0], atol=1e-15)  # symmetric about r_mid
    psi = an.helicoid_psi(u, h, C)
    # Columns: v - Psi(u) constant; main diagonals: v + Psi(u) constant.
    assert np.abs((v - psi) - (v - psi)[:1]).max() < 1e-12
    sp = v + psi
    assert np.abs(sp[1:, 1:] - sp[:-1, :-1]).max() < 1e-12
    np.testing.assert_allclose(v[0], d * np.arange(n), atol=1e-15)
    # Columns and diagonals are geodesics (det test at their u values).
    for sign in (+1, -1):
        assert _geodesic_defect(u[:, 0], 0.1, sign, h, C) < 1e-14
    with pytest.raises(ValueError, match="out of range"):
        an.helicoid_agg(200, 5, delta=0.05)  # |Psi| would exceed Psi(inf) = 0.843


def test_helicoid_discrete():
    h, C = 1.0, 0.5
    res = []
    for m, n, d in [(21, 18, 0.1), (41, 35, 0.05), (81, 69, 0.025)]:
        P = an.helicoid_agg(m, n, delta=d, pitch=h, C=C)
        N = an.helicoid_agg_normals(m, n, delta=d, pitch=h, C=C)
        u, _ = an.helicoid_params(m, n, delta=d, pitch=h, C=C)
        # Rows are helices sampled with step delta in v: closed-form asymptotic residual.
        a, b, c, i = triples(P, "V")
        ui = u.reshape(-1)[i]
        want = np.abs(ui) * h * (d - np.sin(d)) / np.sqrt(ui ** 2 + h ** 2)
        got = np.abs(np.sum(N.reshape(-1, 3)[i] * (c - b), 1))
        np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-15)
        res.append([asym_residual(P, N, "V"), geo_residual(P, N, "U"), geo_residual(P, N, "W")])
        # Geodesic families are on the main diagonal, not the mirrored one.
        assert geo_residual(mirror(P), mirror(N), "W") > 0.1
    res = np.array(res)
    assert res[0].max() < 0.01
    r1, r2 = rate(res[0], res[1]), rate(res[1], res[2])
    assert (1.8 < r1).all() and (r1 < 2.2).all() and (1.8 < r2).all() and (r2 < 2.2).all(), (r1, r2)
