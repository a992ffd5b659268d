#!/usr/bin/env python3
"""Fetch the SciPy wheels the extension bundles and list them in the manifest.

Blender ships NumPy but not SciPy, so the extension carries SciPy wheels, one
per (platform, CPython) pair: cp311 for Blender 4.2-5.0 and cp313 for 5.1+.
SciPy 1.15.3 is the one release that works with Blender 4.2's NumPy 1.24 and
with 5.1+'s NumPy 2.3, hence the pin.

    python3 tools/fetch_wheels.py          # linux-x64 only (what CI and the tests need)
    python3 tools/fetch_wheels.py --all    # linux-x64, windows-x64, macos-arm64, macos-x64
    python3 tools/fetch_wheels.py --platform macos-arm64 --platform windows-x64

Wheels already in ``wheels/`` are not downloaded again (so a re-run needs no
network). NumPy is never fetched (``--no-deps``): Blender's own NumPy must win.
Afterwards the ``wheels = [...]`` list of ``blender_manifest.toml`` is rewritten
to exactly the wheels present in ``wheels/``; the rest of the manifest is kept
byte for byte. Standard library only.
"""
from __future__ import annotations

import argparse
import fnmatch
import os
import re
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WHEEL_DIR = os.path.join(ROOT, "wheels")
MANIFEST = os.path.join(ROOT, "blender_manifest.toml")

PACKAGE = "scipy"
VERSION = "1.15.3"
PYTHONS = ("3.11", "3.13")

#: Blender platform -> (pip --platform tag, glob matching the wheel's platform tag).
#: The pip tag is the *oldest* OS the wheel may need; pip accepts wheels for that
#: or older. macOS: 12.0 (arm64) and 10.13 (x86_64) pick SciPy's OpenBLAS builds,
#: not the Accelerate ones that need macOS 14.
PLATFORMS = {
    "linux-x64": ("manylinux_2_17_x86_64", "*manylinux*_x86_64*"),
    "windows-x64": ("win_amd64", "win_amd64"),
    "macos-arm64": ("macosx_12_0_arm64", "macosx_*_arm64"),
    "macos-x64": ("macosx_10_13_x86_64", "macosx_*_x86_64"),
}
DEFAULT_PLATFORMS = ("linux-x64",)

#: Pure-Python wheels bundled for every platform (name, version).
#: threadpoolctl keeps BLAS single-threaded while the solver runs (solver/_blas.py).
PURE = (("threadpoolctl", "3.6.0"),)

# The `wheels = [ ... ]` assignment at the start of a line, over any number of lines.
WHEELS_RE = re.compile(r"^wheels[ \t]*=[ \t]*\[[^\]]*\][ \t]*\n?", re.MULTILINE)


def wheel_tags(filename: str) -> tuple[str, str, str, str]:
    """(distribution, python tag, abi tag, platform tag) of a wheel file name."""
    parts = filename[: -len(".whl")].split("-")
    if len(parts) not in (5, 6):
        raise ValueError(f"not a wheel file name: {filename}")
    return parts[0], parts[-3], parts[-2], parts[-1]


def present(py: str, platform: str) -> str | None:
    """File name of an already downloaded wheel for this Python and platform."""
    cp = "cp" + py.replace(".", "")
    pattern = PLATFORMS[platform][1]
    if not os.path.isdir(WHEEL_DIR):
        return None
    for name in sorted(os.listdir(WHEEL_DIR)):
        if not name.startswith(f"{PACKAGE}-{VERSION}-") or not name.endswith(".whl"):
            continue
        _, pytag, abi, plat = wheel_tags(name)
        if pytag == cp and abi == cp and any(fnmatch.fnmatch(p, pattern) for p in plat.split(".")):
            return name
    return None


def download(py: str, platform: str) -> None:
    cp = "cp" + py.replace(".", "")
    cmd = [
        sys.executable, "-m", "pip", "download",
        f"{PACKAGE}=={VERSION}",
        "--no-deps", "--only-binary=:all:",
        "--python-version", py, "--implementation", "cp", "--abi", cp,
        "--platform", PLATFORMS[platform][0],
        "--dest", WHEEL_DIR,
        "--disable-pip-version-check", "--progress-bar", "off", "--quiet",
    ]
    print("fetch_wheels:", " ".join(cmd[1:]), flush=True)
    subprocess.run(cmd, check=True)
    if present(py, platform) is None:
        raise SystemExit(f"fetch_wheels: pip reported success but no {cp} {platform} wheel is in {WHEEL_DIR}")


def _for_platforms(name: str, platforms) -> bool:
    """Whether wheel ``name`` is pure Python or built for one of ``platforms``."""
    plat = wheel_tags(name)[3]
    if plat == "any":
        return True
    return any(fnmatch.fnmatch(p, PLATFORMS[pl][1]) for pl in platforms for p in plat.split("."))


def manifest_wheels(platforms=None) -> list[str]:
    """Manifest entries for the wheels in wheels/ (NumPy refused) of
    ``platforms`` (default: all present). The tracked manifest lists the
    linux-x64 ones: after `make release` fetched every platform's wheels,
    `make wheels` lists only those again, so a release leaves no change to
    commit."""
    if not os.path.isdir(WHEEL_DIR):
        return []
    names = sorted(n for n in os.listdir(WHEEL_DIR) if n.endswith(".whl"))
    for n in names:
        if wheel_tags(n)[0].lower() == "numpy":
            raise SystemExit(
                f"fetch_wheels: {os.path.join('wheels', n)} must not be bundled: Blender ships NumPy "
                "and a bundled one would replace it. Delete it."
            )
    if platforms is not None:
        names = [n for n in names if _for_platforms(n, platforms)]
    return [f"./wheels/{n}" for n in names]


def render_wheels(entries: list[str]) -> str:
    if not entries:
        return "wheels = []\n"
    return "wheels = [\n" + "".join(f'  "{e}",\n' for e in entries) + "]\n"


def rewrite_manifest(entries: list[str]) -> bool:
    """Replace the wheels list in the manifest; return True if the file changed."""
    with open(MANIFEST, encoding="utf-8") as fh:
        text = fh.read()
    new_block = render_wheels(entries)
    matches = list(WHEELS_RE.finditer(text))
    if len(matches) > 1:
        raise SystemExit(f"fetch_wheels: {MANIFEST} has {len(matches)} 'wheels = [...]' lists; keep one")
    if matches:
        m = matches[0]
        new_text = text[: m.start()] + new_block + text[m.end():]
    else:
        # No list yet: put it before the first [table], where top-level keys must be.
        t = re.search(r"^\[", text, re.MULTILINE)
        at = t.start() if t else len(text)
        new_text = text[:at] + new_block + ("\n" if t else "") + text[at:]
    if new_text == text:
        return False
    with open(MANIFEST, "w", encoding="utf-8") as fh:
        fh.write(new_text)
    return True


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--all", action="store_true", help="all release platforms: " + ", ".join(PLATFORMS))
    ap.add_argument("--platform", action="append", choices=sorted(PLATFORMS), default=[],
                    help="a Blender platform to fetch (repeatable); default linux-x64")
    ap.add_argument("--python", action="append", choices=PYTHONS, default=[],
                    help="a CPython version to fetch (repeatable); default both 3.11 and 3.13")
    ap.add_argument("--no-manifest", action="store_true", help="only download; leave the manifest alone")
    args = ap.parse_args(argv)

    platforms = list(PLATFORMS) if args.all else (args.platform or list(DEFAULT_PLATFORMS))
    pythons = args.python or list(PYTHONS)
    os.makedirs(WHEEL_DIR, exist_ok=True)

    for platform in platforms:
        for py in pythons:
            name = present(py, platform)
            if name:
                print(f"fetch_wheels: have {name}")
            else:
                download(py, platform)

    for name, version in PURE:
        have = os.path.isdir(WHEEL_DIR) and any(
            f.startswith(f"{name}-{version}-") and f.endswith("-none-any.whl") for f in os.listdir(WHEEL_DIR))
        if have:
            print(f"fetch_wheels: have {name} {version}")
            continue
        cmd = [sys.executable, "-m", "pip", "download", f"{name}=={version}", "--no-deps",
               "--only-binary=:all:", "--dest", WHEEL_DIR, "--disable-pip-version-check",
               "--progress-bar", "off", "--quiet"]
        print("fetch_wheels:", " ".join(cmd[1:]), flush=True)
        subprocess.run(cmd, check=True)

    if not args.no_manifest:
        entries = manifest_wheels(platforms)
        changed = rewrite_manifest(entries)
        print(f"fetch_wheels: manifest lists {len(entries)} wheel(s)" + (" (updated)" if changed else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
