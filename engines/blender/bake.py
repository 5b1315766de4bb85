"""The bake: an armature's evaluated bones over a frame range -> winded's pipeline -> shape keys.

Blender side of winded's add-on (the panel and operator are in __init__.py).  winded comes
from the wheel bundled with the extension; numpy from Blender.

1. Sample: for every frame of the range, `scene.frame_set(frame)` and read the evaluated
   armature (`evaluated_get(depsgraph)`): world matrix @ each pose bone's matrix, so whatever
   Blender plays (an action, NLA strips, constraints, drivers, a retargeting rig) is what is
   measured.  Bone heads are the joints; a leaf bone's tail is an End Site joint
   ``<bone>_End`` (the BVH importer puts End Sites there).  Deform bones only by default (a
   Rigify or control rig keeps its IK/FK controls out of the humanoid mapping); a bone's parent
   is then its nearest deform ancestor.
2. Convert: Blender is Z up, winded Y up: (x, y, z) -> (x, z, -y), the inverse of the BVH
   importer's default axis conversion; rotations are the 3x3 part with its scale divided out.
   Lengths: "AUTO" detects the unit from the standing height as `winded animate` does for a
   file (a BVH imported at scale 1 keeps its file unit), "SCENE" takes Blender units times the
   scene's unit scale as metres.
3. `winded.motion.motion_from_arrays` -> `winded.pipeline.animate` (the humanoid mapping, the
   body, mechanics, physiology and expression of `winded animate`) at the scene's frame rate.
4. `winded.export.blender.keying_data` + `winded.export.blender_keying.key_curves`: the curves
   keyed exactly as winded's generated Blender script keys them.
"""
from __future__ import annotations

import numpy as np

# Blender world (Z up) -> winded world (Y up): x stays, y_winded = z_blender, z_winded = -y_blender
Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


class BakeError(Exception):
    """A problem the user can fix (no armature, no frames, no mesh with shape keys...)."""


def frame_range(scene, armature, mode: str, custom=(1, 250)) -> tuple[int, int]:
    """(first, last) frame, inclusive, of the range `mode` names:
    ACTION: the active action's frame range; NLA: from the first to the last unmuted strip;
    SCENE: the scene's range (its preview range when that is on); CUSTOM: `custom`."""
    ad = armature.animation_data if armature is not None else None
    if mode == "ACTION":
        if ad is None or ad.action is None:
            raise BakeError(f"armature {armature.name!r} has no active action; pick the NLA, scene or a custom range")
        lo, hi = ad.action.frame_range
    elif mode == "NLA":
        strips = [s for t in (ad.nla_tracks if ad else []) if not t.mute for s in t.strips if not s.mute]
        if not strips:
            raise BakeError(f"armature {armature.name!r} has no unmuted NLA strips; pick another range")
        lo, hi = min(s.frame_start for s in strips), max(s.frame_end for s in strips)
    elif mode == "SCENE":
        if scene.use_preview_range:
            lo, hi = scene.frame_preview_start, scene.frame_preview_end
        else:
            lo, hi = scene.frame_start, scene.frame_end
    else:
        lo, hi = custom
    first, last = int(round(lo)), int(round(hi))
    if last - first < 3:
        raise BakeError(f"the frame range {first}-{last} is too short; expected at least 4 frames")
    return first, last


def skeleton_of(armature, deform_only: bool = True):
    """(bone indices into pose.bones, joint names, parents, is_end_site, end_of): the joints
    the bake samples.  end_of[k] is the pose-bone index whose tail End Site joint k is, or -1."""
    bones = armature.data.bones
    keep = [b.use_deform for b in bones] if deform_only and any(b.use_deform for b in bones) else [True] * len(bones)
    index = {b.name: i for i, b in enumerate(bones)}
    kept = [i for i in range(len(bones)) if keep[i]]
    pos_of = {i: k for k, i in enumerate(kept)}

    def kept_parent(i):
        p = bones[i].parent
        while p is not None and not keep[index[p.name]]:
            p = p.parent
        return -1 if p is None else pos_of[index[p.name]]

    names = [bones[i].name for i in kept]
    parents = [kept_parent(i) for i in kept]
    has_child = set(p for p in parents if p >= 0)
    is_end, end_of = [False] * len(kept), [-1] * len(kept)
    taken = set(names)
    for k, i in enumerate(kept):
        if k not in has_child and f"{names[k]}_End" not in taken:
            names.append(f"{names[k]}_End")
            parents.append(k)
            is_end.append(True)
            end_of.append(i)
    return kept, names, parents, is_end, end_of


def sample_armature(scene, depsgraph_of, armature, first: int, last: int, *, deform_only: bool = True,
                    progress=None):
    """World transforms of the armature's joints at frames first..last, winded's axes, Blender
    units: (names, parents, is_end_site, positions (F, J, 3), rotations_xyzw (F, J, 4)).
    depsgraph_of() returns the current evaluated depsgraph; progress(done) after each frame."""
    from winded.dsp import matrix_to_quat

    kept, names, parents, is_end, end_of = skeleton_of(armature, deform_only)
    n_bones = len(armature.pose.bones)
    frames = range(first, last + 1)
    mats = np.empty((len(frames), n_bones, 16), dtype=np.float32)
    tails = np.empty((len(frames), n_bones, 3), dtype=np.float32)
    worlds = np.empty((len(frames), 4, 4))
    for f_i, frame in enumerate(frames):
        scene.frame_set(frame)
        ev = armature.evaluated_get(depsgraph_of())
        ev.pose.bones.foreach_get("matrix", mats[f_i].reshape(-1))
        ev.pose.bones.foreach_get("tail", tails[f_i].reshape(-1))
        worlds[f_i] = np.array(ev.matrix_world, dtype=float)
        if progress is not None:
            progress(f_i + 1)
    # foreach_get gives each 4x4 matrix column-major (Blender's memory order): transpose to rows
    pose = mats.astype(np.float64).reshape(len(frames), n_bones, 4, 4).transpose(0, 1, 3, 2)
    world = np.einsum("fab,fjbc->fjac", worlds, pose)  # (F, B, 4, 4) bone -> world
    heads = world[:, :, :3, 3]
    tails_w = np.einsum("fab,fjb->fja", worlds[:, :3, :3], tails.astype(np.float64)) + worlds[:, None, :3, 3]
    rot = world[:, :, :3, :3]
    rot = rot / np.linalg.norm(rot, axis=2, keepdims=True)  # unit columns: object and bone scale out
    n_kept = len(kept)
    sel = np.asarray(kept + [end_of[k] for k in range(n_kept, len(names))], dtype=np.int64)
    pos = np.concatenate([heads[:, kept], tails_w[:, sel[n_kept:]]], axis=1)
    rot = rot[:, sel]
    pos = pos @ Z_UP_TO_Y_UP.T
    rot = np.einsum("ab,fjbc->fjac", Z_UP_TO_Y_UP, rot)
    return names, parents, is_end, pos, matrix_to_quat(rot)


def bake(context, settings, character, *, progress=None) -> dict:
    """Run the bake the panel's settings describe; returns the keying report of
    `winded.export.blender_keying.key_curves` plus "first", "last", "fps", "unit".
    progress(fraction 0..1, stage) as it goes.  Raises BakeError / winded errors."""
    from winded.export.blender import keying_data
    from winded.export.blender_keying import has_shape_keys, key_curves
    from winded.motion import motion_from_arrays
    from winded.pipeline import ClipSpec, ReadOptions, animate

    scene = context.scene
    armature = settings.armature
    if armature is None or armature.type != "ARMATURE":
        raise BakeError("pick the armature whose motion drives the face")
    meshes = [item.obj for item in settings.meshes if item.obj is not None]
    if not meshes:
        meshes = [o for o in context.selected_objects if has_shape_keys(o)]
    meshes = [o for o in meshes if has_shape_keys(o)]
    if not meshes:
        raise BakeError("add the face mesh (or meshes) with ARKit shape keys to the list, or select them")
    first, last = frame_range(scene, armature, settings.range_mode, (settings.frame_start, settings.frame_end))
    fps = scene.render.fps / scene.render.fps_base
    n = last - first + 1
    report = progress or (lambda fraction, stage: None)
    current = scene.frame_current
    try:
        names, parents, ends, pos, rot = sample_armature(
            scene, context.evaluated_depsgraph_get, armature, first, last, deform_only=settings.deform_only,
            progress=lambda done: report(0.8 * done / n, "sampling the armature"))
    finally:
        scene.frame_set(current)
    if settings.unit == "SCENE":
        unit = float(scene.unit_settings.scale_length)
    else:
        unit = None
    motion = motion_from_arrays(names, parents, pos, rot, fps=fps, is_end_site=ends, unit=unit,
                                source=f"armature {armature.name!r} (frames {first}-{last})")
    read = ReadOptions()
    if settings.bone_map:
        from winded.humanoid import load_bone_map

        read = ReadOptions(bone_map=load_bone_map(bpy_abspath(settings.bone_map)))
    report(0.8, "winded pipeline")
    session = animate([ClipSpec(motion=motion, label=armature.name)], character, fps=fps, read=read)
    data, reduction = keying_data(session.table(), key_tolerance=settings.key_tolerance)
    done = key_curves(meshes, data, frame_start=first, fps=fps,
                      progress=lambda k, total: report(0.9 + 0.1 * k / max(total, 1), "keying"))
    done.update(first=first, last=last, fps=fps, unit=motion.info["unit"],
                height_m=motion.info["standing_height_m"], keys=reduction.keys, full_keys=reduction.full_keys,
                warnings=list(motion.info.get("warnings", [])))
    return done


def bpy_abspath(path: str) -> str:
    """A path from a file-path property ('//' = beside the .blend) as an absolute path."""
    import bpy

    return bpy.path.abspath(path)
