"""solver.iso: isometric editing of GGG webs (paper Eq. 24) and Polish.

E_iso's residuals and Jacobian, its per-face reference (P10), an isometric
drag of an exact GGG web (cylinder_ggg) to a reachable target (the same web
bent to a smaller radius) keeping every quad's diagonal frame within 1e-4 of
its start, tighter for a larger isometry weight, and Polish back to E_c <= 1e-5.
"""
import numpy as np
import pytest

from solver import InputError, Settings, WebSession, Weights, evaluate
from solver import drag as DR
from solver import iso as ISO
from solver import optimize as OPT
from solver import web as W
from tests import analytic as an

M, N, H = 11, 11, 0.1


def bent(radius):
    """cylinder_ggg(M, N, H, 1) bent isometrically onto a cylinder of another
    radius, translated so that the generator s = 0 stays put."""
    q = an._lattice(M, N, np.multiply(H, an._CYL_A), np.multiply(H, an._CYL_B))
    s, z = q[..., 0], q[..., 1]
    return np.stack([radius * np.cos(s / radius) + 1.0 - radius, radius * np.sin(s / radius), z], -1)


def test_bent_web_is_nearly_isometric_and_exact():
    """Bending keeps arc lengths, not chords: the bent web is an exact GGG web
    whose quad diagonals differ from the start by O(h^2) (here < 1e-3), so an
    isometric drag towards it can get close but need not reach it."""
    P, Q = an.cylinder_ggg(M, N, H), bent(0.8)
    np.testing.assert_allclose(bent(1.0), P, atol=1e-15)
    assert max(ISO.iso_deviation(Q, P).values()) < 1e-3
    assert evaluate(Q, "GGG").E_c < 1e-20


def test_residual_jacobian_by_finite_differences():
    rng = np.random.default_rng(1)
    X = an.sphere_ggg(5, 6).reshape(-1, 3) + rng.normal(scale=0.01, size=(30, 3))
    q = W.quad_faces(5, 6)
    ref = ISO.diagonal_frame(an.sphere_ggg(5, 6), q)
    r, J = ISO.iso_residuals(X, q, ref)
    eps = 1e-7
    for f in (0, 7, 19):
        for a in range(4):
            for k in range(3):
                Xp, Xm = X.copy(), X.copy()
                Xp[q[f, a], k] += eps
                Xm[q[f, a], k] -= eps
                fd = (ISO.iso_residuals(Xp, q, ref, False)[f] - ISO.iso_residuals(Xm, q, ref, False)[f]) / (2 * eps)
                np.testing.assert_allclose(J[f, :, a, k], fd, atol=1e-7)


def test_quad_blocks_are_the_gauss_newton_blocks():
    """The assembly's closed form: QUAD_BLOCK expands each quad's 27 numbers
    to w J^T J (12 x 12) of the finite-difference-checked Jacobian above, and
    the gradient is w J^T r; the assembled system matches a scatter of the
    dense blocks, and the linearization's Marquardt diagonal is J^T J's."""
    rng = np.random.default_rng(4)
    X = an.sphere_ggg(5, 6).reshape(-1, 3) + rng.normal(scale=0.01, size=(30, 3))
    q = W.quad_faces(5, 6)
    ref = ISO.diagonal_frame(an.sphere_ggg(5, 6), q)
    r, J = ISO.iso_residuals(X, q, ref)
    J = J.reshape(-1, 3, 12)
    w = 1.7
    H = w * np.einsum("qri,qrj->qij", J, J)
    parts, g = ISO.quad_block_parts(X, q, ref, w)
    got = np.einsum("ep,qp->qe", ISO.QUAD_BLOCK, parts).reshape(-1, 12, 12)
    np.testing.assert_allclose(got, H, rtol=0, atol=1e-14 * np.abs(H).max())
    np.testing.assert_allclose(g, w * np.einsum("qri,qr->qi", J, r), rtol=0, atol=1e-15)
    # through a solver: its storage against the dense blocks' scatter
    P = an.sphere_ggg(5, 6) + rng.normal(scale=0.01, size=(5, 6, 3))
    pb = OPT.Problem("GGG", 5, 6, 0.1, appro_ids=np.arange(6), appro_pos=P[0])
    s = ISO.IsoSolver(pb, an.sphere_ggg(5, 6), w_iso=w, rule="lm")
    s.X = s._to_internal(P.reshape(-1, 3))
    data, rhs, *_ = s._assemble(0.0, 0.0)
    r, J, _ = s._residuals(s.X, s.aux)
    J = J.reshape(-1, 3, 12)
    Hq = np.einsum("qri,qrj->qij", J, J)
    idx = s.sys.block_index(np.repeat(q[:, :, None], 4, axis=2), np.repeat(q[:, None, :], 4, axis=1))
    dense = np.bincount(idx.transpose(0, 1, 3, 2, 4).ravel(), weights=Hq.ravel(),
                        minlength=s.sys.size + 1)[:s.sys.size]
    np.testing.assert_allclose(data[:s.sys.size] - s.data_lin[:s.sys.size], dense, rtol=0,
                               atol=1e-13 * np.abs(dense).max())
    # the Marquardt diagonal without the Jacobian (no acceleration) is the
    # one the Jacobian gives
    scales = []
    for accelerate in (True, False):
        t = ISO.IsoSolver(pb, an.sphere_ggg(5, 6), w_iso=w, rule="lm")
        t.X = s.X.copy()
        t._E = t._energy(t.X, t.aux)
        t.accelerate = accelerate
        lin = t._linearization()
        np.testing.assert_allclose(lin.r, r, rtol=0, atol=1e-15)
        scales.append(t.scale_pos)
    np.testing.assert_allclose(scales[1], scales[0], rtol=1e-13, atol=0)


def test_reference_is_per_face():
    """P10: the reference code uses face 0's dot product for every face; here
    each face keeps its own, so a web whose faces differ starts at E_iso = 0."""
    P = an.sphere_ggg(6, 7, h=0.15)
    q = W.quad_faces(6, 7)
    D = ISO.diagonal_frame(P, q)[2]
    assert np.ptp(D) > 1e-3 * np.abs(D).max()
    pb = OPT.Problem("GGG", 6, 7, W.reference_length(P[0]))
    s = ISO.IsoSolver(pb, P)
    assert s._E["E_iso"] < 1e-28
    assert s.ref[2].shape == (q.shape[0],)


def isometric_drag(w_iso):
    P = an.cylinder_ggg(M, N, H)
    s = WebSession(P, Settings(kind="GGG", weights=Weights(fair=2e-3)), np.arange(N), P[0].copy())
    centre, v = (M // 2) * N + N // 2, (M - 2) * N + (N - 2)
    d = DR.Drag(s, v, [centre], isometric=True, approximate=False, iso_weight=w_iso)
    for R in np.linspace(1.0, 0.8, 9)[1:]:
        d.move(bent(R).reshape(-1, 3)[v])
    for _ in range(8):  # the mouse rests at the last target
        Q = d.move(bent(0.8).reshape(-1, 3)[v])
    return s, d, P, Q, v, centre


def test_isometric_drag_keeps_the_diagonal_frame():
    dev = {}
    for w in (1.0, 10.0):
        s, d, P, Q, v, centre = isometric_drag(w)
        dev[w] = max(ISO.iso_deviation(Q, P).values())
        assert dev[w] < 1e-4
        assert d.record["distance"] < 0.1 * np.linalg.norm(bent(0.8)[-2, -2] - P[-2, -2])
        assert np.array_equal(Q.reshape(-1, 3)[centre], P.reshape(-1, 3)[centre])
        # an isometric image is nearly GGG (with the LM drag: 4.7e-5 at w 1,
        # 1.1e-3 at w 10, where the web follows the bending further)
        assert evaluate(Q, "GGG").E_c < 2e-3
    assert dev[10.0] < 0.6 * dev[1.0]


def test_a_pull_along_the_surface_keeps_the_diagonals():
    """A mouse moving in the view plane pulls the vertex along the surface,
    which no isometry reaches. The drag's steps must still lower the energy:
    with the growth rule's fixed-damping GN (no acceptance test) the quads'
    diagonals drifted 17 % over a 12-move drag whatever w_iso (QA, Blender's
    default view); with the LM they stay within 1e-3."""
    P = an.cylinder_ggg(M, N, H)
    v = (M // 2) * N + N // 2
    p = P.reshape(-1, 3)
    t = (p[v + 1] - p[v - 1]) / np.linalg.norm(p[v + 1] - p[v - 1])
    for w in (1.0, 10.0):
        s = WebSession(P, Settings(kind="GGG", weights=Weights(fair=2e-3)), np.arange(N), P[0].copy())
        d = DR.Drag(s, v, [], isometric=True, iso_weight=w)
        for k in range(1, 13):
            Q = d.move(p[v] + 0.02 * H * k * t)
        dev = max(ISO.iso_deviation(Q, P).values())
        assert np.isfinite(Q).all() and dev < 1e-3  # 9.9e-5 and 2.9e-4
        assert d.record["status"] == "ok"


def test_polish_returns_an_accurate_ggg_web():
    s, d, P, Q, v, centre = isometric_drag(1.0)
    d.commit()
    assert s.aux is None
    rep = ISO.polish(s)
    assert rep["E_c"] <= 1e-5 and rep["E_c"] == pytest.approx(evaluate(s.P, "GGG").E_c, rel=1e-12, abs=0)
    assert rep["E_c_before"] > rep["E_c"]
    assert 0 < rep["max_displacement_rel"] < 0.06  # 0.057 (LM drag), 0.044 (GN drag, before)
    assert rep["max_displacement"] == pytest.approx(np.linalg.norm(s.P - Q, axis=2).max())
    assert rep["max_displacement_rel"] == pytest.approx(rep["max_displacement"] / W.bbd(Q))


def test_iso_is_for_ggg_only():
    P = an.catenoid_aag(6, 7, 0.08)
    s = WebSession(P, Settings(kind="AAG"), np.arange(7), P[0].copy())
    with pytest.raises(InputError):
        DR.Drag(s, 20, isometric=True)
    with pytest.raises(InputError):
        ISO.polish(s)
    with pytest.raises(InputError):
        ISO.IsoSolver(OPT.Problem("GGG", 6, 7, 1.0), P, w_iso=-1.0)


def test_iso_solver_lm_and_run():
    """The isometric energy works with the solver's LM rule and stopping rules."""
    P = an.cylinder_ggg(7, 8, H)
    m, n, _ = P.shape
    v = 3 * n + 4
    pb = OPT.Problem("GGG", m, n, W.reference_length(P[0]), OPT.Weights(),
                     np.arange(n), P[0].copy(), np.array([v]), P.reshape(-1, 3)[v:v + 1] + 0.01)
    s = ISO.IsoSolver(pb, P, rule="lm")
    E0 = s._E["total"]
    res = s.run(10, tolerance=0.0)
    assert res.history and all(r["accepted"] for r in res.history[:-1])
    assert s._E["total"] < E0


def test_majorized_fairness_bounds_fairness_and_couples_neighbours_only():
    """x^T M x = w |D x|^2 + w sum |x_b - x_a|^2 over every fairness triple
    (a, i, b), exactly (so M >= w D^T D), and M has no entry between vertices
    two grid lines apart."""
    m, n, w = 5, 6, 0.3
    M = ISO.majorized_fairness(m, n, w).tocsr()
    rng = np.random.default_rng(3)
    trip = [W.polyline_triples(m, n, f) for f in W.FAMILIES]
    for _ in range(5):
        x = rng.standard_normal(m * n)
        fair = sum(np.sum((2 * x[i] - x[a] - x[b]) ** 2) for a, i, b in trip)
        excess = sum(np.sum((x[b] - x[a]) ** 2) for a, i, b in trip)
        assert x @ (M @ x) == pytest.approx(w * (fair + excess), rel=1e-12, abs=0)
    r, c = np.divmod(np.arange(m * n), n)
    Mc = M.tocoo()
    assert np.abs(r[Mc.row] - r[Mc.col]).max() == 1
    assert np.abs(c[Mc.row] - c[Mc.col]).max() == 1
    np.testing.assert_allclose(M @ np.ones(m * n), 0.0, atol=1e-12)  # translations are free


def iso_problem(m=12, n=14):
    P = an.cylinder_ggg(m, n, H)
    v = (m // 2) * n + n // 2
    pb = OPT.Problem("GGG", m, n, W.reference_length(P[0]), OPT.Weights(fair=2e-3),
                     np.arange(n), P[0].copy(), np.array([v]),
                     P.reshape(-1, 3)[v:v + 1] + 0.05)
    return pb, P


def test_isometric_step_is_the_exact_gauss_newton_step():
    """The factorized matrix has half the band (majorized fairness), and PCG
    on the exact system recovers the exact Gauss-Newton step: measured by the
    decrease of the step's quadratic model, 2 iterations reach at least 98 %
    of the exact step's (measured 99.1 %; none: 92.4 %), and enough
    iterations reproduce it."""
    pb, P = iso_problem()
    exact = ISO.IsoSolver(pb, P, fair_hessian="exact")
    data, rhs, *_ = exact._assemble(exact.mu_pos, exact.mu_aux)
    A = exact.sys.csr(data)
    ref, *_ = exact._solve_step(exact.mu_pos, exact.mu_aux)

    def model(x):
        x = x.ravel()
        return -rhs @ x + 0.5 * x @ (A @ x)

    best = model(ref)
    gap = {}
    for k in (0, 2, 60):
        s = ISO.IsoSolver(pb, P, pcg_iterations=k)
        assert s.fair_hessian == "majorized"
        dp, *_ = s._solve_step(s.mu_pos, s.mu_aux)
        gap[k] = (model(dp) - best) / -best
        if k == 60:
            np.testing.assert_allclose(dp, ref, rtol=1e-7, atol=1e-9 * np.abs(ref).max())
    assert s.sys.bw < 0.6 * exact.sys.bw
    assert 0.02 < gap[0] and 0 <= gap[2] < 0.02 and abs(gap[60]) < 1e-9
    # the nested-dissection back end: one-line separators for the majorized
    # pattern, the same step
    mf = ISO.IsoSolver(pb, P, backend="multifrontal", pcg_iterations=60)
    assert mf.fair_hessian == "majorized"
    dp, *_ = mf._solve_step(mf.mu_pos, mf.mu_aux)
    np.testing.assert_allclose(dp, ref, rtol=1e-7, atol=1e-9 * np.abs(ref).max())
    # PCG needs only solves with the factor: every back end takes the majorized system
    b = ISO.IsoSolver(pb, P, backend="banded", pcg_iterations=60)
    assert b.fair_hessian == "majorized"
    dp, *_ = b._solve_step(b.mu_pos, b.mu_aux)
    np.testing.assert_allclose(dp, ref, rtol=1e-7, atol=1e-9 * np.abs(ref).max())
    with pytest.raises(ValueError):
        ISO.IsoSolver(pb, P, fair_hessian="diagonal")


def test_iso_deviation_entries_by_hand():
    """Each entry is max |value - ref| / scale over the quads: L02 and L13
    against their own reference squared length, D against |L02| |L13| of the
    reference (sqrt of the product of the squared lengths). With D scaled by
    the first diagonal's squared length alone the entry was off wherever the
    two diagonals differ in length."""
    Pr = an.sphere_ggg(5, 6, h=0.15)
    P = Pr + np.random.default_rng(4).normal(scale=0.01, size=Pr.shape)
    q = W.quad_faces(5, 6)
    f = lambda X: (X.reshape(-1, 3)[q[:, 0]] - X.reshape(-1, 3)[q[:, 2]],
                   X.reshape(-1, 3)[q[:, 1]] - X.reshape(-1, 3)[q[:, 3]])
    a, b = f(P)
    ar, br = f(Pr)
    l0r, l1r = (ar * ar).sum(1), (br * br).sum(1)
    assert np.abs(l0r / l1r - 1).max() > 0.1  # diagonals of different lengths
    want = {"L02": np.max(np.abs((a * a).sum(1) - l0r) / l0r),
            "L13": np.max(np.abs((b * b).sum(1) - l1r) / l1r),
            "D": np.max(np.abs((a * b).sum(1) - (ar * br).sum(1))
                        / (np.linalg.norm(ar, axis=1) * np.linalg.norm(br, axis=1)))}
    got = ISO.iso_deviation(P, Pr)
    assert set(got) == set(want) and want["D"] > 1e-3
    for k in want:
        assert got[k] == pytest.approx(want[k], rel=1e-12, abs=0.0), k
    # the IsoSolver's own report (internal units) agrees
    s = ISO.IsoSolver(OPT.Problem("GGG", 5, 6, W.reference_length(Pr[0])), Pr)
    for k, v in s.iso_deviation(P).items():
        assert v == pytest.approx(want[k], rel=1e-9, abs=0.0), k


def test_polish_reports_its_own_iterations():
    """The report's ``iterations`` counted the session's earlier iterations
    too (here 3 from an Optimize before the polish)."""
    P = an.cylinder_ggg(7, 8, H)
    P = P + np.random.default_rng(2).normal(scale=2e-3, size=P.shape)
    s = WebSession(P, Settings(kind="GGG"), np.arange(8), P[0].copy())
    assert len(s.optimize(3, tolerance=0.0, rtol=0.0)) == 3
    rep = {}
    recs = list(ISO.polish_steps(s, 4, tolerance=0.0, report=rep))
    assert len(recs) >= 1 and s.iterations == 3 + len(recs)
    assert rep["iterations"] == len(recs)


def test_polish_starts_from_fresh_auxiliaries():
    """Polish starts from auxiliaries fitted to the web it polishes. After a
    (non-isometric) drag the session holds the drag's auxiliaries (E_c 2.9e-5
    with them, 1.1e-7 with fresh ones); kept, the polish's first step started
    from them and ended elsewhere."""
    P = an.cylinder_ggg(M, N, H)
    s = WebSession(P, Settings(kind="GGG", weights=Weights(fair=2e-3)), np.arange(N), P[0].copy())
    centre, v = (M // 2) * N + N // 2, (M - 2) * N + (N - 2)
    d = DR.Drag(s, v, [centre], approximate=False)
    for R in np.linspace(1.0, 0.9, 4)[1:]:
        d.move(bent(R).reshape(-1, 3)[v])
    d.commit()
    assert s.aux is not None  # the drag's
    P0, stale = s.P.copy(), s.aux.copy()
    s.aux = None
    fresh = s._aux_for_size()
    s.aux = stale
    ref = OPT.Solver(s.problem(), P0, fresh, rule="lm")
    assert OPT.Solver(s.problem(), P0, stale.copy(), rule="lm")._E["E_c"] > 10 * ref._E["E_c"]
    want = ref.step()["E_c"]
    recs = list(ISO.polish_steps(s, 1, tolerance=0.0))
    assert len(recs) == 1
    assert recs[0]["E_c"] == pytest.approx(want, rel=1e-9, abs=0.0)  # E_c ~ 3.5e-9
