"""The closed-form per-vertex elimination of the auxiliaries (solver.schur)
against the same quantities computed densely from the residual Jacobians."""
from __future__ import annotations

import numpy as np
import pytest

from solver import energy as EN
from solver import optimize as OPT
from solver import schur
from tests import analytic as an


def web_of(kind):
    if kind == "GGG":
        return an.sphere_ggg(7, 8)
    if kind == "AGG":
        return an.helicoid_agg(7, 8)
    return an.catenoid_aag(7, 8)


def state(kind, seed):
    """A perturbed exact web of ``kind``: positions X (N, 3), its layout, plan
    and perturbed auxiliaries."""
    P = web_of(kind)
    rng = np.random.default_rng(seed)
    X = P.reshape(-1, 3) + rng.normal(scale=3e-3, size=(P.shape[0] * P.shape[1], 3))
    lay = EN.layout(kind, *P.shape[:2])
    aux = EN.init_aux(X, lay) + rng.normal(scale=0.05, size=(lay.K, lay.n_aux))
    return X, lay, schur.plan(lay), aux, rng


def outputs(lay):
    """Empty output buffers of local_blocks."""
    K, A = lay.K, lay.n_aux
    return (np.empty((len(schur.SLOT_PAIRS), 3, 3, K)), np.empty((K, 21)), np.empty((K, 21)),
            np.empty((K, A)), np.empty((K, A)))


def blocks(X, aux, lay, pl, mu, ws=None):
    """One local_blocks call: (outputs, workspace)."""
    ws = ws or schur.Workspace()
    out = outputs(lay)
    schur.local_blocks(X, aux, lay, pl, mu, out, ws)
    return out, ws


def slot_pairs(M):
    """The SLOT_PAIRS blocks (28, 3, 3, K) of full local blocks M (K, 21, 21)."""
    M5 = M.reshape(-1, 7, 3, 7, 3)
    return np.stack([M5[:, s, :, t, :].transpose(1, 2, 0) for s, t in schur.SLOT_PAIRS])


def dense_blocks(X, aux, lay, mu):
    """M, rhs, gp, ga, Z per vertex from the full Jacobians and a dense solve
    (Z = H_aa^-1 [Ja_p^T | g_a], K x A x (P + 1))."""
    r, Jp, Ja = EN.residuals(X, aux, lay)
    K, R, A = Ja.shape
    pos = lay.pos_rows
    J = Jp.reshape(K, R, 21)[:, pos]
    H = np.einsum("kra,krb->kab", Ja, Ja) + mu * np.eye(A)
    ga = np.einsum("kra,kr->ka", Ja, r)
    Y = np.concatenate([Ja[:, pos].transpose(0, 2, 1), ga[:, :, None]], axis=2)
    Z = np.linalg.solve(H, Y)
    Jap = Ja[:, pos]
    Wm = np.eye(len(pos)) - Jap @ Z[:, :, :-1]
    M = J.transpose(0, 2, 1) @ Wm @ J
    t = r[:, pos] - (Jap @ Z[:, :, -1:])[:, :, 0]
    rhs = -np.einsum("kpi,kp->ki", J, t)
    gp = np.einsum("kpi,kp->ki", J, r[:, pos])
    return M, rhs, gp, ga, Z


@pytest.mark.parametrize("kind", ["GGG", "AGG", "AAG"])
@pytest.mark.parametrize("mu", [0.0, 1e-3])
def test_local_blocks_match_the_dense_elimination(kind, mu):
    X, lay, pl, aux, _ = state(kind, 5)
    assert list(pl.keys[:2]) == ["cV", "cU"] and pl.blk.size == lay.pos_rows.size
    # twice, with different states and the same buffers: reused buffers must
    # not keep stale values
    _, ws = blocks(X + 0.01, aux * 1.1, lay, pl, mu)
    K, Pn = lay.K, pl.blk.size
    out = outputs(lay)
    schur.local_blocks(X, aux, lay, pl, mu, out, ws)
    M, rhs, gp, ga, Z = dense_blocks(X, aux, lay, mu)
    for name, got, want in zip(("M", "rhs", "gp", "ga", "zg"), out,
                               (slot_pairs(M), rhs, gp, ga, Z[:, :, -1])):
        scale = np.abs(want).max()
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * scale, err_msg=name)
    # the auxiliaries' back substitution: da = -(zg + H_aa^-1 Ja_p^T jdp)
    jdp = np.random.default_rng(3).normal(size=(K, Pn))
    want = -(Z[:, :, -1] + np.einsum("kap,kp->ka", Z[:, :, :-1], jdp))
    np.testing.assert_allclose(schur.aux_step(ws, aux, pl, jdp, out[4]), want, rtol=0,
                               atol=1e-9 * np.abs(want).max())
    # the largest undamped auxiliary diagonal (the LM's Marquardt scaling)
    _, Jfull, Ja = EN.residuals(X, aux, lay)
    assert ws.aux_diag_max == pytest.approx(np.einsum("kra,kra->ka", Ja, Ja).max(), rel=1e-12, abs=0)
    # the position Jacobian it keeps: products and diagonal against the dense one
    J = Jfull[:, lay.pos_rows].reshape(K, Pn, 21)
    rng = np.random.default_rng(4)
    x, w = rng.normal(size=(K, 21)), rng.normal(size=(K, Pn))
    for got, want in ((schur.jp_mul(ws.grads, pl, x), np.einsum("kpi,ki->kp", J, x)),
                      (schur.jpt_mul(ws.grads, pl, w), np.einsum("kpi,kp->ki", J, w)),
                      (schur.jp_diag(ws.grads, pl), np.einsum("kpi,kpi->ki", J, J))):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * np.abs(want).max())


@pytest.mark.parametrize("kind", ["GGG", "AGG", "AAG"])
def test_residuals_match_the_energy_module(kind):
    """schur.residuals (the solver's energy and LM residuals) gives
    energy.residuals' rows, also at a degenerate vertex (a zero edge)."""
    X, lay, pl, aux, _ = state(kind, 6)
    X[lay.S[3, 1]] = X[lay.S[3, 0]]  # vertex 3's V- edge has zero length
    want = EN.residuals(X, aux, lay, False)
    got = schur.residuals(X, aux, lay, pl)
    assert np.all(np.isfinite(got))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-14)


def test_solver_steps_do_not_depend_on_the_chunking(monkeypatch):
    """The assembly runs in chunks of vertices with reused buffers per chunk:
    the step must be the same whatever the chunk size."""
    P = web_of("GGG")
    rng = np.random.default_rng(1)
    P = P + rng.normal(scale=2e-3, size=P.shape)
    pb = OPT.Problem("GGG", *P.shape[:2], 0.1, appro_ids=np.arange(8), appro_pos=P[0])
    steps = []
    for chunk, nchunk in ((OPT.CHUNK, 1), (7, 5)):  # 30 interior vertices
        monkeypatch.setattr(OPT, "CHUNK", chunk)
        s = OPT.Solver(pb, P, rule="gn")
        assert len(s._chunks) == nchunk
        for _ in range(2):
            s.step()
        steps.append(s.X.copy())
    np.testing.assert_allclose(steps[1], steps[0], rtol=0, atol=1e-12)


@pytest.mark.parametrize("kind", ["GGG", "AGG", "AAG"])
def test_second_right_hand_sides_and_diagonals_match_the_dense_blocks(kind):
    """aux_jt, aux_solve (with the last call's factors), aux_jp and the
    diagonals against the dense auxiliary Jacobian and a dense solve."""
    X, lay, pl, aux, rng = state(kind, 8)
    K, A, Pn, mu = lay.K, lay.n_aux, pl.blk.size, 1e-4
    _, ws = blocks(X, aux, lay, pl, mu)
    r, Jp, Ja = EN.residuals(X, aux, lay)
    v = rng.normal(size=r.shape)
    U = ws.units
    y0 = schur.aux_jt(aux, lay, pl, U, v)
    np.testing.assert_allclose(y0, np.einsum("kra,kr->ka", Ja, v), rtol=1e-12, atol=1e-12)
    H = np.einsum("kra,krb->kab", Ja, Ja) + mu * np.eye(A)
    np.testing.assert_allclose(schur.aux_solve(ws, aux, y0), np.linalg.solve(H, y0[:, :, None])[:, :, 0],
                               rtol=1e-9, atol=1e-9 * np.abs(y0).max())
    np.testing.assert_allclose(schur.aux_jp(U, pl, y0),
                               np.einsum("kpa,ka->kp", Ja[:, lay.pos_rows], y0), rtol=1e-12, atol=1e-12)
    d, amax = schur.diagonals(X, aux, lay, pl)
    np.testing.assert_allclose(d, np.einsum("krj,krj->kj", Jp.reshape(K, -1, 21), Jp.reshape(K, -1, 21)),
                               rtol=1e-12, atol=1e-12)
    assert amax == pytest.approx(np.einsum("kra,kra->ka", Ja, Ja).max(), rel=1e-12, abs=0)


@pytest.mark.parametrize("kind", ["GGG", "AGG", "AAG"])
def test_jacobian_vector_product_matches_the_dense_jacobian(kind):
    X, lay, pl, aux, rng = state(kind, 9)
    K, Pn = lay.K, pl.blk.size
    _, ws = blocks(X, aux, lay, pl, 0.0)
    dX = rng.normal(size=X.shape)
    da = rng.normal(size=aux.shape)
    jdp = schur.jp_mul(ws.grads, pl, dX[lay.S].reshape(K, 21))
    got = schur.jac_vec(aux, lay, pl, ws.units, jdp, da)
    _, Jp, Ja = EN.residuals(X, aux, lay)
    want = np.einsum("krsj,ksj->kr", Jp, dX[lay.S]) + np.einsum("kra,ka->kr", Ja, da)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
