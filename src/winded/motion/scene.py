"""Motion from scene-graph files (glTF/GLB, VRM/VRMA, FBX): the joints' world matrices per frame
-> the same `Motion` the BVH reader returns.

The readers (`motion/gltf.py`, `motion/fbx.py`) sample their animation on a uniform time grid
and hand over world matrices in metres, Y up (glTF is so by its specification; ufbx converts an
FBX file's unit and axis system from its global settings).  Here the matrices become world
positions and rotations (the rotation part of a scaled matrix taken by polar decomposition,
relative to the rest pose as a BVH file's are: identity in the rest pose whatever bone axes the
exporter chose), the rest offsets come from the bind pose (or the nodes' own transforms) along
the world axes (so forward kinematics of the offsets with identity rotations is the rest pose,
as for BVH), end bones become End Sites, the length
unit can be overridden (`--unit`), a converter's T-pose can be skipped, and the same sense checks
as for BVH run (winded.motion.sense).  Choosing an animation (`--take`) and the sampling grid
are shared too.
"""
from __future__ import annotations

import re

import numpy as np

from winded.errors import InputError, ParameterError
from winded.motion.types import Motion, Skeleton

# Key times closer to uniform than this fraction of their step count as "the animation's own
# frames": exporters write float32 seconds (Blender's 1/120 s steps scatter by ~1e-7 s).
UNIFORM_TOLERANCE = 0.01
# The lowest rate at which the animation's own key times are used as frames: below it (sparse
# hand-set keys, the 2 Hz keys of the shared VRMA file) the curves are sampled at
# DEFAULT_SAMPLE_FPS instead.  20 Hz keeps the 6 Hz low-pass of the mechanics stage (cutoff_hz)
# below the Nyquist rate with margin.
MIN_KEY_RATE_HZ = 20.0
# Sampling rate for non-uniform or sparse keys, and the most frames one animation may give.
# 60 Hz is the rate of the Character Creator clips and of the Live Link output; on the
# Blender-exported CMU walk (tests/test_readers.py) the mean power at 60 Hz is within
# 0.3 % of the one at the file's 120 Hz (docs/motion.md, "FBX, glTF and VRM").
DEFAULT_SAMPLE_FPS = 60.0
MAX_FRAMES = 2_000_000
# leaf joints that mark a bone's end, not a body part: Blender's FBX "Head_end" and glTF
# "Head_leaf" leaf bones, Mixamo's "HeadTop_End", 3ds Max "Bip001 HeadNub"
_END_RE = re.compile(r"(?i)(?:[_. ]?end|[_. ]leaf|nub|_?tip)\d*$")


def check_sample_fps(fps) -> float | None:
    """`--sample-fps`: None, or a rate between 1 and 10000 Hz."""
    if fps is None:
        return None
    try:
        v = float(fps)
    except (TypeError, ValueError):
        raise ParameterError(f"sample fps must be a number of frames per second, got {fps!r}") from None
    if not 1.0 <= v <= 10000.0:
        raise ParameterError(f"sample fps must be between 1 and 10000 frames per second, got {fps!r}")
    return v


def choose_take(names: list[str], take, path, *, what: str = "animation") -> int:
    """Index of the animation `take` names: its name (exact, else case-insensitive, else the part
    after the last '|', as Blender names FBX stacks "Armature|Action"), or '#N' / 'N' for the
    N-th, from 0.

    With take None: the only animation, or InputError listing them all when there are several.
    """
    shown = [n if n else f"#{i}" for i, n in enumerate(names)]
    listing = ", ".join(repr(n) for n in shown)
    if not names:
        raise InputError(f"{path}: no {what}s; expected a file with at least one {what} (motion)")
    if take is None or take == "":
        if len(names) == 1:
            return 0
        raise InputError(f"{path}: {len(names)} {what}s ({listing}); expected --take NAME to choose one")
    take = str(take)
    if take in names:
        return names.index(take)
    low = [n.lower() for n in names]
    if low.count(take.lower()) == 1:
        return low.index(take.lower())
    # Blender's FBX stacks are "Armature|Action": the action's name alone picks it
    short = [n.rsplit("|", 1)[-1].lower() for n in names]
    if short.count(take.lower()) == 1:
        return short.index(take.lower())
    m = re.fullmatch(r"#?(\d+)", take.strip())
    if m and int(m.group(1)) < len(names):
        return int(m.group(1))
    raise InputError(f"{path}: no {what} named {take!r}; the file has {listing}")


def snap_rate(fps: float) -> float:
    """A frame rate stored in float32 (glTF key times, FBX CustomFrameRate) snapped to the whole
    or NTSC (N * 1000/1001) rate within 1e-4 of it: Blender writes 120 fps as 119.9995 (glTF)
    and 120.00048 (FBX), and the mechanics stage's analysis grid depends on the rate (its
    upsampling factor is ceil(120 Hz / fps)), so 119.9995 and 120 must not differ."""
    for cand in (round(fps), round(fps * 1.001) / 1.001):
        if cand > 0 and abs(fps - cand) <= 1e-4 * fps:
            return float(cand)
    return float(fps)


def key_grid(key_times: np.ndarray, fps: float | None, path) -> tuple[np.ndarray, str]:
    """Sampling times (T,) s for an animation keyed at `key_times` (any order, repeats allowed).

    fps None: the keys themselves when they are uniform at >= MIN_KEY_RATE_HZ ("keys"), else
    DEFAULT_SAMPLE_FPS ("default"); a number: that rate ("override").  The grid spans the first
    to the last key.
    """
    t = np.unique(np.asarray(key_times, dtype=np.float64))
    t = t[np.isfinite(t)]
    if t.size < 2 or not t[-1] > t[0]:
        raise InputError(f"{path}: the animation has {t.size} distinct key time(s); expected keys spanning a "
                         "time range (motion, not a single pose)")
    span = float(t[-1] - t[0])
    if fps is None:
        step = span / (t.size - 1)
        if 1.0 / step >= MIN_KEY_RATE_HZ and np.all(np.abs(np.diff(t) - step) <= UNIFORM_TOLERANCE * step):
            return t, "keys"  # the keys themselves: STEP and float32 times sample at their own values
        fps, source = DEFAULT_SAMPLE_FPS, "default"
    else:
        source = "override"
    return uniform_grid(float(t[0]), float(t[-1]), fps, path), source


def uniform_grid(begin_s: float, end_s: float, fps: float, path) -> np.ndarray:
    """begin_s + k / fps for every k that stays within end_s (to a hundredth of a frame: float32
    key times of a 120 fps file are off by up to 0.004 frame)."""
    n = int(np.floor((end_s - begin_s) * fps + 1e-2)) + 1
    if n < 2:
        raise InputError(f"{path}: the animation lasts {end_s - begin_s:.4g} s, under two frames at {fps:g} fps; "
                         "expected motion over time")
    if n > MAX_FRAMES:
        raise InputError(f"{path}: {n} frames at {fps:g} fps over {end_s - begin_s:.4g} s; expected at most {MAX_FRAMES}")
    return begin_s + np.arange(n) / fps


def joint_order(parent_of: dict[int, int | None], joints: set[int]) -> tuple[list[int], np.ndarray]:
    """(node ids in parent-first order, parent index into that order (-1 for roots)) of `joints`,
    each joint's parent being its nearest ancestor in the set; siblings keep the node order."""
    def nearest(n):
        p = parent_of.get(n)
        seen = set()
        while p is not None and p not in joints:
            if p in seen:
                return None
            seen.add(p)
            p = parent_of.get(p)
        return p

    up = {j: nearest(j) for j in joints}
    children: dict = {}
    for j in sorted(joints):
        children.setdefault(up[j], []).append(j)
    order: list[int] = []
    stack = list(reversed(children.get(None, [])))
    while stack:
        j = stack.pop()
        order.append(j)
        stack.extend(reversed(children.get(j, [])))
    if len(order) != len(joints):
        raise InputError("the node hierarchy has a cycle")
    at = {j: i for i, j in enumerate(order)}
    parents = np.array([-1 if up[j] is None else at[up[j]] for j in order], dtype=np.int64)
    return order, parents


def unique_names(names: list[str]) -> list[str]:
    """Joint names made unique and non-empty ("node_7" for an unnamed node, "Bone.2" for a repeat)."""
    out, seen = [], {}
    for i, n in enumerate(names):
        n = n or f"node_{i}"
        k = seen.get(n, 0)
        seen[n] = k + 1
        out.append(n if k == 0 else f"{n}.{k + 1}")
    return out


def rotation_part(m: np.ndarray) -> np.ndarray:
    """The rotation of affine 3x3 blocks (..., 3, 3) that may carry scale: the orthonormal factor
    of the polar decomposition (the nearest rotation), with a mirror taken out of the last axis."""
    m = np.asarray(m, dtype=np.float64)
    # fast path: a rotation times a scale along its own axes (every TRS chain without a
    # non-uniform parent scale) has orthogonal columns; their normalization is the polar factor
    r = m / np.maximum(np.linalg.norm(m, axis=-2, keepdims=True), 1e-300)
    err = np.abs(np.swapaxes(r, -1, -2) @ r - np.eye(3)).max(axis=(-2, -1))
    bad = (err > 1e-6) | (np.linalg.det(r) < 0)
    if bad.any():
        u, _, vt = np.linalg.svd(m[bad])
        rb = u @ vt
        neg = np.linalg.det(rb) < 0
        u[neg, :, -1] *= -1
        r[bad] = u @ vt
    return r


def motion_from_world(world: np.ndarray, names: list[str], parents: np.ndarray, time_s: np.ndarray, *,
                      path, info: dict, rest_world: np.ndarray | None = None, humanoid: dict | None = None,
                      unit=None, skip_frames=None) -> Motion:
    """A `Motion` from world matrices.

    world : (F, J, 4, 4) joint world matrices, metres, Y up (column vectors: p_world = M @ p)
    names, parents : joint names and parent indices (parents[j] < j, -1 for roots)
    time_s : (F,) uniform sampling times, s (the motion starts at 0 whatever the first time)
    info : what the reader decided (format, take, fps, fps_source, ...), extended here
    rest_world : (J, 4, 4) bind pose for the rest offsets (default: the first frame)
    humanoid : {canonical bone: joint name} from the file (VRM/VRMA), used exactly
    unit : None (the file's own unit, info["file_unit_m"] metres; glTF 1) or metres per file unit
           overriding it (as for BVH)
    skip_frames : None, a frame count or "auto" (a converter's T-pose), as for BVH
    """
    from winded.motion.arrays import _check_skip_type, world_motion
    from winded.motion.units import parse_unit

    spath = str(path)
    _check_skip_type(skip_frames)
    world = np.asarray(world, dtype=np.float64)
    if not np.all(np.isfinite(world)):
        raise InputError(f"{spath}: the animated transforms contain NaN or infinity; expected finite numbers")
    scale, unit_name, unit_source = 1.0, info.pop("unit", "m"), "file"
    if unit is not None:
        unit_name, scale = parse_unit(unit)
        scale /= info.get("file_unit_m", 1.0)  # positions are in metres: back to file units first
        unit_source = "override"
    from winded import dsp

    pos = world[..., :3, 3].copy()
    rest = world[0] if rest_world is None else np.asarray(rest_world, dtype=np.float64)
    if not np.all(np.isfinite(rest)):
        raise InputError(f"{spath}: the rest (bind) pose contains NaN or infinity; expected finite numbers")
    rest_p = rest[:, :3, 3]
    rest_r = rotation_part(rest[:, :3, :3])
    # rotations relative to the rest pose, as BVH's are (identity in the rest pose, whatever
    # the bone axes an exporter chose), and offsets along the rest pose's world axes: forward
    # kinematics of (offsets, identity) is the rest pose, as for a BVH file
    rot = dsp.matrix_to_quat(rotation_part(world[..., :3, :3]) @ np.swapaxes(rest_r, -1, -2))
    offsets = rest_p.copy()
    has_parent = parents >= 0
    pj = parents[has_parent]
    offsets[has_parent] = rest_p[has_parent] - rest_p[pj]
    n_j = len(names)
    is_leaf = np.ones(n_j, dtype=bool)
    is_leaf[pj] = False
    mapped = set((humanoid or {}).values())
    is_end = np.array([bool(is_leaf[j] and names[j] not in mapped and _END_RE.search(names[j])) for j in range(n_j)])
    skeleton = Skeleton(names=tuple(names), parents=np.asarray(parents, dtype=np.int64), offsets_m=offsets,
                        is_end_site=is_end, humanoid=dict(humanoid) if humanoid else None)
    dt_s = 1.0 / snap_rate(float((len(time_s) - 1) / (time_s[-1] - time_s[0])))
    info = dict(info)
    file_mpu = info.get("metres_per_unit", 1.0)
    info.update({"fps": 1.0 / dt_s, "start_time_s": float(time_s[0]), "frames_in_file": int(world.shape[0]),
                 "humanoid_source": "file" if humanoid else "names"})
    # positions are metres already: world_motion (load_bvh's finishing steps) scales by `scale`
    out = world_motion(skeleton, pos, rot, dt_s, unit=(unit_name, scale), skip_frames=skip_frames, source=spath,
                       info=info, stated=info.pop("fps_stated", "the sampling frame time"), unit_source=unit_source)
    out.info["metres_per_unit"] = file_mpu * scale  # metres per unit of the file (1: metres)
    return out
