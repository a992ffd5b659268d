"""Run the tests/blender suite inside a real Blender instead of the ``bpy`` module.

    make extension
    GRIDSHELL_ZIP=dist/gridshell_webs-0.1.0-linux-x64.zip \\
        blender --background --factory-startup --python tests/run_in_blender.py -- [pytest args]

For users and developers who have a Blender 4.2 .. 5.3 binary. CI has none: PyPI
ships Blender only as the ``bpy`` module, and Debian's ``blender`` package is older
than 4.2 (the first version with extensions). So ``make test`` runs the same suite
with the ``bpy`` module; this script is not part of CI.

* Blender reads its user folder at start-up, before this script runs. If
  ``BLENDER_USER_RESOURCES`` is not set, the script therefore starts a second
  Blender with it pointing at a fresh temporary folder (so nothing is installed into
  your own ``~/.config/blender``) and returns that Blender's exit code.
* Without ``GRIDSHELL_ZIP`` the conftest symlinks this source tree into the temporary
  user repository instead (see tests/blender/conftest.py; run ``make wheels`` first).
* pytest is imported from Blender's own Python. If it is missing, the script says
  how to install it there (or point ``PYTHONPATH`` at a site-packages with pytest for
  the same Python version).
* Run with a plain ``python`` that has the ``bpy`` module, it runs the suite in-process.
"""
import os
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))


def pytest_args() -> list:
    argv = sys.argv
    args = argv[argv.index("--") + 1:] if "--" in argv else []
    # Options only (e.g. "-q -k install"): run the whole Blender suite.
    if not any(os.path.exists(a.split("::")[0]) for a in args if not a.startswith("-")):
        args.append(os.path.join(HERE, "blender"))
    return args


def main() -> int:
    # Inside Blender, bpy is imported before this script runs. Under a plain Python
    # it is not, and must not be yet: the conftest sets BLENDER_USER_RESOURCES first.
    binary = sys.modules["bpy"].app.binary_path if "bpy" in sys.modules else ""
    if binary and not os.environ.get("BLENDER_USER_RESOURCES"):
        user = tempfile.mkdtemp(prefix="gridshell_blender_user_")
        try:
            env = dict(os.environ, BLENDER_USER_RESOURCES=user)
            cmd = [binary, "--background", "--factory-startup",
                   "--python", os.path.abspath(__file__), "--", *pytest_args()]
            print("run_in_blender:", " ".join(cmd), flush=True)
            return subprocess.call(cmd, env=env)
        finally:
            shutil.rmtree(user, ignore_errors=True)

    try:
        import pytest
    except ImportError:
        py = sys.executable
        print(
            "run_in_blender: pytest is not installed in this Blender's Python "
            f"({py}, Python {sys.version.split()[0]}). Install it with:\n"
            f"    {py} -m ensurepip --user\n"
            f"    {py} -m pip install --user pytest\n"
            "or set PYTHONPATH to a site-packages that has pytest for the same Python version.",
            file=sys.stderr,
        )
        return 2

    where = f"Blender {binary}" if binary else f"the bpy module under {sys.executable}"
    print(f"run_in_blender: {where}, pytest {pytest.__version__}", flush=True)
    # tests/pytest.ini makes tests/ the rootdir, whatever the current directory.
    args = ["--rootdir", HERE, "-c", os.path.join(HERE, "pytest.ini"), *pytest_args()]
    rc = int(pytest.main(args))
    if rc == pytest.ExitCode.NO_TESTS_COLLECTED:
        print("run_in_blender: no tests collected", file=sys.stderr)
        rc = 1
    return rc


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    # A plain sys.exit() in a --python script ends Blender with that exit code.
    sys.exit(code)
