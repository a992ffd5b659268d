"""Slat ribbons (solver/slats.py) on the closed-form webs of tests/analytic.py."""
import numpy as np
import pytest

from solver import slats as SL
from solver.errors import InputError
from tests import analytic as an


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_geodesic_slats_are_tangent_to_the_cylinder():
    m, n = 9, 12
    P = an.cylinder_ggg(m, n)
    N = an.cylinder_ggg_normals(m, n)
    out = SL.extract_slats(P, "GGG", width=0.05)
    for fam in "VUW":
        assert out[fam]
        for s in out[fam]:
            assert s.type == "G"
            radial = N.reshape(-1, 3)[s.nodes]
            # width direction in the tangent plane (orthogonal to the radial normal)
            assert np.abs(np.sum(s.width_dir * radial, axis=1)).max() < 1e-6
            # and across the slat: orthogonal to the polyline
            t = np.gradient(s.centerline, axis=0)
            assert np.abs(np.sum(s.width_dir * unit(t), axis=1)).max() < 1e-6
            assert np.allclose(np.linalg.norm(s.width_dir, axis=1), 1.0)


def test_width_runs_square_to_the_central_tangent():
    """On latitude circles of a sphere (not geodesics: the tangent turns
    within the tangent plane) the width direction is n x t with t the
    central chord; a one-sided edge tilts it by half a turn per edge, which
    the cylinder's geodesics above hardly show."""
    th = 1.0 + 0.02 * (np.arange(6) - 3)
    T, PH = np.meshgrid(th, np.linspace(0, 1.2, 30), indexing="ij")
    S = np.stack([np.sin(T) * np.cos(PH), np.sin(T) * np.sin(PH), np.cos(T)], -1)
    s = next(x for x in SL.extract_slats(S, "GGG", width=0.005, normals=S)["V"] if x.id == "V03")
    t = unit(s.centerline[2:] - s.centerline[:-2])
    assert np.abs(np.sum(s.width_dir[1:-1] * t, axis=1)).max() < 1e-12
    assert np.abs(np.sum(s.width_dir * S.reshape(-1, 3)[s.nodes], axis=1)).max() < 1e-12


def test_asymptotic_lamellas_stand_normal_to_the_catenoid():
    m, n = 10, 12
    P = an.catenoid_aag(m, n)
    N = an.catenoid_aag_normals(m, n).reshape(-1, 3)
    out = SL.extract_slats(P, "AAG", width=0.02)
    for fam, typ in (("V", "G"), ("U", "A"), ("W", "A")):
        for s in out[fam]:
            assert s.type == typ
    for s in out["U"] + out["W"]:
        cosang = np.abs(np.sum(s.width_dir * N[s.nodes], axis=1))
        assert np.degrees(np.arccos(np.clip(cosang, 0, 1))).max() < 0.5
    # geodesic meridians: tangent slats, orthogonal to the true normal
    for s in out["V"]:
        assert np.abs(np.sum(s.width_dir * N[s.nodes], axis=1)).max() < 1e-2


def test_ribbon_geometry_width_and_orientation():
    m, n = 8, 10
    P = an.cylinder_ggg(m, n)
    w = 0.04
    for s in SL.extract_slats(P, "GGG", width=w)["U"]:
        k = len(s.nodes)
        assert s.vertices.shape == (2 * k, 3) and s.faces.shape == (k - 1, 4)
        a, b = s.vertices[0::2], s.vertices[1::2]
        assert np.allclose(np.linalg.norm(b - a, axis=1), w)
        assert np.allclose((a + b) / 2, s.centerline)
        # consistently oriented: neighbouring width directions agree
        assert (np.sum(s.width_dir[1:] * s.width_dir[:-1], axis=1) > 0.9).all()
        # connected ribbon: consecutive quads share an edge
        for f, g in zip(s.faces[:-1], s.faces[1:]):
            assert len(set(f) & set(g)) == 2
        assert s.length == pytest.approx(np.linalg.norm(np.diff(s.centerline, axis=0), axis=1).sum())


def test_solid_slats_are_closed_boxes():
    P = an.cylinder_ggg(7, 9)
    t = 0.01
    s = SL.extract_slats(P, "GGG", width=0.05, thickness=t)["V"][0]
    k = len(s.nodes)
    assert s.vertices.shape == (4 * k, 3)
    assert s.faces.shape == (4 * (k - 1) + 2, 4)
    # every edge of a closed quad surface is used by exactly two faces
    edges = {}
    for f in s.faces:
        for a, b in zip(f, np.roll(f, -1)):
            key = (min(a, b), max(a, b))
            edges[key] = edges.get(key, 0) + 1
    assert set(edges.values()) == {2}
    V = s.vertices.reshape(k, 4, 3)
    assert np.allclose(np.linalg.norm(V[:, 3] - V[:, 0], axis=1), t)


def expected_counts(m, n, k, r0, c0):
    rows = [r for r in range(1, m - 1) if (r - r0) % k == 0]
    cols = [c for c in range(1, n - 1) if (c - c0) % k == 0]
    diags = []
    for d in range(-(m - 2), n - 2):
        cnt = sum(1 for r in range(1, m - 1) if 1 <= r + d <= n - 2)
        if cnt >= 2 and (d - (c0 - r0)) % k == 0:
            diags.append(d)
    return len(rows), len(cols), len(diags)


@pytest.mark.parametrize("every", [1, 2, 3])
def test_counts_follow_the_mod_rule_and_kept_families_meet(every):
    m, n = 11, 14
    P = an.cylinder_ggg(m, n)
    out = SL.extract_slats(P, "GGG", every=every, width=0.03)
    r0 = int(out["V"][0].id[1:])
    c0 = int(out["U"][0].id[1:])
    assert (len(out["V"]), len(out["U"]), len(out["W"])) == expected_counts(m, n, every, r0, c0)
    if every == 1:
        assert (len(out["V"]), len(out["U"])) == (m - 2, n - 2)
    nodes = {f: set(np.concatenate([s.nodes for s in out[f]]).tolist()) for f in "VUW"}
    # every node where a kept V and a kept U cross is on a kept W too (Fig. 15),
    # except the two inner corners whose W diagonal has a single inner vertex
    crossings = (nodes["V"] & nodes["U"]) - {1 * n + (n - 2), (m - 2) * n + 1}
    assert crossings and crossings <= nodes["W"]
    # and each kept family's nodes are exactly the inner vertices it runs through
    for s in out["V"]:
        r = int(s.id[1:])
        assert (s.nodes // n == r).all() and sorted(s.nodes % n) == list(range(1, n - 1))
    for s in out["W"]:
        d = int(s.id[1:])
        assert ((s.nodes % n) - (s.nodes // n) == d).all()
    if every > 1:
        for s in out["U"]:
            assert (int(s.id[1:]) - c0) % every == 0


def test_boundary_is_dropped_and_ids():
    m, n = 6, 8
    out = SL.extract_slats(an.cylinder_ggg(m, n), "GGG", width=0.02)
    assert [s.id for s in out["V"]] == ["V01", "V02", "V03", "V04"]
    assert [s.id for s in out["U"]][:2] == ["U01", "U02"]
    assert "W0" in [s.id for s in out["W"]] and "W-2" in [s.id for s in out["W"]]
    allnodes = np.concatenate([s.nodes for f in "VUW" for s in out[f]])
    r, c = allnodes // n, allnodes % n
    assert r.min() == 1 and r.max() == m - 2 and c.min() == 1 and c.max() == n - 2


def test_given_normals_are_used_and_sign_does_not_matter():
    m, n = 7, 9
    P = an.cylinder_ggg(m, n)
    N = an.cylinder_ggg_normals(m, n)
    a = SL.extract_slats(P, "GGG", width=0.02, normals=N)
    flipped = N.copy()
    flipped[::2] *= -1
    b = SL.extract_slats(P, "GGG", width=0.02, normals=flipped)
    for f in "VUW":
        for s, t in zip(a[f], b[f]):
            assert np.allclose(s.vertices, t.vertices)


@pytest.mark.parametrize("kw, match", [({"width": 0.0}, "width"), ({"thickness": -1.0}, "thickness"),
                                        ({"every": 0}, "every")])
def test_bad_parameters(kw, match):
    args = {"width": 0.02, **kw}
    with pytest.raises(InputError, match=match):
        SL.extract_slats(an.cylinder_ggg(6, 8), "GGG", **args)


def test_too_small_web():
    with pytest.raises(InputError, match="too few inner vertices"):
        SL.extract_slats(an.cylinder_ggg(3, 8), "GGG", width=0.02)


def test_a_trim_on_the_boundary_keeps_the_untrimmed_slats():
    """Trim from Selection of the whole web writes bounds on the boundary
    rows and columns (V:0:41,U:0:35): the same slats as no trim (counting
    from the boundary row dropped V01, V40, U01 and U34 at every=3)."""
    from solver import slats as SL

    plain = SL.kept_lines(42, 36, 3)
    whole = SL.kept_lines(42, 36, 3, trim="V:0:41,U:0:35")
    for f in "VU":
        np.testing.assert_array_equal(whole[f], plain[f])
    assert plain["V"][0] == 1 and plain["V"][-1] == 40 and plain["U"][-1] == 34


def test_both_trim_bounds_are_edge_slats():
    """The trimming rows and columns are slats, the far ones too (the V
    slats ran past their last node to a column with no edge slat)."""
    from solver import slats as SL

    L = SL.kept_lines(42, 36, 3, trim="V:2:30,U:3:20")
    np.testing.assert_array_equal(L["V"], [2, 5, 8, 11, 14, 17, 20, 23, 26, 29, 30])
    np.testing.assert_array_equal(L["U"], [3, 6, 9, 12, 15, 18, 20])
    # on the lattice: no extra line
    L = SL.kept_lines(42, 36, 3, trim="V:2:29,U:3:18")
    assert L["V"][-1] == 29 and L["V"][-2] == 26 and L["U"][-1] == 18
