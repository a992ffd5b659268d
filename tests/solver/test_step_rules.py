"""The capped-damping LM ('lmcap'), the growth experiment compared side by
side with the growth rule in bench/growth_rules.py."""
from __future__ import annotations

import numpy as np
import pytest

from solver import energy as EN
from solver import optimize as OPT
from solver import web as W
from tests import analytic as an


def start(kind, amp=0.01, seed=4):
    P = {"GGG": lambda: an.cylinder_ggg(7, 8, h=0.1), "AAG": lambda: an.catenoid_aag(7, 8, 0.08),
         "AGG": lambda: an.helicoid_agg(7, 8, 0.08)}[kind]()
    Q = P.copy()
    Q[1:-1, 1:-1] += np.random.default_rng(seed).normal(scale=amp, size=Q[1:-1, 1:-1].shape)
    m, n, _ = P.shape
    pb = OPT.Problem(kind, m, n, W.reference_length(P[0]), appro_ids=np.arange(n),
                     appro_pos=P[0].copy())
    return pb, Q


@pytest.mark.parametrize("kind", ["GGG", "AGG", "AAG"])
def test_capped_lm_keeps_its_damping_below_the_growth_damping(kind):
    pb, Q = start(kind, amp=0.002)
    s = OPT.Solver(pb, Q, rule="lmcap")
    E0 = EN.evaluate(Q, kind).E_c
    res = s.run(iterations=15, tolerance=0, rtol=0)
    assert res.nit == 15
    assert all(0 < h["damping"] <= s.mu_pos * (1 + 1e-12) for h in res.history)
    assert all(h["step"] <= s.max_step * (1 + 1e-12) for h in res.history)
    # from noise of 2.5 % of the edge it converges like
    # an LM: every step accepted, E_c down by orders of magnitude, and the
    # damping falls below its cap
    assert all(h["accepted"] for h in res.history)
    assert EN.evaluate(res.web, kind).E_c < 1e-3 * E0
    assert res.history[-1]["damping"] < 0.5 * s.mu_pos


def test_capped_lm_takes_the_capped_step_when_nothing_lowers_the_energy():
    """At the cap a step that raises the energy is taken anyway (bounded), as
    the growth rule does, instead of raising the damping further; the run
    then hands back the best state seen."""
    pb, Q = start("GGG", amp=0.02, seed=0)
    s = OPT.Solver(pb, Q, rule="lmcap")
    E0 = s._E["total"]
    X0 = s.X.copy()
    rec = s.step()
    assert not rec["accepted"]  # this first step raises the energy ...
    assert rec["damping"] == pytest.approx(s.mu_pos, rel=1e-12, abs=0)  # ... at the cap
    assert rec["E_total"] > E0
    assert 0 < rec["step"] <= s.max_step * (1 + 1e-12)
    assert np.abs(s.X - X0).max() > 0  # and is taken
    res = s.run(iterations=6, tolerance=0, rtol=0)
    tot = [h["E_total"] for h in res.history]
    assert min(tot) < E0  # later steps go below the start
    assert s._E["total"] == pytest.approx(min([E0, rec["E_total"]] + tot), rel=1e-12, abs=0)  # best kept
    assert np.isfinite(res.web).all()


def test_unknown_rule_is_refused():
    pb, Q = start("GGG")
    with pytest.raises(ValueError, match="lmcap"):
        OPT.Solver(pb, Q, rule="newton")


@pytest.mark.parametrize("rule", ["gn", "lm", "lmcap"])
def test_history_fairness_is_the_webs_fairness(rule):
    """Each record's E_fair_per_vertex (from the energy's own fairness rows)
    equals energy.fairness_per_vertex of the web at that iteration, in input
    units, whatever the scale and offset of the input."""
    pb, Q = start("AAG", amp=0.002)
    Q = 7.0 * Q + np.array([1.0, -2.0, 3.0])
    pb.appro_pos = Q[0].copy()
    pb.L = W.reference_length(Q[0])
    s = OPT.Solver(pb, Q, rule=rule)
    for _ in range(3):
        rec = s.step()
        P = s._to_input(s.X).reshape(Q.shape)
        assert rec["E_fair_per_vertex"] == pytest.approx(EN.fairness_per_vertex(P), rel=1e-10, abs=0)


def test_lm_scaling_is_the_running_maximum_of_the_diagonals():
    """The LM's Marquardt scaling per position dof is the largest diagonal
    of J^T J over the states it assembled at (the first iteration's own
    state, then each iteration's previous one), linear terms included."""
    from solver import schur

    pb, Q = start("GGG", amp=0.004, seed=2)
    s = OPT.Solver(pb, Q, rule="lm")
    states = []
    for _ in range(4):
        states.append((s.X.copy(), s.aux.copy()))
        rec = s.step()
        assert rec["accepted"]  # one assembly per iteration, at the state before it
    N3 = 3 * pb.m * pb.n
    seen = {0, 1, 2}  # iteration 1 uses state 0; iteration k > 1 the state k - 2
    want = np.max([np.bincount(s.dof_local.ravel(),
                               weights=schur.diagonals(*states[k], s.lay, s._plan)[0].ravel(),
                               minlength=N3) for k in seen], axis=0) + s._H_lin_diag
    want = np.maximum(want, OPT.SCALE_FLOOR * want.max())
    np.testing.assert_allclose(s.scale_pos, want, rtol=1e-12)
