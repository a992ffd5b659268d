"""Cut files for a :class:`solver.fabricate.Fabrication`: CSV, SVG, DXF, JSON text.

All writers return **text** (nothing touches the disk here; the command line
writes every file only after all of them were built, so bad input leaves no
partial output).

Layout of the cut sheets (SVG and DXF alike): every flat slat on its own row,
in slats.csv order (V, U, W, by index), rows stacked with a gap of
max(5 mm, width); each slat's chord runs along +x from x = 0. Coordinates are
millimetres at true scale: scene units x ``unit_scale`` (metres per unit) x
1000. Per slat: the closed outline, one mark across the slat at every node
station (the ruling there), its id and length as a label at the start, and
below the slat, centred under every mark, the node's id as in nodes.csv
("N12_07": row 12, column 7), so that a workshop can match each mark to its
crossing slats.

* slats.svg: ``<g class="slat" data-slat=ID data-length-mm=L data-nodes=K>``
  holding one ``<polygon class="outline">``, K ``<line class="node">``, one
  ``<text class="label">`` and K ``<text class="node-id">`` in mark order;
  the root's width/height are in mm and the viewBox in mm (y down).
* slats.dxf: AutoCAD R12 (AC1009) ASCII, y up: per slat a closed POLYLINE
  (layer OUTLINE), a LINE per node mark (layer NODES), a TEXT label (layer
  LABELS) and a centred TEXT per node id (layer NODE_IDS), the four layers
  defined in its TABLES section. Units: millimetres ($INSUNITS 4, which R12
  readers may ignore).
"""
from __future__ import annotations

import json
from xml.sax.saxutils import escape

import numpy as np

from .errors import InputError

SLATS_HEADER = "slat,family,type,length,width,deviation,stress,pass"
NODES_HEADER = "node,slats,stations,angles,row,col,x,y,z,shifted_stations"


def _g(x):
    return f"{float(x):.9g}"


def _coord(x):
    """A coordinate in full precision: 9 digits lost 5 mm at 5.4e6 m (a
    web placed at map coordinates)."""
    return repr(float(x))


def slats_csv(fab):
    """slats.csv: one line per slat under :data:`SLATS_HEADER`; length, width
    and deviation in scene units, stress in MPa (empty without a material),
    pass true/false (empty without a material)."""
    rows = [SLATS_HEADER]
    for s in fab.slats:
        stress = "" if s.stress_MPa is None else _g(s.stress_MPa)
        ok = "" if s.passed is None else ("true" if s.passed else "false")
        rows.append(",".join([s.id, s.family, s.type, _g(s.length), _g(s.width), _g(s.deviation), stress, ok]))
    return "\n".join(rows) + "\n"


def nodes_csv(fab, P):
    """nodes.csv: one line per node under :data:`NODES_HEADER`; the crossing
    slats, their stations (scene units) and crossing angles (degrees) as
    ';'-separated lists, the node's row, column and position ``P`` (m, n, 3)
    in scene units, and the shifted stations of a half-spacing shift."""
    X = np.asarray(P, float)
    rows = [NODES_HEADER]
    for nd in fab.nodes:
        p = X[nd.r, nd.c]
        rows.append(",".join([nd.id, ";".join(nd.slats), ";".join(_g(s) for s in nd.stations),
                              ";".join(f"{a:.6g}" for a in nd.angles), str(nd.r), str(nd.c),
                              _coord(p[0]), _coord(p[1]), _coord(p[2]), ";".join(nd.shifted)]))
    return "\n".join(rows) + "\n"


def report_json(fab):
    """report.json: the fabrication report (:meth:`Fabrication.report`) as
    indented JSON, non-finite numbers as null."""
    def clean(x):
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        if isinstance(x, np.generic):
            x = x.item()
        if isinstance(x, float) and not np.isfinite(x):
            return None
        return x
    return json.dumps(clean(fab.report()), indent=1) + "\n"


def sheet_gap(fab) -> float:
    """The space (mm) between slats on the cut sheet: 5 mm, or the slat
    width if wider. The layout and the node-id rows below slats share it."""
    return max(5.0, fab.width * (fab.unit_scale * 1000.0))


def layout(fab):
    """Per slat (outline (2k, 2), node marks list of ((x, y), (x, y)), label
    anchor (x, y)) in mm, y up, plus the sheet size (W, H) in mm."""
    mm = fab.unit_scale * 1000.0
    gap = sheet_gap(fab)
    with np.errstate(over="ignore", invalid="ignore"):  # overflow is refused below
        return _layout(fab, mm, gap)


def _layout(fab, mm, gap):
    y = gap
    items = []
    wmax = 0.0
    for s in fab.slats:
        O = s.outline * mm
        k = len(s.centre)
        lo, hi = O[:, 1].min(), O[:, 1].max()
        dy = y - lo
        O = O + [gap, dy]
        a, b = O[:k], O[2 * k - 1 - np.arange(k)]
        marks = [(tuple(a[p]), tuple(b[p])) for p in s.node_pos]
        label = (gap, hi + dy + 0.3 * gap)
        items.append((s, O, marks, label))
        wmax = max(wmax, O[:, 0].max())
        y = hi + dy + 1.5 * gap
    if not np.isfinite(y) or not np.isfinite(wmax):
        raise InputError(f"the cut sheet does not fit in numbers at a unit scale of "
                         f"{fab.unit_scale:g} m per unit (coordinates overflow): give the "
                         "metres per scene unit (--unit-scale, the scene's Unit Scale)")
    return items, (wmax + gap, y)


def node_labels(fab, items, size):
    """Per layout item, the node ids of its marks (nodes.csv's ids, in mark
    order) and their anchors (x, y) in mm, y up: centred under each mark,
    in one row below the slat (``size``: the text height in mm). The gap
    below a slat is 1.5 gaps minus the slat label above the previous slat,
    so a row 0.15 gaps below it clears that label."""
    n = fab.cols
    ids = {nd.r * n + nd.c: nd.id for nd in fab.nodes}
    gap = sheet_gap(fab)
    out = []
    for s, O, marks, _label in items:
        base = O[:, 1].min() - 0.15 * gap - size
        names = [ids.get(int(s.vertices[p]), "") for p in s.node_pos]
        out.append([(name, (0.5 * (a[0] + b[0]), base)) for name, (a, b) in zip(names, marks)])
    return out


def slats_svg(fab):
    """slats.svg: the cut sheet laid out as :func:`layout` places it, in mm
    (see the module docstring)."""
    items, (Wd, H) = layout(fab)
    mm = fab.unit_scale * 1000.0
    fs = max(3.0, min(12.0, 0.4 * max(5.0, fab.width * mm)))
    fn = NODE_ID_SIZE * fs
    labels = node_labels(fab, items, fn)
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<svg xmlns="http://www.w3.org/2000/svg" version="1.1" width="{Wd:.3f}mm" height="{H:.3f}mm" '
           f'viewBox="0 0 {Wd:.3f} {H:.3f}">',
           '<style>.outline{fill:none;stroke:#000;stroke-width:0.2}.node{stroke:#d00;stroke-width:0.2}'
           f'text{{font-family:sans-serif;font-size:{fs:.2f}px}}'
           f'.node-id{{font-size:{fn:.2f}px;text-anchor:middle;fill:#d00}}</style>']
    for (s, O, marks, (lx, ly)), ids in zip(items, labels):
        pts = " ".join(f"{x:.4f},{H - yy:.4f}" for x, yy in O)
        out.append(f'<g class="slat" id="slat-{escape(s.id)}" data-slat="{escape(s.id)}" '
                   f'data-length-mm="{s.length * mm:.6f}" data-nodes="{len(marks)}">')
        out.append(f'<polygon class="outline" points="{pts}"/>')
        for (x1, y1), (x2, y2) in marks:
            out.append(f'<line class="node" x1="{x1:.4f}" y1="{H - y1:.4f}" x2="{x2:.4f}" y2="{H - y2:.4f}"/>')
        out.append(f'<text class="label" x="{lx:.3f}" y="{H - ly:.3f}">{escape(s.id)} '
                   f'{s.length * mm:.1f} mm</text>')
        for name, (x, y) in ids:
            out.append(f'<text class="node-id" x="{x:.3f}" y="{H - y:.3f}">{escape(name)}</text>')
        out.append("</g>")
    out.append("</svg>")
    return "\n".join(out) + "\n"


#: slats.dxf's layers and their AutoCAD colour numbers (white, red, green, red).
DXF_LAYERS = (("OUTLINE", 7), ("NODES", 1), ("LABELS", 3), ("NODE_IDS", 1))
#: Height of the node ids relative to the slat labels.
NODE_ID_SIZE = 0.6


def slats_dxf(fab):
    """slats.dxf: the same cut sheet as AutoCAD R12 ASCII, in mm (see the
    module docstring)."""
    items, _ = layout(fab)
    mm = fab.unit_scale * 1000.0
    h = max(2.5, min(10.0, 0.4 * max(5.0, fab.width * mm)))
    labels = node_labels(fab, items, NODE_ID_SIZE * h)
    L = ["0", "SECTION", "2", "HEADER", "9", "$ACADVER", "1", "AC1009", "9", "$INSUNITS", "70", "4",
         "0", "ENDSEC"]
    # the layers the entities use, defined (with the line type they name):
    # readers that take only defined layers put everything on layer 0
    L += ["0", "SECTION", "2", "TABLES",
          "0", "TABLE", "2", "LTYPE", "70", "1",
          "0", "LTYPE", "2", "CONTINUOUS", "70", "0", "3", "Solid line", "72", "65", "73", "0", "40", "0.0",
          "0", "ENDTAB", "0", "TABLE", "2", "LAYER", "70", str(len(DXF_LAYERS))]
    for name, colour in DXF_LAYERS:
        L += ["0", "LAYER", "2", name, "70", "0", "62", str(colour), "6", "CONTINUOUS"]
    L += ["0", "ENDTAB", "0", "ENDSEC", "0", "SECTION", "2", "ENTITIES"]

    def f(x):
        return f"{float(x):.6f}"
    for (s, O, marks, (lx, ly)), ids in zip(items, labels):
        L += ["0", "POLYLINE", "8", "OUTLINE", "66", "1", "10", "0.0", "20", "0.0", "30", "0.0", "70", "1"]
        for x, y in O:
            L += ["0", "VERTEX", "8", "OUTLINE", "10", f(x), "20", f(y), "30", "0.0"]
        L += ["0", "SEQEND", "8", "OUTLINE"]
        for (x1, y1), (x2, y2) in marks:
            L += ["0", "LINE", "8", "NODES", "10", f(x1), "20", f(y1), "30", "0.0",
                  "11", f(x2), "21", f(y2), "31", "0.0"]
        L += ["0", "TEXT", "8", "LABELS", "10", f(lx), "20", f(ly), "30", "0.0", "40", f(h),
              "1", f"{s.id} {s.length * mm:.1f} mm"]
        for name, (x, y) in ids:  # centred on (x, y): 72 = 1 and the alignment point 11/21
            L += ["0", "TEXT", "8", "NODE_IDS", "10", f(x), "20", f(y), "30", "0.0",
                  "40", f(NODE_ID_SIZE * h), "1", name, "72", "1", "11", f(x), "21", f(y), "31", "0.0"]
    L += ["0", "ENDSEC", "0", "EOF"]
    return "\n".join(L) + "\n"


FILES = ("slats.csv", "nodes.csv", "slats.svg", "slats.dxf", "report.json")


def all_files(fab, P):
    """{file name: text} for the five outputs."""
    return {"slats.csv": slats_csv(fab), "nodes.csv": nodes_csv(fab, P), "slats.svg": slats_svg(fab),
            "slats.dxf": slats_dxf(fab), "report.json": report_json(fab)}
