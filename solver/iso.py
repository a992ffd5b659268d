"""Isometric editing of GGG webs (paper §4, Eq. 24) and Polish.

Geodesics map to geodesics under isometries, so a GGG web deformed
isometrically stays (nearly) a GGG web. Following Jiang et al. 2020
("Quad-mesh based isometric mappings and developable surfaces"), the first
fundamental form of every quad (v0, v1, v2, v3) is held in its diagonal
frame: both squared diagonal lengths and their dot product keep the values
they had when the drag started,

    r02 = |v0 - v2|^2 - L02^2,   r13 = |v1 - v3|^2 - L13^2,
    rd  = (v0 - v2) . (v1 - v3) - D,

with L02, L13 and D captured *per face* (the paper's code uses face 0's D for
every face, a slip). No auxiliary variables are needed. Residuals
are measured in the web's reference length L, like the rest of the solver, so
they are unit-free and carry weight ``w_iso`` as E_c carries 1:

    E = w_iso E_iso + λ_target E_ver + λ_fair E_fair (+ λ_appro E_appro).

The energy, its gradient and the Gauss-Newton system are exact; what differs
from the full energy is how that system is solved. Fairness couples vertices
two grid lines apart, which sets the band of the system. The factorized
matrix takes fairness by a majorizer (:func:`majorized_fairness`) that couples
only grid neighbours, so the quads are the only couplings across rows and the
band is about half as wide (113 against 218 at 42 x 36: a quarter of the
factorization work). A few conjugate-gradient iterations on the exact system,
preconditioned by that factor, then recover the exact Gauss-Newton step
(``PCG_ITERATIONS``; the majorized step alone lags in the directions only
fairness resists). ``fair_hessian="exact"`` factorizes the exact system
instead, for comparison.

Eq. 24 drops E_appro; the drag tool keeps it unless the first strip's
approximation is switched off (paper Fig. 13 a-b).

:class:`IsoSolver` is a :class:`solver.optimize.Solver` whose web term is
E_iso: the same linear terms (fairness, approximation, targets, guide), the
same step rules ('gn', 'lm'), ``set_targets`` and ``step``; its linear system
has the pattern of the quads (each quad's 4 vertices) and the fairness
neighbours, fixed once. :func:`polish` returns a web to an accurate GGG web
with the full energy afterwards.
"""
from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from . import energy as EN
from . import linsys
from . import optimize as OPT
from . import web as W
from .errors import InputError

#: Default isometry weight (unit-free residuals, like E_c's weight 1).
ISO_WEIGHT = 1.0
#: Polish: LM iterations and E_c tolerance.
POLISH_ITERATIONS = 30
POLISH_TOLERANCE = 1e-5
#: Fairness in the isometric system matrix: "majorized" (neighbour couplings
#: only, :func:`majorized_fairness`) or "exact" (its Gauss-Newton block).
FAIR_HESSIAN = "majorized"
#: Conjugate-gradient iterations on the exact system after the majorized
#: solve. Measured on an isometric drag of an 11 x 11 cylinder web: with 0,
#: 2 and 5, the energy 8 moves after the mouse stops is 46 %, 0.006 % and
#: 0 % above the exact Gauss-Newton steps' (which have converged there).
PCG_ITERATIONS = 2


def majorized_fairness(m: int, n: int, w: float) -> sp.coo_matrix:
    """An upper bound of the fairness Hessian (N x N, per coordinate) of an
    m x n web with weight w that couples only grid neighbours.

    A fairness residual d = 2 p_i - p_a - p_b (Eq. 8-9) couples p_a with p_b,
    two grid lines apart. Since

        |d|^2 = 2 |p_i - p_a|^2 + 2 |p_i - p_b|^2 - |p_b - p_a|^2,

    the Laplacian of the edges (i, a) and (i, b) with weight 2 w bounds w |d|^2
    from above (the difference w |p_b - p_a|^2 is never negative): a step with
    it in place of w D^T D is shorter, never longer, in every direction that
    only fairness resists, and the pattern loses the couplings two lines apart.
    """
    rows, cols, vals = [], [], []
    for f in W.FAMILIES:
        a, i, b = W.polyline_triples(m, n, f)
        for e in (a, b):
            rows += [i, e, i, e]
            cols += [i, e, e, i]
            vals += [np.full(i.size, 2.0 * w)] * 2 + [np.full(i.size, -2.0 * w)] * 2
    N = m * n
    return sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(N, N)).tocsr().tocoo()


def diagonal_frame(X, quads):
    """Per quad (Q,) squared diagonal lengths |v0-v2|^2, |v1-v3|^2 and their dot
    product (v0-v2).(v1-v3); X: (N, 3) positions, quads: (Q, 4) vertex ids."""
    X = np.asarray(X, float).reshape(-1, 3)
    d02 = X[quads[:, 0]] - X[quads[:, 2]]
    d13 = X[quads[:, 1]] - X[quads[:, 3]]
    return (np.einsum("qj,qj->q", d02, d02), np.einsum("qj,qj->q", d13, d13),
            np.einsum("qj,qj->q", d02, d13))


def iso_residuals(X, quads, ref, jac=True):
    """E_iso residuals (Q, 3) at X (N, 3) against ``ref`` = (L02^2, L13^2, D),
    each (Q,), and, if ``jac``, their Jacobian (Q, 3, 4, 3) with respect to the
    quad's four vertices."""
    d02 = X[quads[:, 0]] - X[quads[:, 2]]
    d13 = X[quads[:, 1]] - X[quads[:, 3]]
    r = np.empty((quads.shape[0], 3))
    r[:, 0] = np.einsum("qj,qj->q", d02, d02) - ref[0]
    r[:, 1] = np.einsum("qj,qj->q", d13, d13) - ref[1]
    r[:, 2] = np.einsum("qj,qj->q", d02, d13) - ref[2]
    if not jac:
        return r
    J = np.zeros((quads.shape[0], 3, 4, 3))
    J[:, 0, 0] = 2 * d02
    J[:, 0, 2] = -2 * d02
    J[:, 1, 1] = 2 * d13
    J[:, 1, 3] = -2 * d13
    J[:, 2, 0] = d13
    J[:, 2, 2] = -d13
    J[:, 2, 1] = d02
    J[:, 2, 3] = -d02
    return r, J


def _quad_block():
    """The (144, 27) map from a quad's three 3 x 3 matrices (``Pa``, ``Pb``,
    ``C``, :func:`quad_block_parts`) to its Gauss-Newton block J^T J, 12 x 12
    in (vertex i, coordinate k, vertex j, coordinate l) order.

    With a = v0 - v2 and b = v1 - v3 the residual rows are
    r02: (2a, 0, -2a, 0), r13: (0, 2b, 0, -2b), rd: (b, a, -b, -a), so the
    vertex blocks are +-Pa = 4 a a^T + b b^T on (v0, v2), +-Pb = 4 b b^T + a a^T
    on (v1, v3) and +-C = b a^T (or C^T) between the two diagonals."""
    E = np.zeros((4, 3, 4, 3, 27))
    k, l = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")

    def put(i, j, part, sign):
        E[i, k, j, l, 9 * part + 3 * k + l] = sign
        if i != j:  # the mirrored block holds the transpose
            E[j, l, i, k, 9 * part + 3 * k + l] = sign

    for part, (u, w) in ((0, (0, 2)), (1, (1, 3))):
        put(u, u, part, 1.0)
        put(w, w, part, 1.0)
        put(u, w, part, -1.0)
    for i, j, sign in ((0, 1, 1.0), (0, 3, -1.0), (2, 1, -1.0), (2, 3, 1.0)):
        put(i, j, 2, sign)
    return E.reshape(144, 27)


QUAD_BLOCK = _quad_block()


def quad_block_parts(X, quads, ref, w):
    """What the quads' Gauss-Newton blocks of w E_iso are made of, without
    forming them: ``parts`` (Q, 27) = w (Pa, Pb, C) flattened (see
    :func:`_quad_block`; ``QUAD_BLOCK @ parts[q]`` is quad q's J^T J) and the
    gradient J^T r (Q, 12) per quad vertex; X (N, 3) in internal units."""
    a = X[quads[:, 0]] - X[quads[:, 2]]
    b = X[quads[:, 1]] - X[quads[:, 3]]
    aa = a[:, :, None] * a[:, None, :]
    bb = b[:, :, None] * b[:, None, :]
    parts = np.empty((quads.shape[0], 3, 3, 3))
    np.add(4.0 * aa, bb, out=parts[:, 0])
    np.add(4.0 * bb, aa, out=parts[:, 1])
    np.multiply(b[:, :, None], a[:, None, :], out=parts[:, 2])
    parts *= w
    r0 = np.einsum("qj,qj->q", a, a) - ref[0]
    r1 = np.einsum("qj,qj->q", b, b) - ref[1]
    r2 = np.einsum("qj,qj->q", a, b) - ref[2]
    g0 = w * (2.0 * r0[:, None] * a + r2[:, None] * b)  # on v0; v2 has -g0
    g1 = w * (2.0 * r1[:, None] * b + r2[:, None] * a)  # on v1; v3 has -g1
    return parts.reshape(-1, 27), np.concatenate([g0, g1, -g0, -g1], axis=1)


class IsoSolver(OPT.Solver):
    """Gauss-Newton / LM on w_iso E_iso + the solver's linear terms.

    problem: a :class:`solver.optimize.Problem` (kind must be GGG); P0: start
    web, whose per-quad diagonal frame becomes the isometry reference unless
    ``reference`` (an (m, n, 3) web) is given; w_iso: isometry weight.
    ``E_c`` in the energy dict and history records is the weighted E_iso (the
    web term), so ``run(tolerance=...)`` stops on it.
    """

    def __init__(self, problem: OPT.Problem, P0, w_iso: float = ISO_WEIGHT, reference=None,
                 rule: str = "gn", backend: str = "auto", fair_hessian: str | None = None,
                 pcg_iterations: int | None = None, **kw):
        if W.check_kind(problem.kind) != "GGG":
            raise InputError(f"isometric editing is for GGG webs, not {problem.kind}")
        if not (np.isfinite(w_iso) and w_iso > 0):
            raise InputError(f"the isometry weight must be positive, not {w_iso}")
        fair_hessian = FAIR_HESSIAN if fair_hessian is None else fair_hessian
        if fair_hessian not in ("majorized", "exact"):
            raise ValueError(f"fair_hessian must be 'majorized' or 'exact', not {fair_hessian!r}")
        self.w_iso = float(w_iso)
        self.fair_hessian = fair_hessian
        self.pcg_iterations = int(PCG_ITERATIONS if pcg_iterations is None else pcg_iterations)
        self.quads = W.quad_faces(problem.m, problem.n)
        self._reference = reference
        self._parts = None  # (X, quad_block_parts at X)
        kw.pop("energy", None)
        # no auxiliaries: an empty (Q, 0) block keeps the base class's bookkeeping
        super().__init__(problem, P0, aux=np.zeros((self.quads.shape[0], 0)), rule=rule,
                         backend=backend, **kw)
        self.energy = "iso"

    # ---------------------------------------------------------------- system
    def _build_system(self, backend):
        ref = self.X if self._reference is None else self._to_internal(
            EN._check_web(self._reference).reshape(-1, 3))
        #: (L02^2, L13^2, D) per quad, internal units (reference length L)
        self.ref = diagonal_frame(ref, self.quads)
        q = self.quads
        a, b = linsys.stencil_pairs(q)
        H = self._system_linear()
        pairs = (np.concatenate([a, H.row]), np.concatenate([b, H.col]))
        self.sys = linsys.make_system(self.problem.m, self.problem.n, pairs, backend)
        Q = q.shape[0]
        Sa = np.repeat(q[:, :, None], 4, axis=2)
        Sb = np.repeat(q[:, None, :], 4, axis=1)
        idx = self.sys.block_index(Sa, Sb)  # (Q, 4, 4, 3, 3)
        # the quads' 12 x 12 blocks are fixed signed copies of 27 numbers
        # (quad_block_parts): the scatter takes those directly
        blocks = OPT.scatter_matrix(idx.transpose(0, 1, 3, 2, 4).reshape(Q, -1), self.sys.size)
        self.scatter = (blocks @ sp.kron(sp.identity(Q, format="csr"),
                                         sp.csr_matrix(QUAD_BLOCK), format="csr")).tocsr()
        self.scatter.eliminate_zeros()
        self._refresh_linear()
        self.idx_diag = self.sys.diag_index()
        self.dof_local = (3 * q[:, :, None] + np.arange(3)).reshape(Q, -1)
        if self.guide_ids.size:
            self.idx_guide = self.sys.block_index(self.guide_ids, self.guide_ids)

    def _system_linear(self) -> sp.coo_matrix:
        """The linear terms' Hessian in the system matrix (N x N, per
        coordinate): H_lin, or with fairness majorized (module docstring)."""
        if self.fair_hessian == "exact":
            return self.H_lin
        pb = self.problem
        R = self.A_lin[self._n_fair:]  # approximation, targets, guide start
        w = self.sw_lin[self._n_fair:] ** 2
        H = majorized_fairness(pb.m, pb.n, self.w_fair) + R.T @ sp.diags(w) @ R
        return H.tocoo()

    def _refresh_linear(self):
        H = self._system_linear()
        # exact minus factorized (per coordinate): what PCG adds back
        self._fair_correction = (None if self.fair_hessian == "exact"
                                 else (self.H_lin.tocsr() - H.tocsr()).tocsr())
        li = self.sys.block_index(H.row, H.col)  # (nnz, 3, 3)
        self.data_lin = np.bincount(li.ravel(), weights=(H.data[:, None, None] * np.eye(3)).ravel(),
                                    minlength=self.sys.size + 1)

    def _residuals(self, X, aux, jac=True):
        c = np.sqrt(self.w_iso)
        if not jac:
            return c * iso_residuals(X, self.quads, self.ref, False)
        r, J = iso_residuals(X, self.quads, self.ref, True)
        return c * r, c * J, np.zeros(r.shape + (0,))

    def _energy(self, X, aux):
        E = super()._energy(X, aux)
        E["E_iso"] = E["E_c"] / self.w_iso
        return E

    def _quad_parts(self):
        """quad_block_parts at the current state, computed once per state
        (the LM's linearization and its trials' assembly share them)."""
        if self._parts is None or self._parts[0] is not self.X:
            self._parts = (self.X,) + quad_block_parts(self.X, self.quads, self.ref, self.w_iso)
        return self._parts[1:]

    def _linearization(self):
        """As :meth:`Solver._linearization`, without the residual Jacobian
        when there is no geodesic acceleration to use it: the Marquardt
        scaling's diagonal of J^T J is the diagonal of the quads' blocks."""
        if self.accelerate:
            return super()._linearization()
        X, _, r = self._E.get("_r", (None, None, None))
        if X is not self.X:
            r = self._residuals(self.X, self.aux, jac=False)
        parts = self._quad_parts()[0].reshape(-1, 3, 3, 3)
        dPa = np.einsum("qii->qi", parts[:, 0])
        dPb = np.einsum("qii->qi", parts[:, 1])
        self._update_scaling(np.concatenate([dPa, dPb, dPa, dPb], axis=1), 0.0)
        return OPT._Linearization(r, np.arange(r.shape[1]))

    def _assemble(self, mu_p, mu_a):
        parts, gq = self._quad_parts()
        N3 = 3 * self.problem.m * self.problem.n
        data = self.scatter @ parts.reshape(-1)
        g = np.bincount(self.dof_local.ravel(), weights=gq.ravel(), minlength=N3)
        g += self._add_common_terms(data, mu_p)
        return data, -g, g, np.zeros((self.quads.shape[0], 0))

    def _solve_step(self, mu_p, mu_a):
        t0 = time.perf_counter()
        data, rhs, g, ga = self._assemble(mu_p, mu_a)
        t1 = time.perf_counter()
        dp = self.sys.solve(data, rhs)
        if self._fair_correction is not None and self.pcg_iterations > 0:
            dp = self._pcg(dp)
        t2 = time.perf_counter()
        self.timing["assembly"] += t1 - t0
        self.timing["solve"] += t2 - t1
        return dp.reshape(-1, 3), np.zeros_like(self.aux), g, ga

    def _pcg(self, x):
        """Conjugate gradients on the exact system F + C (F the factorized
        matrix, C the fairness correction) from x = F^-1 rhs, preconditioned
        by F's factor from the last solve; ``pcg_iterations`` iterations, fewer
        if the residual vanishes.

        Products with F are never formed: F x = rhs gives the first residual
        r = -C x, and each direction p = z + beta p' with F z = r has
        F p = r + beta F p' (so an iteration costs one solve with the factor
        and a product with the sparse C)."""
        C = self._fair_correction

        def cmul(p):
            return (C @ p.reshape(-1, 3)).ravel()

        r = -cmul(x)
        z = self.sys.solve_again(r)
        p, Fp, rz = z, r.copy(), float(r @ z)
        for it in range(self.pcg_iterations):
            if not rz > 0.0:  # converged (or breakdown): keep x
                break
            Ap = Fp + cmul(p)
            pAp = float(p @ Ap)
            if not pAp > 0.0:
                break
            a = rz / pAp
            x = x + a * p
            if it == self.pcg_iterations - 1:
                break  # the next direction would not be used
            r = r - a * Ap
            z = self.sys.solve_again(r)
            rz_new = float(r @ z)
            beta = rz_new / rz
            p = z + beta * p
            Fp = r + beta * Fp
            rz = rz_new
        return x

    # ------------------------------------------------------------- reporting
    def iso_deviation(self, X=None) -> dict:
        """Largest relative change of the per-quad diagonal frame against the
        reference: ``{"L02", "L13", "D"}``, each max |value - ref| / ref_scale
        where ref_scale is the quad's reference squared diagonal length
        (|D| alone would be ill-conditioned for nearly orthogonal diagonals)."""
        X = self.X if X is None else self._to_internal(np.asarray(X, float).reshape(-1, 3))
        cur = diagonal_frame(X, self.quads)
        scale = np.sqrt(self.ref[0] * self.ref[1])
        return {"L02": float(np.max(np.abs(cur[0] - self.ref[0]) / self.ref[0])),
                "L13": float(np.max(np.abs(cur[1] - self.ref[1]) / self.ref[1])),
                "D": float(np.max(np.abs(cur[2] - self.ref[2]) / scale))}


def iso_deviation(P, P_ref) -> dict:
    """Largest relative change of the per-quad diagonal frame of web P against
    web P_ref (both (m, n, 3)): keys "L02", "L13" (relative to the reference
    squared length) and "D" (relative to |L02| |L13|)."""
    P, P_ref = np.asarray(P, float), np.asarray(P_ref, float)
    q = W.quad_faces(*P_ref.shape[:2])
    cur, ref = diagonal_frame(P, q), diagonal_frame(P_ref, q)
    scale = np.sqrt(ref[0] * ref[1])
    return {"L02": float(np.max(np.abs(cur[0] - ref[0]) / ref[0])),
            "L13": float(np.max(np.abs(cur[1] - ref[1]) / ref[1])),
            "D": float(np.max(np.abs(cur[2] - ref[2]) / scale))}


def polish_steps(session, iterations: int = POLISH_ITERATIONS,
                 tolerance: float = POLISH_TOLERANCE, weights=None, report=None,
                 setup_marker: bool = False):
    """Generator form of :func:`polish`: yields each LM iteration's record
    (so a caller can show progress and stop at any iteration, keeping the
    best state, as the Blender operator does; ``setup_marker``: and None
    once set up, see :meth:`WebSession.optimize_steps`) and fills the dict ``report``
    with :func:`polish`'s report when it ends or is closed. Bad input raises
    InputError here, before the first step."""
    if session.kind != "GGG":
        raise InputError(f"Polish follows isometric editing of GGG webs; this web is {session.kind}")
    if iterations < 0:
        raise InputError(f"polish iterations must be >= 0, not {iterations}")
    P0 = session.P.copy()
    Ec0 = EN.evaluate(P0, session.kind).E_c
    if report is not None:  # filled now: closed before its first step, it has no finally
        report.update({"E_c_before": float(Ec0), "E_c": float(Ec0), "max_displacement": 0.0,
                       "max_displacement_rel": 0.0, "iterations": 0, "status": ""})
    return _polish_steps(session, iterations, tolerance, weights, report, P0, Ec0, setup_marker)


def _polish_steps(session, iterations, tolerance, weights, report, P0, Ec0, setup_marker):
    session.aux = None  # positions moved: auxiliaries from the geometry
    it0 = session.iterations
    try:
        yield from session.optimize_steps(iterations, rule="lm", tolerance=tolerance,
                                          weights=weights, setup_marker=setup_marker)
    finally:
        if report is not None:
            ev = session.evaluate()
            d = float(np.linalg.norm(session.P - P0, axis=2).max())
            bb = W.bbd(P0)
            report.update({"E_c_before": float(Ec0), "E_c": float(ev.E_c), "max_displacement": d,
                           "max_displacement_rel": d / bb if bb > 0 else 0.0,
                           "iterations": session.iterations - it0, "status": session.status})


def polish(session, iterations: int = POLISH_ITERATIONS, tolerance: float = POLISH_TOLERANCE,
           weights=None) -> dict:
    """Return the session's web to an accurate GGG web (paper Fig. 13 c-d) with
    the full energy and the LM rule (:meth:`WebSession.optimize`), starting
    from fresh auxiliaries. Updates the session; returns a report:
    ``E_c_before``, ``E_c`` (evaluated), ``max_displacement`` (largest vertex
    displacement polishing caused, in input units) and
    ``max_displacement_rel`` (divided by the bounding-box diagonal of the
    web before polishing), ``iterations``, ``status``.
    """
    rep = {}
    for _ in polish_steps(session, iterations, tolerance, weights, rep):
        pass
    return rep
