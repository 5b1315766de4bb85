"""Where the Blender test environment (bpy from PyPI, made by `./install.sh --test`) lives.

bpy pins numpy < 2 and CPython 3.11, so it has a virtual environment of its own, by default
outside the checkout (about 1 GB): ${XDG_CACHE_HOME:-~/.cache}/winded/bpy-<version>/.  Looked up
in this order: WINDED_BPY_PYTHON (any interpreter with bpy), .venv-bpy in the checkout
(`./install.sh --test --bpy-dir .venv-bpy`), then the cache folder.  Shared by tests/test_blender.py
and bench/blender_import.py.
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def bpy_version() -> str:
    """The bpy release install.sh installs (its BPY_VERSION line: one place for the number)."""
    m = re.search(r"^BPY_VERSION=(\S+)", (REPO / "install.sh").read_text(encoding="utf-8"), re.M)
    return m.group(1)


def bpy_candidates() -> list[Path]:
    if os.environ.get("WINDED_BPY_PYTHON"):
        return [Path(os.environ["WINDED_BPY_PYTHON"])]
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return [REPO / ".venv-bpy" / "bin" / "python", cache / "winded" / f"bpy-{bpy_version()}" / "bin" / "python"]


def find_bpy_python() -> Path | None:
    """The first candidate that exists, or None."""
    return next((p for p in bpy_candidates() if p.is_file()), None)


# bpy 4.2.0 from PyPI segfaults in its module teardown at interpreter exit once the glTF add-on
# has imported a file (reproduced with a script that only imports a .glb: SIGSEGV after its last
# line); the script's work is done and its JSON written by then, so on Blender < 4.3 the test
# scripts end without the teardown.  Newer bpy exits normally and keeps the normal exit.
EXIT = """
if bpy.app.version < (4, 3, 0):
    import os as _os
    sys.stdout.flush(); sys.stderr.flush()
    _os._exit(0)
"""


def run_in_blender(py: str, tmp_path: Path, body: str, *, env: dict | None = None, timeout: float = 240) -> dict:
    """Run `body` (dedented) in Blender's Python with `bpy, json, sys, runpy` imported and OUT the
    path of a JSON file it writes; returns that JSON.  A failure shows Blender's output."""
    script = tmp_path / "in_blender.py"
    out = tmp_path / "result.json"
    script.write_text("import bpy, json, sys, runpy\nOUT = %r\n" % str(out) + textwrap.dedent(body) + EXIT)
    proc = subprocess.run([py, str(script)], capture_output=True, text=True, timeout=timeout,
                          env=None if env is None else {**os.environ, **env})
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return json.loads(out.read_text())
