# SPDX-License-Identifier: GPL-3.0-or-later
"""Guide-curve steering: the guide re-read from its curve object (with the
panel's alignment angle and rotation) for Re-solve, and Live Guide, which
re-solves the active web after each edit of its guide curve.

Live Guide is a ``depsgraph_update_post`` handler that only calls
:func:`live_update`, a plain function (tested headless with an explicit
clock): it compares a cheap key of the guide (its control points, transform,
modifiers and the two sliders) with the key it last solved for, and re-solves
at most every :data:`MIN_INTERVAL` seconds for at most :data:`BUDGET` seconds
of solver work, so Blender stays responsive while the user drags a control
point. A change inside the interval is picked up by a one-shot timer. Writing
the result updates the depsgraph again; the key is then unchanged, so the
handler does nothing.

The guide belongs to the web: its object is the web's pointer
(``obj.gridshell.guide_object``, which follows renames; webs built before the
pointer existed name it in their design, ``design["guide"]``), and the web's
stored guide (``guide_points``, ``guide_column``) says which boundary column
it steers.
"""
from __future__ import annotations

import json
import time

import numpy as np

import bpy
from bpy.app.handlers import persistent

from ..solver import design as DS
from ..solver import guide as GD
from ..solver import optimize as OPT
from ..solver.errors import InputError
from . import checks, readers, runner, webmesh, webstate
from .props import alignment_differs

#: Seconds between two live re-solves at least (throttle).
MIN_INTERVAL = 0.25
#: Seconds of solver work per live re-solve at most, and its iteration cap.
BUDGET = 0.15
ITERATIONS = 10
#: Follow-up rounds (timers) while a live re-solve has not settled.
MAX_ROUNDS = 6
#: How far (times V_0's size) the guide drawn as is may start from V_0's end
#: (the solved web holds V_0's end near, not exactly at, the guide's start).
GUIDE_START_TOL = 1e-2

#: Warning prefixes this module writes into ``obj.gridshell.warning``.
_OWN_WARNINGS = ("guide binormals", "Live Guide:")


class GuideMissing(InputError):
    """The web's guide curve object no longer exists."""


# ---------------------------------------------------------------------------
# the guide of a web
# ---------------------------------------------------------------------------

def guide_object(obj):
    """The web's guide curve object, or None if it was deleted: the stored
    pointer (it follows renames), for webs built before it the object named
    in the design."""
    pg = obj.gridshell
    if pg.guide_linked:
        return pg.guide_object
    name = guide_name(obj)
    return bpy.data.objects.get(name) if name else None


def guide_name(obj):
    """Name of the web's guide curve object (the pointer's, else from its
    design), or None."""
    if obj.gridshell.guide_linked and obj.gridshell.guide_object is not None:
        return obj.gridshell.guide_object.name
    try:
        d = json.loads(obj.gridshell.design) if obj.gridshell.design else {}
    except json.JSONDecodeError:
        return None
    name = d.get("guide")
    return name if isinstance(name, str) and name else None


def has_guide(obj) -> bool:
    st = obj.get(webstate.STATE_KEY)
    return st is not None and "guide_points" in st


def fresh_guide(obj, session, depsgraph, angle: float = 0.0, rotation: float = 0.0) -> OPT.Guide:
    """The web's guide as its curve object now is, in the web's mesh
    coordinates, aligned at the end of V_0 by ``angle``/``rotation`` (degrees;
    both 0: as drawn) and steering the column the stored guide steers.
    GuideMissing if the curve object was deleted; InputError for a bad curve."""
    if session.guide is None:
        raise InputError(f"web '{obj.name}' was built without a guide curve")
    name = guide_name(obj)
    gob = guide_object(obj)
    if gob is not None and not readers.is_in_scene(gob, depsgraph.scene):
        # Delete unlinks it from the scene, but a pointer may keep it in
        # bpy.data; an append without instancing never put it in a scene
        raise GuideMissing(f"the guide curve {repr(name) if name else ''} of web '{obj.name}' is "
                           f"not in the scene '{depsgraph.scene.name}' (deleted, or appended "
                           "without being placed: link it into the scene to steer with it)")
    if gob is None:
        raise GuideMissing(f"the guide curve {repr(name) if name else ''} of web '{obj.name}' "
                           + ("was deleted" if obj.gridshell.guide_linked
                              else "was deleted (or renamed)"))
    G, _ = readers.read_curve(gob, depsgraph, "guide curve")
    Minv = np.linalg.inv(readers.world_matrix(obj))
    G = readers.to_world(G, Minv)
    # the checks (and resampling of a dense guide) of every guide: a straight
    # one was told "a web needs a curved first curve", a dense NURBS refused
    G = DS.check_guide(G, name=f"guide curve '{gob.name}'")
    col = int(session.guide.column)
    V0 = session.P[0]
    if angle or rotation:
        G = GD.align_guide(G - G[0] + V0[col], V0, session.kind, float(angle), float(rotation))
    else:
        # as drawn, the guide must start at V_0's end; after the web object was
        # moved (or its transform applied) it no longer does, and a solve pulled
        # V_0's end metres towards it
        size = float(np.linalg.norm(V0.max(axis=0) - V0.min(axis=0)))
        d = float(np.linalg.norm(G[0] - V0[col]))
        # where the guide started when last used: a drag of V_0's end (with
        # the approximation off) moves V_0, not the guide
        d_old = float(np.linalg.norm(G[0] - session.guide.points[0]))
        if min(d, d_old) > GUIDE_START_TOL * size:
            raise InputError(
                f"the guide curve '{gob.name}' starts {d:.4g} from the end of V_0 of web "
                f"'{obj.name}' (the web or the guide was moved): move the guide's first point "
                "back onto V_0's end, or align it with Guide Angle or Guide Rotation")
    return OPT.Guide(G, col)


def guide_key(obj, scene):
    """Changes when the guide curve, its placement or the sliders change."""
    name = guide_name(obj)
    gob = guide_object(obj)
    gs = scene.gridshell
    if gob is None:
        return ("missing", name, "was deleted")
    if not readers.is_in_scene(gob, scene):  # the Delete key unlinks it; or moved to another scene
        return ("missing", name, f"is not in the scene '{scene.name}' (deleted, or in another scene)")
    if gob.type != "CURVE":
        return ("not a curve", name)
    return (checks._curve_key(gob), round(gs.guide_angle, 6), round(gs.guide_rotation, 6),
            tuple(tuple(r) for r in obj.matrix_world))


def record_alignment(obj, scene) -> None:
    """Note on the web the scene's Guide Angle and Rotation its guide now follows."""
    gs = scene.gridshell
    obj.gridshell.guide_angle_used = gs.guide_angle
    obj.gridshell.guide_rotation_used = gs.guide_rotation


def refresh_for_resolve(context, obj, session):
    """Re-solve: the session takes the guide as its curve now is (with the
    panel's angle and rotation). Returns (note for the report, "" if none;
    whether the guide was re-read and aligned). The note also says when the
    sliders, which the scene's webs share, differ from the alignment this
    web's guide had (set for another web, they re-align this one). A
    deleted guide object keeps the stored guide (not re-aligned)."""
    if session.guide is None:
        return "", False
    gs = context.scene.gridshell
    try:
        session.guide = fresh_guide(obj, session, context.evaluated_depsgraph_get(),
                                    gs.guide_angle, gs.guide_rotation)
    except GuideMissing as exc:
        return f"{exc}: re-solved with the stored guide", False
    if alignment_differs(obj.gridshell, gs):
        pg = obj.gridshell
        return (f"the guide was aligned with Guide Angle {gs.guide_angle:g}° and Guide Rotation "
                f"{gs.guide_rotation:g}° (before: {pg.guide_angle_used:g}° and "
                f"{pg.guide_rotation_used:g}°)"), True
    return "", True


def set_guide_warning(obj, session, extra: str = "") -> None:
    """Replace this module's warnings on the web by the current ones."""
    pg = obj.gridshell
    try:
        w = checks.guide_warning(session.P, session.kind, session.guide) if session else ""
    except Exception:  # noqa: BLE001 - a check must never lose the web
        w = ""
    webstate.replace_warnings(pg, _OWN_WARNINGS, (extra, w))


# ---------------------------------------------------------------------------
# Live Guide
# ---------------------------------------------------------------------------

class LiveState:
    """What Live Guide remembers between depsgraph updates."""

    def __init__(self):
        self.keys = {}    # web name -> guide key last handled
        self.more = {}    # web name -> follow-up rounds left (not settled yet)
        self.last_time = -np.inf
        self.busy = False
        self.web = None   # the web the last check was about

    def reset(self):
        self.__init__()


STATE = LiveState()


def forget_follow_ups(state: LiveState = STATE) -> None:
    """Live Guide switched off while a web was still settling: its follow-up
    rounds are dropped (switched on again, they re-solved a web nobody had
    edited) and its status no longer says "settling"."""
    for name in state.more:
        o = bpy.data.objects.get(name)
        if o is not None and webstate.is_web(o) and o.gridshell.status.endswith("(settling)"):
            o.gridshell.status = "live guide"
    state.more.clear()


def live_update(scene, view_layer, depsgraph, now: float | None = None, state: LiveState = STATE):
    """One Live Guide check for the active web, or for the web whose guide
    curve is the active object (the guide edited in its Edit Mode, where it
    must be active). Returns (status, message):

    * "off", "no_web", "no_guide", "busy", "unchanged": nothing done;
    * "throttled": the guide changed within :data:`MIN_INTERVAL` of the end
      of the last re-solve; call again later (the handler sets a timer);
    * "solved": the web was re-solved for the new guide and written back;
    * "error": the guide is unusable (deleted, inflection, ...): the web is
      untouched and the message says why (also in the web's warning).
    """
    t_call = time.perf_counter()
    now = t_call if now is None else now
    gs = scene.gridshell
    if not gs.live_guide:
        forget_follow_ups(state)
        return "off", ""
    obj = view_layer.objects.active
    if not webstate.is_web(obj):
        obj = web_guided_by(obj, scene, state)
        if obj is None:
            return "no_web", ""
    if not has_guide(obj):
        return "no_guide", ""
    if obj.mode != "OBJECT" or runner.is_running(obj):
        return "busy", ""
    key = guide_key(obj, scene)
    resume = state.more.get(obj.name, 0) > 0
    if key == state.keys.get(obj.name) and not resume:
        state.web = obj.name
        return "unchanged", ""
    switched, state.web = state.web != obj.name, obj.name
    old_key = state.keys.get(obj.name)
    if switched and key[0] != "missing" and (old_key is None or old_key[0] == key[0]) \
            and alignment_differs(obj.gridshell, gs):
        # another web became active (a click) with the scene's sliders set
        # for the last one: the guide has not changed, so nothing to follow
        # (it was re-solved with the other web's angle); Re-solve or a
        # slider change re-aligns it
        state.keys[obj.name] = key
        return "unchanged", ""
    if key[0] == "missing":
        state.keys[obj.name] = key
        state.more.pop(obj.name, None)
        msg = (f"Live Guide: the guide curve {repr(key[1]) if key[1] else ''} of web "
               f"'{obj.name}' {key[2]}; the web is unchanged (link it into the scene, turn "
               "Live Guide off, or rebuild the web with a guide)")
        set_guide_warning(obj, None, msg)
        return "error", msg
    if now - state.last_time < MIN_INTERVAL:
        return "throttled", ""
    state.keys[obj.name] = key
    try:
        session = webstate.load_session(obj)
        guide = fresh_guide(obj, session, depsgraph, gs.guide_angle, gs.guide_rotation)
    except Exception as exc:  # noqa: BLE001 - the web stays as it is
        state.more.pop(obj.name, None)
        msg = f"Live Guide: {runner.error_line(exc)}; the web is unchanged"
        set_guide_warning(obj, None, msg)
        return "error", msg
    old = session.guide
    same = (old is not None and old.column == guide.column and old.points.shape == guide.points.shape
            and np.allclose(old.points, guide.points, rtol=0, atol=1e-9 * session.L))
    if same and not resume:
        set_guide_warning(obj, session)
        return "unchanged", ""
    session.guide = guide
    t0 = time.perf_counter()
    steps = session.optimize_steps(ITERATIONS, tolerance=0.0)
    try:
        for _ in steps:
            if time.perf_counter() - t0 > BUDGET:
                break
    finally:
        steps.close()
    if not np.all(np.isfinite(session.P)):
        state.more.pop(obj.name, None)
        msg = "Live Guide: the solver produced non-finite coordinates; the web is unchanged"
        set_guide_warning(obj, None, msg)
        return "error", msg
    settled = session.status in ("tolerance", "rtol", "no_progress")
    rounds = state.more.get(obj.name, MAX_ROUNDS + 1) - 1 if resume else MAX_ROUNDS
    if settled or rounds <= 0:
        state.more.pop(obj.name, None)
    else:
        state.more[obj.name] = rounds
    webmesh.write_coords(obj.data, session.P)
    webstate.store(obj, session, reset=False)
    record_alignment(obj, scene)
    webstate.evaluate_and_show(obj, None, time.perf_counter() - t0)
    obj.gridshell.status = "live guide" + ("" if settled else " (settling)")
    set_guide_warning(obj, session)
    # the interval runs from the end of this re-solve: one longer than the
    # interval (a big web) let the follow-up rounds run back to back
    state.last_time = now + (time.perf_counter() - t_call)
    return "solved", f"Live Guide: re-solved '{obj.name}': E_c {obj.gridshell.E_c:.3g}"


def _tick():
    """One-shot timer: a throttled or unsettled change (GUI Blender only)."""
    ctx = bpy.context
    _run(ctx.scene, ctx.view_layer, ctx.evaluated_depsgraph_get())
    return None


def webs_guided_by(curve, scene) -> list:
    """The webs in ``scene`` whose guide curve is ``curve``."""
    if curve is None or curve.type != "CURVE":
        return []
    return [o for o in scene.objects if webstate.is_web(o) and has_guide(o) and guide_object(o) == curve]


def web_guided_by(curve, scene, state: LiveState | None = None):
    """The web in ``scene`` whose guide curve is ``curve``, or None. With
    ``state``, of several webs sharing the guide the first one that has not
    followed its last edit yet (only the first was re-solved; the others
    waited until they were clicked)."""
    webs = webs_guided_by(curve, scene)
    if state is not None:
        for o in webs:
            if state.more.get(o.name, 0) > 0 or guide_key(o, scene) != state.keys.get(o.name):
                return o
    return webs[0] if webs else None


def _others_waiting(scene, view_layer, state) -> bool:
    """The active object is a guide shared by webs still to follow its edit."""
    active = view_layer.objects.active
    if webstate.is_web(active):
        return False
    return any(guide_key(o, scene) != state.keys.get(o.name) for o in webs_guided_by(active, scene))


def _run(scene, view_layer, depsgraph):
    if STATE.busy:
        return
    STATE.busy = True
    try:
        status, msg = live_update(scene, view_layer, depsgraph)
    except Exception as exc:  # noqa: BLE001 - a handler must never raise
        status, msg = "error", f"Live Guide: {runner.error_line(exc)}"
    finally:
        STATE.busy = False
    if msg:
        print(f"Gridshell: {msg}")
    more = any(v > 0 for v in STATE.more.values())
    if status == "solved" and not more:
        more = _others_waiting(scene, view_layer, STATE)
    if (status == "throttled" or (status == "solved" and more)) \
            and not bpy.app.timers.is_registered(_tick):
        bpy.app.timers.register(_tick, first_interval=MIN_INTERVAL)


@persistent
def on_depsgraph_update(scene, depsgraph):
    gs = getattr(scene, "gridshell", None)
    if gs is None or not gs.live_guide:  # switched off: props' update callback forgets the rounds
        return
    _run(scene, bpy.context.view_layer, depsgraph)


def register() -> None:
    if on_depsgraph_update not in bpy.app.handlers.depsgraph_update_post:
        bpy.app.handlers.depsgraph_update_post.append(on_depsgraph_update)


def unregister() -> None:
    if on_depsgraph_update in bpy.app.handlers.depsgraph_update_post:
        bpy.app.handlers.depsgraph_update_post.remove(on_depsgraph_update)
    if bpy.app.timers.is_registered(_tick):
        bpy.app.timers.unregister(_tick)
    STATE.reset()
