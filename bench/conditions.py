"""What every bench prints beside its figures: the machine (cores, CPU model), the load average
before and after, MET / NOT MET per goal (a bench never exits non-zero because a noisy machine
missed a goal), and instruction counts under valgrind's callgrind where a ratio is claimed:
instructions do not depend on the other processes of a shared machine, CPU time does.

    from conditions import machine_line, load_line, verdict, best_of, callgrind_instructions, callgrind_argv
"""
from __future__ import annotations

import gc
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_LOAD0 = os.getloadavg()


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_line() -> str:
    return (f"machine: {os.cpu_count()} cores, {cpu_model()}; Python {platform.python_version()}, "
            f"{platform.system()} {platform.release()}")


def load_line() -> str:
    now = os.getloadavg()
    return (f"load average (1/5/15 min): {_LOAD0[0]:.2f}/{_LOAD0[1]:.2f}/{_LOAD0[2]:.2f} at start, "
            f"{now[0]:.2f}/{now[1]:.2f}/{now[2]:.2f} at end, on {os.cpu_count()} cores")


def verdict(ok: bool) -> str:
    return "MET" if ok else "NOT MET"


def best_of(fn, repeat: int = 3, *, clock=time.process_time, collect: bool = False,
            gc_while_timing: bool = True):
    """(best time, the last call's result) of `repeat` calls of fn.  clock: CPU seconds of this
    process by default (on a shared machine the wall clock mostly measures the other processes).
    collect: a full garbage collection before each call; gc_while_timing False: the collector
    off while timing (as `timeit` does)."""
    best, out = float("inf"), None
    for _ in range(repeat):
        if collect:
            gc.collect()
        if not gc_while_timing:
            gc.disable()
        try:
            t0 = clock()
            out = fn()
            best = min(best, clock() - t0)
        finally:
            gc.enable()
    return best, out


def callgrind_instructions(code: str, *, env: dict | None = None, timeout_s: float = 1800) -> int | None:
    """Instructions executed by `python -c code` under callgrind (Ir), or None when valgrind is
    missing or fails.  Subtract the count of a run that only does the imports to get the work's."""
    return callgrind_argv([sys.executable, "-c", code], env=env, timeout_s=timeout_s)


def callgrind_argv(argv: list[str], *, env: dict | None = None, timeout_s: float = 1800) -> int | None:
    """Instructions executed by the process `argv` under callgrind (Ir; not its children), or
    None when valgrind is missing or the process fails."""
    if shutil.which("valgrind") is None:
        return None
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "callgrind.out"
        r = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", *argv],
                           capture_output=True, text=True, timeout=timeout_s, env=env)
        if r.returncode != 0 or not out.exists():
            return None
        for line in out.read_text().splitlines():
            if line.startswith("summary:") or line.startswith("totals:"):
                return int(line.split()[1])
    return None


def run(main) -> None:
    """Run a bench's main() between the machine line and the load line; exit 0 whatever the
    goals (main() prints MET / NOT MET)."""
    print(machine_line())
    try:
        main()
    finally:
        print(load_line())
