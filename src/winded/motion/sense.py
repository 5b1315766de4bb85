"""Does a motion make sense?  Checks of what a reader accepted against what human bodies are
and do, each giving one warning line with what was measured (docs/motion.md, section 9).

- `skeleton_warnings`: stature, where the feet are relative to the floor (y = 0), limb
  segment lengths relative to stature and between sides.
- `frame_time_warnings`: a header frame time that the motion contradicts (section 9).

By hand on numpy: the checks are a few percentiles and norms over the clip.
"""
from __future__ import annotations

import numpy as np

from winded import dsp  # np.median / np.percentile import numpy.ma (0.1-0.4 s)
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
    floor = float(dsp.percentile(lowest, 5))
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
                lengths[side] = float(dsp.median(np.linalg.norm(positions_m[:, ja] - positions_m[:, jb], axis=1)))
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


# ----------------------------------------------------------------------------- frame time
G_M_S2 = 9.80665
# Flight phases (every joint off the ground): the body falls freely, so the vertical
# acceleration of its centre (here the mean height of the humanoid bones) is -g whatever the
# motion.  A phase counts when the lowest joint stays FLIGHT_CLEARANCE_M above the clip's floor
# (5th percentile of the per-frame lowest joint) for FLIGHT_MIN_FRAMES frames, the centre rises
# and falls by FLIGHT_MIN_RISE_M, and a parabola explains FLIGHT_MIN_R2 of its height.  On the
# shared clips this keeps the jumps of 001_01 (10 phases, 1.14-1.31 g), 13_29 (0.91-1.07 g),
# 002_04 and 131_03 (1.10, 0.84 g) and rejects every hanging, climbing and uneven-floor stretch
# (001_14, 003_01, 131_01: R^2 0.26-0.88).
FLIGHT_CLEARANCE_M = 0.04
FLIGHT_MIN_FRAMES = 5
FLIGHT_MIN_RISE_M = 0.05
FLIGHT_MIN_R2 = 0.98
FLIGHT_MIN_PHASES = 2
# Gait: Alexander's dynamic similarity of legged locomotion, stride length / leg length =
# 2.3 (v^2 / g l)^0.3 (Alexander 1976, Nature 261:129; Alexander & Jayes 1983).  The constant
# c = (L / l) / Fr^0.3 measured here on the shared locomotion clips at their true rates is
# 2.07-2.97 (002_03 run 2.07, 002_01 walk 2.42, 003_01 2.44, 007_12 2.45, 007_04 slow walk
# 2.97; Alexander's 2.3); GAIT_C is their geometric middle.  A frame time k times too long
# divides the speed by k and multiplies c by k^0.6, so the rate the gait implies is the stated
# rate times (c / GAIT_C)^(1 / 0.6): 0.74-1.33 times the true rate on those clips.
GAIT_C = 2.48
GAIT_MIN_AUTOCORR = 0.4    # the feet's fore-aft alternation repeats (0.45-0.63 on those clips)
GAIT_MIN_STRIDE_LEGS = 0.8  # strides of at least 0.8 leg lengths: walking or running, not shuffling
# Warn when the motion implies a rate outside this factor of the stated one: real clips give
# 0.74-1.33 (gait) and 0.92-1.05 (flights); the usual mislabels are a factor 2 (60 for 120,
# 30 for 60) or more (25 for 120: 4.8), which the gait shows as 1.63 or more and 0.66 or less.
RATE_FACTOR_RANGE = (0.7, 1.45)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def flight_gravity(positions_m: np.ndarray, dt_s: float, index: dict) -> tuple[float, int]:
    """(median apparent gravity in units of g over the clip's flight phases, their number);
    (nan, n) when fewer than FLIGHT_MIN_PHASES."""
    lowest = positions_m[:, :, 1].min(axis=1)
    floor = dsp.percentile(lowest, 5)
    centre = positions_m[:, sorted(set(index.values())), 1].mean(axis=1)
    gs = []
    for a, b in _runs(lowest > floor + FLIGHT_CLEARANCE_M):
        if b - a < FLIGHT_MIN_FRAMES:
            continue
        t = np.arange(b - a) * dt_s
        y = centre[a:b]
        if not np.all(np.isfinite(y)):  # coordinates so large that the mean overflowed
            continue
        coef = np.polyfit(t, y, 2)
        ss = float(((y - y.mean()) ** 2).sum())
        r2 = 1.0 - float(((y - np.polyval(coef, t)) ** 2).sum()) / max(ss, 1e-12)
        g = -2.0 * coef[0] / G_M_S2
        if g > 0 and r2 >= FLIGHT_MIN_R2 and np.ptp(y) >= FLIGHT_MIN_RISE_M:
            gs.append(g)
    return (float(dsp.median(gs)) if len(gs) >= FLIGHT_MIN_PHASES else float("nan")), len(gs)


def gait_constant(positions_m: np.ndarray, dt_s: float, index: dict):
    """Alexander's c = (stride / leg) / Fr^0.3 of a locomotion clip at frame time dt_s, with the
    stride length (m) and stride frequency (1/s); None when the clip is not steady locomotion."""
    need = ("hips", "leftUpperLeg", "leftLowerLeg", "leftFoot", "rightFoot")
    if any(k not in index for k in need):
        return None
    P = positions_m
    F = P.shape[0]
    leg = float(dsp.median(np.linalg.norm(P[:, index["leftUpperLeg"]] - P[:, index["leftLowerLeg"]], axis=1)
                          + np.linalg.norm(P[:, index["leftLowerLeg"]] - P[:, index["leftFoot"]], axis=1)))
    hip = P[:, index["hips"]][:, [0, 2]]
    v = np.gradient(hip, axis=0)                      # m per frame, horizontal
    w = max(3, min(F, int(round(1.0 / dt_s))))        # 1 s (as stated) moving mean: the heading
    kernel = np.ones(w) / w
    vs = np.stack([np.convolve(v[:, c], kernel, mode="same") for c in range(2)], axis=1)
    speed = np.linalg.norm(vs, axis=1)
    heading = vs / np.maximum(speed[:, None], 1e-12)
    sep = ((P[:, index["leftFoot"]] - P[:, index["rightFoot"]])[:, [0, 2]] * heading).sum(axis=1)
    sep = sep - sep.mean()
    n = 1 << int(np.ceil(np.log2(2 * F)))
    spec = np.fft.rfft(sep, n)
    ac = np.fft.irfft(spec * np.conj(spec), n)[:F]
    if not (np.isfinite(ac[0]) and ac[0] > 0):
        return None
    ac = ac / ac[0]
    neg = np.flatnonzero(ac < 0)
    if not neg.size:
        return None
    k0 = int(neg[0])
    stop = min(F // 2, 4 * k0 + 2)                    # at least two strides in the clip
    if stop <= k0 + 1:
        return None
    stride = k0 + int(np.argmax(ac[k0:stop]))
    if ac[stride] < GAIT_MIN_AUTOCORR:
        return None
    v_frame = float(dsp.median(speed))                  # m per frame
    stride_m = v_frame * stride
    if stride_m < GAIT_MIN_STRIDE_LEGS * leg:
        return None
    froude = (v_frame / dt_s) ** 2 / (G_M_S2 * leg)
    return (stride_m / leg) / froude ** 0.3, stride_m, 1.0 / (stride * dt_s)


def frame_time_warnings(positions_m: np.ndarray, dt_s: float, index: dict, source: str,
                        stated: str = "the header's Frame Time") -> list[str]:
    """A warning line when the motion's own clocks disagree with the frame time: free fall in
    flight phases (gravity), and the stride-speed relation of walking and running."""
    if not index or positions_m.shape[0] < 4 * FLIGHT_MIN_FRAMES:
        return []
    fps = 1.0 / dt_s
    evidence, factors = [], []
    g, n = flight_gravity(positions_m, dt_s, index)
    if np.isfinite(g):
        k = float(np.sqrt(1.0 / g))
        if not RATE_FACTOR_RANGE[0] <= k <= RATE_FACTOR_RANGE[1]:
            evidence.append(f"in its {n} flight phases the body falls at {g:.2f} g, free fall (1 g) at "
                            f"{fps * k:.0f} fps")
            factors.append(k)
    gait = gait_constant(positions_m, dt_s, index)
    if gait is not None:
        c, stride_m, stride_hz = gait
        k = float((c / GAIT_C) ** (1 / 0.6))
        if not RATE_FACTOR_RANGE[0] <= k <= RATE_FACTOR_RANGE[1]:
            evidence.append(f"its gait ({stride_m:.2f} m strides at {stride_hz:.2f} per s) is a human's "
                            f"(Alexander's stride-speed relation) at about {fps * k:.0f} fps")
            factors.append(k)
    if not evidence:
        return []
    est = fps * float(np.exp(np.mean(np.log(factors))))
    return [f"{source}: {stated} {dt_s:.6g} s ({fps:.4g} fps) is contradicted by the motion: "
            f"{'; '.join(evidence)}; pass --fps with the capture rate (the motion suggests about {est:.0f})"]
