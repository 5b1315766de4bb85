"""Build and install the native `winded` command (runtime/launcher/winded_launcher.c).

    python -m winded.native_launcher build OUT        # the program at OUT
    python -m winded.native_launcher install BIN      # build, check, then replace BIN atomically

The C program is winded.launcher's side of the resident server's protocol without an
interpreter's start (docs/server.md, "The native launcher"): it hands a call to the server, and
when the server does not take it, execs this interpreter with FALLBACK_CODE, which runs
winded.launcher.main as the console script would (same sys.argv, sys.path[0], program name).

Its constants come from winded.launcher, written into winded_launcher_config.h at build time
(config_header): the server's key of *this* interpreter and checkout (a launcher is built for
one environment: install.sh builds it with .venv's python), the socket's name, the interpreter
to exec, the runtime directory's rule, the limits, the forwarded signals, the WINDED_SERVER
values that mean off.  A launcher built before winded's version, checkout or interpreter changed
finds no socket of its key and runs the Python entry (which then uses the server): slower, never
wrong; install.sh builds it again.

A plain compiler call, not the runtime's CMake build: one source file, and a native launcher
wherever there is a C compiler (CMake is needed only for libwinded).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from winded import launcher as L

SOURCE = Path(__file__).resolve().parents[2] / "runtime" / "launcher" / "winded_launcher.c"
CFLAGS = ("-std=c11", "-O2", "-Wall", "-Wextra")

# What the C program execs when the server does not take a call: `python -c FALLBACK_CODE TRIED
# ARGV0 ARGS...`.  It makes sys.argv what a console script has (argv[0] the path the kernel ran),
# sys.path[0] the script's directory (a script's, realpath'd; none with PYTHONSAFEPATH), and
# runs winded.launcher.main; TRIED "1": the server was tried already (do not ask it again).
FALLBACK_CODE = ("import os, sys\n"
                 "tried = sys.argv[1] == '1'\n"
                 "del sys.argv[:2]\n"
                 "if not sys.flags.safe_path:\n"
                 "    sys.path[0] = os.path.dirname(os.path.realpath(sys.argv[0]))\n"
                 "from winded.launcher import main\n"
                 "sys.exit(main(server_tried=tried))\n")

_PLAIN = frozenset(b"abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789 ._-/:,()[]{}+=@'<>!#$%&*;^|~")


def c_string(text: str) -> str:
    """A C string literal of text's UTF-8 bytes (octal escapes: no trigraph, no hex run-on)."""
    return '"' + "".join(chr(b) if b in _PLAIN else f"\\{b:03o}" for b in text.encode("utf-8", "surrogateescape")) + '"'


def config_header() -> str:
    """winded_launcher_config.h for this interpreter and checkout, from winded.launcher's constants."""
    key = L.server_key()
    name = os.path.basename(L.socket_path("/", key))
    lines = [
        "/* Written by winded.native_launcher.config_header from winded.launcher: do not edit. */",
        f"#define WL_KEY_LITERAL {c_string(repr(key))}",
        f"#define WL_SOCKET_NAME {c_string(name)}",
        f"#define WL_PYTHON {c_string(sys.executable)}",
        f"#define WL_FALLBACK_CODE {c_string(FALLBACK_CODE)}",
        f"#define WL_RUNTIME_SUBDIR {c_string(L.RUNTIME_SUBDIR)}",
        f"#define WL_TMP_RUNTIME_PREFIX {c_string(L.TMP_RUNTIME_PREFIX)}",
        f"#define WL_SUN_PATH_MAX {L.SUN_PATH_MAX}",
        f"#define WL_MAX_MESSAGE_BYTES {L.MAX_MESSAGE_BYTES}u",
        f"#define WL_TIMEOUT_S {int(L.TIMEOUT_S)}",
        "#define WL_FORWARDED {" + ", ".join(L.FORWARDED) + "}",  # <signal.h>'s names, as Python's
        "#define WL_OFF_MODES {" + ", ".join(c_string(m) for m in L.OFF_MODES) + "}",
    ]
    return "\n".join(lines) + "\n"


def compiler() -> str | None:
    """$CC, else cc, gcc or clang on the PATH."""
    if os.environ.get("CC"):
        return os.environ["CC"]
    for name in ("cc", "gcc", "clang"):
        if shutil.which(name):
            return name
    return None


def build(out, *, cc: str | None = None, flags=()) -> Path:
    """Compile the launcher to `out` (flags added after CFLAGS, e.g. sanitizers).  Raises
    RuntimeError with the compiler's last lines when it fails or there is none."""
    cc = cc or compiler()
    if cc is None:
        raise RuntimeError("no C compiler (cc, gcc or clang; or set CC)")
    out = Path(out)
    with tempfile.TemporaryDirectory(prefix="winded-launcher-") as d:
        (Path(d) / "winded_launcher_config.h").write_text(config_header())
        r = subprocess.run([cc, *CFLAGS, *flags, f"-I{d}", str(SOURCE), "-o", str(out)],
                           capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"{cc} failed: " + " ".join((r.stderr or r.stdout).strip().splitlines()[-3:]))
    return out


def install(target) -> Path:
    """Build next to `target`, check that it runs (`--version` through the Python entry), and
    move it over `target` (atomic: a command started meanwhile runs the old or the new one)."""
    target = Path(target)
    tmp = target.with_name(f".{target.name}.native-{os.getpid()}")
    try:
        build(tmp)
        env = dict(os.environ, WINDED_SERVER="off")
        r = subprocess.run([str(tmp), "--version"], capture_output=True, text=True, env=env, timeout=600)
        if r.returncode != 0 or not r.stdout.strip():
            raise RuntimeError(f"the built launcher failed its check (`--version` exit {r.returncode}: "
                               f"{(r.stderr or r.stdout).strip()[-200:]})")
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)
    return target


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2 or args[0] not in ("build", "install"):
        sys.stderr.write("usage: python -m winded.native_launcher build OUT | install BIN\n")
        return 2
    try:
        (build if args[0] == "build" else install)(args[1])
    except (RuntimeError, OSError, subprocess.TimeoutExpired) as e:
        sys.stderr.write(f"winded.native_launcher: {e}\n")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
