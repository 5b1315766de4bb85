"""The Unity package's C# layers on Mono against the C library on the same frames, in one run.

    python3 bench/unity_binding.py [--frames 20000]

Prints the per-frame cost of one character on a shared clip's world poses (60 fps, looped):
C (runtime/tests/bench_winded, crowd of 1), and under Mono the raw P/Invoke call
(`Native.winded_character_push_world`), the safe wrapper (`WindedCharacter.PushWorld`: size
checks, the SafeHandle's reference count) and `WindedRig` (what WindedFace does per frame: Unity
floats per bone, the space conversion, then the push), each with its ratio to C (the best of alternating rounds).  Unity's own
Mono or IL2CPP are not measured (no Unity here).  Conformance: tests/test_unity_binding.py.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from conditions import load_line, machine_line  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
CLIP = REPO.parent / "shared" / "data" / "mocap" / "cmu_iclone" / "002_03.bvh"
UNITY = REPO / "engines" / "unity" / "Runtime"
PLAIN_CS = ["Native.cs", "WindedHandles.cs", "WindedCharacter.cs", "WindedBones.cs", "WindedBlendShapes.cs"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20000)
    ap.add_argument("--rounds", type=int, default=5)
    a = ap.parse_args(argv)
    from winded import native
    from winded.motion import load_bvh

    if not (shutil.which("mcs") and shutil.which("mono")):
        print("mcs and mono are needed (apt-get install mono-mcs mono-runtime)")
        return 1
    print(machine_line())
    print(subprocess.run(["mono", "--version"], capture_output=True, text=True).stdout.splitlines()[0])
    # a build folder per checkout (CMake refuses one configured from another source tree)
    build = Path(tempfile.gettempdir()) / f"winded-bench-unity-{hashlib.sha256(str(REPO).encode()).hexdigest()[:12]}"
    native.build(build, targets=("winded", "bench_winded"))
    with tempfile.TemporaryDirectory() as d:
        exe = Path(d) / "bench.exe"
        r = subprocess.run(["mcs", "-nologo", "-unsafe", "-optimize+", "-target:exe", f"-out:{exe}",
                            *[str(UNITY / f) for f in PLAIN_CS], str(REPO / "tests" / "unity" / "WindedConformance.cs")],
                           capture_output=True, text=True)
        if r.returncode:
            print(r.stdout + r.stderr)
            return 1
        poses = Path(d) / "clip.poses"
        bones = native.write_poses(load_bvh(CLIP), poses)
        # C and Mono alternate, 5 rounds; the best of each path counts (on a shared machine the
        # other processes only ever add time)
        env = dict(os.environ, LD_LIBRARY_PATH=str(build))
        best: dict[str, float] = {}
        for _ in range(a.rounds):
            c = subprocess.run([str(build / "bench_winded"), str(poses), str(a.frames), "1"], capture_output=True,
                               text=True, check=True)
            runs = [("C (bench_winded, 1 character)", json.loads(c.stdout.strip().splitlines()[-1])["us_per_character_frame"])]
            m = subprocess.run(["mono", str(exe), "bench", str(poses), str(a.frames)], capture_output=True, text=True,
                               env=env, check=True)
            runs += [("C# " + x["path"], x["us_per_frame"]) for x in map(json.loads, m.stdout.strip().splitlines())]
            for name, us in runs:
                best[name] = min(best.get(name, float("inf")), us)
        print(f"clip: {CLIP.name}, {bones} bones, 60 fps, looped; {a.frames} frames per path after a warm-up, "
              f"best of {a.rounds} alternating rounds")
        c_us = next(iter(best.values()))
        for name, us in best.items():
            print(f"{name:42} {us:8.3f} us per frame" + ("" if name.startswith("C (") else f" ({us / c_us:.2f}x C)"))
    print(load_line())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
