"""Fabrication (issue 5): trim, development, node schedule, checks, cut files, CLI."""
import csv
import io
import json
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from solver import cutfiles
from solver import fabricate as F
from solver import meshcheck as M
from solver import objio
from solver import slats as SL
from solver import web as W
from solver.errors import InputError
from tests import analytic as an

ROOT = Path(__file__).resolve().parents[2]


# --------------------------------------------------------------------------- trim / extraction

def test_parse_trim():
    assert SL.parse_trim("V:2:30,U:3:20,W:-5:5") == {"V": (2, 30), "U": (3, 20), "W": (-5, 5)}
    assert SL.parse_trim(" w : -3 : 4 ") == {"W": (-3, 4)}
    assert SL.parse_trim(None) == {} and SL.parse_trim("") == {}
    assert SL.parse_trim({"u": (1, 2)}) == {"U": (1, 2)}
    for bad in ("V:2", "X:1:2", "V:a:3", "V:1:2,V:3:4", "V:5:1", "V:1:2,", "V:1.5:3"):
        with pytest.raises(InputError):
            SL.parse_trim(bad)


def test_trim_region_and_lines():
    m, n = 14, 16
    P = an.cylinder_ggg(m, n)
    out = SL.extract_slats(P, "GGG", width=0.02, trim="V:3:9,U:4:12,W:-2:5")
    assert [int(s.id[1:]) for s in out["V"]] == list(range(3, 10))
    assert [int(s.id[1:]) for s in out["U"]] == list(range(4, 13))
    for s in out["V"] + out["U"] + out["W"]:
        r, c = s.nodes // n, s.nodes % n
        assert (r >= 3).all() and (r <= 9).all() and (c >= 4).all() and (c <= 12).all()
        assert ((c - r >= -2) & (c - r <= 5)).all()
        assert len(s.nodes) >= 2
        # one contiguous run along the polyline
        step = np.diff(s.nodes)
        assert (step == step[0]).all()
    assert {int(s.id[1:]) for s in out["W"]} <= set(range(-2, 6))
    # with a trim and every=k the trimming row and column are kept slats
    out3 = SL.extract_slats(P, "GGG", every=3, width=0.02, trim="V:3:9,U:4:12")
    assert out3["V"][0].id == "V03" and out3["U"][0].id == "U04"
    assert [s.id for s in out3["V"]] == ["V03", "V06", "V09"]


# --------------------------------------------------------------------------- development

def _max_dev(P, kind, **kw):
    fb = F.fabricate(P, kind, check=False, **kw)
    return {f: max(s.deviation for s in fb.slats if s.family == f) for f in "VUW"}, fb


def test_cylinder_ggg_develops_straight():
    dev, fb = _max_dev(an.cylinder_ggg(14, 16), "GGG", width=0.02)
    assert max(dev.values()) < 1e-12
    assert all(s.type == "tangential" for s in fb.slats)


@pytest.mark.parametrize("name, kind, fn", [("catenoid", "AAG", an.catenoid_aag),
                                            ("helicoid", "AGG", an.helicoid_agg)])
def test_exact_webs_develop_straight_at_second_order(name, kind, fn):
    """Same surface patch, refined by 2 and 4 (every=s keeps the same slats):
    the worst deviation falls as h^2 (measured ratios 3.3 .. 4.0 per halving)."""
    devs = []
    for s in (1, 2, 4):
        P = fn(10 * s + 2, 12 * s + 2, delta=0.05 / s)
        d, fb = _max_dev(P, kind, every=s, width=0.005)
        devs.append(max(d.values()))
        L = max(x.length for x in fb.slats)
        assert devs[-1] < 1e-5 * L
    rates = np.log2(np.array(devs[:-1]) / np.array(devs[1:]))
    assert (rates > 1.6).all() and (rates < 2.4).all(), (devs, rates)
    types = {x.family: x.type for x in fb.slats}
    A = "upright"
    assert types == ({"V": "tangential", "U": A, "W": A} if kind == "AAG"
                     else {"V": A, "U": "tangential", "W": "tangential"})


def test_perturbation_raises_deviation_in_proportion():
    m, n = 14, 16
    P = an.cylinder_ggg(m, n)
    N = an.cylinder_ggg_normals(m, n)
    r, c = np.meshgrid(np.arange(m), np.arange(n), indexing="ij")
    bump = (np.sin(0.9 * r + 0.3) * np.cos(0.7 * c))[..., None] * N
    d = [_max_dev(P + eps * bump, "GGG", width=0.02)[0] for eps in (1e-4, 2e-4, 4e-4)]
    worst = [max(x.values()) for x in d]
    assert worst[0] > 1e-5
    assert worst[1] / worst[0] == pytest.approx(2.0, rel=0.05, abs=0)
    assert worst[2] / worst[0] == pytest.approx(4.0, rel=0.05, abs=0)


def _sphere_latitudes(theta0=1.0, m=6, n=30):
    th = theta0 + 0.02 * (np.arange(m) - m // 2)
    ph = np.linspace(0, 1.2, n)
    T, PH = np.meshgrid(th, ph, indexing="ij")
    return th, np.stack([np.sin(T) * np.cos(PH), np.sin(T) * np.sin(PH), np.cos(T)], -1)


@pytest.mark.parametrize("theta0", [1.0, np.pi - 1.0])
def test_development_keeps_geodesic_curvature_and_arc_length(theta0):
    """A latitude circle of the unit sphere (polar angle theta) has geodesic
    curvature cot(theta): its tangent ribbon unrolls into an arc of radius
    |tan(theta)|; the flat centre line keeps every edge length. Both
    hemispheres: the deviation is unsigned (one that develops towards -y
    was reported as about 0 when it took max(y), not max|y|)."""
    th, S = _sphere_latitudes(theta0)
    fb = F.fabricate(S, "GGG", width=0.005, normals=S, check=False)
    s = next(x for x in fb.slats if x.id == "V03")
    rho = abs(np.tan(th[3]))
    L = np.linalg.norm(s.centre[-1] - s.centre[0])
    assert s.deviation == pytest.approx(rho - np.sqrt(rho ** 2 - (L / 2) ** 2), rel=3e-3)
    X = S[3, 1:-1]
    assert np.allclose(np.linalg.norm(np.diff(s.centre, axis=0), axis=1),
                       np.linalg.norm(np.diff(X, axis=0), axis=1))
    # flat outline: width kept, rulings across the centre line
    k = len(s.centre)
    a, b = s.outline[:k], s.outline[::-1][:k]
    assert np.allclose(np.linalg.norm(b - a, axis=1), 0.005)
    assert np.allclose((a + b) / 2, s.centre)
    # ... and square to the centre line's central tangent, not to one edge
    r = (b - a) / np.linalg.norm(b - a, axis=1)[:, None]
    t = s.centre[2:] - s.centre[:-2]
    t /= np.linalg.norm(t, axis=1)[:, None]
    assert np.abs(np.einsum("ij,ij->i", r[1:-1], t)).max() < 1e-9
    # the centre line curves towards the pole side consistently (one-signed)
    assert (np.sign(s.centre[1:-1, 1]) == np.sign(s.centre[k // 2, 1])).all()


def test_node_marks_cross_the_slat_at_its_nodes(tmp_path):
    """Each cut-sheet mark joins the outline's two edges square across the
    centre line at the node's station: its midpoint is the flat centre
    line's node point, its length the width (a mark joining a_p to b_(p+1)
    was slanted and off the node, and no test looked)."""
    th, S = _sphere_latitudes()
    fb = F.fabricate(S, "GGG", width=0.005, normals=S, check=False, unit_scale=0.5)
    mm = 500.0
    items, _ = cutfiles.layout(fb)
    assert sum(len(marks) for _, _, marks, _ in items) == sum(len(s.node_pos) for s in fb.slats) > 0
    for s, O, marks, _ in items:
        off = O[0] - s.outline[0] * mm  # the slat's placement on the sheet
        assert np.allclose(O - s.outline * mm, off)
        a, b = np.array([m[0] for m in marks]), np.array([m[1] for m in marks])
        assert np.allclose((a + b) / 2 - off, s.centre[s.node_pos] * mm, rtol=0, atol=1e-6)
        assert np.allclose(np.linalg.norm(b - a, axis=1), 0.005 * mm, rtol=0, atol=1e-6)
    # the DXF's NODES lines are these marks, both ends (its y is up too)
    (tmp_path / "s.dxf").write_text(cutfiles.slats_dxf(fb))
    _, lines, _ = read_dxf(tmp_path / "s.dxf")
    marks = [m for _, _, ms, _ in items for m in ms]
    assert np.allclose(np.array(lines), np.array(marks), rtol=0, atol=2e-6)


def test_the_default_width_is_a_quarter_of_the_spacing():
    """The documented defaults: width a quarter of the tangential slats'
    spacing, thickness a tenth of the width."""
    P = an.cylinder_ggg(12, 14)
    for every in (1, 2):
        fab = F.fabricate(P, "GGG", every=every, check=False)
        spacing = F.slat_spacing(P, SL.kept_lines(12, 14, every), {}, every, ("V", "U", "W"))
        assert fab.spacing == spacing and np.isfinite(spacing)
        assert fab.width == pytest.approx(0.25 * spacing, rel=1e-12, abs=0)
        assert fab.thickness == pytest.approx(fab.width / 10, rel=1e-12, abs=0)


def test_upright_lamella_develops_with_the_normal_curvature():
    """Lamellas (width along n) follow the normal curvature: a horizontal
    circle on a cylinder of radius R, used as an asymptotic family, unrolls
    into an arc of radius R (the Frenet binormal would have made it straight)."""
    R, m, n = 2.0, 8, 24
    s_ = np.linspace(0, 1.5, n)
    z = np.linspace(0, 0.3, m)
    Z, Sg = np.meshgrid(z, s_, indexing="ij")
    # rows (V) are horizontal circles; for AGG, V is the asymptotic family
    P = np.stack([R * np.cos(Sg / R), R * np.sin(Sg / R), Z], -1)
    N = np.stack([np.cos(Sg / R), np.sin(Sg / R), 0 * Z], -1)
    fb = F.fabricate(P, "AGG", width=0.01, normals=N, check=False)
    s = next(x for x in fb.slats if x.id == "V03")
    assert s.type == "upright"
    L = np.linalg.norm(s.centre[-1] - s.centre[0])
    assert s.deviation == pytest.approx(R - np.sqrt(R ** 2 - (L / 2) ** 2), rel=3e-3)
    assert np.abs(s.bending[1:-1]).max() < 1e-9  # no weak-axis bending: it is curved in its plane


# --------------------------------------------------------------------------- nodes

def test_node_schedule_stations_and_angles():
    m, n = 20, 23
    P = an.cylinder_ggg(m, n)
    fb = F.fabricate(P, "GGG", every=3, width=0.02, check=False)
    by_id = {s.id: s for s in fb.slats}
    seen = {s.id: [] for s in fb.slats}
    for nd in fb.nodes:
        assert len(nd.slats) == len(set(nd.slats)) == len(nd.stations) >= 2
        assert [by_id[i].family for i in nd.slats] == [f for f in "VWU" if f in
                                                      [by_id[i].family for i in nd.slats]]
        for sid, st in zip(nd.slats, nd.stations):
            s = by_id[sid]
            v = nd.r * n + nd.c
            p = int(np.nonzero(s.vertices == v)[0][0])
            assert st == pytest.approx(s.stations[p])
            seen[sid].append(v)
        if len(nd.slats) == 3:
            assert sum(nd.angles) == pytest.approx(180.0, abs=1e-6)
            assert all(0 < a < 180 for a in nd.angles)
        else:
            assert len(nd.angles) == 1
    for s in fb.slats:
        # every node appears once per crossing slat, in order along it
        assert len(seen[s.id]) == len(set(seen[s.id])) == len(s.node_pos)
        ns = s.node_stations
        assert (np.diff(ns) > 0).all()
        # gaps between stations plus the end overhangs add up to the length
        o0, o1 = s.overhangs
        assert o0 >= 0 and o1 >= 0
        assert o0 + np.diff(ns).sum() + o1 == pytest.approx(s.length, rel=1e-12, abs=0)
    # kept slats meet at the lattice nodes (r0 + i k, c0 + j k) only
    rc = {(nd.r, nd.c) for nd in fb.nodes}
    r0, c0 = min(r for r, _ in rc), min(c for _, c in rc)
    assert all((r - r0) % 3 == 0 and (c - c0) % 3 == 0 for r, c in rc)


def test_planar_angles_match_the_lattice():
    P = an.plane_web(8, 9, h=0.1, shear=0.0)  # steps: V (h, 0), U (0, h), W (h, h) in x, y
    fb = F.fabricate(P, "GGG", width=0.02, normals=an.plane_web_normals(8, 9), check=False)
    nd = next(x for x in fb.nodes if (x.r, x.c) == (3, 4))
    # V along x, W along x + y, U along y, in the plane z = 0.2 x + 0.1 y: angles close to 45, 45, 90
    assert len(nd.angles) == 3 and sum(nd.angles) == pytest.approx(180.0)
    assert nd.angles[2] > nd.angles[0] and nd.angles[2] > nd.angles[1]


def test_half_spacing_shift_stations():
    m, n = 16, 18
    P = an.plane_web(m, n, h=0.1, shear=0.0)
    N = an.plane_web_normals(m, n)
    fb = F.fabricate(P, "GGG", every=2, width=0.02, normals=N, shift="W", check=False)
    by_id = {s.id: s for s in fb.slats}
    h_v = np.linalg.norm(P[0, 1] - P[0, 0])
    inner = [nd for nd in fb.nodes if len(nd.slats) == 3 and 4 <= nd.r <= 10 and 4 <= nd.c <= 12]
    assert inner
    for nd in inner:
        sv, sw, su = nd.shifted
        # V meets the shifted W one step (k/2 = 1) further along V
        assert float(sv) == pytest.approx(nd.stations[0] + h_v, rel=1e-7, abs=0)
        # U meets it one step back
        assert float(su) == pytest.approx(nd.stations[2] - np.linalg.norm(P[1, 0] - P[0, 0]), rel=1e-7, abs=0)
        # along the shifted W: the V crossing lies one W step after the U crossing
        a, b = (float(x) for x in sw.split("/"))
        assert a - b == pytest.approx(np.linalg.norm(P[1, 1] - P[0, 0]), rel=1e-7, abs=0)
        # and the V crossing is level with the node's own W station plus the shift
        w = by_id[nd.slats[1]]
        assert a == pytest.approx(nd.stations[1], abs=1e-9 + 1e-7 * w.length)
    fb0 = F.fabricate(P, "GGG", every=2, width=0.02, normals=N, check=False)
    assert all(not nd.shifted for nd in fb0.nodes)


# --------------------------------------------------------------------------- bending, stress

def test_bending_twist_and_stress_on_the_cylinder():
    """Cylinder R = 1: a helix at angle a from the axis has normal curvature
    sin^2(a) / R and geodesic torsion sin(a) cos(a) / R."""
    m, n = 12, 14
    P = an.cylinder_ggg(m, n)
    fb = F.fabricate(P, "GGG", width=0.02, thickness=0.004, material=(11.0, 40.0), check=False)
    for s in fb.slats:
        if len(s.vertices) < 3:  # the corner W slats of two vertices do not bend
            assert s.stress_MPa == 0.0
            continue
        d = P[1, 2] - P[1, 1] if s.family == "V" else P[2, 1] - P[1, 1] if s.family == "U" else P[2, 2] - P[1, 1]
        ds, dz = np.hypot(d[0], d[1]), d[2]
        sa2 = ds ** 2 / (ds ** 2 + dz ** 2)
        kb = np.abs(s.bending[1:-1])
        assert kb == pytest.approx(np.full_like(kb, sa2), rel=5e-3, abs=0)
        assert np.abs(s.twist) == pytest.approx(np.full_like(s.twist, np.sqrt(sa2 * (1 - sa2))), rel=5e-3)
        assert s.stress_MPa == pytest.approx(11e3 * kb.max() * 0.004 / 2)
        assert s.passed is (s.stress_MPa <= 40.0)
    fb2 = F.fabricate(P, "GGG", width=0.02, check=False)
    assert all(s.stress_MPa is None and s.passed is None for s in fb2.slats)
    assert "".join(cutfiles.slats_csv(fb2).splitlines()[1].split(",")[6:]) == ""


def test_material_parsing():
    assert F.parse_material("11,40") == (11.0, 40.0)
    assert F.parse_material(None) is None
    for bad in ("11", "a,b", "11,40,3", "-1,40", "11,0", "nan,3"):
        with pytest.raises(InputError):
            F.parse_material(bad)


# --------------------------------------------------------------------------- mesh checks

def test_flipped_and_self_intersecting_faces():
    m, n = 10, 60
    P = an.cylinder_ggg(m, n // 2)
    assert M.check_web(P) == {"flipped_faces": [], "self_intersections": []}
    x = np.linspace(-0.5, 3.7, n)  # figure eight, crossing itself near x = 0 and x = pi
    y = np.linspace(0, 1, m)
    Q = np.zeros((m, n, 3))
    Q[..., 0] = np.sin(x)[None]
    Q[..., 1] = (np.sin(2 * x) / 2)[None]
    Q[..., 2] = y[:, None]
    pairs = M.self_intersections(Q)
    assert len(pairs)
    cols = {int(q) % (n - 1) for q in pairs.ravel()}
    # the crossing is between the columns around x = 0 and those around x = pi
    x0 = int(np.argmin(np.abs(x))); xp = int(np.argmin(np.abs(x - np.pi)))
    assert all(min(abs(c - x0), abs(c - xp)) <= 1 for c in cols)
    R = an.plane_web(8, 8)
    R[3, 3] = R[3, 6]  # drag a vertex across its neighbours
    fl = M.flipped_faces(R)
    assert len(fl) and all(3 - 1 <= q // 7 <= 3 and 2 <= q % 7 <= 3 for q in fl)


# --------------------------------------------------------------------------- files and CLI

def run(*args):
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "solver", "fabricate", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=60, env=env)


def read_dxf(path):
    """Tiny R12 reader: (group code, value) pairs -> closed polylines, lines,
    texts as (layer, text, (x, y))."""
    tok = Path(path).read_text().splitlines()
    pairs = [(int(tok[i]), tok[i + 1].strip()) for i in range(0, len(tok) - 1, 2)]
    polys, lines, texts, cur = [], [], [], None
    i = 0
    assert ("1", "AC1009") == (str(pairs[3][0]), pairs[3][1]) or (1, "AC1009") in pairs
    while i < len(pairs):
        code, val = pairs[i]
        if code == 0:
            ent = {}
            j = i + 1
            while j < len(pairs) and pairs[j][0] != 0:
                ent.setdefault(pairs[j][0], []).append(pairs[j][1])
                j += 1
            if val == "POLYLINE":
                cur = {"closed": int(ent.get(70, ["0"])[0]) & 1, "pts": []}
            elif val == "VERTEX":
                cur["pts"].append((float(ent[10][0]), float(ent[20][0])))
            elif val == "SEQEND":
                polys.append(cur)
                cur = None
            elif val == "LINE":
                lines.append(((float(ent[10][0]), float(ent[20][0])), (float(ent[11][0]), float(ent[21][0]))))
            elif val == "TEXT":
                texts.append((ent[8][0], ent[1][0], (float(ent[10][0]), float(ent[20][0]))))
            i = j
        else:
            i += 1
    assert pairs[-1] == (0, "EOF")
    return polys, lines, texts


def test_cli_writes_the_five_files(tmp_path):
    m, n = 20, 23
    web = tmp_path / "web.obj"
    objio.write_web_obj(web, an.catenoid_aag(m, n), "AAG")
    out = tmp_path / "fab"
    r = run(web, "--every", 2, "--trim", "V:2:17,U:2:20,W:-12:12", "--width", 0.01, "--thickness", 0.002,
            "--material", "11,40", "--unit-scale", 0.5, "--out", out, "--json")
    assert r.returncode == 0, r.stderr
    assert sorted(os.listdir(out)) == sorted(cutfiles.FILES)
    summary = json.loads(r.stdout.splitlines()[-1])
    text = (out / "slats.csv").read_text()
    assert text.splitlines()[0] == "slat,family,type,length,width,deviation,stress,pass"
    rows = list(csv.DictReader(io.StringIO(text)))
    assert len(rows) == summary["counts"]["slats"]
    assert {r_["family"] for r_ in rows} == {"V", "U", "W"}
    assert {r_["type"] for r_ in rows} == {"tangential", "upright"}
    assert all(r_["pass"] in ("true", "false") and float(r_["stress"]) > 0 for r_ in rows)
    nodes = list(csv.DictReader(io.StringIO((out / "nodes.csv").read_text())))
    assert (out / "nodes.csv").read_text().startswith("node,slats,stations,angles")
    assert len(nodes) == summary["counts"]["nodes"]
    # each node once per crossing slat
    per_slat = {}
    for nd in nodes:
        ids = nd["slats"].split(";")
        assert len(ids) == len(nd["stations"].split(";")) >= 2
        for i in ids:
            per_slat.setdefault(i, []).append(nd["node"])
    assert all(len(v) == len(set(v)) for v in per_slat.values())
    rep = json.loads((out / "report.json").read_text())
    assert rep["counts"]["slats"] == len(rows)
    for f in "VUW":
        assert rep["total_length"][f] == pytest.approx(sum(float(x["length"]) for x in rows if x["family"] == f),
                                                       rel=1e-7)
    assert rep["worst_deviation"]["deviation"] == pytest.approx(max(float(x["deviation"]) for x in rows), rel=1e-7)
    assert rep["worst_stress"]["stress_MPa"] == pytest.approx(max(float(x["stress"]) for x in rows), rel=1e-7)
    assert rep["failures"] == [x["slat"] for x in rows if x["pass"] == "false"]
    assert rep["checks"] == {"flipped_faces": [], "self_intersections": [], "slat_collisions": [],
                             "loose_slats": []}
    for s in rep["slats"]:
        assert len(per_slat.get(s["slat"], [])) == s["nodes"]

    # SVG parses with the CSV's counts and lengths (true scale: 0.5 m per unit -> 500 mm)
    root = ET.parse(out / "slats.svg").getroot()
    ns = {"s": "http://www.w3.org/2000/svg"}
    assert root.get("width").endswith("mm")
    groups = root.findall("s:g", ns)
    assert [g.get("data-slat") for g in groups] == [x["slat"] for x in rows]
    for g, row in zip(groups, rows):
        assert float(g.get("data-length-mm")) == pytest.approx(500 * float(row["length"]), rel=1e-6, abs=0)
        poly = g.find("s:polygon", ns)
        pts = np.array([[float(v) for v in p.split(",")] for p in poly.get("points").split()])
        # nearly straight slats: the outline spans the length in x, the width in y
        assert np.ptp(pts[:, 0]) == pytest.approx(500 * float(row["length"]), rel=1e-3, abs=0)
        assert len(g.findall("s:line", ns)) == len(per_slat.get(row["slat"], []))
    # DXF parses with the same counts and lengths
    polys, lines, texts = read_dxf(out / "slats.dxf")
    assert len(polys) == len(rows) and all(p["closed"] for p in polys)
    assert [t for layer, t, _ in texts if layer == "LABELS"] == [
        f"{x['slat']} {500 * float(x['length']):.1f} mm" for x in rows]
    assert len(lines) == sum(len(v) for v in per_slat.values())
    # the node ids under the marks: nodes.csv's, in station order along each slat
    station = {(nd["node"], sid): float(st) for nd in nodes
               for sid, st in zip(nd["slats"].split(";"), nd["stations"].split(";"))}
    in_order = [nid for x in rows
                for nid in sorted(per_slat.get(x["slat"], []), key=lambda nid: station[(nid, x["slat"])])]
    dxf_ids = [(t, xy) for layer, t, xy in texts if layer == "NODE_IDS"]
    assert [t for t, _ in dxf_ids] == in_order
    # each centred under its mark (the marks in the same order)
    assert np.allclose([xy[0] for _, xy in dxf_ids], [0.5 * (a[0] + b[0]) for a, b in lines])
    svg_ids = [t.text for g in groups for t in g.findall("s:text", ns) if t.get("class") == "node-id"]
    assert svg_ids == in_order
    for p, row in zip(polys, rows):
        P2 = np.array(p["pts"])
        assert len(P2) % 2 == 0
        k = len(P2) // 2
        centre = (P2[:k] + P2[::-1][:k]) / 2
        assert np.linalg.norm(np.diff(centre, axis=0), axis=1).sum() == pytest.approx(
            500 * float(row["length"]), rel=1e-6)
        assert np.linalg.norm(P2[0] - P2[-1]) == pytest.approx(500 * 0.01, rel=1e-6, abs=0)


@pytest.mark.parametrize("args, words", [
    (["--every", 12], "every 12 keeps"),
    (["--width", 0], "width"),
    (["--width", 3.0], "spacing"),
    (["--trim", "V:2"], "trim"),
    (["--trim", "V:2:30;U:1:2"], "trim"),
    (["--trim", "V:40:50"], "trim"),
    (["--material", "11"], "material"),
    (["--material", "11,x"], "material"),
    (["--material", "11,40", "--thickness", -1], "thickness"),
    (["--unit-scale", 0], "unit scale"),
    (["--every", "two"], "every"),
    (["--kind", "AAG"], "kind"),
])
def test_cli_bad_input(tmp_path, args, words):
    web = tmp_path / "web.obj"
    objio.write_web_obj(web, an.cylinder_ggg(12, 14), "GGG")
    out = tmp_path / "fab"
    r = run(web, *args, "--out", out)
    assert r.returncode == 2, (r.stdout, r.stderr)
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in r.stderr and words in err[0]
    assert not out.exists()


def test_cli_missing_file_and_out(tmp_path):
    r = run(tmp_path / "nope.obj", "--out", tmp_path / "fab")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "fab").exists()
    web = tmp_path / "web.obj"
    objio.write_web_obj(web, an.cylinder_ggg(12, 14), "GGG")
    r = run(web)
    assert r.returncode == 2 and "--out" in r.stderr


@pytest.mark.parametrize("turn", [0.0, 1.0, 2.9])
def test_flipped_faces_on_a_two_row_strip(turn):
    """A strip has no interior vertex: its reference normals come from local
    differences, so a strip that twists (here by ``turn`` radians end to
    end, as curve5's first strip does by 165 degrees) has no flipped quad,
    and one vertex folded across the strip flips its quads."""
    from solver import meshcheck
    n = 12
    t = np.linspace(0.0, 1.0, n)
    a = turn * t  # the strip's rung turns about its centre line
    P = np.stack([np.stack([t, np.zeros(n), np.zeros(n)], axis=-1),
                  np.stack([t, 0.1 * np.cos(a), 0.1 * np.sin(a)], axis=-1)])
    assert len(meshcheck.flipped_faces(P)) == 0
    Q = P.copy()
    Q[1, 6] = 2 * Q[0, 6] - Q[1, 6]  # fold one vertex of row 1 across row 0
    assert 5 in meshcheck.flipped_faces(Q) or 6 in meshcheck.flipped_faces(Q)
    # the same strip as two columns (quads run down the rows)
    QT = np.ascontiguousarray(Q.transpose(1, 0, 2))
    assert len(meshcheck.flipped_faces(np.ascontiguousarray(P.transpose(1, 0, 2)))) == 0
    assert len(meshcheck.flipped_faces(QT)) > 0
    assert len(meshcheck.flipped_faces(an.plane_web(2, 6))) == 0
    assert len(meshcheck.flipped_faces(an.plane_web(2, 2))) == 0  # a lone quad


def test_outdir_writes_all_or_nothing(tmp_path):
    """solver.outdir (shared by fabricate --out and Export Fabrication):
    every file lands, or none does and a directory it created is gone."""
    from solver import outdir
    from solver.errors import InputError
    out = tmp_path / "new"
    assert outdir.write(str(out), {"a.txt": "1\n", "b.txt": "2\n"}) == str(out)
    assert sorted(os.listdir(out)) == ["a.txt", "b.txt"] and (out / "b.txt").read_text() == "2\n"
    bad = tmp_path / "bad"
    with pytest.raises(InputError, match="cannot write into"):
        outdir.write(str(bad), {"a.txt": "1\n", "sub/b.txt": "2\n"})  # no such subfolder
    assert not bad.exists()
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="it is a file"):
        outdir.check(str(tmp_path / "file"))
    with pytest.raises(InputError, match="does not exist"):
        outdir.check(str(tmp_path / "no" / "such"))


def test_outdir_refuses_a_folder_where_a_file_goes(tmp_path):
    """A folder named like one of the files failed its move half-way: the
    files before it were already replaced, with an OS message naming no file."""
    from solver import outdir
    from solver.errors import InputError
    out = tmp_path / "cut"
    out.mkdir()
    (out / "a.txt").write_text("old\n")
    (out / "b.txt").mkdir()
    with pytest.raises(InputError, match="cannot write 'b.txt' into .*a folder of that name"):
        outdir.write(str(out), {"a.txt": "new\n", "b.txt": "2\n"})
    assert (out / "a.txt").read_text() == "old\n"
    assert sorted(os.listdir(out)) == ["a.txt", "b.txt"]  # no temporary folder left


def test_too_few_kept_lines_are_named_in_words():
    """'every=20 keeps 1 V rows': the setting's panel name and the grammar."""
    P = an.cylinder_ggg(12, 14)
    with pytest.raises(InputError) as e:
        F.fabricate(P, "GGG", every=10, check=False)
    assert str(e.value) == ("every 10 keeps only 1 V row: the web has 10 inner rows, at least 11 are "
                            "needed for two kept rows of every 10; lower Every (--every)")
    with pytest.raises(InputError) as e:
        F.fabricate(P, "GGG", trim="V:3:3", check=False)
    assert str(e.value) == ("the trim V:3:3 with every 1 keeps only 1 V row of this 12 x 14 web: "
                            "at least 2 are needed; widen the trim")


def test_trim_beyond_the_web_is_refused_with_the_valid_range(tmp_path):
    """V:2:300 on a web of 40 inner rows was taken as V:2:40 without a word."""
    P = an.cylinder_ggg(12, 14)
    for trim, words in (("V:2:300", "rows are 0..11, the inner ones (the slats) 1..10"),
                        ("U:-1:5", "columns are 0..13, the inner ones (the slats) 1..12"),
                        ("W:-20:3", "diagonals c - r are -11..13")):
        with pytest.raises(InputError, match="reaches beyond this 12 x 14 web") as e:
            F.fabricate(P, "GGG", trim=trim)
        assert words in str(e.value) and trim in str(e.value)
    # the whole web, boundary included (Trim from Selection may pick it), is fine
    F.fabricate(P, "GGG", trim="V:0:11,U:0:13,W:-11:13", check=False)
    web = tmp_path / "web.obj"
    objio.write_web_obj(web, P, "GGG")
    r = run(web, "--trim", "V:2:300", "--out", tmp_path / "fab")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "0..11" in r.stderr
    assert not (tmp_path / "fab").exists()


def test_nodes_csv_keeps_full_precision_far_from_the_origin():
    """Node positions were written with 9 digits: 5 mm off for a web placed
    at map coordinates (5.4e6 m)."""
    P = an.cylinder_ggg(10, 12) + np.array([5.4e6, 3.1e5, 120.0])
    fab = F.fabricate(P, "GGG", width=0.02)
    rows = cutfiles.nodes_csv(fab, P).splitlines()
    head = rows[0].split(",")
    ix, ir, ic = head.index("x"), head.index("row"), head.index("col")
    for line in rows[1:]:
        f = line.split(",")
        r, c = int(f[ir]), int(f[ic])
        xyz = np.array([float(v) for v in f[ix:ix + 3]])
        assert np.array_equal(xyz, P[r, c])


def test_cli_fabricates_a_web_on_the_mirrored_diagonal(tmp_path):
    """A web file whose W runs (r, c) -> (r+1, c-1), as the paper's AGG.obj:
    its W slats followed the other diagonal (deviation ~9x the width, every
    W slat failing, exit 0 and no word). --diagonal auto finds the
    diagonal, as evaluate does, and the slats are those of the web in the
    main orientation; --diagonal main keeps the file's order (and its wrong
    W slats)."""
    from solver import web as W
    # an exact AAG web on a catenoid (on a cylinder both diagonals would be
    # geodesic and the wrong one would not show)
    P = an.catenoid_aag(14, 12)
    straight, mirrored, ours = tmp_path / "main.obj", tmp_path / "mirrored.obj", tmp_path / "ours.obj"
    # header-less, as the paper's files are (our own header always means main)
    for path, Q in ((straight, P), (mirrored, W.mirror(P))):
        objio.write_web_obj(path, Q, "AAG")
        path.write_text(path.read_text().split("\n", 1)[1])
    objio.write_web_obj(ours, W.mirror(P), "AAG")
    args = ("--kind", "AAG", "--cols", 12, "--every", 2, "--width", 0.01, "--json")
    a = run(straight, *args, "--out", tmp_path / "a")
    b = run(mirrored, *args, "--out", tmp_path / "b")
    c = run(mirrored, *args, "--diagonal", "main", "--out", tmp_path / "c")
    assert a.returncode == b.returncode == c.returncode == 0, (a.stderr, b.stderr, c.stderr)
    ja, jb, jc = (json.loads(r.stdout) for r in (a, b, c))
    assert (ja["diagonal"], jb["diagonal"], jc["diagonal"]) == ("main", "mirrored", "main")
    assert "mirrored diagonal" in b.stderr and "column c of the file is column 11 - c" in b.stderr
    assert "mirrored" not in a.stderr
    assert jb["counts"] == ja["counts"]
    for f in ("V", "U", "W", "all"):
        assert jb["total_length"][f] == pytest.approx(ja["total_length"][f], rel=1e-12, abs=0)
    assert jb["worst_deviation"]["deviation"] == pytest.approx(ja["worst_deviation"]["deviation"],
                                                              rel=1e-6, abs=1e-12)
    rep = json.loads((tmp_path / "b" / "report.json").read_text())
    assert rep["diagonal"] == "mirrored"
    # kept in the file's order, the W slats run on the wrong diagonal
    assert jc["worst_deviation"]["deviation"] > 100 * max(ja["worst_deviation"]["deviation"], 1e-6)
    # a file with our header is taken as it says (the main diagonal), whatever its E_c
    d = run(ours, "--every", 2, "--width", 0.01, "--json", "--out", tmp_path / "d")
    assert d.returncode == 0 and json.loads(d.stdout)["diagonal"] == "main" and "mirrored" not in d.stderr


def test_auto_diagonal_needs_a_clear_winner(tmp_path):
    """A flat web satisfies both diagonals (E_c 7.02e-30 against 7e-30): auto
    took the mirrored one by rounding and renumbered the columns."""
    from solver import design as DS
    P = an.plane_web(8, 11)
    Q, diag = DS.orient_web(P, "GGG", "auto")
    assert diag == "main" and np.array_equal(Q, P)


def test_slats_with_fewer_than_two_nodes_are_named():
    """The stubs that every k leaves at the corners have one node or none:
    nothing holds them to the grid, and they were written as ordinary
    pieces (stress 0, pass). checks' loose_slats names them, with a warning."""
    P = an.catenoid_aag(20, 23)
    full = F.fabricate(P, "AAG", every=1, width=0.005)
    assert full.checks["loose_slats"] == [] and full.check_warnings() == []
    fab = F.fabricate(P, "AAG", every=3, width=0.005)
    loose = [s.id for s in fab.slats if len(s.node_pos) < 2]
    assert loose and fab.checks["loose_slats"] == loose
    assert all(s.family == "W" for s in fab.slats if s.id in loose)  # the corners' short diagonals
    assert all(len(s.node_pos) >= 2 for s in fab.slats if s.id not in loose)
    (w,) = fab.check_warnings()
    assert f"{len(loose)} slats have fewer than 2 nodes" in w and loose[0] in w
    assert fab.report()["checks"]["loose_slats"] == loose


def test_cli_says_the_shift_is_in_the_node_schedule_only(tmp_path):
    """With --shift the cut sheets keep the unshifted node marks (README);
    nothing said so where a workshop would see it."""
    web = tmp_path / "web.obj"
    objio.write_web_obj(web, an.catenoid_aag(14, 12), "AAG")
    r = run(web, "--every", 2, "--width", 0.01, "--shift", "W", "--out", tmp_path / "a")
    assert r.returncode == 0, r.stderr
    assert "--shift W is in nodes.csv only" in r.stderr and "unshifted" in r.stderr
    r = run(web, "--every", 2, "--width", 0.01, "--out", tmp_path / "b")
    assert r.returncode == 0 and "shift" not in r.stderr


def test_the_dxf_defines_the_layers_it_uses(tmp_path):
    """OUTLINE, NODES, LABELS (and NODE_IDS) were used without a LAYER table, so readers
    that keep only defined layers listed 0 and Defpoints alone."""
    fab = F.fabricate(an.catenoid_aag(14, 12), "AAG", every=2, width=0.01)
    tok = cutfiles.slats_dxf(fab).splitlines()
    pairs = [(int(tok[i]), tok[i + 1]) for i in range(0, len(tok) - 1, 2)]
    start = pairs.index((2, "TABLES"))
    end = pairs.index((0, "ENDSEC"), start)
    tables = pairs[start:end]
    defined = {nxt[1] for cur, nxt in zip(tables, tables[1:]) if cur == (0, "LAYER")}
    used = {v for c, v in pairs[end:] if c == 8}
    assert used == {"OUTLINE", "NODES", "LABELS", "NODE_IDS"} and used <= defined
    assert (2, "CONTINUOUS") in tables  # the line type the layers name


def test_the_node_schedule_is_vectorized():
    """The half-spacing shift walked every node's shifted line point by point
    in Python (22 s for a 100 x 100 web; 1200-1500 Python lines per node),
    and the nodes were built one by one (1.1 s of that web's 1.7 s). Now the
    lines per node are the output's own bookkeeping (counted, not timed)."""
    from tests.vectorized import python_lines
    P = an.cylinder_ggg(40, 40)
    fab = F.fabricate(P, "GGG", every=1, width=0.002, check=False)
    N = F.SL.inner_normals(P, "GGG", None).reshape(-1, 3)
    k = len(fab.nodes)
    assert python_lines(lambda: F._shift_stations(P, fab.slats, fab.nodes, "U", 1)) < 150 * k
    assert python_lines(lambda: F._nodes(P, N, fab.slats)) < 40 * k


def test_node_angles_next_to_the_boundary_use_central_chords():
    """Nodes on the last inner row and column against angles computed here
    from the web's central chords in the tangent plane: a forward test that
    took the boundary row for missing gave one-sided tangents there."""
    P = an.catenoid_aag(20, 23)
    m, n, _ = P.shape
    fab = F.fabricate(P, "AAG", every=1, width=0.002, check=False)
    N = SL.inner_normals(P, "AAG", None)
    edge = [nd for nd in fab.nodes if (nd.r == m - 2 or nd.c == n - 2) and len(nd.angles) == 3]
    assert len(edge) > 20

    def chord(r, c, dr, dc, nrm):
        t = P[r + dr, c + dc] - P[r - dr, c - dc]
        t = t - np.dot(t, nrm) * nrm
        return t / np.linalg.norm(t)

    def ang(a, b):
        return np.degrees(np.arccos(np.clip(np.dot(a, b), -1.0, 1.0)))
    for nd in edge:
        nrm = N[nd.r, nd.c]
        tv, tw, tu = (chord(nd.r, nd.c, *W.STEP[f], nrm) for f in "VWU")  # the node's V, W, U order
        assert nd.angles == pytest.approx([ang(tv, tw), ang(tw, tu), ang(tu, -tv)], abs=1e-9)


def test_a_nodes_angles_do_not_depend_on_where_its_slats_end():
    """The crossing angles at a node are the web's: a slat ending there (a
    trim's bound) took a one-sided tangent (0.31 degrees off on the
    catenoid's asymptotic slats, up to 2 on others). The web polyline goes on
    past a slat's end, so its central chord is used everywhere."""
    P = an.catenoid_aag(20, 23)
    full = {nd.id: nd.angles for nd in F.fabricate(P, "AAG", every=1, width=0.002, check=False).nodes}
    fab = F.fabricate(P, "AAG", every=1, width=0.002, check=False, trim="V:4:15,U:4:18")
    ends = {int(v) for s in fab.slats for v in (s.vertices[0], s.vertices[-1])}
    at_end = [nd for nd in fab.nodes if nd.r * P.shape[1] + nd.c in ends and len(nd.angles) == 3]
    assert len(at_end) > 10
    for nd in at_end:
        assert nd.angles == pytest.approx(full[nd.id], abs=1e-9)
