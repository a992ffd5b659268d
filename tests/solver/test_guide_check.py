"""The guide binormal check (paper Fig. 19, solver.guide.binormal_angle) and
the similarity fit that carries a web's state along a whole move
(solver.web.similarity): plain solver functions, tested without Blender."""
from __future__ import annotations

import numpy as np
import pytest

from solver import guide as GD
from solver import web as W
from solver.optimize import Guide
from tests import analytic as an


def test_a_geodesic_guide_lies_in_the_tangent_plane():
    """A column of an exact GGG web is a geodesic: its principal normal is the
    surface normal, so its binormal is tangent: the angle is only what the
    normal of the inner column next to it (the check's) turns in one step,
    first order in the spacing h."""
    for col in (0, 9):
        a = [GD.binormal_angle(P, "GGG", Guide(P[:, col].copy(), col))
             for P in (an.cylinder_ggg(12, 10, h=h) for h in (0.04, 0.02))]
        assert a[1] < 1.5 and a[0] / a[1] == pytest.approx(2.0, rel=0.1, abs=0)


def test_a_guide_bending_in_the_tangent_plane_is_flagged():
    """A plane web and a guide that curves within that plane: its binormal
    is the plane's normal, 90 degrees off (paper Fig. 19's bad case)."""
    P = an.plane_web(8, 9)
    along, across = P[-1, 0] - P[0, 0], P[0, 1] - P[0, 0]  # both in the plane
    t = np.linspace(0, 1, 15)[:, None]
    G = P[0, 0] + t * along + 0.3 * np.sin(2 * t) * across / np.linalg.norm(across)
    a = GD.binormal_angle(P, "GGG", Guide(G, 0))
    assert a == pytest.approx(90.0, abs=1e-6) and a > GD.GUIDE_MAX_DEG


def test_no_angle_without_a_guide_or_on_a_small_web():
    P = an.cylinder_ggg(12, 10)
    assert GD.binormal_angle(P, "GGG", None) is None
    assert GD.binormal_angle(P[:3], "GGG", Guide(P[:3, 0].copy(), 0)) is None
    assert GD.binormal_angle(P, "GGG", Guide(P[:2, 0].copy(), 0)) is None


@pytest.mark.parametrize("reflect", [False, True])
def test_similarity_recovers_a_scaled_turned_moved_copy(reflect):
    rng = np.random.default_rng(3)
    X = rng.standard_normal((30, 3))
    Q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    if (np.linalg.det(Q) < 0) != reflect:
        Q[:, 0] *= -1
    t = np.array([5.0, -2.0, 40.0])
    Y = 2.5 * X @ Q.T + t
    s, R, tt, res = W.similarity(X, Y)
    assert s == pytest.approx(2.5, rel=1e-12, abs=0) and np.allclose(R, Q, atol=1e-12)
    assert np.allclose(tt, t, atol=1e-10) and res < 1e-10
    # an edit of one point is left over, by its size
    Y[7] += [0.0, 0.0, 0.01]
    assert W.similarity(X, Y)[3] > 0.005
