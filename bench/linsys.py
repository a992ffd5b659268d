"""Benchmark of the linear-system back ends of :mod:`solver.linsys`.

Builds one realistic Schur-complement system per grid size (a smooth synthetic
GGG web, assembled by :class:`solver.optimize.Solver` for each back end, since
the storage layout differs) and times factor + solve (median of a few runs).

    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/linsys.py [--json] [--sizes 42x36,100x100]
                                                            [--backends banded,multifrontal]

``--json`` prints one JSON object {"<m>x<n>": {"<backend>": {"ms": .., "init_ms": ..,
"assemble_ms": .., "runs": .., "residual": ..}}}.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402

from solver import optimize as O  # noqa: E402

SIZES = [(42, 36), (100, 100), (200, 200)]
BACKENDS = ["banded", "compact-banded", "superlu", "ndsuperlu", "multifrontal", "auto"]
# skip back ends that are hopeless (memory or minutes) at a size
SKIP = {"banded": lambda m, n: min(m, n) > 120, "compact-banded": lambda m, n: min(m, n) > 120}


def synthetic_web(m, n):
    P = np.zeros((m, n, 3))
    r, c = np.meshgrid(np.arange(m), np.arange(n), indexing="ij")
    s = 42.0 / max(m, n)  # same physical extent for every size
    P[..., 0] = (c * 0.1 + r * 0.05) * s
    P[..., 1] = r * 0.087 * s
    P[..., 2] = 0.3 * np.sin(P[..., 0]) * np.cos(P[..., 1])
    return P


def bench_one(m, n, backend, runs):
    P = synthetic_web(m, n)
    pb = O.Problem("GGG", m, n, 0.1 * 42.0 / max(m, n), appro_ids=np.arange(n),
                   appro_pos=P[0].copy())
    t0 = time.perf_counter()
    s = O.Solver(pb, P, rule="gn", backend=backend)
    t1 = time.perf_counter()
    data, rhs, *_ = s._assemble(s.mu_pos, s.mu_aux)
    t2 = time.perf_counter()
    x = s.sys.solve(data, rhs)  # warm-up: first-touch allocations
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        x = s.sys.solve(data, rhs)
        times.append(time.perf_counter() - t)
    # residual through the storage: rebuild A from entry indices of a sparse reference
    res = _residual(s, data, x, rhs)
    return {"ms": 1e3 * float(np.median(times)), "runs": runs,
            "init_ms": 1e3 * (t1 - t0), "assemble_ms": 1e3 * (t2 - t1),
            "class": type(s.sys).__name__, "residual": res}


def _residual(solver, data, x, rhs):
    """|A x - b| / |b| with A read back from the storage through block_index
    (a block not stored as (u, v) is the transpose of the stored (v, u))."""
    sys_ = solver.sys
    ndof = rhs.size
    S = solver.lay.S
    a = np.repeat(S, S.shape[1], axis=1).ravel()
    b = np.tile(S, (1, S.shape[1])).ravel()
    H = solver.H_lin
    U, V = np.unique(np.stack([np.concatenate([a, H.row]), np.concatenate([b, H.col])]), axis=1)
    d = np.append(data[: sys_.size], 0.0)
    i1 = sys_.block_index(U, V)
    i2 = np.swapaxes(sys_.block_index(V, U), -1, -2)
    vals = np.where(i1 != sys_.size, d[i1], d[i2])
    k = np.arange(3)
    I = (3 * U[:, None, None] + k[:, None] + 0 * k).ravel()
    J = (3 * V[:, None, None] + 0 * k[:, None] + k).ravel()
    A = sp.csr_matrix((vals.ravel(), (I, J)), shape=(ndof, ndof))
    return float(np.linalg.norm(A @ x - rhs) / np.linalg.norm(rhs))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--sizes", default=",".join(f"{m}x{n}" for m, n in SIZES))
    ap.add_argument("--backends", default=",".join(BACKENDS))
    ap.add_argument("--runs", type=int, default=5)
    a = ap.parse_args(argv)
    out = {}
    for sz in a.sizes.split(","):
        m, n = map(int, sz.lower().split("x"))
        out[sz] = {}
        for be in a.backends.split(","):
            if be in SKIP and SKIP[be](m, n):
                continue
            runs = a.runs if not (be in ("superlu", "ndsuperlu") and m * n > 20000) else 1
            r = bench_one(m, n, be, runs)
            out[sz][be] = r
            if not a.json:
                print(f"{sz:>9} {be:>13} ({r['class']}): factor+solve {r['ms']:9.1f} ms"
                      f"  init {r['init_ms']:8.1f} ms  assemble {r['assemble_ms']:7.1f} ms"
                      f"  residual {r['residual']:.1e}", flush=True)
    if a.json:
        print(json.dumps(out))


if __name__ == "__main__":
    main()
