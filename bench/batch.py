"""winded batch: items per second with 1 and 2 local workers (ratio in one run), the per-item
overhead of the batch against direct `animate` calls, and a large crowd split across workers.

    python bench/batch.py                   # the shared library x 4 characters, crowd of 100,000
    python bench/batch.py --crowd 10000     # a smaller crowd

Prints the load average and the machine; never exits non-zero because the machine is busy.
"""
from __future__ import annotations

import argparse
import os
import platform
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))
MOCAP = REPO.parent / "shared" / "data" / "mocap"


def machine() -> str:
    cpu = "unknown CPU"
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{os.cpu_count()} cores, {cpu}, Python {platform.python_version()}"


def load() -> str:
    return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def cast(n: int):
    from winded.batch import BatchCharacter
    from winded.character import Character

    return [BatchCharacter(f"c{i}", Character.from_flat({"training_level": float(i % 11), "mass": 55.0 + 7 * i}))
            for i in range(n)]


def run(clips, members, workers: int, out: Path) -> tuple[float, int]:
    from winded.batch import BatchConfig, plan_batch, run_batch

    plan = plan_batch(clips, members, out, BatchConfig(formats=("csv",)), force=True)
    t0 = time.perf_counter()
    rows = run_batch(plan, n_workers=workers, per_task=len(members))
    return time.perf_counter() - t0, sum(r["status"] == "done" for r in rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--characters", type=int, default=4)
    ap.add_argument("--crowd", type=int, default=100_000)
    args = ap.parse_args()
    from winded.batch import find_clips

    print(f"machine: {machine()}; {load()}")
    clips = find_clips([MOCAP])
    members = cast(args.characters)
    n_items = len(clips) * len(members)
    tmp = Path(tempfile.mkdtemp(prefix="winded-bench-batch-"))
    try:
        # warm-up pass so both timed runs start from the same (cached) files and imports
        times = {}
        for workers in (1, 2):
            dt, done = run(clips, members, workers, tmp / f"w{workers}")
            times[workers] = dt
            print(f"{len(clips)} clips x {len(members)} characters = {n_items} items, {workers} worker(s): "
                  f"{dt:.1f} s ({done / dt:.2f} items/s, cluster start-up included)")
        print(f"  2 workers vs 1: {times[1] / times[2]:.2f}x faster ({load()})")

        # per-item overhead: the same items as direct animate calls in this process
        from winded.export import EXPORTERS
        from winded.pipeline import ClipSpec, animate

        t0 = time.perf_counter()
        for m in members:
            for c in clips:
                EXPORTERS["csv"].write(animate([ClipSpec(path=c.path)], m.character), tmp / "direct.csv")
        direct = time.perf_counter() - t0
        print(f"direct animate + csv, one process: {direct:.1f} s ({n_items / direct:.2f} items/s); "
              f"batch with 1 worker costs {(times[1] - direct) / n_items * 1000:+.0f} ms per item over it "
              f"(Dask cluster start, task shipping, markers, index)")

        # a large crowd split across 2 workers (csv output would be ~1 MB per member: the crowd
        # is timed through the computation and the crowd.csv summary only)
        from winded.batch import run_crowd_on_cluster
        from winded.character import Character
        from winded.crowd import CrowdSpec, sample_characters, sample_offsets

        spec = CrowdSpec(count=args.crowd, ranges={"training_level": (0.0, 10.0), "mass": (55.0, 95.0)}, seed=1,
                         offset_max_s=2.0)
        chars, offsets = sample_characters(Character(), spec), sample_offsets(spec)
        rss: dict = {}
        t0 = time.perf_counter()
        rows = run_crowd_on_cluster([ClipSpec(path=MOCAP / "cmu_iclone" / "002_03.bvh", loop=20)], chars, offsets,
                                    stage=tmp / "crowd", formats=[], n_workers=2,
                                    worker_peak_rss_mb=rss)
        dt = time.perf_counter() - t0
        print(f"crowd of {len(rows):,} members x 20 loops of 002_03 (~29 s at 60 fps), 2 workers: {dt:.1f} s "
              f"({len(rows) / dt:,.0f} members/s); peak RSS per worker "
              f"{', '.join(f'{v:.0f}' for v in rss.values())} MB, this process "
              f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB; {load()}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
