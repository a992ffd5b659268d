"""Scene builders and checks shared by the Blender tests (not a test file)."""
from __future__ import annotations

import sys
from types import SimpleNamespace

import numpy as np

import pytest

import bpy

MODULE = "bl_ext.user_default.gridshell_webs"

#: A gentle 3D arc without inflections (good for GGG, AGG and AAG).
ARC = [(round(3 * np.sin(t), 4), round(3 * (1 - np.cos(t)), 4), round(0.4 * t, 4))
       for t in np.linspace(0.0, 1.2, 13)]
#: A guide for ARC that an AGG web follows cleanly: it starts at ARC's first
#: point at 45 degrees from the negative principal normal towards the tangent,
#: its binormal within 14 degrees of the web's tangent plane (paper Fig. 19);
#: 6 rows at 14 columns have no flipped quad. (A guide leaving along +y, the
#: first one these tests used, folds the first strip: growth stops there.)
GUIDE = [(0.0, 0.0, 0.0), (0.29, -0.268, 0.062), (0.568, -0.532, 0.175), (0.829, -0.787, 0.339)]
#: An S-curve: an inflection in the middle (AAG must refuse it).
S_CURVE = [(0.0, 0.0, 0.0), (1.0, 0.8, 0.0), (2.0, 1.0, 0.0), (3.0, 0.0, 0.0),
           (4.0, -1.0, 0.0), (5.0, -0.8, 0.0), (6.0, 0.0, 0.0)]

SMALL = dict(cols=14, rows=6)


def addon():
    return sys.modules[MODULE]


def solver():
    return sys.modules[MODULE].solver


def make_curve(name="Arc", kind="POLY", pts=ARC, location=(0.0, 0.0, 0.0),
               rotation=(0.0, 0.0, 0.0), scale=(1.0, 1.0, 1.0), cyclic=False):
    """A curve object with one spline of ``kind`` through/controlled by ``pts``."""
    cu = bpy.data.curves.new(name, "CURVE")
    cu.dimensions = "3D"
    if pts is not None:
        sp = cu.splines.new(kind)
        if kind == "BEZIER":
            sp.bezier_points.add(len(pts) - 1)
            for bp, p in zip(sp.bezier_points, pts):
                bp.co = p
                bp.handle_left_type = bp.handle_right_type = "AUTO"
        else:
            sp.points.add(len(pts) - 1)
            for q, p in zip(sp.points, pts):
                q.co = (*p, 1.0)
            if kind == "NURBS":
                sp.use_endpoint_u = True
                sp.order_u = 4
                sp.resolution_u = 6
        sp.use_cyclic_u = cyclic
    ob = bpy.data.objects.new(name, cu)
    bpy.context.scene.collection.objects.link(ob)
    ob.location, ob.rotation_euler, ob.scale = location, rotation, scale
    bpy.context.view_layer.update()
    return ob


def configure(**kw):
    gs = bpy.context.scene.gridshell
    for k, v in {**SMALL, **kw}.items():
        setattr(gs, k, v)
    return gs


def coords(obj) -> np.ndarray:
    me = obj.data
    co = np.empty(len(me.vertices) * 3)
    me.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


def web_array(obj) -> np.ndarray:
    return coords(obj).reshape(obj.gridshell.rows, obj.gridshell.cols, 3)


def attribute(me, name) -> np.ndarray:
    a = me.attributes[name]
    if a.data_type == "BOOLEAN":
        out = np.zeros(len(a.data), dtype=bool)
    else:
        out = np.zeros(len(a.data), dtype=np.float64)
    a.data.foreach_get("value", out)
    return out


def object_names():
    return sorted(o.name for o in bpy.data.objects)


def datablock_counts():
    return (len(bpy.data.objects), len(bpy.data.meshes), len(bpy.data.curves),
            len(bpy.data.collections))


def build(**kw):
    """Configure and run Build Web; the new web (the active object)."""
    configure(**kw)
    assert bpy.ops.gridshell.build_web() == {"FINISHED"}
    return bpy.context.active_object


def stored_P(web):
    st = web["gridshell_state"]
    return np.array(st["P"].to_list()).reshape(int(st["rows"]), int(st["cols"]), 3)


def check_consistent(web, rows, cols=14):
    """Mesh, stored state and results agree with the solver's evaluation."""
    pg = web.gridshell
    assert (pg.rows, pg.cols) == (rows, cols)
    assert len(web.data.vertices) == rows * cols
    P = web_array(web)
    assert np.isfinite(P).all()
    assert np.abs(P - stored_P(web)).max() < 1e-5
    ev = solver().evaluate(P, pg.kind)
    assert pg.E_c == pytest.approx(ev.E_c, rel=0.01, abs=0)
    err = attribute(web.data, "gridshell_error").reshape(rows, cols)
    assert np.allclose(err, ev.vertex_error, rtol=1e-4, atol=1e-5)
    assert attribute(web.data, "gridshell_U").sum() == cols * (rows - 1)
    return ev


class RecordingLayout:
    """Stands in for UILayout: records what a draw function puts in it, and
    checks that every property, operator and menu it names exists.
    Containers (column, row, box, split) record into the same list."""

    def __init__(self, calls=None):
        self.calls = [] if calls is None else calls
        self.alert = False
        self.enabled = True
        self.scale_y = 1.0

    def _child(self, *_, **__):
        return RecordingLayout(self.calls)

    column = row = box = split = column_flow = grid_flow = _child

    def label(self, text="", icon="NONE", **_):
        self.calls.append(("label", text, icon))

    def separator(self, **_):
        self.calls.append(("separator",))

    def prop(self, data, name, **kw):
        assert name in data.bl_rna.properties, f"{data} has no property {name!r}"
        self.calls.append(("prop", name, kw.get("text")))

    def operator(self, idname, **kw):
        mod, _, op = idname.partition(".")
        assert hasattr(bpy.types, f"{mod.upper()}_OT_{op}"), f"no operator {idname}"
        self.calls.append(("operator", idname, kw.get("text")))
        rna = getattr(getattr(bpy.ops, mod), op).get_rna_type()
        props = {p.identifier for p in rna.properties}

        class Props:
            def __setattr__(self, key, value):
                assert key in props, f"{idname} has no property {key!r}"
                object.__setattr__(self, key, value)

        return Props()

    def menu(self, name, **kw):
        assert hasattr(bpy.types, name), f"no menu {name}"
        self.calls.append(("menu", name, kw.get("text")))

    def texts(self):
        return [c[1] for c in self.calls if c[0] == "label"]

    def ops(self):
        return [c[1] for c in self.calls if c[0] == "operator"]

    def props(self):
        return [c[1] for c in self.calls if c[0] == "prop"]


class ReportingStandIn(SimpleNamespace):
    """Plays an operator instance in tests: keeps the given attributes and
    records ``report`` calls as (kind, message) in ``reports``."""

    def __init__(self, **kw):
        super().__init__(reports=[], **kw)

    def report(self, kind, message):
        self.reports.append((next(iter(kind)), message))


def view3d():
    """(window, area, region, region_3d) of the default screen's 3D View."""
    win = bpy.context.window
    area = next(a for a in win.screen.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    return win, area, region, area.spaces.active.region_3d
