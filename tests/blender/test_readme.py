"""The README's scripting example runs as printed (so the README stays true)."""
from __future__ import annotations

import os
from pathlib import Path

import bpy

README = Path(__file__).resolve().parents[2] / "README.md"


def scripting_example() -> str:
    """The first ```python block after the README's "## Scripting" heading."""
    text = README.read_text(encoding="utf-8")
    start = text.index("```python", text.index("## Scripting")) + len("```python")
    return text[start:text.index("```", start)]


def test_readme_scripting_example_runs(tmp_path, capfd):
    code = scripting_example()
    assert "/tmp/cut" in code  # the example's output directory, redirected below
    exec(compile(code.replace("/tmp/cut", str(tmp_path / "cut")), str(README), "exec"), {})
    web = bpy.context.active_object
    assert web.gridshell.is_web and (web.gridshell.kind, web.gridshell.rows, web.gridshell.cols) == ("AAG", 16, 24)
    assert web.gridshell.E_c < 1e-5
    assert sorted(os.listdir(tmp_path / "cut")) == ["nodes.csv", "report.json", "slats.csv", "slats.dxf",
                                                     "slats.svg"]
    assert {"Arch Web Slats", "Arch Web Flat Slats"} <= {c.name for c in bpy.data.collections}
    printed = capfd.readouterr()
    assert "Error" not in printed.out + printed.err
