"""Global optimization of a web: E = E_c + λ_fair E_fair + λ_appro E_appro
+ λ_guide E_guide + λ_target E_ver (paper Eq. 11 and 19; E_ver, the point
targets such as dragged vertices, from Eq. 24).

Variables are the positions of all vertices and the auxiliaries (normal and
binormals, :mod:`solver.energy`) of the interior vertices. The auxiliaries of
a vertex couple only to that vertex's E_c residuals, so their block of the
Gauss-Newton normal equations is block diagonal: they are eliminated per
vertex (Schur complement, as in bundle adjustment), leaving a 3|V| position
system with a pattern fixed once per grid size (:mod:`solver.linsys`).

Units. Position residuals (fairness, approximation, guide, targets) are
measured in units of a reference length ``L`` of the input (V_0's mean edge
length): internally the solver works on ``(X - origin) / L``, so scaling the
input scales the output and leaves E_c unchanged. The user-facing weights are
the paper's (λ_fair 1e-4, λ_appro 1, λ_guide 0.1), which refer to the paper's
examples, whose edges are ``PAPER_EDGE`` long; internally each is multiplied
by ``PAPER_EDGE**2`` so that the paper's weights reproduce its behaviour.

Step rules (``rule``):

* ``"gn"``: Gauss-Newton with a small fixed damping below the fairness
  stiffness, step scaled by 0.75 and bounded, no acceptance test: what the
  paper's code does, and what keeps growth stable (a textbook LM's rejected
  steps raise its damping above the fairness stiffness, freezing the modes
  only fairness controls, and growth from curve5 diverges).
* ``"lm"``: Levenberg-Marquardt with Madsen-Nielsen gain-ratio damping,
  accepting only steps that lower the total energy: for polishing finished webs.
  The damping is scaled per position dof (Marquardt, largest diagonal of
  J^T J seen) and each step carries Transtrum and Sethna's geodesic
  acceleration: a web whose optimum lies far away (the paper's AAG web, made
  with its A/G weight 0.01: up to 14 edge lengths) is reached along a curved
  valley that plain LM steps keep leaving (10 iterations: E_c 4.9e-5 -> 1.1e-5
  with acceleration, 3.1e-5 without; the optimum, 4.8e-6, in about 45
  iterations instead of about 490).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from . import energy as EN
from . import linsys
from . import schur
from ._blas import blas_threads
from . import web as W
from .errors import InputError

#: Mean edge length of the paper's first curve (curve5: length 2.0585, 35 edges),
#: the length the paper's weights refer to.
PAPER_EDGE = 2.058452 / 35

#: Growth damping on positions, in the paper's units (notes: 1e-4, at most λ_fair).
GN_MU_POS = 1e-4
#: Interior vertices per assembly chunk (see Solver._build_system).
CHUNK = 2048

#: Growth damping on auxiliaries (unit-free).
GN_MU_AUX = 1e-6

#: Step rules: 'gn' (growth), 'lm' (polish) and 'lmcap', an LM whose damping
#: may not rise above the growth damping (an experiment for growth, compared
#: side by side with 'gn' in bench/growth_rules.py; not a command-line choice).
RULES = ("gn", "lm", "lmcap")

#: LM geodesic acceleration: difference step along h for the second
#: directional derivative of the residuals, and the largest 2 |a| / |h| that
#: is accepted (Transtrum and Sethna's 0.1 and 0.75).
ACCEL_FD = 0.1
ACCEL_ALPHA = 0.75
#: LM Marquardt scaling: floor of a position dof's scale, relative to the largest.
SCALE_FLOOR = 1e-6


def scatter_matrix(idx: np.ndarray, size: int):
    """The fixed sparse map from per-element local blocks to system storage.

    idx: (E, B) storage slot of every entry of E local blocks (``size`` marks
    an entry the storage does not keep: the upper half of a symmetric
    matrix). Returns a CSR matrix (size + 1, E * B) of ones; ``T @
    blocks.ravel()`` sums the blocks into storage (the last slot stays 0).
    A sparse product skips the dropped half and runs about twice as fast as
    ``np.bincount`` over all entries."""
    flat = idx.ravel()
    keep = np.flatnonzero(flat < size)
    T = sp.csr_matrix((np.ones(keep.size), (flat[keep], keep)), shape=(size + 1, flat.size))
    T.sum_duplicates()
    return T


@dataclass
class Weights:
    """User-facing weights (paper Eq. 11, 19; ``target`` weighs E_ver, Eq. 24), in the
    paper's convention."""

    fair: float = 1e-4
    appro: float = 1.0
    guide: float = 0.1
    target: float = 1.0

    def as_dict(self):
        return {"lambda_fair": self.fair, "lambda_appro": self.appro,
                "lambda_guide": self.guide, "lambda_target": self.target}


def _count(k, what: str) -> int:
    """A non-negative whole number of iterations or rows, or InputError
    (a negative count used to run nothing and report 'stopped after -3')."""
    if isinstance(k, (bool, np.bool_)) or not isinstance(k, (int, np.integer)) or k < 0:
        raise InputError(f"{what} must be a whole number of at least 0, not {k!r}")
    return int(k)


@dataclass
class Guide:
    """A guide curve (paper §3.2, Eq. 17-18) steering one boundary column.

    points: (k, 3) polyline in input units; column: the web column it steers
    (0 or n-1). Row 0's vertex of that column is pulled to points[0], the
    vertices of later rows to their closest point on the polyline, all with
    weight λ_guide (soft least-squares targets, not constraints); a vertex
    whose closest point would lie beyond the guide's end is left free.
    """

    points: np.ndarray
    column: int = 0


@dataclass
class Problem:
    """Everything that defines the energy for one web size.

    kind: web type; m, n: grid size; L: reference length (input units);
    appro_ids / appro_pos: approximated vertices and their positions (Eq. 10);
    target_ids / target_pos: point targets (dragged vertices);
    guide: optional :class:`Guide`; weights: :class:`Weights`.
    """

    kind: str
    m: int
    n: int
    L: float
    weights: Weights = field(default_factory=Weights)
    appro_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    appro_pos: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    target_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    target_pos: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    guide: Guide | None = None


@dataclass
class SolveResult:
    """Outcome of :meth:`Solver.run` (compare ``scipy.optimize.OptimizeResult``).

    web: (m, n, 3) best positions (input units); aux: (K, A) auxiliaries;
    E_c: the joint objective's E_c term at ``web`` (an upper bound of
    ``evaluate(web).E_c``); converged: E_c <= tolerance; status / message: why
    it stopped; nit: iterations run; history: one dict per iteration.
    """

    web: np.ndarray
    aux: np.ndarray
    E_c: float
    converged: bool
    status: str
    message: str
    nit: int
    history: list
    seconds: float


class Solver:
    """Step-by-step optimizer of one :class:`Problem` from a start web.

    ``step()`` runs one iteration and returns its history record; ``run()``
    loops with stopping rules. Callers (the Blender modal operator, the
    drag tool) can stop and resume at any iteration; ``web`` always holds the
    best finite state seen.
    """

    def __init__(self, problem: Problem, P0, aux=None, rule: str = "gn",
                 backend: str = "auto", max_step: float = 0.5 / PAPER_EDGE,
                 step_scale: float = 0.75, mu_pos: float | None = None,
                 energy: str = "osculating"):
        pb = self.problem = problem
        P0 = EN._check_web(P0)
        if P0.shape != (pb.m, pb.n, 3):
            raise ValueError(f"start web has shape {P0.shape}, expected {(pb.m, pb.n, 3)}")
        if rule not in RULES:
            raise ValueError(f"rule must be one of {', '.join(RULES)}, not {rule!r}")
        self.rule = rule
        self.lay = EN.layout(pb.kind, pb.m, pb.n)
        if energy not in ("osculating", "angle"):
            raise ValueError(f"energy must be 'osculating' or 'angle', not {energy!r}")
        if energy == "angle" and pb.kind != "GGG":
            raise ValueError("the angle energy (Eq. 23) is defined for GGG webs only")
        self.energy = energy
        #: LM: per-vertex auxiliary iterations after each trial step (variable
        #: projection: the auxiliaries then sit at their optimum for the new
        #: positions). Off by default: in 10 plain LM iterations on the paper's
        #: webs it took AAG.obj to 2.5e-5 instead of 3.1e-5 but GGG.obj to
        #: 5.2e-8 instead of 2.1e-8, and costs ~9 ms per iteration at 42 x 36.
        self.reproject = 0
        #: LM: geodesic acceleration (see :meth:`_accelerated`). Without it a
        #: polish that must move the web far (AAG.obj: up to 14 edge lengths
        #: to the optimum) crawls: steps below mu ~ 3e-6 miss the curved
        #: valley and are rejected (gain ratio ~0.5), and neither tau (1e-6 ...
        #: 1e-10), nor the Marquardt scaling alone, nor the exact Hessian helped.
        self.accelerate = True
        #: Madsen-Nielsen tau: the first LM damping is tau D, with D the
        #: Marquardt scaling (largest diagonal of J^T J seen, per position dof;
        #: one value for all auxiliaries).
        self.lm_tau = 1e-6
        self.origin = P0.reshape(-1, 3).mean(axis=0)
        self.L = float(pb.L)
        self.X = self._to_internal(P0.reshape(-1, 3))
        if energy == "angle":
            aux = np.zeros((self.lay.K, 0))
        elif aux is None:
            aux, _ = EN.minimize_aux(self.X, self.lay)
        self.aux = np.array(aux, float)
        s2 = PAPER_EDGE ** 2
        w = pb.weights
        self.w_fair, self.w_appro = w.fair * s2, w.appro * s2
        self.w_guide, self.w_target = w.guide * s2, w.target * s2
        self.mu_pos = (GN_MU_POS if mu_pos is None else mu_pos) * s2
        self.mu_aux = GN_MU_AUX
        self.max_step, self.step_scale = max_step, step_scale
        self._build_linear()
        self._build_system(backend)
        self.mu = None  # LM damping, set at the first LM step
        self.nu = 2.0
        self.scale_pos = None  # LM Marquardt scaling of the position dofs (3N,)
        self.scale_aux = 0.0  # and of the auxiliaries (one value)
        self.history = []
        self.nit = 0
        self.timing = {"assembly": 0.0, "solve": 0.0}
        self.message = ""
        self._E = self._energy(self.X, self.aux)
        self.best = (self._E["total"], self.X.copy(), self.aux.copy())

    # ------------------------------------------------------------------ units
    def _to_internal(self, X):
        return (np.asarray(X, float) - self.origin) / self.L

    def _to_input(self, X):
        return X * self.L + self.origin

    @property
    def web(self) -> np.ndarray:
        """Best positions so far, (m, n, 3) in input units."""
        return self._to_input(self.best[1]).reshape(self.problem.m, self.problem.n, 3)

    @property
    def best_aux(self) -> np.ndarray:
        return self.best[2]

    # --------------------------------------------------------- linear terms
    def _build_linear(self):
        """Fairness, approximation and target terms: residual rows
        sqrt(w) (A X - Y), A sparse (rows, N), the same for x, y, z."""
        pb = self.problem
        m, n, N = pb.m, pb.n, pb.m * pb.n
        rows, cols, vals, Y, wts = [], [], [], [], []
        nrow = 0
        for f in W.FAMILIES:
            a, i, b = W.polyline_triples(m, n, f)
            k = np.arange(nrow, nrow + i.size)
            rows += [k, k, k]
            cols += [i, a, b]
            vals += [np.full(i.size, 2.0), -np.ones(i.size), -np.ones(i.size)]
            Y.append(np.zeros((i.size, 3)))
            wts.append(np.full(i.size, self.w_fair))
            nrow += i.size
        self._n_fair = nrow  # the fairness rows come first (E_fair per vertex, _energy)
        for ids, pos, w in ((pb.appro_ids, pb.appro_pos, self.w_appro),
                            (pb.target_ids, pb.target_pos, self.w_target)):
            ids = np.asarray(ids, int)
            if ids.size == 0:
                continue
            k = np.arange(nrow, nrow + ids.size)
            rows.append(k)
            cols.append(ids)
            vals.append(np.ones(ids.size))
            Y.append(self._to_internal(np.asarray(pos, float).reshape(-1, 3)))
            wts.append(np.full(ids.size, w))
            nrow += ids.size
        if pb.guide is not None:  # row 0 of the guided column is pulled to g_0 (weight λ_guide)
            k = np.array([nrow])
            rows.append(k)
            cols.append(np.array([pb.guide.column]))
            vals.append(np.ones(1))
            Y.append(self._to_internal(np.asarray(pb.guide.points, float)[:1]))
            wts.append(np.full(1, self.w_guide))
            nrow += 1
        A = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(nrow, N))
        self.A_lin = A
        self.Y_lin = np.concatenate(Y)
        self.sw_lin = np.sqrt(np.concatenate(wts))
        self.H_lin = (A.T @ sp.diags(self.sw_lin ** 2) @ A).tocoo()
        self._H_lin_diag = np.repeat(self.H_lin.tocsr().diagonal(), 3)  # per dof (LM scaling)
        if pb.guide is not None:
            self.guide_pts = self._to_internal(pb.guide.points)
            self.guide_ids = np.arange(1, m) * n + pb.guide.column
        else:
            self.guide_ids = np.zeros(0, int)

    def _build_system(self, backend):
        pb = self.problem
        S = self.lay.S
        a, b = linsys.stencil_pairs(S)
        H = self.H_lin
        pairs = (np.concatenate([a, H.row]), np.concatenate([b, H.col]))
        self.sys = linsys.make_system(pb.m, pb.n, pairs, backend)
        # scatter of the per-vertex Schur blocks M_st (slot pairs s <= t,
        # vertex-last: schur.local_blocks) into the storage: each as the
        # block (S_s, S_t) and, for s != t, transposed as (S_t, S_s), where
        # the storage keeps them (a symmetric storage keeps one of the two)
        s_, t_ = np.array(schur.SLOT_PAIRS).T
        direct = self.sys.block_index(S[:, s_], S[:, t_])  # (K, 28, 3, 3)
        mirror = self.sys.block_index(S[:, t_], S[:, s_]).transpose(0, 1, 3, 2)
        mirror[:, s_ == t_] = self.sys.size  # a diagonal block only once
        self.scatter = sum(scatter_matrix(i.transpose(1, 2, 3, 0).reshape(1, -1), self.sys.size)
                           for i in (direct, mirror)).tocsr()
        self._refresh_linear()
        self.idx_diag = self.sys.diag_index()
        # per-vertex blocks are computed in chunks that stay in cache (a
        # 200 x 200 web's blocks take 140 MB at once)
        lay = self.lay
        self._pos_rows = lay.pos_rows
        self._chunks = [
            (slice(a, min(a + CHUNK, lay.K)),
             EN.Layout(lay.kind, lay.m, lay.n, lay.geo, lay.asy, lay.S[a:a + CHUNK]))
            for a in range(0, max(lay.K, 1), CHUNK)]
        self.dof_local = (3 * S[:, :, None] + np.arange(3)).reshape(S.shape[0], -1)
        self._plan = schur.plan(lay)
        self._ws = schur.Workspace()  # the assembled per-vertex arrays
        # per vertex range what the LM's second right-hand side needs; the
        # temporaries are shared (a 200 x 200 web: ~130 MB less)
        self._ws_chunk = {sl.start: schur.Workspace() for sl, _ in self._chunks}
        self._ws_scratch = schur.Workspace()
        if self.guide_ids.size:
            self.idx_guide = self.sys.block_index(self.guide_ids, self.guide_ids)

    def _refresh_linear(self):
        """The constant linear part (fairness, approximation, targets) in the
        system's storage. Its pattern is in the system's from the start
        (fairness neighbours and every diagonal block), so changing targets
        never needs a new pattern."""
        H = self.H_lin
        li = self.sys.block_index(H.row, H.col)  # (nnz, 3, 3)
        self.data_lin = np.bincount(li.ravel(), weights=(H.data[:, None, None] * np.eye(3)).ravel(),
                                    minlength=self.sys.size + 1)

    def set_targets(self, ids, positions):
        """Replace the point targets (dragged or pinned vertices; input units)
        and keep the current state, auxiliaries, pattern and damping: what a
        drag tool calls on every mouse move before a few warm-started steps.

        ids: (k,) flat vertex ids (i = r n + c); positions: (k, 3) in input
        units."""
        pb = self.problem
        ids = np.asarray(ids, int).ravel()
        pos = np.asarray(positions, float).reshape(-1, 3)
        if ids.size != pos.shape[0]:
            raise ValueError(f"{ids.size} target ids but {pos.shape[0]} target positions")
        if ids.size and (ids.min() < 0 or ids.max() >= pb.m * pb.n):
            raise ValueError(f"target vertex ids must lie in 0..{pb.m * pb.n - 1}")
        if not np.all(np.isfinite(pos)):
            raise ValueError("target positions must be finite")
        pb.target_ids, pb.target_pos = ids, pos
        self._build_linear()
        self._refresh_linear()
        self._E = self._energy(self.X, self.aux)
        self.best = (self._E["total"], self.X.copy(), self.aux.copy())

    # -------------------------------------------------------------- energy
    def _guide_terms(self, X):
        """Guide residuals sqrt(3 w) (p - g) per guided row (Eq. 18: with g the
        foot point, (p - g) is orthogonal to the tangent t, so the paper's two
        terms sum to 3 |p - g|^2), and their Jacobians sqrt(3 w)(I - t t^T).
        Vertices whose foot would lie beyond the guide's end are skipped."""
        G = self.guide_pts
        p = X[self.guide_ids]  # (R, 3)
        a, d = G[:-1], np.diff(G, axis=0)  # segments
        dd = np.einsum("sj,sj->s", d, d)
        t = np.clip(np.einsum("rsj,sj->rs", p[:, None] - a[None], d) / dd, 0.0, 1.0)
        foot = a[None] + t[..., None] * d[None]
        dist = np.linalg.norm(p[:, None] - foot, axis=2)
        s = np.argmin(dist, axis=1)
        rr = np.arange(p.shape[0])
        ts = t[rr, s]
        beyond = (s == G.shape[0] - 2) & (ts >= 1.0)
        g = foot[rr, s]
        tan = d[s] / np.sqrt(dd[s])[:, None]
        inside = (ts > 0.0) & (ts < 1.0)
        c = np.sqrt(3 * self.w_guide)
        res = c * (p - g)
        J = c * (np.eye(3)[None] - inside[:, None, None] * tan[:, :, None] * tan[:, None, :])
        res[beyond] = 0.0
        J[beyond] = 0.0
        return res, J

    def _residuals(self, X, aux, lay=None, jac=True):
        """Web-energy residuals (K, R) and Jacobians Jp (K, R, 7, 3), Ja (K, R, A)
        of the interior vertices of ``lay`` (default: all)."""
        lay = lay or self.lay
        if self.energy == "angle":
            if not jac:
                return EN.angle_residuals(X, lay, False)
            r, Jp = EN.angle_residuals(X, lay)
            return r, Jp, np.zeros(r.shape + (0,))
        if not jac:  # the energy and the LM's residuals: the faster evaluation
            return schur.residuals(X, aux, lay, self._plan)  # the plan depends on the kind only
        return EN.residuals(X, aux, lay, jac)

    def _energy(self, X, aux):
        """Energy parts at (X, aux): E_c (or E_angle), weighted E_fair etc., total."""
        r = self._residuals(X, aux, jac=False)
        Ec = float(np.einsum("kr,kr->", r, r))
        rl = self.A_lin @ X - self.Y_lin
        fair = rl[:self._n_fair]  # unweighted second differences (targets 0), internal units
        fair = float(np.einsum("kj,kj->", fair, fair)) * self.L ** 2 / (self.problem.m * self.problem.n)
        rl *= self.sw_lin[:, None]
        El = float(np.einsum("kj,kj->", rl, rl))
        Eg = 0.0
        if self.guide_ids.size:
            rg, _ = self._guide_terms(X)
            Eg = float(np.einsum("kj,kj->", rg, rg))
        tot = Ec + El + Eg
        # the web residuals stay with the state they belong to: an accepted LM
        # trial becomes the current state, whose residuals the next
        # iteration needs (_linearization)
        return {"E_c": Ec, "E_lin": El, "E_guide": Eg, "total": tot, "E_fair_per_vertex": fair,
                "_r": (X, aux, r)}

    # ---------------------------------------------------------------- step
    def _assemble(self, mu_p, mu_a):
        """Schur-reduced normal equations at the current state.

        Returns (data, rhs, zg, g_full_p, ga): storage data of
        S = H_pp - H_pa H_aa^-1 H_ap, its right-hand side, and what the
        auxiliaries' back substitution needs besides the factors and
        Jacobians the per-vertex workspaces keep (see :meth:`_local_blocks`):
        da = -(zg + H_aa^-1 Ja_p^T (Jp dp_loc)).
        """
        K, A = self.lay.K, self.aux.shape[1]
        # the per-vertex arrays are reused from iteration to iteration
        # (schur.Workspace); what is returned lives until the next assembly
        ws = self._ws
        M = ws.get("M", (len(schur.SLOT_PAIRS), 3, 3, K))
        rhs_loc = ws.get("rhs_loc", (K, 21))
        gp = ws.get("gp", (K, 21))
        ga = ws.get("ga", (K, A))
        zg = ws.get("zg", (K, A))
        for sl, sub in self._chunks:
            self._local_blocks(sub, sl, mu_a, M[..., sl], rhs_loc[sl], gp[sl], ga[sl], zg[sl])
        data = self.scatter @ M.reshape(-1)
        g_common = self._add_common_terms(data, mu_p)
        N3 = 3 * self.problem.m * self.problem.n
        rhs = np.bincount(self.dof_local.ravel(), weights=rhs_loc.ravel(), minlength=N3) - g_common
        g_full_p = np.bincount(self.dof_local.ravel(), weights=gp.ravel(), minlength=N3) + g_common
        return data, rhs, zg, g_full_p, ga

    def _add_common_terms(self, data, mu_p):
        """Add the terms every energy shares to the storage ``data``: the
        constant linear part (fairness, approximation, targets), the position
        damping and the guide's Gauss-Newton blocks. Returns their gradient
        (3N,): A^T W (A X - Y) plus the guide's J^T r."""
        data += self.data_lin
        data[self.idx_diag] += mu_p
        rl = (self.A_lin @ self.X - self.Y_lin) * (self.sw_lin ** 2)[:, None]
        g = (self.A_lin.T @ rl).ravel()
        if self.guide_ids.size:
            rg, Jg = self._guide_terms(self.X)
            Hg = np.transpose(Jg, (0, 2, 1)) @ Jg
            np.add.at(data, self.idx_guide.ravel(), Hg.ravel())
            gg = np.einsum("rji,rj->ri", Jg, rg)
            dofs = (3 * self.guide_ids[:, None] + np.arange(3)).ravel()
            np.add.at(g, dofs, gg.ravel())
        return g

    def _local_blocks(self, lay, sl, mu_a, M, rhs_loc, gp, ga, zg):
        """Per-vertex Schur blocks of the interior vertices ``sl`` (layout
        ``lay``), written into the given output slices.

        With Jp the Jacobian of the position-dependent residuals (P of them)
        and Ja_p its auxiliary part, H_pa = Jp^T Ja_p, so the Schur complement
        is M = Jp^T (I - Ja_p H_aa^-1 Ja_p^T) Jp: a P x P weight between two
        thin products instead of 21 x A x 21 (P = 8 of 15 residuals for GGG).
        Stored for the back substitution: zg = H_aa^-1 g_a (K, A) and, in
        the vertex range's workspace, the factors of H_aa and the position
        Jacobian. M holds the blocks of :data:`solver.schur.SLOT_PAIRS`
        (28, 3, 3, K). E_c goes through the closed-form
        elimination of :mod:`solver.schur`; E_angle has no auxiliaries, so
        its blocks are plain Jp^T Jp."""
        if self.energy == "osculating":
            schur.local_blocks(self.X, self.aux[sl], lay, self._plan, mu_a,
                               (M, rhs_loc, gp, ga, zg), self._ws_chunk[sl.start],
                               self._ws_scratch)
            return
        r, Jp, _ = self._residuals(self.X, self.aux[sl], lay)
        K, R = r.shape
        Jp = Jp.reshape(K, R, 21)
        JpT = np.ascontiguousarray(Jp.transpose(0, 2, 1))  # contiguous: batched matmul is 10x faster
        gp[:] = (JpT @ r[:, :, None])[:, :, 0]
        full = (JpT @ Jp).reshape(K, 7, 3, 7, 3)
        for p, (s, t) in enumerate(schur.SLOT_PAIRS):
            M[p] = full[:, s, :, t, :].transpose(1, 2, 0)
        rhs_loc[:] = -gp

    def _solve_step(self, mu_p, mu_a):
        t0 = time.perf_counter()
        data, rhs, zg, gp, ga = self._assemble(mu_p, mu_a)
        t1 = time.perf_counter()
        dp = self.sys.solve(data, rhs)
        if self.aux.shape[1]:
            jdp = self._jp_mul(dp)
            da = self._aux_back_substitution(jdp, zg)
            self._jdp = jdp  # Jp dp: the position part of J h (the LM acceleration)
        else:  # E_angle: no auxiliaries, and its LM keeps its own Jacobian
            da = np.empty_like(self.aux)
        t2 = time.perf_counter()
        self.timing["assembly"] += t1 - t0
        self.timing["solve"] += t2 - t1
        return dp.reshape(-1, 3), da, gp, ga

    def _jp_mul(self, x):
        """Jp x (K, P) of E_c's position rows for positions x (3N,), with the
        Jacobians of the last assembly."""
        xl = x[self.dof_local]
        out = np.empty((xl.shape[0], len(self._pos_rows)))
        for sl, _ in self._chunks:
            out[sl] = schur.jp_mul(self._ws_chunk[sl.start].grads, self._plan, xl[sl])
        return out

    def _aux_back_substitution(self, jdp, zg):
        """The auxiliaries' part of a step, da = -(zg + H_aa^-1 Ja_p^T jdp)
        (K, A), per vertex range with the factors of the last assembly;
        jdp (K, P) = Jp dp of the step's positions."""
        da = np.empty_like(self.aux)
        for sl, _ in self._chunks:
            da[sl] = schur.aux_step(self._ws_chunk[sl.start], self.aux[sl], self._plan,
                                    jdp[sl], zg[sl])
        return da

    def _record(self, E, mu, step, accepted):
        rec = {"iteration": self.nit, "E_c": E["E_c"], "E_total": E["total"],
               "E_fair_per_vertex": E["E_fair_per_vertex"],
               "damping": float(mu), "step": float(step), "accepted": bool(accepted)}
        self.history.append(rec)
        return rec

    def step(self) -> dict:
        """One iteration of the chosen rule; returns its history record."""
        self.nit += 1
        # degenerate vertices can overflow inside a step; every step checks
        # its result for non-finite values and breaks down cleanly instead
        with blas_threads(), np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            if self.rule == "gn":
                return self._step_gn()
            if self.rule == "lmcap":
                return self._step_lmcap()
            return self._step_lm()

    def _keep_best(self, E):
        if np.isfinite(E["total"]) and E["total"] < self.best[0]:
            self.best = (E["total"], self.X.copy(), self.aux.copy())

    def _bounded_step(self, mu_p, mu_a, scale=1.0):
        """The damped step (positions (N, 3), auxiliaries (K, A)) times
        ``scale``, shortened to ``max_step`` if longer: the growth rule's step
        (also the capped LM's and the drag's). Returns (dp, da, gp, ga, norm);
        raises _Breakdown (keeping the state; the message says why) if the
        solve fails or the step is not finite."""
        try:
            dp, da, gp, ga = self._solve_step(mu_p, mu_a)
        except np.linalg.LinAlgError as exc:
            # LAPACK's own words ("the 628-th leading minor ...") tell a user
            # nothing; the cause is the web or the weights
            raise _Breakdown("the linear system became singular: a degenerate web (coinciding "
                             "vertices) or extreme λ weights") from exc
        if scale != 1.0:
            dp *= scale
            da *= scale
        norm = float(np.sqrt(np.einsum("ij,ij->", dp, dp) + np.einsum("ij,ij->", da, da)))
        if not np.isfinite(norm):
            raise _Breakdown("non-finite step")
        if norm > self.max_step:
            dp *= self.max_step / norm
            da *= self.max_step / norm
            norm = self.max_step
        return dp, da, gp, ga, norm

    def _step_gn(self):
        dp, da, _, _, norm = self._bounded_step(self.mu_pos, self.mu_aux, self.step_scale)
        self.X = self.X + dp
        self.aux = self.aux + da
        E = self._energy(self.X, self.aux)
        if not np.isfinite(E["total"]):
            raise _Breakdown("energy became non-finite")
        self._E = E
        self._keep_best(E)
        # GN has no acceptance test: the current state is the iterate, but the
        # best one is what callers get if they stop here.
        return self._record(E, self.mu_pos, norm, True)

    def _step_lm(self):
        """One LM iteration: damped GN steps (damping mu D, D the Marquardt
        scaling) with geodesic acceleration, until one lowers the total energy
        (Madsen-Nielsen gain ratio and damping update)."""
        E0 = self._E
        lin = self._linearization()
        if self.mu is None:
            self.mu = self.lm_tau
        for _ in range(30):
            mu_p, mu_a = self.mu * self.scale_pos, self.mu * self.scale_aux
            try:
                dp, da, gp, ga = self._solve_step(mu_p, mu_a)
                step = self._accelerated(lin, dp, da, mu_a)
            except np.linalg.LinAlgError:
                step = None
            if step is None:  # singular, or the acceleration says: too far
                self.mu *= self.nu
                self.nu *= 2
                continue
            Xn, An = self.X + step[0], self.aux + step[1]
            En = self._energy(Xn, An)
            if self.reproject and self.energy == "osculating" and np.isfinite(En["total"]):
                An, _ = EN.minimize_aux(Xn, self.lay, An, iterations=self.reproject)
                En = self._energy(Xn, An)
            # gain ratio with F = E / 2 and the model's decrease for the
            # velocity h: 1/2 h^T (mu D h - g)
            h = np.concatenate([dp.ravel(), da.ravel()])
            g = np.concatenate([gp, ga.ravel()])
            muh = np.concatenate([mu_p * dp.ravel(), mu_a * da.ravel()])
            pred = 0.5 * float(h @ (muh - g))
            actual = 0.5 * (E0["total"] - En["total"])
            rho = actual / pred if pred > 0 else -1.0
            norm = float(np.sqrt(np.sum(step[0] ** 2) + np.sum(step[1] ** 2)))
            if np.isfinite(En["total"]) and rho > 0:
                self.X, self.aux, self._E = Xn, An, En
                self.mu *= max(1 / 3, 1 - (2 * rho - 1) ** 3)
                self.nu = 2.0
                self._keep_best(En)
                return self._record(En, self.mu, norm, True)
            self.mu *= self.nu
            self.nu *= 2
            if norm < 1e-14 * (1 + float(np.linalg.norm(self.X))):
                break
        return self._record(E0, self.mu, 0.0, False)

    def _step_lmcap(self):
        """LM with the damping capped at the growth damping ``mu_pos``.

        Madsen-Nielsen updates below the cap; a step rejected at the cap is
        taken anyway (bounded by ``max_step``, as the growth rule does), so
        rejections cannot push the damping above the fairness stiffness and
        freeze the modes only fairness controls."""
        cap = self.mu_pos
        if self.mu is None:
            self.mu = cap
        E0 = self._E
        for _ in range(30):
            mu = min(self.mu, cap)
            dp, da, gp, ga, norm = self._bounded_step(mu, max(mu, self.mu_aux))
            h = np.concatenate([dp.ravel(), da.ravel()])
            Xn, An = self.X + dp, self.aux + da
            En = self._energy(Xn, An)
            pred = 0.5 * float(h @ (mu * h - np.concatenate([gp, ga.ravel()])))
            rho = 0.5 * (E0["total"] - En["total"]) / pred if pred > 0 else -1.0
            ok = np.isfinite(En["total"]) and rho > 0
            if ok or mu >= cap:
                if not np.isfinite(En["total"]):
                    raise _Breakdown("energy became non-finite")
                self.X, self.aux, self._E = Xn, An, En
                if ok:
                    self.mu = mu * max(1 / 3, 1 - (2 * rho - 1) ** 3)
                    self.nu = 2.0
                self._keep_best(En)
                return self._record(En, mu, norm, bool(ok))
            self.mu = mu * self.nu
            self.nu *= 2
        return self._record(E0, self.mu, 0.0, False)

    def _linearization(self):
        """The web energy's residuals at the current state, shared by every
        trial of one LM iteration (:class:`_Linearization`), and the
        Marquardt scaling updated with the diagonal of J^T J (for E_c: at the
        current state in the first iteration, then at the last assembly's). E_c's
        Jacobians stay in the assembly (:mod:`solver.schur`), which keeps
        what a second right-hand side needs; energies without auxiliaries
        (E_angle, E_iso) keep their position Jacobians here."""
        K, A = self.aux.shape
        if self.energy == "osculating":
            X, aux, r = self._E.get("_r", (None, None, None))
            if X is not self.X or aux is not self.aux:
                r = self._residuals(self.X, self.aux, jac=False)
            lin = _Linearization(r, self._pos_rows)
            if self.scale_pos is None:  # the first iteration: this state's diagonals
                d = np.zeros((K, 21))
                amax = 0.0
                for sl, sub in self._chunks:
                    d[sl], am = schur.diagonals(self.X, self.aux[sl], sub, self._plan)
                    amax = max(amax, am)
            else:
                # later: those of the last assembly (the state one iteration
                # back), which it computed anyway; a running maximum lags
                # little, and a separate pass cost ~1.5 ms an iteration
                d = np.empty((K, 21))
                for sl, _ in self._chunks:
                    d[sl] = schur.jp_diag(self._ws_chunk[sl.start].grads, self._plan)
                amax = max(self._ws_chunk[sl.start].aux_diag_max for sl, _ in self._chunks)
            self._update_scaling(d, amax)
            return lin
        r, Jp, _ = self._residuals(self.X, self.aux)
        lin = _Linearization(r, np.arange(r.shape[1]), Jp.reshape(r.shape + (-1,)))
        self._update_scaling(np.einsum("kpj,kpj->kj", lin.Jp, lin.Jp), 0.0)
        return lin

    def _update_scaling(self, d_loc, aux_max):
        """Marquardt scaling: per position dof the largest diagonal of J^T J
        seen (all terms; d_loc: the web energy's per element and local dof),
        for the auxiliaries the largest of their diagonals (one value: their
        blocks differ little). Keeping the largest (More) stops the damping
        from falling where the energy once was stiff; a floor keeps dofs that
        no term stiffens (a corner without fairness) invertible."""
        N3 = 3 * self.problem.m * self.problem.n
        d = np.bincount(self.dof_local.ravel(), weights=d_loc.ravel(), minlength=N3)
        d += self._H_lin_diag
        if self.guide_ids.size:
            _, Jg = self._guide_terms(self.X)
            d[(3 * self.guide_ids[:, None] + np.arange(3)).ravel()] += np.einsum(
                "rji,rji->ri", Jg, Jg).ravel()
        # a degenerate vertex (zero edge) must not poison the running maximum
        d = np.where(np.isfinite(d), d, 0.0)
        if self.scale_pos is not None:
            d = np.maximum(self.scale_pos, d)
        self.scale_pos = np.maximum(d, SCALE_FLOOR * max(d.max(), 1e-300))
        if self.aux.shape[1] and np.isfinite(aux_max):
            self.scale_aux = max(self.scale_aux, aux_max)

    def _accelerated(self, lin, dp, da, mu_a):
        """The trial step h + a/2 with Transtrum and Sethna's geodesic
        acceleration a (Improvements to the Levenberg-Marquardt algorithm,
        2012): the second-order correction that keeps a step along a curved
        valley of the energy. a solves the step's damped system with J^T r''
        on the right, r'' the second directional derivative of the residuals
        along h (finite difference; the linear and guide terms have none).

        Returns (positions (N, 3), auxiliaries (K, A)), or None when
        2 |a| / |h| > ACCEL_ALPHA (the step reaches beyond its second-order
        model: more damping). Without acceleration, (dp, da)."""
        if not self.accelerate:
            return dp, da
        t = ACCEL_FD
        # one-sided (Transtrum and Sethna's form): one residual evaluation,
        # J h from the step's own back substitution
        rp = self._residuals(self.X + t * dp, self.aux + t * da, jac=False)
        v = (2.0 / t) * ((rp - lin.r) / t - self._jac_vec(lin, dp, da))  # (K, R)
        if not np.all(np.isfinite(v)):
            return None
        ap, aa = self._solve_again(v, lin, mu_a)
        size_h = np.sqrt(np.sum(dp ** 2) + np.sum(da ** 2))
        size_a = np.sqrt(np.sum(ap ** 2) + np.sum(aa ** 2))
        if not np.isfinite(size_a) or 2 * size_a > ACCEL_ALPHA * size_h:
            return None
        return dp + 0.5 * ap, da + 0.5 * aa

    def _jac_vec(self, lin, dp, da):
        """J h (K, R) of the web residuals at the current state for the step
        (dp (N, 3), da (K, A)) just solved."""
        if self.aux.shape[1] == 0:
            return np.einsum("kpj,kj->kp", lin.Jp, dp.reshape(-1)[self.dof_local])
        out = np.empty((self.aux.shape[0], self.lay.n_res))
        for sl, sub in self._chunks:
            out[sl] = schur.jac_vec(self.aux[sl], sub, self._plan, self._ws_chunk[sl.start].units,
                                    self._jdp[sl], da[sl])
        return out

    def _solve_again(self, v, lin, mu_a):
        """Solve the last step's damped system (J^T J + D) x = -J^T v for other
        web-energy residuals v (K, R) (zero on the linear and guide rows),
        with the factor of the last solve and the Jacobians of the last
        assembly (the current state; ``mu_a`` is the damping it used). The
        auxiliaries are eliminated per vertex as in the step:
        y = H_aa^-1 Ja^T v, S x_p = -sum Jp^T (v - Ja y) (position rows),
        x_a = -(y + H_aa^-1 Ja_p^T Jp x_p). Returns (x_p (N, 3), x_a (K, A))."""
        N3 = 3 * self.problem.m * self.problem.n
        K, A = self.aux.shape
        if A == 0:
            w = v[:, lin.pos]
            rhs = -np.bincount(self.dof_local.ravel(),
                               weights=np.einsum("kpj,kp->kj", lin.Jp, w).ravel(), minlength=N3)
            return self.sys.solve_again(rhs).reshape(-1, 3), np.zeros_like(self.aux)
        y, jtw = np.empty((K, A)), np.empty((K, 21))
        w = v[:, self._pos_rows]
        for sl, sub in self._chunks:
            ws = self._ws_chunk[sl.start]
            y[sl] = schur.aux_solve(ws, self.aux[sl], schur.aux_jt(self.aux[sl], sub, self._plan,
                                                                   ws.units, v[sl]))
            w[sl] -= schur.aux_jp(ws.units, self._plan, y[sl])
            jtw[sl] = schur.jpt_mul(ws.grads, self._plan, w[sl])
        rhs = -np.bincount(self.dof_local.ravel(), weights=jtw.ravel(), minlength=N3)
        xp = self.sys.solve_again(rhs)
        return xp.reshape(-1, 3), self._aux_back_substitution(self._jp_mul(xp), y)

    # ----------------------------------------------------------------- run
    def iterate(self, iterations: int = 20, tolerance: float = 1e-5, rtol: float = 1e-10,
                min_iterations: int = 0):
        """Generator: up to ``iterations`` steps, yielding each history record,
        stopping early on E_c <= tolerance (if > 0), a relative change of the
        total energy below ``rtol`` (if > 0, after ``min_iterations``), an LM
        step that finds no decrease, or a breakdown. ``self.status`` and
        ``self.message`` say why it stopped. However it ends (also when the
        caller stops iterating), a GN run leaves the best state seen as the
        current state (GN iterates may rise), and a breakdown restores it."""
        iterations = _count(iterations, "iterations")
        self.status, self.message = "max_iterations", f"stopped after {iterations} iterations"
        try:
            if tolerance > 0 and self._E["E_c"] <= tolerance:
                self.status = "tolerance"
                self.message = f"E_c {self._E['E_c']:.3g} <= tolerance {tolerance:g}"
                return
            prev = self._E["total"]
            for k in range(iterations):
                try:
                    rec = self.step()
                except _Breakdown as exc:
                    self.status, self.message = "breakdown", f"{exc}; kept the best state"
                    self._restore_best()
                    return
                yield rec
                if tolerance > 0 and rec["E_c"] <= tolerance:
                    self.status = "tolerance"
                    self.message = f"E_c {rec['E_c']:.3g} <= tolerance {tolerance:g}"
                    return
                if self.rule == "lm" and not rec["accepted"]:
                    self.status, self.message = "no_progress", "no step lowers the energy any more"
                    return
                if (rtol > 0 and k + 1 >= min_iterations
                        and abs(prev - rec["E_total"]) <= rtol * max(abs(prev), 1e-300)):
                    self.status, self.message = "rtol", "relative energy change below rtol"
                    return
                prev = rec["E_total"]
        finally:
            if self.rule in ("gn", "lmcap"):
                self._restore_best()

    def _restore_best(self):
        self.X, self.aux = self.best[1].copy(), self.best[2].copy()
        self._E = self._energy(self.X, self.aux)

    def run(self, iterations: int = 20, tolerance: float = 1e-5, rtol: float = 1e-10,
            callback=None) -> SolveResult:
        """Iterate (see :meth:`iterate`) until it stops or ``callback(record)``
        returns True. Never returns NaN: on breakdown it keeps the best state."""
        t0 = time.perf_counter()
        start = self.nit
        steps = self.iterate(iterations, tolerance, rtol)
        for rec in steps:
            if callback is not None and callback(rec):
                steps.close()
                self.status, self.message = "callback", "stopped by the caller"
                break
        Ec = self._E["E_c"]
        return SolveResult(self.web, self.aux.copy(), Ec,
                           bool(tolerance > 0 and Ec <= tolerance) or (tolerance == 0 and Ec == 0),
                           self.status, self.message, self.nit - start, self.history[start:],
                           time.perf_counter() - t0)


class _Linearization:
    """What one LM iteration's trials share (see :meth:`Solver._linearization`):
    the web energy's residuals r (K, R) at the current state, the rows ``pos``
    that depend on positions and, for energies without auxiliaries, their
    position Jacobians Jp (K, P, nloc)."""

    def __init__(self, r, pos, Jp=None):
        self.r, self.pos, self.Jp = r, pos, Jp


class _Breakdown(RuntimeError):
    """Internal: the iteration cannot continue (non-finite or singular)."""
