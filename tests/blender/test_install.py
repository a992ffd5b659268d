"""The built extension installs, registers and runs on its bundled SciPy."""
from __future__ import annotations

import importlib
import os
import subprocess
import sys
import types
import zipfile

import bpy
import numpy
import pytest

from gs_helpers import RecordingLayout

EXT_ID = "gridshell_webs"
MODULE = f"bl_ext.user_default.{EXT_ID}"
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
# Set by conftest.py before bpy was imported.
USER_RESOURCES = os.environ.get("BLENDER_USER_RESOURCES", "")

# NumPy that each Blender release bundles (Blender's versions.cmake); the test
# venvs pin the same so that the add-on meets the NumPy a real Blender has.
BLENDER_NUMPY = {
    (4, 2): "1.24.", (4, 3): "1.24.", (4, 4): "1.24.",
    (4, 5): "1.26.", (5, 0): "1.26.",
    (5, 1): "2.3.", (5, 2): "2.3.", (5, 3): "2.3.",
}


def inside(path: str, folder: str) -> bool:
    path, folder = os.path.realpath(path), os.path.realpath(folder)
    return os.path.commonpath([path, folder]) == folder


def blender_ext_cli() -> str:
    """Blender's own extension command line (stdlib only), from this Blender."""
    path = os.path.join(bpy.utils.system_resource("SCRIPTS"), "addons_core", "bl_pkg", "cli", "blender_ext.py")
    assert os.path.isfile(path), path
    return path


def blender_tags() -> str:
    path = os.path.join(bpy.utils.system_resource("SCRIPTS"), "modules", "_bpy_internal", "extensions", "tags.py")
    assert os.path.isfile(path), path
    return path


def run_cli(*args: str) -> subprocess.CompletedProcess:
    # sys.executable is the venv's python under the bpy module and Blender's own
    # python inside a Blender binary; the CLI needs Python >= 3.11 (tomllib).
    return subprocess.run([sys.executable, blender_ext_cli(), *args],
                          capture_output=True, text=True, timeout=120)


# --- loading ----------------------------------------------------------------

def test_loaded_as_extension(addon):
    assert addon.__name__ == MODULE
    assert sys.modules[MODULE] is addon
    assert MODULE in bpy.context.preferences.addons
    # Installed into the temporary user resources, not imported from the checkout.
    assert USER_RESOURCES and os.path.abspath(addon.__file__).startswith(
        os.path.abspath(USER_RESOURCES) + os.sep), addon.__file__


def test_register_found_no_scipy_problem(addon):
    assert addon.SCIPY_PROBLEM is None
    assert addon.check_scipy() is None


def test_scipy_is_the_bundled_wheel(addon):
    import scipy
    import scipy.sparse.linalg

    assert scipy.__version__ == "1.15.3"
    # Unpacked from the zip's wheel into <user>/extensions/.local/..., not a venv's.
    assert inside(scipy.__file__, USER_RESOURCES), scipy.__file__
    assert os.sep + ".local" + os.sep in scipy.__file__, scipy.__file__
    # The wheel matching this Python was chosen: its extension modules load.
    lu = scipy.sparse.linalg.splu(scipy.sparse.identity(3, format="csc") * 2.0)
    assert numpy.allclose(lu.solve(numpy.ones(3)), 0.5)


def test_numpy_is_blenders_version():
    key = tuple(bpy.app.version[:2])
    if key not in BLENDER_NUMPY:
        pytest.skip(f"no NumPy expectation recorded for Blender {key}")
    assert numpy.__version__.startswith(BLENDER_NUMPY[key]), (bpy.app.version_string, numpy.__version__)


def test_solver_is_a_subpackage_of_the_extension(addon):
    web = importlib.import_module(f"{MODULE}.solver.web")
    assert web.__name__ == f"{MODULE}.solver.web"
    assert inside(web.__file__, os.path.dirname(addon.__file__))
    faces = web.quad_faces(3, 3)
    assert faces.shape == (4, 4)
    assert faces[0].tolist() == [0, 1, 4, 3]


# --- user interface ---------------------------------------------------------

def test_panel_registered(addon):
    assert hasattr(bpy.types, "GRIDSHELL_PT_main")
    cls = bpy.types.GRIDSHELL_PT_main
    assert (cls.bl_space_type, cls.bl_region_type, cls.bl_category, cls.bl_label) == (
        "VIEW_3D", "UI", "Gridshell", "Gridshell Webs")


def draw_panel():
    layout = RecordingLayout()
    bpy.types.GRIDSHELL_PT_main.draw(types.SimpleNamespace(layout=layout), bpy.context)
    return layout


def test_panel_draw_without_problem(addon):
    layout = draw_panel()
    assert "gridshell.build_web" in layout.ops()
    assert not any(c[0] == "label" and c[2] == "ERROR" for c in layout.calls)


def test_panel_draw_shows_scipy_problem(addon, monkeypatch):
    monkeypatch.setattr(addon, "SCIPY_PROBLEM", "SciPy 9.9 from elsewhere does not work " * 3)
    layout = draw_panel()
    assert layout.calls[0][0] == "label" and layout.calls[0][2] == "ERROR"
    assert "SciPy 9.9" in " ".join(layout.texts())
    assert not layout.ops()  # only the message, no tools
    # the sub-panels hide themselves
    for name in ("GRIDSHELL_PT_first_strip", "GRIDSHELL_PT_solver", "GRIDSHELL_PT_web"):
        assert not getattr(bpy.types, name).poll(bpy.context)


# --- the package ------------------------------------------------------------

def test_zip_validates(built_zip):
    r = run_cli("validate", built_zip)
    assert r.returncode == 0, r.stdout + r.stderr


def test_source_manifest_validates_with_tags():
    r = run_cli("validate", ROOT, "--valid-tags", blender_tags())
    assert r.returncode == 0, r.stdout + r.stderr


def test_zip_contents(built_zip):
    names = zipfile.ZipFile(built_zip).namelist()
    for required in ("blender_manifest.toml", "__init__.py", "operators/__init__.py",
                     "panels/main.py", "solver/web.py"):
        assert required in names, required
    wheels = sorted(n for n in names if n.endswith(".whl"))
    scipy = [w for w in wheels if w.startswith("wheels/scipy-")]
    assert [w.split("-")[2] for w in scipy] == ["cp311", "cp313"], wheels
    assert all(w.startswith("wheels/scipy-1.15.3-") and "x86_64" in w for w in scipy), wheels
    # anything else bundled must be a pure-Python wheel (and never NumPy)
    others = [w for w in wheels if w not in scipy]
    assert all(w.endswith("-py3-none-any.whl") and "numpy" not in w for w in others), wheels
    # only the extension's own top-level entries: the web.obj, report.json and
    # cut/ that the README's command-line examples write into the checkout's
    # root were packed too, and demo/ and docs/
    roots = {n.split("/")[0] for n in names}
    assert roots == {"blender_manifest.toml", "__init__.py", "README.md", "operators", "panels",
                     "solver", "wheels"}, sorted(roots)
    forbidden = (".venv", ".git", ".ci", "tests/", "tools/", "dist/", "Makefile", "__pycache__", "numpy-")
    bad = [n for n in names if any(n.startswith(f) or f"/{f}" in n for f in forbidden)]
    assert not bad, bad
    manifest = zipfile.ZipFile(built_zip).read("blender_manifest.toml").decode()
    assert f'id = "{EXT_ID}"' in manifest
    # --split-platforms appends the platform this zip is for.
    assert 'platforms = ["linux-x64"]' in manifest.split("[build.generated]")[-1]


# --- another extension's SciPy ----------------------------------------------

FOREIGN_SCIPY_PROBE = r'''
import sys
import bpy
bpy.ops.extensions.package_install_files(repo="user_default", filepath=sys.argv[-1],
                                         enable_on_install=True)
mod = sys.modules.get("bl_ext.user_default.gridshell_webs")
print("GS-LOADED", mod is not None)
print("GS-PANEL", hasattr(bpy.types, "GRIDSHELL_PT_main"))
print("GS-PROBLEM", getattr(mod, "SCIPY_PROBLEM", None))
'''


def test_broken_foreign_scipy_is_reported_not_fatal(built_zip, tmp_path):
    """Blender keeps the newest SciPy across extensions; one built for another NumPy
    must give a clear message in the panel, not a failed add-on or a crash."""
    fake = tmp_path / "foreign" / "scipy"
    (fake / "__init__.py").parent.mkdir(parents=True)
    (fake / "__init__.py").write_text('__version__ = "1.99.0"\n')
    for sub in ("linalg", "sparse"):  # what a SciPy built against a newer NumPy does
        (fake / sub).mkdir()
        (fake / sub / "__init__.py").write_text(
            'raise ImportError("numpy.core.multiarray failed to import")\n')
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"),
               PYTHONPATH=str(fake.parent))  # ahead of extensions/.local, like a winning wheel
    if bpy.app.binary_path:  # inside a real Blender: start another one
        cmd = [bpy.app.binary_path, "--background", "--factory-startup",
               "--python-expr", FOREIGN_SCIPY_PROBE, "--", built_zip]
    else:
        cmd = [sys.executable, "-c", FOREIGN_SCIPY_PROBE, built_zip]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out
    assert "GS-LOADED True" in out and "GS-PANEL True" in out, out
    problem = next(line for line in out.splitlines() if line.startswith("GS-PROBLEM"))
    assert "SciPy 1.99.0" in problem and "numpy.core.multiarray" in problem, problem
    assert "Gridshell Webs: WARNING:" in out, out


def test_object_menu_holds_every_web_operator(addon):
    """F3 lists only operators that are in a menu: Build Web, Propagate and
    the rest were in none. Object > Gridshell holds every operator a user
    runs (not the internal preset one)."""
    import sys as _sys

    menu_mod = _sys.modules[f"{MODULE}.operators.object_menu"]
    assert menu_mod.menu_func in bpy.types.VIEW3D_MT_object._dyn_ui_initialize()
    layout = RecordingLayout()
    bpy.types.GRIDSHELL_MT_object.draw(types.SimpleNamespace(layout=layout), bpy.context)
    listed = set(layout.ops())
    ours = {f"gridshell.{c.bl_idname.split('.', 1)[1]}" for c in
            (getattr(bpy.types, n) for n in dir(bpy.types) if n.startswith("GRIDSHELL_OT_"))
            if "INTERNAL" not in getattr(c, "bl_options", set())}
    assert ours - {"gridshell.drag_vertex"} <= listed, sorted(ours - listed)
    assert "wm.tool_set_by_id" in listed  # the drag, through its tool
