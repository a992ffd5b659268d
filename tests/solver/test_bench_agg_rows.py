"""bench/agg_rows.py runs and reports what its README table shows (a short
run: 6 rows of two variants, where nothing stops growth)."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.refdata import ref

ROOT = Path(__file__).resolve().parents[2]


def test_agg_rows_short_run():
    data = ref("curve5.obj").parent  # skips without the reference data
    for f in ("guideCurve.obj", "AGG.obj"):
        if not (data / f).is_file():
            pytest.skip(f"reference file {f} missing")
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", GRIDSHELL_REFERENCE_DATA=str(data))
    out = subprocess.run([sys.executable, "bench/agg_rows.py", "--json", "--rows", "6",
                          "--jobs", "1", "--only", "default,no guide"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300, env=env)
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout.splitlines()[-1])
    assert set(res) == {"default", "no guide"}
    for r in res.values():
        assert set(r) == {"rows", "E_c", "E_fair_per_vertex", "bbd", "strip_ratio", "seconds",
                          "stopped"}
        assert r["rows"] == 6 and r["stopped"] is None
        assert 0.0 < r["E_c"] < 1e-3 and 0.3 < r["strip_ratio"] < 1.5
    bad = subprocess.run([sys.executable, "bench/agg_rows.py", "--only", "nonsense"], cwd=ROOT,
                         capture_output=True, text=True, timeout=60, env=env)
    assert bad.returncode != 0 and "unknown variant" in bad.stderr
