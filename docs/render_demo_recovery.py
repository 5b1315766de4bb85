"""Draw docs/img/demo_recovery.png: the built-in workout's last minute (standing, after the sprint
and a 45-s walk),
before and after issue 16's metabolic model, and print the figures of docs/physiology.md's table.

    python docs/render_demo_recovery.py [--before REV] [-o docs/img/demo_recovery.png]

Before = the source tree at REV (default f1310da^: the commit before the metabolic model landed),
taken with `git archive` into a temporary folder; after = this checkout's src/.  Each runs the
whole pipeline (winded.pipeline.animate on winded.motion.synth.workout, the default character:
what `winded physiology --demo` and the face use) in its own interpreter, so nothing of one tree
leaks into the other.  Panels: HR, VO2, breathing rate, EPOC, and the face's mouth (the
mouth_open component and ARKit jawOpen).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tarfile
import tempfile
from io import BytesIO
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
BEFORE = "f1310da^"
LAST_S = 60.0
KEYS = ("hr_bpm", "vo2_ml_kg_min", "respiration_rate_bpm", "epoc_ml_kg", "fatigue", "mouth_open", "arkit_jawOpen")
RUN = """
import json, sys
import numpy as np
from winded.character import Character
from winded.motion.synth import workout
from winded.pipeline import ClipSpec, animate
tab = animate([ClipSpec(motion=workout(fps=30.0))], Character()).table()
keys = json.loads(sys.argv[1])
out = {"time_s": (tab.time_s - tab.time_s[0]).tolist()}
out.update({k: np.asarray(tab.columns[k], dtype=float).tolist() for k in keys})
json.dump(out, sys.stdout)
"""


def run_tree(src: Path) -> dict[str, np.ndarray]:
    env = dict(os.environ, PYTHONPATH=str(src))
    r = subprocess.run([sys.executable, "-c", RUN, json.dumps(KEYS)], capture_output=True, text=True, env=env,
                       cwd=src.parent, timeout=900)
    if r.returncode != 0:
        raise SystemExit(f"{src}: the pipeline failed:\n{r.stderr[-2000:]}")
    return {k: np.asarray(v) for k, v in json.loads(r.stdout).items()}


def old_tree(rev: str, into: Path) -> Path:
    blob = subprocess.run(["git", "-C", str(REPO), "archive", "--format=tar", rev, "src"],
                          capture_output=True, check=True).stdout
    with tarfile.open(fileobj=BytesIO(blob)) as tar:
        tar.extractall(into, filter="data")
    return into / "src"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", default=BEFORE)
    ap.add_argument("-o", "--output", type=Path, default=REPO / "docs" / "img" / "demo_recovery.png")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        runs = {f"before ({args.before})": run_tree(old_tree(args.before, Path(d))), "after": run_tree(REPO / "src")}
    for name, r in runs.items():
        t = r["time_s"]
        at = [t[-1] - LAST_S, t[-1] - LAST_S / 2, t[-1]]
        print(name + ": " + "; ".join(f"{k} " + " / ".join(f"{np.interp(x, t, r[k]):.3g}" for x in at) for k in KEYS))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = (("HR bpm", "hr_bpm"), ("VO2 ml/kg/min", "vo2_ml_kg_min"), ("breaths/min", "respiration_rate_bpm"),
              ("EPOC ml/kg", "epoc_ml_kg"), ("fatigue", "fatigue"),
              ("face: mouth_open (solid), jawOpen (dashed)", "mouth_open"))
    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5))
    axes = axes.ravel()
    for ax, (label, k) in zip(axes, panels):
        for (name, r), color in zip(runs.items(), ("C7", "C3")):
            t = r["time_s"]
            last = t >= t[-1] - LAST_S - 20.0  # the walk's last 20 s for context
            ax.plot(t[last] - t[-1], r[k][last], color=color, lw=1.5, label=name)
            if k == "mouth_open":
                ax.plot(t[last] - t[-1], r["arkit_jawOpen"][last], color=color, lw=0.6, ls="--")
        ax.axvline(-LAST_S, color="k", lw=0.5, ls=":")
        ax.set_title(label, fontsize=9)
        if ax in axes[3:]:
            ax.set_xlabel("s before the end")
    axes[0].legend(fontsize=8)
    fig.suptitle("winded physiology --demo: the last minute, standing (after the 20-s sprint and a 45-s walk; dotted: its start)", fontsize=10)
    fig.tight_layout()
    args.output.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.output.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=70)
    os.replace(tmp, args.output)
    print(f"plot: {args.output}")


if __name__ == "__main__":
    main()
