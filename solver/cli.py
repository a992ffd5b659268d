"""Command line: ``python -m solver design ...``, ``evaluate ...`` and ``fabricate ...``.

Progress goes to stderr (none with ``--quiet``); warnings and notes (ignored
options, assumptions, growth stopped, flipped quads) go there even with
``--quiet``; ``--json`` prints one JSON object on one line as the last line
of stdout. Bad input exits with code 2
and one line on stderr naming the problem, and writes no output file.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

from . import curves as CV
from . import design as DS
from . import objio
from . import web as W
from .energy import evaluate
from .errors import InputError
from .optimize import Weights

EXIT_BAD_INPUT = 2
_W = Weights()  # the defaults the help texts quote


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, like every other bad input
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def _design_parser(sub):
    p = sub.add_parser("design", help="build a web from a curve, a strip or a web",
                       description="Build a GGG, AGG or AAG web (see README).")
    A = p.add_argument
    A("--kind", type=str.upper, choices=DS.CHOICES["kind"],
      help="web type (required unless a --strip/--web file's header names it)")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--curve", metavar="F.obj", help="first curve V_0 (curve OBJ)")
    src.add_argument("--strip", metavar="F.obj", help="first strip (2-row web OBJ)")
    src.add_argument("--web", metavar="F.obj", help="existing web (web OBJ) to grow or optimize")
    A("--curve2", metavar="F1.obj", help="second curve V_1 (with --curve; paper Fig. 21)")
    A("--cols", type=int, metavar="N", help="resample curves to N points; row length of header-less web files")
    A("--diagonal", choices=DS.CHOICES["diagonal"],
      help="diagonals of --strip/--web input: main (r,c)->(r+1,c+1) or mirrored "
           "(r,c)->(r+1,c-1); auto (default) tests webs of 3+ rows, takes main for strips")
    A("--guide", metavar="G.obj", help="guide curve (curve OBJ) for AGG and GGG")
    A("--guide-angle", type=float, metavar="DEG", help="align the guide: angle of its first edge, degrees")
    A("--guide-rotation", type=float, metavar="DEG", help="align the guide: rotation about its first edge, degrees")
    A("--rows", type=int, metavar="M", help="total row count of the result (required)")
    A("--iterations", type=int, metavar="K",
      help=f"solver iterations per optimization round (default {DS.DEFAULTS['iterations']}; "
           "0: propagate only)")
    A("--tolerance", type=float, metavar="X",
      help=f"the final polish stops when E_c <= X, rounds while growing when the energy "
           f"settles (default {DS.DEFAULTS['tolerance']:g}; 0: every round runs all its iterations)")
    A("--optimize-every", type=int, metavar="K", help="optimize after every K new rows (default 1)")
    A("--sweeps", type=int, metavar="N",
      help=f"adjustment sweeps per new row, AGG and AAG (default {DS.DEFAULTS['sweeps']})")
    A("--lambda-fair", type=float, metavar="X",
      help=f"λ_fair, fairness weight (default {_W.fair:g}, the paper's)")
    A("--lambda-appro", type=float, metavar="X",
      help=f"λ_appro, weight of the closeness to the first curve or strip (default {_W.appro:g}; "
           "lowered by the final polish unless given)")
    A("--lambda-guide", type=float, metavar="X",
      help=f"λ_guide, guide curve weight (default {_W.guide:g}; lowered by the final polish "
           "unless given)")
    A("--approximate", choices=DS.CHOICES["approximate"],
      help="what stays close to the input: V_0 (curve: default for --curve, and for AGG with "
           "a guide), the first strip (strip: default otherwise) or nothing (none)")
    # --no-flip-side switches a design file's flip-side off
    A("--flip-side", action=argparse.BooleanOptionalAction, default=None,
      help="build the first strip on the other side of V_0")
    A("--width-start", type=float, metavar="X",
      help="first strip: triangle height factor at V_0's start (default 1: equilateral)")
    A("--width-end", type=float, metavar="X",
      help="first strip: triangle height factor at V_0's end (default 1)")
    A("--tilt-start", type=float, metavar="DEG",
      help="first strip: tilt of the triangles about V_0 at its start, degrees (default 0)")
    A("--tilt-end", type=float, metavar="DEG", help="first strip: tilt at V_0's end, degrees (default 0)")
    A("--propagation", choices=DS.CHOICES["propagation"],
      help="new rows by the paper's rule (default) or by offsetting (baseline, paper Fig. 16)")
    A("--energy", choices=DS.CHOICES["energy"],
      help="GGG energy: osculating planes (default, Eq. 6) or Sauer's angles (baseline, Eq. 23)")
    A("--optimizer", choices=DS.CHOICES["optimizer"],
      help="step rule: auto (default: damped Gauss-Newton while growing, Levenberg-Marquardt "
           "to polish), or gn or lm for every round")
    A("--config", metavar="DESIGN.json", help="JSON design file (keys: long flag names; flags override it)")
    A("--out", metavar="WEB.obj", help="output web OBJ (required, or out in the --config file)")
    A("--report", metavar="R.json", help="output report JSON")
    A("--quiet", action="store_const", const=True, default=None,
      help="no progress lines (warnings still go to stderr)")
    A("--json", action="store_true", help="print the report as one JSON line")
    return p


def _evaluate_parser(sub):
    p = sub.add_parser("evaluate", help="evaluate a web OBJ",
                       description="Report E_c, fairness and angle errors of a web.")
    p.add_argument("web", help="web OBJ")
    p.add_argument("--kind", type=str.upper, choices=DS.CHOICES["kind"],
                   help="web type (required unless the file's header names it)")
    p.add_argument("--cols", type=int, metavar="N",
                   help="row length of web files without a gridshell-web header")
    p.add_argument("--diagonal", choices=DS.CHOICES["diagonal"], default="auto",
                   help="diagonal the constraints are evaluated on: main (r,c)->(r+1,c+1), "
                        "mirrored (r,c)->(r+1,c-1) or auto (default: mirrored only if its E_c is "
                        "below half the main one's and the main one's above 1e-12, as design "
                        "and fabricate decide)")
    p.add_argument("--json", action="store_true", help="print the report as one JSON line")
    return p


def _fabricate_parser(sub):
    p = sub.add_parser("fabricate", help="flat slats, node schedule and cut files of a web",
                       description="Develop the slats of a web and write slats.csv, nodes.csv, "
                                   "slats.svg, slats.dxf and report.json into --out DIR.")
    A = p.add_argument
    A("web", help="web OBJ")
    A("--kind", type=str.upper, choices=DS.CHOICES["kind"],
      help="web type (required unless the file's header names it)")
    A("--cols", type=int, metavar="N", help="row length of web files without a gridshell-web header")
    A("--diagonal", choices=DS.CHOICES["diagonal"], default="auto",
      help="diagonal W runs on: main (r,c)->(r+1,c+1), mirrored (r,c)->(r+1,c-1) or auto "
           "(default: main for a file with our header, else mirrored only when its E_c is "
           "clearly lower; a mirrored web's columns are numbered from the other end)")
    A("--every", type=int, default=1, metavar="K",
      help="keep every k-th polyline of each family (default 1)")
    A("--trim", metavar="SPEC", help="keep index ranges, e.g. V:2:30,U:3:20,W:-5:5")
    A("--width", type=float, metavar="X", help="slat width, scene units (default: a quarter of the tangential slats' spacing)")
    A("--thickness", type=float, metavar="X", help="slat thickness, scene units (default: width / 10)")
    A("--material", metavar="E,σ", help="Young's modulus E in GPa and allowable bending stress σ in MPa, e.g. 11,24")
    A("--unit-scale", type=float, default=1.0, metavar="S", help="metres per scene unit for the cut files (default 1)")
    A("--shift", type=str.upper, choices=("V", "U", "W"),
      help="shift this family by half a node spacing in the node schedule (paper §1)")
    A("--out", metavar="DIR", help="output directory (required)")
    A("--json", action="store_true", help="print a summary as one JSON line")
    return p


def cmd_fabricate(args) -> int:
    from . import cutfiles, outdir
    from .fabricate import fabricate

    if not args.out:
        raise InputError("no output directory: give --out DIR")
    outdir.check(args.out)  # before the work, so that a bad --out fails at once
    P, header = objio.read_web_obj(args.web, cols=args.cols, kind=args.kind)
    kind = args.kind or header.get("kind")
    if not kind:
        raise InputError(objio.missing_kind(args.web, header))
    # the slats follow W = (r, c) -> (r+1, c+1): a web on the mirrored
    # diagonal (the paper's AGG.obj) gave W slats along the wrong diagonal
    CV.check_web(P, name=f"web file {args.web!r}")
    P, diagonal = DS.orient_web(P, W.check_kind(kind), args.diagonal, header, _stderr)
    fab = fabricate(P, kind, every=args.every, trim=args.trim, width=args.width,
                    thickness=args.thickness, material=args.material, unit_scale=args.unit_scale,
                    shift=args.shift, name=f"web file {args.web!r}", diagonal=diagonal)
    outdir.write(args.out, cutfiles.all_files(fab, P))  # everything built before anything is written
    for line in fab.check_warnings():  # the files are written, but say they are not buildable
        _stderr(line)
    if fab.shift:
        # a workshop cutting from the sheets would drill the unshifted holes
        _stderr(f"note: --shift {fab.shift} is in nodes.csv only (shifted_stations): slats.svg and "
                "slats.dxf show the unshifted slats and node marks")
    if args.json:
        rep = fab.report()
        print(json.dumps(_jsonable({**{k: rep[k] for k in ("counts", "total_length", "worst_deviation",
                                                          "worst_stress", "failures", "checks")},
                                    "diagonal": fab.diagonal})))
    return 0


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


def _same_file(a, b) -> bool:
    """Whether paths a and b name one file (symlinks and hard links too)."""
    try:
        if os.path.exists(a) and os.path.exists(b):
            return os.path.samefile(a, b)
    except OSError:
        pass
    return os.path.realpath(a) == os.path.realpath(b)


def _check_outputs(d, config):
    """Before the run (which may take minutes): --out and --report must be
    writable files, differ from each other and from every input file."""
    outs = [("--out", d["out"])] + ([("--report", d["report"])] if d["report"] else [])
    for flag, path in outs:
        objio.check_output_file(path, flag)
    if len(outs) == 2 and _same_file(d["out"], d["report"]):
        raise InputError(f"--out and --report are the same file {os.fspath(d['out'])!r}: "
                         "give them different names")
    # --out may replace the --web/--strip it continues (read first, written
    # atomically: growing a web in place); nothing may replace anything else
    inputs = [(f"--{k}", d[k]) for k in DS.INPUT_KEYS
              if isinstance(d[k], str) or hasattr(d[k], "__fspath__")]
    if config:
        inputs.append(("--config", config))
    for flag, path in outs:
        for src, ipath in inputs:
            if flag == "--out" and src in ("--web", "--strip"):
                continue
            if _same_file(path, ipath):
                raise InputError(f"{flag} {os.fspath(path)!r} is the {src} input: writing it would "
                                 f"overwrite the input; give {flag} another name")


def _stderr(msg):
    print(msg, file=sys.stderr, flush=True)


def cmd_design(args) -> int:
    design = {}
    print_json = args.json
    if args.config:
        design.update(DS.load_config(args.config))
        # an output flag like quiet: a design file may set it too
        print_json = print_json or DS.file_flags(design, args.config).get("json", False)
    from_file = {str(k).replace("_", "-") for k in design}
    for k, v in vars(args).items():
        if k in ("command", "config", "json") or v is None:
            continue
        design[k.replace("_", "-")] = v
        from_file.discard(k.replace("_", "-"))
    d = DS.normalize(design)
    if not d["out"]:
        raise InputError("no output file: give --out WEB.obj")
    _check_outputs(d, args.config)
    # --quiet silences progress only: warnings (ignored options, growth
    # stopped, flipped quads) still go to stderr
    log = None if d["quiet"] else _stderr

    def warn(line):
        # an ignored option the user did not type: say where it came from
        key = line[len("warning: --"):].split(" ", 1)[0] if line.startswith("warning: --") else None
        _stderr(line + (f" (set in {args.config})" if key in from_file else ""))

    session, report = DS.run(d, log, warn=warn)
    # the record names its files absolutely, so that, saved anywhere as a
    # --config (whose own paths are taken from its folder), it repeats the run
    rec = report["design"]
    for key in DS.INPUT_KEYS + ("out", "report"):
        if isinstance(rec.get(key), str) and rec[key]:
            rec[key] = os.path.abspath(rec[key])
    report = _jsonable(report)
    # both files or neither: a web without the report that says how it was
    # made (or a report beside an older web) would mislead
    files = [(d["out"], objio.web_obj_text(session.P, session.kind))]
    if d["report"]:
        files.append((d["report"], json.dumps(report, indent=1)))
    objio.atomic_write_all(files)
    if print_json:
        print(json.dumps(report))
    return 0


def cmd_evaluate(args) -> int:
    from .curves import check_web

    P, header = objio.read_web_obj(args.web, cols=args.cols, kind=args.kind)
    kind = args.kind or header.get("kind")
    if not kind:
        raise InputError(objio.missing_kind(args.web, header))
    m, n = P.shape[:2]
    if m < 2 or n < 4:
        raise InputError(f"{args.web} is a {m} x {n} web: a web or strip has at least 2 rows of "
                         "4 vertices (check --cols)")
    check_web(P, name=f"web file {args.web!r}")  # range, zero-length edges, a line
    if m == 2:  # after the checks: bad input gets its one line only
        # E_c sums over interior vertices: a strip has none, its 0 says nothing
        _stderr(f"note: {args.web} is a 2-row strip: it has no interior vertices, so E_c and the "
                "angle errors are 0 by construction (fairness and bbd are measured)")
    if args.diagonal == "auto":
        # mirrored only by the margin design, fabricate and Import Web OBJ use
        # (design.clearly_mirrored): a flat web was called "mirrored" over a
        # rounding difference of its two E_c
        ev = evaluate(P, kind, "auto")
        if ev.diagonal == "mirrored" and not DS.clearly_mirrored(ev):
            other = ev.E_c
            ev = evaluate(P, kind, "main")
            ev.E_c_other_diagonal = other
        if ev.diagonal == "mirrored" and header.get("rows") is not None:
            _stderr(f"note: {args.web}'s header says it is our web, which design --web, fabricate "
                    "and Import Web OBJ take on the main diagonal, but its W constraints hold on "
                    "the mirrored one: was it written with its rows reversed?")
    else:
        ev = evaluate(P, kind, args.diagonal)
    rep = _jsonable(ev.as_dict())
    if args.json:
        print(json.dumps(rep))
    else:
        a = ev.angle_deg
        print(f"{ev.kind} web {ev.rows} x {ev.cols}, W on the {ev.diagonal} diagonal")
        print(f"{'E_c':19s}{ev.E_c:.6g}")
        if ev.E_c_other_diagonal is not None:
            print(f"{'E_c other diagonal':19s}{ev.E_c_other_diagonal:.6g}")
        print(f"{'E_fair per vertex':19s}{ev.E_fair_per_vertex:.6g}")
        print(f"{'bbd':19s}{ev.bbd:.6g}")
        for f in ("V", "U", "W"):
            print(f"{'angle error ' + f:19s}max {a[f]['max']:.4g} deg, mean {a[f]['mean']:.4g} deg")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The ``python -m solver`` parser with its three subcommands."""
    p = _Parser(prog="python -m solver",
                description="Gridshell Webs solver: GGG, AGG and AAG webs by propagation.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _design_parser(sub)
    _evaluate_parser(sub)
    _fabricate_parser(sub)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.command == "design":
            code = cmd_design(args)
        elif args.command == "fabricate":
            code = cmd_fabricate(args)
        else:
            code = cmd_evaluate(args)
        if sys.stdout is not None:  # None: started with stdout closed (1>&-); print() skips it
            sys.stdout.flush()  # here, so that a closed pipe is caught below, not at exit
        return code
    except BrokenPipeError:
        # stdout's reader went away (`evaluate ... | head`): no traceback; the
        # rest of the output goes nowhere (the recipe of Python's signal docs)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except MemoryError:
        # a web too large for this machine (e.g. --cols in the hundreds of
        # thousands): say so in one line, like any other bad input
        print("error: out of memory: the web is too large for this machine; "
              "use fewer --cols or --rows", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
