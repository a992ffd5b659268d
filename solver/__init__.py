"""Gridshell Webs solver: GGG, AGG and AAG triangular 3-webs by propagation.

Pure NumPy + SciPy (never ``bpy``); imported as ``solver`` from the repository
root and as ``<extension>.solver`` inside Blender, so every import inside the
package is relative. Conventions are in :mod:`solver.web`.

Main entry points:

* :func:`evaluate` - E_c, fairness and angle errors of a web (:mod:`solver.energy`),
* :class:`Solver`, :class:`Problem` - one optimization (:mod:`solver.optimize`),
* :class:`WebSession` - a web under construction: grow, optimize, resume,
* :func:`design.run` - a whole design run, as the command line does it.

They are imported when first used (PEP 562), so that ``import solver`` and
``python -m solver`` start without NumPy and SciPy: the command line then
catches a Ctrl+C that comes while they load (:mod:`solver.__main__`).
"""
from __future__ import annotations

from importlib import import_module

#: name -> the submodule that defines it
_EXPORTS = {
    "Evaluation": "energy", "evaluate": "energy", "InputError": "errors",
    "Guide": "optimize", "Problem": "optimize", "SolveResult": "optimize",
    "Solver": "optimize", "Weights": "optimize", "Settings": "session", "WebSession": "session",
}

__all__ = list(_EXPORTS)


def __getattr__(name):
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(f".{mod}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
