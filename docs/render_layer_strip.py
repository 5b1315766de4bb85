"""Render docs/img/layer_strip.png: the ICT FaceKit head talking, with winded's effort layered
over the speech (`winded layer`): silent at rest, talking at rest, talking right after a hard run,
and taking a breath in a pause of that talk.

    python docs/render_layer_strip.py            # -> docs/img/layer_strip.png

The speech is winded's synthetic talker (`winded.layer.synth.talking_face`: phrases of 1.4-2.6 s,
pauses of 0.45-0.9 s); the effort is the whole pipeline on shared mocap for a training-level-3
character: the CMU run clip 02_03 looped 100 times (~2.4 min) then 60 s of rest, and, for the
rest views, the walk 07_04 then 40 s of standing.  The talk starts 2 s after the run ends.  Drawn
the way docs/render_heads.py draws (a .glb per view played by three.js in headless Chromium).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import render_heads as rh  # noqa: E402

RUN = rh.SHARED / "mocap" / "cmu_iclone" / "002_03.bvh"
WALK = rh.SHARED / "mocap" / "cmu_iclone" / "007_04.bvh"


def _facts(table, i: int) -> str:
    c = table.columns
    speech = c["speech_weight"][i] if "speech_weight" in c else 0.0
    return (f"HR {c['hr_bpm'][i]:.0f}  breaths {c['respiration_rate_bpm'][i]:.0f}/min\n"
            f"speech {speech:.2f}  jaw {c['arkit_jawOpen'][i]:.2f}\n"
            f"squint {c['arkit_eyeSquintLeft'][i]:.2f} brow down {c['arkit_browDownLeft'][i]:.2f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--output", type=Path, default=rh.REPO / "docs" / "img" / "layer_strip.png")
    args = ap.parse_args(argv)
    from winded.character import Character
    from winded.export.heads import load_head
    from winded.layer import layer
    from winded.layer.performance import Performance
    from winded.layer.synth import talking_face
    from winded.pipeline import ClipSpec, animate

    t0 = time.perf_counter()
    char = Character.from_flat({"training_level": 3.0})
    run = animate([ClipSpec(path=RUN, loop=100, rest_after_s=60.0)], char).table()
    rest = animate([ClipSpec(path=WALK, loop=1, rest_after_s=40.0)], char).table()
    t, w, phrases, talking = talking_face(20.0)
    perf = Performance(t, w, "synthetic talker", "synthetic")
    calm = layer(perf, rest, offset_s=float(rest.time_s[-1] - 21.0)).table()
    hard_take = layer(perf, run, offset_s=float(run.time_s[-1] - 60.0 + 2.0))
    hard = hard_take.table()
    # the same syllable (the jaw's largest opening in the second phrase) at rest and after the run
    a, b = phrases[1]
    in_phrase = (t >= a) & (t < b)
    k = int(np.flatnonzero(in_phrase)[np.argmax(w[in_phrase, 17])])
    k_hard = int(np.argmin(np.abs(hard_take.performance_time_s - t[k])))
    inhale = max((c for c in hard_take.cues if c.kind == "inhale"), key=lambda c: c.intensity)
    k_gasp = int(np.argmin(np.abs(hard.time_s - (inhale.start_s + 0.5 * inhale.duration_s))))
    k_rest = int(np.argmin(np.abs(rest.time_s - (rest.time_s[-1] - 5.0))))
    moments = [("silent, at rest", rest, k_rest), ("talking at rest", calm, k),
               ("talking after a run", hard, k_hard), ("breath between phrases", hard, k_gasp)]
    rh._facts = _facts
    heads = [("ICT FaceKit head (MIT, USC ICT)", load_head(rh.ICT_HEAD), (0.47, 3.9))]
    t1 = time.perf_counter()
    info = rh.render(moments, heads, args.output,
                     title="winded layer: effort over speech (synthetic talker; run = CMU 02_03 x100, training level 3)")
    print(f"wrote {args.output}: " + ", ".join(f"{lab} t={tt:.1f} s" for lab, tt in info["frames"])
          + f"; pipeline {t1 - t0:.1f} s, render {time.perf_counter() - t1:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
