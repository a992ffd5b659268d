# SPDX-License-Identifier: GPL-3.0-or-later
"""The solver state a web object carries, so a saved .blend can continue.

``obj.gridshell`` (``props.GridshellWeb``) holds the kind, size, design (JSON
with the command line's keys), the solver settings to continue with and the
results. The arrays go into the ID property group ``obj["gridshell_state"]``
(doubles, so nothing is lost to the mesh's float32 coordinates):

====================  ==========================================================
``P``                 current positions, rows*cols*3
``aux``, ``aux_shape``  the solver's auxiliaries (normals, binormals) for ``P``
``appro_ids/pos``     approximation targets (paper Eq. 10): the first strip and
                      the edits held by drags and Re-solve Keeping Edits
``reset_appro_*``     the approximation set of the reset point
``guide_points``      guide polyline (k*3) and ``guide_column`` (absent: none)
``L``                 reference length of the session
``reset_P``           positions of the last Build Web or Re-solve
``reset_aux``         their auxiliaries
====================  ==========================================================

ID properties do not follow topology edits: a mesh whose vertex count is no
longer rows x cols is reported, and Reset rebuilds its geometry.
"""
from __future__ import annotations

import json

import numpy as np

import bpy

from .. import solver as S
from ..solver import design as DS
from ..solver import meshcheck as MC
from ..solver import optimize as OPT
from ..solver import web as W
from ..solver.errors import InputError
from . import webmesh
from .props import DEFAULT_WEIGHTS

STATE_KEY = "gridshell_state"
FAMILIES = ("V", "U", "W")

#: Design keys that name inputs (arrays in a run; object names on a web).
INPUT_KEYS = DS.INPUT_KEYS


def is_web(obj) -> bool:
    return obj is not None and obj.type == "MESH" and obj.gridshell.is_web


def weights_and_given(pg):
    """solver Weights from a settings/web PropertyGroup; a weight at the
    solver's default counts as not given (the polish may lower it)."""
    w = OPT.Weights(fair=pg.lambda_fair, appro=pg.lambda_appro, guide=pg.lambda_guide)
    given = tuple(attr for attr, key in (("fair", "lambda_fair"), ("appro", "lambda_appro"),
                                         ("guide", "lambda_guide"))
                  if not np.isclose(getattr(pg, key), DEFAULT_WEIGHTS[key], rtol=1e-6, atol=0))
    return w, given


def design_json(d: dict, names: dict) -> str:
    """JSON of a normalized design with input arrays replaced by object names."""
    out = {}
    for k, v in d.items():
        if k in INPUT_KEYS:
            v = names.get(k) if v is not None else None
        elif isinstance(v, np.generic):
            v = v.item()
        out[k] = v
    return json.dumps(out, sort_keys=True)


def _arr(state, key, dtype=np.float64):
    if key not in state:
        return None
    return np.array(state[key], dtype=dtype)


#: Keys of the history that Edit Mode steps leave for undo (see
#: :func:`follow_edit_mode_undo`): the state a step replaced (itself with its
#: own ALT_STATE, and so on: the history, newest first) and the mesh
#: coordinates it belongs to; in a state swapped back in by an undo, the
#: newest state of the history (for a redo) and the mesh this state belongs
#: to when it is not its positions.
ALT_STATE, ALT_MESH, REDO_STATE, MESH_AT = "alt_state", "alt_mesh", "redo_state", "mesh_at"
_UNDO_KEYS = (ALT_STATE, ALT_MESH, REDO_STATE, MESH_AT)
#: Edit Mode steps kept for undo (each a whole state: a few MB at 100 x 100).
EDIT_UNDO_DEPTH = 8


def _value(v):
    if hasattr(v, "to_list"):  # IDPropertyArray: copy out of the group we replace
        return np.array(v.to_list(), dtype=np.int32 if v.typecode == "i" else np.float64)
    if hasattr(v, "to_dict"):
        return v.to_dict()
    return v


def _plain(group) -> dict:
    """A stored state as plain Python (arrays as NumPy), without its undo keys."""
    return {k: _value(group[k]) for k in group.keys() if k not in _UNDO_KEYS}


def _history(group, depth: int = EDIT_UNDO_DEPTH) -> dict:
    """A stored state as plain Python with its chain of earlier states
    (ALT_STATE, ALT_MESH) down to ``depth`` of them; no redo keys."""
    out = _plain(group)
    if depth > 0 and ALT_STATE in group and ALT_MESH in group:
        out[ALT_STATE] = _history(group[ALT_STATE], depth - 1)
        out[ALT_MESH] = _value(group[ALT_MESH])
    return out


def edit_mode_undo_record(obj, co):
    """What an operator run from Edit Mode passes to :func:`store` (``alt``):
    the state it is about to replace, with the history of earlier Edit Mode
    steps, and the mesh coordinates (N, 3) as the user left them. None if
    the web has no state yet."""
    st = obj.get(STATE_KEY)
    if st is None or "P" not in st:
        return None
    return _history(st, EDIT_UNDO_DEPTH - 1), np.ascontiguousarray(co, dtype=np.float64).reshape(-1)


def _shows(co32, X) -> bool:
    X = np.asarray(X, np.float64).reshape(-1, 3)
    return X.shape == co32.shape and np.array_equal(X.astype(np.float32), co32)


def follow_edit_mode_undo(obj, co=None) -> bool:
    """Undo of an operator run from Edit Mode restores only the mesh in
    Blender 4.2 (its Edit Mode undo step holds the edit mesh, not the
    object's properties), so the state kept the undone result: Re-solve
    Keeping Edits then took every vertex for an edit. If the mesh is not the
    state's own but one of the history's (a state's positions, or the mesh
    it was left with by the user), that state becomes current, keeping the
    newest one for a redo. True if it swapped."""
    st = obj.get(STATE_KEY)
    if st is None or "P" not in st or (ALT_STATE not in st and REDO_STATE not in st):
        return False
    co = webmesh.read_coords(obj.data) if co is None else co
    co32 = np.asarray(co, np.float32)
    if _shows(co32, _arr(st, MESH_AT if MESH_AT in st else "P")):
        return False
    top = _history(st[REDO_STATE]) if REDO_STATE in st else _history(st)
    level, at = top, None
    while level is not None:
        if _shows(co32, level["P"]) or (at is not None and _shows(co32, at)):
            break
        at, level = level.get(ALT_MESH), level.get(ALT_STATE)
    if level is None:
        return False
    new = dict(level)
    if level is not top:
        new[REDO_STATE] = top
    if at is not None and not _shows(co32, level["P"]):
        new[MESH_AT] = np.asarray(at, np.float64).reshape(-1)
    obj[STATE_KEY] = new
    obj.gridshell.rows, obj.gridshell.cols = int(new["rows"]), int(new["cols"])
    return True


def store(obj, session, *, reset: bool, alt=None) -> None:
    """Write the session's arrays to ``obj["gridshell_state"]`` (and make the
    current positions the reset point when ``reset``). ``alt``: an
    :func:`edit_mode_undo_record` kept for an undo in Edit Mode (any other
    store drops the previous one)."""
    old = obj.get(STATE_KEY)
    st = _plain(old) if old is not None and not reset else {}
    if alt is not None:
        st[ALT_STATE], st[ALT_MESH] = alt
    m, n = session.shape
    st["P"] = np.ascontiguousarray(session.P, dtype=np.float64).reshape(-1)
    st["rows"], st["cols"] = int(m), int(n)
    st["L"] = float(session.L)
    for key in ("aux", "aux_shape", "appro_ids", "appro_pos", "guide_points", "guide_column"):
        st.pop(key, None)
    if session.aux is not None and session.aux.size:
        st["aux"] = np.ascontiguousarray(session.aux, dtype=np.float64).reshape(-1)
        st["aux_shape"] = [int(x) for x in session.aux.shape]
    if session.appro_ids.size:
        st["appro_ids"] = session.appro_ids.astype(np.int32)
        st["appro_pos"] = np.ascontiguousarray(session.appro_pos, dtype=np.float64).reshape(-1)
    if session.guide is not None:
        st["guide_points"] = np.ascontiguousarray(session.guide.points, dtype=np.float64).reshape(-1)
        st["guide_column"] = int(session.guide.column)
    if reset:
        st["reset_P"] = st["P"]
        st["reset_rows"] = int(m)
        # the approximation set grows with held edits (WebSession.hold):
        # Reset goes back to this one
        for key in ("reset_appro_ids", "reset_appro_pos"):
            st.pop(key, None)
        st["reset_has_appro"] = int("appro_ids" in st)
        if "appro_ids" in st:
            st["reset_appro_ids"] = st["appro_ids"]
            st["reset_appro_pos"] = st["appro_pos"]
        if "aux" in st:
            st["reset_aux"] = st["aux"]
            st["reset_aux_shape"] = st["aux_shape"]
    obj[STATE_KEY] = st
    obj.gridshell.rows, obj.gridshell.cols = int(m), int(n)


def settings_of(obj) -> S.Settings:
    """Solver settings of a web: the design's solver keys plus the web's own
    iterations, tolerance and weights (which the panel edits)."""
    pg = obj.gridshell
    try:
        d = json.loads(pg.design) if pg.design else {}
    except json.JSONDecodeError:
        d = {}
    for key, label in (("lambda_fair", "λ_fair"), ("lambda_appro", "λ_appro"),
                       ("lambda_guide", "λ_guide"), ("tolerance", "Tolerance")):
        v = getattr(pg, key)
        if not np.isfinite(v) or v < 0:  # a script can set NaN; the solver then "converged"
            raise InputError(f"web '{obj.name}': {label} is {v}: set a number of at least 0 in "
                             "the Active Web panel")
    w, given = weights_and_given(pg)
    defaults = DS.DEFAULTS
    return S.Settings(kind=pg.kind, iterations=int(pg.iterations), tolerance=float(pg.tolerance),
                      optimize_every=int(d.get("optimize-every") or defaults["optimize-every"]),
                      sweeps=int(d.get("sweeps") or defaults["sweeps"]),
                      propagation=d.get("propagation") or defaults["propagation"],
                      optimizer=d.get("optimizer") or defaults["optimizer"],
                      weights=w, given=given)


#: The one message for "this operator needs an active web" (polls say it too).
NO_ACTIVE_WEB = "no active Gridshell web: select one (make it the active object)"


def linked_from(obj):
    """The library file a web's object or mesh comes from, or None. Linked
    data cannot be written (Blender refused the new vertices of a Propagate
    and then crashed on the coordinates), and a linked web's name may also
    be a local web's."""
    for idb in (obj, getattr(obj, "data", None)):
        lib = getattr(idb, "library", None)
        if lib is not None:
            return lib.filepath or lib.name
    return None


def check_writable(obj) -> None:
    """InputError unless the web's object and mesh are local, editable and
    without shape keys."""
    lib = linked_from(obj)
    if lib:
        raise InputError(f"web '{obj.name}' is linked from {lib}: make it local first (Object > "
                         "Relations > Make Local > Selected Objects and Data) to work on it")
    _check_no_shape_keys(obj)


def _check_no_shape_keys(obj) -> None:
    if getattr(obj.data, "shape_keys", None) is not None:
        raise InputError(f"web '{obj.name}' has shape keys: the web is written to its vertices, "
                         "which the shape keys hide; delete them (Object Data Properties > Shape "
                         "Keys) to work on it")


#: Stored position arrays (x3 flat) that move with the web when it is moved
#: as a whole; the auxiliaries are unit vectors, they only turn.
_POSITION_KEYS = ("P", "appro_pos", "reset_P", "reset_appro_pos", "guide_points")
_AUX_KEYS = ("aux", "reset_aux")


def follow_whole_moves(obj, co=None) -> bool:
    """If the mesh holds the stored web moved, turned or uniformly scaled as
    a whole (Apply Transform, or every vertex moved together in Edit Mode),
    carry the stored state along: positions, approximation targets, the
    reset point and the guide polyline (the guide *object* does not move:
    Re-solve says so if it no longer starts at V_0). Returns True when it
    did. Without it the next solve pulled the web back to where it was
    (its approximation targets) and Reset jumped back. ``co``: the mesh's
    coordinates (N, 3) if the caller has read them already."""
    st = obj.get(STATE_KEY)
    if st is None or "P" not in st:
        return False
    P = _arr(st, "P").reshape(-1, 3)
    co = webmesh.read_coords(obj.data) if co is None else co
    if co.shape != P.shape or np.array_equal(P.astype(np.float32), co.astype(np.float32)):
        return False
    s, R, t, res = W.similarity(P, co)
    size = float(np.linalg.norm(co.max(axis=0) - co.min(axis=0)))
    # float32 rounding of the moved mesh only: a larger tolerance took a small
    # genuine edit of one vertex (1e-5 of the web) for part of a whole move
    tol = 16 * np.finfo(np.float32).eps * float(np.abs(co).max()) + 1e-9 * size
    if res > tol:
        return False  # an edit of some vertices: the operators take it as such
    new = {}
    for key in _POSITION_KEYS:
        if key in st:
            new[key] = (s * _arr(st, key).reshape(-1, 3) @ R.T + t).reshape(-1)
    for key in _AUX_KEYS:
        if key in st:
            new[key] = (_arr(st, key).reshape(-1, 3) @ R.T).reshape(-1)
    # the positions as the mesh shows them where their float32 rounding
    # differs (by an ulp), so that the next comparison sees no edit
    Pn = new["P"].reshape(-1, 3)
    off = np.any(Pn.astype(np.float32) != co.astype(np.float32), axis=1)
    Pn[off] = co[off]
    new["P"] = Pn.reshape(-1)
    for key, v in new.items():
        st[key] = v
    st["L"] = float(st["L"]) * s
    return True


def shared_mesh_users(obj) -> list:
    """Names of the other objects that use ``obj``'s mesh. Each web object
    keeps its own solver state, so on a shared mesh a solve of one changes
    the other's geometry behind its state."""
    me = obj.data
    if me is None or me.users <= 1:
        return []
    return [o.name for o in bpy.data.objects if o.data == me and o != obj]


def _check_grid_edges(obj, m: int, n: int) -> None:
    """InputError unless every edge of the web's mesh joins grid neighbours
    (a V, U or W edge) and all V and U edges are there. The vertex count
    alone missed a reordered mesh (Sort Elements): its coordinates were
    then taken as the user's edit and solved into a broken web."""
    masks = webmesh.edge_masks(obj.data, n)
    ok = masks["V"] | masks["U"] | masks["W"]
    if ok.all() and masks["V"].sum() == m * (n - 1) and masks["U"].sum() == (m - 1) * n:
        return
    raise InputError(f"web '{obj.name}': its vertices no longer form its {m} × {n} grid (the vertex "
                     "order or the edges were edited, e.g. by Sort Elements); use Reset or build "
                     "a new web")


def load_session(obj, *, reset: bool = False, read_only: bool = False) -> S.WebSession:
    """Rebuild the web's :class:`WebSession` from its stored state.

    Positions: the stored doubles while the mesh still shows them (float32
    rounding), else the mesh's own coordinates (the user moved vertices; the
    auxiliaries are then recomputed). ``reset``: the reset positions instead.
    ``read_only``: for an operator that only reads the web (an export): a
    web linked from a library, or sharing its mesh, is accepted, and its
    stored state is not touched (no undo or whole-move bookkeeping; a local
    web is loaded as usual).
    """
    if obj is None:  # an operator called from a script without an active web
        raise InputError(NO_ACTIVE_WEB)
    if read_only and not linked_from(obj) and not shared_mesh_users(obj):
        read_only = False  # a local web keeps its bookkeeping (a whole move in full precision)
    if read_only:
        _check_no_shape_keys(obj)
    else:
        check_writable(obj)
        shared = shared_mesh_users(obj)
        if shared:
            raise InputError(
                f"web '{obj.name}' shares its mesh with {', '.join(repr(o) for o in shared)} (a "
                "linked duplicate): make it single-user first (Object > Relations > Make Single "
                "User > Object & Data), or duplicate with Shift+D")
    co = webmesh.read_coords(obj.data)
    if not read_only:
        follow_edit_mode_undo(obj, co)
        follow_whole_moves(obj, co)  # after it the stored positions round to the mesh's again
    st = obj.get(STATE_KEY)
    if st is None or "P" not in st:
        raise InputError(f"'{obj.name}' has no stored solver state: build a new web from its curve")
    n = int(st["cols"])
    aux = None
    if reset:
        P = _arr(st, "reset_P").reshape(-1, n, 3)
        if "reset_aux" in st:
            aux = _arr(st, "reset_aux").reshape(tuple(st["reset_aux_shape"]))
    else:
        m = int(st["rows"])
        if len(co) != m * n:
            raise InputError(
                f"web '{obj.name}' has {len(co)} vertices, not rows × cols = {m} × {n} = {m * n}: "
                "its topology was edited; use Reset or build a new web")
        _check_grid_edges(obj, m, n)
        P = _arr(st, "P").reshape(m, n, 3)
        if np.array_equal(P.reshape(-1, 3).astype(np.float32), co.astype(np.float32)):
            if "aux" in st:
                aux = _arr(st, "aux").reshape(tuple(st["aux_shape"]))
        else:
            P = co.reshape(m, n, 3)
    ids = _arr(st, "appro_ids", np.int64)
    pos = _arr(st, "appro_pos")
    if reset and "reset_has_appro" in st:
        ids = _arr(st, "reset_appro_ids", np.int64)
        pos = _arr(st, "reset_appro_pos")
    elif reset and ids is not None:
        # a file saved before the reset point kept its approximation set:
        # the current one, without ids beyond the reset web (a drag on a row
        # that Reset removes made every later solve fail)
        keep = ids < P.shape[0] * n
        ids, pos = ids[keep], pos.reshape(-1, 3)[keep]
    guide = None
    if "guide_points" in st:
        guide = OPT.Guide(_arr(st, "guide_points").reshape(-1, 3), int(st["guide_column"]))
    s = S.WebSession(P, settings_of(obj), ids, None if pos is None else pos.reshape(-1, 3),
                     guide, float(st["L"]))
    if aux is not None:
        s.aux = aux
    return s


def evaluate_and_show(obj, session=None, seconds=None) -> S.Evaluation:
    """Evaluate the web *as the mesh holds it* (float32 coordinates), so the
    stored E_c is the solver's evaluation of the mesh; store the results and
    write the error attributes."""
    pg = obj.gridshell
    n = pg.cols
    P = webmesh.read_coords(obj.data).reshape(-1, n, 3)
    ev = S.evaluate(P, pg.kind)
    pg.E_c = ev.E_c
    pg.converged = bool(pg.tolerance > 0 and ev.E_c <= pg.tolerance)
    pg.fairness = ev.E_fair_per_vertex
    pg.angle_max = [ev.angle_deg[f]["max"] for f in FAMILIES]
    pg.angle_mean = [ev.angle_deg[f]["mean"] for f in FAMILIES]
    if session is not None:
        pg.status = session.status or ""
        pg.iterations_done += int(session.iterations)
    if seconds is not None:
        pg.seconds = float(seconds)
    webmesh.write_errors(obj.data, ev.vertex_error)
    notes = [intersection_warning(P), precision_warning(obj, P, ev), transform_warning(obj)]
    if session is not None and getattr(session, "stopped", None):
        notes.append(session.stopped)
    set_own_warnings(pg, notes)
    return ev


#: Prefixes of the warnings :func:`evaluate_and_show` owns in ``pg.warning``
#: (others, e.g. the guide's, are kept).
OWN_WARNINGS = ("self-intersection:", "growth stopped:", "single precision:", "transform:")

#: A web whose float32 rounding (its largest coordinate x 2^-24) exceeds
#: this fraction of its mean edge is checked (:func:`precision_warning`):
#: at 1e-5 a 0.3 m edge is checked from 50 m out, where rounding adds
#: about 0.3 degrees; nearer it adds less than ROUNDING_DEG.
ROUNDING_PER_EDGE = 1e-5
#: Angle error (degrees) the rounding may add before the panel says so.
ROUNDING_DEG = 0.1


def precision_warning(obj, P32, ev) -> str:
    """The panel's warning when the mesh's single-precision coordinates make
    the web measurably less accurate than its stored double-precision state,
    or "". P32: (m, n, 3) the mesh coordinates, ev: their evaluation.

    A web's mesh is in world coordinates (float32): 1 km from the origin they
    are rounded to 6e-5, which turns the planes of nearly straight geodesics
    by degrees on 0.1 m edges. Only webs far from the origin relative to
    their edge length are checked, by evaluating the stored doubles too."""
    try:
        scale = float(np.abs(P32).max())
        edge = float(np.linalg.norm(np.diff(P32, axis=1), axis=2).mean())
        if not edge > 0 or scale * 2.0 ** -24 < ROUNDING_PER_EDGE * edge:
            return ""
        st = obj.get(STATE_KEY)
        if st is None or "P" not in st or len(st["P"]) != P32.size:
            return ""
        P64 = _arr(st, "P").reshape(P32.shape)
        ev64 = S.evaluate(P64, obj.gridshell.kind)
    except Exception:  # noqa: BLE001 - a check must never lose the web
        return ""
    a32 = max(ev.angle_deg[f]["max"] for f in FAMILIES)
    a64 = max(ev64.angle_deg[f]["max"] for f in FAMILIES)
    if a32 - a64 < ROUNDING_DEG:
        return ""
    return (f"single precision: the web lies {scale:.3g} from the world origin ({scale / edge:.0f}× "
            f"its mean edge), where Blender's float32 mesh coordinates raise its angle errors to "
            f"{a32:.3g}° (the stored double-precision web, which Export Web OBJ and the "
            f"fabrication outputs use: {a64:.3g}°); model it near the world origin")


def transform_warning(obj) -> str:
    """The warning for a web object whose transform is not a similarity
    (non-uniform scale or shear), else "". The solver and the panel work on
    the mesh as it is; Export Web OBJ and the fabrication outputs take world
    coordinates, where such a transform changes the angles (a scale of
    (1, 1, 2) turned 0.03° into 10°)."""
    A = np.array(obj.matrix_world)[:3, :3]
    G = A.T @ A
    s2 = float(np.trace(G)) / 3.0
    if s2 <= 0 or np.abs(G - s2 * np.eye(3)).max() <= 1e-6 * s2:
        return ""
    return ("transform: the web object's scale is not uniform (or it is sheared), so the exported "
            "web (world coordinates) is not the web shown here: apply the scale (Ctrl+A) and "
            "Re-solve, or clear it")


def intersection_warning(P) -> str:
    """The panel's self-intersection warning for a web P (m, n, 3), or ""."""
    try:
        pairs = MC.self_intersections(P)
        flipped = MC.flipped_faces(P)
    except Exception:  # noqa: BLE001 - a check must never lose the web
        return ""
    if len(pairs) == 0 and len(flipped) == 0:
        return ""
    return (f"self-intersection: {len(pairs)} pairs of faces cross and {len(flipped)} faces "
            "are flipped (Select Offending Faces shows them)")


#: Separator of the warnings in ``pg.warning``: a line break, because the
#: messages themselves contain "; " (splitting on it left halves behind).
WARNING_SEP = "\n"


def warning_parts(pg) -> list:
    """The separate warnings in ``pg.warning``."""
    return [p for p in pg.warning.split(WARNING_SEP) if p]


def replace_warnings(pg, prefixes: tuple, notes) -> None:
    """Drop the warnings starting with one of ``prefixes`` from
    ``pg.warning``, keep the others and append ``notes`` (empty ones skipped)."""
    parts = [p for p in warning_parts(pg) if not p.startswith(prefixes)]
    parts += [n for n in notes if n]
    new = WARNING_SEP.join(parts)
    if pg.warning != new:
        pg.warning = new


def set_own_warnings(pg, notes):
    """Replace this module's warnings in ``pg.warning``, keep the others."""
    replace_warnings(pg, OWN_WARNINGS, notes)


def summary(obj) -> str:
    pg = obj.gridshell
    return (f"{pg.kind} web '{obj.name}' {pg.rows} × {pg.cols}: E_c {pg.E_c:.3g}"
            f"{' (converged)' if pg.converged else ''}, max angle error "
            f"{max(pg.angle_max):.3g}°, {pg.seconds:.2f} s")
