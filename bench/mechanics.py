"""Frames per second of BVH parsing, kinematics and mechanics, against the PyPI peer bvhio.

    python bench/mechanics.py [CLIP.bvh] [--repeat N] [--peer-repeat N] [--wall] [--no-gc]
                              [--callgrind [--callgrind-frames N]]

Default clip: the largest shared clip (../shared/data/mocap, by file size).  Rows:
- parsing: winded `parse_bvh` (text -> validated channel values and local joint transforms)
  against `bvhio.readAsBvh` (text -> per-joint keyframes of local position and rotation);
- parsing + kinematics: winded `load_bvh` (+ world positions and orientations of every joint
  in every frame, unit detection, standing height) against `bvhio.readAsHierarchy`
  (+ its hierarchy of joints with rest pose and keyframes); the extra row also asks bvhio for
  the world position and orientation of every joint in every frame (`loadPose`), which is
  what `load_bvh` returns;
- parsing + kinematics + mechanics: `load_bvh` + `map_humanoid` + `build_body` +
  `compute_mechanics` (no peer).
winded timings are the best of 15 runs, bvhio's the best of 3 (it takes seconds), each after
a full garbage collection, with the collector on while timing (`--no-gc` to turn it off, as
`timeit` does; that favours bvhio, whose millions of objects keep the collector busy), in CPU
seconds of this process (`time.process_time`): on a shared machine, wall-clock times of 0.1 s
runs mostly measure the other processes (`--wall` to see them).  Everything here is
single-threaded, so CPU time is the time the work takes on an idle machine.
Goals (issues 2 and 22): parsing >= 10x readAsBvh, parsing + kinematics >= 50x
readAsHierarchy, in CPU time at load below 1.  --callgrind also counts instructions of both
sides, warm (each call once and twice in a fresh interpreter: the difference; valgrind; bvhio runs ~50x slower under it: on the whole largest clip that took > 12 min
at load 10-20), which do not depend on the load.  It counts them on the clip's first
--callgrind-frames frames (default 300; a copy with its Frames line rewritten; a clip of 86
frames would measure mostly the fixed costs of a call), and prints beside them the CPU-time
ratios of the same copy measured in this run, so both kinds of ratio are of the same work.
Prints MET / NOT MET with the machine and load; never exits non-zero for a missed goal.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from conditions import best_of, callgrind_instructions, load_line, machine_line, verdict  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
MOCAP = REPO.parent / "shared" / "data" / "mocap"
GOALS = {"parsing": 10.0, "parsing + kinematics": 50.0}


CLOCK = time.process_time  # CPU seconds of this process (see --wall)


GC_WHILE_TIMING = True


def best_time(fn, repeat: int) -> float:
    """Best of `repeat` calls, each after a full garbage collection.  The collector stays on
    while timing (as for a user; bvhio's millions of objects make it work, which is part of
    that library's cost) unless --no-gc (as `timeit` does)."""
    return best_of(fn, repeat, clock=CLOCK, collect=True, gc_while_timing=GC_WHILE_TIMING)[0]


def first_frames(clip: Path, n: int) -> Path:
    """A copy of `clip` with its first n frames (in a temporary folder)."""
    import re
    import tempfile

    data = clip.read_bytes()
    head, _, motion = data.partition(b"Frame Time:")
    frame_time, _, rows = motion.partition(b"\n")
    rows = rows.splitlines(keepends=True)
    head = re.sub(rb"Frames:\s*\d+", b"Frames: %d" % min(n, len(rows)), head)
    out = Path(tempfile.mkdtemp(prefix="winded-bench-")) / f"{clip.stem}_first{n}.bvh"
    out.write_bytes(head + b"Frame Time:" + frame_time + b"\n" + b"".join(rows[:n]))
    return out


def breakdown(clip: Path, repeat: int) -> None:
    """Where parse_bvh + load_bvh's time goes, with the motion block's previous reader
    (np.loadtxt, numpy's C text reader) beside the bulk reader that replaced it (issue 22)."""
    import io

    import numpy as np

    from winded.motion import bvh as B

    data = clip.read_bytes()
    m = B._MOTION_RE.search(data)
    header = data[:m.start()].decode("utf-8", "replace").lstrip("\ufeff")
    h = B._parse_hierarchy(header, str(clip))
    rows_at = data.index(b"\n", data.index(b"Frame Time")) + 1
    values, _ = B._read_motion(data, m.end() + 1, h, str(clip))
    parsed = B.parse_bvh(clip)
    parts = [
        ("hierarchy (header lines)", lambda: B._parse_hierarchy(header, str(clip))),
        ("motion block: winded.motion.numtext", lambda: B._read_motion(data, m.end() + 1, h, str(clip))),
        ("  previous reader: np.loadtxt", lambda: np.loadtxt(io.BytesIO(data[rows_at:]), dtype=np.float64,
                                                            comments=None, ndmin=2)),
        ("channels -> local transforms", lambda: B._local_transforms(h, values)),
        ("forward kinematics (world transforms)", lambda: parsed.world(contiguous=False)),
    ]
    print("breakdown (CPU s, best of runs):")
    for name, fn in parts:
        print(f"  {name:40s} {best_time(fn, repeat):8.4f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("clip", nargs="?", type=Path, default=None)
    ap.add_argument("--repeat", type=int, default=15, help="runs of each winded stage (best is kept)")
    ap.add_argument("--peer-repeat", type=int, default=3, help="runs of each bvhio call (best is kept)")
    ap.add_argument("--wall", action="store_true", help="time wall-clock seconds instead of CPU seconds")
    ap.add_argument("--no-gc", action="store_true", help="garbage collector off while timing")
    ap.add_argument("--callgrind", action="store_true", help="also count instructions under valgrind (minutes)")
    ap.add_argument("--callgrind-frames", type=int, default=300,
                    help="frames of the clip counted under valgrind (the first N)")
    args = ap.parse_args(argv)
    global CLOCK, GC_WHILE_TIMING
    if args.wall:
        CLOCK = time.perf_counter
    GC_WHILE_TIMING = not args.no_gc
    clip = args.clip or max(MOCAP.glob("*/*.bvh"), key=lambda p: p.stat().st_size)

    from winded.motion.bvh import load_bvh, parse_bvh

    bvh = parse_bvh(clip)
    n_frames, n_joints = bvh.values.shape[0], bvh.skeleton.n_joints
    print(f"clip: {clip} ({clip.stat().st_size / 1e6:.2f} MB, {n_frames} frames, {n_joints} joints "
          f"incl. End Sites, {bvh.values.shape[1]} channels)")

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # bvhio's "import glm" PendingDeprecationWarning
            import bvhio
        peer_note = ""
    except ImportError as e:
        bvhio, peer_note = None, f"bvhio cannot import: {e}"

    t_parse = best_time(lambda: parse_bvh(clip), args.repeat)
    t_load = best_time(lambda: load_bvh(clip), args.repeat)
    t_bvh = t_hier = t_world = None
    if bvhio is not None:
        t_bvh = best_time(lambda: bvhio.readAsBvh(str(clip)), args.peer_repeat)
        t_hier = best_time(lambda: bvhio.readAsHierarchy(str(clip)), args.peer_repeat)

        def bvhio_world():
            # what load_bvh returns: world positions and orientations of every joint and frame
            root = bvhio.readAsHierarchy(str(clip))
            joints = [j for j, _, _ in root.layout()]
            for f in range(n_frames):
                root.loadPose(f)
                for j in joints:
                    j.PositionWorld, j.RotationWorld

        t_world = best_time(bvhio_world, 1)

    try:
        from winded.body import build_body
        from winded.humanoid import map_humanoid
        from winded.mechanics import compute_mechanics

        def full():
            m = load_bvh(clip)
            body = build_body(m, map_humanoid(m.skeleton, source=str(clip)), mass_kg=70.0)
            compute_mechanics(m, body)

        t_mech, mech_note = best_time(full, args.repeat), ""
    except ImportError as e:  # part B's modules not there yet
        t_mech, mech_note = None, f"cannot import: {e}"

    rows = []  # (stage, winded seconds, peer name, peer seconds or None)
    rows.append(("parsing", t_parse, "bvhio.readAsBvh", t_bvh))
    rows.append(("parsing + kinematics", t_load, "bvhio.readAsHierarchy", t_hier))
    rows.append(("  (same output as winded)", t_load, "+ loadPose every frame", t_world))
    rows.append(("parsing + kinematics + mechanics", t_mech, "-", None))

    print(f"times: {'wall-clock' if args.wall else 'CPU'} seconds, best of runs")
    head = f"{'stage':34s} {'winded s':>9s} {'winded fps':>11s}   {'peer':22s} {'peer s':>8s} {'peer fps':>9s} " \
           f"{'ratio':>7s} {'goal':>6s}"
    print(head)
    print("-" * len(head))
    ok = True
    for stage, t, peer, tp in rows:
        w_s = f"{t:9.4f}" if t is not None else f"{'-':>9s}"
        w_fps = f"{n_frames / t:11.0f}" if t is not None else f"{'-':>11s}"
        p_s = f"{tp:8.3f}" if tp is not None else f"{'-':>8s}"
        p_fps = f"{n_frames / tp:9.0f}" if tp is not None else f"{'-':>9s}"
        ratio = tp / t if (tp is not None and t is not None) else None
        goal = GOALS.get(stage)
        r_s = f"{ratio:6.1f}x" if ratio is not None else f"{'-':>7s}"
        g_s = f"{goal:5.0f}x" if goal else f"{'-':>6s}"
        mark = ""
        if goal and ratio is not None:
            mark = "  " + verdict(ratio >= goal)
            ok &= ratio >= goal
        print(f"{stage:34s} {w_s} {w_fps}   {peer:22s} {p_s} {p_fps} {r_s} {g_s}{mark}")
    breakdown(clip, args.repeat)
    print(machine_line())
    print(load_line() + " (numpy-heavy code suffers more than bvhio's pure Python when the machine is busy)")
    if args.callgrind and bvhio is not None:
        short = first_frames(clip, args.callgrind_frames)
        env = dict(os.environ)
        env["PYTHONPATH"] = str(REPO / "src") + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        setup = ("import warnings; warnings.simplefilter('ignore')\nimport bvhio\n"
                 "from winded.motion.bvh import load_bvh, parse_bvh\n")
        calls = {"parse": lambda: parse_bvh(short), "load": lambda: load_bvh(short),
                 "readAsBvh": lambda: bvhio.readAsBvh(str(short)),
                 "readAsHierarchy": lambda: bvhio.readAsHierarchy(str(short))}
        cpu = {k: best_time(fn, args.repeat if k in ("parse", "load") else args.peer_repeat) for k, fn in calls.items()}
        # each call once and twice in a fresh interpreter: the second call's count (the
        # difference) is the warm one, without what the first call imports or sets up
        exprs = {"parse": f"parse_bvh({str(short)!r})", "load": f"load_bvh({str(short)!r})",
                 "readAsBvh": f"bvhio.readAsBvh({str(short)!r})",
                 "readAsHierarchy": f"bvhio.readAsHierarchy({str(short)!r})"}
        counts = {(name, times): callgrind_instructions(setup + "\n".join([call] * times), env=env)
                  for name, call in exprs.items() for times in (1, 2)}
        counts["setup", 1] = callgrind_instructions(setup, env=env)
        if None in counts.values():
            print("instructions (callgrind): valgrind unavailable or failed")
        else:
            cold = {k: counts[k, 1] - counts["setup", 1] for k in exprs}
            warm = {k: counts[k, 2] - counts[k, 1] for k in exprs}
            print(f"instructions (callgrind) on {short.name} ({len(parse_bvh(short).values)} frames): a warm call "
                  f"(a second call's count; the first call's, imports subtracted, in brackets), with the CPU-time "
                  f"ratio of the same clip in this run:")
            for stage, ours, peer in [("parsing", "parse", "readAsBvh"), ("parsing + kinematics", "load", "readAsHierarchy")]:
                r_ir, r_cpu = warm[peer] / warm[ours], cpu[peer] / cpu[ours]
                print(f"  {stage:22s} winded {warm[ours] / 1e6:8.0f} M ({cold[ours] / 1e6:.0f} M) vs bvhio.{peer} "
                      f"{warm[peer] / 1e6:8.0f} M ({cold[peer] / 1e6:.0f} M) = {r_ir:6.1f}x instructions "
                      f"({cold[peer] / cold[ours]:.1f}x cold), {r_cpu:6.1f}x CPU time; goal {GOALS[stage]:g}x: "
                      f"{verdict(r_ir >= GOALS[stage])} by instructions, {verdict(r_cpu >= GOALS[stage])} by CPU time")
    elif not args.callgrind:
        print("instructions (callgrind): not counted (--callgrind, several minutes)")
    if mech_note:
        print(f"parsing + kinematics + mechanics: {mech_note}")
    if peer_note:
        print(peer_note)
    print(f"goals: {verdict(ok)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
