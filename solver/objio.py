"""Reading and writing webs and curves as Wavefront OBJ text.

Web OBJ (what we write; the command line and Blender depend on it exactly)::

    # gridshell-web kind=AAG rows=42 cols=36
    v x y z                      (m*n lines, vertex index i = r*n + c, full precision)
    f a b c d                    ((m-1)(n-1) 1-based quads, see web.quad_faces)

Without our header (the reference files in ``../shared/data`` start with an
OpenMesh comment ``# 1512 vertices, 1435 faces``) the row length ``cols`` must
be given. On reading, ``f`` and ``l`` lines, other comments and any other OBJ
statements (``o``, ``mtllib``, ``vn`` ...) are ignored: only the vertex order
matters, the faces are always rebuilt from ``(rows, cols)``.

Curve OBJ: ``v`` lines in curve order; ``l`` elements optional (ignored on
reading, written as ``l i i+1`` segments as Blender exports them).

Coordinates are written with ``repr(float)`` (shortest string that round-trips),
and read with Python's correctly rounded ``float``, so write -> read is
bit-exact. Writes are atomic (temporary file in the target directory, then
``os.replace``): on any error no partial output file is left behind.

Every problem with a file raises :class:`~.errors.InputError` with one line.
"""
from __future__ import annotations

import os
import re
import secrets

import numpy as np

from .errors import InputError
from .web import check_kind, quad_faces

HEADER_TAG = "# gridshell-web"
CURVE_TAG = "# gridshell-curve"

_HEADER_FIELD = re.compile(r"(\w+)=(\S+)")


# --------------------------------------------------------------------------- reading


def _article(kind: str) -> str:
    """'an' before AGG and AAG (said "ay"), 'a' before GGG."""
    return "an" if str(kind)[:1].upper() == "A" else "a"

def _read_lines(path, what, first_only=False):
    """Lines of a text file (only the first with ``first_only``), or
    InputError for a missing/unreadable file."""
    p = os.fspath(path)
    if not os.path.exists(p):
        raise InputError(f"{what} file {p!r} not found: check the path")
    if os.path.isdir(p):
        raise InputError(f"{what} file {p!r} is a directory: give an OBJ file")
    try:
        # utf-8-sig: a byte-order mark (some Windows editors write one) would
        # otherwise glue onto the first line and hide a 'v' line or the header
        with open(p, "r", encoding="utf-8-sig") as fh:
            if first_only:
                return fh.readline().splitlines()
            return fh.read().splitlines()
    except UnicodeDecodeError:
        raise InputError(f"{what} file {p!r} is not a text OBJ file: export it as OBJ text") from None
    except OSError as exc:
        raise InputError(f"cannot read {what} file {p!r}: {exc.strerror or exc}") from None


def _parse_vertices(lines, path, what):
    """``v`` lines -> (k, 3) float64 array, with 1-based line numbers for errors.

    Extra components after x y z (OBJ ``w`` or Blender vertex colours) are ignored.
    """
    fields = []
    numbers = []
    for no, line in enumerate(lines, start=1):
        # 'v' followed by whitespace: excludes 'vn', 'vt', 'vp'.
        if line.lstrip()[:2] in ("v ", "v\t"):
            tok = line.split()
            if len(tok) < 4:
                raise InputError(
                    f"{what} file {os.fspath(path)!r} line {no}: a 'v' line needs x y z, got {line.strip()!r}")
            fields.append(tok[1:4])
            numbers.append(no)
    if not fields:
        raise InputError(f"{what} file {os.fspath(path)!r} has no 'v' lines: it holds no vertices")
    flat = [t for f in fields for t in f]
    try:
        # Python's float() is correctly rounded, which makes the round trip bit-exact.
        X = np.fromiter(map(float, flat), dtype=np.float64, count=len(flat)).reshape(-1, 3)
    except ValueError:
        for f, no in zip(fields, numbers):  # only on error: find the offending line
            try:
                [float(t) for t in f]
            except ValueError:
                raise InputError(
                    f"{what} file {os.fspath(path)!r} line {no}: coordinate is not a number "
                    f"({' '.join(f)!r}): fix the file") from None
        raise  # pragma: no cover - unreachable
    bad = ~np.isfinite(X).all(axis=1)
    if bad.any():
        j = int(np.argmax(bad))
        raise InputError(
            f"{what} file {os.fspath(path)!r} line {numbers[j]}: vertex {j} has a NaN or infinite "
            f"coordinate: fix or re-export the file")
    return X


def _parse_header(line, path):
    """Our header ``# gridshell-web kind=AAG rows=42 cols=36`` -> dict, or None."""
    s = line.strip()
    if not s.startswith(HEADER_TAG):
        return None
    fields = dict(_HEADER_FIELD.findall(s[len(HEADER_TAG):]))
    out = {"kind": None, "rows": None, "cols": None}
    if "kind" in fields:
        try:
            out["kind"] = check_kind(fields["kind"])
        except ValueError as exc:
            raise InputError(f"web file {os.fspath(path)!r} line 1: {exc}") from None
    for key in ("rows", "cols"):
        if key not in fields:
            raise InputError(
                f"web file {os.fspath(path)!r} line 1: header lacks {key}=N: "
                f"write it as '{HEADER_TAG} kind=K rows=M cols=N'")
        try:
            val = int(fields[key])
        except ValueError:
            raise InputError(
                f"web file {os.fspath(path)!r} line 1: header {key}={fields[key]!r} is not an integer") from None
        if val < 1:
            raise InputError(f"web file {os.fspath(path)!r} line 1: header {key}={val} must be at least 1")
        out[key] = val
    return out


def _check_cols(cols):
    try:
        c = int(cols)
    except (TypeError, ValueError):
        raise InputError(f"cols={cols!r} is not an integer: give the row length as a whole number") from None
    if c != cols or c < 2:
        raise InputError(f"cols={cols!r} is not a valid row length: give an integer of at least 2")
    return c


def read_web_obj(path, cols=None, kind=None):
    """Read a web OBJ file.

    Parameters
    ----------
    path : str or path-like
    cols : int, optional
        Row length n. Required for files without our header line; if the file
        has a header, a different value is an error.
    kind : {"GGG", "AGG", "AAG"}, optional
        Expected web kind; an error if the header names another kind.

    Returns
    -------
    P : ndarray, shape (m, n, 3), float64
        The web, vertex ``i = r*n + c`` is ``P[r, c]`` (file order).
    header : dict
        ``kind``: the kind (from the argument or the header, upper case; None if
        neither gives one); ``rows``, ``cols``: the header's values, or None for
        a file without our header.

    Raises
    ------
    InputError
        Missing file, no vertices, NaN/inf or malformed ``v`` line (names the
        line number), a vertex count that is not rows × cols, a kind mismatch.
    """
    lines = _read_lines(path, "web")
    header = _parse_header(lines[0], path) if lines else None
    X = _parse_vertices(lines, path, "web")
    k = len(X)

    if kind is not None:
        kind = check_kind(kind)

    if header is not None:
        if kind is not None and header["kind"] is not None and header["kind"] != kind:
            raise InputError(
                f"web file {os.fspath(path)!r} holds {_article(header['kind'])} {header['kind']} web "
                f"(header) but kind {kind} "
                f"was asked for: drop --kind or give --kind {header['kind']} (Type: From File or "
                f"{header['kind']} in Blender's Import Web OBJ)")
        if cols is not None and _check_cols(cols) != header["cols"]:
            raise InputError(
                f"cols={cols} contradicts the header of {os.fspath(path)!r} (cols={header['cols']}): "
                f"drop --cols (Columns 0 in Blender's Import Web OBJ) for files with a "
                f"gridshell-web header")
        m, n = header["rows"], header["cols"]
        if m * n != k:
            raise InputError(
                f"web has {k} vertices, not rows × cols = {m} × {n} = {m * n} as its header says: "
                f"the file {os.fspath(path)!r} is truncated or its header is wrong")
        out = {"kind": header["kind"] if header["kind"] is not None else kind, "rows": m, "cols": n}
    else:
        if cols is None:
            # both at once when both are missing: the kind used to be asked
            # for only after the row length had been given
            also = (" and its kind (--kind GGG, AGG or AAG; Type)" if kind is None else "")
            raise InputError(
                f"web file {os.fspath(path)!r} has no '{HEADER_TAG}' header: give its row length "
                f"(--cols N; Columns in Blender's Import Web OBJ){also} ({k} vertices)")
        n = _check_cols(cols)
        if k % n:
            raise InputError(
                f"web has {k} vertices, not rows × cols with cols={n}: check --cols (Columns) "
                f"for {os.fspath(path)!r}")
        m = k // n
        out = {"kind": kind, "rows": None, "cols": None}
    return X.reshape(m, n, 3), out


def missing_kind(path, header) -> str:
    """The message for a web file whose kind is given neither by its header
    nor by the caller (header: :func:`read_web_obj`'s, None without ours)."""
    how = "give --kind GGG, AGG or AAG (Type in Blender's Import Web OBJ)"
    if header is None or header.get("rows") is None:
        return f"{os.fspath(path)!r} has no gridshell-web header: {how}"
    return f"the gridshell-web header of {os.fspath(path)!r} names no kind=: {how}"


def read_web_header(path):
    """The ``# gridshell-web`` header of a web OBJ file as a dict (``kind``,
    ``rows``, ``cols``; ``kind`` None if it names none), or None for a file
    without one. Reads the first line only. InputError for a missing or
    unreadable file or a malformed header."""
    lines = _read_lines(path, "web", first_only=True)
    return _parse_header(lines[0], path) if lines else None


def read_curve_obj(path):
    """Read a curve OBJ file: the ``v`` lines in file order, shape (k, 3) float64.

    ``l`` elements (and faces, comments, other statements) are ignored: the file
    order of the vertices is the curve order. Raises InputError for a missing
    file, no vertices, or a NaN/inf/malformed ``v`` line (naming the line).
    """
    return _parse_vertices(_read_lines(path, "curve"), path, "curve")


# --------------------------------------------------------------------------- writing

def _finite_array(X, shape_ok, what, shape_text):
    X = np.asarray(X, dtype=np.float64)
    if not shape_ok(X):
        raise InputError(f"{what} has shape {X.shape}, expected {shape_text}")
    bad = ~np.isfinite(X.reshape(-1, 3)).all(axis=1)
    if bad.any():
        j = int(np.argmax(bad))
        if X.ndim == 3:
            n = X.shape[1]
            where = f"vertex {j} (row {j // n}, column {j % n})"
        else:
            where = f"point {j}"
        raise InputError(f"{what} has a NaN or infinite coordinate at {where}: nothing was written")
    return X


def _create_temp(d, base):
    """A new, empty temporary file next to the target: (fd, path). Created
    with mode 0666 so that the process umask applies, as for any file opened
    for writing (tempfile.mkstemp would make it 0600, and os.replace keeps
    that mode on the written file)."""
    for _ in range(100):
        tmp = os.path.join(d, f".{base}.{secrets.token_hex(4)}.tmp")
        try:
            return os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666), tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary file name in {d!r}")  # pragma: no cover


def check_output_file(path, what="output"):
    """Before any work: InputError (one line, ``what`` naming the option)
    unless ``path`` can be written as a file: its directory exists and is
    writable, and the path itself is not a directory."""
    p = os.fspath(path)
    if p == "":
        raise InputError(f"{what} is an empty path: give a file name")
    if os.path.isdir(p):
        raise InputError(f"cannot write {what} {p!r}: it is a directory; give a file name in it")
    d = os.path.dirname(os.path.abspath(p))
    if not os.path.isdir(d):
        raise InputError(f"cannot write {what} {p!r}: directory {d!r} does not exist; create it "
                         "or give another path")
    if not os.access(d, os.W_OK | os.X_OK):
        raise InputError(f"cannot write {what} {p!r}: directory {d!r} is not writable")


def atomic_write(path, text):
    """Write ``text`` (UTF-8, LF) to ``path`` via a temporary file in the same
    directory and ``os.replace``, so readers never see a partial file and
    errors leave none. The file gets the usual mode (0666 less the umask).
    InputError (one line) on failure."""
    atomic_write_all([(path, text)])


def atomic_write_all(items):
    """Write several files, ``items`` a list of ``(path, text)``, as
    :func:`atomic_write` does, together: every temporary file is written
    and synced before the first one replaces its target, so a failure while
    writing (disk full, a target that is a directory) leaves every target as
    it was (only a failing rename within one directory, after that, could
    leave some replaced). InputError (one line, naming the path) on failure."""
    tmps = []  # (tmp, target) written so far; each removed unless replaced
    try:
        for path, text in items:
            p = os.fspath(path)
            d = os.path.dirname(os.path.abspath(p))
            if not os.path.isdir(d):
                raise InputError(f"cannot write {p!r}: directory {d!r} does not exist")
            if os.path.isdir(p):
                raise InputError(f"cannot write {p!r}: it is a directory; give a file name in it")
            fd = None
            try:
                fd, tmp = _create_temp(d, os.path.basename(p))
                tmps.append([tmp, p])
                with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
                    fd = None  # now owned by fh
                    fh.write(text)
                    fh.flush()
                    os.fsync(fh.fileno())
            except OSError as exc:
                raise InputError(f"cannot write {p!r}: {exc.strerror or exc}") from None
            finally:
                if fd is not None:
                    os.close(fd)
        for entry in tmps:
            try:
                os.replace(entry[0], entry[1])
            except OSError as exc:
                raise InputError(f"cannot write {entry[1]!r}: {exc.strerror or exc}") from None
            entry[0] = None
    finally:
        for tmp, _ in tmps:
            if tmp is not None and os.path.exists(tmp):
                os.unlink(tmp)


def _v_lines(X):
    flat = X.reshape(-1).tolist()  # Python floats: repr is the shortest round-trip form
    return ("v %r %r %r\n" * (len(flat) // 3)) % tuple(flat)


def write_web_obj(path, P, kind):
    """Write web ``P`` (shape (m, n, 3)) of ``kind`` to ``path`` as a web OBJ
    (the text of :func:`web_obj_text`); the write is atomic."""
    atomic_write(path, web_obj_text(P, kind))


def web_obj_text(P, kind):
    """The web OBJ text of web ``P`` (shape (m, n, 3)) of ``kind``.

    First line ``# gridshell-web kind=K rows=m cols=n``, then the m*n ``v`` lines
    in vertex-index order with full precision, then the (m-1)(n-1) 1-based quads
    ``(rn+c, rn+c+1, (r+1)n+c+1, (r+1)n+c)``. Refuses NaN/inf (InputError naming
    the vertex).
    """
    kind = check_kind(kind)
    P = _finite_array(P, lambda a: a.ndim == 3 and a.shape[2] == 3 and a.shape[0] >= 1 and a.shape[1] >= 1,
                      "web", "(rows, cols, 3)")
    m, n = P.shape[:2]
    q = (quad_faces(m, n) + 1).reshape(-1).tolist() if m >= 2 and n >= 2 else []
    return (f"{HEADER_TAG} kind={kind} rows={m} cols={n}\n" + _v_lines(P)
            + ("f %d %d %d %d\n" * (len(q) // 4)) % tuple(q))


def write_curve_obj(path, X):
    """Write curve ``X`` (shape (k, 3)) as a curve OBJ: a comment line, ``v``
    lines in curve order (full precision), then ``l i i+1`` segments (1-based).
    Refuses NaN/inf; the write is atomic."""
    X = _finite_array(X, lambda a: a.ndim == 2 and a.shape[1] == 3 and a.shape[0] >= 1, "curve", "(points, 3)")
    k = len(X)
    seg = np.stack([np.arange(1, k), np.arange(2, k + 1)], axis=1).reshape(-1).tolist()
    text = (f"{CURVE_TAG} points={k}\n" + _v_lines(X) + ("l %d %d\n" * (k - 1)) % tuple(seg))
    atomic_write(path, text)
