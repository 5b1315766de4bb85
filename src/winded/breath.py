"""Breathing made usable outside the face: cues for sound, a preview breath track, body curves.

* `breath_cues(table) -> list[Cue]`: every inhalation and exhalation (start, duration,
  intensity) plus breath puffs and gulps, from a session's curves (respiration rate, ventilation,
  NHR, the breathing cycle and event times of `winded animate`), so an audio team can trigger
  breath sounds. `write_cues_json` / `write_cues_csv`.
* `breath_audio(cues, duration_s)`: a procedurally shaped breathing track (band-limited noise
  following the cues: inhalations brighter, exhalations darker and longer) for previews;
  `write_wav`.
* `breath_body_curves(...)`: additive bone curves (chest extension, clavicle elevation) and a
  belly curve, scaled by tidal volume and effort; `write_breath_bvh` writes them as an additive
  BVH on a minimal Mixamo-named skeleton.

Timing (the choices, stated): the breathing phase is the expression stage's own (its cycle
``0.5 (1 - cos phase)`` advancing with the respiration rate, `winded.expression.events`): the
phase's offset is recovered from the session's ``breath_cycle`` curve, so every inhalation cue is
centred on a jaw opening of the face.  The inspiratory fraction Ti/Ttot is 1/3 at rest (I:E about
1:2, West, Respiratory Physiology: The Essentials) and rises linearly with NHR to 1/2 at maximal
effort (I:E near 1:1 in heavy exercise, same source).  Intensity is the tidal volume (ventilation /
rate) over 3.5 L (the top of DESIGN.md's 3-4 L maximal tidal volume), clipped to 0..1.

Body amplitudes are winded's choice (no published norms for bone angles of breathing exist):
chest extension up to 4 degrees at maximal tidal volume (about 1 degree at a resting 0.5 L), and
clavicle elevation, the accessory muscles of heavy breathing, from 0 below NHR 0.5 up to 5
degrees at NHR 1.  Written by hand: a few numpy lines on the session's own curves.
"""
from __future__ import annotations

import json
import wave
from dataclasses import asdict, dataclass

import numpy as np

from winded.errors import ParameterError

TI_REST, TI_MAX = 1.0 / 3.0, 0.5
TIDAL_FULL_L = 3.5
CHEST_MAX_DEG = 4.0
CLAVICLE_MAX_DEG = 5.0
CLAVICLE_FROM_NHR = 0.5
EVENT_LENGTH_S = {"breath_puff": 0.35, "gulp": 0.6}
"""Cue lengths of the events: about the face pulses' visible length (EventParams peaks 0.12 s and
0.3 s with their decays)."""
CUES_FORMAT = "winded-breath-cues 1"


@dataclass(frozen=True)
class Cue:
    kind: str          # "inhale", "exhale", "breath_puff", "gulp"
    start_s: float
    duration_s: float
    intensity: float   # 0..1


def _col(table, name, default=None):
    if name in table.columns:
        return np.asarray(table.columns[name], dtype=float)
    if default is None:
        raise ParameterError(f"breath cues need the curve {name!r} (a `winded animate` session)")
    return np.full(table.time_s.shape, float(default))


def breath_phase(time_s, rr_bpm, breath_cycle=None) -> np.ndarray:
    """(F,) phase, rad: 2 pi times the integral of the rate, offset so that 0.5 (1 - cos phase)
    matches `breath_cycle` (where the mouth breathes; offset 0 when it never does)."""
    t = np.asarray(time_s, float)
    rr = np.asarray(rr_bpm, float)
    steps = np.diff(t, prepend=t[0]) * np.concatenate([[rr[0]], 0.5 * (rr[1:] + rr[:-1])]) / 60.0
    phi = 2.0 * np.pi * np.cumsum(steps)
    if breath_cycle is not None:
        b = np.asarray(breath_cycle, float)
        b = b - b.mean()
        s, c = np.sum(b * np.sin(phi)), np.sum(b * np.cos(phi))
        if abs(s) + abs(c) > 1e-12:  # b ~ -cos(phi0 + phi) = -cos(phi0) cos(phi) + sin(phi0) sin(phi)
            phi = phi + np.arctan2(s, -c)
    return phi


def _inspiratory_fraction(nhr):
    return TI_REST + (TI_MAX - TI_REST) * np.clip(nhr, 0.0, 1.0)


def breath_cycles(time_s, phase, nhr, tidal_l):
    """Inhalation and exhalation intervals: inhalation centred on phase = pi (mod 2 pi), lasting
    Ti/Ttot of the cycle.  Returns a list of Cue."""
    t = np.asarray(time_s, float)
    cues = []
    k0, k1 = int(np.floor(phase[0] / (2 * np.pi))) - 1, int(np.ceil(phase[-1] / (2 * np.pi))) + 1
    for k in range(k0, k1 + 1):
        centre = (2 * k + 1) * np.pi
        # duty at the cycle's centre (interpolated at the phase where it is)
        j = int(np.clip(np.searchsorted(phase, centre), 0, t.size - 1))
        half = np.pi * _inspiratory_fraction(nhr[j])
        ph = np.array([centre - half, centre + half, centre - half + 2 * np.pi])
        ts = np.interp(ph, phase, t, left=np.nan, right=np.nan)
        intensity = float(np.clip(tidal_l[j] / TIDAL_FULL_L, 0.0, 1.0))
        if np.isfinite(ts[0]) and np.isfinite(ts[1]):
            cues.append(Cue("inhale", float(ts[0]), float(ts[1] - ts[0]), intensity))
        if np.isfinite(ts[1]) and np.isfinite(ts[2]):
            cues.append(Cue("exhale", float(ts[1]), float(ts[2] - ts[1]), intensity))
    return cues


def breath_cues(table) -> list[Cue]:
    """Every inhalation and exhalation of a session, and its puffs and gulps, in time order."""
    t = np.asarray(table.time_s, float)
    rr = _col(table, "respiration_rate_bpm")
    ve = _col(table, "ventilation_l_min")
    nhr = _col(table, "nhr")
    phase = breath_phase(t, rr, _col(table, "breath_cycle", 0.0))
    cues = breath_cycles(t, phase, nhr, ve / np.maximum(rr, 1e-6))
    times = (table.meta or {}).get("event_times_s", {})
    if not t.size or not any(times.get(kind) for kind in EVENT_LENGTH_S):
        return sorted(cues, key=lambda c: (c.start_s, c.kind))
    from winded.dsp import median  # np.median would import numpy.ma on the animate path

    dt = max(median(np.diff(t)), 1e-6) if t.size > 1 else 1.0
    for kind, length in EVENT_LENGTH_S.items():
        pulse = _col(table, f"event_{kind}", 0.0)
        for s in times.get(kind, []):
            j = int(np.clip(np.searchsorted(t, s), 0, t.size - 1))
            peak = float(pulse[j:j + max(1, int(length / dt))].max())
            cues.append(Cue(kind, float(s), length, float(np.clip(peak, 0.0, 1.0)) or 1.0))
    return sorted(cues, key=lambda c: (c.start_s, c.kind))


def write_cues_json(path, cues, *, meta=None) -> None:
    from winded.export.atomic import atomic_write_text

    doc = {"format": CUES_FORMAT, "units": {"start_s": "s", "duration_s": "s", "intensity": "0..1"},
           "meta": meta or {}, "cues": [asdict(c) for c in cues]}
    atomic_write_text(path, json.dumps(doc, indent=1))


def write_cues_csv(path, cues) -> None:
    from winded.export.atomic import atomic_write_text

    lines = ["kind,start_s,duration_s,intensity"]
    lines += [f"{c.kind},{c.start_s:.4f},{c.duration_s:.4f},{c.intensity:.4f}" for c in cues]
    atomic_write_text(path, "\n".join(lines) + "\n")


def read_cues_json(path) -> list[Cue]:
    from winded.textfile import read_json_file

    doc = read_json_file(path, what="winded breath cues", format=CUES_FORMAT)
    return [Cue(**c) for c in doc["cues"]]


# ---------------------------------------------------------------- audio

AUDIO_BANDS_HZ = {"inhale": (900.0, 4000.0), "exhale": (250.0, 1600.0), "breath_puff": (300.0, 2500.0),
                  "gulp": (80.0, 500.0)}
"""Noise bands: inhaled air through the mouth sounds brighter than the exhalation (a preview's
impression, not an acoustic model)."""
AUDIO_LEVEL = {"inhale": 0.8, "exhale": 0.5, "breath_puff": 1.0, "gulp": 0.35}


def _band_noise(n: int, sr: int, lo: float, hi: float, rng) -> np.ndarray:
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, 1.0 / sr)
    spec[(f < lo) | (f > hi)] = 0.0
    x = np.fft.irfft(spec, n)
    return x / (np.max(np.abs(x)) + 1e-12)


def breath_audio(cues, duration_s: float, *, sample_rate: int = 22050, seed: int = 0) -> np.ndarray:
    """(N,) float32 samples in -1..1: each cue's band of noise under a raised-cosine envelope
    scaled by its intensity; zero where no cue is."""
    if not 8000 <= sample_rate <= 96000:
        raise ParameterError(f"sample rate must be 8000-96000 Hz, got {sample_rate}")
    n = int(round(duration_s * sample_rate)) + 1
    rng = np.random.default_rng(seed)
    bands = {k: _band_noise(n, sample_rate, lo, hi, rng) for k, (lo, hi) in AUDIO_BANDS_HZ.items()}
    out = np.zeros(n)
    for c in cues:
        a = int(round(c.start_s * sample_rate))
        b = min(n, int(round((c.start_s + c.duration_s) * sample_rate)))
        if b - a < 2 or a >= n or a < 0:
            continue
        env = 0.5 * (1.0 - np.cos(2 * np.pi * np.arange(b - a) / (b - a - 1)))
        out[a:b] += AUDIO_LEVEL[c.kind] * (0.25 + 0.75 * c.intensity) * env * bands[c.kind][a:b]
    peak = np.max(np.abs(out))
    return (out / peak * 0.9 if peak > 0.9 else out).astype(np.float32)


def write_wav(path, samples, sample_rate: int = 22050) -> None:
    """16-bit mono PCM WAV, atomically (stdlib `wave`)."""
    from winded.export.atomic import atomic_path

    pcm = (np.clip(samples, -1, 1) * 32767).astype("<i2").tobytes()
    with atomic_path(path) as tmp:
        with wave.open(str(tmp), "wb") as w:
            w.setnchannels(1)
            w.setsampwidth(2)
            w.setframerate(sample_rate)
            w.writeframes(pcm)


# ---------------------------------------------------------------- body

BODY_CURVES = ("breath_lung_volume", "breath_chest_deg", "breath_clavicle_deg", "breath_belly")
BODY_CURVE_UNITS = {"breath_lung_volume": "1", "breath_chest_deg": "deg", "breath_clavicle_deg": "deg",
                    "breath_belly": "1"}


def lung_volume(time_s, cues) -> np.ndarray:
    """(F,) 0..1 fraction of the breath's tidal volume in the lungs: rises over each inhalation,
    falls over each exhalation (raised-cosine ramps), times the cue's intensity."""
    t = np.asarray(time_s, float)
    v = np.zeros(t.size)
    for c in cues:
        if c.kind not in ("inhale", "exhale") or c.duration_s <= 0:
            continue
        m = (t >= c.start_s) & (t < c.start_s + c.duration_s)
        x = (t[m] - c.start_s) / c.duration_s
        ramp = 0.5 * (1 - np.cos(np.pi * x))
        v[m] = c.intensity * (ramp if c.kind == "inhale" else 1.0 - ramp)
    return v


def breath_body_curves(table, cues=None) -> dict:
    """Additive body curves of a session: lung volume (0..1), chest extension and clavicle
    elevation (degrees, positive = extension / elevation), belly (0..1, larger at rest, where
    breathing is diaphragmatic)."""
    cues = breath_cues(table) if cues is None else cues
    t = np.asarray(table.time_s, float)
    nhr = np.clip(_col(table, "nhr"), 0, 1)
    v = lung_volume(t, cues)
    clav = CLAVICLE_MAX_DEG * np.clip((nhr - CLAVICLE_FROM_NHR) / (1 - CLAVICLE_FROM_NHR), 0, 1)
    return {"breath_lung_volume": v, "breath_chest_deg": CHEST_MAX_DEG * v, "breath_clavicle_deg": clav * v,
            "breath_belly": v * (1.0 - 0.6 * nhr)}


@dataclass
class BreathBones:
    """Breathing as local rotations of a skeleton's own bones, additive to its rest pose.

    names, parents, offsets_m : the skeleton's joints (End Sites left out), rest offsets, metres
    time_s : (F,) key times
    rotations : {joint index: (F, 4) xyzw} the breathing rotation of each animated joint
    """

    names: tuple
    parents: np.ndarray
    offsets_m: np.ndarray
    time_s: np.ndarray
    rotations: dict


def _axis_angle_xyzw(axis, angle_deg) -> np.ndarray:
    half = 0.5 * np.radians(np.asarray(angle_deg, float))
    return np.concatenate([np.sin(half)[:, None] * np.asarray(axis, float)[None, :], np.cos(half)[:, None]], axis=1)


def breath_joints(hmap) -> dict:
    """The joints breathing moves, by index into the skeleton: {"chest": [bones sharing the chest
    extension], "clavicles": [left, right] (-1 when absent), "thighs": [left, right] (the lateral
    axis)}.  One choice for the glb's bones and the preview's body view."""
    idx = hmap.index
    return {"chest": [idx[b] for b in ("chest", "upperChest") if b in idx] or [idx["spine"]],
            "clavicles": [idx.get("leftShoulder", -1), idx.get("rightShoulder", -1)],
            "thighs": [idx["leftUpperLeg"], idx["rightUpperLeg"]]}


def _rotation_matrix(axis, deg: float) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    c, s_ = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + s_ * k + (1 - c) * (k @ k)


def breathe_pose(positions_m, parents, joints: dict, chest_deg: float, clavicle_deg: float) -> np.ndarray:
    """Breathing on a pose of world joint positions (J, 3), Y up: the reference of the preview's
    body view (web/src/main.js, applyBreath; tests/test_preview_browser.py holds the two equal).
    `joints` as `breath_joints` gives them.  Each chest bone turns its descendants about its own
    joint by chest_deg / n about -left (left = between the thighs, square to up), then each
    clavicle its descendants by clavicle_deg about +forward (left side) or -forward (right)."""
    P = np.array(positions_m, dtype=float)
    parents = np.asarray(parents)

    def kids(j):
        inside = np.zeros(parents.size, bool)
        inside[j] = True
        for k in range(j + 1, parents.size):
            inside[k] = parents[k] >= 0 and inside[parents[k]]
        inside[j] = False
        return inside

    l, r = joints["thighs"]
    left = P[l] - P[r]
    left[1] = 0.0
    if left @ left < 1e-8:
        return P
    left /= np.linalg.norm(left)
    forward = np.cross(left, [0.0, 1.0, 0.0])
    for j in joints["chest"]:
        m = kids(j)
        P[m] = P[j] + (P[m] - P[j]) @ _rotation_matrix(-left, chest_deg / len(joints["chest"])).T
    for j, sign in zip(joints["clavicles"], (1.0, -1.0)):
        if j >= 0:
            m = kids(j)
            P[m] = P[j] + (P[m] - P[j]) @ _rotation_matrix(sign * forward, clavicle_deg).T
    return P


def breath_bones(skeleton, curves: dict, time_s, *, fps: float = 30.0) -> BreathBones | None:
    """The breathing of `breath_body_curves` on a skeleton's humanoid bones (rest pose = every
    local rotation identity, as BVH has it), or None when its chest cannot be found.

    Axes from the rest pose itself, so any rig orientation works (iClone's Z-up insides too):
    up = hips to head, left = right to left upper leg made square to up, forward = left x up.
    Chest extension (the chest tilts back) is a rotation about -left, split evenly over the
    chest bones (chest and upper chest, or the spine when there are none); clavicle elevation
    rotates the left clavicle about +forward and the right one about -forward (both tips rise).
    The belly has no bone in a humanoid: it stays a curve (`breath_belly`)."""
    from winded.errors import InputError
    from winded.humanoid import map_humanoid

    try:
        hmap = map_humanoid(skeleton)
    except InputError:
        return None
    idx = hmap.index
    keep = [j for j in range(skeleton.n_joints) if not skeleton.is_end_site[j]]
    new = {j: k for k, j in enumerate(keep)}
    parents = np.array([new.get(int(skeleton.parents[j]), -1) for j in keep])
    rest = np.zeros((skeleton.n_joints, 3))
    for j in range(skeleton.n_joints):  # parents[j] < j
        p = int(skeleton.parents[j])
        rest[j] = skeleton.offsets_m[j] + (rest[p] if p >= 0 else 0.0)
    up = rest[idx["head"]] - rest[idx["hips"]]
    up /= np.linalg.norm(up)
    left = rest[idx["leftUpperLeg"]] - rest[idx["rightUpperLeg"]]  # breath_joints' "thighs"
    left -= up * (left @ up)
    if np.linalg.norm(left) < 1e-6:
        return None
    left /= np.linalg.norm(left)
    forward = np.cross(left, up)
    t = np.asarray(time_s, float)
    tf = np.arange(t[0], t[-1] + 1e-9, 1.0 / fps)
    chest = np.interp(tf, t, curves["breath_chest_deg"])
    clav = np.interp(tf, t, curves["breath_clavicle_deg"])
    joints = breath_joints(hmap)
    rot = {new[j]: _axis_angle_xyzw(-left, chest / len(joints["chest"])) for j in joints["chest"]}
    for j, sign in zip(joints["clavicles"], (1.0, -1.0)):
        if j >= 0:
            rot[new[j]] = _axis_angle_xyzw(sign * forward, clav)
    return BreathBones(tuple(skeleton.names[j] for j in keep), parents, skeleton.offsets_m[keep], tf, rot)


# a minimal Mixamo-named chain (offsets in cm, an adult of about 1.75 m): what a retargeter needs
_BVH_JOINTS = (("Hips", None, (0.0, 100.0, 0.0)), ("Spine", "Hips", (0.0, 10.0, 0.0)),
               ("Spine1", "Spine", (0.0, 12.0, 0.0)), ("Spine2", "Spine1", (0.0, 12.0, 0.0)),
               ("Neck", "Spine2", (0.0, 14.0, 0.0)), ("LeftShoulder", "Spine2", (4.0, 12.0, 0.0)),
               ("RightShoulder", "Spine2", (-4.0, 12.0, 0.0)))
_BVH_ENDS = {"LeftShoulder": (14.0, 0.0, 0.0), "RightShoulder": (-14.0, 0.0, 0.0), "Neck": (0.0, 10.0, 0.0)}


def write_breath_bvh(path, time_s, curves: dict, fps: float = 30.0) -> None:
    """An additive BVH (`winded.breath.bvh`): zero pose plus breathing, Y up, +X the character's
    left, +Z forward.  Chest extension is split over Spine1 and Spine2 (rotation about -X: the
    chest tilts back), clavicle elevation rotates LeftShoulder about +Z and RightShoulder about -Z
    (both move up).  Resampled at `fps`."""
    from winded.export.atomic import atomic_write_text

    if not 1 <= fps <= 1000:
        raise ParameterError(f"breath BVH frame rate must be 1-1000 fps, got {fps}")
    t = np.asarray(time_s, float)
    tf = np.arange(t[0], t[-1] + 1e-9, 1.0 / fps)
    chest = np.interp(tf, t, curves["breath_chest_deg"])
    clav = np.interp(tf, t, curves["breath_clavicle_deg"])
    lines = ["HIERARCHY"]
    children: dict = {}
    for name, parent, _ in _BVH_JOINTS:
        children.setdefault(parent, []).append(name)
    offsets = {n: o for n, _, o in _BVH_JOINTS}

    def emit(name, depth):
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if depth == 0 else 'JOINT'} {name}")
        lines.append(pad + "{")
        lines.append(f"{pad}  OFFSET {offsets[name][0]:.2f} {offsets[name][1]:.2f} {offsets[name][2]:.2f}")
        lines.append(f"{pad}  CHANNELS " + ("6 Xposition Yposition Zposition " if depth == 0 else "3 ")
                     + "Zrotation Xrotation Yrotation")
        for ch in children.get(name, []):
            emit(ch, depth + 1)
        if not children.get(name):
            end = _BVH_ENDS.get(name, (0.0, 8.0, 0.0))
            lines.append(f"{pad}  End Site")
            lines.append(pad + "  {")
            lines.append(f"{pad}    OFFSET {end[0]:.2f} {end[1]:.2f} {end[2]:.2f}")
            lines.append(pad + "  }")
        lines.append(pad + "}")

    emit("Hips", 0)
    order = []

    def walk(name):
        order.append(name)
        for ch in children.get(name, []):
            walk(ch)

    walk("Hips")
    cols = {n: np.zeros((tf.size, 3)) for n in order}  # Z, X, Y rotation, degrees
    cols["Spine1"][:, 1] = cols["Spine2"][:, 1] = -0.5 * chest
    cols["LeftShoulder"][:, 0] = clav
    cols["RightShoulder"][:, 0] = -clav
    block = np.concatenate([np.zeros((tf.size, 3)) + np.array(offsets["Hips"])] + [cols[n] for n in order], axis=1)
    lines += ["MOTION", f"Frames: {tf.size}", f"Frame Time: {1.0 / fps:.6f}"]
    lines += [" ".join(f"{x:.4f}" for x in row) for row in block]
    atomic_write_text(path, "\n".join(lines) + "\n")
