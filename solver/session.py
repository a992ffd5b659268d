"""A web under construction: propagate rows, optimize, resume.

:class:`WebSession` holds everything needed to continue working on a web —
its positions and auxiliaries, the first-strip approximation targets, the
guide curve, weights and history — and exposes the work as *generators* that
yield after every row and every solver iteration. The command line simply
exhausts them; the Blender operators run them step by step from a modal timer
(so Esc can stop at any yield, keeping the last good state), and the drag tool
calls :meth:`WebSession.drag_step`.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from . import curves as CV
from . import energy as EN
from . import meshcheck as MC
from . import optimize as OPT
from . import propagate as PR
from . import web as W
from .errors import InputError

#: Iterations per optimization round during growth (notes: about 20 per row).
GROW_ITERATIONS = 20
#: A growth round stops once an iteration changes the total energy by less
#: than this fraction (after GROW_MIN_ITERATIONS): on curve5 at 42 rows, 3e-3
#: halves the iterations of a fixed 20 per row for E_fair 5.6e-5 instead of
#: 3.2e-5 and E_c 2.6e-8 instead of 1.3e-8 (GGG).
GROW_RTOL = 3e-3
GROW_MIN_ITERATIONS = 5
#: Rows between self-intersection checks during growth (a check costs
#: 15-30 ms at 42 x 36, so every second row adds about 0.4 s to 42 rows).
INTERSECTION_CHECK_EVERY = 2


@dataclass
class Settings:
    """Solver settings of a session (the design file's solver part)."""

    kind: str = "GGG"
    iterations: int = GROW_ITERATIONS
    tolerance: float = 1e-5
    optimize_every: int = 1
    sweeps: int = 10
    propagation: str = "paper"
    optimizer: str = "auto"
    weights: OPT.Weights = field(default_factory=OPT.Weights)
    #: weights the user gave explicitly (these are never lowered automatically)
    given: tuple = ()
    ggg_normal: str = "chord"
    #: "osculating" (paper Eq. 6, the default) or "angle" (Sauer's Eq. 23 baseline)
    energy: str = "osculating"


def _is_inner(quads, m, n):
    """Whether each quad (0-based index, any shape) lies inside the m x n web:
    it touches no boundary row or column. The gridshell is made from the
    inner vertices (paper Fig. 3c), and the boundary carries no web
    constraint, so a fold there (common at an extrapolated or guided corner)
    is no reason to stop growing."""
    r, c = np.divmod(quads, n - 1)
    return (r > 0) & (r < m - 2) & (c > 0) & (c < n - 2)


def _inner_quads(quads, m, n):
    """The quads (0-based indices) that lie inside the web (:func:`_is_inner`)."""
    q = np.asarray(quads, int).ravel()
    return q[_is_inner(q, m, n)]


def _inner_pairs(pairs, m, n):
    """The intersecting quad pairs whose quads both lie inside the web
    (:func:`_is_inner`)."""
    pairs = np.asarray(pairs, int).reshape(-1, 2)
    return pairs[_is_inner(pairs, m, n).all(axis=1)]


class WebSession:
    """State of one web.

    P: (m, n, 3) positions in input units (row 0 = V_0); appro_ids (k,) and
    appro_pos (k, 3): first-strip approximation targets (Eq. 10); guide: an
    optional :class:`solver.optimize.Guide`; L: reference length (V_0's mean
    edge length when the session was created; kept fixed so that adding rows
    does not change the units of the residuals).
    """

    def __init__(self, P, settings: Settings, appro_ids=None, appro_pos=None,
                 guide: OPT.Guide | None = None, L: float | None = None):
        P = np.asarray(P, float)
        if P.ndim != 3 or P.shape[2] != 3 or P.shape[0] < 2 or P.shape[1] < 4:
            raise InputError(f"a web needs at least 2 rows of 4 vertices, got shape {P.shape}")
        if not np.all(np.isfinite(P)):
            raise InputError("the web contains NaN or infinite coordinates")
        CV.check_magnitude(P, "the web")
        self.settings = settings
        settings.kind = W.check_kind(settings.kind)
        self.P = P.copy()
        self.appro_ids = np.zeros(0, int) if appro_ids is None else np.asarray(appro_ids, int)
        self.appro_pos = np.zeros((0, 3)) if appro_pos is None else np.asarray(appro_pos, float)
        self.guide = guide
        self.L = float(L) if L else W.reference_length(P[0])
        self.aux = None  # (K, A) for the current size, or None
        self.targets = (np.zeros(0, int), np.zeros((0, 3)))
        self.history = []
        self.seconds = {"propagation": 0.0, "optimization": 0.0}
        self.iterations = 0
        self.status = ""
        self.stopped = None  # why growth stopped early, if it did

    # ------------------------------------------------------------ accessors
    @property
    def kind(self):
        """The web type: "GGG", "AGG" or "AAG" (the settings')."""
        return self.settings.kind

    @property
    def shape(self):
        """(rows m, columns n) of the web."""
        return self.P.shape[:2]

    def problem(self, weights=None) -> OPT.Problem:
        """The :class:`solver.optimize.Problem` of the current web: its size,
        reference length, approximation set, targets and guide, with
        ``weights`` (default: the settings')."""
        m, n = self.shape
        return OPT.Problem(self.kind, m, n, self.L, weights or self.settings.weights,
                           self.appro_ids, self.appro_pos,
                           self.targets[0], self.targets[1], self.guide)

    def _aux_for_size(self):
        """Auxiliaries for the current size: keep those of existing interior
        vertices (interior ordering is row-major, so growing appends rows),
        initialise the rest from the geometry."""
        m, n = self.shape
        lay = EN.layout(self.kind, m, n)
        if self.aux is not None and self.aux.shape[0] == lay.K:
            return self.aux
        X = self.P.reshape(-1, 3)
        aux = EN.init_aux(X, lay)
        if self.aux is not None and self.aux.shape[0] < lay.K and self.aux.shape[1] == lay.n_aux:
            aux[: self.aux.shape[0]] = self.aux
        aux, _ = EN.minimize_aux(X, lay, aux, iterations=20)
        return aux

    # ----------------------------------------------------------- optimizing
    def optimize_steps(self, iterations: int, rule: str | None = None,
                       tolerance: float | None = None, weights=None, rtol: float = 1e-10,
                       min_iterations: int = 0, setup_marker: bool = False):
        """Generator: run up to ``iterations`` solver iterations on the whole
        web, yielding each iteration's history record. Stops early on E_c <=
        tolerance or a stalled energy. ``rule``: 'gn' or 'lm' (default: the
        settings' optimizer, 'auto' meaning 'lm', since this is a finished web).
        ``setup_marker``: also yield None once the solver is set up, before
        the first iteration (the setup costs about an iteration: a caller
        working in time slices, as Blender's modal jobs do, can return to
        the event loop between the two)."""
        iterations = OPT._count(iterations, "iterations")
        m, n = self.shape
        if min(m, n) < 3:
            return
        rule = rule or self.settings.optimizer
        if rule == "auto":
            rule = "lm"
        tol = self.settings.tolerance if tolerance is None else tolerance
        t0 = time.perf_counter()
        energy = self.settings.energy
        solver = OPT.Solver(self.problem(weights), self.P,
                            self._aux_for_size() if energy == "osculating" else None,
                            rule=rule, energy=energy)
        try:
            if setup_marker:
                self.seconds["optimization"] += time.perf_counter() - t0
                yield None
                t0 = time.perf_counter()
            for rec in solver.iterate(iterations, tol, rtol, min_iterations):
                self.iterations += 1
                rec = dict(rec, rows=m)
                self.history.append(rec)
                self._take(solver)
                self.seconds["optimization"] += time.perf_counter() - t0
                yield rec
                t0 = time.perf_counter()
            self.status = solver.status if solver.status != "breakdown" else \
                f"breakdown: {solver.message}"
        finally:
            self._take(solver, best=True)
            self.seconds["optimization"] += time.perf_counter() - t0

    def _take(self, solver, best=False):
        if solver.energy != "osculating":  # no E_c auxiliaries to keep
            self.P = solver.web if best else solver._to_input(solver.X).reshape(self.P.shape)
            self.aux = None
            return
        if best:
            self.P = solver.web
            self.aux = solver.best_aux.copy()
        else:
            self.P = solver._to_input(solver.X).reshape(self.P.shape)
            self.aux = solver.aux.copy()

    def hold(self, ids, positions=None):
        """Keep the vertices ``ids`` (flat indices) where they are now, or at
        ``positions`` ((k, 3), the user's own edit, when a solve left them
        short of it): as approximation targets (Eq. 10, weight λ_appro) for
        later Optimize and Propagate rounds. Approximated ones get the new
        target; the others join the approximation set. The edits of a drag or
        of Re-solve Keeping Edits are held so; without it fairness pulled an
        interior edit 30-84 % back on the next Propagate."""
        ids = np.asarray(ids, int).ravel()
        X = self.P.reshape(-1, 3).copy()
        if positions is not None:
            X[ids] = np.asarray(positions, float).reshape(-1, 3)
        ids = np.unique(ids)
        if ids.size == 0:
            return
        a = np.asarray(self.appro_ids, int).ravel()
        pos = np.array(self.appro_pos, float).reshape(-1, 3)
        hit = np.isin(a, ids)
        pos[hit] = X[a[hit]]
        new = ids[~np.isin(ids, a)]
        self.appro_ids = np.concatenate([a, new])
        self.appro_pos = np.concatenate([pos, X[new]])

    def optimize(self, iterations: int, **kw):
        """Run :meth:`optimize_steps` to the end; returns the records."""
        return list(self.optimize_steps(iterations, **kw))

    # ----------------------------------------------------------- propagating
    def grow_steps(self, rows: int, before: bool = False):
        """Generator: add ``rows`` rows, optimizing the whole web after every
        ``optimize_every`` rows with the growth rule (fixed-damping GN unless
        the optimizer is forced). Yields ("row", m) after each new row and
        ("iteration", record) after each solver iteration. Every
        INTERSECTION_CHECK_EVERY rows the web is checked for self-intersection
        and folds (:meth:`_inner_fault`); if its inner part is still faulty at
        the next check (or at the last row), growth stops, the web goes back
        to the last clean check, ("stopped", message) is yielded and
        ``self.stopped`` says why. ("setup", m) before a round's first
        iteration and ("check", m) before a check mark where slices of the
        work can end (callers that only want the result ignore them).

        ``before=True`` grows on the other side of V_0: new rows go before
        row 0 (so row indices of existing vertices shift by one per row; the
        approximation targets follow). Not with a guide curve, which steers
        the rows after V_0."""
        rows = OPT._count(rows, "rows")
        st = self.settings
        rule = "gn" if st.optimizer == "auto" else st.optimizer
        if before and self.guide is not None:
            raise InputError("a guide curve steers the rows after V_0: grow before V_0 without it")
        n = self.shape[1]
        # the web as it was at the last clean check: later rounds move every
        # row, so the rows kept on a stop must be these, not a truncation of
        # the folded web (which was seen to keep the fold)
        clean, suspect, checked = self._snapshot(), False, False
        self.stopped = None
        # Closed early (Esc), the generator keeps the web of the last finished
        # round: a row that no round has optimized yet is a raw propagation
        # (81.9 degrees of angle error against 0.04), not "the best state".
        round_start = self._snapshot()
        pending, inner = False, None
        try:
            for k in range(rows):
                t0 = time.perf_counter()
                q = PR.propagate_row(self.P, self.kind, method=st.propagation, sweeps=st.sweeps,
                                     ggg_normal=st.ggg_normal, reverse=before)
                if not np.all(np.isfinite(q)):
                    raise InputError(f"propagation of row {self.shape[0]} failed (non-finite vertices)")
                if before:
                    self.P = np.concatenate([q[None], self.P], axis=0)
                    self.appro_ids = self.appro_ids + n
                    self.aux = None  # interior vertices are renumbered
                else:
                    self.P = np.concatenate([self.P, q[None]], axis=0)
                self.seconds["propagation"] += time.perf_counter() - t0
                pending = st.iterations > 0
                yield ("row", self.shape[0])
                last = k == rows - 1
                if st.iterations > 0 and ((k + 1) % max(st.optimize_every, 1) == 0 or last):
                    # Growth rounds do not stop on E_c: a web whose E_c is already
                    # small may still be far from fair, and fairness is what keeps
                    # the next rows stable (stopping on E_c gave 5x worse fairness
                    # and a larger web on curve5). They stop when the total energy
                    # settles (GROW_RTOL) or at the iteration cap.
                    rtol = GROW_RTOL if st.tolerance > 0 else 0.0
                    inner = self.optimize_steps(st.iterations, rule=rule, tolerance=0.0,
                                                rtol=rtol, min_iterations=GROW_MIN_ITERATIONS,
                                                setup_marker=True)
                    for rec in inner:
                        if rec is not None:
                            pending = False  # from here the round's own cleanup keeps its best state
                        yield ("setup", self.shape[0]) if rec is None else ("iteration", rec)
                    inner = None
                    round_start = self._snapshot()
                    if self.status.startswith("breakdown"):
                        # growing on from a failed solve only piles rows on the
                        # fault, and the stop then blamed a fold
                        why = self.status.split(": ", 1)[-1].removesuffix("; kept the best state")
                        pending = False  # _stop's web is the one to keep, closed here or not
                        self._stop(f"the solver broke down ({why})", clean, checked)
                        yield ("stopped", self.stopped)
                        return
                if (k + 1) % INTERSECTION_CHECK_EVERY == 0 or last:
                    yield ("check", self.shape[0])  # a time slice ends here: the check costs too
                    # a fold that the next rounds smooth out is common near the
                    # extrapolated corners early in growth: stop only when it is
                    # still there at the next check (or at the end)
                    fault = self._inner_fault()
                    if fault is None:
                        clean, suspect, checked = self._snapshot(), False, True
                    elif suspect or last:
                        pending = False  # _stop's web is the one to keep, closed here or not
                        self._stop(fault, clean, checked)
                        yield ("stopped", self.stopped)
                        return
                    else:
                        suspect = True
        except GeneratorExit:
            if inner is not None:
                inner.close()  # its cleanup takes its best state first
            if pending:
                self.P, self.aux, self.appro_ids = round_start
            raise

    def _snapshot(self):
        """What :meth:`_stop` restores: copies of the positions, auxiliaries
        and approximated vertex ids."""
        return (self.P.copy(), None if self.aux is None else self.aux.copy(),
                self.appro_ids.copy())

    def _inner_fault(self):
        """What is wrong with the inner part of the web, or None: its
        triangles cross, or a quad is flipped (a fold whose triangles share
        vertices, so no crossing test sees it; an AGG web from curve5 folds
        so along its first strip at 32 rows and crosses only at 38)."""
        m, n = self.shape
        pairs = _inner_pairs(MC.self_intersections(self.P), m, n)
        if len(pairs):
            q = int(pairs[0][1])
            return (f"the web intersects itself near row {q // (n - 1) + 1} "
                    f"(quads {int(pairs[0][0])} and {q})")
        flipped = _inner_quads(MC.flipped_faces(self.P), m, n)
        if len(flipped):
            q = int(flipped[0])
            return f"the web folds over near row {q // (n - 1) + 1} (quad {q} is flipped)"
        return None

    def _stop(self, fault, clean, checked=True):
        """The web's inner part is faulty (``fault``, from :meth:`_inner_fault`,
        or a solver breakdown): go back to the web of the last clean check
        (``clean``, from :meth:`_snapshot`; ``checked`` False: the web growth
        started from, which no check has seen) and say so in ``self.stopped``."""
        m = self.shape[0]
        self.P, self.aux, self.appro_ids = clean
        kept = (f"kept the {self.shape[0]} rows of the last clean check" if checked
                else f"kept the {self.shape[0]} rows growth started from")
        fixes = ["change the first strip (side, width, tilt)",
                 "adjust the guide curve (its angle and rotation)" if self.guide is not None
                 else "steer with a guide curve" if self.kind != "AAG" else None,
                 "optimize after every row" if self.settings.optimize_every > 1 else None,
                 "grow fewer rows"]
        fixes = [x for x in fixes if x]
        advice = ", ".join(fixes[:-1]) + " or " + fixes[-1]
        self.stopped = (f"growth stopped: at {m} rows {fault}; {kept}. "
                        f"{advice[0].upper()}{advice[1:]}")
        self.status = "growth stopped"

    def grow(self, rows: int):
        """Run :meth:`grow_steps` to the end; returns its events."""
        return list(self.grow_steps(rows))

    # ------------------------------------------------------------- dragging
    def drag_step(self, pinned, targets, **kw):
        """One drag step (:func:`solver.drag.drag_step`): pinned vertex ids and
        targets ({vertex: point} or (ids, points)) -> the updated web, also
        stored in ``self.P``. Keyword arguments as :class:`solver.drag.Drag`."""
        from . import drag as DR

        return DR.drag_step(self, pinned, targets, **kw)

    def start_drag(self, vertex, pinned=(), **kw):
        """A :class:`solver.drag.Drag` on this web (press); its ``move``,
        ``commit`` and ``cancel`` update this session."""
        from . import drag as DR

        return DR.Drag(self, vertex, pinned, **kw)

    # ------------------------------------------------------------ reporting
    def evaluate(self, diagonal="main") -> EN.Evaluation:
        """:func:`solver.energy.evaluate` of the current web (positions only)."""
        return EN.evaluate(self.P, self.kind, diagonal)
