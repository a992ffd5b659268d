"""Drag benchmarks (issue 4): ``.venv/bin/python bench/drag.py [--json] [--moves K] [--large]
[--fair-hessian {majorized,exact}]``.

Prints one JSON object (``--json``) or a table:

* ``drag_update_ms``: median wall time of one drag update (one mouse move:
  new target + 3 warm-started damped Gauss-Newton iterations of the full
  GGG energy, :class:`solver.drag.Drag`) on a 20 x 20 exact GGG web (a
  cylinder web built inline) and on the paper's 42 x 36 GGG web (GGG.obj from
  ``GRIDSHELL_REFERENCE_DATA``, default ``../shared/data``; an exact 42 x 36
  cylinder web if the file is absent). The first strip is approximated, one
  interior vertex is dragged along the surface normal in small steps, and
  the solver is built once at the press (not timed);
* ``iso_speedup``: per-iteration time of the full GGG energy divided by that
  of the isometric energy (Eq. 24, :mod:`solver.iso`) on the same 42 x 36 web
  with the same solver infrastructure (same drag, same back end; damped
  Gauss-Newton steps for the full energy, the isometric drag's LM steps,
  which add one energy evaluation per step, for E_iso; its step reaches the
  exact step's model decrease within 2 %), the two drags' moves interleaved
  so that both see the same machine speed;
* ``iso_speedup_by_size``: the same ratio on the 20 x 20 web too, where the
  factorizations are cheap, and with ``--large`` on a 100 x 100 cylinder web
  (nested-dissection back end, 5 moves);
* ``iteration_parts_ms``: for both energies (42 x 36), the mean ``assembly`` and
  ``solve`` time of one iteration (for the full energy: factorization and
  triangular solves; for the isometric one: the factorization of its
  narrower system and the conjugate-gradient iterations that bring its step
  to the exact Gauss-Newton one, :mod:`solver.iso`);
* ``bandwidth``: the band of the factorized matrix of both (42 x 36).

``--fair-hessian exact`` factorizes the isometric energy's exact system
instead (``solver.iso.FAIR_HESSIAN``), for comparison.

Solver only, no ``bpy``. Timing is single-threaded BLAS
(``OPENBLAS_NUM_THREADS=1`` is set here unless already set).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402

from solver import drag as DR  # noqa: E402
from solver import objio  # noqa: E402
from solver.session import Settings, WebSession  # noqa: E402

DATA = os.environ.get("GRIDSHELL_REFERENCE_DATA", os.path.join(ROOT, "..", "shared", "data"))


def cylinder_web(m, n, h=None, radius=1.0):
    """Exact discrete GGG web: uniform samples of helices on a cylinder
    (the lattice (s, z) = r a + c b of the developing chart, as tests/analytic.py)."""
    h = h or 2.0 / max(m, n)
    r = np.arange(m, dtype=float)[:, None] - (m - 1) / 2
    c = np.arange(n, dtype=float)[None, :] - (n - 1) / 2
    s = h * (0.35 * r + 1.0 * c)
    z = h * (1.0 * r + 0.25 * c)
    return np.stack([radius * np.cos(s / radius), radius * np.sin(s / radius), z], axis=-1)


def ggg_42x36():
    path = os.path.join(DATA, "GGG.obj")
    if os.path.exists(path):
        return objio.read_web_obj(path, cols=36)[0], "GGG.obj"
    return cylinder_web(42, 36), "cylinder"


def session_of(P):
    n = P.shape[1]
    return WebSession(P, Settings(kind="GGG"), np.arange(n), P[0].copy())


def drag_times(P, moves=15, isometric=False):
    """Per-move wall times (s) of a drag of an interior vertex along its
    normal, 0.1 reference lengths per move; the session is restored after.
    ``isometric`` may be a tuple of flags: then one drag per flag runs with
    their moves interleaved (move k of each in turn), so that all see the
    same phase of a machine whose speed drifts, and a list of
    (times, drag) comes back."""
    flags = isometric if isinstance(isometric, tuple) else (isometric,)
    m, n, _ = P.shape
    v = (m // 2) * n + n // 2
    X = P.reshape(-1, 3)
    nrm = np.cross(X[v + 1] - X[v - 1], X[v + n] - X[v - n])
    nrm /= np.linalg.norm(nrm)
    runs = []
    for iso in flags:
        s = session_of(P)
        runs.append((s, DR.Drag(s, v, isometric=iso), []))
    for k in range(1, moves + 1):
        for s, d, times in runs:
            t = time.perf_counter()
            d.move(X[v] + 0.1 * k * s.L * nrm)
            times.append(time.perf_counter() - t)
    out = []
    for _, d, times in runs:
        d.cancel()
        out.append((np.array(times), d))
    return out if isinstance(isometric, tuple) else out[0]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--moves", type=int, default=15)
    ap.add_argument("--large", action="store_true",
                    help="also the iso speedup on a 100 x 100 web (about 10 s more)")
    ap.add_argument("--fair-hessian", choices=("majorized", "exact"), default=None,
                    help="how the isometric system takes fairness (default: solver.iso's)")
    a = ap.parse_args(argv)
    if a.fair_hessian:
        from solver import iso
        iso.FAIR_HESSIAN = a.fair_hessian
    out = {"drag_update_ms": {}, "iso_speedup": None}
    info = {}
    webs = {"20x20": (cylinder_web(20, 20), "cylinder")}
    webs["42x36"] = ggg_42x36()
    for key, (P, src) in webs.items():
        t, _ = drag_times(P, a.moves)
        out["drag_update_ms"][key] = round(1e3 * float(np.median(t)), 3)
        info[key] = src
    # interleaved, so that a drift of the machine's speed hits both alike;
    # "iso_speedup" is the 42 x 36 web's, the figure
    out["iso_speedup_by_size"] = {}
    for key, (P, _) in webs.items():
        (full, df), (iso, di) = drag_times(P, a.moves, isometric=(False, True))
        out["iso_speedup_by_size"][key] = round(float(np.median(full) / np.median(iso)), 3)
    out["iso_speedup"] = out["iso_speedup_by_size"]["42x36"]
    if a.large:
        (full_l, _), (iso_l, _) = drag_times(cylinder_web(100, 100), 5, isometric=(False, True))
        out["iso_speedup_by_size"]["100x100"] = round(float(np.median(full_l) / np.median(iso_l)), 3)
    # where an iteration's time goes (means over the drag): the energy's own
    # assembly and its solve
    out["iteration_parts_ms"] = {
        name: {part: round(1e3 * d.solver.timing[part] / max(d.solver.nit, 1), 3)
               for part in ("assembly", "solve")}
        for name, d in (("full", df), ("iso", di))}
    out["bandwidth"] = {name: getattr(d.solver.sys, "bw", None)
                        for name, d in (("full", df), ("iso", di))}
    if a.json:
        print(json.dumps(out))
        return 0
    for key, ms in out["drag_update_ms"].items():
        print(f"drag update {key} ({info[key]}): {ms:.1f} ms (3 iterations)")
    print(f"iso speedup per iteration (42x36): {out['iso_speedup']:.2f}x "
          f"(full {1e3 * np.median(full) / 3:.1f} ms, iso {1e3 * np.median(iso) / 3:.1f} ms)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
