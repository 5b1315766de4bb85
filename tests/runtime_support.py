"""Build libwinded (runtime/) for the tests: one CMake build per session into a temporary
directory keyed by the sources' hash (so an edited source is never tested against a stale
build), whatever was built in runtime/build."""
from __future__ import annotations

import functools
import hashlib
import re
import tempfile
from pathlib import Path

from winded import native


def source_hash() -> str:
    """Hash of the runtime's sources and of where they are: CMake refuses a build folder
    configured from another checkout, so two checkouts (a CI clone, a worktree) never share one."""
    h = hashlib.sha256(str(native.RUNTIME_DIR.resolve()).encode())
    for p in sorted(native.RUNTIME_DIR.rglob("*")):
        if p.is_file() and "build" not in p.relative_to(native.RUNTIME_DIR).parts[:1] and p.suffix != ".wasm":
            h.update(str(p.relative_to(native.RUNTIME_DIR)).encode())
            h.update(p.read_bytes())
    return h.hexdigest()[:16]


def build_dir(kind: str = "release") -> Path:
    return Path(tempfile.gettempdir()) / f"winded-runtime-{kind}-{source_hash()}"


@functools.lru_cache(maxsize=None)
def built(kind: str = "release", extra: tuple = (), targets: tuple = ()) -> Path:
    """The build directory of a configured and built runtime (CMake), built once per session
    (only `targets` when given)."""
    d = build_dir(kind)
    native.build(d, build_type="Release" if kind == "release" else "RelWithDebInfo" if kind == "fuzz" else "Debug",
                 extra=extra, targets=targets)
    return d


@functools.lru_cache(maxsize=None)
def library():
    """The ctypes library of the session's build, installed as winded.native's library."""
    return native.use(built() / native.LIB_NAME)


@functools.lru_cache(maxsize=None)
def native_launcher() -> Path:
    """The native `winded` command (runtime/launcher/, winded.native_launcher) built for this
    interpreter and checkout, once per session, named `winded` as installed."""
    from winded import native_launcher as NL

    return NL.build(Path(tempfile.mkdtemp(prefix="winded-launcher-")) / "winded")


def c_declarations(text: str | None = None) -> dict:
    """{function: (return type, [argument declarations])} of winded.h's WINDED_API functions
    (`text`: a header's text, winded.h by default), comments left out: the one reading of the
    header that the portability and binding tests compare the DLL's exports and C# against."""
    if text is None:
        text = (native.RUNTIME_DIR / "include" / "winded.h").read_text()
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    out = {}
    for m in re.finditer(r"WINDED_API\s+([\w\s\*]+?)\b(winded_\w+)\s*\(([^)]*)\)", text):
        args = m.group(3).strip()
        out[m.group(2)] = (m.group(1).strip(), [] if args in ("", "void") else [a.strip() for a in args.split(",")])
    return out
