"""Collisions between slats (issue 5): solver.meshcheck.slat_collisions and the
``slat_collisions`` entry of the fabrication checks."""
import json

import numpy as np
import pytest

from solver import cutfiles
from solver import fabricate as F
from solver import meshcheck as M
from solver import slats as SL
from solver import web as W
from solver.errors import InputError
from tests import analytic as an


def _ids(ex):
    return {s.id for f in ex for s in ex[f]}


def _pairs(found):
    return {frozenset((c.a, c.b)) for c in found}


def _by_id(ex):
    return {s.id: s for f in ex for s in ex[f]}


def _family_spacing(P, fam):
    lines = SL.kept_lines(*P.shape[:2], 1)
    return F.slat_spacing(P, lines, {}, 1, [fam])


@pytest.fixture(scope="module")
def cylinder():
    m, n = 42, 36
    return an.cylinder_ggg(m, n), an.cylinder_ggg_normals(m, n)


# --------------------------------------------------------------------------- exact web

@pytest.mark.parametrize("frac", [0.25, 0.9])
def test_exact_cylinder_has_no_collisions(cylinder, frac):
    P, N = cylinder
    sp = min(_family_spacing(P, f) for f in W.FAMILIES)
    ex = SL.extract_slats(P, "GGG", width=frac * sp, normals=N)
    assert M.slat_collisions(ex) == []
    # every=2 and a trim as well
    ex2 = SL.extract_slats(P, "GGG", every=2, width=frac * sp, normals=N, trim="V:3:35,U:2:30")
    assert M.slat_collisions(ex2) == []


def test_nodes_are_never_reported(cylinder):
    """Ribbons of different families do cross at every node: without the node
    neighbourhood they are all found (so the test sees real crossings), with it
    none; and every one of those crossings lies at a node both slats share."""
    P, N = cylinder
    m, n = P.shape[:2]
    sp = min(_family_spacing(P, f) for f in W.FAMILIES)
    w = 0.5 * sp
    ex = SL.extract_slats(P, "GGG", width=w, normals=N)
    assert M.slat_collisions(ex) == []
    raw = M.slat_collisions(ex, node_radius=0.0)
    assert len(raw) > 1000
    sl = _by_id(ex)
    for c in raw:
        a, b = sl[c.a], sl[c.b]
        assert a.family != b.family
        shared = np.intersect1d(a.nodes, b.nodes)
        assert len(shared) == 1
        node = P.reshape(-1, 3)[shared[0]]
        assert np.linalg.norm(np.subtract(c.location, node)) < 2 * w


def test_width_wider_than_the_spacing_makes_neighbours_collide(cylinder):
    P, N = cylinder
    sp = {f: _family_spacing(P, f) for f in W.FAMILIES}
    assert sp["W"] < 0.7 * min(sp["V"], sp["U"])  # the diagonals are the closest family
    # wider than the W spacing only: exactly W neighbours collide
    w = 1.3 * sp["W"]
    ex = SL.extract_slats(P, "GGG", width=w, normals=N)
    found = M.slat_collisions(ex)
    assert found
    W_idx = [int(s.id[1:]) for s in ex["W"]]
    sl = _by_id(ex)
    for c in found:
        assert c.a[0] == c.b[0] == "W" and abs(int(c.a[1:]) - int(c.b[1:])) == 1
        assert c.hits >= 1
        # the location lies between the two centre lines, within the half width of each
        for sid in (c.a, c.b):
            X = sl[sid].centerline
            assert np.linalg.norm(X - np.asarray(c.location), axis=1).min() < 0.5 * w + 0.1
    got = _pairs(found)
    # every pair of neighbouring diagonals with a few stations side by side
    long_w = {d for d, s in zip(W_idx, ex["W"]) if len(s.nodes) >= 4}
    for d in long_w:
        if d + 1 in long_w:
            assert frozenset((SL.slat_id("W", d), SL.slat_id("W", d + 1))) in got
    # wider than every spacing: rows and columns collide with their neighbours too
    w2 = 1.15 * max(sp.values())
    found2 = _pairs(M.slat_collisions(SL.extract_slats(P, "GGG", width=w2, normals=N)))
    for f in ("V", "U"):
        lines = SL.kept_lines(*P.shape[:2], 1)[f]
        for i in lines[2:-2]:
            assert frozenset((SL.slat_id(f, i), SL.slat_id(f, i + 1))) in found2
    assert got <= found2


def test_tolerance_catches_ribbons_lying_on_each_other():
    """In a plane, overlapping tangent ribbons are coplanar: they do not cross,
    so only a tolerance (e.g. the thickness) reports them."""
    P, N = an.plane_web(16, 16), an.plane_web_normals(16, 16)
    sw = _family_spacing(P, "W")
    ex = SL.extract_slats(P, "GGG", width=1.3 * sw, normals=N)
    assert M.slat_collisions(ex) == []
    found = M.slat_collisions(ex, tol=0.05 * sw)
    assert found and all(c.a[0] == c.b[0] == "W" and abs(int(c.a[1:]) - int(c.b[1:])) == 1 for c in found)
    # a sensible width stays clean with the tolerance too
    assert M.slat_collisions(SL.extract_slats(P, "GGG", width=0.3 * sw, normals=N), tol=0.05 * sw) == []
    with pytest.raises(ValueError):
        M.slat_collisions(ex, tol=-1.0)


def test_solid_ribbons_and_sequences(cylinder):
    """Solid slats (thickness > 0) are checked by the ribbon surface they stand
    on, like the flat ones; a flat list of slats works like the family dict."""
    P, N = cylinder
    sw = _family_spacing(P, "W")
    thin = SL.extract_slats(P, "GGG", width=0.4 * sw, thickness=0.04 * sw, normals=N)
    assert M.slat_collisions(thin) == []
    wide = SL.extract_slats(P, "GGG", width=1.3 * sw, thickness=0.04 * sw, normals=N)
    wide_flat = SL.extract_slats(P, "GGG", width=1.3 * sw, normals=N)
    seq = [s for f in "VUW" for s in wide[f]]
    a, b = M.slat_collisions(wide), M.slat_collisions(seq)
    assert a and a == b == M.slat_collisions(wide_flat)
    assert M.slat_collisions([]) == [] and M.slat_collisions(seq[:1]) == []


# --------------------------------------------------------------------------- folded web

def folded_web(K=12, n=18, shear=0.25, scale=0.5, extra=4):
    """A web that passes through itself: the general cylinder over the nodal
    cubic (y, z) = scale (t^2 - 1, t^3 - t), which crosses itself at right
    angles at the origin (t = -1 and t = 1). Rows are its rulings (along x) at
    equal arc length d of the profile, with rows ra and rb = ra + K exactly on
    the crossing line; vertex (r, c) has x = (c + shear r) d, so vertex
    (ra, c) coincides with vertex (rb, c - shear K). Returns P, normals, ra,
    rb, d, shift = shear K."""
    t = np.linspace(-1.9, 1.9, 20001)
    y, z = scale * (t ** 2 - 1), scale * (t ** 3 - t)
    s = np.r_[0.0, np.cumsum(np.hypot(np.diff(y), np.diff(z)))]
    sa, sb = np.interp(-1.0, t, s), np.interp(1.0, t, s)
    d = (sb - sa) / K
    ra = extra
    m = K + 2 * extra + 1
    sr = sa + (np.arange(m) - ra) * d
    assert sr[0] >= 0 and sr[-1] <= s[-1]
    tr = np.interp(sr, s, t)
    tr[ra], tr[ra + K] = -1.0, 1.0
    yr, zr = scale * (tr ** 2 - 1), scale * (tr ** 3 - tr)
    x = (np.arange(n)[None, :] + shear * np.arange(m)[:, None]) * d
    P = np.stack([x, np.broadcast_to(yr[:, None], (m, n)), np.broadcast_to(zr[:, None], (m, n))], axis=-1)
    nrm = np.stack([np.zeros(m), -scale * (3 * tr ** 2 - 1), scale * 2 * tr], axis=-1)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    shift = shear * K
    assert shift == int(shift)
    return P, np.broadcast_to(nrm[:, None], (m, n, 3)).copy(), ra, ra + K, d, int(shift)


def _through(m, n, r, c):
    """Slat ids through inner vertex (r, c) (every=1), [] outside."""
    if 1 <= r <= m - 2 and 1 <= c <= n - 2:
        return [SL.slat_id("V", r), SL.slat_id("U", c), SL.slat_id("W", c - r)]
    return []


@pytest.mark.parametrize("frac", [0.2, 0.4, 0.6])
def test_folded_web_reports_the_slats_that_pass_through_each_other(frac):
    P, N, ra, rb, d, shift = folded_web()
    m, n = P.shape[:2]
    assert np.allclose(P[ra, shift:], P[rb, :n - shift], atol=1e-12)  # the fold: coincident vertices
    assert len(M.self_intersections(P))  # the web check sees it too
    w = frac * d
    ex = SL.extract_slats(P, "GGG", width=w, normals=N)
    found = M.slat_collisions(ex)
    ids = _ids(ex)
    # the two sheets cross along the x axis; where vertex (ra, c) meets vertex
    # (rb, c - shift) every slat through the one collides with every slat
    # through the other (none of them shares that node); nothing else collides
    expected = set()
    for c in range(n):
        A, B = _through(m, n, ra, c), _through(m, n, rb, c - shift)
        expected |= {frozenset((a, b)) for a in A for b in B if a in ids and b in ids}
    assert len(expected) > 50
    assert _pairs(found) == expected
    assert frozenset((SL.slat_id("V", ra), SL.slat_id("V", rb))) in expected
    sl = _by_id(ex)
    Xall = P.reshape(-1, 3)
    for c in found:
        loc = np.asarray(c.location)
        assert np.hypot(loc[1], loc[2]) < 0.05 * w  # on the crossing line (the x axis)
        # a pair that shares a node is reported far from it (the designed crossing is not)
        shared = np.intersect1d(sl[c.a].nodes, sl[c.b].nodes)
        for v in shared:
            assert np.linalg.norm(loc - Xall[v]) > 2 * w
    # ids come in input order (family V, U, W, then index), one entry per pair
    order = {s.id: i for i, s in enumerate(s for f in "VUW" for s in ex[f])}
    assert all(order[c.a] < order[c.b] for c in found)
    assert len({(c.a, c.b) for c in found}) == len(found)


def test_fabrication_report_lists_slat_collisions():
    P, N, ra, rb, d, shift = folded_web()
    fb = F.fabricate(P, "GGG", width=0.4 * d, normals=N)
    pairs = fb.checks["slat_collisions"]
    ex = SL.extract_slats(P, "GGG", width=0.4 * d, normals=N)
    assert pairs == [[c.a, c.b] for c in M.slat_collisions(ex)]
    assert [SL.slat_id("V", ra), SL.slat_id("V", rb)] in pairs
    rep = json.loads(cutfiles.report_json(fb))
    assert rep["checks"]["slat_collisions"] == pairs
    assert rep["checks"]["self_intersections"]  # the web's own check
    # collisions are checks, not material failures (those stay the slats over the stress)
    assert rep["failures"] == []
    # an exact web: an empty list; check=False: empty lists
    Q, NQ = an.cylinder_ggg(14, 16), an.cylinder_ggg_normals(14, 16)
    assert F.fabricate(Q, "GGG", normals=NQ).checks == {"flipped_faces": [], "self_intersections": [],
                                                        "slat_collisions": [], "loose_slats": []}
    assert F.fabricate(P, "GGG", width=0.4 * d, normals=N, check=False).checks["slat_collisions"] == []


# --------------------------------------------------------------------------- shared machinery

@pytest.mark.parametrize("spread", [1.0, 30.0])
def test_box_pairs_matches_brute_force(spread):
    """Boxes of similar sizes, and boxes up to 30x the median (which meet
    many grid cells, as a widening web's triangles do)."""
    rng = np.random.default_rng(3)
    lo = rng.uniform(0, 1, size=(300, 3))
    big = np.where(rng.uniform(size=(300, 1)) < 0.05, spread, 1.0)  # 5 % large boxes
    size = rng.uniform(0, 0.05, size=(300, 3)) * big
    hi = lo + size
    if spread > 1:
        assert (hi - lo).max() > 8 * np.median((hi - lo).max(axis=1))
    got = {tuple(p) for p in M._box_pairs(lo, hi).tolist()}
    ov = ((lo[:, None] <= hi[None]) & (lo[None] <= hi[:, None])).all(axis=2)
    i, j = np.nonzero(np.triu(ov, 1))
    assert got == set(zip(i.tolist(), j.tolist()))


def test_triangle_distance_against_sampling():
    rng = np.random.default_rng(0)
    g = 30
    u, v = np.meshgrid(np.linspace(0, 1, g), np.linspace(0, 1, g))
    keep = u + v <= 1
    u, v = u[keep][:, None], v[keep][:, None]
    V1 = rng.normal(size=(40, 3, 3))
    V2 = rng.normal(size=(40, 3, 3)) + rng.normal(scale=2.0, size=(40, 1, 3))
    hit, pt = M._triangles_cross(V1, V2)
    d, mid = M._triangles_distance(V1, V2)
    for k in np.nonzero(~hit)[0]:
        A = V1[k, 0] + u * (V1[k, 1] - V1[k, 0]) + v * (V1[k, 2] - V1[k, 0])
        B = V2[k, 0] + u * (V2[k, 1] - V2[k, 0]) + v * (V2[k, 2] - V2[k, 0])
        ds = np.sqrt(((A[:, None] - B[None]) ** 2).sum(axis=2).min())
        assert d[k] <= ds + 1e-12 and ds - d[k] < 0.15
    assert hit.any()  # some cross; their point lies on both triangles' planes
    for k in np.nonzero(hit)[0]:
        for T in (V1[k], V2[k]):
            nrm = np.cross(T[1] - T[0], T[2] - T[0])
            assert abs(np.dot(pt[k] - T[0], nrm)) / np.linalg.norm(nrm) < 1e-9


def test_a_trims_edge_slat_counts_for_the_spacing(cylinder):
    """A trim's far row is an edge slat closer than ``every`` rows to the last
    counted one (rows 3, 6, ..., 33 and 35 for every 3 in V:3:35): the
    spacing is that pair's, and a width between the two is refused (it was
    accepted: only pairs ``every`` lines apart were measured)."""
    P, _ = cylinder
    m, n = P.shape[:2]
    trim = SL.parse_trim("V:3:35")
    lines = SL.kept_lines(m, n, 3, trim=trim)
    assert list(lines["V"][-2:]) == [33, 35]
    sp_trim = F.slat_spacing(P, lines, trim, 3, ["V"])
    sp_three = F.slat_spacing(P, SL.kept_lines(m, n, 3), {}, 3, ["V"])
    sp_two = F.slat_spacing(P, SL.kept_lines(m, n, 2), {}, 2, ["V"])
    assert sp_trim == pytest.approx(sp_two, rel=1e-9, abs=0)
    assert sp_two == pytest.approx(2 / 3 * sp_three, rel=0.02, abs=0)
    # fabricate refuses a width at the smallest spacing of all families
    sp_all = F.slat_spacing(P, lines, trim, 3, list(W.FAMILIES))
    assert sp_all <= sp_trim
    with pytest.raises(InputError, match="spacing"):
        F.fabricate(P, "GGG", every=3, trim="V:3:35", width=1.01 * sp_all)
    F.fabricate(P, "GGG", every=3, trim="V:3:35", width=0.9 * sp_all)


def test_stacked_ribbons_closer_than_the_tolerance_are_found():
    """Two parallel ribbons lying one above the other, 0.5 tol apart and
    sharing no node: the plane-separation early out dropped its margin and
    culled them as separated, so the collision went unreported."""
    import dataclasses

    P, N = an.plane_web(8, 10), an.plane_web_normals(8, 10)
    tol = 0.01 * W.reference_length(P[0])
    lo = next(s for s in SL.extract_slats(P, "GGG", width=0.1, normals=N)["V"] if s.id == "V03")
    up = next(s for s in SL.extract_slats(P + 0.5 * tol * N, "GGG", width=0.1, normals=N)["V"]
              if s.id == "V03")
    up = dataclasses.replace(up, id="V90", nodes=up.nodes + 10_000)  # another slat, no shared node
    assert _pairs(M.slat_collisions([lo, up], tol=tol)) == {frozenset(("V03", "V90"))}
    assert M.slat_collisions([lo, up], tol=0.4 * tol) == []
