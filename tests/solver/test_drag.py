"""solver.drag: the drag step of the Drag Web Vertex tool (issue 4), headless.

Dragging an exact GGG web (E_c stays small, the vertex follows the target),
exact pins, a dragged vertex inside the approximated rows winning over the
approximation (P12), the first strip's approximation switched off, cancel
restoring the web bit for bit, clear errors on bad input with the state
untouched, and the pick / view-plane maths against hand-computed cases.
"""
import numpy as np
import pytest

from solver import InputError, Settings, WebSession, evaluate
from solver import drag as DR
from solver import web as W
from solver import optimize as OPT
from tests import analytic as an

M, N = 11, 11


def session(P=None, strip=False):
    P = an.cylinder_ggg(M, N, h=0.1) if P is None else P
    n = P.shape[1]
    ids = np.arange(2 * n if strip else n)
    return WebSession(P, Settings(kind="GGG"), ids, P.reshape(-1, 3)[ids].copy())


def radial(p):
    return np.array([p[0], p[1], 0.0]) / np.hypot(p[0], p[1])


def snapshot(s):
    return (s.P.copy(), None if s.aux is None else s.aux.copy(),
            s.appro_ids.copy(), s.appro_pos.copy(), tuple(np.array(t) for t in s.targets))


def same(s, snap):
    P, aux, ids, pos, tg = snap
    return (np.array_equal(s.P, P) and (aux is None if s.aux is None else np.array_equal(s.aux, aux))
            and np.array_equal(s.appro_ids, ids) and np.array_equal(s.appro_pos, pos)
            and all(np.array_equal(a, b) for a, b in zip(s.targets, tg)))


def test_drag_follows_target_and_keeps_E_c_small():
    s = session()
    P0 = s.P.copy()
    v = 6 * N + 5
    p0 = P0.reshape(-1, 3)[v]
    d = DR.Drag(s, v)
    for k in range(1, 6):
        target = p0 + 0.02 * k * radial(p0)
        before = np.linalg.norm(s.P.reshape(-1, 3)[v] - target)
        Q = d.move(target)
        after = np.linalg.norm(Q.reshape(-1, 3)[v] - target)
        assert after < 0.2 * before
        assert d.record["distance"] == pytest.approx(after)
    assert evaluate(Q, "GGG").E_c < 1e-5
    assert np.linalg.norm(Q.reshape(-1, 3)[v] - p0) > 0.09
    d.commit()
    assert s.P is Q and len(s.targets[0]) == 0  # the drag's target is gone after release


def test_pinned_vertex_stays_put():
    s = session()
    P0 = s.P.copy()
    v, pin = 7 * N + 7, 4 * N + 4
    d = DR.Drag(s, v, [pin])
    p0 = P0.reshape(-1, 3)[v]
    for k in range(1, 5):
        Q = d.move(p0 + 0.03 * k * radial(p0))
    moved = np.linalg.norm(Q.reshape(-1, 3)[pin] - P0.reshape(-1, 3)[pin])
    assert moved < 1e-14 * W.bbd(P0), moved  # exactly held (the round trip through internal units rounds)
    assert np.linalg.norm(Q.reshape(-1, 3)[v] - p0) > 0.05
    # toggling: unpinned, the vertex is free again; pinning the dragged vertex is refused
    assert d.toggle_pin(pin) is False and d.toggle_pin(pin + 1) is True
    with pytest.raises(InputError):
        d.toggle_pin(v)


def test_dragged_vertex_in_approximated_rows_wins():
    s = session(strip=True)
    P0 = s.P.copy()
    v = N + 5  # row 1: inside the approximated strip
    p0 = P0.reshape(-1, 3)[v]
    target = p0 + 0.05 * radial(p0)
    d = DR.Drag(s, v)
    assert v not in d.solver.problem.appro_ids  # dropped while targeted
    for _ in range(3):
        Q = d.move(target)
    assert np.linalg.norm(Q.reshape(-1, 3)[v] - target) < 0.2 * 0.05
    d.commit()
    # the committed edit becomes the vertex's approximation target
    k = int(np.flatnonzero(s.appro_ids == v)[0])
    assert np.array_equal(s.appro_pos[k], s.P.reshape(-1, 3)[v])
    assert np.array_equal(s.appro_pos[k + 1], P0.reshape(-1, 3)[v + 1])


def test_first_strip_approximation_off_frees_row_0():
    P0 = an.cylinder_ggg(M, N, h=0.1)
    v = 5  # on V_0
    p0 = P0.reshape(-1, 3)[v]
    moved = {}
    for approx in (True, False):
        s = session(P0)
        d = DR.Drag(s, 6 * N + 5, approximate=approx)
        q = P0.reshape(-1, 3)[6 * N + 5]
        for k in range(1, 6):
            Q = d.move(q + 0.04 * k * radial(q))
        moved[approx] = np.linalg.norm(Q.reshape(-1, 3)[:N] - P0[0], axis=1).max()
    assert moved[False] > 3 * moved[True]
    assert DR.Drag(session(P0), v, approximate=False).solver.problem.appro_ids.size == 0
    d = DR.Drag(session(P0), 6 * N + 5)
    d.set_approximate(False)
    assert d.solver.problem.appro_ids.size == 0
    _ = p0


def test_cancel_restores_bit_for_bit():
    for iso in (False, True):
        s = session()
        s.optimize(2)  # auxiliaries present in the state
        snap = snapshot(s)
        d = DR.Drag(s, 5 * N + 5, [2 * N + 2], isometric=iso)
        p0 = s.P.reshape(-1, 3)[5 * N + 5]
        for k in range(1, 4):
            d.move(p0 + 0.03 * k * radial(p0))
        d.set_approximate(False)
        d.move(p0)
        assert not np.array_equal(s.P, snap[0])
        start = d.start_web  # the web before the drag, as a copy
        assert np.array_equal(start, snap[0])
        start[:] = 0.0
        d.cancel()
        assert same(s, snap)
        with pytest.raises(InputError):
            d.move(p0)  # ended


@pytest.mark.parametrize("make", [
    lambda s: DR.Drag(s, M * N),                       # vertex id out of range
    lambda s: DR.Drag(s, -1),
    lambda s: DR.Drag(s, 5, [M * N + 3]),              # pinned id out of range
    lambda s: DR.Drag(s, 2.5),                         # not an index
    lambda s: DR.drag_step(s, [], {5: [np.nan, 0, 0]}),  # NaN target
    lambda s: DR.drag_step(s, [], {M * N: [0, 0, 0]}),
    lambda s: DR.drag_step(s, [], {5: [0, 0]}),
    lambda s: s.drag_step([], {5: [0, np.inf, 0]}),
    lambda s: DR.Drag(s, 5, isometric=False, iterations=0),
])
def test_bad_input_is_a_clear_error_and_leaves_the_state(make):
    s = session()
    snap = snapshot(s)
    with pytest.raises(InputError):
        make(s)
    assert same(s, snap)


def test_bad_target_during_a_drag_leaves_the_web():
    s = session()
    d = DR.Drag(s, 5 * N + 5)
    p0 = s.P.reshape(-1, 3)[5 * N + 5]
    d.move(p0 + 0.01)
    snap = snapshot(s)
    for bad in ([np.nan, 0, 0], [1, 2], "x"):
        with pytest.raises(InputError):
            d.move(bad)
        assert same(s, snap)


def test_state_that_no_longer_matches_rows_x_cols():
    P = an.cylinder_ggg(M, N, h=0.1)
    co = P.reshape(-1, 3)
    with pytest.raises(InputError, match="rows × cols"):
        DR.session_from_coords(co[:-3], M, N, Settings(kind="GGG"))  # vertices deleted
    s = DR.session_from_coords(co, M, N, Settings(kind="GGG"), np.arange(N), P[0])
    assert s.shape == (M, N)
    s.P = co[:-N]  # a state whose positions lost their grid
    snap = s.P.copy()
    with pytest.raises(InputError):
        DR.Drag(s, 3)
    assert np.array_equal(s.P, snap)
    s = session()
    s.appro_ids = np.arange(M * N, M * N + N)  # approximation set of a larger web
    with pytest.raises(InputError, match="no longer matches"):
        DR.Drag(s, 3)


def test_drag_step_function_and_session_method():
    s = session()
    P0 = s.P.copy()
    v = 5 * N + 5
    t = P0.reshape(-1, 3)[v] + 0.03 * radial(P0.reshape(-1, 3)[v])
    Q = DR.drag_step(s, [2 * N + 2], {v: t})
    assert s.P is Q and not np.array_equal(Q, P0)
    assert np.array_equal(Q.reshape(-1, 3)[2 * N + 2], P0.reshape(-1, 3)[2 * N + 2])
    assert np.linalg.norm(Q.reshape(-1, 3)[v] - t) < 0.2 * 0.03
    s2 = session()
    Q2 = s2.drag_step([2 * N + 2], ([v], [t]))
    np.testing.assert_allclose(Q2, Q, atol=1e-12)
    assert len(s2.targets[0]) == 0
    d = s2.start_drag(v)
    assert isinstance(d, DR.Drag)


@pytest.mark.parametrize("guided", [False, True])
def test_fast_target_update_matches_a_fresh_solver(guided):
    """With a guide (Live Guide webs) its row-0 pull is the linear term's last
    row: the fast path wrote the target there once, and the dragged vertex
    stayed while the guided corner went to the mouse."""
    s = session()
    if guided:
        s.guide = OPT.Guide(s.P[:, 0] + [0.003, -0.002, 0.004], 0)
    v = 5 * N + 5
    p0 = s.P.reshape(-1, 3)[v]
    d = DR.Drag(s, v)
    d.move(p0 + 0.01)
    t = p0 + 0.02
    d.solver.set_targets([v], [t])  # fast path: only the positions change
    Y_fast = d.solver.Y_lin.copy()
    d.solver.set_targets([v, v + 1], [t, p0])
    d.solver.set_targets([v], [t])  # slow path: rebuilt
    np.testing.assert_array_equal(Y_fast, d.solver.Y_lin)
    # and the drag goes where the mouse is
    d.move(p0 + 0.02)
    q = s.P.reshape(-1, 3)[v]
    assert np.linalg.norm(q - (p0 + 0.02)) < 0.5 * np.linalg.norm(p0 - (p0 + 0.02))


# --------------------------------------------------------------- pick maths

REGION = (400, 200)


def ortho():
    return np.diag([0.5, 0.5, -0.1, 1.0])


def perspective(near=0.1, far=100.0):
    """90° field of view, aspect 1, camera at the origin looking down -z."""
    a, b = -(far + near) / (far - near), -2 * far * near / (far - near)
    return np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, a, b], [0, 0, -1.0, 0]])


def test_project_hand_computed():
    xy, w = DR.project([[1.0, -1.0, 0.0]], ortho(), REGION)
    np.testing.assert_allclose(xy, [[300.0, 50.0]])  # ndc (0.5, -0.5)
    xy, w = DR.project([[1.0, 0.5, -2.0], [0.0, 0.0, 1.0]], perspective(), REGION)
    np.testing.assert_allclose(xy[0], [200 * 1.5, 100 * 1.25])  # ndc (1/2, 1/4)
    assert w[0] == pytest.approx(2.0)
    assert np.isnan(xy[1]).all() and w[1] < 0  # behind the camera


def test_pick_nearest_vertex_on_screen():
    P = np.array([[[0.0, 0.0, -2.0], [1.0, 0.0, -2.0], [2.0, 0.0, -2.0]],
                  [[0.0, 0.5, -4.0], [1.0, 0.5, -1.0], [0.0, 0.0, 3.0]]])
    M4 = perspective()
    # (1, 0, -2) projects to pixel (300, 100); (2, 0, -4) would too, but is not in P
    assert DR.pick_vertex(P, M4, REGION, (298, 101)) == 1
    assert DR.pick_vertex(P, M4, REGION, (200, 100)) == 0  # centre: (0,0,-2); (0,0,3) is behind
    # (0, .5, -4) and (0, 0, -2)... nearest on screen to (200, 112.5) is (0, .5, -4)
    assert DR.pick_vertex(P, M4, REGION, (200, 112.5)) == 3
    assert DR.pick_vertex(P, M4, REGION, (0, 0), radius=5.0) is None
    # ties go to the vertex nearer the viewer
    Q = np.array([[[0.0, 0.0, -4.0], [0.0, 0.0, -2.0], [0.0, 0.0, -8.0]]])
    assert DR.pick_vertex(Q, M4, REGION, (200, 100)) == 1


def test_view_plane_point_hand_computed():
    M4 = perspective()
    a = np.array([1.0, 0.5, -2.0])
    # the anchor's own pixel gives the anchor back
    xy, _ = DR.project(a, M4, REGION)
    np.testing.assert_allclose(DR.view_plane_point(a, M4, REGION, xy[0]), a, atol=1e-12)
    # centre of the region: on the axis at the anchor's depth
    np.testing.assert_allclose(DR.view_plane_point(a, M4, REGION, (200, 100)), [0, 0, -2], atol=1e-12)
    # right edge (ndc x = 1): x = depth * tan(45°) = 2
    np.testing.assert_allclose(DR.view_plane_point(a, M4, REGION, (400, 100)), [2, 0, -2], atol=1e-12)
    # orthographic: the plane z = const through the anchor
    np.testing.assert_allclose(DR.view_plane_point([0.3, 0.2, 0.7], ortho(), REGION, (300, 50)),
                               [1.0, -1.0, 0.7], atol=1e-12)
    with pytest.raises(InputError):
        DR.view_plane_point([0, 0, 1.0], M4, REGION, (200, 100))  # behind the viewer
    with pytest.raises(InputError):
        DR.project([0, 0, 0], np.eye(3), REGION)
    with pytest.raises(InputError):
        DR.project([0, 0, 0], np.eye(4), (0, 10))


def test_a_committed_interior_edit_is_held_by_later_rounds():
    """A QA pass: Propagate after a drag moved the dragged vertex 30-84 % of
    the edit back (fairness pulls, nothing held it). Committed edits are
    held as approximation targets (WebSession.hold)."""
    s = session()
    v = (M // 2) * N + N // 2  # interior, not approximated
    p0 = s.P.reshape(-1, 3)[v].copy()
    target = p0 + 0.05 * radial(p0)
    d = DR.Drag(s, v)
    for _ in range(5):
        d.move(target)
    d.commit()
    edited = s.P.reshape(-1, 3)[v].copy()
    assert v in s.appro_ids
    s.optimize(20, rule="gn")
    list(s.grow_steps(1))
    kept = np.linalg.norm(s.P.reshape(-1, 3)[v] - edited) / np.linalg.norm(edited - p0)
    assert kept < 0.01, kept  # 4e-4
    # without holding, the same rounds pull it back much further
    s2 = session()
    d2 = DR.Drag(s2, v)
    for _ in range(5):
        d2.move(target)
    d2.commit(keep_edits=False)
    s2.optimize(20, rule="gn")
    list(s2.grow_steps(1))
    lost = np.linalg.norm(s2.P.reshape(-1, 3)[v] - edited) / np.linalg.norm(edited - p0)
    assert lost > 0.3, lost  # 0.68
