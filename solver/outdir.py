"""Writing a set of text files into an output directory, all or nothing.

Shared by the command line (``fabricate --out``) and Blender's Export
Fabrication: the directory is checked before any work is done
(:func:`check`), and :func:`write` puts every file in a temporary folder
inside it first, moving them into place only when all were written.
"""
from __future__ import annotations

import os
import shutil
import tempfile

from .errors import InputError


def check(path: str) -> str:
    """The absolute output directory for ``path`` (it may not exist yet, but
    its parent must). InputError (one line) otherwise."""
    out = os.path.abspath(path)
    if os.path.exists(out) and not os.path.isdir(out):
        raise InputError(f"cannot write into {path!r}: it is a file, not a directory")
    parent = os.path.dirname(out)
    if not os.path.isdir(parent):
        raise InputError(f"cannot write into {path!r}: directory {parent!r} does not exist")
    # said now, not after the computation (a read-only folder was only found
    # when the files were written)
    where = out if os.path.isdir(out) else parent
    if not os.access(where, os.W_OK | os.X_OK):
        raise InputError(f"cannot write into {path!r}: permission denied on {where!r} "
                         "(choose a directory you can write to)")
    return out


def write(path: str, texts: dict) -> str:
    """Write ``texts`` ({file name: text}, UTF-8, LF) into the directory
    ``path`` (checked by :func:`check`, created if missing). Returns the
    absolute directory. On failure nothing is left behind (a directory this
    call created is removed again) and InputError names the problem."""
    out = check(path)
    # a folder where a file goes would fail its move half-way through, with
    # the files before it already replaced
    for name in texts:
        if os.path.isdir(os.path.join(out, name)):
            raise InputError(f"cannot write {name!r} into {path!r}: a folder of that name is there; "
                             "rename or remove it, or choose another directory")
    created = not os.path.exists(out)
    tmp = None
    try:
        os.makedirs(out, exist_ok=True)
        tmp = tempfile.mkdtemp(prefix=".fabricate-", dir=out)
        for name, text in texts.items():
            with open(os.path.join(tmp, name), "w", encoding="utf-8", newline="\n") as fh:
                fh.write(text)
        for name in texts:
            os.replace(os.path.join(tmp, name), os.path.join(out, name))
    except OSError as exc:
        if created:
            shutil.rmtree(out, ignore_errors=True)
        raise InputError(f"cannot write into {path!r}: {exc.strerror or exc}") from None
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    return out
