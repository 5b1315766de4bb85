"""Test data for the FBX and glTF readers, made by real exporters: a shared CMU BVH imported with
Blender's own BVH importer and written by Blender's own FBX (binary 7.4) and glTF (GLB) exporters,
in the bpy test environment (tests/bpy_env.py).

The BVH is imported at winded's metres per unit for it (CMU units for the cgspeed clips), so the
exported files are in metres as a real character's would be; a second action holding the
clip's first EXTRA_TAKE_FRAMES frames makes the files multi-take (FBX: one animation stack per
action; glTF: one animation per action), and a small mesh skinned to the armature makes the FBX
exporter write the bind pose.  The scene's frame range is the first action's keys
(Blender's BVH importer leaves one frame more, which the FBX exporter would bake).

Exports are cached in the temp folder keyed by the BVH's bytes, this script and the bpy version
(about 15 s of Blender per clip on an idle machine), so a test run pays for them once.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import tempfile
import textwrap
from pathlib import Path

from bpy_env import bpy_candidates, find_bpy_python, bpy_version

EXTRA_TAKE_FRAMES = 60
MAIN_TAKE = "clip"
EXTRA_TAKE = "clip_start"

SCRIPT = textwrap.dedent('''
    import bpy, json, sys
    src, out, scale, extra = sys.argv[-4], sys.argv[-3], float(sys.argv[-2]), int(sys.argv[-1])
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_anim.bvh(filepath=src, global_scale=scale, frame_start=1, use_fps_scale=False,
                            update_scene_fps=True, update_scene_duration=True, rotate_mode="NATIVE",
                            axis_forward="-Z", axis_up="Y")
    arm = [o for o in bpy.data.objects if o.type == "ARMATURE"][0]
    act = arm.animation_data.action
    act.name = "%(main)s"
    first, last = (int(round(f)) for f in act.frame_range)
    sc = bpy.context.scene
    sc.frame_start, sc.frame_end = first, last
    # a second action: the first `extra` frames of the clip
    act2 = act.copy()
    act2.name = "%(extra)s"
    fcurves = act2.fcurves if hasattr(act2, "fcurves") and len(act2.fcurves) else \\
        act2.layers[0].strips[0].channelbag(act2.slots[0]).fcurves
    for fc in fcurves:
        pts = fc.keyframe_points
        for k in range(len(pts) - 1, -1, -1):
            if pts[k].co[0] > first + extra - 1:
                pts.remove(pts[k], fast=True)
        fc.update()
    act2.use_fake_user = True
    track = arm.animation_data.nla_tracks.new()
    track.strips.new(act2.name, first, act2)
    track.mute = True
    arm.animation_data.action = act
    # a skinned mesh, as characters come: the FBX exporter then writes the armature's bind pose
    bpy.ops.mesh.primitive_cube_add(size=0.2)
    body = bpy.context.active_object
    body.name = "Body"
    group = body.vertex_groups.new(name=arm.data.bones[0].name)
    group.add(list(range(len(body.data.vertices))), 1.0, "REPLACE")
    body.modifiers.new("Armature", "ARMATURE").object = arm
    body.parent = arm
    bpy.ops.export_scene.fbx(filepath=out + ".fbx", use_selection=False, add_leaf_bones=True,
                             bake_anim=True, bake_anim_use_all_actions=True, bake_anim_use_nla_strips=False,
                             bake_anim_force_startend_keying=True, bake_anim_simplify_factor=0.0)
    # the same scene declared Z up (GlobalSettings UpAxis Z): ufbx must turn it to Y up
    bpy.ops.export_scene.fbx(filepath=out + "_zup.fbx", use_selection=False, add_leaf_bones=True,
                             axis_forward="Y", axis_up="Z",
                             bake_anim=True, bake_anim_use_all_actions=True, bake_anim_use_nla_strips=False,
                             bake_anim_force_startend_keying=True, bake_anim_simplify_factor=0.0)
    bpy.ops.export_scene.gltf(filepath=out + ".glb", export_format="GLB", export_animations=True,
                              export_animation_mode="ACTIONS", export_force_sampling=True,
                              export_optimize_animation_size=False, export_leaf_bone=True)
    json.dump({"fps": sc.render.fps / sc.render.fps_base, "first": first, "last": last,
               "bones": len(arm.data.bones), "version": bpy.app.version_string}, open(out + ".json", "w"))
''') % {"main": MAIN_TAKE, "extra": EXTRA_TAKE}


def export_dir() -> Path:
    return Path(tempfile.gettempdir()) / "winded-test-exports"


def blender_exports(bvh: Path, metres_per_unit: float) -> dict:
    """{"fbx": Path, "fbx_zup": Path, "glb": Path, "meta": dict} of `bvh` exported by Blender
    (cached); fbx_zup is the same scene written with Z up."""
    py = find_bpy_python()
    assert py is not None, (f"no Blender Python at {' or '.join(map(str, bpy_candidates()))}: run ./install.sh --test "
                            "(it installs bpy from PyPI) or set WINDED_BPY_PYTHON")
    key = hashlib.sha256(Path(bvh).read_bytes() + SCRIPT.encode() + f"{metres_per_unit!r}{bpy_version()}".encode())
    folder = export_dir() / key.hexdigest()[:20]
    stem = folder / Path(bvh).stem
    if not (stem.with_suffix(".json")).is_file():
        stage = Path(tempfile.mkdtemp(prefix="stage-", dir=export_dir() if export_dir().is_dir()
                                      else _mkdir(export_dir())))
        script = stage / "export.py"
        script.write_text(SCRIPT)
        proc = subprocess.run([str(py), str(script), str(bvh), str(stage / Path(bvh).stem), repr(metres_per_unit),
                               str(EXTRA_TAKE_FRAMES)], capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
        script.unlink()
        try:
            os.rename(stage, folder)
        except OSError:  # another run made it meanwhile
            shutil.rmtree(stage, ignore_errors=True)
    return {"fbx": stem.with_suffix(".fbx"), "glb": stem.with_suffix(".glb"),
            "fbx_zup": stem.parent / f"{stem.name}_zup.fbx",
            "meta": json.loads(stem.with_suffix(".json").read_text())}


def _mkdir(p: Path) -> Path:
    p.mkdir(parents=True, exist_ok=True)
    return p
