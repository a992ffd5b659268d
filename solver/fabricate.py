"""Fabrication data for a gridshell: flat slats, node schedule, checks (no bpy).

Input: a web ``P`` (m, n, 3) in scene units and its kind; the slats are those
of :func:`solver.slats.extract_slats` (inner vertices, every k-th polyline,
optional trim). Everything below is in scene units unless a name says
otherwise (``*_mm``, ``*_MPa``, angles in degrees).

Development (flat outline of one slat)
--------------------------------------
A slat is a ribbon along its centre line X (k, 3) with unit width directions
w (k, 3): ``unit(n x t)`` for a geodesic slat tangent to the surface, ``n``
for an asymptotic (upright) slat normal to it, ``n`` the web's normal at each vertex
(the minimized auxiliary normal, never the polyline's Frenet frame). At vertex
i the ribbon's plane is span(t_i, w_i), with unit normal b_i = unit(t_i x w_i).

The flat slat is the plane curve with the **same edge lengths** (so the same
arc length and the same node stations) and, at every inner vertex, the same
**geodesic turning angle relative to the ribbon**: the signed angle, about
b_i, between the two edges projected into the ribbon's plane. This is the
discrete form of developing the developable strip tangent to the ribbon
along its centre line: the geodesic curvature of a curve on a surface is
intrinsic, so it is what survives the unrolling. Each ruling is laid down at
its 3D angle to the centre line (the angle between t_i and w_i in the ribbon
plane, 90 degrees for tangent slats), so the width direction is kept too.
A geodesic has zero geodesic curvature, and an asymptotic curve has the
surface normal as binormal (its osculating plane is the tangent plane), so
the upright slat's plane span(t, n) is its rectifying plane, in which it does not
turn: on an exact web both develop straight. (With the Frenet binormal in
place of n every curve would develop straight; that is why n must come from
the web.)

The flat centre line is placed with its first vertex at (0, 0) and its last
on the +x axis. **Deviation** (the buildability figure): the largest distance
of a flat centre line vertex from that chord, in scene units; divided by the
width it is ``deviation_fraction``.

Bending and twist
-----------------
At each inner vertex the discrete curvature vector is
kappa = 2 (e+ / |e+| - e- / |e-|) / (|e-| + |e+|). A tangent slat bends about
its weak axis by the normal curvature kappa . n; an upright slat by the geodesic
curvature kappa . unit(n x t) (its thin direction is across the surface).
The twist rate is the geodesic torsion: per edge, the signed rotation of n
about the edge divided by the edge length. With a material (E in GPa,
allowable stress in MPa) and a thickness t, the peak bending stress is
E |kappa_weak|_max t / 2 (kappa t is unitless, so the unit scale cancels)
and a slat passes when it is at most the allowable stress.

Node schedule
-------------
A node is an inner vertex on at least two kept slats. Its slats are listed
in the cyclic order around the node, V, W, U (lattice steps (0, 1), (1, 1),
(1, 0)); ``stations`` is each slat's arc length at the node; ``angles`` are
the sector angles in the tangent plane between consecutive slats, V to W, W to
U and U to the reversed V (they add up to 180 degrees); a node of two slats
has one angle, between their directions of increasing index.

Half-spacing shift (paper §1: one family shifted by half a node spacing, so
only two slats cross at a node): ``shift="W"`` (or "V", "U") moves every slat
of that family by k/2 lattice steps (c + k/2 for U and W, r + k/2 for V; half
steps interpolated bilinearly in the web). Per node, ``shifted_stations``
gives for each unshifted slat the station where it meets the shifted copy of
the node's slat of that family, and for the shifted family ``a/b``: the
stations along the shifted copy of its crossings with the node's other two
slats (measured from the shifted copy's point level with the slat's start).
"""
from __future__ import annotations

import numbers
from dataclasses import dataclass, field

import numpy as np

from . import slats as SL
from . import web as W
from .errors import InputError

TYPE_NAMES = {"G": "tangential", "A": "upright"}
CYCLIC = ("V", "W", "U")


#: Slat lengths (metres) outside this range get a unit-scale warning.
SHORTEST_SLAT_M = 1e-3
LONGEST_SLAT_M = 1e3


def _unit(v):
    L = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, L, out=np.zeros_like(v), where=L > 0)


def _signed_angle(a, b, axis):
    """Signed angle from a to b about axis (rows), radians."""
    return np.arctan2(np.einsum("ij,ij->i", np.cross(a, b), axis), np.einsum("ij,ij->i", a, b))


def _proj(v, nrm):
    return v - np.einsum("ij,ij->i", v, nrm)[:, None] * nrm


def tangents(X):
    """Unit tangents (k, 3): central differences, one-sided at the ends."""
    t = np.empty_like(X)
    t[1:-1] = X[2:] - X[:-2]
    t[0] = X[1] - X[0]
    t[-1] = X[-1] - X[-2]
    return _unit(t)


def develop(X, wdir, width):
    """Unroll one ribbon.

    X (k, 3) centre line, wdir (k, 3) unit width directions, width > 0.
    Returns (centre (k, 2), outline (2k, 2), stations (k,)): the flat centre
    line (first vertex at the origin, last on +x), the closed outline (edge
    a_0 .. a_{k-1} then edge b_{k-1} .. b_0, a = centre - w/2, b = centre + w/2
    along the flat width direction) and the arc length at every vertex.
    """
    X = np.asarray(X, float)
    k = len(X)
    e = np.diff(X, axis=0)
    ell = np.linalg.norm(e, axis=1)
    stations = np.r_[0.0, np.cumsum(ell)]
    t = tangents(X)
    b = _unit(np.cross(t, wdir))
    # turning of the centre line in the ribbon plane, at inner vertices
    phi = np.zeros(k)
    if k > 2:
        bi = b[1:-1]
        phi[1:-1] = _signed_angle(_proj(e[:-1], bi), _proj(e[1:], bi), bi)
    theta = np.cumsum(phi[:-1])  # heading of edge j: sum of turns at vertices 1..j
    C = np.zeros((k, 2))
    C[1:] = np.cumsum(ell[:, None] * np.stack([np.cos(theta), np.sin(theta)], axis=1), axis=0)
    # ruling angle: heading of the incoming (or first) edge + (edge -> t) + (t -> w)
    ein = np.vstack([e[:1], e])[:k]  # edge before vertex i (edge 0 at i = 0)
    hin = np.r_[theta[:1], theta][:k]
    beta = _signed_angle(_proj(ein, b), t, b)
    alpha = _signed_angle(t, wdir, b)
    psi = hin + beta + alpha
    D = np.stack([np.cos(psi), np.sin(psi)], axis=1)
    # place: chord along +x
    chord = C[-1] - C[0]
    ang = np.arctan2(chord[1], chord[0])
    R = np.array([[np.cos(ang), np.sin(ang)], [-np.sin(ang), np.cos(ang)]])
    C = C @ R.T
    D = D @ R.T
    a = C - 0.5 * width * D
    bb = C + 0.5 * width * D
    outline = np.vstack([a, bb[::-1]])
    return C, outline, stations


def bending_twist(X, nrm, typ):
    """Weak-axis curvature (k,) (0 at the ends) and twist rate (k-1,) per edge.

    nrm (k, 3) unit web normals; typ "G" (tangent slat: kappa . n) or "A"
    (upright slat: kappa . unit(n x t)). Signs follow n; callers use magnitudes.
    """
    X = np.asarray(X, float)
    k = len(X)
    e = np.diff(X, axis=0)
    ell = np.linalg.norm(e, axis=1)
    eh = e / ell[:, None]
    kap = np.zeros((k, 3))
    if k > 2:
        kap[1:-1] = 2.0 * (eh[1:] - eh[:-1]) / (ell[:-1] + ell[1:])[:, None]
    if typ == "G":
        axis = nrm
    else:
        axis = _unit(np.cross(nrm, tangents(X)))
    weak = np.einsum("ij,ij->i", kap, axis)
    twist = _signed_angle(_proj(nrm[:-1], eh), _proj(nrm[1:], eh), eh) / ell
    return weak, twist


@dataclass
class FlatSlat:
    """One developed slat.

    id, family, type ("tangential" / "upright"); vertices: (k,) flat web vertex
    indices r*n + c along it; centre (k, 2), outline (2k, 2) flat geometry;
    stations (k,) arc length per vertex; node_pos: indices into the slat's
    vertices that are nodes (increasing); length; width; deviation (scene
    units) and deviation_fraction (of the width); bending (k,) weak-axis
    curvature, twist (k-1,) twist rate, per scene unit; stress_MPa / passed:
    None without a material.
    """

    id: str
    family: str
    type: str
    index: int
    vertices: np.ndarray
    centre: np.ndarray
    outline: np.ndarray
    stations: np.ndarray
    length: float
    width: float
    deviation: float
    deviation_fraction: float
    bending: np.ndarray
    twist: np.ndarray
    node_pos: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    stress_MPa: float | None = None
    passed: bool | None = None

    @property
    def node_stations(self):
        return self.stations[self.node_pos]

    @property
    def overhangs(self):
        """(start, end): slat length before the first and after the last node."""
        if not len(self.node_pos):
            return (self.length, 0.0)
        s = self.node_stations
        return (float(s[0]), float(self.length - s[-1]))


@dataclass
class Node:
    """id "N12_07" (row, column); r, c; slats: ids in V, W, U order;
    stations: one per slat; angles: sector angles in degrees (3 or 1);
    shifted: strings per slat (empty without a shift)."""

    id: str
    r: int
    c: int
    slats: list
    stations: list
    angles: list
    shifted: list = field(default_factory=list)


def bending_stress(curvature, E_GPa: float, thickness: float) -> np.ndarray:
    """Bending stress in MPa, E kappa t / 2, per entry of ``curvature`` (1 /
    scene unit, any shape), for Young's modulus ``E_GPa`` and ``thickness``
    in scene units (the units cancel: GPa x 1e3 = MPa)."""
    return E_GPa * 1e3 * np.abs(np.asarray(curvature, float)) * thickness / 2.0


def parse_material(spec):
    """``"E_GPa,sigma_MPa"`` (or a 2-sequence) -> (E_GPa, sigma_MPa), both > 0;
    None / "" -> None. InputError for anything else."""
    if spec is None or (isinstance(spec, str) and not spec.strip()):
        return None
    if isinstance(spec, str):
        parts = spec.split(",")
    else:
        parts = list(spec)
    try:
        if len(parts) != 2:
            raise ValueError
        E, s = float(parts[0]), float(parts[1])
    except (TypeError, ValueError):
        raise InputError(f"malformed material {spec!r}: give E_GPa,sigma_MPa, e.g. 11,24") from None
    if not (np.isfinite(E) and np.isfinite(s) and E > 0 and s > 0):
        raise InputError(f"material {spec!r}: Young's modulus and allowable stress must be positive numbers")
    return E, s


def _family_tangents(P):
    """Unit tangents (m, n, 3) of each family at the interior vertices (central)."""
    out = {}
    m, n, _ = P.shape
    for f, (dr, dc) in W.STEP.items():
        T = np.zeros_like(P)
        T[1:-1, 1:-1] = P[1 + dr:m - 1 + dr, 1 + dc:n - 1 + dc] - P[1 - dr:m - 1 - dr, 1 - dc:n - 1 - dc]
        out[f] = _unit(T)
    return out


def slat_spacing(P, lines, trim, every, families):
    """Smallest distance between neighbouring kept slats of the given families
    (distance of the neighbour's vertex from the slat's tangent line at the
    same lattice position); inf where no family has two neighbouring slats.

    Neighbours are consecutive kept lines, whatever their index gap: a
    trim's far bound adds an edge slat closer than ``every`` lines to the
    last counted one (``slats.kept_lines``), and pairing each line only with
    the one ``every`` further on missed that pair (a width that made them
    collide was accepted)."""
    m, n, _ = P.shape
    R = SL.region_mask(m, n, trim)
    T = _family_tangents(P)
    r, c = np.meshgrid(np.arange(m), np.arange(n), indexing="ij")
    best = np.inf
    for f in families:
        kept = np.unique(np.asarray(lines[f], int))
        if kept.size < 2:
            continue
        idx = r if f == "V" else (c if f == "U" else c - r)
        # the gap from each kept line to the next kept one (0: not kept or last)
        nxt = np.zeros(idx.shape, int)
        pos = np.searchsorted(kept, idx)
        on = (pos < kept.size) & (kept[np.minimum(pos, kept.size - 1)] == idx) & (pos < kept.size - 1)
        nxt[on] = kept[pos[on] + 1] - idx[on]
        for gap in np.unique(nxt[on]):
            r2, c2 = (r + gap, c) if f == "V" else (r, c + gap)
            ok = R & on & (nxt == gap) & (r2 < m) & (c2 < n)
            if not ok.any():
                continue
            ok2 = np.zeros_like(ok)
            ok2[ok] = R[r2[ok], c2[ok]]
            if not ok2.any():
                continue
            d = P[r2[ok2], c2[ok2]] - P[ok2]
            t = T[f][ok2]
            dist = np.linalg.norm(_proj(d, t), axis=1)
            best = min(best, float(dist.min()))
    return best


#: Lattice lines as a r + b c = idx (V: r = idx, U: c = idx, W: c - r = idx).
LINE_EQ = {"V": (1.0, 0.0), "U": (0.0, 1.0), "W": (-1.0, 1.0)}


def _crossings(f1, i1, f2, i2):
    """(r, c) arrays where lines f1 = i1 meet lines f2 = i2 (families differ;
    i1, i2 arrays of the same shape): the 2 x 2 solve in closed form."""
    (a1, b1), (a2, b2) = LINE_EQ[f1], LINE_EQ[f2]
    det = a1 * b2 - a2 * b1
    i1, i2 = np.asarray(i1, float), np.asarray(i2, float)
    return (i1 * b2 - b1 * i2) / det, (a1 * i2 - a2 * i1) / det


def _line_points(P, fam, idx, t):
    """Points of the lattice line fam = idx at parameters t (k,), bilinearly
    interpolated in the web, and whether each lies inside it."""
    m, n, _ = P.shape
    t = np.asarray(t, float)
    r, c = (np.full_like(t, idx), t) if fam == "V" else (t, np.full_like(t, idx)) if fam == "U" \
        else (t, t + idx)
    ok = (r >= 0) & (r <= m - 1) & (c >= 0) & (c <= n - 1)
    rr, cc = np.clip(r, 0, m - 1), np.clip(c, 0, n - 1)
    r0 = np.minimum(np.floor(rr).astype(int), m - 2)
    c0 = np.minimum(np.floor(cc).astype(int), n - 2)
    fr, fc = (rr - r0)[:, None], (cc - c0)[:, None]
    X = ((1 - fr) * ((1 - fc) * P[r0, c0] + fc * P[r0, c0 + 1])
         + fr * ((1 - fc) * P[r0 + 1, c0] + fc * P[r0 + 1, c0 + 1]))
    return X, ok


def _shifted_line_stations(P, fam, idx, tau_start, tau):
    """Signed arc lengths along the lattice line fam = idx from tau_start to
    every tau (k,): the polyline through the line's points at tau_start, the
    integer parameters strictly between and tau (NaN where one of them lies
    outside the web)."""
    tau = np.asarray(tau, float)
    lo, hi = np.minimum(tau, tau_start), np.maximum(tau, tau_start)
    t0 = np.floor(lo.min())
    ints = np.arange(t0, np.ceil(hi.max()) + 1)
    Xi, oki = _line_points(P, fam, idx, ints)
    C = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(Xi, axis=0), axis=1))]
    bad = np.r_[0, np.cumsum(~oki)]  # invalid integer points before each
    Xs, oks = _line_points(P, fam, idx, np.r_[tau_start])
    Xt, okt = _line_points(P, fam, idx, tau)
    Xlo = np.where((tau < tau_start)[:, None], Xt, Xs)
    Xhi = np.where((tau < tau_start)[:, None], Xs, Xt)
    a = (np.floor(lo) + 1 - t0).astype(int)  # first integer strictly above lo
    b = (np.ceil(hi) - 1 - t0).astype(int)  # last one strictly below hi
    some = a <= b
    aa, bb = np.where(some, a, 0), np.where(some, b, 0)
    inner = (np.linalg.norm(Xlo - Xi[aa], axis=1) + C[bb] - C[aa]
             + np.linalg.norm(Xi[bb] - Xhi, axis=1))
    s = np.where(some, inner, np.linalg.norm(Xhi - Xlo, axis=1))
    ok = okt & oks[0] & np.where(some, bad[bb + 1] - bad[aa] == 0, True)
    return np.where(ok, np.where(tau >= tau_start, s, -s), np.nan)


def _tau_of(fam, r, c):
    return c if fam == "V" else r


def _nodes(P, N, flat):
    """The nodes (vertices on two or more slats, in vertex order) with their
    slats in V, W, U order, stations and sector angles, and every slat's
    ``node_pos``. P (m, n, 3); N (m n, 3) unit normals; flat: the slats.
    Vectorized over the slats' vertices (a Python loop per node took 1.1 s
    of a 100 x 100 web's 1.7 s)."""
    n = P.shape[1]
    X = P.reshape(-1, 3)
    rank = {f: i for i, f in enumerate(CYCLIC)}
    v = np.concatenate([np.asarray(s.vertices, int) for s in flat])
    j = np.concatenate([np.full(len(s.vertices), k) for k, s in enumerate(flat)])
    p = np.concatenate([np.arange(len(s.vertices)) for s in flat])
    fam = np.concatenate([np.full(len(s.vertices), rank[s.family]) for s in flat])
    station = np.concatenate([np.asarray(s.stations, float) for s in flat])
    # the family's chord through the vertex's two web neighbours: a slat's
    # own ends would give one-sided tangents (up to 2 degrees off the central
    # ones at the end nodes), but the web polyline goes on past them (slats
    # run on inner vertices); one-sided only where the web ends too
    m = P.shape[0]
    dr = np.concatenate([np.full(len(s.vertices), W.STEP[s.family][0]) for s in flat])
    dc = np.concatenate([np.full(len(s.vertices), W.STEP[s.family][1]) for s in flat])
    r, c = np.divmod(v, n)
    fwd = (r + dr <= m - 1) & (c + dc <= n - 1)
    bwd = (r - dr >= 0) & (c - dc >= 0)
    t = X[np.where(fwd, v + dr * n + dc, v)] - X[np.where(bwd, v - dr * n - dc, v)]
    o = np.lexsort((fam, v))  # by vertex, then V, W, U
    v, j, p, station, t = v[o], j[o], p[o], station[o], t[o]
    start = np.flatnonzero(np.r_[True, v[1:] != v[:-1]])
    count = np.diff(np.r_[start, v.size])
    keep = np.repeat(count >= 2, count)
    v, j, p, station, t = v[keep], j[keep], p[keep], station[keep], t[keep]
    start = np.flatnonzero(np.r_[True, v[1:] != v[:-1]]) if v.size else np.zeros(0, int)
    count = np.diff(np.r_[start, v.size])
    nv = N[v]
    t = t - np.einsum("ij,ij->i", t, nv)[:, None] * nv
    t /= np.linalg.norm(t, axis=1)[:, None]

    def ang(a, b):
        return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", a, b), -1.0, 1.0)))
    d0, d1 = t[start], t[start + 1]
    three = count == 3
    d2 = t[np.where(three, start + 2, start + 1)]
    angles = np.stack([ang(d0, d1), ang(d1, d2), ang(d2, -d0)], axis=1)
    ids = [s.id for s in flat]
    nodes = []
    for a, (st, cnt) in enumerate(zip(start.tolist(), count.tolist())):
        r, c = divmod(int(v[st]), n)
        e = slice(st, st + cnt)
        nodes.append(Node(f"N{r:02d}_{c:02d}", r, c, [ids[k] for k in j[e].tolist()],
                          station[e].tolist(), angles[a].tolist() if cnt == 3 else [float(angles[a, 0])]))
    o = np.lexsort((p, j))  # each slat's node positions, increasing
    bounds = np.searchsorted(j[o], np.arange(len(flat) + 1))
    for k, s in enumerate(flat):
        s.node_pos = p[o][bounds[k]:bounds[k + 1]].astype(int)
    return nodes


def _fmt_station(x):
    return "" if np.isnan(x) else f"{x:.9g}"


@dataclass
class Fabrication:
    """Everything ``fabricate`` computes; see :func:`fabricate`."""

    kind: str
    rows: int
    cols: int
    every: int
    trim: dict
    width: float
    thickness: float
    material: tuple | None
    unit_scale: float
    shift: str | None
    spacing: float
    slats: list
    nodes: list
    checks: dict
    #: the diagonal W ran on in the input ("mirrored": its columns were
    #: renumbered c -> cols - 1 - c, see solver.design.orient_web)
    diagonal: str = "main"

    def check_warnings(self) -> list:
        """One line per kind of problem the checks found (flipped or crossing
        web faces, slats colliding away from their nodes), for the command
        line's stderr and Blender's report; [] for a clean web."""
        c = self.checks
        out = []
        if c.get("flipped_faces") or c.get("self_intersections"):
            out.append(f"warning: the web folds over or crosses itself ({len(c.get('flipped_faces', []))} "
                       f"flipped faces, {len(c.get('self_intersections', []))} crossing face pairs): "
                       "its slats cannot be built as cut; fix the web first (report.json 'checks')")
        if c.get("slat_collisions"):
            pairs = c["slat_collisions"]
            shown = ", ".join(f"{a}/{b}" for a, b in pairs[:3]) + (" ..." if len(pairs) > 3 else "")
            out.append(f"warning: {len(pairs)} pairs of slats collide away from the nodes they share "
                       f"({shown}): report.json 'checks' lists them")
        if c.get("loose_slats"):
            ids = c["loose_slats"]
            shown = ", ".join(ids[:4]) + (" ..." if len(ids) > 4 else "")
            one = len(ids) == 1
            out.append(f"warning: {len(ids)} {'slat has' if one else 'slats have'} fewer than 2 "
                       f"nodes ({shown}): nothing holds {'it' if one else 'them'} to the grid at two "
                       f"points; leave {'it' if one else 'them'} out or change --every or --trim")
        scale = self.unit_scale_warning()
        if scale:
            out.append("warning: " + scale)
        return out

    def unit_scale_warning(self) -> str:
        """The slat length range when it suggests a wrong unit scale (a slat
        shorter than SHORTEST_SLAT_M or longer than LONGEST_SLAT_M), else ""."""
        if not self.slats:
            return ""
        # a wrong unit scale makes cut sheets of dust or of kilometres
        lo = min(s.length for s in self.slats) * self.unit_scale
        hi = max(s.length for s in self.slats) * self.unit_scale
        if lo >= SHORTEST_SLAT_M and hi <= LONGEST_SLAT_M:
            return ""
        return (f"slats from {lo * 1e3:.3g} mm to {hi * 1e3:.3g} mm long at "
                f"{self.unit_scale:g} m per unit: check the unit scale")

    def report(self):
        """The report.json dictionary."""
        fam_count = {f: sum(1 for s in self.slats if s.family == f) for f in W.FAMILIES}
        fam_len = {f: float(sum(s.length for s in self.slats if s.family == f)) for f in W.FAMILIES}
        worst = max(self.slats, key=lambda s: s.deviation) if self.slats else None
        stressed = [s for s in self.slats if s.stress_MPa is not None]
        wst = max(stressed, key=lambda s: s.stress_MPa) if stressed else None
        failures = [s.id for s in self.slats if s.passed is False]
        return {
            "kind": self.kind, "rows": self.rows, "cols": self.cols, "every": self.every,
            "trim": {f: list(v) for f, v in self.trim.items()},
            "width": self.width, "thickness": self.thickness,
            "material": None if self.material is None else
            {"E_GPa": self.material[0], "sigma_MPa": self.material[1]},
            "unit_scale": self.unit_scale, "shift": self.shift, "slat_spacing": self.spacing,
            "diagonal": self.diagonal,
            "counts": {"slats": len(self.slats), "nodes": len(self.nodes), **fam_count},
            "total_length": {**fam_len, "all": float(sum(fam_len.values()))},
            "worst_deviation": None if worst is None else
            {"slat": worst.id, "deviation": worst.deviation, "fraction_of_width": worst.deviation_fraction},
            "worst_stress": None if wst is None else {"slat": wst.id, "stress_MPa": wst.stress_MPa},
            "failures": failures,
            "checks": self.checks,
            "slats": [{
                "slat": s.id, "family": s.family, "type": s.type, "length": s.length,
                "deviation": s.deviation, "deviation_fraction": s.deviation_fraction,
                "nodes": int(len(s.node_pos)), "overhangs": list(s.overhangs),
                "max_bending_curvature": float(np.abs(s.bending).max()) if len(s.bending) else 0.0,
                "max_twist_rate": float(np.abs(s.twist).max()) if len(s.twist) else 0.0,
                "stress_MPa": s.stress_MPa, "pass": s.passed} for s in self.slats],
        }


def _check_trim_in_web(trim, m, n):
    """InputError for a trim bound outside the m x n web (a typo such as
    V:2:300 on a 42-row web was kept silently, as if it were V:2:40).
    Bounds on the boundary rows and columns are accepted (Trim from
    Selection may pick boundary vertices); the message gives the inner
    range, where the slats are."""
    whole = {"V": (0, m - 1), "U": (0, n - 1), "W": (1 - m, n - 1)}
    inner = {"V": (1, m - 2), "U": (1, n - 2), "W": (3 - m, n - 3)}
    what = {"V": "rows", "U": "columns", "W": "diagonals c - r"}
    for f, (lo, hi) in trim.items():
        a, b = whole[f]
        if lo < a or hi > b:
            raise InputError(f"trim {f}:{lo}:{hi} reaches beyond this {m} x {n} web: its {what[f]} "
                             f"are {a}..{b}, the inner ones (the slats) {inner[f][0]}..{inner[f][1]}; "
                             f"give {f} bounds within {a}..{b}")


def check_kept_lines(lines: dict, m: int, n: int, k: int, trim=None) -> None:
    """InputError unless ``lines`` (:func:`solver.slats.kept_lines` of an
    m x n web with every ``k`` and ``trim``) keeps at least two V rows and
    two U columns: slats held to the grid at one line only are no gridshell.
    Shared by :func:`fabricate` and Blender's Extract Slats (a warning there)."""
    for f, what in (("V", "rows"), ("U", "columns")):
        if len(lines[f]) < 2:
            have = m - 2 if f == "V" else n - 2
            kept = len(lines[f])
            kept = f"no {f} {what}" if kept == 0 else f"only 1 {f} {what[:-1]}"
            # Every (--every) and Trim (--trim): the panel's and the flag's names
            if trim:
                spec = ",".join(f"{g}:{lo}:{hi}" for g, (lo, hi) in trim.items())
                raise InputError(f"the trim {spec} with every {k} keeps {kept} of this "
                                 f"{m} x {n} web: at least 2 are needed; widen the trim"
                                 + (" or lower Every (--every)" if k > 1 else ""))
            raise InputError(f"every {k} keeps {kept}: the web has {have} inner {what}, at least "
                             f"{k + 1} are needed for two kept {what} of every {k}; lower Every (--every)")


def _positive(value, what: str, must: str = "a positive number") -> float:
    """``value`` (a real number, NumPy's or a 0-d array too) as a finite positive float;
    InputError naming ``what`` otherwise, also for a string, a bool or None
    from a calling program (np.isfinite met those with a TypeError)."""
    x = value.item() if isinstance(value, np.ndarray) and value.ndim == 0 else value
    try:
        v = float(x) if isinstance(x, numbers.Real) and not isinstance(x, (bool, np.bool_)) \
            else float("nan")
    except OverflowError:  # an int beyond float's range
        v = float("inf")
    if not (np.isfinite(v) and v > 0):
        raise InputError(f"{what} must be {must}, not {value!r}")
    return v


def fabricate(P, kind, every=1, trim=None, width=None, thickness=None, material=None,
              unit_scale=1.0, normals=None, shift=None, r0=None, c0=None, check=True,
              name="the web", diagonal="main"):
    """Flat slats, node schedule and checks of web ``P`` (m, n, 3).

    every : keep every k-th polyline (see :mod:`solver.slats`).
    trim : "V:2:30,U:3:20,W:-5:5" or {family: (lo, hi)}.
    width : slat width (scene units), > 0 and below the spacing of the
        tangent slats; default a quarter of that spacing.
    thickness : (scene units) default width / 10.
    material : "E_GPa,sigma_MPa" or (E_GPa, sigma_MPa), optional.
    unit_scale : metres per scene unit (only for the cut files).
    normals : web normals (see :func:`solver.slats.inner_normals`).
    shift : None or the family "V", "U" or "W" shifted by half a node spacing.
    diagonal : the diagonal W ran on in the input, for the report ("mirrored":
        P is the input oriented by :func:`solver.design.orient_web`).
    check : run the mesh checks: flipped faces and self-intersections of the
        web (:func:`solver.meshcheck.check_web`, quad indices) and collisions
        between slats (:func:`solver.meshcheck.slat_collisions` on the flat
        ribbons of this width: pairs [id_a, id_b] whose ribbons cross away
        from their shared nodes; no distance tolerance, since an isotropic
        one of the thickness would flag slats lying side by side closer than
        the thickness across their width, which the solids do not make touch).
        They go to ``checks`` only: ``failures`` in the report
        stays the list of slats over the allowable stress (the ``pass`` column
        of slats.csv); a collision is a fault of the web or of the width, not
        of one slat's material, and is shown next to the web's own checks.

    name : how messages call the web (the command line gives its file).

    Raises InputError (one line) for bad parameters or a web that is not
    one (zero-length edges, all points on a line: as ``evaluate`` and
    ``design`` check it, :func:`solver.curves.check_web`), before any output.
    """
    from . import meshcheck
    from .curves import check_web

    kind = W.check_kind(kind)
    P = np.asarray(P, float)
    if P.ndim != 3 or P.shape[2] != 3:
        raise InputError(f"a web has shape (rows, cols, 3), not {P.shape}")
    if not np.all(np.isfinite(P)):
        raise InputError(f"{name} has NaN or infinite coordinates")
    m, n, _ = P.shape
    if m < 2 or n < 4:
        raise InputError(f"{name} is a {m} x {n} web: a web has at least 2 rows of 4 vertices")
    check_web(P, name=name)  # zero-length edges and a web on one line made NaN slats
    try:
        k = int(every)
        ok = k == every and k >= 1
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise InputError(f"--every must be a whole number of at least 1, not {every!r}")
    unit_scale = _positive(unit_scale, "unit scale", "a positive number of metres per unit")
    trim = SL.parse_trim(trim)
    _check_trim_in_web(trim, m, n)
    mat = parse_material(material)
    if shift is not None:
        shift = str(shift).upper()
        if shift not in W.FAMILIES:
            raise InputError(f"shift family {shift!r} is not V, U or W")
    lines = SL.kept_lines(m, n, k, r0, c0, trim)
    check_kept_lines(lines, m, n, k, trim)
    spacing = slat_spacing(P, lines, trim, k, W.geodesic_families(kind))
    if width is None:
        if not np.isfinite(spacing):
            raise InputError("cannot choose a slat width: give --width")
        width = 0.25 * spacing
    width = _positive(width, "slat width")
    if width >= spacing:
        raise InputError(f"slat width {width:g} is not below the spacing of the tangential slats "
                         f"({spacing:.4g} scene units): neighbouring slats would overlap")
    if thickness is None:
        thickness = width / 10.0
    thickness = _positive(thickness, "slat thickness")

    ex = SL.extract_slats(P, kind, every=k, width=width, normals=normals, r0=r0, c0=c0, trim=trim)
    N = SL.inner_normals(P, kind, normals).reshape(-1, 3)
    flat = []
    for fam in W.FAMILIES:
        for s in ex[fam]:
            C, O, st = develop(s.centerline, s.width_dir, width)
            dev = float(np.abs(C[:, 1]).max())
            bend, tw = bending_twist(s.centerline, N[s.nodes], s.type)
            idx = int(s.id[1:])
            fs = FlatSlat(s.id, fam, TYPE_NAMES[s.type], idx, np.asarray(s.nodes), C, O, st,
                          float(st[-1]), float(width), dev, dev / width, bend, tw)
            if mat is not None:
                E, allow = mat
                sig = float(bending_stress(bend, E, thickness).max())
                fs.stress_MPa, fs.passed = sig, bool(sig <= allow)
            flat.append(fs)

    nodes = _nodes(P, N, flat)

    if shift is not None:
        _shift_stations(P, flat, nodes, shift, k)

    if check:
        checks = meshcheck.check_web(P)
        checks["slat_collisions"] = [[c.a, c.b] for c in meshcheck.slat_collisions(ex, tol=0.0)]
    else:
        checks = {"flipped_faces": [], "self_intersections": [], "slat_collisions": []}
    # a slat with fewer than two nodes has nothing to hold it to the grid at
    # two points (the stubs every k leaves at the corners, a trim's short ends)
    checks["loose_slats"] = [s.id for s in flat if len(s.node_pos) < 2]
    return Fabrication(kind, m, n, k, trim, float(width), float(thickness), mat, float(unit_scale),
                       shift, float(spacing), flat, nodes, checks, diagonal)


def _shift_stations(P, flat, nodes, S, k):
    """Fill Node.shifted (see the module docstring). Vectorized per slat and
    per shifted line (a Python loop per node over its crossings took 22 s
    for a 100 x 100 web; now 0.2 s): the crossings come in closed form, the
    unshifted slats' stations from one ``np.interp`` per slat, the shifted
    copies' from one cumulative arc length per line."""
    n = P.shape[1]
    half = k / 2.0
    j_of = {s.id: j for j, s in enumerate(flat)}
    fam = [s.family for s in flat]
    # per node, the slat of the shifted family (-1: none) and the others
    out = [None] * len(nodes)
    q_slat, q_node, q_pos, q_S = [], [], [], []  # unshifted slat meets shifted copy
    for a, nd in enumerate(nodes):
        js = [j_of[i] for i in nd.slats]
        fs = [fam[j] for j in js]
        if S not in fs:
            nd.shifted = ["" for _ in js]
            continue
        jS = js[fs.index(S)]
        out[a] = [""] * len(js)
        for p, j in enumerate(js):
            if j != jS:
                q_slat.append(j), q_node.append(a), q_pos.append(p), q_S.append(jS)
    q_slat, q_node, q_pos, q_S = (np.array(x, int) for x in (q_slat, q_node, q_pos, q_S))
    if q_slat.size:
        idx_f = np.array([flat[j].index for j in q_slat], float)
        j2 = np.array([flat[j].index for j in q_S], float) + half
        famq = np.array([fam[j] for j in q_slat])
        tq = np.empty(q_slat.size)  # parameter of the crossing along the unshifted slat
        uq = np.empty(q_slat.size)  # and along the shifted copy
        for f in set(famq.tolist()):
            sel = famq == f
            r, c = _crossings(f, idx_f[sel], S, j2[sel])
            tq[sel], uq[sel] = _tau_of(f, r, c), _tau_of(S, r, c)
        st_f = np.full(q_slat.size, np.nan)
        st_S = np.full(q_slat.size, np.nan)
        order = np.argsort(q_slat, kind="stable")
        bounds = np.flatnonzero(np.diff(q_slat[order])) + 1
        for grp in np.split(order, bounds):
            s = flat[q_slat[grp[0]]]
            r, c = np.divmod(np.asarray(s.vertices, int), n)
            taus = np.asarray(_tau_of(s.family, r, c), float)
            t = tq[grp]
            inside = (taus[0] <= t) & (t <= taus[-1])
            st_f[grp] = np.where(inside, np.interp(t, taus, s.stations), np.nan)
        order = np.argsort(q_S, kind="stable")
        bounds = np.flatnonzero(np.diff(q_S[order])) + 1
        for grp in np.split(order, bounds):
            s = flat[q_S[grp[0]]]
            tau0 = _tau_of(S, *divmod(int(s.vertices[0]), n))
            st_S[grp] = _shifted_line_stations(P, S, s.index + half, tau0, uq[grp])
        for e in range(q_slat.size):
            out[q_node[e]][q_pos[e]] = _fmt_station(st_f[e])
        shifted = {}
        for e in range(q_slat.size):
            shifted.setdefault(q_node[e], []).append(_fmt_station(st_S[e]))
        for a, vals in shifted.items():
            nd = nodes[a]
            pS = [fam[j_of[i]] for i in nd.slats].index(S)
            out[a][pS] = "/".join(vals)
    for a, nd in enumerate(nodes):
        if out[a] is not None:
            nd.shifted = out[a]
