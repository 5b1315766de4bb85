"""Expression stage speed: the rules engine offline over a long session (frames per second),
per frame in the live (streaming) path, and the learned SVR engine's own vectorized RBF
evaluation against scikit-learn's `SVR.predict` on the same model (the peer).

    python bench/expression.py [--minutes 40]
"""
from __future__ import annotations

import sys
from pathlib import Path

import argparse
import time

import numpy as np

from winded.character import Character
from winded.expression import StreamingExpression, express
from winded.expression.learned import rbf_decision
from winded.pipeline import ClipSpec, animate

sys.path.insert(0, str(Path(__file__).resolve().parent))
from conditions import best_of, run  # noqa: E402
from winded.motion.synth import workout


CLOCK = time.process_time  # CPU seconds of this process (all its threads): on a shared machine
                           # wall-clock times mostly measure the other processes


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=40.0)
    args = ap.parse_args()
    char = Character()
    motion = workout(fps=30.0)
    loops = max(1, int(round(args.minutes * 60 / motion.duration_s)))
    session = animate([ClipSpec(motion=motion, loop=loops)], char, fps=30.0)
    mech, phys = session.mechanics, session.physiology
    n = len(session.time_s)
    cpu, _ = best_of(lambda: express(mech, phys, char), clock=CLOCK)
    print("times: CPU seconds of this process (best of 3)")
    print(f"offline rules engine: {n} frames ({n / 30 / 60:.0f} min at 30 fps) in {cpu * 1e3:.0f} ms "
          f"= {n / cpu:,.0f} frames/s")

    from winded.mechanics import MechanicsFrame

    stream = StreamingExpression(char, body_mass_kg=mech.body_mass_kg, displaced_mass_kg=mech.displaced_mass_kg)
    m = min(n, 3000)
    regions = {k: v[:m] for k, v in mech.power_w_by_region.items()}
    mframes = [MechanicsFrame(t_s=float(mech.time_s[i]), power_w=float(mech.power_w[i]),
                              power_w_per_kg=float(mech.power_w_per_kg[i]), work_j=float(mech.work_j[i]),
                              power_w_by_region={k: float(v[i]) for k, v in regions.items()})
               for i in range(m)]
    pframes = [_phys_frame(phys, i) for i in range(m)]
    t0 = CLOCK()
    for i in range(m):
        stream.push(mframes[i], pframes[i], 1 / 30)
    per = (CLOCK() - t0) / m
    print(f"live (streaming) rules engine: {per * 1e3:.3f} ms per frame over {m} frames")

    from sklearn.svm import SVR

    rng = np.random.default_rng(0)
    X = rng.normal(size=(2000, 4))
    y = np.sin(X[:, 0]) + 0.1 * rng.normal(size=2000)
    model = SVR(C=100.0, gamma=0.5).fit(X, y)
    Xq = rng.normal(size=(200_000, 4))
    ours, _ = best_of(lambda: rbf_decision(Xq, model.support_vectors_, model.dual_coef_[0], float(model.intercept_[0]), 0.5), clock=CLOCK)
    theirs, _ = best_of(lambda: model.predict(Xq), clock=CLOCK)
    diff = np.max(np.abs(rbf_decision(Xq, model.support_vectors_, model.dual_coef_[0], float(model.intercept_[0]), 0.5)
                         - model.predict(Xq)))
    print(f"SVR ({len(model.support_vectors_)} support vectors) on {len(Xq):,} frames: winded {ours * 1e3:.0f} ms, "
          f"scikit-learn predict {theirs * 1e3:.0f} ms (ratio {theirs / ours:.2f}), max difference {diff:.1e}")


def _phys_frame(phys, i):
    from winded.physiology import PhysiologyFrame
    from dataclasses import fields

    return PhysiologyFrame(**{f.name: float(getattr(phys, f.name)[i]) for f in fields(PhysiologyFrame)
                              if hasattr(phys, f.name)})


if __name__ == "__main__":
    run(main)
