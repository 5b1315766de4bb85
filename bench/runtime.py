"""libwinded (runtime/) against the Python reference on the same frames, in one run.

    python3 bench/runtime.py [--frames 600] [--crowd 1,100,10000,100000]

Prints: Python `StreamingPipeline.push_world` per frame and the library per frame (one
character) on a shared clip's world poses at 60 fps, their ratio; the crowd handle stepping N
characters (character-frames per second); memory per character; callgrind instructions per
character-frame (load-independent) and the estimated floating-point work per character-frame,
so the distance to the goals (<= 1 us per character-frame, >= 2 M character-frames/s per core)
is visible.  Conformance is not measured here: tests/test_runtime_conformance.py.
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from conditions import load_line, machine_line, verdict  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
CLIP = REPO.parent / "shared" / "data" / "mocap" / "cmu_iclone" / "002_03.bvh"


def flops_per_frame(segments: int, ticks_per_frame: float) -> dict:
    """Floating-point operations of one character-frame, counted from the code (wd_body.c,
    wd_core.c): per mechanics tick and segment 7 channels x (resample 3 + biquad 8), the
    quaternion normalisation 12, velocities 6, relative rotation 28, rotation vector ~20 plus one
    atan2, energies 14, power 9; per frame and segment the segment state ~45 and the glitch check
    9; per frame ~120 for physiology, ~150 for rules, filters and events, 60 for ARKit.  libm
    calls (atan2, exp, log, cos: ~20-60 instructions each) are counted as one."""
    per_tick = segments * (7 * 11 + 12 + 6 + 28 + 21 + 14 + 9)
    per_frame = segments * (45 + 9) + 120 + 150 + 60
    return {"per_tick": per_tick, "per_frame_fixed": per_frame, "total": per_frame + ticks_per_frame * per_tick}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=600, help="Python frames (the library runs 100x more)")
    ap.add_argument("--crowd", default="1,100,10000,100000")
    a = ap.parse_args(argv)
    from winded import native
    from winded.character import Character
    from winded.live.engine import StreamingPipeline
    from winded.live.vmc import present_parents
    from winded.motion import load_bvh

    print(machine_line())
    build = Path(tempfile.gettempdir()) / "winded-bench-runtime"
    lib_path = native.build(build)
    native.use(lib_path)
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
        ch = Character()
        py = StreamingPipeline(ch, names, local, mode="world", rest_world_positions_m=world0)
        P = [r[:3 * B].reshape(B, 3) for r in rows]
        R = [r[3 * B:].reshape(B, 4) for r in rows]
        for k in range(3):
            py.push_world(P[k], R[k], k / fps)
        t0 = time.perf_counter()
        for k in range(3, 3 + a.frames):
            py.push_world(P[k % len(P)], R[k % len(R)], k / fps)
        py_us = (time.perf_counter() - t0) / a.frames * 1e6
        print(f"clip: {CLIP.name}, {B} bones, {fps:g} fps, looped; {py.body.n_segments} segments")
        bench = build / "bench_winded"
        res = []
        for n in [int(x) for x in a.crowd.split(",")]:
            steps = max(100 * a.frames, 5 * n) if n == 1 else max(200_000, 5 * n)
            r = subprocess.run([str(bench), str(poses), str(steps), str(n)], capture_output=True, text=True, timeout=3600)
            if r.returncode:
                print(f"bench_winded failed for N={n}: {r.stderr.strip()}")
                return 1
            res.append(json.loads(r.stdout.strip().splitlines()[-1]))
        one = res[0]
        print(f"python StreamingPipeline.push_world: {py_us:9.1f} us per frame ({a.frames} frames)")
        print(f"libwinded push_world (1 character):  {one['us_per_character_frame']:9.3f} us per frame "
              f"({one['frames_per_member']} frames); python / native = {py_us / one['us_per_character_frame']:.0f}x "
              f"(same clip, same machine, this run)")
        print(f"goal <= 1 us per character-frame: {verdict(one['us_per_character_frame'] <= 1.0)}")
        for x in res:
            print(f"crowd N={x['members']:>7}: {x['character_frames_per_s'] / 1e6:7.3f} M character-frames/s, "
                  f"{x['us_per_character_frame']:8.3f} us per character-frame ({x['frames_per_member']} frames each)")
        best = max(x["character_frames_per_s"] for x in res)
        print(f"goal >= 2 M character-frames/s per core: {verdict(best >= 2e6)} (one thread; best {best / 1e6:.3f} M)")
        print(f"memory per character: {one['bytes_per_character']} bytes (one handle, no other allocation)")
        if shutil.which("valgrind"):
            counts = []
            for steps in (1000, 3000):
                with tempfile.TemporaryDirectory() as cd:
                    out = Path(cd) / "cg.out"
                    subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", str(bench), str(poses),
                                    str(steps), "1"], capture_output=True, text=True, timeout=3600)
                    counts.append(next(int(ln.split()[1]) for ln in out.read_text().splitlines()
                                       if ln.startswith(("summary:", "totals:"))))
            ipf = (counts[1] - counts[0]) / 2000
            fl = flops_per_frame(py.body.n_segments, 120.0 / fps)
            print(f"callgrind: {ipf:,.0f} instructions per character-frame (difference of 3000- and 1000-frame runs)")
            print(f"estimated floating-point work: {fl['total']:,.0f} flops per character-frame "
                  f"({fl['per_tick']:,} per 120 Hz mechanics tick x {120.0 / fps:g} ticks + {fl['per_frame_fixed']:,}); "
                  f"{ipf / fl['total']:.1f} instructions per flop; at 1 us per frame a 3 GHz core executes ~3,000-6,000 "
                  f"instructions")
        else:
            print("callgrind: valgrind not installed, no instruction counts")
    print(load_line())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
