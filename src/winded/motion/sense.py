"""Does a motion make sense?  Checks of what a reader accepted against what human bodies are
and do, each giving one warning line with what was measured (docs/motion.md, section 9).

- `skeleton_warnings`: stature, where the feet are relative to the floor (y = 0), limb
  segment lengths relative to stature and between sides.
- `frame_time_warnings`: a header frame time that the motion contradicts (section 9).

By hand on numpy: the checks are a few percentiles and norms over the clip.
"""
from __future__ import annotations

import numpy as np

# Adult stature: the world's national means are 1.50-1.83 m (NCD-RisC 2016, eLife 5:e13410),
# with a standard deviation of about 7 cm: 1.3 m is 3 SD below the shortest mean, 2.2 m 5 SD
# above the tallest.  The shared clips measure 1.43-1.78 m.
STATURE_RANGE_M = (1.3, 2.2)
# Lowest joint per frame, 5th percentile over frames: on the shared clips -0.01 to +0.22 m
# (toe joints sit a few cm above the sole; 003_01 walks on raised terrain).
FLOOR_RANGE_M = (-0.25, 0.5)
# Limb segments as fractions of stature: Drillis & Contini (1966) as drawn in Winter (2009),
# Biomechanics and Motor Control of Human Movement, 4th ed., Fig. 4.1 (the same table as the
# live default humanoid).  On the shared clips the measured lengths are 0.76-1.20 of these
# (joint centres of three different rigs) and the two sides differ by at most 13 %.
SEGMENT_FRACTIONS = {
    "thigh": ("UpperLeg", "LowerLeg", 0.245),
    "shank": ("LowerLeg", "Foot", 0.246),
    "upper arm": ("UpperArm", "LowerArm", 0.186),
    "forearm": ("LowerArm", "Hand", 0.146),
}
SEGMENT_RATIO_RANGE = (0.6, 1.6)
SIDE_ASYMMETRY = 0.3  # left and right lengths differ by more than this fraction of the longer


def skeleton_warnings(positions_m: np.ndarray, index: dict, stature_m: float, source: str,
                      unit_note: str = "") -> list[str]:
    """Warning lines for a skeleton no adult has.

    positions_m : (F, J, 3) world joint positions, m, Y up
    index : canonical humanoid bone -> joint index (HumanoidMap.index; {} when not a humanoid)
    stature_m : the standing-height estimate (humanoid.estimate_standing_height)
    unit_note : how the length unit was chosen, quoted in the stature warning
    """
    out = []
    lo, hi = STATURE_RANGE_M
    if np.isfinite(stature_m) and not lo <= stature_m <= hi:
        out.append(f"{source}: the skeleton stands {stature_m:.2f} m tall{unit_note}; an adult is "
                   f"{lo:g}-{hi:g} m: if the unit is wrong pass --unit (cm, m, inch, mm, cmu), or --height")
    lowest = positions_m[:, :, 1].min(axis=1)
    floor = float(np.percentile(lowest, 5))
    lo, hi = FLOOR_RANGE_M
    if not lo <= floor <= hi:
        where = f"{-floor:.2f} m below" if floor < 0 else f"{floor:.2f} m above"
        out.append(f"{source}: the lowest joint is {where} the floor (y = 0) in 95 % of the frames; "
                   f"expected the feet near y = 0 ({lo:g} to {hi:g} m): check the root's position channels")
    if not index or not np.isfinite(stature_m) or stature_m <= 0:
        return out
    for name, (a, b, frac) in SEGMENT_FRACTIONS.items():
        lengths = {}
        for side in ("left", "right"):
            ja, jb = index.get(side + a), index.get(side + b)
            if ja is not None and jb is not None:
                lengths[side] = float(np.median(np.linalg.norm(positions_m[:, ja] - positions_m[:, jb], axis=1)))
        for side, length in lengths.items():
            ratio = length / (frac * stature_m)
            if not SEGMENT_RATIO_RANGE[0] <= ratio <= SEGMENT_RATIO_RANGE[1]:
                out.append(f"{source}: the {side} {name} is {length:.3f} m, {ratio:.2f} times the "
                           f"{frac * stature_m:.3f} m expected for a stature of {stature_m:.2f} m "
                           f"(Drillis & Contini); expected {SEGMENT_RATIO_RANGE[0]:g}-{SEGMENT_RATIO_RANGE[1]:g} times")
        if len(lengths) == 2:
            l, r = lengths["left"], lengths["right"]
            if abs(l - r) > SIDE_ASYMMETRY * max(l, r):
                out.append(f"{source}: the left {name} is {l:.3f} m and the right {r:.3f} m; expected the two "
                           f"within {100 * SIDE_ASYMMETRY:.0f} % of each other")
    return out
