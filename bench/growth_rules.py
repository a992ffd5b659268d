"""Growth step rules side by side (issue 2): ``.venv/bin/python bench/growth_rules.py [--json]
[--rules gn,lmcap,lm] [--rows 42] [--kinds GGG,AAG,AGG]``.

Grows the three 42-row designs of ``bench/solver.py`` from curve5 (AGG with
guideCurve.obj) with each growth rule of :class:`solver.optimize.Solver` and
then polishes them the same way (LM, ``solver.design.polish``):

* ``gn``: the growth rule (fixed small damping, step x 0.75, bounded, no
  acceptance test; the paper code's rule and the default);
* ``lmcap``: Madsen-Nielsen LM whose damping may not rise above the growth
  damping (a step rejected at the cap is taken, bounded);
* ``lm``: the textbook LM (gain-ratio acceptance, unbounded damping), which
  shared/notes/growth-stability.md saw diverge in growth.

Prints a table or one JSON object ``{"<kind>": {"<rule>": {"rows", "E_c",
"E_fair_per_vertex", "bbd", "iterations", "seconds", "stopped"}}}``.
Reference data from ``GRIDSHELL_REFERENCE_DATA`` (default ``../shared/data``).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from solver import design as DS  # noqa: E402

DATA = os.environ.get("GRIDSHELL_REFERENCE_DATA", os.path.join(ROOT, "..", "shared", "data"))


def grow(kind, rule, rows):
    """One design grown with ``rule`` and polished with LM; returns its figures."""
    d = {"kind": kind, "curve": os.path.join(DATA, "curve5.obj"), "rows": rows,
         "tolerance": 3e-7 if kind == "GGG" else 1e-5}
    if kind == "AGG":
        d["guide"] = os.path.join(DATA, "guideCurve.obj")
    t = time.perf_counter()
    d = DS.normalize(d)
    s, _ = DS.build_session(d)
    s.settings.optimizer = rule  # growth rounds use the forced rule
    try:
        for what, _ in s.grow_steps(rows - s.shape[0]):
            pass
        s.settings.optimizer = "auto"  # the finishing rounds: LM, as in a design run
        for _ in DS.polish(s):
            pass
        ev = s.evaluate()
        out = {"rows": ev.rows, "E_c": ev.E_c, "E_fair_per_vertex": ev.E_fair_per_vertex,
               "bbd": ev.bbd, "stopped": s.stopped}
    except Exception as exc:  # a rule that breaks down is a result here, not a crash
        out = {"rows": s.shape[0], "E_c": None, "E_fair_per_vertex": None, "bbd": None,
               "stopped": f"{type(exc).__name__}: {exc}"}
    out.update({"iterations": s.iterations, "seconds": time.perf_counter() - t})
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--rules", default="gn,lmcap,lm")
    ap.add_argument("--kinds", default="GGG,AAG,AGG")
    ap.add_argument("--rows", type=int, default=42)
    a = ap.parse_args(argv)
    if not os.path.exists(os.path.join(DATA, "curve5.obj")):
        print(f"reference data not found in {DATA} (set GRIDSHELL_REFERENCE_DATA)", file=sys.stderr)
        return 2
    res = {k: {r: grow(k, r, a.rows) for r in a.rules.split(",")} for k in a.kinds.split(",")}
    if a.json:
        print(json.dumps(res))
        return 0
    print(f"{'kind':5s} {'rule':6s} {'rows':>4s} {'E_c':>9s} {'E_fair/|V|':>10s} {'bbd':>6s} "
          f"{'its':>5s} {'s':>6s}  stopped")
    fmt = lambda v, f: format(v, f) if v is not None else "-"  # noqa: E731
    for k, by in res.items():
        for r, o in by.items():
            print(f"{k:5s} {r:6s} {o['rows']:4d} {fmt(o['E_c'], '9.2e')} "
                  f"{fmt(o['E_fair_per_vertex'], '10.2e')} {fmt(o['bbd'], '6.2f')} "
                  f"{o['iterations']:5d} {o['seconds']:6.1f}  {o['stopped'] or ''}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
