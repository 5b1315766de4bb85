"""libwinded (runtime/) against the Python reference on the same frames, in one run.

    python3 bench/runtime.py [--frames 300] [--crowd 1,100,10000,100000] [--no-float32] [--no-offline]

Prints, on a shared clip's world poses at 60 fps (looped; each crowd member at its own point):
- callgrind instructions per character-frame (load-independent) inside the library's push
  calls: the library for one character and per member of a crowd of 64 (lanes of 8; the poses
  in the host's order and transposed), the double and the float32 build, and the Python
  `StreamingPipeline` per frame, side by side;
- the estimated floating-point work per character-frame;
- where a crowd member's instructions go, by stage (callgrind's counts by function);
- times: Python `StreamingPipeline.push_world` per frame, the library per frame (one
  character), the crowd handle for N = 1, 100, 10,000, 100,000 members, the poses in the host's
  order and transposed (`winded_crowd_push_world_soa`), both builds: character-frames per second
  and us per character-frame, as the thread's CPU time (the per-core figure: on a shared
  machine the wall time also counts other processes' turns) and as wall time; memory per character;
- `winded crowd`'s offline Python path (animate_crowd, vectorized over members) on the same
  clip, character-frames per second, for the comparison in docs/runtime.md;
- the load average before and after.  Goals: <= 1 us per character-frame for one character,
  >= 2 M character-frames/s per core for a crowd.  Conformance is not measured here:
  tests/test_runtime_conformance.py, tests/test_runtime_crowd.py.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from conditions import callgrind_instructions, load_line, machine_line, verdict  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
CLIP = REPO.parent / "shared" / "data" / "mocap" / "cmu_iclone" / "002_03.bvh"


def flops_per_frame(segments: int, ticks_per_frame: float) -> dict:
    """Floating-point operations of one character-frame, counted from the code (wd_body.c,
    wd_core.c): per mechanics tick and segment 7 channels x (resample 3 + biquad 8), the
    quaternion normalisation 12, velocities 6, relative rotation 28, rotation angle ~20 (a
    series), energies 14, power 9; per frame and segment the segment state ~45 and the glitch
    check 9; per frame ~120 for physiology, ~150 for rules, filters and events, 60 for ARKit.
    libm calls (exp, log, cos: ~20-60 instructions each) are counted as one."""
    per_tick = segments * (7 * 11 + 12 + 6 + 28 + 21 + 14 + 9)
    per_frame = segments * (45 + 9) + 120 + 150 + 60
    return {"per_tick": per_tick, "per_frame_fixed": per_frame, "total": per_frame + ticks_per_frame * per_tick}


# the library's push calls only (the bench's own copying of the clip's frames is not counted)
TOGGLE = "--toggle-collect=winded_crowd_push_world*"
# where a crowd member's instructions go: callgrind's inclusive counts of these functions (none
# of a stage's functions calls another of them), by their names in the source: gcc's copies
# (prepare_world.part.0, events_train.constprop.1, the .avx2 clones) count as the function
STAGES = {"mechanics (segment state, glitch tests, 120 Hz ticks)": ("wd_mech_push", "wd_mech_push_soa"),
          "face (rules, Hampel, events)": ("wd_expression_push_lanes",),
          "physiology (heart, VO2, breathing)": ("wd_heart_step_lanes", "wd_phys_frame_lanes"),
          "ARKit": ("wd_to_arkit", "wd_arkit_lanes")}
# ... and the instructions on the source lines of these functions, wherever gcc put them (inlined
# or not; the frame checks' functions call one another, and the crowd's block check calls
# all_finite outside prepare_world); needs the build's line tables (-g)
STAGES_LINES = {"frame checks": ("prepare_world", "all_finite", "all_finite_pair", "sum16", "sum16_finite", "finite_rows",
                                  "check_time")}
GCC_SUFFIX = re.compile(r"\.(?:part|constprop|isra|cold|avx2|default|lto_priv|resolver)(?:\.\d+)?")


def by_function(out: Path, inclusive: bool) -> dict:
    """callgrind_annotate's counts by function name as in the source (gcc's suffixes dropped,
    each function's copies summed)."""
    # run away from the sources: callgrind_annotate spells paths under its working directory
    # relative, and then splits a function's entry in two (counting the inlined headers' lines
    # only in the absolute one)
    r = subprocess.run(["callgrind_annotate", f"--inclusive={'yes' if inclusive else 'no'}", "--threshold=100",
                        str(out)], capture_output=True, text=True, cwd=out.parent)
    # "12,345 ( 1.2%)  file:function [object]": one such line per function (gcc's copies, e.g. the
    # .avx2 clones, are functions of their own), its whole inclusive cost; with line tables the
    # same function also appears without [object] once per header its inlined helpers came
    # from: parts of the first line, not counted
    by_fn = {}
    for ln in r.stdout.splitlines():
        m = re.match(r"\s*([\d,]+)\s+\(\s*[\d.]+%\)\s+(\S+)\s+\[", ln)
        if m and ":" in m.group(2):
            fn = GCC_SUFFIX.sub("", m.group(2).rsplit(":", 1)[1])
            by_fn[fn] = by_fn.get(fn, 0) + int(m.group(1).replace(",", ""))
    return by_fn


def by_line(out: Path) -> dict:
    """callgrind_annotate's own counts by source line: {(file name, line): instructions}."""
    r = subprocess.run(["callgrind_annotate", "--auto=yes", "--show-percs=no", "--threshold=100", str(out)],
                       capture_output=True, text=True, cwd=out.parent)
    counts, name, line = {}, None, None
    for ln in r.stdout.splitlines():
        if ln.startswith("-- Auto-annotated source: "):
            name, line = Path(ln.split(": ", 1)[1].strip()).name, None
        elif m := re.match(r"-- line (\d+) -", ln):
            line = int(m.group(1))
        elif ln.startswith("--"):
            line = None
        elif name and line is not None and "=>" not in ln:  # "  12,345  source text"; "=>" lines are calls
            m = re.match(r"\s*([\d,]+|\.)\s", ln)
            if m:
                if m.group(1) != ".":
                    counts[(name, line)] = counts.get((name, line), 0) + int(m.group(1).replace(",", ""))
                line += 1
    return counts


def source_lines(fn: str) -> tuple[str, range] | None:
    """The file and line range of a C function's definition in runtime/src (its signature to its
    closing brace)."""
    for src in sorted((REPO / "runtime" / "src").glob("*.c")):
        text = src.read_text().splitlines()
        for i, ln in enumerate(text):
            if re.match(rf"[A-Za-z_].*\b{fn}\(", ln) and not ln.rstrip().endswith(";"):
                end = next(j for j in range(i, len(text)) if text[j] == "}")
                return src.name, range(i + 1, end + 2)
    return None


def callgrind_count(cmd, annotate: bool = False):
    """Instructions of a run inside the push calls; annotate: also the inclusive counts by
    function, the counts by source line and the run's last JSON line."""
    if shutil.which("valgrind") is None:
        return None
    with tempfile.TemporaryDirectory() as cd:
        out = Path(cd) / "cg.out"
        run = subprocess.run(["valgrind", "--tool=callgrind", TOGGLE, f"--callgrind-out-file={out}", *map(str, cmd)],
                             capture_output=True, text=True, timeout=3600)
        if not out.exists():
            return None
        total = next(int(ln.split()[1]) for ln in out.read_text().splitlines() if ln.startswith(("summary:", "totals:")))
        if not annotate:
            return total
        return total, by_function(out, True), by_line(out), json.loads(run.stdout.strip().splitlines()[-1])


def native_instructions(bench: Path, poses: Path, members: int, frames=(100, 300), soa: bool = False) -> float | None:
    """Instructions per character-frame inside the library's push calls: the difference of two
    runs (the first frames' setup cancels)."""
    flag = ["--soa"] if soa else []
    counts = [callgrind_count([bench, poses, f * members, *flag, members]) for f in frames]
    if None in counts:
        return None
    return (counts[1] - counts[0]) / ((frames[1] - frames[0]) * members)


def stage_instructions(bench: Path, poses: Path, members: int = 64, frames: int = 60) -> dict | None:
    """Instructions per member-frame by stage (the first frames' setup included, a few %); a stage
    none of whose functions is in the profile (renamed, or inlined into its caller) is None."""
    r = callgrind_count([bench, poses, frames * members, members], annotate=True)
    if r is None:
        return None
    total, incl, lines, run = r
    n = (run["frames_per_member"] + run["warm_frames"]) * members  # every push call is counted
    out = {}
    for k, fns in STAGES.items():
        found = [incl[f] for f in fns if f in incl]
        out[k] = sum(found) / n if found else None
    for k, fns in STAGES_LINES.items():
        spans = [sp for sp in map(source_lines, fns) if sp]
        found = [c for (name, line), c in lines.items() for f, rg in spans if name == f and line in rg]
        out[k] = sum(found) / n if found else None
    out["all (the push calls)"] = total / n
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300, help="Python frames timed (the library runs many more)")
    ap.add_argument("--crowd", default="1,100,10000,100000")
    ap.add_argument("--no-float32", action="store_true", help="skip the float32 build")
    ap.add_argument("--no-offline", action="store_true", help="skip the offline crowd (animate_crowd)")
    a = ap.parse_args(argv)
    from winded import native
    from winded.character import Character
    from winded.live.engine import StreamingPipeline
    from winded.live.vmc import present_parents
    from winded.motion import load_bvh

    print(machine_line())
    # one build folder per checkout (CMake refuses a folder configured from another one)
    key = hashlib.sha256(str(native.RUNTIME_DIR.resolve()).encode()).hexdigest()[:10]
    builds = {"double": Path(tempfile.gettempdir()) / f"winded-bench-runtime-{key}"}
    if not a.no_float32:
        builds["float32"] = Path(tempfile.gettempdir()) / f"winded-bench-runtime-f32-{key}"
    for kind, d in builds.items():
        # -g: line tables for the by-stage counts (the code is the same)
        native.build(d, extra=("-DWINDED_FLOAT32=ON" if kind == "float32" else "-DWINDED_FLOAT32=OFF", "-DCMAKE_C_FLAGS=-g"),
                     targets=("winded", "bench_winded"))
    with tempfile.TemporaryDirectory() as d:
        poses = Path(d) / "clip.poses"
        motion = load_bvh(CLIP)
        native.write_poses(motion, poses)
        lines = poses.read_text().splitlines()
        names = lines[1].split()
        rows = np.array([[float(v) for v in ln.split()] for ln in lines[2:]])
        B, fps = len(names), float(lines[0].split()[4])
        world0 = rows[0, :3 * B].reshape(B, 3)
        par = present_parents(names)
        local = world0.copy()
        local[par >= 0] = world0[par >= 0] - world0[par[par >= 0]]
        py = StreamingPipeline(Character(), names, local, mode="world", rest_world_positions_m=world0)
        P = [r[:3 * B].reshape(B, 3) for r in rows]
        R = [r[3 * B:].reshape(B, 4) for r in rows]
        for k in range(3):
            py.push_world(P[k], R[k], k / fps)
        t0 = time.perf_counter()
        for k in range(3, 3 + a.frames):
            py.push_world(P[k % len(P)], R[k % len(R)], k / fps)
        py_us = (time.perf_counter() - t0) / a.frames * 1e6
        print(f"clip: {CLIP.name}, {B} bones, {fps:g} fps, {len(P)} frames looped (each member at its own point); "
              f"{py.body.n_segments} segments, {120.0 / fps:g} mechanics ticks (120 Hz) per frame")

        # ---------------------------------------------------------------- instructions
        py_ipf = None
        if shutil.which("valgrind"):
            npz = Path(d) / "clip.npz"
            np.savez(npz, P=np.array(P), R=np.array(R), world0=world0, local=local)
            code = f"""
import numpy as np
from winded.character import Character
from winded.live.engine import StreamingPipeline
z = np.load({str(npz)!r})
names = {names!r}
py = StreamingPipeline(Character(), names, z["local"], mode="world", rest_world_positions_m=z["world0"])
for k in range(N):
    py.push_world(z["P"][k % len(z["P"])], z["R"][k % len(z["R"])], k / {fps!r})
"""
            c = [callgrind_instructions(code.replace("range(N)", f"range({n})")) for n in (4, 16)]
            py_ipf = None if None in c else (c[1] - c[0]) / 12
        ipf = {kind: (native_instructions(bd / "bench_winded", poses, 1),
                      native_instructions(bd / "bench_winded", poses, 64, frames=(20, 60)),
                      native_instructions(bd / "bench_winded", poses, 64, frames=(20, 60), soa=True))
               for kind, bd in builds.items()}
        stages = stage_instructions(builds["double"] / "bench_winded", poses)
        fl = flops_per_frame(py.body.n_segments, 120.0 / fps)
        if py_ipf is not None:
            print(f"callgrind, Python StreamingPipeline: {py_ipf:12,.0f} instructions per frame (difference of 16 and 4 frames)")
        for kind, (one, crowd, crowd_soa) in ipf.items():
            if one is None:
                print("callgrind: valgrind not installed, no instruction counts")
                break
            ratio = f"; python / native = {py_ipf / one:,.0f}x" if py_ipf else ""
            print(f"callgrind, libwinded {kind:7s}: {one:12,.0f} instructions per character-frame alone, "
                  f"{crowd:,.0f} per member of a crowd of 64 ({crowd_soa:,.0f} with the poses transposed, "
                  f"winded_crowd_push_world_soa){ratio}")
        if stages:
            print("callgrind, where a crowd member's instructions go (double, 64 members; inclusive, the frame checks "
                  "their functions' own lines): " + "; ".join(f"{k} {v:,.0f}" if v is not None else
                                                       f"{k} not measured (its functions are not in the profile)"
                                                       for k, v in stages.items()))
        print(f"estimated floating-point work: {fl['total']:,.0f} flops per character-frame "
              f"({fl['per_tick']:,} per 120 Hz mechanics tick x {120.0 / fps:g} ticks + {fl['per_frame_fixed']:,}); "
              f"at 1 us per frame a 3 GHz core executes ~3,000-6,000 instructions")

        # ---------------------------------------------------------------- times
        res = {}
        for kind, bd in builds.items():
            res[kind] = []
            for n in [int(x) for x in a.crowd.split(",")]:
                steps = max(30_000, 5 * n) if n == 1 else max(200_000, 5 * n)
                # --varied: every member a body of its own (no two blocks share their geometry:
                # docs/runtime.md, "Thread-safety and memory"), the double build's host order
                flags = ([], ["--soa"]) + ((["--varied"],) if kind == "double" else ()) if n > 1 else ([],)
                for flag in flags:
                    r = subprocess.run([str(bd / "bench_winded"), str(poses), str(steps), *flag, str(n)],
                                       capture_output=True, text=True, timeout=3600)
                    if r.returncode:
                        print(f"bench_winded failed for N={n}: {r.stderr.strip()}")
                        return 1
                    res[kind].append(json.loads(r.stdout.strip().splitlines()[-1]))
        one = res["double"][0]
        print(f"python StreamingPipeline.push_world: {py_us:9.1f} us per frame ({a.frames} frames, wall time)")
        print(f"libwinded push_world (1 character):  {one['us_per_character_frame']:9.3f} us per frame wall time, "
              f"{one['cpu_us_per_character_frame']:.3f} us of the thread's CPU time ({one['frames_per_member']} frames, "
              f"clock read {one.get('timing', 'each push')}; one read of the CPU clock costs {one.get('cpu_clock_read_us', float('nan')):.2f} us here); "
              f"python / native = {py_us / one['us_per_character_frame']:.0f}x (wall, same clip, same machine, this run)")
        # on a shared machine the wall time counts the other processes' turns on the core; the
        # thread's CPU time is the time it ran, the per-core figure the goals are about
        print(f"goal <= 1 us per character-frame (CPU time): {verdict(one['cpu_us_per_character_frame'] <= 1.0)}")
        for kind, rs in res.items():
            for x in rs:
                bodies = "varied bodies" if x.get("bodies") == "varied" else "one body"
                print(f"crowd {kind:7s} {x['layout']} {bodies:13s} N={x['members']:>7}: {x['character_frames_per_cpu_s'] / 1e6:7.3f} M "
                      f"character-frames per CPU-second ({x['cpu_us_per_character_frame']:.3f} us), wall "
                      f"{x['character_frames_per_s'] / 1e6:.3f} M/s ({x['us_per_character_frame']:.3f} us) "
                      f"({x['frames_per_member']} frames each, clock read {x.get('timing', 'each push')})")
        best = max(x["character_frames_per_cpu_s"] for rs in res.values() for x in rs)
        print(f"goal >= 2 M character-frames/s per core (CPU time): {verdict(best >= 2e6)} (one thread; best {best / 1e6:.3f} M)")
        print(f"memory per crowd member: {res['double'][-1]['bytes_per_character']} bytes (its share of the lanes "
              f"included; a character alone: winded_info.bytes, docs/runtime.md)")

        # ---------------------------------------------------------------- winded crowd's offline path
        if not a.no_offline:
            from winded.crowd import CrowdSpec, animate_crowd, sample_characters, sample_offsets
            from winded.pipeline import ClipSpec, prepare

            prepared = prepare([ClipSpec(path=CLIP, loop=20)])
            for n in (100, 1000):
                spec = CrowdSpec(count=n, ranges={"mass": (55.0, 95.0), "age": (20.0, 60.0)}, seed=1, offset_max_s=5.0)
                chars = sample_characters(Character(), spec)
                t0 = time.perf_counter()
                crowd = animate_crowd(prepared, chars, offsets_s=sample_offsets(spec))
                s = time.perf_counter() - t0
                frames = len(crowd.sessions[0].mechanics.time_s)
                print(f"winded crowd offline (animate_crowd, Python) N={n:>5}: {n * frames / s / 1e6:7.3f} M character-frames/s "
                      f"({frames} frames each, {s:.1f} s, all stages and ARKit)")
    print(load_line())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
