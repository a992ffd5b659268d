# SPDX-License-Identifier: GPL-3.0-or-later
"""Drag Web Vertex: the modal tool (issue 4), thin glue around ``drag_logic``.

Click a web vertex and move the mouse: every move runs the solver's warm
started drag step (3 iterations) with the vertex pulled to the point under
the mouse in the view plane through it, and writes the coordinates back.
Shift-click pins or unpins a vertex (the pins are kept on the web object,
``obj["gridshell_pins"]``); A switches the first strip's approximation;
right click or Esc restores the mesh exactly; release commits one undo step.

:func:`begin` does everything ``invoke`` does except adding the modal
handler, and ``modal`` reads only ``op._tool`` and friends, so the tests
drive both with a stand-in operator and stand-in events.
"""
from __future__ import annotations

import time

import numpy as np

import bpy
from bpy.props import BoolProperty, FloatProperty, FloatVectorProperty, IntProperty

from ..solver import drag as DR
from ..solver import iso as ISO
from ..solver import meshcheck as MC
from . import drag_logic as DL
from . import runner, webmesh, webstate
from .runner import error_line

PINS_KEY = "gridshell_pins"
HELP = ("Drag Web Vertex: LMB drag a vertex · Shift+LMB pin/unpin · "
        "A approximation on/off · RMB/Esc cancel")


# ---------------------------------------------------------------------------
# pins and coordinates
# ---------------------------------------------------------------------------

def load_pins(obj) -> list:
    """Pinned vertex ids stored on the web (ids out of range are dropped)."""
    pins = obj.get(PINS_KEY)
    if pins is None:
        return []
    n = len(obj.data.vertices)
    return sorted({int(v) for v in pins if 0 <= int(v) < n})


def store_pins(obj, pins) -> None:
    pins = sorted({int(v) for v in pins})
    # delete first: assigning an array to an existing ID property array
    # copies into it in place and keeps its old length (a second pin was lost)
    if PINS_KEY in obj:
        del obj[PINS_KEY]
    if pins:
        obj[PINS_KEY] = pins


def read_co32(me) -> np.ndarray:
    """The mesh's coordinates exactly as stored (float32, flat)."""
    co = np.empty(len(me.vertices) * 3, dtype=np.float32)
    me.vertices.foreach_get("co", co)
    return co


def write_co32(me, co) -> None:
    me.vertices.foreach_set("co", co)
    me.update()


def local_matrix(rv3d, obj) -> np.ndarray:
    """Mesh coordinates -> clip coordinates of the region."""
    return np.array(rv3d.perspective_matrix, float) @ np.array(obj.matrix_world, float)


# ---------------------------------------------------------------------------
# the operator's steps (plain functions on ``op``: a stand-in works too)
# ---------------------------------------------------------------------------

def _fail(op, message):
    op.report({"ERROR"}, message)
    return {"CANCELLED"}


def _status(context, text):
    ws = getattr(context, "workspace", None)
    if ws is not None:
        ws.status_text_set(text)


def _redraw(context):
    area = getattr(context, "area", None)
    if area is not None:
        area.tag_redraw()


def begin(op, context, event):
    """Check the input and set up the drag; handles the invoking event when
    it is a mouse press (the toolbar tool). Returns the operator result; on
    {'RUNNING_MODAL'} the caller adds the modal handler. Nothing is changed
    before the first mouse move."""
    obj = getattr(context, "active_object", None)
    click = event is not None and event.type == "LEFTMOUSE" and event.value == "PRESS"
    if click and not webstate.is_web(obj):
        # the toolbar tool with no web active: the click selects, as in Blender's own tools
        return {"PASS_THROUGH"}
    if obj is None:
        return _fail(op, "Drag Web Vertex: no active object; select a Gridshell web")
    if not webstate.is_web(obj):
        return _fail(op, f"Drag Web Vertex: '{obj.name}' is not a Gridshell web; "
                         "select a web built by Build Web")
    area, region = getattr(context, "area", None), getattr(context, "region", None)
    space = getattr(context, "space_data", None)
    if area is not None and area.type == "VIEW_3D" and (region is None or region.type != "WINDOW"):
        # the sidebar (or F3 over it): the drag needs the viewport's mouse,
        # so hand over to the toolbar tool, which drags on the next click
        try:
            with context.temp_override(area=area):
                bpy.ops.wm.tool_set_by_id(name=TOOL_ID)
        except Exception as exc:  # noqa: BLE001 - e.g. the tool failed to register
            return _fail(op, f"Drag Web Vertex: the toolbar tool is not available ({exc})")
        op.report({"INFO"}, "Drag Web Vertex tool active: drag a vertex of the web in the viewport "
                            "(Shift-click pins, Esc or right click cancels)")
        return {"CANCELLED"}  # nothing changed: no undo step
    if area is None or area.type != "VIEW_3D" or region is None or region.type != "WINDOW":
        return _fail(op, "Drag Web Vertex works in the 3D View: run it with the mouse over a 3D View")
    try:
        DL.check_region(region.width, region.height)
        session = webstate.load_session(obj)
        gs = context.scene.gridshell
        iso = bool(gs.isometric)
        if iso and session.kind != "GGG":
            op.report({"WARNING"}, f"Isometric dragging is for GGG webs; '{obj.name}' is "
                                   f"{session.kind}: dragging with E_c")
            iso = False
        tool = DL.DragTool(session, local_matrix(space.region_3d, obj),
                           (region.width, region.height), load_pins(obj),
                           approximate=op.approximate, isometric=iso,
                           iterations=op.iterations, radius=op.radius)
    except Exception as exc:  # noqa: BLE001 - bad input: one line, mesh untouched
        return _fail(op, "Drag Web Vertex: " + error_line(exc))
    op._tool = tool
    op._obj_name = obj.name
    op._obj_key = runner.object_key(obj)
    op._co0 = read_co32(obj.data)
    op._E_c0 = float(obj.gridshell.E_c)
    op._angle0 = max(obj.gridshell.angle_max)
    op._pins0 = load_pins(obj)
    op._t0 = time.perf_counter()
    op._oneshot = False
    op._moves = 0
    runner.track(op._obj_key, op, abort)
    if event is not None and event.type == "LEFTMOUSE" and event.value == "PRESS":
        op._oneshot = True  # the tool: this click picks (or pins)
        return modal(op, context, event)
    _status(context, HELP)
    return {"RUNNING_MODAL"}


def _end(op, context):
    runner.untrack(op._obj_key)
    _status(context, None)
    _redraw(context)


def abort(op, context):
    """End the drag restoring the web as it was at the press, as Esc does
    (:func:`runner.stop_all`, when the add-on is disabled mid-drag)."""
    tool: DL.DragTool = op._tool
    if tool.drag is not None and not tool.drag.done:
        tool.drag.cancel()
    gone = _web(op) is None
    restored = _restore(op, context)
    _end(op, context)
    return "INFO", (f"Drag Web Vertex on '{op._obj_name}' cancelled: "
                    + ("the web was deleted" if gone else "the web is as it was" if restored
                       else "its mesh was edited during the drag: Reset"))


def _web(op):
    """The dragged web, found by its key (a rename mid-drag is followed)."""
    obj = runner.find_object(op._obj_key, op._obj_name)
    if obj is not None:
        op._obj_name = obj.name
    return obj


def _restore(op, context, pins: bool = True) -> bool:
    """Write the press-time coordinates back; False when the mesh no longer
    has the web's vertex count (edited during the drag) and so cannot take them.
    ``pins``: the press-time pins too (a cancelled drag pushes no undo step,
    so its Shift-click pins go with it; a finished one without a move keeps them)."""
    obj = _web(op)
    if pins and obj is not None and hasattr(op, "_pins0"):
        store_pins(obj, op._pins0)
    if obj is not None and len(obj.data.vertices) * 3 == op._co0.size:
        write_co32(obj.data, op._co0)
        return True
    return obj is None


def modal(op, context, event):
    tool: DL.DragTool = op._tool
    mouse = (event.mouse_region_x, event.mouse_region_y)
    try:
        obj = _web(op)
        if obj is None:
            raise DR.InputError(f"the web '{op._obj_name}' was deleted during the drag")
        action = tool.handle(event.type, event.value, mouse, shift=bool(getattr(event, "shift", False)),
                             ctrl=bool(getattr(event, "ctrl", False) or getattr(event, "oskey", False)))
        if action == DL.MOVED:
            op._moves += 1
            webmesh.write_coords(obj.data, tool.session.P)
            _status(context, f"{HELP} | {tool.message}")
            _redraw(context)
            return {"RUNNING_MODAL"}
        if action == DL.STARTED:
            _status(context, f"{HELP} | {tool.message}")
            return {"RUNNING_MODAL"}
        if action in (DL.PINNED, DL.APPROX):
            if action == DL.PINNED:
                store_pins(obj, tool.pinned)
            op.report({"INFO"}, tool.message)
            if op._oneshot and tool.state == DL.IDLE:
                _end(op, context)
                return {"FINISHED"}
            _status(context, f"{HELP} | {tool.message}")
            _redraw(context)
            return {"RUNNING_MODAL"}
        if action == DL.MISS:
            if op._oneshot:
                _end(op, context)
                return {"CANCELLED", "PASS_THROUGH"}
            _status(context, f"{HELP} | {tool.message}")
            return {"RUNNING_MODAL"}
        if action == DL.COMMIT:
            finish(op, context, obj)
            _end(op, context)
            return {"FINISHED"}
        if action == DL.CANCEL:
            _restore(op, context)
            _end(op, context)
            op.report({"INFO"}, "drag cancelled: the web is as it was")
            return {"CANCELLED"}
        if action == DL.PASS:
            return {"PASS_THROUGH"}
        return {"RUNNING_MODAL"}
    except Exception as exc:  # noqa: BLE001 - restore the web, one line
        if tool.drag is not None and not tool.drag.done:
            tool.drag.cancel()
        gone = _web(op) is None
        restored = _restore(op, context)
        _end(op, context)
        op.report({"ERROR"}, "Drag Web Vertex: " + error_line(exc) + (
            "" if gone else "; the web is as it was" if restored else
            "; its mesh was edited during the drag and keeps the drag's last coordinates: "
            "undo (Ctrl+Z) or Reset"))
        return {"CANCELLED"}


def finish(op, context, obj) -> None:
    """Store the committed drag on the web and report it."""
    tool: DL.DragTool = op._tool
    session = tool.session
    if tool.drag is None or tool.drag.moves == 0:
        _restore(op, context, pins=False)  # FINISHED: its undo step holds the pins set meanwhile
        op.report({"INFO"}, "no move: the web is unchanged")
        return
    webmesh.write_coords(obj.data, session.P)
    webstate.store(obj, session, reset=False)
    webstate.evaluate_and_show(obj, None, time.perf_counter() - op._t0)
    obj.gridshell.status = "isometric drag" if tool.isometric else "drag"
    msg = (f"dragged {tool.vertex_label(tool.vertex)} ({tool.drag.moves} moves): "
           + webstate.summary(obj))
    dev = None
    start = tool.drag.start_web
    if tool.isometric:
        dev = max(ISO.iso_deviation(session.P, start).values())
        msg += (f"; isometry kept within {dev:.2g} (relative); "
                "Polish returns it to an accurate GGG web")
    warning = (broken_web_warning(obj, getattr(op, "_E_c0", 0.0), dev, getattr(op, "_angle0", 0.0))
               or fold_warning(session.P, flipped_quads(start)))  # at commit, not per press
    if warning:
        obj.gridshell.status = "drag: " + warning.split(":")[0]
    op.report({"WARNING"} if warning else {"INFO"}, msg + (f"; {warning}" if warning else ""))


#: The toolbar tool (:mod:`.drag_tool`), which the sidebar's button activates.
TOOL_ID = "gridshell.drag_vertex_tool"

#: A committed drag that leaves E_c above max(BROKEN_FACTOR x its start,
#: BROKEN_E_C) is reported as a warning: the target was out of reach. An
#: isometric drag raises E_c by design (Polish follows); it is reported when
#: the quads' diagonal frames moved by more than BROKEN_ISO (relative).
BROKEN_FACTOR = 100.0
BROKEN_E_C = 1e-2
BROKEN_ISO = 1e-2
#: ... or its largest angle error above this many degrees (and twice what it was):
#: an ordinary drag leaves 10-13° at a node (E_c 4e-6); a broken one 71°
BROKEN_ANGLE = 30.0


def broken_web_warning(obj, E_c0: float, iso_deviation=None, angle0: float = 0.0) -> str:
    """The warning for a drag whose result is no longer near a web of its
    kind (E_c or the largest angle error, degrees, against E_c0 and angle0
    before the drag), or no longer isometric to it (a target far out of
    reach), or ""."""
    pg = obj.gridshell
    if iso_deviation is not None:
        if not iso_deviation > BROKEN_ISO:
            return ""
        return (f"the drag stretched the web (its quads' diagonals changed by up to "
                f"{100 * iso_deviation:.3g} %): the target was out of reach of an isometry; undo "
                "(Ctrl+Z), or Polish")
    angle = max(pg.angle_max)
    # E_c sums over the web: one vertex pulled far (71° at one node of a
    # 7 x 14 web) stayed below BROKEN_E_C and was reported as INFO
    far_angle = angle > max(BROKEN_ANGLE, 2.0 * angle0)
    if not (pg.E_c > max(BROKEN_FACTOR * E_c0, BROKEN_E_C) or far_angle):
        return ""
    # a quick flick (one 28-pixel move) leaves such a web too, which a few
    # Optimize iterations bring back (E_c 4e-4 -> 2e-7): not only "out of reach"
    return (f"the web is far from a {pg.kind} web now (E_c {pg.E_c:.3g}, was {E_c0:.3g}; largest "
            f"angle error {max(pg.angle_max):.3g}°): the drag moved faster than its solver steps "
            "follow, or the target is out of reach; Optimize, or undo (Ctrl+Z)")


def flipped_quads(P) -> np.ndarray:
    """The folded-over (flipped) quads of web P (m, n, 3), sorted indices."""
    return np.unique(np.asarray(MC.flipped_faces(P), np.int64).ravel())


def fold_warning(P, flipped0) -> str:
    """The warning for a drag that folded the web (quads flipped that were
    not among ``flipped0`` before it), or "": such a drag was reported as a
    plain success, with E_c small and the fold visible only in the panel."""
    new = np.setdiff1d(flipped_quads(P), np.asarray(flipped0, np.int64))
    if not len(new):
        return ""
    return (f"the drag folded the web ({len(new)} quad{'s' if len(new) > 1 else ''} flipped, e.g. "
            f"quad {int(new[0])}): undo (Ctrl+Z), or drag it back")


def scripted_drag(op, context):
    """``execute``: one drag step from a script: vertex ``op.vertex`` to
    ``op.target`` (the web object's local coordinates), with the stored pins."""
    obj = getattr(context, "active_object", None)
    if not webstate.is_web(obj):
        return _fail(op, f"Drag Web Vertex: {'no active object' if obj is None else repr(obj.name)}"
                         " is not a Gridshell web")
    if op.vertex < 0:
        return _fail(op, "Drag Web Vertex is interactive: invoke it in a 3D View, or give "
                         "vertex= and target= for a scripted drag")
    t0 = time.perf_counter()
    E_c0 = float(obj.gridshell.E_c)
    angle0 = max(obj.gridshell.angle_max)
    try:
        session = webstate.load_session(obj)
        iso = bool(context.scene.gridshell.isometric) and session.kind == "GGG"
        P_start = session.P.copy()
        d = DR.Drag(session, op.vertex, [p for p in load_pins(obj) if p != op.vertex],
                    approximate=op.approximate, isometric=iso, iterations=op.iterations)
        d.move(np.array(op.target, float))
        d.commit()
    except Exception as exc:  # noqa: BLE001
        return _fail(op, "Drag Web Vertex: " + error_line(exc))
    if not np.all(np.isfinite(session.P)):
        return _fail(op, "Drag Web Vertex: the solver produced non-finite coordinates; nothing was kept")
    webmesh.write_coords(obj.data, session.P)
    webstate.store(obj, session, reset=False)
    webstate.evaluate_and_show(obj, None, time.perf_counter() - t0)
    obj.gridshell.status = "isometric drag" if iso else "drag"
    # as the interactive drag: a target out of reach gets a warning, not INFO
    dev = max(ISO.iso_deviation(session.P, P_start).values()) if iso else None
    warning = broken_web_warning(obj, E_c0, dev, angle0) or fold_warning(session.P, flipped_quads(P_start))
    msg = f"dragged vertex {op.vertex}: " + webstate.summary(obj)
    op.report({"WARNING"} if warning else {"INFO"}, msg + (f"; {warning}" if warning else ""))
    return {"FINISHED"}


class GRIDSHELL_OT_drag_vertex(bpy.types.Operator):
    """Drag a vertex of the active web; the web re-solves live (Shift-click: pin/unpin, A: first-strip approximation on/off, RMB/Esc: cancel)"""

    bl_idname = "gridshell.drag_vertex"
    bl_label = "Drag Web Vertex"
    bl_options = {"REGISTER", "UNDO", "BLOCKING"}

    approximate: BoolProperty(
        name="Approximate First Strip", default=True,
        description="Keep the first strip's approximation (off: the first curve itself can be edited)")
    iterations: IntProperty(name="Iterations per Move", default=DR.DRAG_ITERATIONS, min=1, soft_max=20,
                            description="Warm-started solver iterations per mouse move")
    radius: FloatProperty(name="Pick Radius", default=60.0, min=0.0, soft_max=500.0, subtype="PIXEL",
                          description="Only vertices this close to the mouse are picked (0: any)")
    vertex: IntProperty(name="Vertex", default=-1, min=-1, options={"SKIP_SAVE"},
                        description="Scripting: the vertex to drag (-1: interactive)")
    target: FloatVectorProperty(name="Target", size=3, subtype="XYZ", options={"SKIP_SAVE"},
                                description="Scripting: where the vertex goes (object coordinates)")

    @classmethod
    def poll(cls, context):
        if context.mode != "OBJECT":
            cls.poll_message_set("Switch to Object Mode")
            return False
        obj = getattr(context, "active_object", None)
        if runner.is_running(obj):
            cls.poll_message_set("The solver is working on this web (Esc stops it)")
            return False
        linked = webstate.linked_from(obj) if webstate.is_web(obj) else None
        if linked:
            cls.poll_message_set(f"The web is linked from {linked}: make it local to work on it")
            return False
        return True

    def invoke(self, context, event):
        result = begin(self, context, event)
        if "RUNNING_MODAL" in result:
            context.window_manager.modal_handler_add(self)
        return result

    def modal(self, context, event):
        return modal(self, context, event)

    def execute(self, context):
        return scripted_drag(self, context)

    def draw(self, context):
        """The redo panel (Adjust Last Operation). An interactive drag is a
        path of mouse moves that cannot be replayed with other settings (a
        re-run with vertex -1 only failed and Blender redid the old drag), so
        it offers none; a scripted drag offers its properties."""
        layout = self.layout
        if self.vertex < 0:
            layout.label(text="A drag made with the mouse cannot be adjusted", icon="INFO")
            layout.label(text="Undo it (Ctrl+Z) and drag again with other settings")
            return
        for name in ("vertex", "target", "iterations", "approximate"):
            layout.prop(self, name)
