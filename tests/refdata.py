"""Where the tests find the paper's reference files (never copied here).

``GRIDSHELL_REFERENCE_DATA`` names the folder; the default is ``../shared/data``
beside the repository. :func:`ref` skips the calling test with a message when
a file is absent, so the suite runs (with skips) without the data.
"""
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("GRIDSHELL_REFERENCE_DATA", ROOT.parent / "shared" / "data"))


def ref(name) -> Path:
    """Path of reference file ``name``; skips the test when it is absent."""
    p = DATA / name
    if not p.is_file():
        pytest.skip(f"reference data {p} not found (set GRIDSHELL_REFERENCE_DATA)")
    return p
