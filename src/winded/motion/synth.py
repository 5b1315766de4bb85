"""A procedurally animated humanoid: stands, walks, brisk-walks, runs, sprints and recovers.

The built-in workout of `winded demo` (no input file needed) and a source of clips with a
known speed for tests.  The skeleton uses Mixamo bone names without prefix (Hips, Spine,
Spine1, Spine2, Neck, Head, LeftShoulder, LeftArm, LeftForeArm, LeftHand, LeftHandMiddle1,
LeftUpLeg, LeftLeg, LeftFoot, LeftToeBase, ... with End Sites named `<parent>_End`), Y up,
facing +Z, the character's left on +X, rest pose standing with the arms hanging (all rest
rotations identity, as in BVH).  Joint angles are generated per frame from a gait phase and
a handful of speed-dependent amplitudes, then `winded.motion.fk.forward_kinematics` builds
the same `Motion` type the BVH reader returns.  The local transforms are kept in
`Motion.info["local_rotations_xyzw"]` (F, J, 4) and `info["local_translations_m"]` (F, J, 3)
so that `winded replay` can stream them.

Gait model (every number is a rounded typical value, sources in comments):
* speed per activity: walk 1.4 m/s, brisk walk 1.9 m/s, run 3.0 m/s, sprint 6.0 m/s;
* cadence from speed (steps/min): 105 at 1.4 m/s and 123 at 1.9 m/s (Winter 1991, The
  Biomechanics and Motor Control of Human Gait, natural and fast cadence), about 160 at
  3.0 m/s and 190 at 6 m/s (running step rates, Cavanagh & Kram 1989 MSSE 21:467 report
  ~1.4 strides/s at 3-4 m/s; sprint step rates rise to ~3.2 steps/s at 6 m/s, Weyand et al.
  2000 J Appl Physiol 89:1991); stride length = speed / stride frequency;
* legs: each footfall is planted on the floor ahead of the hip (a fraction of the stance
  travel), the foot stays flat, then from mid-stance (heel-off ~31 % of the cycle, Perry
  1992, Gait Analysis) rolls over the toe tip with a heel rise that accelerates up to
  toe-off (72-74 deg walking, 45-50 deg running); the swing starts with the rocker's
  velocity and pitch rate (no kink at toe-off), lifts the ankle in one early-swing bump
  (walking: peak ~20 cm at ~30 % of swing, as in 002_01/007_04) and brings it to the next
  footfall on a time-warped cubic, so that the ankle's forward speed peaks late in swing
  after the knee's (proximal-to-distal, as in 002_01); a walking foot lands at rest, a
  running one at half the ground speed (002_03 shows no terminal retraction); a two-link
  inverse kinematics gives hip and knee angles.  Stance fractions: ~0.62 walking (Winter
  1991), 0.36 running at 3 m/s, 0.25 sprinting (Novacheck 1998, Gait & Posture 7:77);
* pelvis height: running, as high as the stance legs reach (with the compression of the
  stance knee, 42-45 deg, Novacheck 1998), never above standing height, flights on a
  ballistic arc (apex g T^2 / 8); walking, a sinusoid at the step frequency, highest at
  mid-stance, lowest in double support, 4.3 cm peak to peak at 1.4 m/s and 5.5 cm at
  1.9 m/s (vertical CoM excursion 2.7 cm at 0.7 m/s to 4.8 cm at 1.6 m/s, Orendurff et al.
  2004, J Rehabil Res Dev 41:829), lowered until the flat stance feet reach the floor (the
  first version's min-of-reach pelvis had 6.6 cm saw-tooth cusps that flexed and
  re-extended the trailing knee in double support).  Measured peak-to-peak pelvis travel:
  4.6 cm walking, 6.0 cm brisk walking, 6.5 cm running, 10.4 cm sprinting;
* pelvic list: once per stride, the swing side lowest at loading response (Winter 1991);
* arms and trunk: shoulder swing, elbow flexion, trunk lean, pelvis rotation and list
  interpolated in speed between walking (Winter 1991) and running/sprinting (Novacheck 1998)
  values, arm swing growing with speed, opposite to the same-side leg;
* transitions: speed, cadence and amplitudes follow the plan through a 3 s raised-cosine
  blend (accelerations up to ~3 m/s^2, a sprint start's order of magnitude);
* standing: quiet breathing sway (0.25 Hz, 12-15 breaths/min per DESIGN.md).

Written by hand: no library generates parametric gait kinematics on a BVH-style skeleton.
Vectorized over frames (the FK loop runs over the 29 joints only): the 5.3-minute default
workout at 30 fps costs ~0.2 s of CPU to build (docs/mechanics.md).
"""
from __future__ import annotations

import numpy as np

from winded.dsp import running_min
from winded.errors import ParameterError, check_range
from winded.motion.types import Motion, Skeleton

ACTIVITIES = ("stand", "walk", "brisk_walk", "run", "sprint")
ACTIVITY_SPEED_M_S = {"stand": 0.0, "walk": 1.4, "brisk_walk": 1.9, "run": 3.0, "sprint": 6.0}
# "recover" is standing after effort: same kinematics as stand
_ALIASES = {"recover": "stand", "rest": "stand", "brisk": "brisk_walk", "jog": "run"}

# ~5.3 min: warm-up stand, walk, brisk walk, run, sprint, walk, stand to recover
DEFAULT_PLAN: tuple[tuple[str, float], ...] = (
    ("stand", 30.0), ("walk", 60.0), ("brisk_walk", 45.0), ("run", 60.0),
    ("sprint", 20.0), ("walk", 45.0), ("stand", 60.0),
)

# canonical humanoid bone -> synth joint name (what winded.humanoid finds for Mixamo names)
CANONICAL_NAMES = {
    "hips": "Hips", "spine": "Spine", "chest": "Spine1", "upperChest": "Spine2", "neck": "Neck", "head": "Head",
    **{f"{s}{c}": f"{S}{m}" for s, S in (("left", "Left"), ("right", "Right")) for c, m in (
        ("Shoulder", "Shoulder"), ("UpperArm", "Arm"), ("LowerArm", "ForeArm"), ("Hand", "Hand"),
        ("UpperLeg", "UpLeg"), ("LowerLeg", "Leg"), ("Foot", "Foot"), ("Toes", "ToeBase"))},
}

# Rest offsets as fractions of standing height H (Winter 2009, Biomechanics and Motor Control
# of Human Movement, Fig. 4.1 after Drillis & Contini 1966: hip 0.530 H, knee 0.285 H, ankle
# 0.039 H, shoulder 0.818 H, chin 0.870 H, shoulder width 0.259 H, hip width 0.191 H, upper arm
# 0.186 H, forearm 0.146 H, hand 0.108 H, foot length 0.152 H).
_J = [  # name, parent, offset / H (x left, y up, z forward)
    ("Hips", None, (0.0, 0.530, 0.0)),
    ("Spine", "Hips", (0.0, 0.050, -0.005)),
    ("Spine1", "Spine", (0.0, 0.080, 0.0)),
    ("Spine2", "Spine1", (0.0, 0.080, 0.0)),
    ("Neck", "Spine2", (0.0, 0.078, 0.0)),
    ("Head", "Neck", (0.0, 0.052, 0.01)),
    ("Head_End", "Head", (0.0, 0.130, 0.0)),
    ("LeftShoulder", "Spine2", (0.020, 0.060, 0.0)),
    ("LeftArm", "LeftShoulder", (0.109, 0.018, 0.0)),
    ("LeftForeArm", "LeftArm", (0.0, -0.186, 0.0)),
    ("LeftHand", "LeftForeArm", (0.0, -0.146, 0.0)),
    ("LeftHandMiddle1", "LeftHand", (0.0, -0.050, 0.005)),
    ("LeftHandMiddle1_End", "LeftHandMiddle1", (0.0, -0.058, 0.0)),
    ("RightShoulder", "Spine2", (-0.020, 0.060, 0.0)),
    ("RightArm", "RightShoulder", (-0.109, 0.018, 0.0)),
    ("RightForeArm", "RightArm", (0.0, -0.186, 0.0)),
    ("RightHand", "RightForeArm", (0.0, -0.146, 0.0)),
    ("RightHandMiddle1", "RightHand", (0.0, -0.050, 0.005)),
    ("RightHandMiddle1_End", "RightHandMiddle1", (0.0, -0.058, 0.0)),
    ("LeftUpLeg", "Hips", (0.090, -0.030, 0.0)),
    ("LeftLeg", "LeftUpLeg", (0.0, -0.215, 0.0)),
    ("LeftFoot", "LeftLeg", (0.0, -0.246, 0.0)),
    ("LeftToeBase", "LeftFoot", (0.0, -0.029, 0.080)),
    ("LeftToeBase_End", "LeftToeBase", (0.0, 0.0, 0.037)),
    ("RightUpLeg", "Hips", (-0.090, -0.030, 0.0)),
    ("RightLeg", "RightUpLeg", (0.0, -0.215, 0.0)),
    ("RightFoot", "RightLeg", (0.0, -0.246, 0.0)),
    ("RightToeBase", "RightFoot", (0.0, -0.029, 0.080)),
    ("RightToeBase_End", "RightToeBase", (0.0, 0.0, 0.037)),
]
NAMES = tuple(n for n, _, _ in _J)
_IDX = {n: i for i, n in enumerate(NAMES)}
PARENTS = np.array([-1 if p is None else _IDX[p] for _, p, _ in _J], dtype=np.int64)
_OFFSETS_PER_H = np.array([o for _, _, o in _J], dtype=float)
IS_END_SITE = np.array([n.endswith("_End") for n in NAMES])

# speed-indexed gait parameters (deg unless noted); columns = speeds below
_V = np.array([0.0, 1.4, 1.9, 3.0, 6.0])
_CADENCE_SPM = np.array([70.0, 105.0, 123.0, 160.0, 190.0])      # steps/min (see docstring)
# legs (columns = speeds _V): stance fraction of the stride (Winter 1991: ~0.62 walking;
# Novacheck 1998: ~0.36 running at 3 m/s, ~0.25 sprinting); footfall ahead of the hip joint as a
# fraction of the stance travel; heel-off as a fraction of stance; foot pitch at touchdown
# (negative: toes up, heel strike) and toe-off, deg; swing lift of the ankle, m (H = 1.75 m);
# stance-knee flexion at touchdown and mid-stance, deg (Winter 1991; Novacheck 1998).
# Walking values were tuned against real captures (docs/mechanics.md, "procedural workout"):
# footfall 0.30 of the stance travel ahead (ankle 0.30 m ahead of the hip at touchdown; 002_01
# 0.32 m, 007_04 0.40 m), heel-off at half stance (Perry 1992: terminal stance from 31 % of the
# cycle), toe-off pitch 72 deg (ankle 0.52 m behind the hip at toe-off; 002_01 0.46 m, 007_04
# 0.50 m), early-swing lift bump (lift_skew: its peak at 1 - 0.5^skew of the swing), heel
# brought down over heel_down of the swing, swing time warp (see _animate), pelvis bob m peak
# to peak (walking only; Orendurff et al. 2004, see the module docstring)
_GAIT = {
    "duty": [0.62, 0.62, 0.60, 0.36, 0.25],
    "touchdown_ahead": [0.30, 0.30, 0.31, 0.27, 0.22],
    "heel_off": [0.5, 0.5, 0.5, 0.45, 0.35],
    "touchdown_deg": [0, -15, -17, -5, 5],
    "toe_off_deg": [0, 72, 74, 45, 50],
    "swing_lift_m": [0.0, 0.07, 0.08, 0.22, 0.38],
    "lift_skew": [0.5, 0.5, 0.5, 0.7, 0.6],
    "heel_down": [0.8, 0.8, 0.75, 0.6, 0.6],
    "swing_warp": [1.3, 1.3, 1.3, 1.0, 1.0],
    "knee_td_deg": [2, 4, 5, 20, 25],
    "knee_mid_deg": [2, 15, 18, 42, 45],
    "bob_m": [0.0, 0.043, 0.055, 0.0, 0.0],
}
# arms and trunk, deg: Winter 1991 (walk), Novacheck 1998 (run, sprint); rounded.  Shoulder
# swing at 3 m/s lowered from 35 to 28 deg: upper-arm sagittal range then 57 deg against 63 in
# 002_03 (run), 24 walking against 21-37 in 002_01/007_04, 41 brisk against 47 in 007_12
_P = {
    "shoulder_amp": [0, 12, 20, 28, 50], "shoulder_mean": [0, -2, -3, 0, 5],
    "elbow_mean": [6, 18, 28, 85, 95], "elbow_amp": [0, 6, 10, 12, 22],
    "trunk_lean": [0, 2, 4, 7, 12], "pelvis_yaw": [0, 5, 6, 8, 10], "pelvis_list": [0, 4, 5, 5, 4],
}
_BLEND_S = 3.0                                                    # transition blend width, s


def _normalize_plan(plan) -> list[tuple[str, float]]:
    out = []
    try:
        items = list(plan)
    except TypeError:
        raise ParameterError("plan must be a list of (activity, duration_s) pairs") from None
    if not items:
        raise ParameterError("plan must contain at least one (activity, duration_s) pair")
    for k, item in enumerate(items):
        try:
            act, dur = item
        except (TypeError, ValueError):
            raise ParameterError(f"plan item {k}: expected (activity, duration_s), got {item!r}") from None
        act = _ALIASES.get(str(act), str(act))
        if act not in ACTIVITIES:
            raise ParameterError(f"plan item {k}: activity must be one of {', '.join(ACTIVITIES)}, got {item[0]!r}")
        out.append((act, check_range(f"plan item {k} duration", dur, 0.1, 36000, unit="s")))
    return out


def activity_track(plan, time_s) -> np.ndarray:
    """Activity label (str) of every time in `time_s` (s) under `plan` [shape=(F,)]."""
    plan = _normalize_plan(plan)
    t = np.asarray(time_s, dtype=float)
    ends = np.cumsum([d for _, d in plan])
    k = np.clip(np.searchsorted(ends, t, side="right"), 0, len(plan) - 1)
    return np.asarray([a for a, _ in plan])[k]


def _smooth(x: np.ndarray, fps: float) -> np.ndarray:
    """Raised-cosine blend of a step signal (edges held), width _BLEND_S."""
    n = max(int(round(_BLEND_S * fps)), 1)
    if n < 3 or x.size < 2:
        return x
    w = np.hanning(n + 2)[1:-1]
    w /= w.sum()
    pad = n // 2 + 1
    xp = np.concatenate([np.full(pad, x[0]), x, np.full(pad, x[-1])])
    return np.convolve(xp, w, mode="same")[pad:-pad]


def _euler_yxz_to_quat(euler: np.ndarray) -> np.ndarray:
    """Intrinsic Y-X-Z Euler angles (..., 3) [yaw, flexion, abduction] rad -> quaternions (..., 4).

    Same convention as scipy's Rotation.from_euler("YXZ") (checked in tests/test_synth.py),
    written out because from_euler costs ~0.3 s for a 5-minute workout and this ~10 ms.
    """
    from winded.motion.fk import quat_multiply

    h = 0.5 * euler
    c, s = np.cos(h), np.sin(h)
    z = np.zeros(euler.shape[:-1])
    qy = np.stack([z, s[..., 0], z, c[..., 0]], axis=-1)
    qx = np.stack([s[..., 1], z, z, c[..., 1]], axis=-1)
    qz = np.stack([z, z, s[..., 2], c[..., 2]], axis=-1)
    return quat_multiply(quat_multiply(qy, qx), qz)


def _interp_ext(tt: np.ndarray, t: np.ndarray, z: np.ndarray, v: np.ndarray) -> np.ndarray:
    """z(tt) by linear interpolation, continued before t[0] and after t[-1] at the end speeds
    v[0], v[-1] (strides that began before the clip or end after it)."""
    out = np.interp(tt, t, z)
    out = np.where(tt < t[0], z[0] + v[0] * (tt - t[0]), out)
    return np.where(tt > t[-1], z[-1] + v[-1] * (tt - t[-1]), out)


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def workout(plan=DEFAULT_PLAN, *, fps: float = 30.0, height_m: float = 1.75, seed: int = 0) -> Motion:
    """The procedural workout as a Motion.

    plan : sequence of (activity, duration_s), activity in ACTIVITIES ("recover" = "stand")
    fps : frames per second in [10, 240]
    height_m : standing height in [1.2, 2.2] m (the skeleton scales with it)
    seed : styling variation (amplitudes +-5 %, a phase offset), non-negative int
    """
    plan = _normalize_plan(plan)
    fps = check_range("fps", fps, 10, 240, unit="Hz")
    H = check_range("height", height_m, 1.2, 2.2, unit="m")
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError(f"seed must be a non-negative integer, got {seed!r}")
    total = sum(d for _, d in plan)
    F = max(int(round(total * fps)), 2)
    t = np.arange(F) / fps
    acts = activity_track(plan, t)
    target_v = np.array([ACTIVITY_SPEED_M_S[a] for a in acts])
    v = _smooth(target_v, fps)
    return _animate(v, t, fps, H, seed, source=f"<generated workout {len(plan)} parts, {total:.0f} s>",
                    extra={"plan": [list(p) for p in plan]})


def clip(activity: str, duration_s: float, *, fps: float = 30.0, height_m: float = 1.75, seed: int = 0) -> Motion:
    """One activity at steady state (no ramps) for `duration_s` seconds."""
    return workout([(activity, duration_s)], fps=fps, height_m=height_m, seed=seed)


def _cycle_times(phase_leg: np.ndarray, t: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Times at which a leg's phase (monotonic, cycles) crosses the integers k (extrapolated
    linearly before the first / after the last frame)."""
    rate = (phase_leg[-1] - phase_leg[0]) / max(t[-1] - t[0], 1e-9) if t.size > 1 else 1.0
    out = np.interp(k, phase_leg, t)
    lo, hi = k < phase_leg[0], k > phase_leg[-1]
    out = np.where(lo, t[0] - (phase_leg[0] - k) / max(rate, 1e-9), out)
    return np.where(hi, t[-1] + (k - phase_leg[-1]) / max(rate, 1e-9), out)


def _animate(v: np.ndarray, t: np.ndarray, fps: float, H: float, seed: int, source: str, extra: dict) -> Motion:
    from winded.motion.fk import forward_kinematics, quat_rotate

    rng = np.random.default_rng(seed)
    F, J = t.size, len(NAMES)
    dt = 1.0 / fps
    s = H / 1.75  # lengths in metres below are for a 1.75 m person
    style = 1.0 + 0.05 * rng.uniform(-1, 1, size=len(_P))
    par = {k: np.interp(v, _V, np.asarray(a, dtype=float)) * style[i] for i, (k, a) in enumerate(_P.items())}
    rad = {k: np.deg2rad(a) for k, a in par.items()}
    gp = {k: np.interp(v, _V, np.asarray(a, dtype=float)) for k, a in _GAIT.items()}
    cadence = np.interp(v, _V, _CADENCE_SPM)
    stride_hz = cadence / 120.0
    phase = np.cumsum(stride_hz) * dt + rng.uniform(0, 1)           # cycles; left touchdown at integers
    g = _smoothstep((v - 2.0) / 0.6)                                # walk (0) -> run (1)
    gait = np.clip(v / 0.6, 0.0, 1.0)                               # 0 standing -> 1 moving
    phases = {"Left": phase, "Right": phase + 0.5}

    euler = np.zeros((F, J, 3))  # intrinsic Y (yaw), X (flexion), Z (abduction), rad

    def setj(name, x=None, y=None, z=None):
        j = _IDX[name]
        if y is not None:
            euler[:, j, 0] = y
        if x is not None:
            euler[:, j, 1] = x
        if z is not None:
            euler[:, j, 2] = z

    # ---- pelvis, spine, head ------------------------------------------------------------
    pL = np.mod(phase, 1.0)
    yaw = rad["pelvis_yaw"] * np.sin(2 * np.pi * pL)
    # pelvic obliquity: the swing side drops once per stride, most at loading response
    # (~15 % of the cycle, Winter 1991; Perry 1992) -- a stride-frequency wave, not twice it
    list_ = rad["pelvis_list"] * np.sin(2 * np.pi * (pL + 0.10)) * (1 - g)
    breath = np.deg2rad(0.6) * np.sin(2 * np.pi * 0.25 * t) * (1 - gait)
    lean = rad["trunk_lean"]
    pelvis_pitch = 0.3 * lean
    setj("Hips", y=yaw, x=pelvis_pitch, z=list_)
    setj("Spine", y=-0.3 * yaw, x=0.25 * lean + breath, z=-0.5 * list_)
    setj("Spine1", y=-0.5 * yaw, x=0.25 * lean + breath)
    setj("Spine2", y=-0.6 * yaw, x=0.2 * lean - breath)
    setj("Neck", y=0.2 * yaw, x=-0.4 * lean)
    setj("Head", y=0.2 * yaw, x=-0.5 * lean)
    # ---- arms: swing opposite to the same-side leg; slight abduction to clear the hips -----
    for side, sgn in (("Left", 1.0), ("Right", -1.0)):
        p = np.mod(phases[side], 1.0)
        sh = rad["shoulder_mean"] + rad["shoulder_amp"] * np.cos(2 * np.pi * (p - 0.5))
        el = rad["elbow_mean"] + rad["elbow_amp"] * np.cos(2 * np.pi * (p - 0.5))
        setj(f"{side}Arm", x=-sh, z=sgn * (np.deg2rad(8.0) + 0.5 * breath))
        setj(f"{side}ForeArm", x=-el)
        setj(f"{side}Hand", x=np.deg2rad(-5.0) * np.ones(F))
        setj(f"{side}HandMiddle1", x=-np.deg2rad(15.0 + 45.0 * g) * np.ones(F))

    # ---- legs: planted feet and two-link inverse kinematics --------------------------------
    l1, l2 = 0.215 * H, 0.246 * H                 # thigh, shank (hip joint -> knee -> ankle)
    ah = 0.039 * H                                # ankle height standing
    # the stance foot rolls over the toe tip (ToeBase_End): 0.029 H below and 0.117 H ahead of
    # the ankle, 0.010 H above the floor
    tip_a, tip_b, tip_y = 0.029 * H, 0.117 * H, 0.010 * H
    root_z = np.cumsum(v) * dt
    root_x = 0.010 * H * np.sin(2 * np.pi * pL) * (1 - g) * gait
    # the hip joints relative to the root (pelvis rotation applied)
    pelvis_q = _euler_yxz_to_quat(np.stack([yaw, pelvis_pitch, list_], axis=1))
    stride_len = v / stride_hz                    # m
    stance_len = v * gp["duty"] / stride_hz       # hip travel over one stance, m
    legs = {}
    for side in ("Left", "Right"):
        ph = phases[side]
        hip_rel = quat_rotate(pelvis_q, _OFFSETS_PER_H[_IDX[f"{side}UpLeg"]] * H)
        k = np.floor(ph)
        p = ph - k
        t_k = _cycle_times(ph, t, k)
        t_next = _cycle_times(ph, t, k + 1)

        hip_z = root_z + hip_rel[:, 2]

        def plant(tt):  # ankle z of the footfall at time tt: ahead of the hip by d_td
            return _interp_ext(tt, t, hip_z, v) + np.interp(tt, t, gp["touchdown_ahead"] * stance_len)
        z_td, z_next = plant(t_k), plant(t_next)
        # the timing and foot angles of a stride are those at its touchdown (so that a stride
        # does not change between stance and swing while the speed changes)
        at = lambda key, tt: np.interp(tt, t, gp[key])  # noqa: E731
        gait_k = np.interp(t_k, t, gait)
        duty = at("duty", t_k)
        p_ho = at("heel_off", t_k) * duty
        psi_to = np.deg2rad(at("toe_off_deg", t_k)) * gait_k
        psi_td = np.deg2rad(at("touchdown_deg", t_k)) * gait_k
        psi_td_next = np.deg2rad(at("touchdown_deg", t_next)) * np.interp(t_next, t, gait)
        stance = p < duty
        # (the heel rise accelerates up to toe-off, psi_to x^2, and the swing continues it: the
        # foot's plantarflexion velocity peaks near toe-off, Winter 1991; a rocker that stops at
        # toe-off kinks the thigh and knee there)
        # stance: foot flat from touchdown (pitch eases from psi_td to 0 over the first 15 %),
        # then the heel rises and the foot rolls over the toe tip (forefoot rocker)
        x_ho = np.clip((p - p_ho) / np.maximum(duty - p_ho, 1e-6), 0, 1)
        psi_st = np.where(p < p_ho, psi_td * (1 - _smoothstep(p / np.maximum(0.15 * duty, 1e-6))), psi_to * x_ho * x_ho)
        piv_z = z_td + tip_b
        az_st = piv_z + tip_a * np.sin(psi_st) - tip_b * np.cos(psi_st)
        ay_st = tip_y + tip_a * np.cos(psi_st) + tip_b * np.sin(psi_st)
        az_st = np.where(p < p_ho, z_td, az_st)
        ay_st = np.where(p < p_ho, ah, ay_st)
        # swing: from the toe-off pose to the next footfall, lifted
        z_to = piv_z + tip_a * np.sin(psi_to) - tip_b * np.cos(psi_to)
        y_to = tip_y + tip_a * np.cos(psi_to) + tip_b * np.sin(psi_to)
        xs = np.clip((p - duty) / np.maximum(1 - duty, 1e-6), 0, 1)
        t_to = _cycle_times(ph, t, k + duty)  # toe-off time (cadence may change within a stride)
        t_sw = np.maximum(t_next - t_to, 1e-6)
        # pitch rate (rad/s) and ankle velocity (m/s, world) at the end of the rocker
        w_to = 2 * psi_to * np.interp(t_to, t, stride_hz) / np.maximum(duty - p_ho, 1e-6)
        vz_to = (tip_a * np.cos(psi_to) + tip_b * np.sin(psi_to)) * w_to
        vy_to = (tip_b * np.cos(psi_to) - tip_a * np.sin(psi_to)) * w_to
        # lift peaks early in swing when lift_skew < 1 (the heel kick): warp 1 - (1 - x)^(1/skew)
        # walking (g = 0) uses sin^2 so the ankle leaves toe-off without a vertical velocity jump
        bump = np.sin(np.pi * (1 - (1 - xs) ** (1 / gp["lift_skew"])))
        lift = gp["swing_lift_m"] * s * gait * (g * bump + (1 - g) * bump * bump)
        # forward travel relative to the hip joint: a cubic Hermite from the toe-off position to the
        # next footfall; at the landing its slope matches a foot at rest on the ground (relative
        # speed -v), so the foot lands without a velocity jump, after swinging ahead and retracting
        r0 = z_to - _interp_ext(t_to, t, hip_z, v)
        r1 = z_next - _interp_ext(t_next, t, hip_z, v)
        # (toe-off: the ankle leaves with the rocker's velocity; landing: a walking heel lands
        # nearly at rest, a running foot still moving forward at about half the ground speed --
        # in 002_03 the ankle's lead on the hip peaks at touchdown, at 0.19 m, with no terminal
        # retraction; landing at rest made the synth foot overshoot 10 cm and come back)
        v_next = np.interp(t_next, t, v)
        m0, m1 = (vz_to - np.interp(t_to, t, v)) * t_sw, -(1 - 0.5 * np.interp(t_next, t, g)) * v_next * t_sw
        # the swing runs proximal to distal: the thigh flexes first, the ankle's forward speed
        # peaks late in swing and drops sharply into the landing (002_01: ankle speed peak at
        # ~75 % of swing, knee speed peak ~35 % earlier). A time warp u = x^a (a > 1) shifts the
        # cubic's speed to late swing; the end tangent is divided by a so the landing speed holds.
        a_w = gp["swing_warp"]
        xu = xs ** a_w
        x2, x3 = xu * xu, xu * xu * xu
        rel = (2 * x3 - 3 * x2 + 1) * r0 + (x3 - 2 * x2 + xu) * m0 + (-2 * x3 + 3 * x2) * r1 + (x3 - x2) * m1 / a_w
        az_sw = hip_z + rel
        # the raised heel of toe-off comes down over the first 60 % of the swing (Winter 1991:
        # the ankle is back near standing height by mid-swing), then the lift bump
        # (plus u (1 - u)^2 terms that carry the rocker's vertical and pitch rates into the swing)
        u_hd = np.clip(xs / gp["heel_down"], 0, 1)
        ay_sw = y_to + (ah - y_to) * _smoothstep(u_hd) + lift + vy_to * t_sw * gp["heel_down"] * u_hd * (1 - u_hd) ** 2
        u_ps = np.clip(xs / 0.55, 0, 1)
        psi_sw = psi_to + (psi_td_next - psi_to) * _smoothstep(u_ps) + w_to * t_sw * 0.55 * u_ps * (1 - u_ps) ** 2
        az = np.where(stance, az_st, az_sw)
        ay = np.where(stance, ay_st, ay_sw)
        psi = np.where(stance, psi_st, psi_sw)
        # stance-knee flexion (loading response / running compression) sets the usable leg length
        # walking: the loading-response peak comes at ~15 % of the cycle and the knee is nearly
        # straight again by heel-off (~40 %, Winter 1991): a sin^2 bump over the first 60 % of
        # stance; running: one compression peak at mid-stance (Novacheck 1998)
        xk = np.clip(p / np.maximum(duty * (0.6 + 0.4 * g), 1e-6), 0, 1)
        kshape = (1 - g) * np.sin(np.pi * xk) ** 2 + g * np.sin(np.pi * xk)
        kst = np.deg2rad(gp["knee_td_deg"] + (gp["knee_mid_deg"] - gp["knee_td_deg"]) * kshape)
        l_eff = np.sqrt(l1 ** 2 + l2 ** 2 + 2 * l1 * l2 * np.cos(kst))
        dz = az - (root_z + hip_rel[:, 2])
        reach = ay - hip_rel[:, 1] + np.sqrt(np.maximum(l_eff ** 2 - dz ** 2, 0.0))  # highest root y
        legs[side] = dict(hip_rel=hip_rel, az=az, ay=ay, psi=psi, stance=stance, reach=reach, p=p, flat=p < p_ho,
                          toe_flex=np.where(stance, 0.0, np.sin(np.pi * xs)))

    # pelvis height: as high as the stance legs allow; flights follow a ballistic arc from
    # take-off to landing with apex g T^2 / 8 (T = flight time)
    reach = np.full(F, np.inf)
    for lg in legs.values():
        reach = np.where(lg["stance"], np.minimum(reach, lg["reach"]), reach)
    has = np.isfinite(reach)
    idx = np.arange(F)
    if has.any():
        base = np.interp(idx, idx[has], reach[has])
        prev = np.maximum.accumulate(np.where(has, idx, -1))
        nxt = np.minimum.accumulate(np.where(has, idx, F)[::-1])[::-1]
        gap = (nxt - prev) * dt
        x = np.clip((idx - prev) / np.maximum(nxt - prev, 1), 0, 1)
        inside = (~has) & (prev >= 0) & (nxt < F)
        root_y = base + np.where(inside, 4.0 * (9.81 * gap ** 2 / 8.0) * x * (1 - x), 0.0)
    else:
        root_y = np.full(F, l1 + l2 + ah + 0.03 * H)
    # never above the standing height of the root (the heel rise lengthens the stance leg in
    # late stance; a real pelvis is then already falling)
    y_top = l1 + l2 + ah - _OFFSETS_PER_H[_IDX["LeftUpLeg"], 1] * H
    root_y = np.minimum(root_y, y_top)
    # the min() jumps where a constraining leg leaves the floor during speed changes: smooth it
    # over ~0.1 s (a stance foot may then miss the floor by a few mm; the soft-limited IK
    # below keeps the joints continuous)
    root_y = _smooth(root_y, fps * 0.1 / _BLEND_S)
    # walking: the min() of the stance legs' reach has cusps at double support (a 6.6 cm
    # peak-to-peak saw-tooth whose kinks flex and re-extend the trailing knee). Real pelvis
    # travel in walking is close to a sinusoid at the step frequency, highest at mid-stance,
    # lowest at double support, ~4-5 cm peak to peak (Orendurff et al. 2004, J Rehabil Res Dev
    # 41:829: vertical CoM excursion 2.7 cm at 0.7 m/s to 4.8 cm at 1.6 m/s). That sinusoid,
    # lowered until it stays under the flat stance feet's reach over the surrounding 1.5 strides
    # (a rolling minimum; a rising heel follows the pelvis), replaces it.
    amp = 0.5 * gp["bob_m"] * s
    wave = amp * np.cos(4 * np.pi * (pL - 0.5 * gp["duty"]))
    reach_flat = np.full(F, np.inf)
    for lg in legs.values():
        reach_flat = np.where(lg["flat"], np.minimum(reach_flat, lg["reach"]), reach_flat)
    slack = reach_flat - wave
    win = max(int(round(1.5 * fps / max(float(stride_hz.min()), 0.3))), 1)
    slack = running_min(slack, win)
    slack = np.where(np.isfinite(slack), slack, root_y - wave)
    y_walk = np.minimum(_smooth(slack, fps * 0.5 / _BLEND_S) + wave, y_top)
    root_y = g * root_y + (1 - g) * y_walk               # walk (g = 0) -> run (g = 1)

    for side, lg in legs.items():
        hip_y = root_y + lg["hip_rel"][:, 1]
        hip_z = root_z + lg["hip_rel"][:, 2]
        ry, rz = lg["ay"] - hip_y, lg["az"] - hip_z           # ankle relative to the hip joint
        # a soft limit below full extension (a smooth minimum, width 0.8 % of the leg) keeps the
        # knee angle continuous when a target leaves or enters the leg's reach
        w, d_lim = 0.008 * (l1 + l2), 0.998 * (l1 + l2)
        d_raw = np.maximum(np.hypot(ry, rz), 0.3 * (l1 + l2))
        d = -w * np.logaddexp(-d_raw / w, -d_lim / w)
        knee = np.pi - np.arccos(np.clip((l1 ** 2 + l2 ** 2 - d ** 2) / (2 * l1 * l2), -1, 1))
        beta = np.arctan2(rz, -ry)                            # ankle direction, forward of straight down
        alpha = np.arccos(np.clip((l1 ** 2 + d ** 2 - l2 ** 2) / (2 * l1 * d), -1, 1))
        hip_flex = beta + alpha                               # thigh forward of straight down (world)
        # the leg's plane stays sagittal in the world: undo the pelvis yaw and list
        setj(f"{side}UpLeg", y=-yaw, x=-hip_flex - pelvis_pitch, z=-list_)
        setj(f"{side}Leg", x=knee)
        # foot pitch (toes down positive) in the world, relative to the shank (world -hip+knee)
        setj(f"{side}Foot", x=lg["psi"] + hip_flex - knee)
        setj(f"{side}ToeBase", x=-0.2 * np.clip(lg["psi"], 0, None) * lg["toe_flex"])

    local_q = _euler_yxz_to_quat(euler)
    offsets = _OFFSETS_PER_H * H
    local_t = np.broadcast_to(offsets, (F, J, 3)).copy()
    local_t[:, 0] = np.stack([root_x, root_y, root_z], axis=1)
    positions, rotations = forward_kinematics(PARENTS, local_t, local_q)

    sk = Skeleton(names=NAMES, parents=PARENTS.copy(), offsets_m=offsets, is_end_site=IS_END_SITE.copy())
    info = {
        "format": "synth", "unit": "m", "unit_source": "generated", "metres_per_unit": 1.0,
        "fps": float(fps), "fps_source": "generated", "skipped_frames": 0,
        "standing_height_m": float(H), "generator": "winded.motion.synth",
        "speed_m_s": v, "cadence_steps_min": cadence, "stride_length_m": stride_len,
        "local_rotations_xyzw": local_q, "local_translations_m": local_t,
        "bone_map": dict(CANONICAL_NAMES), "seed": int(seed), **extra,
    }
    return Motion(skeleton=sk, positions_m=positions, rotations_xyzw=rotations, dt_s=dt, source=source, info=info)
