"""Crowd benchmark: the physiology step serves one character and ten thousand with one code
path (state in plain (N,) arrays).  Prints character-steps per second for N = 1, 100, 10,000
characters stepping at 30 fps through a minute of real motion (a shared run clip, each
character offset in time and with its own age, sex and training level), and in the same run
the peer: the same characters simulated one by one with `simulate`.

Then the expression stage alone for N = 100 and 1,000 members (their mechanics and physiology
from one crowd run): `winded.expression.express_many` against the peer of one `express` call
per member, and `winded.retarget.to_arkit` with a character axis against one call per member,
with the largest difference.

Then the whole crowd pipeline: `winded.crowd.animate_crowd` for `--crowd` characters (default
100 and 1000, drawn with `sample_characters`: age, mass, training level, expressiveness, sex
mix) on a minute of the clip looped, against the peer of one `winded.pipeline.animate` call
per character for the first size (the same characters, the same prepared clip), with the
largest difference between the two results.

    python bench/crowd.py [--clip PATH] [--seconds 60] [--crowd 100,1000]
"""
from __future__ import annotations

import sys

import argparse
import time
from pathlib import Path

import numpy as np

from winded.body import build_body
from winded.humanoid import map_humanoid
from winded.mechanics import compute_mechanics
from winded.motion.bvh import load_bvh
from winded.physiology import Person, heart_params, initial_state, simulate, step
sys.path.insert(0, str(Path(__file__).resolve().parent))
from conditions import run, verdict  # noqa: E402

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "mocap"


def crowd(n, rng):
    sexes = np.array(["female", "male", "unspecified"])
    return [Person(age_years=float(rng.uniform(18, 70)), sex=str(rng.choice(sexes)),
                   mass_kg=float(rng.uniform(50, 100)), training_level=float(rng.uniform(0, 10)))
            for _ in range(n)]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clip", type=Path, default=SHARED / "cmu_iclone" / "002_03.bvh")
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--crowd", default="100,1000", help="characters in the expression and whole-pipeline rows")
    args = ap.parse_args()
    motion = load_bvh(args.clip, skip_frames="auto")
    body = build_body(motion, map_humanoid(motion.skeleton), mass_kg=70, sex="unspecified")
    mech = compute_mechanics(motion, body)
    fps = 30.0
    t = np.arange(0, args.seconds, 1 / fps)
    rng = np.random.default_rng(0)
    print(f"clip {args.clip.name}: {mech.power_w_per_kg.mean():.1f} W/kg mean; {len(t)} steps at {fps:.0f} fps")
    print(f"{'characters':>10} {'wall s':>8} {'char-steps/s':>14} {'final NHR mean':>15}")
    for n in (1, 100, 10_000):
        persons = crowd(n, rng)
        params = heart_params(persons, "improved")
        offsets = rng.uniform(0, motion.duration_s, n)
        state = initial_state(n)
        t0 = time.perf_counter()
        for ti in t:
            power = np.interp(np.mod(ti + offsets, motion.duration_s), mech.time_s, mech.power_w_per_kg)
            state = step(state, power, 1 / fps, params)
        wall = time.perf_counter() - t0
        print(f"{n:>10} {wall:>8.3f} {n * len(t) / wall:>14.0f} {state.nhr.mean():>15.3f}")
    # peer: one simulate() call per character (the per-character loop a crowd would otherwise run)
    n = 100
    persons = crowd(n, rng)
    offsets = rng.uniform(0, motion.duration_s, n)
    t0 = time.perf_counter()
    for p, off in zip(persons, offsets):
        power = np.interp(np.mod(t + off, motion.duration_s), mech.time_s, mech.power_w_per_kg)
        simulate(power, t, p)
    wall = time.perf_counter() - t0
    print(f"peer: {n} separate simulate() calls: {wall:.3f} s, {n * len(t) / wall:.0f} char-steps/s")
    sizes = [int(x) for x in str(args.crowd).split(",")]
    expression_many(args, sizes)
    for k, size in enumerate(sizes):
        whole_crowd(args, size, peer=k == 0)


def _crowd_inputs(args, size):
    from winded.character import Character
    from winded.crowd import CrowdSpec, sample_characters
    from winded.pipeline import ClipSpec, prepare

    clip_s = load_bvh(args.clip, skip_frames="auto").duration_s
    loops = max(1, int(round(args.seconds / clip_s)))
    prepared = prepare([ClipSpec(path=args.clip, loop=loops)])
    spec = CrowdSpec(size, ranges={"age": (20, 60), "mass": (55, 95), "training_level": (0, 10),
                                   "expressiveness": (0.7, 1.3)}, sex_mix={"female": 1, "male": 1}, seed=0)
    return prepared, sample_characters(Character(), spec)


def expression_many(args, sizes):
    """The expression stage and the ARKit retarget for N members: one call vs a loop of calls."""
    from winded.crowd import ARKIT_BLOCK_BYTES, animate_crowd
    from winded.expression import express, express_many
    from winded.retarget import to_arkit

    print("expression stage (rules engine) for N members on the same frames, best of 3:")
    print(f"{'':>2}{'run':<34} {'wall s':>8} {'ms/member':>10} {'speed-up':>9} {'largest diff':>13}")
    for size in sizes:
        prepared, chars = _crowd_inputs(args, size)
        crowd = animate_crowd(prepared, chars, fps=30.0)
        mechs, physs = [s.mechanics for s in crowd], [s.physiology for s in crowd]
        best = lambda f: min(_wall(f) for _ in range(3))  # noqa: E731
        many = express_many(mechs, physs, chars)
        loop = [express(m, p, c) for m, p, c in zip(mechs, physs, chars)]
        diff = max(max(float(np.max(np.abs(a.components - b.components))),
                       float(np.max(np.abs(a.breath_cycle - b.breath_cycle))),
                       max(float(np.max(np.abs(a.events[k] - b.events[k]))) for k in a.events))
                   for a, b in zip(many, loop))
        assert all(a.event_times == b.event_times for a, b in zip(many, loop))
        w_many = best(lambda: express_many(mechs, physs, chars))
        w_loop = best(lambda: [express(m, p, c) for m, p, c in zip(mechs, physs, chars)])
        print(f"{'':>2}{f'express_many, {size} members':<34} {w_many:>8.3f} {w_many / size * 1e3:>10.2f} "
              f"{w_loop / w_many:>8.1f}x {diff:>13.1e}")
        print(f"{'':>2}{f'peer: {size} separate express()':<34} {w_loop:>8.3f} {w_loop / size * 1e3:>10.2f}")
        # to_arkit as animate_crowd calls it: a few members a call (winded.crowd.ARKIT_BLOCK_BYTES)
        block = max(1, ARKIT_BLOCK_BYTES // (8 * 52 * len(many[0].time_s)))
        parts = [(np.stack([e.components for e in many[b:b + block]]),
                  {k: np.stack([e.events[k] for e in many[b:b + block]]) for k in many[0].events},
                  np.stack([e.breath_cycle for e in many[b:b + block]])) for b in range(0, size, block)]
        W = np.concatenate([to_arkit(c, ev, breath_cycle=br) for c, ev, br in parts])
        single = [to_arkit(e.components, e.events, breath_cycle=e.breath_cycle) for e in many]
        diff = max(float(np.max(np.abs(W[i] - single[i]))) for i in range(size))
        del W, single
        w_many = best(lambda: [to_arkit(c, ev, breath_cycle=br) for c, ev, br in parts])
        w_loop = best(lambda: [to_arkit(e.components, e.events, breath_cycle=e.breath_cycle) for e in many])
        label = f"to_arkit, {block} members a call"
        print(f"{'':>2}{label:<34} {w_many:>8.3f} {w_many / size * 1e3:>10.2f} {w_loop / w_many:>8.1f}x {diff:>13.1e}")
        print(f"{'':>2}{f'peer: {size} separate to_arkit()':<34} {w_loop:>8.3f} {w_loop / size * 1e3:>10.2f}")


def _wall(f):
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


WRITE_GOAL_MB_S = 50.0  # issue 19: CSV and JSON curves at >= 50 MB/s of output


def writing(crowd):
    """Writing the crowd's curves, apart from computing them (CPU seconds, MB/s of output): CSV and
    JSON text as the exporters make it, against the peer of Python's %.9g per row (the formatting
    before issue 19, the same text); Parquet of all members in one file, against the CSV folder."""
    import tempfile

    from winded.export.curves import csv_bytes, json_bytes
    from winded.export.parquet import write_parquet

    tables = [s.table() for s in crowd]

    def cpu(f):
        t0 = time.process_time()
        out = f()
        return time.process_time() - t0, out

    t_csv, csv_out = cpu(lambda: [csv_bytes(t) for t in tables])
    t_json, json_out = cpu(lambda: [json_bytes(t) for t in tables])

    def peer_rows(t):
        m = np.column_stack([t.time_s, t.matrix(t.names)])
        row = ",".join(["%.9g"] * m.shape[1])
        return "\n".join(row % tuple(r) for r in m.tolist()) + "\n"

    sample = tables[: max(1, len(tables) // 10)]  # the peer on a tenth of the members (it is slow)
    t_peer, peer_out = cpu(lambda: [peer_rows(t) for t in sample])
    same = all(p.encode() in c for p, c in zip(peer_out, csv_out))
    mb_csv = sum(len(x) for x in csv_out) / 1e6
    mb_json = sum(len(x) for x in json_out) / 1e6
    mb_peer = sum(len(x) for x in peer_out) / 1e6
    with tempfile.TemporaryDirectory() as d:
        t_pq, _ = cpu(lambda: write_parquet(Path(d) / "curves.parquet", tables))
        mb_pq = (Path(d) / "curves.parquet").stat().st_size / 1e6
    print(f"  writing {len(tables)} members' curves (CPU s; computing above):")
    print(f"    CSV text  {mb_csv:8.1f} MB {t_csv:7.2f} s {mb_csv / t_csv:7.1f} MB/s   goal >= {WRITE_GOAL_MB_S:g} MB/s: "
          f"{verdict(mb_csv / t_csv >= WRITE_GOAL_MB_S)}")
    print(f"    JSON text {mb_json:8.1f} MB {t_json:7.2f} s {mb_json / t_json:7.1f} MB/s   goal >= {WRITE_GOAL_MB_S:g} MB/s: "
          f"{verdict(mb_json / t_json >= WRITE_GOAL_MB_S)}")
    print(f"    peer: Python %.9g per row, {len(sample)} members: {mb_peer:.1f} MB {t_peer:.2f} s {mb_peer / t_peer:.1f} MB/s "
          f"(vectorized {mb_csv / t_csv / (mb_peer / t_peer):.2f}x; same text: {same})")
    print(f"    Parquet, one file: {mb_pq:8.1f} MB {t_pq:7.2f} s ({mb_csv / mb_pq:.1f}x smaller than the CSV files)")


def whole_crowd(args, size, *, peer: bool):
    """Whole pipeline (mechanics, physiology, expression, retarget) for a crowd vs N animate calls."""
    from winded.crowd import animate_crowd
    from winded.pipeline import animate

    prepared, chars = _crowd_inputs(args, size)
    fps = 30.0
    t0 = time.perf_counter()
    crowd = animate_crowd(prepared, chars, fps=fps)
    wall_crowd = time.perf_counter() - t0
    n, frames = len(chars), len(crowd[0].time_s)
    print(f"whole pipeline, {n} characters x {crowd[0].duration_s:.0f} s at {fps:.0f} fps ({frames} frames), "
          f"{crowd.info['bodies']} distinct bodies:")
    print(f"{'':>2}{'run':<28} {'wall s':>8} {'characters/s':>13}")
    print(f"{'':>2}{'animate_crowd':<28} {wall_crowd:>8.3f} {n / wall_crowd:>13.1f}")
    writing(crowd)
    if not peer:
        return
    t0 = time.perf_counter()
    singles = [animate(prepared, c, fps=fps) for c in chars]
    wall_peer = time.perf_counter() - t0
    diff = max(float(np.max(np.abs(a.arkit_weights - b.arkit_weights))) for a, b in zip(crowd, singles))
    dnhr = max(float(np.max(np.abs(a.physiology.nhr - b.physiology.nhr))) for a, b in zip(crowd, singles))
    print(f"{'':>2}{f'peer: {n} separate animate()':<28} {wall_peer:>8.3f} {n / wall_peer:>13.1f}")
    print(f"  speed-up {wall_peer / wall_crowd:.1f}x; largest difference: NHR {dnhr:.1e}, ARKit weight {diff:.1e}")


if __name__ == "__main__":
    run(main)
