"""solver.optimize: the global Gauss-Newton / Levenberg-Marquardt solver.

Checks against the spec (issue 2, "Optimization"): the gradient and the
Schur-reduced step against the dense full system and finite differences,
monotone LM, exact webs staying put, perturbed exact webs recovering, polish
of the paper's webs, unit independence of the whole optimizer, stopping
rules, resuming, and breakdown safety.
"""
from pathlib import Path

import numpy as np
import pytest

from solver import energy as EN
from solver import objio
from solver import optimize as OPT
from solver import web as W
from tests import analytic as an

ROOT = Path(__file__).resolve().parents[2]
from tests.refdata import ref  # noqa: E402



def problem(P, kind="GGG", weights=None, appro="row0", targets=None, guide=None):
    m, n, _ = P.shape
    ids = {"row0": np.arange(n), "strip": np.arange(2 * n), "none": np.zeros(0, int)}[appro]
    tids, tpos = (np.zeros(0, int), np.zeros((0, 3))) if targets is None else targets
    return OPT.Problem(kind, m, n, W.reference_length(P[0]), weights or OPT.Weights(),
                       ids, P.reshape(-1, 3)[ids].copy(), tids, tpos, guide)


def perturbed(P, amp, seed=0):
    """Noise of size amp on the interior vertices."""
    Q = P.copy()
    rng = np.random.default_rng(seed)
    Q[1:-1, 1:-1] += rng.normal(scale=amp, size=Q[1:-1, 1:-1].shape)
    return Q


def web_of(kind, m=7, n=8):
    """A closed-form web of each kind (h chosen so that it is well resolved)."""
    if kind == "GGG":
        return an.cylinder_ggg(m, n, h=0.1)
    if kind == "AAG":
        return an.catenoid_aag(m, n, 0.08)
    return an.helicoid_agg(m, n, 0.08)


def guided_problem(P, kind):
    """Approximation of row 0, a target on an interior vertex, and a guide
    along column 0 (offset a little, densified and extended past the last
    row so that the feet are inside segments)."""
    m, n, _ = P.shape
    col = P[:, 0]
    ext = np.concatenate([col, [2 * col[-1] - col[-2]]])
    t = np.linspace(0, len(ext) - 1, 4 * len(ext))
    G = np.stack([np.interp(t, np.arange(len(ext)), ext[:, j]) for j in range(3)], axis=1)
    G = G + np.array([0.003, -0.002, 0.004])
    tgt = (np.array([2 * n + 3]), P.reshape(-1, 3)[[2 * n + 3]] + np.array([0.01, 0.0, -0.01]))
    return problem(P, kind, targets=tgt, guide=OPT.Guide(G, 0))


def test_guide_energy_is_eq_18_on_every_later_row():
    """E_guide against a brute-force foot point on the guide polyline, for
    rows 1..m-1 of the guided column (row 0 is the linear pull to the
    guide's first point): 3 λ_guide |p - foot|^2 each, in the solver's units
    (paper Eq. 18; the dense-system test takes its reference from the
    solver's own guide terms, so a wrong weight or a skipped row passed)."""
    P = web_of("GGG")
    m, n, _ = P.shape
    pb = guided_problem(P, "GGG")
    s = OPT.Solver(pb, P, rule="gn")
    assert np.array_equal(s.guide_ids, np.arange(1, m) * n)
    G = s._to_internal(pb.guide.points)
    X = s._to_internal(P.reshape(-1, 3))
    total = 0.0
    for r in range(1, m):
        p = X[r * n]
        best = np.inf
        for a, b in zip(G[:-1], G[1:]):
            t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
            best = min(best, float(np.sum((p - (a + t * (b - a))) ** 2)))
        total += best
    w = pb.weights.guide * OPT.PAPER_EDGE ** 2
    assert s._E["E_guide"] == pytest.approx(3 * w * total, rel=1e-10, abs=0)
    assert total > 0


def test_min_iterations_is_a_count():
    """rtol stops a run only once min_iterations iterations have run."""
    P = perturbed(web_of("GGG"), 1e-3)
    s = OPT.Solver(problem(P), P, rule="gn")
    assert len(list(s.iterate(10, tolerance=0, rtol=1.0, min_iterations=3))) == 3


# --------------------------------------------------------------------------- dense reference


def dense_parts(s):
    """The residuals r and Jacobians J over [positions, auxiliaries] of a
    Solver's current state, per energy part ("E_c", "E_lin", "E_guide"),
    built from energy.residuals, the linear rows and the guide terms, so that
    each part = |r|^2 and the GN system is (J^T J + D) h = -J^T r."""
    lay = s.lay
    K, A, R = lay.K, lay.n_aux, lay.n_res
    N = s.problem.m * s.problem.n
    r, Jp, Ja = EN.residuals(s.X, s.aux, lay)
    nvar = 3 * N + K * A
    Jc = np.zeros((K, R, nvar))
    for slot in range(7):
        for d in range(3):
            np.add.at(Jc, (np.arange(K), slice(None), 3 * lay.S[:, slot] + d), Jp[:, :, slot, d])
    for a in range(A):
        Jc[np.arange(K), :, 3 * N + np.arange(K) * A + a] = Ja[:, :, a]
    parts = {"E_c": (r.ravel(), Jc.reshape(K * R, nvar))}
    Al = s.A_lin.toarray() * s.sw_lin[:, None]
    rl = Al @ s.X - s.Y_lin * s.sw_lin[:, None]  # (L, 3)
    Jl = np.zeros((3, Al.shape[0], nvar))
    for d in range(3):
        Jl[d][:, d:3 * N:3] = Al
    parts["E_lin"] = (rl.T.ravel(), Jl.reshape(-1, nvar))
    if s.guide_ids.size:
        rg, Jg = s._guide_terms(s.X)
        Jgd = np.zeros((3 * len(s.guide_ids), nvar))
        for q, v in enumerate(s.guide_ids):
            Jgd[3 * q:3 * q + 3, 3 * v:3 * v + 3] = Jg[q]
        parts["E_guide"] = (rg.ravel(), Jgd)
    return parts, N, K, A


@pytest.mark.parametrize("kind", ["GGG", "AGG", "AAG"])
def test_gradient_and_step_match_dense_system(kind):
    P = perturbed(web_of(kind), 0.004, seed=1)
    s = OPT.Solver(guided_problem(P, kind), P, rule="gn")
    s.aux = s.aux + np.random.default_rng(2).normal(scale=1e-2, size=s.aux.shape)
    s._E = s._energy(s.X, s.aux)
    parts, N, K, A = dense_parts(s)
    E = s._energy(s.X, s.aux)
    assert set(parts) == {"E_c", "E_lin", "E_guide"}
    rng = np.random.default_rng(3)
    dX, dA = rng.normal(size=s.X.shape), rng.normal(size=s.aux.shape)
    dv = np.concatenate([dX.ravel(), dA.ravel()])
    eps = 1e-6
    Ep = s._energy(s.X + eps * dX, s.aux + eps * dA)
    Em = s._energy(s.X - eps * dX, s.aux - eps * dA)
    for name, (r, J) in parts.items():
        # each part's residuals give the solver's value of that part
        assert E[name] > 0
        assert float(r @ r) == pytest.approx(E[name], rel=1e-10, abs=0)
        # and each part's Jacobian its directional derivative (central differences)
        fd = (Ep[name] - Em[name]) / (2 * eps)
        assert 2 * float(r @ (J @ dv)) == pytest.approx(fd, rel=1e-5, abs=1e-9 * abs(E[name]))
    r = np.concatenate([p[0] for p in parts.values()])
    J = np.concatenate([p[1] for p in parts.values()])
    assert float(r @ r) == pytest.approx(E["total"], rel=1e-10, abs=0)

    data, rhs, zg, gp, ga = s._assemble(0.0, 0.0)
    g = J.T @ r  # gradient of total / 2
    np.testing.assert_allclose(gp, g[:3 * N], rtol=1e-8, atol=1e-12 * np.abs(g).max())
    np.testing.assert_allclose(ga.ravel(), g[3 * N:], rtol=1e-8, atol=1e-12 * np.abs(g).max())
    fd = (Ep["total"] - Em["total"]) / (2 * eps)
    assert fd == pytest.approx(2 * (gp @ dX.ravel() + float(np.sum(ga * dA))), rel=1e-5)

    # the Schur-reduced damped step equals the dense damped GN step
    for mu_p, mu_a in ((1e-6, 1e-6), (3e-4, 1e-8)):
        dp, da, _, _ = s._solve_step(mu_p, mu_a)
        H = J.T @ J
        H[np.arange(3 * N), np.arange(3 * N)] += mu_p
        H[np.arange(3 * N, H.shape[0]), np.arange(3 * N, H.shape[0])] += mu_a
        h = np.linalg.solve(H, -g)
        scale = np.abs(h).max()
        np.testing.assert_allclose(dp.ravel(), h[:3 * N], rtol=0, atol=1e-7 * scale)
        np.testing.assert_allclose(da.ravel(), h[3 * N:], rtol=0, atol=1e-7 * scale)

    # the LM's Marquardt scaling is the diagonal of J^T J over the positions
    # (all terms), and one value, the largest auxiliary diagonal, for the auxiliaries
    JtJd = np.einsum("ij,ij->j", J, J)
    lin = s._linearization()
    np.testing.assert_allclose(s.scale_pos, JtJd[:3 * N], rtol=1e-10, atol=1e-12 * JtJd.max())
    assert s.scale_aux == pytest.approx(JtJd[3 * N:].max(), rel=1e-10, abs=0)
    # per-dof position damping, and a second right-hand side solved with the
    # same factor (the geodesic acceleration): the dense damped solve with the
    # E_c rows' residuals replaced by v (the linear and guide rows by zero)
    mu_p = 1e-5 * rng.uniform(0.5, 2.0, 3 * N)
    mu_a = 1e-7
    s._solve_step(mu_p, mu_a)
    v = rng.normal(size=lin.r.shape)
    xp, xa = s._solve_again(v, lin, mu_a)
    H = J.T @ J + np.diag(np.concatenate([mu_p, np.full(K * A, mu_a)]))
    x = np.linalg.solve(H, -parts["E_c"][1].T @ v.ravel())
    scale = np.abs(x).max()
    np.testing.assert_allclose(xp.ravel(), x[:3 * N], rtol=0, atol=1e-7 * scale)
    np.testing.assert_allclose(xa.ravel(), x[3 * N:], rtol=0, atol=1e-7 * scale)


# --------------------------------------------------------------------------- step rules


@pytest.mark.parametrize("kind", ["GGG", "AGG", "AAG"])
@pytest.mark.parametrize("rule", ["gn", "lm"])
def test_steps_are_finite(kind, rule):
    P = perturbed(web_of(kind), 0.01, seed=4)
    s = OPT.Solver(problem(P, kind), P, rule=rule)
    for _ in range(5):
        rec = s.step()
        assert all(np.isfinite(rec[k]) for k in ("E_c", "E_total", "E_fair_per_vertex", "damping", "step"))
        assert np.isfinite(s.X).all() and np.isfinite(s.aux).all()
    assert np.isfinite(s.web).all()


@pytest.mark.parametrize("kind", ["GGG", "AGG", "AAG"])
def test_lm_never_increases_the_total(kind):
    P = perturbed(web_of(kind), 0.01, seed=5)
    s = OPT.Solver(problem(P, kind), P, rule="lm")
    E0 = s._E["total"]
    res = s.run(iterations=12, tolerance=0, rtol=0)
    tot = [E0] + [h["E_total"] for h in res.history]
    acc = [h["accepted"] for h in res.history]
    assert any(acc)
    for k, h in enumerate(res.history):
        assert h["E_total"] <= tot[k] * (1 + 1e-12)
        if h["accepted"]:
            assert h["E_total"] < tot[k]
    assert res.history[-1]["E_total"] < 0.01 * E0
    # the returned state is the last accepted one and it is the best one
    assert s._energy(s.X, s.aux)["total"] == pytest.approx(min(tot), rel=1e-12, abs=0)


def test_gn_returns_best_state_seen():
    """GN iterates may rise; run() hands back the best state seen."""
    P = perturbed(an.cylinder_ggg(7, 8), 0.01, seed=6)
    s = OPT.Solver(problem(P), P, rule="gn")
    E0 = s._E["total"]
    res = s.run(iterations=8, tolerance=0, rtol=0)
    best = min([E0] + [h["E_total"] for h in res.history])
    assert s._energy(s.X, s.aux)["total"] == pytest.approx(best, rel=1e-9, abs=0)
    np.testing.assert_allclose(res.web.reshape(-1, 3), s._to_input(s.X), rtol=0, atol=1e-14)


# --------------------------------------------------------------------------- exact webs


@pytest.mark.parametrize("rule", ["gn", "lm"])
def test_exact_cylinder_stays_put_without_fairness(rule):
    """The cylinder web is an exact GGG web and holds row 0 exactly: with
    E_c = 0 and the approximation residual 0 the gradient vanishes, so the
    optimizer must not move it. (Fairness is switched off: the helices have
    nonzero second differences, so fairness would legitimately move it.)"""
    P = an.cylinder_ggg(7, 8, h=0.1)
    s = OPT.Solver(problem(P, weights=OPT.Weights(fair=0.0)), P, rule=rule)
    res = s.run(iterations=5, tolerance=0)
    assert res.E_c <= 1e-20
    assert np.abs(res.web - P).max() <= 1e-8 * W.bbd(P)
    assert EN.evaluate(res.web, "GGG").E_c <= 1e-20


def test_exact_cylinder_with_fairness_lm_stays_accurate():
    """With the default weights LM trades a little E_c for fairness, but it
    never raises the total and E_c stays tiny."""
    P = an.cylinder_ggg(7, 8, h=0.1)
    s = OPT.Solver(problem(P), P, rule="lm")
    E0 = s._E
    assert E0["E_c"] <= 1e-20
    res = s.run(iterations=5, tolerance=0)
    assert s._E["total"] <= E0["total"]
    assert EN.evaluate(res.web, "GGG").E_c <= 1e-7
    assert np.abs(res.web[0] - P[0]).max() <= 1e-2 * W.reference_length(P[0])


def test_perturbed_cylinder_recovers_with_lm():
    """Noise of 1e-3 h on the interior: LM restores an exact GGG web
    (E_c < 1e-10) within 20 iterations. λ_fair = 0, because the exact web
    is not a minimizer of fairness (see above)."""
    h = 0.1
    P = an.cylinder_ggg(8, 9, h=h)
    Q = perturbed(P, 1e-3 * h, seed=7)
    assert EN.evaluate(Q, "GGG").E_c > 1e-6
    s = OPT.Solver(problem(Q, weights=OPT.Weights(fair=0.0)), Q, rule="lm")
    res = s.run(iterations=20, tolerance=1e-10)
    assert res.nit <= 20
    assert res.E_c < 1e-10 and res.converged and res.status == "tolerance"
    assert EN.evaluate(res.web, "GGG").E_c < 1e-10
    # it stays near the cylinder (moves of the order of the noise)
    assert np.abs(res.web - P).max() < 20 * 1e-3 * h


@pytest.mark.parametrize("kind", ["AGG", "AAG"])
def test_perturbed_closed_form_web_improves(kind):
    P = web_of(kind, 8, 9)
    Q = perturbed(P, 1e-3 * 0.08, seed=8)
    e_exact = EN.evaluate(P, kind).E_c
    e_pert = EN.evaluate(Q, kind).E_c
    assert e_pert > 100 * e_exact
    s = OPT.Solver(problem(Q, kind, weights=OPT.Weights(fair=0.0)), Q, rule="lm")
    res = s.run(iterations=20, tolerance=0)
    assert EN.evaluate(res.web, kind).E_c < 2 * e_exact


# --------------------------------------------------------------------------- the paper's webs


_polished = {}


def polished(name, iterations=10, accelerate=True, rtol=0.0):
    """LM polish of the paper's web ``name`` (strip approximation, paper
    weights): (start evaluation, result, solver, start total). Cached: the
    AAG runs serve several tests."""
    key = (name, iterations, accelerate, rtol)
    if key not in _polished:
        P, _ = objio.read_web_obj(ref(f"{name}.obj"), cols=36)
        s = OPT.Solver(problem(P, name, appro="strip"), P, rule="lm")
        s.accelerate = accelerate
        E0 = s._E["total"]
        res = s.run(iterations=iterations, tolerance=0, rtol=rtol)
        _polished[key] = (EN.evaluate(P, name), res, s, E0)
    return _polished[key]


#: How far fairness (E_fair/|V|) may rise in 10 polish iterations. GGG.obj is
#: far from fair for this energy and gets fairer; AAG.obj (made with the
#: paper's A/G weight 0.01) sits at another trade-off: the optimum of this
#: energy (A/G weight 1, both strip rows held) has E_fair/|V| 4.5e-5, 1.66 x
#: the start, and 10 iterations are at 1.21 x.
FAIR_RISE = {"GGG": 1.10, "AAG": 1.35}


@pytest.mark.parametrize("name", ["GGG", "AAG"])
def test_polish_reference_web(name):
    """10 LM iterations on the paper's finished web: every step accepted and
    lowering the total, E_c well below the paper's (GGG.obj 3.1e-7 -> 1.7e-8,
    AAG.obj 4.9e-5 -> 1.1e-5 at the commit of this test; without geodesic
    acceleration AAG.obj reached only 3.1e-5)."""
    ev0, res, _, E0 = polished(name)
    assert res.nit == 10
    ev = EN.evaluate(res.web, name)
    assert np.isfinite(res.web).all()
    tot = [E0] + [h["E_total"] for h in res.history]
    assert all(h["accepted"] for h in res.history)
    assert all(b < a for a, b in zip(tot, tot[1:]))
    assert ev.E_fair_per_vertex <= FAIR_RISE[name] * ev0.E_fair_per_vertex
    assert ev.E_c <= 0.3 * ev0.E_c, (ev0.E_c, ev.E_c)


def test_polish_aag_gets_near_the_optimum_of_its_energy():
    """What limits the AAG polish is the way to the optimum, not the energy:
    the optimum of the same energy (strip held with weight 1) has E_c 4.8e-6,
    but reaching it moves the far rows by up to 14 edge lengths. Plain LM
    crawls there (rejected steps below mu ~ 3e-6: 10 iterations at 3.1 x the
    optimal total, 486 iterations to converge); with geodesic acceleration
    10 iterations are at 1.55 x and the optimum is reached in about 45."""
    _, res10, _, _ = polished("AAG")
    _, res, s, _ = polished("AAG", iterations=150, rtol=1e-6)
    assert res.status == "rtol" and res.nit <= 80
    assert all(h["accepted"] for h in res.history)
    opt_total = s._E["total"]
    opt_Ec = EN.evaluate(res.web, "AAG").E_c
    assert opt_Ec <= 1e-5
    assert res10.history[-1]["E_total"] <= 1.8 * opt_total
    assert EN.evaluate(res10.web, "AAG").E_c <= 3.0 * opt_Ec
    # the optimum lies far from the paper's web (why the way there is long)
    P, _ = objio.read_web_obj(ref("AAG.obj"), cols=36)
    move = np.linalg.norm(res.web - P, axis=2).max() / W.reference_length(P[0])
    assert move > 5.0


def test_polish_aag_without_acceleration_stays_far_from_the_optimum():
    """The control of the test above: the same LM without geodesic
    acceleration (Madsen-Nielsen damping on the Marquardt scaling only) ends
    10 iterations at more than twice the optimal total."""
    _, res, _, _ = polished("AAG", accelerate=False)
    _, res_opt, s, _ = polished("AAG", iterations=150, rtol=1e-6)
    assert res.history[-1]["E_total"] > 2.0 * s._E["total"]


# --------------------------------------------------------------------------- units


@pytest.mark.parametrize("rule", ["gn", "lm"])
def test_optimizer_is_scale_invariant(rule):
    """Scaling (and moving) the input by 10 gives the same history and the
    output scaled by 10."""
    P = perturbed(an.cylinder_ggg(8, 9, h=0.1), 1e-3, seed=9)
    off = np.array([3.0, -2.0, 5.0])
    runs = []
    for sc in (1.0, 10.0):
        R = sc * P + off
        tgt = (np.array([40]), R.reshape(-1, 3)[[40]] + sc * 0.01)
        s = OPT.Solver(problem(R, targets=tgt), R, rule=rule)
        res = s.run(iterations=6, tolerance=0, rtol=0)
        runs.append(res)
    a, b = runs
    assert a.nit == b.nit == 6
    for key in ("E_c", "E_total"):
        ha = np.array([h[key] for h in a.history])
        hb = np.array([h[key] for h in b.history])
        np.testing.assert_allclose(hb, ha, rtol=1e-6)
    fa = np.array([h["E_fair_per_vertex"] for h in a.history])
    fb = np.array([h["E_fair_per_vertex"] for h in b.history])
    np.testing.assert_allclose(fb, 100 * fa, rtol=1e-6)
    np.testing.assert_allclose(b.web, 10 * (a.web - off) + off, rtol=0, atol=1e-8 * W.bbd(b.web))
    assert b.E_c == pytest.approx(a.E_c, rel=1e-6, abs=0)


# --------------------------------------------------------------------------- stopping rules


def test_run_stops_on_tolerance():
    P = perturbed(an.cylinder_ggg(7, 8, h=0.1), 1e-3, seed=10)
    tol = 1e-7
    s = OPT.Solver(problem(P, weights=OPT.Weights(fair=0.0)), P, rule="lm")
    assert s._E["E_c"] > tol
    res = s.run(iterations=30, tolerance=tol)
    assert res.status == "tolerance" and res.converged
    Ec = [h["E_c"] for h in res.history]
    assert Ec[-1] <= tol and all(e > tol for e in Ec[:-1])
    assert res.E_c <= tol and res.nit == len(Ec) < 30


def test_run_does_nothing_when_already_converged():
    P = an.cylinder_ggg(7, 8, h=0.1)
    s = OPT.Solver(problem(P), P, rule="lm")
    res = s.run(iterations=10, tolerance=1e-5)
    assert res.nit == 0 and res.status == "tolerance" and res.converged
    np.testing.assert_allclose(res.web, P, rtol=0, atol=1e-14)


@pytest.mark.parametrize("rule", ["gn", "lm"])
def test_run_respects_iterations_and_resumes(rule):
    P = perturbed(an.cylinder_ggg(7, 8, h=0.1), 1e-2, seed=11)
    s = OPT.Solver(problem(P), P, rule=rule)
    res = s.run(iterations=3, tolerance=0, rtol=0)
    assert res.nit == 3 and len(res.history) == 3 and res.status == "max_iterations"
    assert not res.converged
    res2 = s.run(iterations=2, tolerance=0, rtol=0)
    assert res2.nit == 2 and [h["iteration"] for h in res2.history] == [4, 5]
    assert len(s.history) == 5
    for h in s.history:
        assert set(h) >= {"E_c", "E_total", "E_fair_per_vertex", "damping"}


def test_run_callback_stops():
    P = perturbed(an.cylinder_ggg(7, 8, h=0.1), 1e-2, seed=12)
    s = OPT.Solver(problem(P), P, rule="lm")
    seen = []
    res = s.run(iterations=10, tolerance=0, rtol=0, callback=lambda rec: seen.append(rec) or len(seen) == 2)
    assert res.status == "callback" and res.nit == 2


def test_zero_iterations():
    P = perturbed(an.cylinder_ggg(7, 8, h=0.1), 1e-2, seed=13)
    s = OPT.Solver(problem(P), P, rule="lm")
    res = s.run(iterations=0, tolerance=0)
    assert res.nit == 0 and res.history == []
    np.testing.assert_allclose(res.web, P, rtol=0, atol=1e-14)


def test_bad_arguments():
    P = an.cylinder_ggg(7, 8, h=0.1)
    with pytest.raises(ValueError):
        OPT.Solver(problem(P), P[:6], rule="lm")
    with pytest.raises(ValueError):
        OPT.Solver(problem(P), P, rule="newton")


# --------------------------------------------------------------------------- breakdown


def degenerate(kind):
    """A web whose interior vertex (3, 3) has its two V neighbours coincident
    (the V chord is zero)."""
    P = web_of(kind, 7, 8).copy()
    P[3, 2] = P[3, 4]
    return P


def check_no_nan(res):
    assert np.isfinite(res.web).all()
    assert np.isfinite(res.aux).all()
    assert np.isfinite(res.E_c)
    for h in res.history:
        assert np.isfinite(h["E_c"]) and np.isfinite(h["E_total"])
    assert isinstance(res.message, str) and res.message


@pytest.mark.parametrize("kind", ["GGG", "AGG", "AAG"])
def test_breakdown_safety_gn(kind):
    P = degenerate(kind)
    s = OPT.Solver(problem(P, kind), P, rule="gn")
    check_no_nan(s.run(iterations=5, tolerance=0))


def test_breakdown_safety_lm():
    """(Failed before 28d2c17: the first LM damping estimate assembled with
    mu_aux = 0 outside the LinAlgError guard, and the Cholesky of the
    degenerate vertex's aux block escaped run().)"""
    for kind in ("GGG", "AGG", "AAG"):
        P = degenerate(kind)
        s = OPT.Solver(problem(P, kind), P, rule="lm")
        check_no_nan(s.run(iterations=5, tolerance=0))


@pytest.mark.parametrize("rule", ["gn", "lm"])
def test_breakdown_safety_vertex_on_its_neighbour(rule):
    """A vertex on its own V neighbour (a zero edge)."""
    P = an.cylinder_ggg(7, 8, h=0.1)
    P[3, 3] = P[3, 4]
    s = OPT.Solver(problem(P), P, rule=rule)
    res = s.run(iterations=5, tolerance=0)
    check_no_nan(res)


def test_a_singular_solve_is_explained_not_quoted_from_lapack(monkeypatch):
    """The GN rule's breakdown message quoted LAPACK ('628-th leading minor
    of the array is not positive definite'), which tells a user nothing."""
    P = an.cylinder_ggg(7, 8, h=0.1)
    s = OPT.Solver(problem(P), P, rule="gn")

    def singular(*a, **k):
        raise np.linalg.LinAlgError("628-th leading minor of the array is not positive definite")
    monkeypatch.setattr(s, "_solve_step", singular)
    res = s.run(iterations=3, tolerance=0)
    assert res.status == "breakdown" and "leading minor" not in res.message
    assert res.message.startswith("the linear system became singular") and "λ weights" in res.message
    assert np.allclose(res.web, P, rtol=0, atol=1e-12)  # the best state: where it started


def test_angle_energy_baseline_lowers_E_angle_and_keeps_exact_webs():
    """Sauer's E_angle (Eq. 23): no auxiliaries; exact on the cylinder web,
    and a perturbed web is driven back towards equal opposite angles."""
    P = an.cylinder_ggg(7, 8, h=0.1)
    m, n, _ = P.shape
    lay = EN.layout("GGG", m, n)
    assert np.abs(EN.angle_residuals(P.reshape(-1, 3), lay, False)).max() < 1e-12
    rng = np.random.default_rng(3)
    Q = P + 1e-3 * rng.normal(size=P.shape)
    pb = OPT.Problem("GGG", m, n, W.reference_length(Q[0]), weights=OPT.Weights(fair=0.0),
                     appro_ids=np.arange(n), appro_pos=Q[0].copy())
    s = OPT.Solver(pb, Q, rule="lm", energy="angle")
    e0 = s._E["E_c"]
    res = s.run(10, tolerance=0)
    assert np.isfinite(res.web).all()
    assert res.E_c < 1e-3 * e0
    assert s.aux.shape == (lay.K, 0)
