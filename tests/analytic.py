"""Closed-form webs for tests (a plain module, not a test file).

Every web is an (m, n, 3) float64 array in the solver's main-diagonal
convention (``solver/web.py``): row r = ``P[r]`` is the polyline V_r, column
c = ``P[:, c]`` is U_c, and the W polylines are the main diagonals
(r, c) -> (r+1, c+1). Each ``<web>_normals`` companion takes the same arguments
and returns the smooth surface's unit normal at every vertex, shape (m, n, 3),
so tests can compare discrete normals with the true one.

How exact each web is:

* ``plane_web``     exact (straight lines in a plane), discretely too.
* ``cylinder_ggg``  exact discrete GGG web: uniform samples of helices.
* ``sphere_ggg``    every polyline lies exactly on a great circle; the vertex
                    normal orthogonal to the chords is radial only to O(h^2).
* ``catenoid_aag``  exact smooth AAG web; discretely the meridians (V) are
                    exact, the asymptotic families (U, W) hold to O(delta^2).
* ``helicoid_agg``  exact smooth AGG web; discretely every family holds to
                    O(delta^2) (rows are helices sampled uniformly).

The lattices are (r, c) -> r*a + c*b in some parameter plane: rows step by b,
columns by a, main diagonals by a + b, so all three families are straight lines
in parameter space, which is what makes them curve families of the surface.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import brentq
from scipy.special import ellipk, ellipkinc


def _lattice(m, n, a, b, centre=True):
    """Parameter lattice q[r, c] = (r - r0) a + (c - c0) b, shape (m, n, len(a)),
    with (r0, c0) the centre (or (0, 0))."""
    r = np.arange(m, dtype=float)
    c = np.arange(n, dtype=float)
    if centre:
        r = r - (m - 1) / 2.0
        c = c - (n - 1) / 2.0
    return r[:, None, None] * np.asarray(a, float) + c[None, :, None] * np.asarray(b, float)


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


# --------------------------------------------------------------------------- plane

_PLANE = (0.2, 0.1)  # z = 0.2 x + 0.1 y


def plane_web(m, n, h=0.1, shear=0.3):
    """Affine lattice in the plane z = 0.2 x + 0.1 y, shape (m, n, 3).

    (x, y) = r * h (shear, 1) + c * h (1, 0), centred on the origin.

    Why it is exact: rows, columns and diagonals are straight lines (each
    family is a constant step in (x, y)). A straight line is a geodesic of any
    surface containing it, and in a plane every curve is asymptotic (the second
    fundamental form vanishes). So this is at once a GGG, AGG and AAG web, and
    discretely so: second differences are zero, every edge is in the plane.
    Note that discrete binormals of straight polylines are undefined; use it
    for the A terms and for E_n, or where straight lines are meant to be handled.
    """
    q = _lattice(m, n, (h * shear, h), (h, 0.0))
    x, y = q[..., 0], q[..., 1]
    return np.stack([x, y, _PLANE[0] * x + _PLANE[1] * y], axis=-1)


def plane_web_normals(m, n, h=0.1, shear=0.3):
    """Unit normal (-0.2, -0.1, 1)/|.| of the plane at every vertex, (m, n, 3)."""
    nrm = _unit(np.array([-_PLANE[0], -_PLANE[1], 1.0]))
    return np.broadcast_to(nrm, (m, n, 3)).copy()


# --------------------------------------------------------------------------- cylinder

# Steps in the developed (arc length s, height z) plane, in units of h.
_CYL_A = (0.35, 1.0)  # U (columns)
_CYL_B = (1.0, 0.25)  # V (rows)


def cylinder_ggg(m, n, h=0.1, radius=1.0):
    """Exact discrete GGG web on the cylinder of radius R, shape (m, n, 3).

    Vertex (r, c) = (R cos(s/R), R sin(s/R), z) with (s, z) = r a + c b,
    a = h (0.35, 1) (U step), b = h (1, 0.25) (V step), centred on (0, 0).

    Why it is exact: (s, z) is an isometric (developing) chart of the cylinder,
    so lines in (s, z) are geodesics; lines with both components of the step
    nonzero are helices. Rows, columns and diagonals step by b, a and a + b,
    none of which is along a ruling (s-step 0) or a circle (z-step 0). Each
    polyline samples its helix x(t) = (R cos(w t + p), R sin(w t + p), k t)
    uniformly in t, hence uniformly in arc length, and

        x(t+1) + x(t-1) - 2 x(t) = (2 cos w - 2) (R cos(w t + p), R sin(w t + p), 0),

    which is radial: the discrete osculating plane contains the surface normal
    (geodesic, Eq. 4 with zero residual). The chord x(t+1) - x(t-1) =
    2 sin w (-R sin(w t + p), R cos(w t + p), 0) + (0, 0, 2k) is tangent to the
    cylinder, so the radial normal also zeroes E_n. All constraints hold to
    rounding with n = radial unit vector.
    """
    q = _lattice(m, n, np.multiply(h, _CYL_A), np.multiply(h, _CYL_B))
    s, z = q[..., 0], q[..., 1]
    return np.stack([radius * np.cos(s / radius), radius * np.sin(s / radius), z], axis=-1)


def cylinder_ggg_normals(m, n, h=0.1, radius=1.0):
    """Outward radial unit normal (cos(s/R), sin(s/R), 0), shape (m, n, 3)."""
    P = cylinder_ggg(m, n, h, radius)
    return np.concatenate([_unit(P[..., :2]), np.zeros(P.shape[:2] + (1,))], axis=-1)


# --------------------------------------------------------------------------- sphere

_SPH_A = (0.3, 1.0)  # U step on the plane z = 1, in units of h
_SPH_B = (1.0, 0.2)  # V step


def sphere_ggg(m, n, h=0.05):
    """GGG web on the unit sphere by central projection, shape (m, n, 3).

    The affine lattice (x, y) = r h (0.3, 1) + c h (1, 0.2) on the plane z = 1,
    centred on its tangent point (0, 0, 1), is mapped to p = q / |q|.

    Why: central projection maps every line of the plane z = 1 into the
    intersection of the sphere with the plane through the line and the origin,
    a great circle, and great circles are the sphere's geodesics. The three
    lattice families (steps a, b, a + b) give three families of great circles:
    a smooth GGG web, exactly.

    Discretely: each polyline's vertices lie in one plane through the centre,
    so every discrete osculating plane contains the centre, hence the radial
    normal p_i: the geodesic condition (n, b) = 0 holds exactly with n = p_i.
    The spacing along each circle is not uniform, though, so a chord
    p_{i+1} - p_{i-1} is not exactly orthogonal to p_i (E_n): the optimal
    auxiliary normal deviates from the radial one by O(h^2).
    """
    q = _lattice(m, n, np.multiply(h, _SPH_A), np.multiply(h, _SPH_B))
    q = np.concatenate([q, np.ones(q.shape[:2] + (1,))], axis=-1)
    return _unit(q)


def sphere_ggg_normals(m, n, h=0.05):
    """Outward unit normal of the unit sphere (the position itself), (m, n, 3)."""
    return sphere_ggg(m, n, h)


# --------------------------------------------------------------------------- catenoid

def catenoid_params(m, n, delta=0.05, theta0=0.0, t0=None):
    """Surface parameters (theta, t) of :func:`catenoid_aag`, each shape (m, n).

    theta = theta0 + r delta/2, t = t0 + (r - 2c) delta/2. ``t0=None`` centres
    t on the throat: t0 = -(r - 2c)_mid delta/2 with (r - 2c)_mid = ((m-1) - 2(n-1))/2.
    """
    r = np.arange(m, dtype=float)[:, None]
    c = np.arange(n, dtype=float)[None, :]
    if t0 is None:
        t0 = -((m - 1) - 2.0 * (n - 1)) / 2.0 * delta / 2.0
    theta = theta0 + r * delta / 2.0 + 0.0 * c
    t = t0 + (r - 2.0 * c) * delta / 2.0
    return theta, t


def catenoid_aag(m, n, delta=0.05, theta0=0.0, t0=None):
    """Smooth AAG web on the catenoid x(t, θ) = (cosh t cos θ, cosh t sin θ, t),
    sampled at θ = θ0 + r δ/2, t = t0 + (r - 2c) δ/2; shape (m, n, 3).

    Derivation. x_t = (sinh t cos θ, sinh t sin θ, 1), x_θ = (-cosh t sin θ,
    cosh t cos θ, 0), so the metric is cosh² t (dt² + dθ²) and the unit normal
    is N = (cos θ, sin θ, -sinh t) / cosh t. With x_tt = (cosh t cos θ,
    cosh t sin θ, 0), x_θθ = -x_tt and x_tθ = (-sinh t sin θ, sinh t cos θ, 0):
    L = x_tt·N = 1, M = x_tθ·N = 0, N_ = x_θθ·N = -1, so II = dt² - dθ²
    and the asymptotic directions are dθ = ±dt: the curves θ ± t = const.
    Meridians θ = const lie in planes of symmetry through the axis, hence
    are geodesics.

    The lattice: rows (r fixed) have θ constant: meridians, geodesic (V = G).
    Columns (c fixed): θ - t = θ0 - t0 + c δ, constant: asymptotic (U = A).
    Main diagonals (r+1, c+1): θ + t = θ0 + t0 + (r - c) δ, constant along the
    diagonal: asymptotic (W = A). That is the AAG pattern (V geodesic, U and
    W asymptotic) exactly for the smooth web.

    Discretely the meridian polylines lie in the meridian plane, which contains
    N, so the V geodesic condition holds to rounding; the asymptotic residuals
    (N, p_{i±1} - p_i) / |p_{i±1} - p_i| are O(δ²) (II vanishes on the
    direction, the remainder is third order in the step).
    """
    theta, t = catenoid_params(m, n, delta, theta0, t0)
    ch = np.cosh(t)
    return np.stack([ch * np.cos(theta), ch * np.sin(theta), t], axis=-1)


def catenoid_aag_normals(m, n, delta=0.05, theta0=0.0, t0=None):
    """Unit normal (cos θ, sin θ, -sinh t)/cosh t (pointing away from the axis
    at the throat), shape (m, n, 3)."""
    theta, t = catenoid_params(m, n, delta, theta0, t0)
    ch = np.cosh(t)
    return np.stack([np.cos(theta) / ch, np.sin(theta) / ch, -np.sinh(t) / ch], axis=-1)


# --------------------------------------------------------------------------- helicoid

def helicoid_psi_prime(u, pitch=1.0, C=0.5):
    """dv/du of a helicoid geodesic with Clairaut constant C:
    C / (sqrt(u² + h²) sqrt(u² + h² - C²)), h = pitch."""
    g = np.asarray(u, float) ** 2 + pitch ** 2
    return C / (np.sqrt(g) * np.sqrt(g - C ** 2))


def helicoid_psi(u, pitch=1.0, C=0.5):
    """Ψ(u) = ∫_0^u C ds / (sqrt(s² + h²) sqrt(s² + h² - C²)), h = pitch, 0 <= C < h.

    Closed form (Byrd & Friedman 221.00, ∫_0^y ds / sqrt((s² + a²)(s² + b²))
    = F(arctan(y/b), 1 - b²/a²) / a for a > b > 0) with a = h, b = sqrt(h² - C²):

        Ψ(u) = (C / h) F(arctan(u / sqrt(h² - C²)) | m = C² / h²),

    F the incomplete elliptic integral of the first kind (scipy ``ellipkinc``,
    parameter m = k²), accurate to ~1e-16 relative. Ψ is odd and increasing,
    bounded by Ψ(∞) = (C/h) K(C²/h²).
    """
    _check_helicoid(pitch, C)
    b = np.sqrt(pitch ** 2 - C ** 2)
    return (C / pitch) * ellipkinc(np.arctan(np.asarray(u, float) / b), (C / pitch) ** 2)


def helicoid_psi_limit(pitch=1.0, C=0.5):
    """Ψ(∞) = (C/h) K(C²/h²): |Ψ| stays below it for every u."""
    _check_helicoid(pitch, C)
    return (C / pitch) * float(ellipk((C / pitch) ** 2))


def _check_helicoid(pitch, C):
    if not (pitch > 0 and 0 <= C < pitch):
        raise ValueError(f"helicoid needs pitch > 0 and 0 <= C < pitch, got pitch={pitch}, C={C}")


def helicoid_inverse_psi(target, pitch=1.0, C=0.5):
    """u with Ψ(u) = target, by scipy.optimize.brentq (scalar)."""
    lim = helicoid_psi_limit(pitch, C)
    if not abs(target) < lim:
        raise ValueError(f"|Ψ| = {abs(target)} is out of range (< {lim}): fewer rows, smaller delta or larger C")
    if target == 0:
        return 0.0
    hi = pitch
    while helicoid_psi(hi, pitch, C) <= abs(target):
        hi *= 2.0
    u = brentq(lambda x: float(helicoid_psi(x, pitch, C)) - abs(target), 0.0, hi,
               xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)
    return float(np.copysign(u, target))


def helicoid_params(m, n, delta=0.05, pitch=1.0, C=0.5):
    """Surface parameters (u, v) of :func:`helicoid_agg`, each shape (m, n).

    Ψ(u) = -(r - r_mid) δ/2 with r_mid = (m-1)/2 (u depends on the row only, so
    Ψ is inverted once per row), v = (2c - r) δ/2.
    """
    r = np.arange(m, dtype=float)
    targets = -(r - (m - 1) / 2.0) * delta / 2.0
    u_row = np.array([helicoid_inverse_psi(tau, pitch, C) for tau in targets])  # one solve per row
    c = np.arange(n, dtype=float)
    u = np.repeat(u_row[:, None], n, axis=1)
    v = (2.0 * c[None, :] - r[:, None]) * delta / 2.0
    return u, v


def helicoid_agg(m, n, delta=0.05, pitch=1.0, C=0.5):
    """Smooth AGG web on the helicoid x(u, v) = (u cos v, u sin v, h v), h = pitch,
    shape (m, n, 3).

    Derivation. x_u = (cos v, sin v, 0), x_v = (-u sin v, u cos v, h): metric
    du² + (u² + h²) dv², independent of v (v is cyclic). Normal
    N = (h sin v, -h cos v, u) / sqrt(u² + h²). x_uu = 0 and x_vv·N = 0, x_uv·N ≠ 0,
    so II ∝ du dv: the asymptotic curves are the rulings (v = const) and the
    helices (u = const). For a metric du² + G(u) dv², Clairaut's relation
    G dv/ds = C holds along geodesics; with du/ds = ±sqrt(1 - C²/G) this gives

        dv/du = C / (sqrt(G) sqrt(G - C²)),   G = u² + h²,  0 <= C < h

    (C < h keeps G - C² > 0 for every u, so each such geodesic crosses all
    helices). Integrating, v = Ψ(u) + α (see :func:`helicoid_psi`) is a
    geodesic for every α, and so is its image v = -Ψ(u) + β under the
    isometry (u, v) -> (u, -v) of the metric (the rotation by π about the
    x axis, which maps the helicoid onto itself).

    The lattice Ψ(u) = -(r - r_mid) δ/2, v = (2c - r) δ/2 gives:
    rows (r fixed): u constant, helices: asymptotic (V = A);
    columns (c fixed): v - Ψ(u) = (2c - r_mid) δ/2, constant: geodesic (U = G);
    main diagonals: v + Ψ(u) = (c - r) δ + r_mid δ/2, constant along the
    diagonal: geodesic (W = G). That is the AGG pattern exactly for the smooth
    web. Discretely, a helix sampled with step δ has
    (N, p_{i+1} - p_i) = u h (δ - sin δ) / sqrt(u² + h²) = O(δ³), an O(δ²) angle;
    the geodesic polylines are smooth curves sampled uniformly in r, whose
    discrete binormals match the smooth ones to O(δ²).
    """
    u, v = helicoid_params(m, n, delta, pitch, C)
    return np.stack([u * np.cos(v), u * np.sin(v), pitch * v], axis=-1)


def helicoid_agg_normals(m, n, delta=0.05, pitch=1.0, C=0.5):
    """Unit normal (h sin v, -h cos v, u) / sqrt(u² + h²), shape (m, n, 3)."""
    u, v = helicoid_params(m, n, delta, pitch, C)
    return _unit(np.stack([pitch * np.sin(v), -pitch * np.cos(v), u], axis=-1))
