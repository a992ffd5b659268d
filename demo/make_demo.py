"""The demo: three webs from the bundled example curves, headless.

Run by ``make demo`` with a bpy venv's Python and ``GRIDSHELL_ZIP`` pointing at
the built extension zip: installs the zip into a temporary Blender user folder
(the way Blender does), draws the example curves (``demo/example_curves.json``)
as poly curves, builds a GGG web, an AGG web steered by the guide curve and
an AAG web through the sidebar's operators, extracts their slats, and writes
into ``demo/out/``: ``gridshell.blend``, ``{GGG,AGG,AAG}.obj`` (the solver's web
OBJ), ``{GGG,AGG,AAG}.json`` (the web's report) and ``gridshell.png`` (a Cycles
render; Cycles needs no GPU or EGL).

    python demo/make_demo.py [--rows 24] [--samples 16] [--out demo/out]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="gridshell_demo_"))

import bpy  # noqa: E402  (after BLENDER_USER_RESOURCES)

MODULE = "bl_ext.user_default.gridshell_webs"
#: Panel warnings that fail the demo (folds, early stops, a misaligned guide).
WARNINGS = ("self-intersection:", "growth stopped:", "guide binormals")
#: Where each web sits in the render (the curves are moved, not the webs).
OFFSETS = {"GGG": (-3.2, 0.0, 0.0), "AGG": (0.0, 0.0, 0.0), "AAG": (3.2, 0.0, 0.0)}
COLOURS = {"GGG": (0.80, 0.55, 0.30, 1), "AGG": (0.35, 0.55, 0.80, 1), "AAG": (0.45, 0.70, 0.40, 1)}


def install(zip_path):
    bpy.ops.extensions.package_install_files(repo="user_default", filepath=zip_path,
                                             enable_on_install=True)
    if MODULE not in sys.modules:  # the call reports success even when it fails
        raise SystemExit(f"demo: the extension in {zip_path} did not load")
    return sys.modules[MODULE]


def poly_curve(name, pts, offset):
    cu = bpy.data.curves.new(name, "CURVE")
    cu.dimensions = "3D"
    sp = cu.splines.new("POLY")
    sp.points.add(len(pts) - 1)
    for q, p in zip(sp.points, pts):
        q.co = (p[0] + offset[0], p[1] + offset[1], p[2] + offset[2], 1.0)
    ob = bpy.data.objects.new(name, cu)
    bpy.context.scene.collection.objects.link(ob)
    return ob


def material(name, rgba, alpha=1.0):
    m = bpy.data.materials.new(name)
    m.use_nodes = True
    bsdf = m.node_tree.nodes.get("Principled BSDF")
    bsdf.inputs["Base Color"].default_value = rgba
    bsdf.inputs["Roughness"].default_value = 0.6
    if alpha < 1.0:
        bsdf.inputs["Alpha"].default_value = alpha
    return m


def report(ext, web, seconds):
    """The web's report: the solver's evaluation of the mesh plus its state."""
    import numpy as np

    pg = web.gridshell
    co = np.empty(len(web.data.vertices) * 3)
    web.data.vertices.foreach_get("co", co)
    ev = ext.solver.evaluate(co.reshape(pg.rows, pg.cols, 3), pg.kind)
    rep = ev.as_dict()
    rep.update({"converged": bool(pg.converged), "seconds": {"total": seconds},
                "source": "demo/example_curves.json"})
    return rep


def render(path, samples, objects):
    """Cycles render framing ``objects`` (their world bounding box)."""
    import math

    import numpy as np
    from mathutils import Vector

    sc = bpy.context.scene
    pts = np.array([ob.matrix_world @ Vector(c) for ob in objects for c in ob.bound_box])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, radius = (lo + hi) / 2, np.linalg.norm(hi - lo) / 2
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    sc.collection.objects.link(cam)
    cam.data.lens = 40
    view = Vector((0.15, -1.0, 0.9)).normalized()
    dist = radius / math.tan(cam.data.angle / 2) * 1.05
    cam.location = Vector(centre) + view * dist
    cam.rotation_euler = (-view).to_track_quat("-Z", "Y").to_euler()
    sc.camera = cam
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 3.0
    sun.rotation_euler = (0.7, 0.2, 0.6)
    sc.collection.objects.link(sun)
    world = sc.world or bpy.data.worlds.new("World")
    sc.world = world
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.9, 0.9, 0.92, 1)
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.8
    sc.render.engine = "CYCLES"
    sc.cycles.device = "CPU"
    sc.cycles.samples = samples
    sc.cycles.use_denoising = False
    sc.render.resolution_x, sc.render.resolution_y = 1200, 600
    sc.render.film_transparent = False
    sc.render.filepath = path
    bpy.ops.render.render(write_still=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rows", type=int, default=24)
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("--out", default=os.path.join(ROOT, "demo", "out"))
    a = ap.parse_args(argv)
    zip_path = os.environ.get("GRIDSHELL_ZIP")
    if not zip_path or not os.path.exists(zip_path):
        raise SystemExit("demo: set GRIDSHELL_ZIP to the built extension zip (make extension)")
    os.makedirs(a.out, exist_ok=True)
    bpy.ops.wm.read_homefile(use_empty=True)
    ext = install(zip_path)
    with open(os.path.join(ROOT, "demo", "example_curves.json"), encoding="utf-8") as fh:
        curves = json.load(fh)
    gs = bpy.context.scene.gridshell
    for kind in ("GGG", "AGG", "AAG"):
        off = OFFSETS[kind]
        gs.kind, gs.rows, gs.cols = kind, a.rows, len(curves["V0"])
        gs.curve = poly_curve(f"{kind} curve", curves["V0"], off)
        gs.guide = poly_curve(f"{kind} guide", curves["guide"], off) if kind == "AGG" else None
        t = time.perf_counter()
        assert bpy.ops.gridshell.build_web() == {"FINISHED"}
        web = bpy.context.active_object
        secs = time.perf_counter() - t
        # the showcase must show clean webs: a fold or a guide that fights
        # the web (as the first guide of this file did) fails the demo
        bad = [w for w in web.gridshell.warning.split("\n") if w.startswith(WARNINGS)]
        if bad:
            raise SystemExit(f"demo: the {kind} web has warnings: {'; '.join(bad)}")
        web.data.materials.append(material(f"{kind} web", (0.85, 0.85, 0.85, 1)))
        assert bpy.ops.gridshell.extract_slats(every=2, width=0.03, thickness=0.01) == {"FINISHED"}
        slat_mat = material(f"{kind} slats", COLOURS[kind])
        for ob in bpy.data.collections[f"{web.name} Slats"].objects:
            ob.data.materials.append(slat_mat)
        bpy.context.view_layer.objects.active = web
        assert bpy.ops.gridshell.export_web(filepath=os.path.join(a.out, f"{kind}.obj")) == {"FINISHED"}
        rep = report(ext, web, secs)
        with open(os.path.join(a.out, f"{kind}.json"), "w", encoding="utf-8") as fh:
            json.dump(rep, fh, indent=1)
        print(f"demo: {kind} {web.gridshell.rows}x{web.gridshell.cols} web, E_c {rep['E_c']:.3g}, "
              f"{secs:.1f} s", flush=True)
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(a.out, "gridshell.blend"))
    png = os.path.join(a.out, "gridshell.png")
    render(png, a.samples, [o for o in bpy.data.objects if o.type == "MESH"])
    print(f"demo: wrote {a.out}/gridshell.blend, GGG/AGG/AAG .obj and .json, gridshell.png")
    shutil.rmtree(os.environ["BLENDER_USER_RESOURCES"], ignore_errors=True)


if __name__ == "__main__":
    main()
