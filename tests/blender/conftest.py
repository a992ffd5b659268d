"""Load Gridshell Webs into Blender the way a user's Blender does, for every test here.

Runs with the ``bpy`` module from PyPI (``.venv-bpy42``, ``.venv-bpy53``) or inside a
real Blender (``tests/run_in_blender.py``). The test environments have **no SciPy**:
the add-on must get it from the wheels it bundles.

Where Blender keeps things
    ``BLENDER_USER_RESOURCES`` is set to a fresh temporary folder *before* ``import
    bpy`` (unless the caller set it), so repositories, the shared wheel
    site-packages (``extensions/.local``) and preferences go there and never into
    ``~/.config/blender``. A folder created here is deleted at exit.

How the add-on gets in (chosen by the environment variable ``GRIDSHELL_ZIP``)
    **Way A** (``GRIDSHELL_ZIP=dist/gridshell_webs-<version>-linux-x64.zip``, what
    ``make test`` and CI use): ``bpy.ops.extensions.package_install_files`` installs
    the built zip into the ``user_default`` repository and enables it, which also
    unpacks the bundled wheels. That operator returns ``{'FINISHED'}`` even when it
    refuses the zip (wrong platform, bad manifest), so success is checked by the
    module ``bl_ext.user_default.gridshell_webs`` being loaded.

    **Way B** (``GRIDSHELL_ZIP`` unset; for development, no rebuild after each edit):
    the source tree is symlinked into the ``user_default`` repository and enabled with
    ``addon_utils.enable``. Blender then installs the wheels that the *source*
    manifest lists, so SciPy still comes from ``wheels/``, never from the venv: run
    ``make wheels`` first. Way B does not check packaging (exclude patterns, the zip's
    generated manifest); the tests that need the zip are skipped.

Between tests ``bpy.ops.wm.read_homefile(use_empty=True)`` gives an empty scene; it
keeps add-ons registered (``read_factory_settings`` would unregister them).
"""
from __future__ import annotations

import atexit
import os
import shutil
import sys
import tempfile

import pytest

if "bpy" not in sys.modules and not os.environ.get("BLENDER_USER_RESOURCES"):
    _TMP_USER = tempfile.mkdtemp(prefix="gridshell_blender_user_")
    os.environ["BLENDER_USER_RESOURCES"] = _TMP_USER
    atexit.register(shutil.rmtree, _TMP_USER, ignore_errors=True)

import bpy  # noqa: E402  (must come after BLENDER_USER_RESOURCES is set)

EXT_ID = "gridshell_webs"
REPO = "user_default"
MODULE = f"bl_ext.{REPO}.{EXT_ID}"
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
USER_RESOURCES = os.environ.get("BLENDER_USER_RESOURCES", "")


def _user_repo_dir() -> str:
    for repo in bpy.context.preferences.extensions.repos:
        if repo.module == REPO:
            return repo.directory
    raise RuntimeError(f"Blender has no '{REPO}' extension repository")


def _install_zip(zip_path: str):
    if not os.path.isfile(zip_path):
        pytest.fail(f"GRIDSHELL_ZIP={zip_path} does not exist; run `make extension`")
    result = bpy.ops.extensions.package_install_files(
        repo=REPO, filepath=os.path.abspath(zip_path), enable_on_install=True)
    if MODULE not in sys.modules:
        pytest.fail(f"installing {zip_path} returned {result} but {MODULE} is not loaded; "
                    "see Blender's messages above (platform, manifest or wheel errors)")
    return sys.modules[MODULE]


def _enable_source_tree():
    import addon_utils

    repo_dir = _user_repo_dir()
    os.makedirs(repo_dir, exist_ok=True)
    link = os.path.join(repo_dir, EXT_ID)
    if not os.path.lexists(link):
        os.symlink(ROOT, link, target_is_directory=True)
    # Make Blender rescan the repository (and sync the wheels the manifest lists).
    bpy.ops.extensions.repo_refresh_all()
    mod = addon_utils.enable(MODULE, default_set=True)
    if mod is None or MODULE not in sys.modules:
        pytest.fail(f"could not enable {MODULE} from the symlinked source tree {link}")
    return sys.modules[MODULE]


def pytest_report_header(config):
    import numpy

    zip_path = os.environ.get("GRIDSHELL_ZIP")
    return [
        f"blender: bpy {bpy.app.version_string} ({bpy.app.binary_path or 'bpy module'}), "
        f"numpy {numpy.__version__}",
        f"BLENDER_USER_RESOURCES={USER_RESOURCES}",
        f"extension: Way A, {zip_path}" if zip_path else f"extension: Way B, source tree {ROOT}",
    ]


@pytest.fixture(scope="session")
def addon():
    """The installed extension's top-level module (``bl_ext.user_default.gridshell_webs``)."""
    zip_path = os.environ.get("GRIDSHELL_ZIP")
    return _install_zip(zip_path) if zip_path else _enable_source_tree()


@pytest.fixture(scope="session")
def built_zip():
    """Path of the zip under test (Way A only)."""
    zip_path = os.environ.get("GRIDSHELL_ZIP")
    if not zip_path:
        pytest.skip("GRIDSHELL_ZIP is not set (Way B: source tree, no zip)")
    return os.path.abspath(zip_path)


@pytest.fixture(autouse=True)
def empty_scene(addon):
    """Each test starts from an empty scene with the add-on installed."""
    bpy.ops.wm.read_homefile(use_empty=True)
    yield
