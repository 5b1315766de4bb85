"""Speed of the CSV and JSON curve writers (issue 19: >= 50 MB/s of output), side by side with
peers on the same table in the same run: Python's %.9g per row (the same text; the writer before
issue 19), numpy.savetxt(fmt='%.9g') (the same text, numpy's writer) and json.dumps of the
columns as lists (the shortest round-trip digits, another text: the standard library's JSON).

    python bench/writers.py [--clip CLIP.bvh] [--loops 3,10] [--repeat 5]

The tables are `winded animate CLIP --loop N`'s for each N of --loops: a short one (006_10 x 3,
164,000 values, 1 MB of CSV: the per-call costs show) and a long one (x 10, 546,000 values);
55-59 % of a face's values are zeros, the rest of every magnitude.  CPU seconds (best of
--repeat) and MB/s of output text.
"""
from __future__ import annotations

import argparse
import io
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from conditions import best_of, run, verdict  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
MOCAP = REPO.parent / "shared" / "data" / "mocap"
GOAL_MB_S = 50.0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clip", type=Path, default=MOCAP / "cmu_iclone" / "006_10.bvh")
    ap.add_argument("--loops", default="3,10", help="comma list: one table per loop count")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--callgrind", action="store_true",
                    help="also count instructions (valgrind) of winded's formatter and Python's %%.9g on the table")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(REPO / "src"))
    from winded.character import Character
    from winded.pipeline import ClipSpec, animate

    m = None
    for loop in [int(x) for x in args.loops.split(",")]:
        table = animate([ClipSpec(path=args.clip, loop=loop)], Character()).table()
        m = one_table(table, f"{args.clip.name} x {loop}", args.repeat)
    if args.callgrind:
        callgrind(m)
    else:
        print("instructions (callgrind): not counted (--callgrind)")


def one_table(table, label: str, repeat: int):
    from winded.export.curves import csv_bytes, json_bytes

    m = np.column_stack([table.time_s, table.matrix(table.names)])
    zeros = float(np.mean(m == 0))
    print(f"table: {label}, {m.shape[0]} frames x {m.shape[1]} columns = {m.size:,} values "
          f"({100 * zeros:.0f} % zeros)")
    args = argparse.Namespace(repeat=repeat)

    t_csv, csv_out = best_of(lambda: csv_bytes(table), args.repeat)
    t_json, json_out = best_of(lambda: json_bytes(table), args.repeat)
    row = ",".join(["%.9g"] * m.shape[1])
    t_py, py_out = best_of(lambda: "\n".join(row % tuple(r) for r in m.tolist()) + "\n", args.repeat)

    def savetxt():
        buf = io.BytesIO()
        np.savetxt(buf, m, fmt="%.9g", delimiter=",")
        return buf.getvalue()
    t_np, np_out = best_of(savetxt, args.repeat)
    t_jd, jd_out = best_of(lambda: json.dumps({n: table.columns[n].tolist() for n in table.names}), args.repeat)

    same_py = py_out.encode() in csv_out
    same_np = np_out in csv_out
    print(f"{'writer':52s} {'MB':>7s} {'CPU s':>7s} {'MB/s':>7s}")
    rows = [("winded CSV (export.curves.csv_bytes)", len(csv_out), t_csv),
            ("winded JSON (export.curves.json_bytes)", len(json_out), t_json),
            (f"peer: Python '%.9g' per row (same text: {same_py})", len(py_out), t_py),
            (f"peer: numpy.savetxt fmt='%.9g' (same text: {same_np})", len(np_out), t_np),
            ("peer: json.dumps of the columns (shortest digits)", len(jd_out), t_jd)]
    for name, size, t in rows:
        print(f"{name:52s} {size / 1e6:7.2f} {t:7.3f} {size / 1e6 / t:7.1f}")
    mb_csv, mb_json = len(csv_out) / 1e6 / t_csv, len(json_out) / 1e6 / t_json
    print(f"CSV {mb_csv:.1f} MB/s ({mb_csv / (len(py_out) / 1e6 / t_py):.2f}x Python's %.9g, "
          f"{mb_csv / (len(np_out) / 1e6 / t_np):.2f}x numpy.savetxt); goal >= {GOAL_MB_S:g} MB/s: {verdict(mb_csv >= GOAL_MB_S)}")
    print(f"JSON {mb_json:.1f} MB/s ({mb_json / (len(jd_out) / 1e6 / t_jd):.2f}x json.dumps); "
          f"goal >= {GOAL_MB_S:g} MB/s: {verdict(mb_json >= GOAL_MB_S)}")
    return m


def callgrind(m):
    """Instructions of format_g9 and of Python's %.9g on the same matrix (load-independent)."""
    import os
    import tempfile

    from conditions import callgrind_instructions

    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "m.npy")
        np.save(path, m)
        env = dict(os.environ, PYTHONPATH=str(REPO / "src"))
        base = f"import numpy as np\nfrom winded.export.numfmt import format_g9\nm = np.load({path!r})\n"
        row = ",".join(["%.9g"] * m.shape[1])
        counts = [callgrind_instructions(base + extra, env=env) for extra in
                  ("", "format_g9(m)", f"rows = m.tolist()\n('\\n'.join({row!r} % tuple(r) for r in rows) + '\\n').encode()")]
    if None in counts:
        print("instructions (callgrind): valgrind unavailable or failed")
        return
    ours, peer = counts[1] - counts[0], counts[2] - counts[0]
    print(f"instructions (callgrind): format_g9 {ours / 1e6:.0f} M, Python '%.9g' {peer / 1e6:.0f} M "
          f"({peer / ours:.2f}x fewer)")


if __name__ == "__main__":
    run(main)
