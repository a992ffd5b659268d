"""Shared by both suites; must stay importable without bpy and without SciPy.

* ``tests/solver`` runs in ``.venv`` (NumPy + SciPy, no bpy): the repository root
  goes on ``sys.path`` so that ``import solver`` finds the source tree.
* ``tests/blender`` runs in ``.venv-bpy42`` / ``.venv-bpy53`` (bpy, no SciPy); its
  own conftest imports bpy. It loads the add-on as ``bl_ext.user_default.
  gridshell_webs``, a different module name, so the source ``solver`` on the path
  cannot stand in for the installed one.
* Outside a bpy environment ``tests/blender`` is not collected, so plain
  ``.venv/bin/python -m pytest tests`` runs the solver suite only.
"""
import importlib.util
import os
import sys

TESTS = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(TESTS)

if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

collect_ignore = []
if importlib.util.find_spec("bpy") is None:
    collect_ignore.append("blender")
