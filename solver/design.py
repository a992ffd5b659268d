"""A whole design run: inputs -> first strip -> growth -> polish -> report.

Inputs (``curve``, ``curve2``, ``guide``, ``strip``, ``web``) are file paths
or, for callers such as the Blender operators, NumPy arrays ((k, 3) curves,
(m, n, 3) webs).

A *design* is a flat dict whose keys are the command line's long flag names
(``"kind"``, ``"rows"``, ``"lambda-fair"``, ...; underscores are accepted for
dashes). The same dict is the JSON design file of ``--config``, the
``design`` entry of every report, and what the Blender presets save, so any
run can be repeated.
"""
from __future__ import annotations

import json
import os
import time

import numpy as np

from . import curves as CV
from . import guide as GD
from . import meshcheck as MC
from . import objio
from . import optimize as OPT
from . import strip as ST
from . import web as W
from .errors import InputError
from .session import GROW_ITERATIONS, Settings, WebSession

#: Every design key with its default. None means "not given".
DEFAULTS = {
    "kind": None, "curve": None, "curve2": None, "strip": None, "web": None,
    "cols": None, "diagonal": "auto", "guide": None, "guide-angle": None,
    "guide-rotation": None, "rows": None, "iterations": GROW_ITERATIONS,
    "tolerance": 1e-5, "optimize-every": 1, "sweeps": 10,
    "lambda-fair": None, "lambda-appro": None, "lambda-guide": None,
    "approximate": None, "flip-side": False, "width-start": 1.0, "width-end": 1.0,
    "tilt-start": 0.0, "tilt-end": 0.0, "propagation": "paper",
    "energy": "osculating", "optimizer": "auto", "out": None, "report": None,
    "quiet": False,
}

CHOICES = {
    "kind": tuple(W.KINDS), "diagonal": ("auto", "main", "mirrored"),
    "approximate": ("curve", "strip", "none"), "propagation": ("paper", "offset"),
    "energy": ("osculating", "angle"), "optimizer": ("auto", "gn", "lm"),
}

#: How many times the polish may lower λ_appro and λ_guide (x 0.1 each), as
#: the paper does once the web has its size, when the user did not set them.
POLISH_ROUNDS = 3


#: Keys by the type of their value (the JSON design file's types).
INPUT_KEYS = ("curve", "curve2", "guide", "strip", "web")
OUTPUT_KEYS = ("out", "report")
INT_KEYS = ("rows", "cols", "iterations", "optimize-every", "sweeps")
#: The largest web a design may ask for (rows × cols): 1000 × 1000. A 200 x
#: 200 web takes about 3 s per solver iteration and 1.2 GB (bench/solver.py);
#: the solver's time and memory grow faster than the vertex count.
MAX_VERTICES = 1_000_000
#: A guide curve with more points is resampled by arc length to this many
#: (a smooth curve keeps its shape to about 1e-5 of its length).
GUIDE_MAX_POINTS = 400
FLOAT_KEYS = ("tolerance", "lambda-fair", "lambda-appro", "lambda-guide", "width-start",
              "width-end", "tilt-start", "tilt-end", "guide-angle", "guide-rotation")
BOOL_KEYS = ("flip-side", "quiet")


def _shown(v) -> str:
    """A value as the design file spells it, for messages (one short line)."""
    if v is None:
        return "null"
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, np.ndarray):
        return f"an array of shape {v.shape}"
    text = json.dumps(v) if isinstance(v, (str, int, float, list, dict)) else repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def _null(key):
    return InputError(f"{key} must not be null: leave the key out for its default "
                      f"({_shown(DEFAULTS[key])})")


def _input_value(key, v):
    """An input: a file path (str or path-like), or for Python callers an
    array ((k, 3) for curves, (m, n, 3) for strips and webs)."""
    if v is None or isinstance(v, (str, bytes)) or hasattr(v, "__fspath__"):
        return v
    web = key in ("strip", "web")
    if isinstance(v, (np.ndarray, list, tuple)):
        try:
            A = np.asarray(v, dtype=np.float64)
        except (TypeError, ValueError):
            A = None
        if A is not None and (A.ndim == 3 and A.shape[2] == 3 if web else A.ndim == 2 and A.shape[1] == 3):
            return v if isinstance(v, np.ndarray) else A
    shape = "(rows, cols, 3)" if web else "(points, 3)"
    raise InputError(f"{key} must be a file path (a string) or an array of shape {shape}, "
                     f"not {_shown(v)}")


def _whole(key, v):
    """An integer key's value: an int, an integral float (4.0) or a string of
    digits (as the design files of earlier versions held); not a bool."""
    if v is None:
        raise _null(key)
    if isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_)):
        return int(v)
    if isinstance(v, (float, np.floating)) and np.isfinite(v) and float(v).is_integer():
        return int(v)
    if isinstance(v, str):
        try:
            return int(v.strip())
        except ValueError:
            pass
    raise InputError(f"{key} must be a whole number, not {_shown(v)}")


def _number(key, v):
    """A number key's value: an int or float (or a numeric string); not a bool."""
    ok = isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))
    if ok or isinstance(v, str):
        try:
            x = float(v)
        except (ValueError, OverflowError):  # a 400-digit JSON integer overflows
            x = None
        if x is not None:
            if not np.isfinite(x):
                raise InputError(f"{key} must be finite, not {v!r}")
            return x
    raise InputError(f"{key} must be a number, not {_shown(v)}")


def check_types(design: dict) -> None:
    """InputError naming the first key of ``design`` (a design dict or a
    loaded design file) whose value has the wrong JSON type: paths are
    strings, integer keys whole numbers, booleans true or false, numbers
    numbers. null means "not given" for keys whose default is null and is
    refused for the others. Unknown keys are left to :func:`normalize`."""
    for k, v in (design or {}).items():
        key = str(k).replace("_", "-")
        if key in INPUT_KEYS:
            _input_value(key, v)
        elif key in OUTPUT_KEYS:
            if v is not None and not (isinstance(v, str) or hasattr(v, "__fspath__")):
                raise InputError(f"{key} must be a file path (a string), not {_shown(v)}")
        elif key in INT_KEYS:
            if v is not None or DEFAULTS[key] is not None:
                _whole(key, v)
        elif key in FLOAT_KEYS:
            if v is not None or DEFAULTS[key] is not None:
                _number(key, v)
        elif key in BOOL_KEYS:
            if not isinstance(v, (bool, np.bool_)):
                raise InputError(f"{key} must be true or false, not {_shown(v)}")
        elif key in CHOICES:
            if v is None and DEFAULTS[key] is not None:
                raise _null(key)
            if v is not None and not isinstance(v, str):
                raise InputError(f"{key} must be one of {', '.join(CHOICES[key])} (a string), "
                                 f"not {_shown(v)}")


def normalize(design: dict) -> dict:
    """Design with every key present, dashes in keys, values checked.
    Raises InputError naming a bad key or value (:func:`check_types` for
    the types). Without a kind, a --web or --strip file's header gives it."""
    if design is not None and not isinstance(design, dict):
        raise InputError(f"a design is a dict of option names and values, not {type(design).__name__}")
    out = dict(DEFAULTS)
    for k, v in (design or {}).items():
        key = k.replace("_", "-")
        if key == "config":
            continue
        if key not in DEFAULTS:
            raise InputError(f"unknown design key {k!r}: see `python -m solver design --help`")
        out[key] = v
    check_types(out)
    for key in INPUT_KEYS:
        out[key] = _input_value(key, out[key])
    for key in BOOL_KEYS:
        out[key] = bool(out[key])
    for key, ch in CHOICES.items():
        v = out[key]
        if v is None:
            continue
        v = str(v).upper() if key == "kind" else str(v)
        if v not in ch:
            raise InputError(f"{key} must be one of {', '.join(ch)}, not {out[key]!r}")
        out[key] = v
    sources = [k for k in ("curve", "strip", "web") if out[k] is not None]
    if out["kind"] is None and len(sources) == 1 and sources[0] != "curve" \
            and (isinstance(out[sources[0]], (str, bytes)) or hasattr(out[sources[0]], "__fspath__")):
        # the issue: "--kind may come from the header (a mismatch is an error)",
        # as evaluate and fabricate do; the mismatch is read_web_obj's check
        header = objio.read_web_header(out[sources[0]])
        if header is not None:
            out["kind"] = header["kind"]
    if out["kind"] is None:
        raise InputError("no web kind: give --kind GGG, AGG or AAG")
    for key in INT_KEYS:
        if out[key] is not None:
            out[key] = _whole(key, out[key])
            if out[key] < 0:
                raise InputError(f"--{key} must not be negative, not {out[key]:g}")
    if out["optimize-every"] < 1:
        raise InputError(f"optimize-every must be at least 1, not {out['optimize-every']} "
                         "(it optimizes after every K new rows; --iterations 0 propagates only)")
    for key in FLOAT_KEYS:
        if out[key] is not None:
            out[key] = _number(key, out[key])
    for key in ("lambda-fair", "lambda-appro", "lambda-guide", "tolerance"):
        if out[key] is not None and out[key] < 0:
            raise InputError(f"--{key} must not be negative, not {out[key]:g}")
    if out["cols"] is not None and out["cols"] < 4:
        raise InputError(f"--cols must be at least 4, not {out['cols']}")
    if len(sources) != 1:
        raise InputError("give exactly one input: --curve F.obj, --strip F.obj or --web F.obj")
    if out["curve2"] is not None and out["curve"] is None:
        raise InputError("--curve2 goes with --curve")
    if out["rows"] is None:
        raise InputError("no row count: give --rows M (the total number of rows)")
    if out["cols"] is not None:
        # a mistyped --cols 1000000 ran for minutes, 5 GB and growing, without a word
        _check_size(out["rows"], out["cols"], f"--cols {out['cols']}", "check --cols and --rows")
    if out["rows"] > MAX_VERTICES // 4:
        raise InputError(f"--rows {out['rows']} is far more than a web of at least 4 columns can "
                         f"have within {MAX_VERTICES:,} vertices: check --rows")
    if out["guide"] is not None and out["kind"] == "AAG":
        raise InputError("guide curves steer AGG and GGG webs; AAG webs cannot take one (paper §3.2)")
    if out["energy"] == "angle" and out["kind"] != "GGG":
        raise InputError("--energy angle is Sauer's GGG energy (paper Eq. 23): use it with --kind GGG")
    return out


def ignored_options(d: dict) -> list:
    """One warning line per option of the normalized design ``d`` that has no
    effect on this run (set away from its default where the input or kind
    makes no use of it)."""
    out = []
    if d["guide"] is None:
        for key in ("guide-angle", "guide-rotation", "lambda-guide"):
            if d[key] is not None:
                out.append(f"warning: --{key} is ignored without --guide")
    if d["curve"] is None or d["curve2"] is not None:
        src = "--curve2" if d["curve"] is not None else "--strip" if d["strip"] is not None else "--web"
        for key in ("flip-side", "width-start", "width-end", "tilt-start", "tilt-end"):
            if d[key] != DEFAULTS[key]:
                out.append(f"warning: --{key} is ignored with {src} (it shapes the first strip "
                           "built from --curve alone)")
    if d["curve"] is not None and d["diagonal"] == "mirrored":
        out.append("warning: --diagonal mirrored is ignored with --curve (it says which way the W "
                   "diagonals of a --strip or --web file run)")
    if d["sweeps"] != DEFAULTS["sweeps"] and (d["kind"] == "GGG" or d["propagation"] == "offset"):
        why = "GGG rows" if d["kind"] == "GGG" else "--propagation offset"
        out.append(f"warning: --sweeps is ignored for {why} (no adjustment sweeps)")
    return out


#: Keys a design file may hold besides the design's own (:data:`DEFAULTS`):
#: output flags of the command line, which the design itself ignores.
FILE_ONLY_KEYS = ("json",)

#: Design keys that name files: relative paths in a design file are taken
#: from the file's own folder (:func:`load_config`).
PATH_KEYS = ("curve", "curve2", "strip", "web", "guide", "out", "report")


def _no_duplicates(path):
    def hook(pairs):
        seen = {}
        for k, _ in pairs:
            norm = str(k).replace("_", "-")
            if norm in seen:
                first = seen[norm]
                same = "twice" if first == k else f"as {first!r} and {k!r}"
                raise InputError(f"design file {path} gives {norm!r} {same}: keep one")
            seen[norm] = k
        return dict(pairs)
    return hook


def load_config(path: str) -> dict:
    """Read a JSON design file (keys: long flag names, ``-`` or ``_``).

    A key given twice (also as ``lambda-fair`` and ``lambda_fair``) is refused;
    relative paths of :data:`PATH_KEYS` are made absolute from the file's
    folder, so a design file runs from any directory and the report's
    ``design`` names the files it read."""
    try:
        with open(path, encoding="utf-8-sig") as fh:  # -sig: a byte-order mark is not JSON
            d = json.load(fh, object_pairs_hook=_no_duplicates(path))
    except FileNotFoundError:
        raise InputError(f"design file not found: {path}") from None
    except IsADirectoryError:
        raise InputError(f"design file {path} is a directory: give a JSON file") from None
    except UnicodeDecodeError:
        raise InputError(f"design file {path} is not UTF-8 text: save it as JSON text") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"design file {path} is not valid JSON: {exc}") from None
    if not isinstance(d, dict):
        raise InputError(f"design file {path} must hold one JSON object")
    base = os.path.dirname(os.path.abspath(path))
    for k, v in d.items():
        if str(k).replace("_", "-") in PATH_KEYS and isinstance(v, str) and v:
            v = os.path.expanduser(v)
            d[k] = v if os.path.isabs(v) else os.path.join(base, v)
    return d


def _weights(d: dict):
    """The design's weights: the paper's where not given (the same for every
    kind). Returns (Weights, names given).

    AGG had λ_fair 1e-3 until 2026-12-13. It did not help growth: from curve5
    with guideCurve.obj neither value reaches 42 rows (with V_1 free,
    fairness squeezes V_1 onto V_0 where V_0 twists most and the strip
    folds; 1e-4 keeps 30 clean rows, the fold showing at 32; 1e-3 stopped at
    28). At the paper's own size (Fig. 2c: 28 rows, bbd 4.92) 1e-4 reproduces
    the paper's web (bbd 4.98, min |V_1 - V_0| 0.21 L), while 1e-3 nearly
    folds the first strip (bbd 3.00, min |V_1 - V_0| 0.02 L)."""
    w = OPT.Weights()
    given = []
    for key, attr in (("lambda-fair", "fair"), ("lambda-appro", "appro"), ("lambda-guide", "guide")):
        if d[key] is not None:
            setattr(w, attr, float(d[key]))
            given.append(attr)
    return w, tuple(given)


def _load_curve(src):
    """A curve given as a file path or as an (k, 3) array."""
    if isinstance(src, (str, bytes)) or hasattr(src, "__fspath__"):
        return objio.read_curve_obj(src)
    return np.array(src, float)


def _read_curve(path, cols, name):
    X = _load_curve(path)
    # the turn-back test applies to the curve the web is built on: after
    # resampling; which also makes a bent 3-point polyline enough
    CV.check_curve(X, name=name, turn_back=not cols, min_points=3 if cols else 4,
                   fewer_hint="" if cols else " (or have it resampled: --cols N)")
    if cols:
        X = CV.resample(X, cols)
        CV.check_curve(X, name=name)
    return X


def _check_size(rows, cols, what: str, fix: str) -> None:
    """InputError when a web of ``rows`` × ``cols`` would exceed MAX_VERTICES."""
    n = int(cols) * max(int(rows), 2)
    if n > MAX_VERTICES:
        raise InputError(f"--rows {rows} × {what} is {n:,} vertices, more than the "
                         f"{MAX_VERTICES:,} this solver handles: {fix}")


def file_flags(d: dict, path=None) -> dict:
    """Take the command line's output flags (:data:`FILE_ONLY_KEYS`) out of a
    design file's dict ``d`` and return them, each checked to be true or
    false (``path``: the file, for the message)."""
    flags = {}
    for key in [k for k in d if k in FILE_ONLY_KEYS]:
        v = d.pop(key)
        if not isinstance(v, bool):
            where = f"design file {path}: " if path else ""
            raise InputError(f"{where}'{key}' must be true or false, not {v!r}")
        flags[key] = v
    return flags


def _runs_backwards(V0, V1) -> bool:
    """Whether V_1's ends lie nearer V_0's opposite ends than its own."""
    same = np.linalg.norm(V1[0] - V0[0]) + np.linalg.norm(V1[-1] - V0[-1])
    crossed = np.linalg.norm(V1[0] - V0[-1]) + np.linalg.norm(V1[-1] - V0[0])
    return bool(crossed < same)


def check_guide(points, name: str = "guide curve"):
    """A guide curve's points (k, 3), checked as every guide is (Build Web,
    the command line, Re-solve, Live Guide): a curve, not straight, free of
    inflections (paper §3.2). Returns them, resampled to GUIDE_MAX_POINTS
    by arc length when denser: a dense guide (a NURBS at resolution 64, a
    10 000-point polyline) is its shape, not its sampling, and in Blender's
    single-precision points the turns of its tiny edges are noise, which the
    inflection test took for hundreds of inflections."""
    straight = "the guide steers the web by its binormals, which a straight line has none of"
    if len(points) > GUIDE_MAX_POINTS:
        CV.check_curve(points, name=name, turn_back=False, straight_why=straight)
        points = CV.resample(points, GUIDE_MAX_POINTS)
    points = CV.check_curve(points, name=name, straight_why=straight)
    CV.check_no_inflection(points, name=name,
                           reason="a guide curve must be free of inflections (paper §3.2)")
    return points


#: --diagonal auto takes the mirrored diagonal only when its E_c is below this
#: fraction of the main one's, and the main one's above MIRROR_FLOOR.
MIRROR_MARGIN = 0.5
MIRROR_FLOOR = 1e-12


def clearly_mirrored(ev) -> bool:
    """Whether an ``evaluate(P, kind, "auto")`` result says W runs on the
    mirrored diagonal by a clear margin: its E_c below MIRROR_MARGIN times
    the main one's, and the main one's above MIRROR_FLOOR. On a flat or a
    developable web both diagonals hold (E_c 7.02e-30 against 7e-30), and
    the raw lower E_c flipped such a web's columns by rounding."""
    return (ev.diagonal == "mirrored" and ev.E_c_other_diagonal is not None
            and ev.E_c < MIRROR_MARGIN * ev.E_c_other_diagonal
            and ev.E_c_other_diagonal > MIRROR_FLOOR)


def orient_web(P, kind: str, diagonal: str = "auto", header=None, warn=None):
    """A web read from a file in the main orientation (W = (r, c) -> (r+1, c+1)),
    which everything downstream assumes.

    diagonal: "main", "mirrored" (W = (r, c) -> (r+1, c-1): each row is
    reversed, :func:`solver.web.mirror`) or "auto": the diagonal with the
    lower E_c for webs of 3+ rows, main for a 2-row strip (no interior
    vertex to tell them apart; said in a note) or with our header (always
    main); mirrored only when its E_c is clearly lower (MIRROR_MARGIN, a
    flat or developable web satisfies both). header: the file's header dict. Returns
    (P, "main" | "mirrored"); a mirrored web comes back with its columns
    renumbered c -> cols - 1 - c, and ``warn`` is told so."""
    header = header or {}
    diag = diagonal
    if diag == "auto":
        diag = "main"
        ours = header.get("rows") is not None  # our header: always the main diagonal
        if P.shape[0] == 2 and warn and not ours:
            warn("note: --diagonal auto takes the main diagonal (r, c) -> (r+1, c+1) for a "
                 "2-row strip; --diagonal mirrored gives the other orientation")
        if P.shape[0] >= 3 and not ours:
            from .energy import evaluate
            if clearly_mirrored(evaluate(P, kind, "auto")):
                diag = "mirrored"
            if diag == "mirrored" and warn:
                warn("note: W runs on the mirrored diagonal (r, c) -> (r+1, c-1) in this web: "
                     "its rows are reversed, so column c of the file is column "
                     f"{P.shape[1] - 1} - c here (--diagonal main keeps the file's order)")
    if diag == "mirrored":
        P = W.mirror(P)
    return P, diag


def build_session(d: dict, log=None, warn=None):
    """Build the :class:`WebSession` of a normalized design; returns
    (session, info) with info = {"reversed", "diagonal"}. ``log`` gets
    progress lines, ``warn`` (default: ``log``) notes the user should see
    even when progress is off."""
    warn = warn or log
    kind = d["kind"]
    info = {"reversed": False, "diagonal": "main"}
    guide_pts = None
    if d["guide"] is not None:
        guide_pts = _load_curve(d["guide"])
        guide_pts = check_guide(guide_pts)
    if d["curve"] is not None:
        V0 = _read_curve(d["curve"], d["cols"], "V_0")
        # a curve of that many points and no --cols
        _check_size(d["rows"], len(V0), f"the {len(V0):,} points of V_0",
                    "resample it with --cols or give fewer --rows")
        V1 = _read_curve(d["curve2"], d["cols"], "V_1") if d["curve2"] is not None else None
        if V1 is not None and _runs_backwards(V0, V1):
            # drawn end to start: paired point by point with V_0 the strip
            # crossed itself (U edges 3.6 -> 0.3 -> 3.3) and said converged
            V1 = V1[::-1].copy()
            if warn:
                warn("note: V_1 runs the other way from V_0: it was reversed to pair their ends")
        column = None
        if guide_pts is not None:
            if d["guide-angle"] is not None or d["guide-rotation"] is not None:
                guide_pts = GD.align_guide(guide_pts, V0, kind, d["guide-angle"] or 0.0,
                                           d["guide-rotation"] or 0.0)
            rev, column = GD.attach_guide(guide_pts, V0)
            if rev:
                V0 = V0[::-1].copy()
                V1 = None if V1 is None else V1[::-1].copy()
                info["reversed"] = True
                if warn:  # the output's columns run the other way: not just progress
                    warn("note: reversed V_0 so the guide leans with the boundary column it steers")
        if kind == "AAG":
            CV.check_no_inflection(V0, name="V_0")
        if V1 is not None:
            P = ST.strip_from_two_curves(V0, V1)
        else:
            P = ST.first_strip(V0, kind, flip_side=bool(d["flip-side"]),
                               width_start=d["width-start"], width_end=d["width-end"],
                               tilt_start=d["tilt-start"], tilt_end=d["tilt-end"])
        default_appro = "curve"
    else:
        path = d["strip"] if d["strip"] is not None else d["web"]
        header = {}
        if isinstance(path, np.ndarray):
            P = np.array(path, float)
            if P.ndim != 3 or P.shape[2] != 3:
                raise InputError(f"a web array must have shape (rows, cols, 3), not {P.shape}")
            path = "the input web"
        else:
            P, header = objio.read_web_obj(path, cols=d["cols"], kind=kind)
        if d["strip"] is not None and P.shape[0] != 2:
            raise InputError(f"--strip expects a 2-row strip, {path} has {P.shape[0]} rows "
                             "(use --web for a web)")
        # the curves' degeneracy checks for webs: a zero-length edge leaves
        # the energy's unit edges undefined (every solver step is rejected)
        # and a web on one line has no surface; both ran to exit 0 before
        CV.check_web(P, name="the web" if path == "the input web" else f"web file {path!r}")
        P, diag = orient_web(P, kind, d["diagonal"], header, warn)
        info["diagonal"] = diag
        column = None
        if guide_pts is not None:
            if d["guide-angle"] is not None or d["guide-rotation"] is not None:
                guide_pts = GD.align_guide(guide_pts, P[0], kind, d["guide-angle"] or 0.0,
                                           d["guide-rotation"] or 0.0)
            rev, column = GD.attach_guide(guide_pts, P[0])
            if rev:
                raise InputError("the guide curve leans against the boundary column at its end of "
                                 "V_0: start it at the other end of V_0")
        if kind == "AAG":
            CV.check_no_inflection(P[0], name="V_0")
        default_appro = "curve" if (kind == "AGG" and guide_pts is not None) else "strip"
    if d["curve"] is not None and kind == "AGG" and guide_pts is not None:
        default_appro = "curve"
    appro = d["approximate"] or default_appro
    n = P.shape[1]
    ids = {"curve": np.arange(n), "strip": np.arange(min(2, P.shape[0]) * n),
           "none": np.zeros(0, int)}[appro]
    weights, given = _weights(d)
    st = Settings(kind=kind, iterations=d["iterations"], tolerance=d["tolerance"],
                  optimize_every=d["optimize-every"], sweeps=d["sweeps"],
                  propagation=d["propagation"], optimizer=d["optimizer"],
                  weights=weights, given=given, energy=d["energy"])
    guide = OPT.Guide(guide_pts, column) if guide_pts is not None else None
    s = WebSession(P, st, ids, P.reshape(-1, 3)[ids], guide)
    info["approximate"] = appro
    return s, info


def polish(session: WebSession, log=None, setup_marker: bool = False):
    """Generator: the finishing LM rounds on a web of its final size, lowering
    λ_appro and λ_guide (x 0.1) between rounds where the user did not set
    them, as the paper does, until E_c <= tolerance. Yields iteration records
    (and None after each round's solver setup with ``setup_marker``, see
    :meth:`WebSession.optimize_steps`)."""
    st = session.settings
    w = st.final_weights = OPT.Weights(**vars(st.weights))  # what the last round used
    if min(session.shape) < 3:
        return  # a strip has no interior vertex: nothing to polish, no weight to lower
    for rnd in range(POLISH_ROUNDS + 1):
        for rec in session.optimize_steps(st.iterations, rule=None, weights=w,
                                          setup_marker=setup_marker):
            yield rec
        if session.status == "tolerance" or session.status.startswith("breakdown"):
            return
        lowered = False
        for attr in ("appro", "guide"):
            if attr not in st.given and getattr(w, attr) > 0 and rnd < POLISH_ROUNDS:
                setattr(w, attr, getattr(w, attr) * 0.1)
                lowered = True
        if not lowered:
            return
        if log:
            log(f"polish: lowered λ_appro to {w.appro:g}, λ_guide to {w.guide:g}")


def run(design: dict, log=None, warn=None):
    """Run a design end to end. Returns (session, report). Writes nothing.

    ``log`` gets progress lines; ``warn`` (default: ``log``) gets the lines
    the user must see even without progress: ignored options
    (:func:`ignored_options`), assumptions, growth stopping early, flipped
    or crossing quads in the result."""
    t0 = time.perf_counter()
    warn = warn or log
    d = normalize(design)
    # warnings about the input wait until it is accepted: bad input gets one line
    held = []
    s, info = build_session(d, log, held.append if warn else None)
    m0 = s.shape[0]
    if d["rows"] < m0:
        if d["curve"] is not None:  # the input is one curve: "already has" would puzzle
            raise InputError(f"--rows must be at least 2 (the first strip, V_0 and V_1), not {d['rows']}")
        raise InputError(f"--rows {d['rows']} is fewer than the {m0} rows the input already has")
    if warn:
        for line in ignored_options(d) + held:
            warn(line)
    grow = d["rows"] - m0
    last = time.perf_counter()
    for what, val in s.grow_steps(grow):
        if what == "stopped" and warn:
            warn(val)
        if what == "iteration" and log and time.perf_counter() - last > 1.0:
            log(f"row {val['rows']}/{d['rows']}: E_c {val['E_c']:.3g}")
            last = time.perf_counter()
    if d["iterations"] > 0:
        for rec in polish(s, log):
            pass
    ev = s.evaluate()
    tol = d["tolerance"]
    report = dict(ev.as_dict())
    # flipped quads and crossing quad pairs of the whole web, boundary
    # included (growth stops only on faults of the inner part): a fold
    # along a guided column satisfies every per-vertex constraint, so E_c
    # alone does not show it
    checks = MC.check_web(s.P)
    report.update({
        "checks": checks,
        "diagonal": info["diagonal"], "reversed": info["reversed"],
        "approximate": info["approximate"],
        "stopped": s.stopped,
        "converged": bool(ev.E_c <= tol) if tol > 0 else False,
        "iterations": s.iterations,
        "seconds": {"propagation": s.seconds["propagation"],
                    "optimization": s.seconds["optimization"],
                    "total": time.perf_counter() - t0},
        "weights": s.settings.weights.as_dict(),
        # the weights of the last polish round (λ_appro, λ_guide lowered)
        "final_weights": getattr(s.settings, "final_weights", s.settings.weights).as_dict(),
        "history": s.history,
        "design": {k: (f"<array {'x'.join(map(str, v.shape))}>" if isinstance(v, np.ndarray) else v)
                   for k, v in d.items() if k not in ("quiet",)},
    })
    flat = MC.flat_web_note(s.P, s.kind)
    if warn and flat:
        warn(flat)
    if warn and (checks["flipped_faces"] or checks["self_intersections"]):
        warn(f"warning: the web has {len(checks['flipped_faces'])} flipped quads and "
            f"{len(checks['self_intersections'])} crossing quad pairs (report: checks); "
            "change the first strip, the guide or the rows")
    if log:
        log(f"{ev.kind} {ev.rows}x{ev.cols}: E_c {ev.E_c:.3g}, "
            f"E_fair/|V| {ev.E_fair_per_vertex:.3g}, {s.iterations} iterations, "
            f"{report['seconds']['total']:.1f} s")
    return s, report
