"""How far AGG growth from curve5 reaches, over the settings a designer has
(issue 2's 42-row AGG target): ``.venv/bin/python bench/agg_rows.py [--json]
[--rows 42] [--jobs 2] [--only NAME,NAME]``.

Each variant is one ``python -m solver design --kind AGG`` run (through
:func:`solver.design.run`) from curve5.obj with guideCurve.obj unless it says
otherwise, asking for ``--rows`` rows; growth stops by itself where the web
folds or crosses (kept: the rows of the last clean check). For every variant
it prints the rows reached, E_c, E_fair_per_vertex, bbd, the seconds, and
``strip_ratio``: the first strip's narrowest U edge (V_0 to V_1) in the
result divided by its narrowest one as built. The first strip is free to
move except V_0, and on curve5 it pinches near the guided column as the far
rows widen, which is where the folds that stop growth appear (a ratio far
below 1 says so).

Prints a table or one JSON object ``{"<variant>": {"rows", "E_c",
"E_fair_per_vertex", "bbd", "strip_ratio", "seconds", "stopped"}}``.
Reference data from ``GRIDSHELL_REFERENCE_DATA`` (default ``../shared/data``).
Variants run ``--jobs`` at a time (processes; default 2).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402

from solver import design as DS  # noqa: E402

DATA = os.environ.get("GRIDSHELL_REFERENCE_DATA", os.path.join(ROOT, "..", "shared", "data"))

#: name -> design keys on top of the AGG design from curve5 with the guide.
#: None for "guide" means no guide; "strip" replaces the curve by the paper's
#: AGG strip.
VARIANTS = {
    "default": {},
    "no guide": {"guide": None},
    "width 0.5": {"width-start": 0.5, "width-end": 0.5},
    "width 0.5 to 1": {"width-start": 0.5, "width-end": 1.0},
    "width 1.5": {"width-start": 1.5, "width-end": 1.5},
    "tilt 10": {"tilt-start": 10.0, "tilt-end": 10.0},
    "tilt -10": {"tilt-start": -10.0, "tilt-end": -10.0},
    "flip side": {"flip-side": True},
    "lambda-fair 3e-4": {"lambda-fair": 3e-4},
    "lambda-fair 1e-3": {"lambda-fair": 1e-3},
    "lambda-guide 0.01": {"lambda-guide": 0.01},
    "lambda-guide 1": {"lambda-guide": 1.0},
    "approximate strip": {"approximate": "strip"},
    "paper strip, angle 70": {"strip": "AGG.obj", "cols": 36, "diagonal": "mirrored",
                              "guide-angle": 70.0},
}


def design(name, rows):
    """One variant's design dict."""
    d = {"kind": "AGG", "curve": os.path.join(DATA, "curve5.obj"),
         "guide": os.path.join(DATA, "guideCurve.obj"), "rows": rows}
    for k, v in VARIANTS[name].items():
        if k == "strip":
            d.pop("curve")
            d["strip"] = os.path.join(DATA, v)
        else:
            d[k] = v
    if d.get("guide") is None:
        d.pop("guide", None)
    return d


def _narrowest(P):
    return float(np.linalg.norm(P[1] - P[0], axis=1).min())


def run(name, rows):
    """Grow one variant; returns its figures."""
    d = design(name, rows)
    built, _ = DS.build_session(DS.normalize(dict(d, rows=2)))
    s, rep = DS.run(d)
    return {"rows": rep["rows"], "E_c": rep["E_c"],
            "E_fair_per_vertex": rep["E_fair_per_vertex"], "bbd": rep["bbd"],
            "strip_ratio": _narrowest(s.P) / _narrowest(built.P),
            "seconds": rep["seconds"]["total"], "stopped": rep["stopped"]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--rows", type=int, default=42)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--only", help="comma-separated variant names")
    a = ap.parse_args(argv)
    for f in ("curve5.obj", "guideCurve.obj", "AGG.obj"):
        if not os.path.isfile(os.path.join(DATA, f)):
            sys.exit(f"bench/agg_rows.py needs {f} in {DATA} (set GRIDSHELL_REFERENCE_DATA)")
    names = list(VARIANTS) if not a.only else [n.strip() for n in a.only.split(",")]
    for n in names:
        if n not in VARIANTS:
            sys.exit(f"unknown variant {n!r}; variants: {', '.join(VARIANTS)}")
    with ProcessPoolExecutor(max(1, a.jobs)) as ex:
        res = dict(zip(names, ex.map(run, names, [a.rows] * len(names))))
    if a.json:
        print(json.dumps(res))
        return
    print(f"AGG from curve5 asking for {a.rows} rows (guideCurve.obj unless 'no guide')")
    print(f"{'variant':24s} {'rows':>4s} {'E_c':>9s} {'E_fair/|V|':>10s} {'bbd':>6s} "
          f"{'strip_ratio':>11s} {'s':>5s}")
    for n, r in res.items():
        print(f"{n:24s} {r['rows']:4d} {r['E_c']:9.2e} {r['E_fair_per_vertex']:10.2e} "
              f"{r['bbd']:6.2f} {r['strip_ratio']:11.3f} {r['seconds']:5.1f}")


if __name__ == "__main__":
    main()
