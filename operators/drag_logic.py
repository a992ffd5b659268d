# SPDX-License-Identifier: GPL-3.0-or-later
"""The Drag Web Vertex tool as a plain state machine (no ``bpy``).

:class:`DragTool` turns mouse and key events into solver calls
(:class:`solver.drag.Drag`, :func:`solver.drag.pick_vertex`,
:func:`solver.drag.view_plane_point`) and tells the operator what to show.
It never touches Blender data, so the tests drive it with plain values, and
the operator (``drag_vertex.py``) only reads events and writes coordinates.

States::

    IDLE --LMB press on a vertex--> DRAGGING --LMB release--> DONE (commit)
     |  \\--Shift+LMB: pin/unpin (stays IDLE)      \\--Esc/RMB--> CANCELLED
     \\--Esc/RMB--> CANCELLED (nothing changed)

The matrix is the region's perspective matrix times the web object's world
matrix, so picking and the view plane work in the mesh's own coordinates
(those of the solver session), whatever the object's transform.
"""
from __future__ import annotations

import numpy as np

from ..solver import drag as DR
from ..solver.errors import InputError

IDLE, DRAGGING, DONE, CANCELLED = "IDLE", "DRAGGING", "DONE", "CANCELLED"

#: What :meth:`DragTool.handle` asks the operator to do.
PASS = "pass"          # not ours: pass the event through (view navigation while idle)
RUNNING = "running"    # consumed, nothing to show
MISS = "miss"          # a click with no web vertex near the mouse
STARTED = "started"    # a vertex was picked: the drag began
MOVED = "moved"        # the web changed: write the coordinates
PINNED = "pinned"      # the pin set changed: store it
APPROX = "approx"      # the first strip's approximation was switched
COMMIT = "commit"      # the drag ended keeping the result
CANCEL = "cancel"      # the drag ended restoring the web

#: Mouse moves that re-solve. Not INBETWEEN_MOUSEMOVE: Blender delivers the
#: positions between two MOUSEMOVE events (a tablet's, or those queued while a
#: solve ran) as those, and a solve for each put the web ever further behind
#: the mouse; the MOUSEMOVE after them carries the latest position.
MOVE_EVENTS = ("MOUSEMOVE",)


class DragTool:
    """One invocation of the drag tool on a web session.

    session: the web's :class:`solver.session.WebSession` (mesh coordinates);
    matrix: 4x4 local-to-clip matrix; region_size: (width, height) pixels;
    pinned: vertex ids held exactly; radius: pick radius in pixels (None or
    <= 0: the nearest vertex anywhere); other keywords go to the Drag.
    """

    def __init__(self, session, matrix, region_size, pinned=(), *, approximate: bool = True,
                 isometric: bool = False, iterations: int = DR.DRAG_ITERATIONS,
                 radius: float | None = None):
        self.session = session
        self.matrix = np.asarray(matrix, float)
        self.region_size = tuple(float(x) for x in region_size)
        N = session.P.shape[0] * session.P.shape[1]
        self.pinned = sorted({int(v) for v in pinned if 0 <= int(v) < N})
        self.approximate = bool(approximate)
        self.isometric = bool(isometric)
        self.iterations = int(iterations)
        self.radius = radius if radius and radius > 0 else None
        self.state = IDLE
        self.drag = None
        self.vertex = None
        self.anchor = None
        self.message = ""
        # projections must be valid before anything happens
        DR.project(np.zeros((1, 3)), self.matrix, self.region_size)

    # ------------------------------------------------------------- helpers
    def pick(self, mouse):
        """The vertex under the mouse (or None)."""
        return DR.pick_vertex(self.session.P, self.matrix, self.region_size, mouse, self.radius)

    def target(self, mouse):
        """The point under the mouse in the view plane through the picked vertex."""
        return DR.view_plane_point(self.anchor, self.matrix, self.region_size, mouse)

    def vertex_label(self, v) -> str:
        n = self.session.P.shape[1]
        return f"vertex {v} (row {v // n}, column {v % n})"

    @property
    def finished(self) -> bool:
        return self.state in (DONE, CANCELLED)

    # -------------------------------------------------------------- events
    def handle(self, type_: str, value: str = "NOTHING", mouse=(0.0, 0.0), shift: bool = False,
               ctrl: bool = False) -> str:
        """One event; returns one of the action constants of this module.
        InputError from the solver propagates (the operator cancels)."""
        if self.finished:
            return PASS
        if type_ in ("ESC", "RIGHTMOUSE") and value == "PRESS":
            return self.cancel()
        if type_ == "Z" and ctrl:
            return RUNNING  # no undo in the middle of a drag
        if self.state == IDLE:
            if type_ == "LEFTMOUSE" and value == "PRESS":
                return self._press(mouse, shift)
            if type_ == "A" and value == "PRESS":
                return self._toggle_approximation()
            return PASS
        # DRAGGING
        if type_ in MOVE_EVENTS:
            self.drag.move(self.target(mouse))
            rec = self.drag.record
            # the solver's energy for its current state (E_iso when isometric),
            # not the panel's E_c, which is evaluated on release
            energy = (f"E_iso {rec['E_iso']:.3g}" if "E_iso" in rec
                      else f"E_c (solver) {rec['E_c']:.3g}")
            self.message = (f"{energy}, {rec['distance']:.3g} from the mouse"
                            + ("" if rec["status"] == "ok" else f" ({rec['status']})"))
            return MOVED
        if type_ == "LEFTMOUSE" and value == "RELEASE":
            return self.commit()
        if type_ == "A" and value == "PRESS":
            return self._toggle_approximation()
        return RUNNING

    def _press(self, mouse, shift):
        v = self.pick(mouse)
        if v is None:
            self.message = "no web vertex near the mouse"
            return MISS
        if shift:
            if v in self.pinned:
                self.pinned.remove(v)
                self.message = f"unpinned {self.vertex_label(v)}"
            else:
                self.pinned = sorted(self.pinned + [v])
                self.message = f"pinned {self.vertex_label(v)}"
            return PINNED
        self.vertex = v
        self.anchor = self.session.P.reshape(-1, 3)[v].copy()
        pins = [p for p in self.pinned if p != v]
        self.drag = DR.Drag(self.session, v, pins, approximate=self.approximate,
                            isometric=self.isometric, iterations=self.iterations)
        self.state = DRAGGING
        self.message = f"dragging {self.vertex_label(v)}"
        return STARTED

    def _toggle_approximation(self):
        self.approximate = not self.approximate
        if self.drag is not None:
            self.drag.set_approximate(self.approximate)
        self.message = f"first-strip approximation {'on' if self.approximate else 'off'}"
        return APPROX

    def commit(self) -> str:
        if self.state == DRAGGING:
            self.drag.commit()
        self.state = DONE
        return COMMIT

    def cancel(self) -> str:
        if self.state == DRAGGING:
            self.drag.cancel()
        self.state = CANCELLED
        return CANCEL


def check_region(width, height):
    if not (width > 0 and height > 0):
        raise InputError(f"the 3D View region has no size ({width} × {height}): "
                         "run Drag Web Vertex in a 3D View")
