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

`BakeJob` runs these as steps (sampling in chunks, the pipeline in a worker thread, keying in
one step), so the modal operator can draw a progress bar between them and Esc can stop it
before anything is keyed; `BakeJob.run()` is the same work at once.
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


class ArmatureSampler:
    """World transforms of the armature's joints at frames first..last, sampled a few frames
    at a time (`sample`), so the modal operator can draw its progress between the chunks.
    `result()`: (names, parents, is_end_site, positions (F, J, 3), rotations_xyzw (F, J, 4)) in
    winded's axes and Blender units."""

    def __init__(self, armature, first: int, last: int, *, deform_only: bool = True):
        self.armature = armature
        self.kept, self.names, self.parents, self.is_end, self.end_of = skeleton_of(armature, deform_only)
        self.frames = range(first, last + 1)
        n_bones = len(armature.pose.bones)
        self.mats = np.empty((len(self.frames), n_bones, 16), dtype=np.float32)
        self.tails = np.empty((len(self.frames), n_bones, 3), dtype=np.float32)
        self.worlds = np.empty((len(self.frames), 4, 4))
        self.done = 0

    def sample(self, scene, depsgraph_of, until_s: float | None = None) -> bool:
        """Sample frames (at least one) until time.perf_counter() passes until_s (None: all);
        True when every frame is sampled.  depsgraph_of() returns the evaluated depsgraph."""
        import time

        while self.done < len(self.frames):
            f_i = self.done
            scene.frame_set(self.frames[f_i])
            ev = self.armature.evaluated_get(depsgraph_of())
            ev.pose.bones.foreach_get("matrix", self.mats[f_i].reshape(-1))
            ev.pose.bones.foreach_get("tail", self.tails[f_i].reshape(-1))
            self.worlds[f_i] = np.array(ev.matrix_world, dtype=float)
            self.done += 1
            if until_s is not None and time.perf_counter() >= until_s:
                break
        return self.done == len(self.frames)

    def result(self):
        from winded.dsp import matrix_to_quat

        n_frames, n_bones = self.mats.shape[:2]
        worlds, kept, names = self.worlds, self.kept, self.names
        # foreach_get gives each 4x4 matrix column-major (Blender's memory order): transpose to rows
        pose = self.mats.astype(np.float64).reshape(n_frames, n_bones, 4, 4).transpose(0, 1, 3, 2)
        world = np.einsum("fab,fjbc->fjac", worlds, pose)  # (F, B, 4, 4) bone -> world
        heads = world[:, :, :3, 3]
        tails_w = np.einsum("fab,fjb->fja", worlds[:, :3, :3], self.tails.astype(np.float64)) + worlds[:, None, :3, 3]
        rot = world[:, :, :3, :3]
        rot = rot / np.linalg.norm(rot, axis=2, keepdims=True)  # unit columns: object and bone scale out
        n_kept = len(kept)
        sel = np.asarray(kept + [self.end_of[k] for k in range(n_kept, len(names))], dtype=np.int64)
        pos = np.concatenate([heads[:, kept], tails_w[:, sel[n_kept:]]], axis=1)
        rot = rot[:, sel]
        pos = pos @ Z_UP_TO_Y_UP.T
        rot = np.einsum("ab,fjbc->fjac", Z_UP_TO_Y_UP, rot)
        return names, self.parents, self.is_end, pos, matrix_to_quat(rot)


class Cancelled(Exception):
    """The user cancelled the bake (Esc)."""


# Where each stage ends on the progress bar (0..1), from the stage times of the 241-frame test
# clip (CMU 02_04 through Blender's BVH importer, the ICT head, bpy 5.0.1, load average 6.6 on 2
# cores; BakeJob.times_s, printed by tests/test_blender_addon.py): sampling 1.59 s (6.6 ms a
# frame, Blender evaluating the scene), the pipeline 0.10 s, keying < 0.01 s.
SAMPLING_END, PIPELINE_END = 0.9, 0.99
STEP_S = 0.05  # the modal operator's work per timer step: Blender redraws about 20 times a second
# winded.pipeline.animate's progress stages, in order, and where each starts within the
# pipeline's part (same clip, warm, outside Blender: reading 5 ms, mechanics 60 ms, physiology
# 10 ms, expression 10 ms, keying data 25 ms)
PIPELINE_STAGES = (("reading", 0.0), ("mechanics", 0.05), ("physiology", 0.6), ("expression", 0.7), ("done", 0.8))


class BakeJob:
    """The bake the panel's settings describe, in steps.  `step()` advances it and returns True
    when it is finished (`result` then holds the report); `fraction` (0..1) and `stage` say
    where it is; `cancel()` stops it with the scene as it was.  `run()` does every step at once
    (the blocking operator).

    1. sampling: frame_set + the evaluated bones on the main thread (bpy is not thread safe),
       frames in chunks of about step_s seconds (at least one frame);
    2. winded's pipeline on the sampled arrays: in a worker thread when `threaded` (it touches
       no Blender data: the UI keeps drawing and Esc is seen; the thread checks the cancel flag
       at each of the pipeline's progress calls and stops there), else inline;
    3. keying: `key_curves` in one step on the main thread.  It is the only step that changes
       the file's data, so a cancel (between steps) leaves nothing half applied; the frame the
       scene was on is restored after sampling and on cancel.
    Errors the user can fix raise BakeError / winded's errors from `__init__` or `step`."""

    def __init__(self, context, settings, character, *, threaded: bool = False, step_s: float = 0.05):
        from winded.export.blender_keying import has_shape_keys
        from winded.pipeline import ReadOptions

        scene = self.scene = context.scene
        armature = self.armature = settings.armature
        if armature is None or armature.type != "ARMATURE":
            raise BakeError("pick the armature whose motion drives the face")
        meshes = [item.obj for item in settings.meshes if item.obj is not None]
        if not meshes:
            meshes = [o for o in context.selected_objects if has_shape_keys(o)]
        self.meshes = [o for o in meshes if has_shape_keys(o)]
        if not self.meshes:
            raise BakeError("add the face mesh (or meshes) with ARKit shape keys to the list, or select them")
        self.first, self.last = frame_range(scene, armature, settings.range_mode, (settings.frame_start, settings.frame_end))
        self.fps = scene.render.fps / scene.render.fps_base
        self.unit = float(scene.unit_settings.scale_length) if settings.unit == "SCENE" else None
        self.read = ReadOptions()
        if settings.bone_map:  # read (and refused) before the long work
            from winded.humanoid import load_bone_map

            self.read = ReadOptions(bone_map=load_bone_map(bpy_abspath(settings.bone_map)))
        self.character, self.key_tolerance = character, settings.key_tolerance
        self.threaded, self.step_s = threaded, step_s
        self._depsgraph_of = context.evaluated_depsgraph_get
        self._frame_was = scene.frame_current
        self.sampler = ArmatureSampler(armature, self.first, self.last, deform_only=settings.deform_only)
        self.state, self.stage, self.fraction = "sampling", "sampling frames", 0.0
        self.result, self.times_s = None, {}
        self._cancel = None  # threading.Event while the pipeline runs in a thread
        self._thread = self._outcome = None
        self._clock = None

    # -------------------------------------------------------------- steps
    def step(self) -> bool:
        import time

        now = time.perf_counter()
        if self._clock is None:
            self._clock = now
        if self.state == "sampling":
            done = self.sampler.sample(self.scene, self._depsgraph_of, None if self.step_s is None else now + self.step_s)
            n = len(self.sampler.frames)
            self.stage, self.fraction = f"sampling frame {self.sampler.done} of {n}", SAMPLING_END * self.sampler.done / n
            if done:
                self.scene.frame_set(self._frame_was)
                self._lap("sampling")
                self._start_pipeline()
            return False
        if self.state == "pipeline":
            if self._thread is not None and self._thread.is_alive():
                return False
            self._thread = None
            error, value = self._outcome
            if error is not None:
                self.state = "failed"
                raise error
            self.state, self.stage, self.fraction = "keying", "keying shape keys", PIPELINE_END
            self._lap("pipeline")
            self._data = value
            return False
        if self.state == "keying":
            self.result = self._key()
            self.state, self.stage, self.fraction = "done", "done", 1.0
            self._lap("keying")
            return True
        raise RuntimeError(f"winded: the bake is {self.state}")

    def run(self) -> dict:
        try:
            while not self.step():
                pass
        except BaseException:
            self.cancel()  # the scene back on its frame
            raise
        return self.result

    def cancel(self) -> None:
        """Stop the bake: the scene back on its frame, the pipeline thread told to stop at its
        next progress call, nothing keyed."""
        if self.state == "sampling":
            self.scene.frame_set(self._frame_was)
        if self._cancel is not None:
            self._cancel.set()
        self.state, self.stage = "cancelled", "cancelled"

    def wait(self, timeout_s: float) -> bool:
        """Wait for the pipeline thread to end (after cancel()); True when none is running."""
        if self._thread is not None:
            self._thread.join(timeout_s)
        return self._thread is None or not self._thread.is_alive()

    # -------------------------------------------------------------- the parts
    def _lap(self, name):
        import time

        now = time.perf_counter()
        self.times_s[name] = now - self._clock
        self._clock = now

    def _start_pipeline(self):
        import threading

        self.state, self.stage, self.fraction = "pipeline", "reading", SAMPLING_END
        motion_arrays = self.sampler.result()
        if not self.threaded:
            self._outcome = (None, self._pipeline(motion_arrays, None))
            return
        self._cancel = threading.Event()

        def work():
            try:
                self._outcome = (None, self._pipeline(motion_arrays, self._cancel))
            except Exception as e:  # handed to the main thread by step()
                self._outcome = (e, None)

        self._thread = threading.Thread(target=work, name="winded bake", daemon=True)
        self._thread.start()

    def _pipeline(self, motion_arrays, cancel):
        """Motion -> winded.pipeline.animate -> keying data: no bpy here (it may run in a thread)."""
        from winded.export.blender import keying_data
        from winded.motion import motion_from_arrays
        from winded.pipeline import ClipSpec, animate

        names, parents, ends, pos, rot = motion_arrays
        span = PIPELINE_END - SAMPLING_END

        def progress(stage, fraction):
            if cancel is not None and cancel.is_set():
                raise Cancelled()
            base = next((v for k, v in PIPELINE_STAGES if stage.startswith(k)), None)
            if base is not None:  # the pipeline's own stage names (reading, mechanics of..., ...)
                self.stage, self.fraction = stage.split(" of ")[0], SAMPLING_END + span * base

        motion = motion_from_arrays(names, parents, pos, rot, fps=self.fps, is_end_site=ends, unit=self.unit,
                                    source=f"armature {self.armature.name!r} (frames {self.first}-{self.last})")
        session = animate([ClipSpec(motion=motion, label=self.armature.name)], self.character, fps=self.fps,
                          read=self.read, progress=progress)
        data, reduction = keying_data(session.table(), key_tolerance=self.key_tolerance)
        return motion, data, reduction

    def _key(self):
        from winded.export.blender_keying import key_curves

        motion, data, reduction = self._data
        done = key_curves(self.meshes, data, frame_start=self.first, fps=self.fps)
        done.update(first=self.first, last=self.last, fps=self.fps, unit=motion.info["unit"],
                    height_m=motion.info["standing_height_m"], keys=reduction.keys, full_keys=reduction.full_keys,
                    warnings=list(motion.info.get("warnings", [])))
        return done


def bpy_abspath(path: str) -> str:
    """A path from a file-path property ('//' = beside the .blend) as an absolute path."""
    import bpy

    return bpy.path.abspath(path)
