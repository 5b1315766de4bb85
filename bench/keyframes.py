"""Benchmark: keyframe reduction of the animation outputs (glb, Blender script) on the demo.

    python bench/keyframes.py [--fps 30] [--head procedural|ict]

Runs `winded demo`'s session (the built-in 320 s workout, default character) and writes the glb
and the Blender script at several key tolerances, printing for each: the file size, the keys
kept (glb: frames of its shared weights channel x targets; Blender: summed over the curves), the
largest error against the full curves as the writer reports it, the same error measured here
independently (np.interp of the written keys at every frame), and the time the write took.
The CSV/JSON curves are not reduced and are listed for scale.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))
ICT = REPO.parent / "shared" / "data" / "heads" / "ict_facekit"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--head", choices=("procedural", "ict"), default="procedural")
    args = ap.parse_args()

    from winded.character import Character
    from winded.cli.common import workout_specs
    from winded.export.blender import read_blender_script_data, write_blender_script
    from winded.export.curves import arkit_columns, write_csv
    from winded.export.gltf import read_glb_weights, write_glb
    from winded.export.heads import load_head
    from winded.export.heads.procedural import procedural_head
    from winded.pipeline import animate

    char = Character()
    session = animate(workout_specs(char, args.fps), char, fps=args.fps)
    table = session.table()
    names, w = arkit_columns(table)
    w = np.clip(w, 0, 1)
    t = session.time_s
    head = procedural_head() if args.head == "procedural" else load_head(ICT)
    print(f"demo session: {t[-1] - t[0]:.0f} s at {args.fps:g} fps, {t.size} frames, {len(names)} ARKit curves; "
          f"head {head.name} with {len(head.target_names)} targets")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        write_csv(tmp / "c.csv", table)
        print(f"CSV (complete, for scale): {(tmp / 'c.csv').stat().st_size / 1e6:.2f} MB")
        print(f"{'tolerance':>9}  {'glb MB':>7} {'glb keys':>15} {'max err':>8} {'measured':>8} {'ms':>6}   "
              f"{'script MB':>9} {'script keys':>17} {'max err':>8} {'measured':>8} {'ms':>6}")
        for tol in (0.0, 0.0005, 0.001, 0.002, 0.005):
            g = tmp / f"{tol}.glb"
            t0 = time.perf_counter()
            rg = write_glb(g, head, names, t, w, key_tolerance=tol)
            ms_g = 1e3 * (time.perf_counter() - t0)
            gn, kt, kw = read_glb_weights(g)
            meas_g = max(np.abs(np.interp(t, kt, kw[:, j]) - w[:, names.index(n)]).max()
                         for j, n in enumerate(gn) if n in names)
            s = tmp / f"{tol}.py"
            t0 = time.perf_counter()
            rb = write_blender_script(s, table, key_tolerance=tol)
            ms_b = 1e3 * (time.perf_counter() - t0)
            data = read_blender_script_data(s)
            tt = np.array(data["time_s"])
            meas_b = max(np.abs(np.interp(tt, tt[data["frames"][k]], data["values"][k]) - w[:, names.index(n)]).max()
                         for k, n in enumerate(data["names"]))
            print(f"{tol:9.4f}  {g.stat().st_size / 1e6:7.2f} {rg.keys:7d}/{rg.full_keys:<7d} {rg.max_error:8.5f} "
                  f"{meas_g:8.5f} {ms_g:6.0f}   {s.stat().st_size / 1e6:9.3f} {rb.keys:8d}/{rb.full_keys:<8d} "
                  f"{rb.max_error:8.5f} {meas_b:8.5f} {ms_b:6.0f}")


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from conditions import run  # the machine (cores, CPU model) and the load before and after

    run(main)
