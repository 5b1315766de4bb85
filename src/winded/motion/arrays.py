"""Motion from arrays of world joint positions and rotations, and the finishing steps every
reader shares.

`motion_from_arrays` is for motion that already lives in memory as world transforms: the
evaluated bones of a Blender armature (engines/blender), or a reader that has done its own
kinematics.  Joints may come in any order (a child before its parent, as Blender lists bones
that were re-parented); they are put parents-first, the order `Skeleton` needs.

`world_motion` is the part of `load_bvh` after forward kinematics (unit detection from the
standing height, T-pose trimming, the standing height, the sense warnings): both paths go
through it, so the same skeleton gives the same `Motion` whichever way it arrives.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from winded import dsp  # np.median / np.percentile import numpy.ma (0.1-0.4 s)
from winded.errors import InputError, ParameterError
from winded.motion.types import Motion, Skeleton
from winded.motion.units import detect_unit, parse_unit


def motion_from_arrays(names, parents, positions, rotations_xyzw, *, fps: float, is_end_site=None,
                       unit=None, skip_frames=None, source: str = "<arrays>") -> Motion:
    """A `Motion` from world joint transforms sampled at a constant rate.

    names : sequence[str] [shape=(J,)]       joint names (the humanoid mapper reads them)
    parents : sequence[int] [shape=(J,)]     parent index into `names`, -1 for a root; any order
    positions : array [shape=(F, J, 3)]      world joint positions, world Y up, in `unit`
    rotations_xyzw : array [shape=(F, J, 4)] world joint orientations (x, y, z, w); normalised here
    fps : frames per second (0.1-10000)
    is_end_site : sequence[bool] [shape=(J,)] joints that only mark a bone's tip (default none)
    unit : None (detect from the standing height, as for BVH files), a name (m, cm, mm, inch,
           cmu) or metres per unit
    skip_frames : None, leading frames to drop, or "auto" (a converter's T-pose; load_bvh's rule)
    source : what the motion came from, for messages and `Motion.source`

    Motion.info: format "arrays", joint_order ("given" or "parents first"), and the fields
    `world_motion` adds (unit, standing height, skipped frames, warnings).
    Raises InputError naming `source` and the field for malformed arrays.
    """
    fps_v = _check_fps(fps)
    override = None if unit is None else parse_unit(unit)
    _check_skip_type(skip_frames)
    names = tuple(str(n) for n in names)
    J = len(names)
    if J == 0:
        raise InputError(f"{source}: no joints; expected at least the humanoid bones")
    if len(set(names)) != J:
        dup = sorted({n for n in names if names.count(n) > 1})
        raise InputError(f"{source}: joint name(s) {', '.join(map(repr, dup[:5]))} given twice; expected unique names")
    par = np.asarray(parents)
    if par.shape != (J,) or not np.issubdtype(par.dtype, np.integer) or np.any((par < -1) | (par >= J)):
        raise InputError(f"{source}: parents must be {J} integers from -1 (root) to {J - 1}, got {np.asarray(parents)!r:.80}")
    pos = np.asarray(positions, dtype=np.float64)
    rot = np.asarray(rotations_xyzw, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[1:] != (J, 3) or pos.shape[0] < 1:
        raise InputError(f"{source}: positions must be (frames, {J}, 3), got {pos.shape}")
    if rot.shape != pos.shape[:2] + (4,):
        raise InputError(f"{source}: rotations must be (frames, {J}, 4) like the positions, got {rot.shape}")
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(rot))):
        f = int(np.flatnonzero(~(np.isfinite(pos).all(axis=(1, 2)) & np.isfinite(rot).all(axis=(1, 2))))[0])
        raise InputError(f"{source}: frame {f} has non-finite positions or rotations; expected finite numbers")
    norm = np.linalg.norm(rot, axis=2, keepdims=True)
    if np.any(norm < 1e-6):
        f, j = (int(x[0]) for x in np.nonzero(norm[..., 0] < 1e-6))
        raise InputError(f"{source}: joint {names[j]!r} has a zero rotation quaternion at frame {f}; expected unit quaternions")
    rot = rot / norm
    ends = np.zeros(J, dtype=bool) if is_end_site is None else np.asarray(is_end_site, dtype=bool)
    if ends.shape != (J,):
        raise InputError(f"{source}: is_end_site must have {J} entries, got {ends.shape}")

    order = _parents_first(par, names, source)
    inverse = np.empty(J, dtype=np.int64)
    inverse[order] = np.arange(J)
    new_parents = np.where(par[order] >= 0, inverse[np.maximum(par[order], 0)], -1)
    pos, rot = pos[:, order], rot[:, order]
    # rest offsets: each joint in its parent's frame at the first frame (BVH OFFSET's meaning)
    from winded.dsp import quat_to_matrix

    offsets = pos[0].copy()
    has = new_parents >= 0
    r_par = quat_to_matrix(rot[0, new_parents[has]])
    offsets[has] = np.einsum("jba,jb->ja", r_par, pos[0, has] - pos[0, new_parents[has]])
    skeleton = Skeleton(names=tuple(names[k] for k in order), parents=new_parents, offsets_m=offsets,
                        is_end_site=ends[order])
    info = {"format": "arrays", "fps": fps_v, "fps_source": "given",
            "joint_order": "given" if np.array_equal(order, np.arange(J)) else "parents first"}
    return world_motion(skeleton, pos, rot, 1.0 / fps_v, unit=override, skip_frames=skip_frames,
                        source=source, info=info, stated="the given frame rate")


def _parents_first(parents: np.ndarray, names, source: str) -> np.ndarray:
    """A joint order in which every parent comes before its children, keeping the given order
    where it already does (depth-first from the roots, children in their given order)."""
    J = len(parents)
    if np.all(parents < np.arange(J)):
        return np.arange(J)
    children = [[] for _ in range(J)]
    for j in range(J):
        if parents[j] >= 0:
            children[parents[j]].append(j)
    order, stack = [], [j for j in range(J - 1, -1, -1) if parents[j] < 0]
    while stack:
        j = stack.pop()
        order.append(j)
        stack.extend(reversed(children[j]))
    if len(order) != J:
        looped = sorted(set(range(J)) - set(order))
        raise InputError(f"{source}: joints {', '.join(repr(names[j]) for j in looped[:5])} are their own ancestors; "
                         "expected a tree")
    return np.asarray(order, dtype=np.int64)


def world_motion(skeleton_units: Skeleton, positions_u: np.ndarray, rotations_xyzw: np.ndarray, dt_s: float, *,
                 unit: tuple[str, float] | None, skip_frames, source: str, info: dict,
                 stated: str, unit_source: str | None = None) -> Motion:
    """World transforms in the source's length unit -> `Motion` in metres (`positions_u` is
    scaled in place: load_bvh's joint-major views keep their layout).

    unit : (name, metres per unit) from `parse_unit`, or None to detect it from the standing
           height (all frames: both height estimates are robust to a prepended T-pose frame)
    unit_source : how the unit was decided when `unit` is given (default "override"; the FBX
           and glTF readers pass "file": their files state it)
    info : the reader's own fields (format, fps, fps_source, ...); unit, metres_per_unit,
           unit_source, skipped_frames, skipped_frames_source, standing_height_m and
           standing_height_method are added, and warnings when the motion contradicts its
           skeleton or frame time (`stated` names where the frame time came from).
    """
    from winded.humanoid import estimate_standing_height  # humanoid imports motion.types only
    pos, wrot = positions_u, rotations_xyzw
    hmap = _try_map(skeleton_units)  # names and hierarchy only: the same in any unit
    if unit is None:
        height_all_u, _ = estimate_standing_height(pos, skeleton_units, hmap, map_if_none=False)
        if not (height_all_u > 0 and math.isfinite(height_all_u)):
            raise InputError(f"{source}: the skeleton has no vertical extent; expected a posed skeleton, "
                             "or give the unit explicitly (--unit)")
        (unit_name, mpu), unit_source = detect_unit(height_all_u), "detected"
    else:
        (unit_name, mpu), unit_source = unit, unit_source or "override"
    pos *= mpu
    skeleton = replace(skeleton_units, offsets_m=skeleton_units.offsets_m * mpu)  # keeps Skeleton.humanoid
    n_skip, skip_source = _resolve_skip(skip_frames, pos, skeleton, pos.shape[0], hmap)
    if n_skip:
        pos, wrot = pos[n_skip:], wrot[n_skip:]
    height_m, height_method = estimate_standing_height(pos, skeleton, hmap, map_if_none=False)
    info = dict(info)
    info.update({"unit": unit_name, "metres_per_unit": mpu, "unit_source": unit_source})
    info.update({"skipped_frames": n_skip, "skipped_frames_source": skip_source,
                 "standing_height_m": height_m, "standing_height_method": height_method})
    _sense(pos, float(dt_s), hmap, height_m, source, info, stated)
    return Motion(skeleton=skeleton, positions_m=pos, rotations_xyzw=wrot, dt_s=float(dt_s),
                  source=source, info=info)


def _sense(pos, dt_s, hmap, height_m, source, info, stated) -> None:
    """Warnings (winded.errors.warn: one stderr line each, and info["warnings"]) for a skeleton
    or a frame time that the motion contradicts (winded.motion.sense)."""
    from winded.errors import warn
    from winded.motion.sense import frame_time_warnings, skeleton_warnings

    index = hmap.index if hmap is not None else {}
    note = f" (unit {info['unit']}, {info['unit_source']})"
    with np.errstate(all="ignore"):  # absurd but finite coordinates: inf/nan compare False
        lines = (skeleton_warnings(pos, index, height_m, source, unit_note=note)
                 + frame_time_warnings(pos, dt_s, index, source, stated=stated))
    for line in lines:
        warn(line, info)



def _check_fps(fps) -> float:
    try:
        v = float(fps)
    except (TypeError, ValueError):
        raise ParameterError(f"fps must be a number of frames per second, got {fps!r}") from None
    if not (0.1 <= v <= 10000.0):
        raise ParameterError(f"fps must be between 0.1 and 10000 frames per second, got {fps!r}")
    return v


def _check_skip_type(skip_frames) -> None:
    ok = skip_frames is None or (isinstance(skip_frames, (int, np.integer)) and not isinstance(skip_frames, bool)
                                 and skip_frames >= 0)
    if isinstance(skip_frames, str):
        t = skip_frames.strip().lower()
        ok = t == "auto" or t.isdigit()
    if not ok:
        raise ParameterError(f"skip_frames must be a whole number >= 0 or 'auto', got {skip_frames!r}")


def _try_map(skeleton: Skeleton):
    """The humanoid map of `skeleton`, or None when it is not a humanoid."""
    from winded.humanoid import map_humanoid

    try:
        return map_humanoid(skeleton)
    except InputError:
        return None


def _resolve_skip(skip_frames, pos, skeleton, n_frames, hmap=None) -> tuple[int, str]:
    if skip_frames is None:
        return 0, "none"
    if isinstance(skip_frames, str):
        if skip_frames.strip().lower() == "auto":
            return detect_tpose_frames(pos, skeleton, hmap), "auto"
        try:
            skip_frames = int(skip_frames)
        except ValueError:
            raise ParameterError(f"skip_frames must be a whole number >= 0 or 'auto', got {skip_frames!r}") from None
    if isinstance(skip_frames, bool) or not isinstance(skip_frames, (int, np.integer)):
        raise ParameterError(f"skip_frames must be a whole number >= 0 or 'auto', got {skip_frames!r}")
    n = int(skip_frames)
    if not (0 <= n < n_frames):
        raise ParameterError(f"skip_frames must be between 0 and {n_frames - 1} (the clip has {n_frames} frames), "
                             f"got {n}")
    return n, "override"


# T-pose detection thresholds (docs/motion.md has the measurements behind them).  On the 14
# shared clips the largest frame-to-frame displacement of any joint relative to the root is at
# most 0.14 m in real motion at 60-120 fps (0.38 m once, mid-clip, in the climbing clip 001_14),
# and 0.49-0.94 m between a converter's T-pose frame and the first real frame.
TPOSE_MAX_FRAMES = 3        # converters prepend one frame; look no further than this
TPOSE_JUMP_M = 0.3          # pose jump that ends a prepended T-pose, metres
TPOSE_JUMP_RATIO = 8.0      # ... and at least this many times the clip's median jump


def detect_tpose_frames(positions_m: np.ndarray, skeleton: Skeleton, humanoid_map=None) -> int:
    """Number of leading frames that are a converter's T-pose (0 if none is detected).

    positions_m : np.ndarray [shape=(F, J, 3)] world joint positions, metres
    A leading run of at most TPOSE_MAX_FRAMES frames is a T-pose when (1) the pose (joint
    positions relative to the root) jumps by more than TPOSE_JUMP_M and TPOSE_JUMP_RATIO times
    the clip's median jump right after it, and (2) in its first frame both arms are horizontal
    (hands within 0.15 m of the upper-arm joints' height and at least 0.25 m further out
    sideways).  Condition (2) needs the humanoid bones; without them nothing is trimmed.
    """
    n = positions_m.shape[0]
    if n < TPOSE_MAX_FRAMES + 3:
        return 0
    rel = positions_m - positions_m[:, :1]
    jump = np.linalg.norm(np.diff(rel, axis=0), axis=2).max(axis=1)  # (F-1,)
    median = float(dsp.median(jump))
    cut = 0
    for k in range(TPOSE_MAX_FRAMES):
        if jump[k] > TPOSE_JUMP_M and jump[k] > TPOSE_JUMP_RATIO * median:
            cut = k + 1
    if cut == 0:
        return 0
    hm = humanoid_map if humanoid_map is not None else _try_map(skeleton)
    if hm is None:
        return 0
    p0 = positions_m[0]
    for side in ("left", "right"):
        ua, hand = hm.index.get(f"{side}UpperArm"), hm.index.get(f"{side}Hand")
        if ua is None or hand is None:
            return 0
        d = p0[hand] - p0[ua]
        if abs(d[1]) > 0.15 or np.hypot(d[0], d[2]) < 0.25:
            return 0
    return cut
