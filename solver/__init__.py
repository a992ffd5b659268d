"""Gridshell Webs solver: GGG, AGG and AAG triangular 3-webs by propagation.

Pure NumPy + SciPy (never ``bpy``); imported as ``solver`` from the repository
root and as ``<extension>.solver`` inside Blender, so every import inside the
package is relative. Conventions are in :mod:`solver.web`.

Main entry points:

* :func:`evaluate` - E_c, fairness and angle errors of a web (:mod:`solver.energy`),
* :class:`Solver`, :class:`Problem` - one optimization (:mod:`solver.optimize`),
* :class:`WebSession` - a web under construction: grow, optimize, resume,
* :func:`design.run` - a whole design run, as the command line does it.
"""
from .energy import Evaluation, evaluate
from .errors import InputError
from .optimize import Guide, Problem, SolveResult, Solver, Weights
from .session import Settings, WebSession

__all__ = ["Evaluation", "evaluate", "InputError", "Guide", "Problem", "SolveResult",
           "Solver", "Weights", "Settings", "WebSession"]
