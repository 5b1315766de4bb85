"""Print the tables of docs/expression.md "Reading as effort": per ARKit target, how the procedural
head's landmark regions move against the ICT FaceKit's (winded.export.heads.landmarks), and what
the default mapping does to both deformed heads.

    python docs/head_semantics.py
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
ICT_HEAD = REPO.parent / "shared" / "data" / "heads" / "ict_facekit"


def target_table(proc, ict) -> list[str]:
    from winded.export.heads import landmarks as L

    lines = ["| target | regions that move (ICT mm / procedural mm, cosine) | largest, procedural / ICT |",
             "|---|---|---|"]
    for name, rows in L.compare_targets(proc, ict).items():
        moving = [f"{k} {r['ref_mm']:.1f}/{r['head_mm']:.1f} {r['cos']:+.2f}" for k, r in rows.items()
                  if r["ref_moves"] or r["head_moves"]]
        top_h = max(r["head_mm"] for r in rows.values())
        top_r = max(r["ref_mm"] for r in rows.values())
        lines.append(f"| {name} | {'; '.join(moving)} | {top_h / top_r:.2f} |")
    return lines


def mapping_table(heads) -> list[str]:
    from winded.export.heads import landmarks as L
    from winded.retarget import ARKIT_NAMES, to_arkit

    cases = [("brows +0.3", [0, 0, 0, 0.3]), ("brows -0.3", [0, 0, 0, -0.3]), ("brows +1", [0, 0, 0, 1.0]),
             ("brows -1", [0, 0, 0, -1.0]), ("squint 0.85", [0, 0, 0.85, 0]), ("open 0.5", [0, 0.5, 0, 0]),
             ("open 1", [0, 1.0, 0, 0]), ("stretch 0.85", [0.85, 0, 0, 0])]
    lines = ["| components | head | brow height, mm | eye opening | lip gap, mm | corner vs upper lip, mm | mouth width, mm |",
             "|---|---|---|---|---|---|---|"]
    for label, c in cases:
        w = to_arkit(np.array([c], dtype=float))[0]
        for hname, head in heads:
            regs, lms = L.regions(head), L.landmark_vertices(head)
            rest = L.face_measures(head, head.positions, regs, lms)
            f = L.face_measures(head, head.deformed({n: float(x) for n, x in zip(ARKIT_NAMES, w) if x}), regs, lms)
            d = {k: 1000 * (f[k] - rest[k]) for k in f}
            lines.append(f"| {label} | {hname} | {d['brow_L']:+.1f} | {100 * (f['eye_aperture_L'] / rest['eye_aperture_L'] - 1):+.0f} % | "
                         f"{d['lip_aperture']:+.1f} | {d['corner_rise_L']:+.1f} | {d['mouth_width']:+.1f} |")
    return lines


def main() -> int:
    from winded.export.heads import load_head, procedural_head

    ict, proc = load_head(ICT_HEAD), procedural_head()
    print("\n".join(target_table(proc, ict)))
    print()
    print("\n".join(mapping_table([("ICT", ict), ("procedural", proc)])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
