"""Solver benchmarks (issue 2): ``.venv/bin/python bench/solver.py [--json] [--quick]``.

Prints one JSON object (``--json``) or a table:

* ``lm_iteration_ms``: median wall time of one LM iteration (assembly, Schur
  elimination, factorization, solve, energy) on the paper's GGG and AAG webs
  (42 x 36) and on synthetic GGG webs of 100 x 100 and 200 x 200 vertices
  (a triangular lattice centrally projected onto a sphere: great circles);
* ``lm_iteration_parts_ms``: for the 42 x 36 webs, the medians of the
  iteration's parts: ``assembly``, ``solve`` (factorization, triangular
  solves, back substitution) and ``other`` (LM scaling, acceleration, energy);
* ``design_s`` and ``E_c``: a 42-row design from the paper's first curve
  (curve5.obj) for GGG, AAG and AGG with the paper's guide curve, with
  ``--tolerance`` at the issue's target (3e-7 GGG, 1e-5 AAG/AGG); also
  ``E_fair_per_vertex``, ``rows`` (the rows the design reached: growth stops
  early when the web's inner part intersects itself) and ``stopped``;
* ``polish``: the polish of the paper's finished AAG web through the design
  path (``--kind AAG --web AAG.obj --cols 36 --rows 42``, default weights, tolerance 1e-5): wall
  time, iterations and E_c reached; ``AAG_paper_no_acceleration`` the same
  with the LM's geodesic acceleration off;
* ``peak_rss_mb``: peak resident memory of this process.

The paper's files are read from ``GRIDSHELL_REFERENCE_DATA`` (default
``../shared/data``); entries that need them are ``null`` when absent.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402

from solver import design as DS  # noqa: E402
from solver import objio, optimize as OPT, web as W  # noqa: E402

DATA = os.environ.get("GRIDSHELL_REFERENCE_DATA", os.path.join(ROOT, "..", "shared", "data"))


def sphere_web(m, n, h=None):
    """GGG-like web: a triangular lattice on the plane z = 1, centrally projected
    onto the unit sphere (every family lies on great circles)."""
    h = h or 1.2 / max(m, n)
    r, c = np.meshgrid(np.arange(m) - m / 2, np.arange(n) - n / 2, indexing="ij")
    X = np.stack([(c + 0.5 * r) * h, r * h * np.sqrt(3) / 2, np.ones_like(r, float)], axis=-1)
    return X / np.linalg.norm(X, axis=-1, keepdims=True)


def lm_iteration_ms(P, kind, iterations=5, parts=None):
    """Median wall time (ms) of one LM iteration; if ``parts`` (a dict) is
    given, it receives the medians of the iteration's parts: ``assembly``
    (per-vertex blocks, scatter, linear terms), ``solve`` (factorization,
    triangular solves, back substitution) and ``other`` (the LM's scaling,
    geodesic acceleration, energy and record)."""
    m, n, _ = P.shape
    pb = OPT.Problem(kind, m, n, W.reference_length(P[0]), appro_ids=np.arange(n),
                     appro_pos=P[0].copy())
    s = OPT.Solver(pb, P, rule="lm")
    times, asm, sol = [], [], []
    for _ in range(iterations):
        a0, s0 = s.timing["assembly"], s.timing["solve"]
        t = time.perf_counter()
        s.step()
        times.append(time.perf_counter() - t)
        asm.append(s.timing["assembly"] - a0)
        sol.append(s.timing["solve"] - s0)
    if parts is not None:
        med = lambda v: round(1e3 * float(np.median(v)), 2)  # noqa: E731
        parts.update(assembly=med(asm), solve=med(sol),
                     other=med(np.array(times) - np.array(asm) - np.array(sol)))
    return 1e3 * float(np.median(times))


def polish_aag(accelerate=True):
    """Polish of the paper's AAG web as `design --kind AAG --web AAG.obj --cols 36 --rows 42` does;
    ``accelerate=False`` switches the LM's geodesic acceleration off (for comparison only: every
    Solver the design makes gets ``accelerate = False``)."""
    init = OPT.Solver.__init__

    def without(self, *a, **k):
        init(self, *a, **k)
        self.accelerate = False
    if not accelerate:
        OPT.Solver.__init__ = without
    try:
        t = time.perf_counter()
        _, rep = DS.run({"kind": "AAG", "web": os.path.join(DATA, "AAG.obj"), "cols": 36, "rows": 42})
    finally:
        OPT.Solver.__init__ = init
    return {"seconds": time.perf_counter() - t, "iterations": rep["iterations"], "E_c": rep["E_c"]}


def design(kind, guide=False):
    d = {"kind": kind, "curve": os.path.join(DATA, "curve5.obj"), "rows": 42,
         "tolerance": 3e-7 if kind == "GGG" else 1e-5}
    if guide:
        d["guide"] = os.path.join(DATA, "guideCurve.obj")
    t = time.perf_counter()
    _, rep = DS.run(d)
    return time.perf_counter() - t, rep


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--quick", action="store_true", help="skip the 200 x 200 web and the designs")
    a = ap.parse_args(argv)
    have = os.path.exists(os.path.join(DATA, "curve5.obj"))
    out = {"lm_iteration_ms": {}, "lm_iteration_parts_ms": {}, "design_s": {}, "E_c": {},
           "E_fair_per_vertex": {}, "rows": {}, "stopped": {}}
    for kind in ("GGG", "AAG"):
        path = os.path.join(DATA, f"{kind}.obj")
        parts = out["lm_iteration_parts_ms"][f"{kind}_42x36"] = {}
        out["lm_iteration_ms"][f"{kind}_42x36"] = (
            lm_iteration_ms(objio.read_web_obj(path, cols=36)[0], kind, parts=parts)
            if os.path.exists(path) else None)
    out["polish"] = {"AAG_paper": polish_aag() if have else None,
                     "AAG_paper_no_acceleration": polish_aag(accelerate=False) if have else None}
    sizes = (100,) if a.quick else (100, 200)
    for s in sizes:
        out["lm_iteration_ms"][f"GGG_{s}x{s}"] = lm_iteration_ms(sphere_web(s, s), "GGG", 3)
    if not a.quick:
        for key, kind, guide in (("GGG_curve5_42", "GGG", False), ("AAG_curve5_42", "AAG", False),
                                 ("AGG_curve5_guide_42", "AGG", True)):
            if not have:
                for k in ("design_s", "E_c", "E_fair_per_vertex", "rows", "stopped"):
                    out[k][key] = None
                continue
            secs, rep = design(kind, guide)
            out["design_s"][key] = secs
            out["E_c"][key] = rep["E_c"]
            out["E_fair_per_vertex"][key] = rep["E_fair_per_vertex"]
            out["rows"][key] = rep["rows"]
            out["stopped"][key] = rep["stopped"]
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    if a.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(k, v)
    if not have:
        print(f"bench: reference data not found in {DATA}; those entries are null", file=sys.stderr)


if __name__ == "__main__":
    main()
