# SPDX-License-Identifier: GPL-3.0-or-later
"""Gridshell Webs: a Blender extension around the pure NumPy/SciPy ``solver``.

This file only registers and unregisters. Blender imports the package as
``bl_ext.<repo>.gridshell_webs``, so every import inside it is relative.

Blender ships NumPy but not SciPy; the extension bundles SciPy 1.15.3 wheels.
Blender installs the wheels of *all* extensions into one shared site-packages
and keeps the highest version of each, so another extension's SciPy can win.
``register()`` therefore checks the SciPy it got: on a problem it prints a
warning, stores it in :data:`SCIPY_PROBLEM` and still registers the panels,
which show the message instead of the tools; it never raises.
"""
from __future__ import annotations

from . import panels

#: Why SciPy is unusable here (shown in the sidebar), or None when it works.
SCIPY_PROBLEM: str | None = None

try:
    # The operators reach the solver, which imports SciPy; a broken SciPy must
    # not stop the package from loading (the panel has to be able to say so).
    from . import operators
except Exception as exc:  # noqa: BLE001 - any import failure is reported, not raised
    operators = None
    _OPERATORS_IMPORT_ERROR: str | None = f"{type(exc).__name__}: {exc}"
else:
    _OPERATORS_IMPORT_ERROR = None

#: SciPy series the wheels carry; another version is accepted if it works.
SCIPY_SERIES = "1.15."


def check_scipy() -> str | None:
    """Return None if SciPy works with this Blender's NumPy, else a message for the user."""
    hint = ("Gridshell Webs bundles SciPy 1.15.3. Blender shares wheels between extensions and "
            "keeps the newest, so another extension's SciPy may have replaced it: disable that "
            "extension or ask its authors to use SciPy 1.15.x, then restart Blender.")
    try:
        import numpy as np
        import scipy
    except Exception as exc:  # noqa: BLE001
        return f"SciPy could not be imported ({type(exc).__name__}: {exc}). {hint}"
    where = f"SciPy {getattr(scipy, '__version__', '?')} from {getattr(scipy, '__file__', '?')}"
    try:
        import scipy.linalg
        import scipy.sparse
        import scipy.sparse.linalg

        a = scipy.sparse.csc_matrix(np.array([[4.0, 1.0], [1.0, 3.0]]))
        x = scipy.sparse.linalg.spsolve(a, np.array([1.0, 2.0]))
        y = scipy.linalg.solve(a.toarray(), np.array([1.0, 2.0]))
        if not np.allclose(x, y):
            raise ArithmeticError("sparse and dense solves disagree")
    except Exception as exc:  # noqa: BLE001
        return (f"{where} does not work with NumPy {np.__version__} "
                f"({type(exc).__name__}: {exc}). {hint}")
    if not scipy.__version__.startswith(SCIPY_SERIES):
        print(f"Gridshell Webs: note: using {where} instead of the bundled 1.15.3; "
              "it passed the self-check.")
    return None


def _modules():
    return tuple(m for m in (operators, panels) if m is not None)


def register() -> None:
    global SCIPY_PROBLEM
    SCIPY_PROBLEM = check_scipy()
    if SCIPY_PROBLEM is None and _OPERATORS_IMPORT_ERROR is not None:
        SCIPY_PROBLEM = f"The operators failed to load ({_OPERATORS_IMPORT_ERROR})."
    if SCIPY_PROBLEM is not None:
        print(f"Gridshell Webs: WARNING: {SCIPY_PROBLEM}")
    for module in _modules():
        module.register()


def unregister() -> None:
    for module in reversed(_modules()):
        module.unregister()
