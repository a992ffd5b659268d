"""Slats from a web: tangent and upright (paper §4, Fig. 3c and Fig. 15).

A web ``P`` (m, n, 3) is built into a gridshell from its *inner* vertices
(1 <= r <= m-2, 1 <= c <= n-2; the boundary rows and columns only support
the energy, paper Fig. 3c). Each polyline of a family becomes one slat, a
ribbon along the polyline:

* geodesic polylines (type G) give **slats tangent to the surface**: the width
  direction is ``unit(n x t)``, in the tangent plane, across the polyline;
* asymptotic polylines (type A) give **upright slats normal to the surface**: the
  width direction is the surface normal ``n`` itself;

with ``t`` the polyline's tangent (central differences) and ``n`` the web's
normal at the vertex: the auxiliary normal the energy minimizes
(:func:`solver.energy.evaluate`'s ``aux[:, 0:3]``), never a frame of the
polyline itself. Normals are oriented consistently over the web (along
``c_V x c_U``), so every ribbon's width direction is continuous along it.

Keeping every k-th polyline (``every=k``): V rows ``r ≡ r0``, U columns
``c ≡ c0``, W diagonals ``c - r ≡ c0 - r0`` (mod k), so the three kept families
still meet at the nodes ``(r0 + i k, c0 + j k)`` (paper Fig. 15). ``r0``, ``c0``
default to the choice that centres the kept lines in the inner web.

Trimming (paper Fig. 28): ``trim`` keeps a range of each family's indices,
``{"V": (2, 30), "U": (3, 20), "W": (-5, 5)}`` or the string
``"V:2:30,U:3:20,W:-5:5"`` (:func:`parse_trim`): the gridshell is cut along
those polylines to the inner vertices with r in 2..30, c in 3..20 and c - r in
-5..5 (bounds inclusive; a family left out is not trimmed). The region is
convex in (r, c), so every polyline meets it in one run of vertices; lines
with fewer than 2 vertices in it are dropped. With a trim, ``r0`` and ``c0``
default to the trim's lower V and U bounds, and the upper V and U bounds are
kept too, so the trimming rows and columns are themselves slats: the shell's
edges (the last spacing may then be shorter than k). Bounds on the web's
boundary rows or columns (as Trim from Selection of the whole web writes)
mean its first or last inner ones.

Slat ids: ``"V12"`` (row 12), ``"U07"`` (column 7), ``"W-3"`` (diagonal
c - r = -3), in web indices. Lengths are along the polyline (centre line).
Everything is vectorized per polyline; no bpy.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from . import web as W
from .errors import InputError


@dataclass
class Slat:
    """One ribbon.

    id: "V12", "U07", "W-3"; family: "V", "U" or "W"; type: "G" or "A";
    nodes: (k,) flat web vertex indices r*n + c along the slat;
    centerline: (k, 3) the web's vertices; width_dir: (k, 3) unit width
    directions; vertices: (2k, 3) for a flat ribbon (edge a_i = p_i - w_i
    width/2 at 2i, edge b_i = p_i + w_i width/2 at 2i+1) or (4k, 3) for a
    solid one (thickness > 0: a_i, b_i, then the same offset by the thickness
    direction, at 4i .. 4i+3); faces: (F, 4) quads into ``vertices``, (k-1)
    flat or 4(k-1) + 2 solid (closed box); length: centre-line length.
    """

    id: str
    family: str
    type: str
    nodes: np.ndarray
    centerline: np.ndarray
    width_dir: np.ndarray
    vertices: np.ndarray
    faces: np.ndarray
    length: float


def _unit(v):
    L = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, L, out=np.zeros_like(v), where=L > 0)


def inner_normals(P, kind, normals=None):
    """Unit normals (m, n, 3) at the inner vertices (boundary rows/columns 0),
    oriented along c_V x c_U. ``normals``: (m, n, 3) per vertex or (K, 3) per
    interior vertex in solver order (index (r-1)(n-2) + (c-1)); default: the
    auxiliary normals that minimize E_c (:func:`solver.energy.evaluate`)."""
    P = np.asarray(P, float)
    m, n, _ = P.shape
    K = (m - 2) * (n - 2)
    if normals is None:
        from .energy import evaluate
        N = evaluate(P, kind).aux[:, 0:3]
    else:
        N = np.asarray(normals, float)
        if N.shape == (m, n, 3):
            N = N[1:-1, 1:-1].reshape(-1, 3)
        elif N.shape != (K, 3):
            raise InputError(f"normals have shape {N.shape}, expected {(m, n, 3)} or {(K, 3)}")
    N = _unit(N).reshape(m - 2, n - 2, 3)
    ref = np.cross(P[1:-1, 2:] - P[1:-1, :-2], P[2:, 1:-1] - P[:-2, 1:-1])
    sign = np.where(np.einsum("rck,rck->rc", N, ref) < 0, -1.0, 1.0)
    out = np.zeros_like(P)
    out[1:-1, 1:-1] = N * sign[..., None]
    return out


_TRIM_ITEM = re.compile(r"^\s*([VUWvuw])\s*:\s*([+-]?\d+)\s*:\s*([+-]?\d+)\s*$")


def parse_trim(spec):
    """Trim ranges from ``"V:2:30,U:3:20,W:-5:5"`` (or a dict {family: (lo, hi)},
    or None / "" for no trim) -> dict {family: (lo, hi)} of ints, lo <= hi.
    Raises InputError with one line for a malformed spec."""
    if spec is None:
        return {}
    if isinstance(spec, dict):
        items = [(str(f).upper(), v) for f, v in spec.items()]
        out = {}
        for f, v in items:
            if f not in W.FAMILIES:
                raise InputError(f"trim family {f!r} is not V, U or W")
            try:
                lo, hi = v
                if int(lo) != lo or int(hi) != hi:
                    raise ValueError
                lo, hi = int(lo), int(hi)
            except (TypeError, ValueError):
                raise InputError(f"trim range for {f} must be two whole numbers (lo, hi), not {v!r}") from None
            out[f] = (lo, hi)
    else:
        text = str(spec).strip()
        if not text:
            return {}
        out = {}
        for item in text.split(","):
            mt = _TRIM_ITEM.match(item)
            if not mt:
                raise InputError(f"malformed trim item {item.strip()!r}: use FAMILY:FIRST:LAST, "
                                 "e.g. V:2:30,U:3:20,W:-5:5")
            f = mt.group(1).upper()
            if f in out:
                raise InputError(f"trim names family {f} twice: give one range per family")
            out[f] = (int(mt.group(2)), int(mt.group(3)))
    for f, (lo, hi) in out.items():
        if lo > hi:
            raise InputError(f"trim range {f}:{lo}:{hi} is empty: the first index must not exceed the last")
    return out


def region_mask(m, n, trim=None):
    """Boolean (m, n): the inner vertices kept after ``trim`` (see :func:`parse_trim`)."""
    t = parse_trim(trim)
    r, c = np.meshgrid(np.arange(m), np.arange(n), indexing="ij")
    ok = (r >= 1) & (r <= m - 2) & (c >= 1) & (c <= n - 2)
    for f, (lo, hi) in t.items():
        v = r if f == "V" else c if f == "U" else c - r
        ok &= (v >= lo) & (v <= hi)
    return ok


def kept_lines(m, n, every=1, r0=None, c0=None, trim=None):
    """Kept polylines of the inner web: {"V": rows, "U": columns, "W": diagonal
    offsets d = c - r}, each a sorted int array (lines with >= 2 inner vertices,
    inside the ``trim`` region if one is given)."""
    k = int(every)
    if k != every or k < 1:
        raise InputError(f"every must be a whole number of at least 1, not {every!r}")
    if m < 4 or n < 4:
        raise InputError(f"a web of {m} x {n} has too few inner vertices for slats "
                         "(needs at least 4 rows and 4 columns)")
    t = parse_trim(trim)
    # a bound on the boundary means the first (last) inner line: the
    # boundary carries no slat, and counting from it dropped the edge slats
    edge = {f: (max(t[f][0], 1), min(t[f][1], top)) for f, top in (("V", m - 2), ("U", n - 2))
            if f in t}
    if r0 is None:
        r0 = edge["V"][0] if "V" in edge else 1 + ((m - 3) % k) // 2
    if c0 is None:
        c0 = edge["U"][0] if "U" in edge else 1 + ((n - 3) % k) // 2
    rows = np.arange(1, m - 1)
    cols = np.arange(1, n - 1)
    d = np.arange(1 - (m - 2), (n - 2) - 1 + 1)  # c - r over the inner web
    if not t:
        count = np.minimum(m - 2, n - 2 - d) - np.maximum(1, 1 - d) + 1
        rows_ok = np.ones(rows.shape, bool)
        cols_ok = np.ones(cols.shape, bool)
    else:
        R = region_mask(m, n, t)
        rows_ok = R[rows].sum(axis=1) >= 2
        cols_ok = R[:, cols].sum(axis=0) >= 2
        rr = np.arange(m)[:, None]
        cc = rr + d[None, :]
        inside = (cc >= 0) & (cc < n)
        count = np.where(inside, R[rr, np.clip(cc, 0, n - 1)], False).sum(axis=0)
    dk = d[(count >= 2)]
    rows, cols = rows[rows_ok], cols[cols_ok]
    keep_r = (rows - r0) % k == 0
    keep_c = (cols - c0) % k == 0
    if "V" in edge:  # the trim's far row is an edge slat too
        keep_r |= rows == edge["V"][1]
    if "U" in edge:
        keep_c |= cols == edge["U"][1]
    return {"V": rows[keep_r], "U": cols[keep_c], "W": dk[(dk - (c0 - r0)) % k == 0]}


def polyline_nodes(m, n, family, index, trim=None):
    """(r, c) arrays of the inner vertices of one polyline, in order (only those
    inside the ``trim`` region if one is given)."""
    if family == "V":
        c = np.arange(1, n - 1)
        r, c = np.full_like(c, index), c
    elif family == "U":
        r = np.arange(1, m - 1)
        r, c = r, np.full_like(r, index)
    else:
        r = np.arange(max(1, 1 - index), min(m - 2, n - 2 - index) + 1)
        c = r + index
    if trim:
        keep = region_mask(m, n, trim)[r, c]
        r, c = r[keep], c[keep]
    return r, c


def slat_id(family, index):
    """``"V12"``, ``"U07"``, ``"W-3"``."""
    return f"{family}{int(index):02d}" if family != "W" else f"W{int(index)}"


def _tangents(X):
    t = np.empty_like(X)
    t[1:-1] = X[2:] - X[:-2]
    t[0] = X[1] - X[0]
    t[-1] = X[-1] - X[-2]
    return _unit(t)


def ribbon(X, wdir, tdir, width, thickness=0.0):
    """Vertices and quads of a ribbon along X (k, 3) with unit width
    directions wdir (k, 3) and thickness directions tdir (k, 3)."""
    k = len(X)
    a = X - 0.5 * width * wdir
    b = X + 0.5 * width * wdir
    i = np.arange(k - 1)
    if thickness <= 0:
        V = np.stack([a, b], axis=1).reshape(-1, 3)
        F = np.stack([2 * i, 2 * i + 2, 2 * i + 3, 2 * i + 1], axis=1)
        return V, F
    off = thickness * tdir
    V = np.stack([a, b, b + off, a + off], axis=1).reshape(-1, 3)  # 4 per station
    sides = []
    for s in range(4):  # side s joins corner s and s+1 of each cross-section
        s1 = (s + 1) % 4
        sides.append(np.stack([4 * i + s, 4 * i + 4 + s, 4 * i + 4 + s1, 4 * i + s1], axis=1))
    caps = np.array([[3, 2, 1, 0], [4 * (k - 1), 4 * (k - 1) + 1, 4 * (k - 1) + 2, 4 * (k - 1) + 3]])
    return V, np.concatenate(sides + [caps], axis=0)


def extract_slats(P, kind, every=1, width=0.05, thickness=0.0, normals=None, r0=None, c0=None,
                  trim=None):
    """Slats of web ``P`` (m, n, 3) of ``kind``.

    Parameters
    ----------
    every : int >= 1
        Keep every k-th polyline per family (see the module docstring).
    width, thickness : float
        Ribbon width (> 0) and thickness (>= 0; 0 = flat ribbons), in the
        web's units. The thickness goes along the surface normal for
        tangent slats and across the surface for upright slats.
    normals : array, optional
        Vertex normals, (m, n, 3) or (K, 3) (see :func:`inner_normals`).
    r0, c0 : int, optional
        A kept row and column (default: centred, or the trim's lower bounds).
    trim : str or dict, optional
        Keep only a range of each family (see :func:`parse_trim`).

    Returns
    -------
    dict {"V": [Slat, ...], "U": [...], "W": [...]}
        Slats in index order per family.
    """
    kind = W.check_kind(kind)
    P = np.asarray(P, float)
    if P.ndim != 3 or P.shape[2] != 3:
        raise InputError(f"a web has shape (rows, cols, 3), not {P.shape}")
    if not np.all(np.isfinite(P)):
        raise InputError("the web has NaN or infinite coordinates: no slats")
    if not (np.isfinite(width) and width > 0):
        raise InputError(f"slat width must be positive, not {width!r}")
    if not (np.isfinite(thickness) and thickness >= 0):
        raise InputError(f"slat thickness must not be negative, not {thickness!r}")
    m, n, _ = P.shape
    trim = parse_trim(trim)
    lines = kept_lines(m, n, every, r0, c0, trim)
    N = inner_normals(P, kind, normals)
    types = W.KINDS[kind]
    out = {}
    for fam in W.FAMILIES:
        slats = []
        for idx in lines[fam]:
            r, c = polyline_nodes(m, n, fam, int(idx), trim)
            X = P[r, c]
            nv = N[r, c]
            t = _tangents(X)
            across = _unit(np.cross(nv, t))
            if types[fam] == "G":
                wdir, tdir = across, nv
            else:
                wdir, tdir = nv, -across
            V, F = ribbon(X, wdir, tdir, float(width), float(thickness))
            sid = slat_id(fam, idx)
            length = float(np.linalg.norm(np.diff(X, axis=0), axis=1).sum())
            slats.append(Slat(sid, fam, types[fam], r * n + c, X, wdir, V, F, length))
        out[fam] = slats
    return out
