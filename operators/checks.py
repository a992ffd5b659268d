# SPDX-License-Identifier: GPL-3.0-or-later
"""Precondition warnings for the panel (cached: panels redraw often).

:func:`input_warnings` looks at the settings for a new web (an AAG first
curve must be free of inflections, paper §3.3) and returns one line per
problem; the panel only draws them. Build Web refuses such input anyway.
"""
from __future__ import annotations

from ..solver import curves as CV
from ..solver.errors import InputError
from . import readers

_cache = {"key": None, "value": ()}


def _curve_key(obj):
    """Changes when the curve's shape or placement changes."""
    sp = obj.data.splines
    pts = ()
    if len(sp):
        s = sp[0]
        if s.type == "BEZIER":
            pts = tuple(tuple(p.co) + tuple(p.handle_left) + tuple(p.handle_right) for p in s.bezier_points)
        else:
            pts = tuple(tuple(p.co) for p in s.points)
    return (obj.name, tuple(tuple(r) for r in obj.matrix_world), len(sp), pts,
            tuple((m.name, m.show_viewport) for m in obj.modifiers))


def input_warnings(context) -> tuple:
    gs = context.scene.gridshell
    cu = gs.curve
    if cu is None or cu.type != "CURVE" or gs.kind != "AAG":
        return ()
    key = (gs.kind, gs.cols, _curve_key(cu))
    if _cache["key"] != key:
        out = []
        try:
            X, _ = readers.read_curve(cu, context.evaluated_depsgraph_get(), "first curve V_0")
            X = CV.resample(X, gs.cols)
            idx = CV.inflections(X)
            if idx.size:
                out.append(f"AAG: V_0 has an inflection near vertex {int(idx[0])} of {gs.cols} "
                           "(paper §3.3); Build Web will refuse it")
        except InputError as exc:
            out.append(str(exc))
        except Exception:  # noqa: BLE001 - a warning must never break drawing
            out = []
        _cache["key"], _cache["value"] = key, tuple(out)
    return _cache["value"]


def guide_warning(P, kind, guide) -> str:
    """Warning when the guide's binormals are far from tangent to the web
    (paper Fig. 19, :func:`solver.guide.binormal_angle`), else ""."""
    from ..solver import guide as GD

    worst = GD.binormal_angle(P, kind, guide)
    if worst is not None and worst > GD.GUIDE_MAX_DEG:
        return (f"guide binormals are up to {worst:.0f}° off the surface's tangent plane "
                f"(paper Fig. 19): the guide and the web disagree; align the guide")
    return ""
