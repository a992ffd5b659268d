"""Blender write-back timing for Drag Web Vertex (issue 4):
``GRIDSHELL_ZIP=dist/<zip> .venv-bpy42/bin/python bench/writeback_bpy.py [--json]``.

Runs under the ``bpy`` module of a test environment (``.venv-bpy42``,
``.venv-bpy53``): installs the extension zip into a temporary Blender user
folder (as ``tests/blender/conftest.py`` does), makes a web mesh of 20 x 20
and of 42 x 36 vertices, and times what the modal operator does after each
solver update: ``operators.webmesh.write_coords`` (``foreach_set("co")`` +
``mesh.update()``), alone and followed by the depsgraph update that
re-evaluates the object (headless: no drawing). Prints median milliseconds.
"""
from __future__ import annotations

import json
import os
import shutil
import statistics
import sys
import tempfile
import time

_tmp = tempfile.mkdtemp(prefix="gridshell_bench_user_")
os.environ.setdefault("BLENDER_USER_RESOURCES", _tmp)

import bpy  # noqa: E402
import numpy as np  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MODULE = "bl_ext.user_default.gridshell_webs"


def install():
    import glob

    zip_path = os.environ.get("GRIDSHELL_ZIP") or sorted(glob.glob(os.path.join(ROOT, "dist", "*-linux-x64.zip")))[-1]
    bpy.ops.extensions.package_install_files(repo="user_default", filepath=os.path.abspath(zip_path),
                                             enable_on_install=True)
    if MODULE not in sys.modules:
        sys.exit(f"could not install {zip_path}")
    return sys.modules[MODULE]


def cylinder(m, n):
    t = np.linspace(0, 1.5, n)
    z = np.linspace(0, 2.0, m)
    P = np.stack(np.broadcast_arrays(np.cos(t)[None, :], np.sin(t)[None, :], z[:, None]), axis=-1)
    return np.ascontiguousarray(P, float)


def median_ms(fn, k=50):
    fn()
    ts = []
    for _ in range(k):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(ts)


def main():
    mod = install()
    WM = sys.modules[f"{MODULE}.operators.webmesh"]
    out = {"bpy": bpy.app.version_string, "writeback_ms": {}, "writeback_depsgraph_ms": {}}
    rng = np.random.default_rng(0)
    for m, n in ((20, 20), (42, 36)):
        P = cylinder(m, n)
        me = bpy.data.meshes.new(f"bench{m}x{n}")
        WM.write_geometry(me, P, "TRIS")
        obj = bpy.data.objects.new(me.name, me)
        bpy.context.scene.collection.objects.link(obj)
        Ps = [P + 1e-3 * rng.standard_normal(P.shape) for _ in range(4)]
        i = [0]

        def write():
            i[0] += 1
            WM.write_coords(me, Ps[i[0] % 4])

        def write_and_evaluate():
            write()
            bpy.context.view_layer.update()

        out["writeback_ms"][f"{m}x{n}"] = round(median_ms(write), 3)
        out["writeback_depsgraph_ms"][f"{m}x{n}"] = round(median_ms(write_and_evaluate), 3)
    del mod
    if "--json" in sys.argv:
        print(json.dumps(out))
    else:
        for k, v in out["writeback_ms"].items():
            print(f"write-back {k}: {v:.3f} ms, with the depsgraph update "
                  f"{out['writeback_depsgraph_ms'][k]:.3f} ms (median, bpy {out['bpy']})")


if __name__ == "__main__":
    try:
        main()
    finally:
        shutil.rmtree(_tmp, ignore_errors=True)
