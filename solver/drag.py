"""Interactive vertex dragging (issue 4, paper §4): the solver side of the
Drag Web Vertex tool, with no ``bpy``.

A drag is one press-move-release cycle on a web (:class:`Drag`):

* at press, a :class:`solver.optimize.Solver` is built once for the web's
  current state with the dragged vertex as a point target (E_ver, paper
  Eq. 24) and is kept alive; every mouse move replaces the target
  (``set_targets``, no new pattern) and runs ``iterations`` (3) warm-started
  damped Gauss-Newton steps (rule 'gn') on the *current* state, so a move
  costs only the iterations;
* pinned vertices are held exactly (their step is eliminated from the normal
  equations), the dragged vertex is pulled with weight λ_target;
* a dragged or pinned vertex inside the approximated rows wins over the
  approximation: it is dropped from the approximation set while it is
  targeted (the paper's code silently ignores the drag there, P12);
  ``approximate=False`` switches the first strip's approximation off so that
  the first curve itself can be edited (paper Fig. 13 a-b);
* ``isometric=True`` (GGG only) replaces E_c by E_iso (Eq. 24,
  :mod:`solver.iso`), and its 3 steps per move are LM steps that must lower
  the energy (without geodesic acceleration): under a pull no isometry can
  follow, the growth rule's steps let the diagonals drift by percents;
  afterwards :func:`solver.iso.polish` returns the web to an accurate GGG web;
* :meth:`Drag.cancel` restores the web (positions, auxiliaries, targets) bit
  for bit from the copy taken at press; :meth:`Drag.commit` keeps the result.

:func:`drag_step` is the same as one plain function (state, pinned ids,
targets -> updated web). The pick / view-plane maths the Blender operator
needs (nearest vertex to the mouse, target point in the view plane through
the picked vertex) are :func:`project`, :func:`pick_vertex` and
:func:`view_plane_point`; they take the 4x4 perspective matrix
(``rv3d.perspective_matrix``) and the region size, and follow
``bpy_extras.view3d_utils``.
"""
from __future__ import annotations

import numpy as np

from . import energy as EN
from . import optimize as OPT
from .errors import InputError

#: Solver iterations per mouse move.
DRAG_ITERATIONS = 3
#: Diagonal added to the normal equations at pinned degrees of freedom (their
#: step is then set to exactly zero); large against any stiffness of the web.
PIN_STIFFNESS = 1e12


# ---------------------------------------------------------------------------
# the solver kept alive during a drag
# ---------------------------------------------------------------------------

class _Pins:
    """Mixin: exact pins and a cheap target update for a Solver subclass."""

    def _init_pins(self, pinned):
        self.pinned = np.asarray(pinned, int).ravel()
        self._pin_dofs = (3 * self.pinned[:, None] + np.arange(3)).ravel()

    def set_pinned(self, pinned):
        self._init_pins(pinned)

    def _assemble(self, mu_p, mu_a):
        out = super()._assemble(mu_p, mu_a)
        if self.pinned.size:
            data, rhs = out[0], out[1]
            data[self.idx_diag[self._pin_dofs]] += PIN_STIFFNESS
            rhs[self._pin_dofs] = 0.0
        return out

    def _solve_step(self, mu_p, mu_a):
        dp, da, gp, ga = super()._solve_step(mu_p, mu_a)
        if self.pinned.size:
            dp[self.pinned] = 0.0  # exactly: pinned vertices never move
        return dp, da, gp, ga

    def set_targets(self, ids, positions):
        """As :meth:`Solver.set_targets`; when the ids are unchanged (a mouse
        move) only the target positions of the linear term are replaced."""
        pb = self.problem
        ids = np.asarray(ids, int).ravel()
        pos = np.asarray(positions, float).reshape(-1, 3)
        same = (ids.size == pos.shape[0] and ids.shape == np.shape(pb.target_ids)
                and np.array_equal(ids, pb.target_ids) and np.all(np.isfinite(pos)))
        if not same:
            return super().set_targets(ids, positions)
        pb.target_pos = pos
        k = ids.size
        end = self.Y_lin.shape[0] - (1 if pb.guide is not None else 0)
        self.Y_lin[end - k:end] = self._to_internal(pos)
        # the state before the steps is the fallback (its energy is only
        # needed if a step breaks down, so it is not evaluated here)
        self.best = (np.inf, self.X.copy(), self.aux.copy())

    def set_approximation(self, ids, positions):
        """Replace the approximation set (pins toggled, approximation switched)."""
        pb = self.problem
        pb.appro_ids = np.asarray(ids, int).ravel()
        pb.appro_pos = np.asarray(positions, float).reshape(-1, 3)
        self._build_linear()
        self._refresh_linear()
        self._E = self._energy(self.X, self.aux)
        self.best = (self._E["total"], self.X.copy(), self.aux.copy())

    def drag_steps(self, k):
        """k damped Gauss-Newton steps of the growth rule (as ``step()`` with
        rule 'gn': step x 0.75, bounded, no acceptance test) without the
        per-iteration energy and history record, which a mouse move does not
        need; the energy is evaluated once at the end. Raises on breakdown
        (non-finite or singular), keeping the state before the failed step.

        With rule 'lm' (the isometric drag, see :class:`Drag`): k LM
        iterations, each accepted only if it lowers the energy for the new
        target; a move whose steps find no decrease keeps the web."""
        from ._blas import blas_threads

        if self.rule == "lm":
            with blas_threads():
                self._E = self._energy(self.X, self.aux)  # the energy for the new target
            self._keep_best(self._E)
            for _ in range(k):
                if not self.step()["accepted"]:
                    break
            return self._E
        with blas_threads():
            for _ in range(k):
                self.nit += 1
                dp, da, *_ = self._bounded_step(self.mu_pos, self.mu_aux, self.step_scale)
                self.X = self.X + dp
                self.aux = self.aux + da
            E = self._energy(self.X, self.aux)
        if not np.isfinite(E["total"]):
            raise OPT._Breakdown("energy became non-finite")
        self._E = E
        self._keep_best(E)
        return E

    def adopt_best(self):
        """Continue from the best state seen (after a breakdown). A drag
        otherwise keeps the current GN iterate, as the growth rule does: the
        first steps after a target jump may raise the energy (E_iso's
        linearization ignores bending), the next ones bring it down."""
        self.X, self.aux = self.best[1].copy(), self.best[2].copy()
        self._E = self._energy(self.X, self.aux)


class DragSolver(_Pins, OPT.Solver):
    """:class:`solver.optimize.Solver` (full web energy) with exact pins."""

    def __init__(self, problem, P0, pinned=(), **kw):
        self._init_pins(pinned)
        super().__init__(problem, P0, **kw)


def _iso_solver_class():
    from .iso import IsoSolver

    class IsoDragSolver(_Pins, IsoSolver):
        """:class:`solver.iso.IsoSolver` with exact pins."""

        def __init__(self, problem, P0, pinned=(), **kw):
            self._init_pins(pinned)
            super().__init__(problem, P0, **kw)

    return IsoDragSolver


# ---------------------------------------------------------------------------
# input checks
# ---------------------------------------------------------------------------

def session_from_coords(coords, rows, cols, settings, appro_ids=None, appro_pos=None,
                        guide=None, L=None):
    """A :class:`solver.session.WebSession` from flat mesh coordinates (k, 3)
    and the stored grid size; InputError if k != rows x cols (the user deleted
    or added vertices) or a coordinate is not finite."""
    from .session import WebSession

    X = np.asarray(coords, float)
    rows, cols = int(rows), int(cols)
    if X.ndim != 2 or X.shape[1] != 3:
        raise InputError(f"vertex coordinates must have shape (k, 3), not {X.shape}")
    if X.shape[0] != rows * cols:
        raise InputError(f"the web has {X.shape[0]} vertices, not rows × cols = {rows} × {cols} "
                         f"= {rows * cols}: its topology was edited; reset it or build a new web")
    return WebSession(X.reshape(rows, cols, 3), settings, appro_ids, appro_pos, guide, L)


def _check_state(session):
    P = getattr(session, "P", None)
    if not isinstance(P, np.ndarray) or P.ndim != 3 or P.shape[2] != 3:
        raise InputError(f"the web state holds no (rows, cols, 3) positions (got "
                         f"{None if P is None else np.shape(P)}): rebuild the web")
    m, n, _ = P.shape
    if m < 3 or n < 3:
        raise InputError(f"dragging needs a web of at least 3 × 3 vertices, not {m} × {n}")
    EN._check_web(P)
    ids = np.asarray(session.appro_ids, int).ravel()
    if ids.size and (ids.min() < 0 or ids.max() >= m * n):
        raise InputError(f"the stored approximation set names vertex {int(ids.max())}, but the "
                         f"web has only {m * n} vertices: its state no longer matches; reset it")
    if np.asarray(session.appro_pos).reshape(-1, 3).shape[0] != ids.size:
        raise InputError("the stored approximation targets do not match their vertex ids; reset the web")
    aux = session.aux
    if aux is not None and np.asarray(aux).shape[0] != EN.layout(session.kind, m, n).K:
        raise InputError(f"the stored auxiliaries are for another web size than {m} × {n}; "
                         "reset the web")
    return m, n


def _vertex_ids(ids, N, what):
    try:
        a = np.asarray(ids, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InputError(f"{what} must be vertex indices, not {ids!r}") from None
    if a.size and (not np.all(np.isfinite(a)) or np.any(a != np.round(a))):
        raise InputError(f"{what} must be integer vertex indices, not {ids!r}")
    a = a.astype(int)
    if a.size and (a.min() < 0 or a.max() >= N):
        bad = int(a[(a < 0) | (a >= N)][0])
        raise InputError(f"{what}: vertex {bad} is out of range 0..{N - 1}")
    return a


def _points(pos, k, what):
    try:
        X = np.asarray(pos, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be 3D points, not {pos!r}") from None
    if X.size != 3 * k:
        raise InputError(f"{what}: expected {k} point(s) of 3 coordinates, got shape {X.shape}")
    X = X.reshape(k, 3)
    if not np.all(np.isfinite(X)):
        raise InputError(f"{what} contains NaN or infinite coordinates")
    return X


def _targets(targets, N):
    """targets: {vertex: (x, y, z)} or (ids, positions) -> (ids, (k, 3))."""
    if isinstance(targets, dict):
        ids = list(targets.keys())
        pos = [targets[k] for k in ids]
    else:
        try:
            ids, pos = targets
        except (TypeError, ValueError):
            raise InputError("targets must be {vertex: point} or (ids, points)") from None
    ids = _vertex_ids(ids, N, "target vertex")
    if np.unique(ids).size != ids.size:
        raise InputError("a vertex is targeted twice")
    return ids, _points(pos, ids.size, "target")


# ---------------------------------------------------------------------------
# a drag
# ---------------------------------------------------------------------------

class Drag:
    """One drag (press to release) on a :class:`solver.session.WebSession`.

    session: the web state (positions, kind, approximation targets, guide,
    weights, auxiliaries); vertex: the dragged vertex id (or several ids);
    pinned: vertex ids held exactly; approximate: keep the first strip's
    approximation (switch off to edit the first curve, Fig. 13 a-b);
    isometric: E_iso instead of E_c (GGG only); iterations: solver steps per
    move; target_weight: λ_target of the dragged vertex (default: the
    session's weights); iso_weight: w_iso; backend: linear solver back end.

    :meth:`move` writes every result into ``session.P`` (new arrays; the
    start copy is never touched), so the session always holds the web the
    user sees. :attr:`record` holds the last move's energies and timing:
    ``E_c`` and ``E_total`` are the solver's own for its state (for an
    isometric drag ``E_c`` is the weighted E_iso, also in ``E_iso``); the
    web's evaluated E_c is ``session.evaluate()``'s.
    """

    def __init__(self, session, vertex, pinned=(), *, approximate: bool = True,
                 isometric: bool = False, iterations: int = DRAG_ITERATIONS,
                 target_weight: float | None = None, iso_weight: float | None = None,
                 backend: str = "auto"):
        m, n = _check_state(session)
        N = m * n
        self.session = session
        self.m, self.n = m, n
        self.vertex = _vertex_ids(vertex, N, "dragged vertex")
        if self.vertex.size == 0:
            raise InputError("no vertex to drag")
        if np.unique(self.vertex).size != self.vertex.size:
            raise InputError("a vertex is dragged twice")
        pins = np.unique(_vertex_ids(pinned, N, "pinned vertex"))
        self.pinned = pins[~np.isin(pins, self.vertex)]
        if int(iterations) < 1:
            raise InputError(f"iterations per move must be >= 1, not {iterations}")
        self.iterations = int(iterations)
        self.isometric = bool(isometric)
        if self.isometric and session.kind != "GGG":
            raise InputError(f"isometric dragging is for GGG webs; this web is {session.kind}")
        self.approximate = bool(approximate)
        w = OPT.Weights(**vars(session.settings.weights))
        if target_weight is not None:
            if not (np.isfinite(target_weight) and target_weight > 0):
                raise InputError(f"the target weight must be positive, not {target_weight}")
            w.target = float(target_weight)
        self.weights = w
        # the start state, bit for bit (cancel restores it)
        self._start = (session.P.copy(), None if session.aux is None else np.array(session.aux),
                       tuple(np.array(t) for t in session.targets), session.status)
        P = session.P
        self.target = P.reshape(-1, 3)[self.vertex].copy()
        ids, pos = self._approximation()
        pb = OPT.Problem(session.kind, m, n, session.L, w, ids, pos,
                         self.vertex, self.target, session.guide)
        if self.isometric:
            cls = _iso_solver_class()
            kw = {} if iso_weight is None else {"w_iso": float(iso_weight)}
            # LM, not the growth rule: E_iso's residuals are quadratic in the
            # positions, and for a target the quads cannot reach isometrically
            # (any pull along the surface) the fixed-damping GN steps, with no
            # acceptance test, did not converge: the diagonals drifted 17 %
            # over a 12-move drag whatever w_iso (1.5e-4 with these LM steps,
            # 6 x 14 web; tests/solver/test_iso.py: 2.4e-3 against < 1e-3)
            self.solver = cls(pb, P, pinned=self.pinned, rule="lm", backend=backend, **kw)
            # one solve per accepted step, as the growth rule: the geodesic
            # acceleration's second residual evaluation and solve buy little
            # over 3 warm-started steps per move
            self.solver.accelerate = False
        else:
            energy = session.settings.energy
            aux = session._aux_for_size() if energy == "osculating" else None
            self.solver = DragSolver(pb, P, pinned=self.pinned, aux=aux, rule="gn",
                                     backend=backend, energy=energy)
        self.moves = 0
        self.record = {}
        self.done = False

    # -------------------------------------------------------------- helpers
    def _approximation(self):
        """The approximation set without targeted (dragged or pinned) vertices."""
        s = self.session
        ids = np.asarray(s.appro_ids, int).ravel()
        pos = np.asarray(s.appro_pos, float).reshape(-1, 3)
        if not self.approximate:
            return ids[:0], pos[:0]
        keep = ~np.isin(ids, np.concatenate([self.vertex, self.pinned]))
        return ids[keep], pos[keep]

    def _alive(self):
        if self.done:
            raise InputError("this drag has ended (committed or cancelled): start a new one")

    @property
    def web(self) -> np.ndarray:
        return self.session.P

    @property
    def start_web(self) -> np.ndarray:
        """The web when the drag started (m, n, 3), what cancel restores
        (a copy: the drag's own is kept for that)."""
        return self._start[0].copy()

    # -------------------------------------------------------------- editing
    def move(self, target) -> np.ndarray:
        """New target point(s) for the dragged vertex (input units, (3,) or
        (k, 3)); runs the iterations and returns the updated web (m, n, 3)."""
        self._alive()
        T = _points(target, self.vertex.size, "drag target")
        self.target = T
        s = self.solver
        s.set_targets(self.vertex, T)
        status = "ok"
        try:
            s.drag_steps(self.iterations)
        except OPT._Breakdown as exc:
            status = f"breakdown: {exc}; kept the state before the move's failed step"
            s.adopt_best()
        self._write_back()
        self.moves += 1
        E = s._E
        self.record = {"move": self.moves, "E_c": E["E_c"], "E_total": E["total"],
                       "status": status,
                       "distance": float(np.linalg.norm(self.session.P.reshape(-1, 3)[self.vertex] - T,
                                                        axis=1).max())}
        if self.isometric:
            self.record["E_iso"] = E["E_iso"]
        return self.session.P

    def _write_back(self):
        s, sess = self.solver, self.session
        sess.P = s._to_input(s.X).reshape(self.m, self.n, 3)
        if not self.isometric and s.energy == "osculating":
            sess.aux = s.aux.copy()

    def set_pinned(self, pinned):
        """Replace the pinned set (vertex ids; the dragged vertex is never pinned)."""
        self._alive()
        pins = np.unique(_vertex_ids(pinned, self.m * self.n, "pinned vertex"))
        self.pinned = pins[~np.isin(pins, self.vertex)]
        self.solver.set_pinned(self.pinned)
        self.solver.set_approximation(*self._approximation())

    def toggle_pin(self, vertex) -> bool:
        """Pin or unpin one vertex (Shift-click); returns whether it is now pinned."""
        v = int(_vertex_ids(vertex, self.m * self.n, "pinned vertex")[0])
        if v in self.vertex:
            raise InputError(f"vertex {v} is being dragged; it cannot be pinned")
        on = v not in self.pinned
        self.set_pinned(np.append(self.pinned, v) if on else self.pinned[self.pinned != v])
        return on

    def set_approximate(self, on: bool):
        """Switch the first strip's approximation on or off during the drag."""
        self._alive()
        self.approximate = bool(on)
        self.solver.set_approximation(*self._approximation())

    # ------------------------------------------------------------ finishing
    def commit(self, keep_edits: bool = True) -> np.ndarray:
        """End the drag keeping the result (one undo step for the operator).

        The drag's point targets are removed from the session. With
        ``keep_edits``, the dragged vertices, and with the approximation off
        every approximated vertex, are held at their committed positions
        (:meth:`WebSession.hold`), so that the next Optimize or Propagate
        does not pull the edit back."""
        self._alive()
        s = self.session
        s.targets = self._start[2]
        if keep_edits and self.moves:
            held = self.vertex if self.approximate else np.concatenate(
                [np.asarray(s.appro_ids, int).ravel(), self.vertex])
            s.hold(held)
        if self.isometric:
            s.aux = None  # E_iso carries no auxiliaries: recompute them from the geometry
        s.status = "drag"
        self.done = True
        return s.P

    def cancel(self) -> np.ndarray:
        """End the drag restoring the web exactly as it was at the press."""
        self._alive()
        P, aux, targets, status = self._start
        s = self.session
        s.P = P.copy()
        s.aux = None if aux is None else aux.copy()
        s.targets = tuple(np.array(t) for t in targets)
        s.status = status
        self.done = True
        return s.P


def drag_step(session, pinned, targets, *, iterations: int = DRAG_ITERATIONS, **kw) -> np.ndarray:
    """One drag step as a plain function: web state (a WebSession), pinned
    vertex ids and targets ({vertex: point} or (ids, points)) -> the updated
    web (m, n, 3), also stored in ``session.P``; keyword arguments as
    :class:`Drag`. On bad input an InputError is raised and the session is
    untouched. For a sequence of mouse moves keep a :class:`Drag` instead
    (it keeps its solver alive)."""
    m, n = _check_state(session)
    ids, pos = _targets(targets, m * n)
    if ids.size == 0:
        raise InputError("no target: give at least one {vertex: point}")
    d = Drag(session, ids, pinned, iterations=iterations, **kw)
    P = d.move(pos)
    d.commit(keep_edits=False)
    return P


# ---------------------------------------------------------------------------
# pick and view-plane maths (bpy_extras.view3d_utils without bpy)
# ---------------------------------------------------------------------------

def _matrix(M):
    M = np.asarray(M, float)
    if M.shape != (4, 4) or not np.all(np.isfinite(M)):
        raise InputError(f"the perspective matrix must be a finite 4 × 4 matrix, not shape {M.shape}")
    return M


def _region(size):
    w, h = (float(x) for x in size)
    if not (w > 0 and h > 0):
        raise InputError(f"the region size must be positive, not {size}")
    return w, h


def project(points, persp_matrix, region_size):
    """Region (pixel) coordinates of 3D points, as
    ``view3d_utils.location_3d_to_region_2d``: clip = M (p, 1); pixel =
    (w/2 (1 + x/w_c), h/2 (1 + y/w_c)). Returns (xy (k, 2), w_c (k,)); points
    with w_c <= 0 are behind the viewer (their xy is NaN)."""
    M = _matrix(persp_matrix)
    w, h = _region(region_size)
    X = np.asarray(points, float).reshape(-1, 3)
    clip = X @ M[:3, :3].T + M[:3, 3]
    wc = X @ M[3, :3] + M[3, 3]
    front = wc > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        ndc = clip[:, :2] / np.where(front, wc, np.nan)[:, None]
    xy = np.stack([0.5 * w * (1 + ndc[:, 0]), 0.5 * h * (1 + ndc[:, 1])], axis=1)
    return xy, wc


def pick_vertex(P, persp_matrix, region_size, mouse, radius: float | None = None):
    """Index of the web vertex nearest to the mouse (region pixels) on screen,
    among vertices in front of the viewer; ties go to the one nearer the
    viewer. ``radius``: ignore vertices farther than this many pixels.
    Returns None if no vertex qualifies.

    P: (m, n, 3) or (N, 3) mesh coordinates; ``persp_matrix``: the 4x4
    matrix taking them to clip space (``rv3d.perspective_matrix @
    obj.matrix_world``); ``region_size`` (width, height) and ``mouse`` (x, y)
    in pixels. The index is flat, r n + c."""
    xy, wc = project(np.asarray(P, float).reshape(-1, 3), persp_matrix, region_size)
    mx, my = (float(v) for v in mouse)
    d = np.hypot(xy[:, 0] - mx, xy[:, 1] - my)
    d = np.where(np.isfinite(d), d, np.inf)
    if radius is not None:
        d = np.where(d <= radius, d, np.inf)
    if not np.isfinite(d).any():
        return None
    order = np.lexsort((wc, d))  # distance first, then depth
    return int(order[0])


def view_plane_point(anchor, persp_matrix, region_size, mouse):
    """The 3D point under the mouse in the view plane through ``anchor`` (the
    plane parallel to the screen: constant clip depth), as
    ``view3d_utils.region_2d_to_location_3d(region, rv3d, mouse, anchor)``.
    Works for perspective and orthographic matrices."""
    M = _matrix(persp_matrix)
    w, h = _region(region_size)
    a = np.asarray(anchor, float).reshape(3)
    c = M @ np.append(a, 1.0)
    if not c[3] > 0:
        raise InputError("the picked vertex is behind the viewer")
    zn = c[2] / c[3]
    mx, my = (float(v) for v in mouse)
    ndc = np.array([2 * mx / w - 1, 2 * my / h - 1, zn, 1.0])
    try:
        q = np.linalg.solve(M, ndc)
    except np.linalg.LinAlgError:
        raise InputError("the perspective matrix is singular") from None
    if not (np.isfinite(q).all() and abs(q[3]) > 1e-300):
        raise InputError("the mouse position does not meet the view plane")
    return q[:3] / q[3]
