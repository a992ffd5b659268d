"""WebSession: growing on both sides of V_0."""
import numpy as np
import pytest

from solver import design as DS
from solver import energy as EN
from solver.errors import InputError
from tests import analytic


def _session(kind="GGG", rows=3):
    P = analytic.cylinder_ggg(rows, 12, h=0.1)
    s, _ = DS.build_session(DS.normalize({"kind": kind, "web": P, "rows": rows,
                                          "approximate": "curve"}))
    return s, P


def test_grow_before_v0_keeps_v0_and_its_targets():
    s, P = _session()
    for _ in s.grow_steps(2, before=True):
        pass
    assert s.P.shape == (5, 12, 3)
    # V_0 is now row 2 and is still what the approximation holds
    np.testing.assert_array_equal(s.appro_ids, np.arange(12) + 24)
    assert np.abs(s.P[2] - P[0]).max() < 1e-3
    ev = EN.evaluate(s.P, "GGG")
    assert ev.E_c < 1e-6


def test_grow_before_reproduces_the_exact_cylinder_web_without_optimizing():
    P = analytic.cylinder_ggg(6, 12, h=0.1)
    s, _ = DS.build_session(DS.normalize({"kind": "GGG", "web": P[3:], "rows": 3,
                                          "iterations": 0}))
    s.settings.ggg_normal = "principal"  # exact on the cylinder
    for _ in s.grow_steps(1, before=True):
        pass
    # the interior columns of the new first row are the cylinder's row 2
    assert np.abs(s.P[0, 2:-2] - P[2, 2:-2]).max() < 1e-12


def test_inner_pairs_ignores_folds_on_the_boundary():
    from solver.session import _inner_pairs
    m, n = 6, 7  # quads (r, c) = divmod(q, 6); inner: 1 <= r <= 3, 1 <= c <= 4
    pairs = [[0, 13], [7, 20], [7, 5], [8, 21]]
    np.testing.assert_array_equal(_inner_pairs(pairs, m, n), [[7, 20], [8, 21]])


def test_grow_before_refuses_a_guide():
    s, P = _session()
    from solver.optimize import Guide
    s.guide = Guide(P[:, 0].copy(), 0)
    with pytest.raises(InputError, match="guide"):
        list(s.grow_steps(1, before=True))


@pytest.mark.parametrize("iterations, before, optimizer", [
    (0, False, "auto"), (4, False, "auto"), (4, True, "auto"), (4, False, "lm"), (4, True, "lm")])
def test_growth_stops_when_the_web_would_intersect_itself(iterations, before, optimizer):
    """A web rolled up on a tight cylinder: growing along the axis-crossing
    direction wraps it round onto itself; growth must stop cleanly, keeping
    the web of the last clean check (with optimization rounds, which move
    the earlier rows too, not the folded web cut back).

    The growth rule's fixed-damping steps diverge on this folding web (E_c
    1 -> 200), so whether a round moves the earlier rows at all (rather than
    keeping its start as the best state) depends on the last bits of the
    BLAS kernels: on one CPU every round from 20 rows on kept its start.
    LM rounds only take steps that lower the energy, so with them the kept
    rows are sure to differ from the folded web's copy of them."""
    # rows go round a cylinder of radius 0.5 with 0.1 spacing: a full turn
    # (2 pi 0.5 = 3.14) is reached after ~31 rows, so 40 rows cross.
    P = analytic.cylinder_ggg(3, 10, h=0.1, radius=0.5)
    s, _ = DS.build_session(DS.normalize({"kind": "GGG", "web": P, "rows": 3,
                                          "approximate": "curve", "iterations": iterations}))
    s.settings.ggg_normal = "principal"
    s.settings.optimizer = optimizer
    events, seen = [], {}
    for ev in s.grow_steps(60, before=before):
        events.append(ev)
        if ev[0] != "stopped":
            seen[s.shape[0]] = (s.P.copy(), s.appro_ids.copy())  # last state at each size
    from solver import meshcheck
    assert s.stopped is not None
    assert events[-1][0] == "stopped"
    assert "intersects itself" in s.stopped or "folds over" in s.stopped
    assert f"kept the {s.P.shape[0]} rows" in s.stopped
    # the kept web is the one that passed the last check, not the folded web
    # cut back to that many rows (later rounds move the earlier rows too)
    P_clean, ids_clean = seen[s.P.shape[0]]
    np.testing.assert_array_equal(s.P, P_clean)
    np.testing.assert_array_equal(s.appro_ids, ids_clean)
    folded = max(seen)
    assert folded > s.P.shape[0]
    if optimizer == "lm":  # the folded web's copy of the kept rows (its last rows if before)
        k = s.P.shape[0]
        same_rows = seen[folded][0][-k:] if before else seen[folded][0][:k]
        assert np.abs(same_rows - P_clean).max() > 1e-6
    from solver.session import _inner_pairs, _inner_quads
    assert len(_inner_pairs(meshcheck.self_intersections(s.P), *s.P.shape[:2])) == 0
    assert len(_inner_quads(meshcheck.flipped_faces(s.P), *s.P.shape[:2])) == 0
    assert s.P.shape[0] < 63


def test_a_fold_without_crossings_is_a_fault():
    """An inner vertex pushed past its neighbour flips two quads: their
    triangles share vertices, so no crossing test sees the fold, but growth
    must stop on it (an AGG web from curve5 folds so at 32 rows)."""
    from solver import meshcheck
    from solver.session import Settings, WebSession

    m = n = 7
    r, c = np.meshgrid(np.arange(m), np.arange(n), indexing="ij")
    P = np.stack([c + 0.5 * r, r * np.sqrt(3) / 2, 0.02 * (c - 3.0) ** 2], axis=-1)
    assert WebSession(P, Settings(kind="GGG"), np.arange(n), P[0].copy())._inner_fault() is None
    Q = P.copy()
    Q[3, 3] += (1.3, 0.0, 0.05)
    assert len(meshcheck.self_intersections(Q)) == 0 and len(meshcheck.flipped_faces(Q)) == 2
    fault = WebSession(Q, Settings(kind="GGG"), np.arange(n), Q[0].copy())._inner_fault()
    assert fault == "the web folds over near row 3 (quad 15 is flipped)"


def test_hold_takes_the_users_positions_when_given():
    """Re-solve Keeping Edits holds the vertices where the user put them, not
    where a solve of several edits at once left them."""
    import numpy as np
    from solver import Settings, WebSession
    from tests import analytic as an

    P = an.cylinder_ggg(6, 7, h=0.1)
    s = WebSession(P, Settings(kind="GGG"), np.arange(7), P[0].copy())
    X = P.reshape(-1, 3)
    mine = X[[3, 20]] + [0.0, 0.0, 0.01]
    s.hold([3, 20], mine)
    k3 = int(np.flatnonzero(s.appro_ids == 3)[0])
    k20 = int(np.flatnonzero(s.appro_ids == 20)[0])
    assert np.array_equal(s.appro_pos[k3], mine[0]) and np.array_equal(s.appro_pos[k20], mine[1])
    assert s.appro_ids.size == 8  # 3 was approximated already, 20 joined
    s.hold([9])  # without positions: where it is now
    assert np.array_equal(s.appro_pos[-1], X[9])


def test_negative_counts_are_bad_input():
    """Solver.run(-3) ran nothing and said 'stopped after -3 iterations'."""
    import numpy as np
    import pytest
    from solver import InputError, Settings, WebSession
    from solver import optimize as OPT
    from tests import analytic as an

    P = an.cylinder_ggg(6, 7, h=0.1)
    s = WebSession(P, Settings(kind="GGG"), np.arange(7), P[0].copy())
    with pytest.raises(InputError, match="iterations must be a whole number of at least 0"):
        s.optimize(-5)
    with pytest.raises(InputError, match="rows must be"):
        list(s.grow_steps(-2))
    pb = OPT.Problem("GGG", 6, 7, 0.1, appro_ids=np.arange(7), appro_pos=P[0].copy())
    with pytest.raises(InputError, match="iterations"):
        OPT.Solver(pb, P).run(-3)
    with pytest.raises(InputError, match="iterations"):
        OPT.Solver(pb, P).run(2.5)
    assert OPT.Solver(pb, P).run(0).nit == 0


def test_growth_stops_and_says_so_when_the_solver_breaks_down(monkeypatch):
    """A breakdown was recorded in the status and growth went on from the
    failed state; the stop then blamed a fold ('kept the rows of the last
    clean check', advice to steer with a guide) and the design exited 0."""
    from solver import session as SE

    s, _ = DS.build_session(DS.normalize({"kind": "GGG", "curve": analytic_curve(), "rows": 8}))

    def broken(self, *a, **k):
        # as optimize_steps sets it after Solver.iterate's breakdown
        self.status = ("breakdown: linear solve failed (2-th leading minor not positive definite)"
                       "; kept the best state")
        return iter(())

    monkeypatch.setattr(SE.WebSession, "optimize_steps", broken)
    events = list(s.grow_steps(6))
    assert events[-1][0] == "stopped"
    assert s.shape[0] == 2  # back to what growth started from
    assert ("at 3 rows the solver broke down (linear solve failed (2-th leading minor not "
            "positive definite)); kept the 2 rows growth started from") in s.stopped
    assert "steer with a guide curve" in s.stopped and "fold" not in s.stopped
    assert "kept the best state" not in s.stopped  # it contradicted "kept the 2 rows"


def analytic_curve():
    t = np.linspace(0.0, 1.2, 14)
    return np.stack([3 * np.sin(t), 3 * (1 - np.cos(t)), 0.4 * t], axis=1)


def test_setup_markers_split_the_work_into_slices():
    """A modal job can only return to Blender between steps: the solver's
    setup (about an iteration's cost: 0.65 s at 100 x 100) and the fold check
    now end a step of their own."""
    s, _ = DS.build_session(DS.normalize({"kind": "GGG", "curve": analytic_curve(), "rows": 6,
                                          "iterations": 3}))
    events = list(s.grow_steps(2))
    kinds = [e[0] for e in events]
    assert kinds == ["row", "setup", "iteration", "iteration", "iteration",
                     "row", "setup", "iteration", "iteration", "iteration", "check"]
    recs = list(s.optimize_steps(2, tolerance=0.0, rtol=0.0, setup_marker=True))
    assert recs[0] is None and all(isinstance(r, dict) for r in recs[1:]) and len(recs) == 3
    assert all(r is not None for r in s.optimize_steps(2, tolerance=0.0))  # off by default


@pytest.mark.parametrize("before", [False, True])
def test_growth_closed_before_a_round_keeps_the_last_optimized_web(before):
    """Esc right after a row was propagated, before any iteration of its
    round, kept the raw row (81.9 degrees of angle error against 0.04 on an
    AGG web): growth closed there keeps the web of the last finished round;
    closed after a round's first iteration it keeps that round's best."""
    P = analytic.cylinder_ggg(4, 10, h=0.1, radius=2.0)
    s, _ = DS.build_session(DS.normalize({"kind": "GGG", "web": P, "rows": 4, "iterations": 3}))
    P0, ids0 = s.P.copy(), s.appro_ids.copy()
    g = s.grow_steps(3, before=before)
    assert next(g) == ("row", 5)
    g.close()
    np.testing.assert_array_equal(s.P, P0)
    np.testing.assert_array_equal(s.appro_ids, ids0)
    # closed at the round's setup marker: still no iteration on the new row
    g = s.grow_steps(3, before=before)
    assert next(g)[0] == "row" and next(g)[0] == "setup"
    g.close()
    np.testing.assert_array_equal(s.P, P0)
    # closed after the round's first iteration: the new row stays, optimized
    g = s.grow_steps(3, before=before)
    ev = [next(g) for _ in range(3)]
    assert [e[0] for e in ev] == ["row", "setup", "iteration"]
    g.close()
    assert s.P.shape[0] == 5
    # and the next round's raw row is dropped again, back to those 5 rows
    P5 = s.P.copy()
    g = s.grow_steps(3, before=before)
    while next(g) != ("row", 7):
        pass
    g.close()
    assert s.P.shape[0] == 6
    assert EN.evaluate(s.P, "GGG").E_c < 1e-6  # optimized, unlike a raw row
    assert not np.array_equal(s.P[:5] if not before else s.P[1:], P5)  # the round moved the rows


def test_growth_closed_at_its_stop_keeps_the_stopped_web():
    """With optimize_every > 1 the fault check can run on rows no round has
    optimized yet: closed at the "stopped" yield (Esc in that time slice),
    the generator put back the last round's web, fold included, over the
    web _stop kept."""
    P = analytic.cylinder_ggg(3, 10, h=0.1, radius=0.5)
    s, _ = DS.build_session(DS.normalize({"kind": "GGG", "web": P, "rows": 3,
                                          "approximate": "curve", "iterations": 4,
                                          "optimize-every": 3}))
    s.settings.ggg_normal = "principal"
    g = s.grow_steps(60)
    for ev in g:
        if ev[0] == "stopped":
            break
    else:
        pytest.fail("growth did not stop")
    kept = s.P.copy()
    assert f"kept the {kept.shape[0]} rows" in s.stopped
    g.close()
    np.testing.assert_array_equal(s.P, kept)


def _exact_session(iterations=0, **extra):
    """cylinder_ggg(3, 12) as a session (principal normals: exact growth)."""
    P = analytic.cylinder_ggg(3, 12, h=0.1)
    s, _ = DS.build_session(DS.normalize({"kind": "GGG", "web": P, "rows": 3,
                                          "iterations": iterations, **extra}))
    s.settings.ggg_normal = "principal"
    return s


def _faults(monkeypatch, s, results):
    """Make the session's fault checks return ``results`` in turn; returns
    the list of web sizes each check saw."""
    it, seen = iter(results), []

    def fault():
        seen.append(s.shape[0])
        return next(it)

    monkeypatch.setattr(s, "_inner_fault", fault)
    return seen


def test_a_fold_first_seen_at_the_last_check_stops_growth(monkeypatch):
    """A fold is forgiven once, unless the check that sees it is the last
    one: with only the suspect flag deciding, a fold first seen at the end
    of growth was kept and ``stopped`` stayed None."""
    s = _exact_session()
    seen = _faults(monkeypatch, s, [None, None, "the web folds over near row 8 (quad 70 is flipped)"])
    sizes = {}
    events = []
    for ev in s.grow_steps(6):
        events.append(ev)
        if ev[0] == "check":
            sizes[ev[1]] = s.P.copy()
    assert seen == [5, 7, 9]  # a check every second row and at the end
    assert events[-1][0] == "stopped" and s.stopped is not None
    assert "at 9 rows the web folds over" in s.stopped
    assert "kept the 7 rows of the last clean check" in s.stopped
    assert s.shape == (7, 12)
    np.testing.assert_array_equal(s.P, sizes[7])


def test_a_fold_forgiven_once_is_forgotten_after_a_clean_check(monkeypatch):
    """A one-off fold that the next rounds smooth out is forgiven; after a
    clean check the next one-off fold must be forgiven too. Without resetting
    the suspicion at a clean check, growth stopped at the second one-off
    fold, although no fold was ever seen at two checks in a row."""
    s = _exact_session()
    seen = _faults(monkeypatch, s, ["f", None, "f", None, None])
    events = list(s.grow_steps(10))
    assert seen == [5, 7, 9, 11, 13]
    assert s.stopped is None and all(e[0] != "stopped" for e in events)
    assert s.shape == (13, 12)


def test_inner_quads_exclude_the_last_quad_row():
    """The last quad row (m - 2) touches the last row of vertices: a fold
    there is on the boundary. With ``r < m - 1`` it counted as inner and
    stopped growth."""
    from solver.session import _inner_pairs, _inner_quads, _is_inner
    m, n = 6, 7  # quads (r, c) = divmod(q, 6); quad rows 0..4, inner rows 1..3
    last_row = np.arange(4 * 6, 5 * 6)  # 24..29
    assert not _is_inner(last_row, m, n).any()
    np.testing.assert_array_equal(_inner_quads([8, 20, 26, 27], m, n), [8, 20])
    np.testing.assert_array_equal(_inner_quads(np.arange(30), m, n),
                                  [q for q in range(30) if q // 6 in (1, 2, 3) and q % 6 in (1, 2, 3, 4)])
    np.testing.assert_array_equal(_inner_pairs([[8, 26], [20, 21], [27, 9]], m, n), [[20, 21]])


def test_growth_without_a_tolerance_runs_every_iteration():
    """Tolerance 0 means: run the full iteration count. The growth rounds'
    energy-settling stop (GROW_RTOL) stayed on, and each round stopped after
    7 of 10 iterations on this web."""
    s = _exact_session(iterations=10, tolerance=0.0)
    assert s.settings.tolerance == 0.0
    list(s.grow_steps(3))
    from collections import Counter
    assert Counter(r["rows"] for r in s.history) == {4: 10, 5: 10, 6: 10}


def test_an_optimize_round_keeps_the_best_state_not_the_last_iterate(monkeypatch):
    """However a round ends, the session takes the solver's best state
    (positions and auxiliaries). Taking the last iterate kept a state worse
    than one the round had seen (GN iterates may rise)."""
    from solver import optimize as OPT

    s = _exact_session()
    s.P = s.P + np.random.default_rng(0).normal(scale=1e-3, size=s.P.shape)
    made = []
    original = OPT.Solver.iterate

    def iterate(self, *a, **k):
        made.append(self)
        yield from original(self, *a, **k)
        # after the last record: the current state goes bad
        self.X = self.X + 0.05
        self.aux = self.aux + 0.05

    monkeypatch.setattr(OPT.Solver, "iterate", iterate)
    recs = s.optimize(3, tolerance=0.0, rtol=0.0)
    assert len(recs) == 3 and len(made) == 1
    solver = made[0]
    np.testing.assert_array_equal(s.P, solver.web)
    np.testing.assert_array_equal(s.aux, solver.best_aux)
    assert np.abs(s.P - solver._to_input(solver.X).reshape(s.P.shape)).max() > 1e-3
