"""Start-up cost of the `winded` command, side by side in one run (issues 19 and 11).

    python bench/cli_startup.py [--clip CLIP.bvh] [--repeat 7] [--callgrind]

Rows:
- `python -c pass` (bare interpreter, with this machine's site packages) against
  `winded --help` (as `python -m winded --help`): goal <= 4x;
- `winded animate CLIP --format csv` in a new process (cold: interpreter, imports, work) against
  the same call in a process that has already run it once (warm: `winded.cli.main([...])`
  again): goal <= 1.5x, on a ~9 s clip (default 006_10, 9.3 s at 60 fps);
- the same cold call with a resident server running (`winded server start`, in a private
  runtime directory of this run): the launcher's process (interpreter, winded.launcher, the
  socket) plus the server's child that does the work; the child's CPU time is the server's
  account of it (os.wait4 of the child, `children_cpu_s` of its status), so the CPU column is
  everything both processes spent;
- the same with the native launcher (runtime/launcher/, built here by winded.native_launcher
  as install.sh builds it): its process (os.wait4) plus the server's child; and its
  instructions (callgrind of the launcher's process; the child runs in the server);
then `-X importtime`'s top entries of the cold animate (what start-up is spent on).

The children run with bytecode cached (as in an installed copy; see _env) after one untimed
run.  Times are the best of --repeat runs, in CPU seconds (user + system of the child, or of this
process for the warm call) and wall-clock seconds: on a shared machine the wall clock mostly
measures the other processes; goals are judged on CPU time.  --callgrind also counts
instructions (valgrind), which do not depend on the machine's load (slow: a few minutes).
Never exits non-zero for a missed goal: it prints MET / NOT MET with the conditions.
"""
from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from conditions import callgrind_argv, callgrind_instructions, load_line, machine_line, verdict  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
MOCAP = REPO.parent / "shared" / "data" / "mocap"
GOAL_HELP = 4.0
GOAL_ANIMATE = 1.5


PYCACHE = Path(tempfile.mkdtemp(prefix="winded-startup-pyc-"))


def _env() -> dict:
    """The children's environment: this checkout first, and bytecode cached as an installed
    package has it (pip compiles it at install).  A PYTHONDONTWRITEBYTECODE in the caller's
    environment would make every child compile winded's modules again (about 0.1 s of CPU)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO / "src") + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPYCACHEPREFIX"] = str(PYCACHE)
    return env


def child_times(argv: list[str], repeat: int) -> tuple[float, float]:
    """Best (CPU s, wall s) of `repeat` runs of a child process."""
    best_cpu = best_wall = float("inf")
    for _ in range(repeat):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        r = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=_env())
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if r.returncode != 0:
            raise SystemExit(f"{' '.join(argv)} failed: {r.stderr.decode()[-400:]}")
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        best_cpu, best_wall = min(best_cpu, cpu), min(best_wall, wall)
    return best_cpu, best_wall


def warm_times(args: list[str], repeat: int) -> tuple[float, float]:
    """Best (CPU s, wall s) of `winded.cli.main(args)` in this process, after one call to warm up."""
    sys.path.insert(0, str(REPO / "src"))
    from winded.cli import main

    def call():
        try:
            main(args)
        except SystemExit as e:
            if e.code:
                raise
    devnull = open(os.devnull, "w")
    best_cpu = best_wall = float("inf")
    for i in range(repeat + 1):  # the first call warms the process up (not timed)
        old = sys.stdout, sys.stderr
        sys.stdout = sys.stderr = devnull  # as the children's, thrown away
        try:
            c0, t0 = time.process_time(), time.perf_counter()
            call()
            cpu, wall = time.process_time() - c0, time.perf_counter() - t0
        finally:
            sys.stdout, sys.stderr = old
        if not i:
            continue
        best_cpu, best_wall = min(best_cpu, cpu), min(best_wall, wall)
    return best_cpu, best_wall


@contextmanager
def server_running():
    """A server of this checkout in a private runtime directory: the children's environment
    pointing at it (XDG_RUNTIME_DIR), also set in this process to read the server's status."""
    env = _env()
    env["XDG_RUNTIME_DIR"] = tempfile.mkdtemp(prefix="wdb")  # short: a socket path has 108 bytes
    os.chmod(env["XDG_RUNTIME_DIR"], 0o700)
    old = os.environ.get("XDG_RUNTIME_DIR")
    os.environ["XDG_RUNTIME_DIR"] = env["XDG_RUNTIME_DIR"]
    r = subprocess.run([sys.executable, "-m", "winded", "server", "start"], env=env, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"winded server start failed: {r.stderr[-400:]}")
    try:
        yield env
    finally:
        subprocess.run([sys.executable, "-m", "winded", "server", "stop"], env=env, capture_output=True)
        if old is None:
            os.environ.pop("XDG_RUNTIME_DIR", None)
        else:
            os.environ["XDG_RUNTIME_DIR"] = old


def run_wait4(argv: list[str], env: dict) -> tuple[float, float]:
    """(CPU s, wall s) of one run of the process `argv` (its own rusage, os.wait4)."""
    with tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        p = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=err, env=env)
        _, status, usage = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t0
        p.returncode = os.waitstatus_to_exitcode(status)
        if p.returncode != 0:
            err.seek(0)
            raise SystemExit(f"{' '.join(argv)} failed: {err.read().decode()[-400:]}")
    return usage.ru_utime + usage.ru_stime, wall


def served_times(argvs: dict[str, list[str]], repeat: int) -> dict[str, tuple[tuple[float, float], tuple[float, float]]]:
    """For each launcher's argv (run in turn, `repeat` rounds) with a server running: best (CPU s,
    wall s) counting the launcher's process and the server's child; and the launcher's process
    alone (CPU s, wall s) of that run."""
    sys.path.insert(0, str(REPO / "src"))
    from winded import launcher

    def child_cpu_s() -> float:
        return launcher.request("status")["status"]["children_cpu_s"]

    best = {name: (float("inf"), float("inf")) for name in argvs}
    alone = dict(best)
    with server_running() as env:
        served0 = launcher.request("status")["status"]["served"]
        for i in range(repeat + 1):  # the first, untimed: the server's first fork
            for name, argv in argvs.items():
                c0 = child_cpu_s()
                mine, wall = run_wait4(argv, env)
                total = mine + child_cpu_s() - c0
                if i and total < best[name][0]:
                    best[name], alone[name] = (total, min(best[name][1], wall)), (mine, wall)
                elif i:
                    best[name] = (best[name][0], min(best[name][1], wall))
        if launcher.request("status")["status"]["served"] != served0 + (repeat + 1) * len(argvs):
            raise SystemExit("the server did not run every call (a launcher fell back to its own process)")
    return {name: (best[name], alone[name]) for name in argvs}


def build_native_launcher() -> Path | None:
    """The native launcher, built as install.sh builds it (None without a C compiler)."""
    sys.path.insert(0, str(REPO / "src"))
    from winded import native_launcher

    try:
        return native_launcher.build(Path(tempfile.mkdtemp(prefix="winded-startup-native-")) / "winded")
    except RuntimeError as e:
        print(f"native launcher: not built ({e})")
        return None


def importtime_top(argv: list[str], n: int = 12) -> list[tuple[int, int, str]]:
    r = subprocess.run([sys.executable, "-X", "importtime", *argv], stdout=subprocess.DEVNULL,
                       stderr=subprocess.PIPE, text=True, env=_env())
    rows = []
    for line in r.stderr.splitlines():
        if line.startswith("import time:") and "|" in line:
            parts = line[len("import time:"):].split("|")
            try:
                rows.append((int(parts[0]), int(parts[1]), parts[2].rstrip()))
            except ValueError:
                continue
    top_level = [row for row in rows if not row[2].startswith("  ")]
    return sorted(top_level, key=lambda r: -r[1])[:n]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clip", type=Path, default=MOCAP / "cmu_iclone" / "006_10.bvh")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--callgrind", action="store_true", help="also count instructions under valgrind (minutes)")
    args = ap.parse_args(argv)
    print(machine_line())
    out = Path(tempfile.mkdtemp(prefix="winded-startup-"))
    py = sys.executable
    anim = ["animate", str(args.clip), "--format", "csv", "-o", str(out / "cold")]
    anim_warm = ["animate", str(args.clip), "--format", "csv", "-o", str(out / "warm")]

    child_times([py, "-m", "winded", *anim], 1)  # compiles the bytecode into PYCACHE (not timed)
    child_times([py, "-m", "winded", "--help"], 1)
    bare = child_times([py, "-c", "pass"], args.repeat)
    bare_numpy = child_times([py, "-c", "import numpy"], args.repeat)
    helps = child_times([py, "-m", "winded", "--help"], args.repeat)
    version = child_times([py, "-m", "winded", "--version"], args.repeat)
    bare_nosite = child_times([py, "-S", "-c", "pass"], args.repeat)
    cold = child_times([py, "-m", "winded", *anim], max(3, args.repeat // 2))
    warm = warm_times(anim_warm, max(3, args.repeat // 2))
    native = build_native_launcher()
    argvs = {"python": [py, "-m", "winded", *anim]}
    if native is not None:
        argvs["native"] = [str(native), *anim]
    by_launcher = served_times(argvs, max(3, args.repeat // 2))
    served, launcher_only = by_launcher["python"]
    no_row = ((float("nan"), float("nan")), (float("nan"), float("nan")))
    served_native, native_only = by_launcher.get("native", no_row)

    print(f"clip: {args.clip} ({args.clip.stat().st_size / 1e6:.2f} MB)")
    print(f"{'command':44s} {'CPU s':>7s} {'wall s':>7s}")
    for name, (c, w) in [("python -c pass", bare), ("python -S -c pass (no site, no .pth files)", bare_nosite),
                         ("python -c 'import numpy'", bare_numpy), ("winded --help", helps), ("winded --version", version),
                         ("winded animate CLIP --format csv (cold)", cold),
                         ("  cold, with a server running", served),
                         ("    of which the launcher's process", launcher_only),
                         ("  cold, with a server, native launcher", served_native),
                         ("    of which the launcher's process", native_only),
                         ("  the same call in a warm process", warm)]:
        print(f"{name:44s} {c:7.3f} {w:7.3f}")
    r_help, r_anim = helps[0] / bare[0], cold[0] / warm[0]
    print(f"winded --help / python -c pass: {r_help:.2f}x CPU ({helps[1] / bare[1]:.2f}x wall); goal <= {GOAL_HELP:g}x: "
          f"{verdict(r_help <= GOAL_HELP)}")
    print(f"winded --help: {helps[0]:.3f} s CPU; goal (issue 11) < 0.3 s on an idle machine: {verdict(helps[0] < 0.3)}")
    print(f"animate cold / warm: {r_anim:.2f}x CPU ({cold[1] / warm[1]:.2f}x wall); goal <= {GOAL_ANIMATE:g}x: "
          f"{verdict(r_anim <= GOAL_ANIMATE)}")
    r_served = served[0] / warm[0]
    print(f"animate cold with a server / warm: {r_served:.2f}x CPU ({served[1] / warm[1]:.2f}x wall); goal <= "
          f"{GOAL_ANIMATE:g}x: {verdict(r_served <= GOAL_ANIMATE)} (CPU), {verdict(served[1] / warm[1] <= GOAL_ANIMATE)} (wall)")
    print(f"  of it: the launcher's process {launcher_only[0]:.3f} s CPU (python -c pass {bare[0]:.3f} s of it; "
          f"python -S -c pass {bare_nosite[0]:.3f} s: the rest of a bare start is site-packages' .pth files), the "
          f"server's child {served[0] - launcher_only[0]:.3f} s")
    if native is not None:
        r_native = served_native[0] / warm[0]
        print(f"animate cold with a server, native launcher / warm: {r_native:.2f}x CPU "
              f"({served_native[1] / warm[1]:.2f}x wall); goal <= {GOAL_ANIMATE:g}x: {verdict(r_native <= GOAL_ANIMATE)} "
              f"(CPU), {verdict(served_native[1] / warm[1] <= GOAL_ANIMATE)} (wall)")
        print(f"  of it: the native launcher's process {native_only[0]:.4f} s CPU, the server's child "
              f"{served_native[0] - native_only[0]:.3f} s")
        with server_running() as senv:
            ir_native = callgrind_argv([str(native), *anim], env=senv)
        print("  instructions (callgrind) of the native launcher's process: "
              + (f"{ir_native / 1e3:.0f} k" if ir_native else "valgrind unavailable or failed"))
    floor = (bare_numpy[0] + warm[0]) / warm[0]
    print(f"  of the cold call: interpreter + numpy {bare_numpy[0]:.3f} s, winded's imports and first calls "
          f"{cold[0] - bare_numpy[0] - warm[0]:.3f} s, the work {warm[0]:.3f} s; the interpreter and numpy "
          f"alone make {floor:.2f}x")

    if args.callgrind:
        env = _env()
        ir_bare = callgrind_instructions("pass", env=env)
        ir_help = callgrind_instructions(
            "import sys; sys.argv=['winded','--help']\nfrom winded.cli import main\ntry: main()\nexcept SystemExit: pass",
            env=env)
        cold_code = f"from winded.cli import main\ntry: main({anim!r})\nexcept SystemExit: pass"
        warm1 = f"from winded.cli import main\ntry: main({anim_warm!r})\nexcept SystemExit: pass"
        ir_cold = callgrind_instructions(cold_code, env=env)
        ir_w1 = callgrind_instructions(warm1, env=env)
        ir_w2 = callgrind_instructions(warm1 + f"\ntry: main({anim_warm!r})\nexcept SystemExit: pass", env=env)
        with server_running() as senv:
            launch = (f"import sys; sys.argv = ['winded'] + {anim!r}\nfrom winded.launcher import main\n"
                      "try: main()\nexcept SystemExit: pass")
            ir_launch = callgrind_instructions(launch, env=senv)
        if None in (ir_bare, ir_help, ir_cold, ir_w1, ir_w2, ir_launch):
            print("instructions: valgrind unavailable or failed")
        else:
            ir_warm = ir_w2 - ir_w1
            print(f"instructions (callgrind): python -c pass {ir_bare / 1e6:.0f} M, winded --help {ir_help / 1e6:.0f} M "
                  f"({ir_help / ir_bare:.2f}x); animate cold {ir_cold / 1e6:.0f} M, warm call {ir_warm / 1e6:.0f} M "
                  f"({ir_cold / ir_warm:.2f}x); with a server: the launcher's process {ir_launch / 1e6:.0f} M, + the "
                  f"child's work taken as the warm call's = {(ir_launch + ir_warm) / 1e6:.0f} M "
                  f"({(ir_launch + ir_warm) / ir_warm:.2f}x, an estimate: the forked child itself is not counted, "
                  f"valgrind does not follow the server's fork here, and its copy-on-write page faults are the "
                  f"kernel's, which callgrind never counts; goal <= {GOAL_ANIMATE:g}x: "
                  f"{verdict((ir_launch + ir_warm) / ir_warm <= GOAL_ANIMATE)} by this count)")
    else:
        print("instructions (callgrind): not counted (--callgrind, a few minutes)")

    print("-X importtime of the cold animate, top-level imports by cumulative time (us):")
    for self_us, cum_us, name in importtime_top(["-m", "winded", *anim]):
        print(f"  {cum_us:9d} {self_us:9d}  {name.strip()}")
    print(load_line())
    return 0


if __name__ == "__main__":
    sys.exit(main())
