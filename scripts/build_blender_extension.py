#!/usr/bin/env python3
"""Build winded's Blender extension: engines/blender/ plus winded as a bundled wheel, one zip.

    python3 scripts/build_blender_extension.py            # -> dist/winded_effort_face-<version>.zip
    python3 scripts/build_blender_extension.py -o FILE.zip

Install the zip in Blender 4.2+ (Edit > Preferences > Get Extensions > Install from Disk, or
drag it into Blender).  Blender unpacks the wheels a manifest lists (`wheels = [...]`) into its
extensions' site-packages before it enables the add-on (docs/blender.md).

What is bundled: winded's own pure-Python wheel, nothing else.  The bake runs winded's
pipeline (motion -> humanoid -> body -> mechanics -> physiology -> expression -> retarget) and
the keying code, whose only third-party import is numpy (measured: tests/test_blender_addon.py
lists the modules loaded after a bake), and Blender ships numpy (bpy 5.0.1 from PyPI, the tests'
Blender: numpy 1.26.4 on CPython 3.11).  scipy, scikit-learn, pygltflib, matplotlib... are needed only by
commands the add-on does not run, so they are left out (Blender's extension guidelines ask not
to bundle what Blender already has, and scipy alone is 40 MB per platform).

Why the wheel is written here (zipfile, PEP 427) rather than by `pip wheel`: a pure-Python
wheel is a zip of the package plus three metadata files; writing it directly needs no build
backend in the interpreter (setuptools 65 cannot build wheels without the `wheel` package), no
network (`pip wheel` with build isolation fetches setuptools), no build/ and egg-info litter in
the checkout, and gives a byte-identical zip for identical sources (fixed timestamps), which the
tests use as their cache key.  The wheel holds src/winded's Python files only: the preview's
static web files (built by npm, gitignored) are not used inside Blender.
"""
from __future__ import annotations

import argparse
import base64
import hashlib
import io
import re
import sys
import tomllib
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ENGINE = REPO / "engines" / "blender"
EXTENSION_FILES = ("blender_manifest.toml", "__init__.py", "bake.py")
FIXED_TIME = (1980, 1, 1, 0, 0, 0)  # the earliest time a zip can hold: reproducible archives


def _zip_add(z: zipfile.ZipFile, name: str, data: bytes) -> None:
    info = zipfile.ZipInfo(name, FIXED_TIME)
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = 0o644 << 16
    z.writestr(info, data)


def package_files(src: Path = REPO / "src") -> list[Path]:
    """The files of the winded package that go into the wheel, sorted."""
    root = src / "winded"
    files = [p for p in root.rglob("*.py") if "__pycache__" not in p.parts]
    files += [p for p in (root / "data").glob("*") if p.is_file()] if (root / "data").is_dir() else []
    return sorted(files)


def _metadata(project: dict) -> str:
    lines = ["Metadata-Version: 2.1", f"Name: {project['name']}", f"Version: {project['version']}",
             f"Summary: {project.get('description', '')}", f"Requires-Python: {project.get('requires-python', '')}",
             f"License: {project.get('license', {}).get('text', '')}"]
    lines += [f"Requires-Dist: {d}" for d in project.get("dependencies", [])]
    return "\n".join(lines) + "\n"


def winded_wheel(repo: Path = REPO) -> tuple[str, bytes]:
    """(file name, bytes) of winded's pure-Python wheel (py3-none-any) from the checkout."""
    project = tomllib.loads((repo / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    name, version = project["name"], project["version"]
    dist_info = f"{name}-{version}.dist-info"
    entries = [(p.relative_to(repo / "src").as_posix(), p.read_bytes()) for p in package_files(repo / "src")]
    entries.append((f"{dist_info}/METADATA", _metadata(project).encode()))
    entries.append((f"{dist_info}/WHEEL", b"Wheel-Version: 1.0\nGenerator: winded build_blender_extension\n"
                                          b"Root-Is-Purelib: true\nTag: py3-none-any\n"))
    entries.append((f"{dist_info}/top_level.txt", b"winded\n"))
    record = []
    for path, data in entries:
        digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
        record.append(f"{path},sha256={digest},{len(data)}")
    record.append(f"{dist_info}/RECORD,,")
    entries.append((f"{dist_info}/RECORD", ("\n".join(record) + "\n").encode()))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for path, data in entries:
            _zip_add(z, path, data)
    return f"{name}-{version}-py3-none-any.whl", buf.getvalue()


def manifest_with_wheels(text: str, wheel_names: list[str], version: str) -> str:
    """The extension's manifest with its `wheels` list (and a check that its version is winded's)."""
    m = re.search(r'^version\s*=\s*"([^"]+)"', text, re.M)
    if m is None or m.group(1) != version:
        raise SystemExit(f"{ENGINE / 'blender_manifest.toml'}: version {m.group(1) if m else None!r} differs from "
                         f"pyproject.toml's {version!r}; expected the same version")
    if re.search(r"^wheels\s*=", text, re.M):
        raise SystemExit(f"{ENGINE / 'blender_manifest.toml'}: has a wheels line; expected the build to write it")
    listed = ", ".join(f'"./wheels/{w}"' for w in wheel_names)
    line = f"# written by scripts/build_blender_extension.py\nwheels = [{listed}]\n\n"
    table = re.search(r"^\[", text, re.M)  # a top-level key goes before the first [table]
    at = table.start() if table else len(text)
    return text[:at] + line + text[at:]


def build(repo: Path = REPO) -> tuple[str, bytes]:
    """(zip file name, bytes) of the extension."""
    engine = repo / "engines" / "blender"
    version = tomllib.loads((repo / "pyproject.toml").read_text(encoding="utf-8"))["project"]["version"]
    manifest = (engine / "blender_manifest.toml").read_text(encoding="utf-8")
    ext_id = tomllib.loads(manifest)["id"]
    wheel_name, wheel = winded_wheel(repo)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        _zip_add(z, "blender_manifest.toml", manifest_with_wheels(manifest, [wheel_name], version).encode())
        for name in EXTENSION_FILES[1:]:
            _zip_add(z, name, (engine / name).read_bytes())
        _zip_add(z, f"wheels/{wheel_name}", wheel)
    return f"{ext_id}-{version}.zip", buf.getvalue()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--output", type=Path, help="zip to write (default dist/<id>-<version>.zip)")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(REPO / "src"))
    from winded.export.atomic import atomic_write_bytes

    name, data = build()
    out = args.output or REPO / "dist" / name
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out, data)
    print(f"wrote {out} ({len(data) / 1e6:.2f} MB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
