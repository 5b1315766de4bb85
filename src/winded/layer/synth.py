"""A synthetic talking face, as winded.motion.synth is a synthetic workout: for demos, the
docs' pictures and tests, where no recorded performance ships with winded.

`talking_face(duration_s, fps, seed) -> (time_s, weights (F, 52), phrases [(start_s, end_s)], talking (F,) bool)`:
phrases of 1.4-2.6 s (syllables moving the jaw at ~4.4 per second, some lip rounding, a slight
smile, brow emphasis) separated by pauses of 0.45-0.9 s, and blinks every 3.7 s.  The numbers
are winded's choice of an ordinary conversational rhythm (about 4-5 syllables per second).
"""
from __future__ import annotations

import numpy as np


def talking_face(duration_s: float = 20.0, fps: float = 60.0, seed: int = 1):
    from winded.retarget import ARKIT_INDEX

    rng = np.random.default_rng(seed)
    t = np.arange(0, duration_s, 1 / fps)
    w = np.zeros((t.size, 52))
    phrases, s = [], 0.5
    while s < duration_s - 1:
        length = rng.uniform(1.4, 2.6)
        phrases.append((s, min(s + length, duration_s - 0.3)))
        s += length + rng.uniform(0.45, 0.9)
    talking = np.zeros(t.size, bool)
    for a, b in phrases:
        talking |= (t >= a) & (t < b)
    syllables = np.abs(np.sin(2 * np.pi * 2.2 * t + 0.7))
    w[:, ARKIT_INDEX["jawOpen"]] = talking * (0.08 + 0.3 * syllables)
    w[:, ARKIT_INDEX["mouthFunnel"]] = talking * 0.2 * np.clip(np.sin(2 * np.pi * 0.9 * t), 0, 1)
    w[:, ARKIT_INDEX["mouthSmileLeft"]] = w[:, ARKIT_INDEX["mouthSmileRight"]] = talking * 0.1
    w[:, ARKIT_INDEX["browInnerUp"]] = talking * 0.1 * np.clip(np.sin(2 * np.pi * 0.3 * t), 0, 1)
    w[:, ARKIT_INDEX["eyeBlinkLeft"]] = w[:, ARKIT_INDEX["eyeBlinkRight"]] = (np.mod(t, 3.7) < 0.12) * 1.0
    return t, w, phrases, talking
