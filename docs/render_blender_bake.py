"""Render docs/img/blender_bake.png: winded's Blender add-on baked a BVH clip onto the ICT head.

    python3 docs/render_blender_bake.py                  # -> docs/img/blender_bake.png
    python3 docs/render_blender_bake.py -o bake.png --clip ../shared/data/mocap/cmu_iclone/002_04.bvh

In Blender (bpy 5.0.1, the tests' environment, tests/bpy_env.py), with a throw-away user folder:
the extension built by scripts/build_blender_extension.py is installed from its zip, the clip
imported by Blender's BVH importer (at 0.01: the clip is in cm), the ICT FaceKit head by its OBJ
importer (tests/blender_addon_scene.py), and the add-on's operator bakes with its defaults.  The
picture is three Workbench renders side by side (Blender cannot draw its UI or viewport without
a window; a render is what a headless Blender can show): the body at the frame of peak effort
(the armature's evaluated bones drawn as rods, since armatures do not render), and the head at
the first frame and at that peak, as the baked shape keys play them.  The peak is the frame
where mouthStretch + eyeSquint + browDown + jawOpen (left side) are largest.
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO / "tests"), str(REPO / "scripts"), str(REPO / "src")]

BODY = r"""
sys.path.insert(0, {tests!r})
import numpy as np
import bmesh
from mathutils import Matrix, Vector
import blender_addon_scene as scene_setup

bpy.ops.wm.read_factory_settings(use_empty=True)
scene_setup.install_extension({zip!r})
arm = scene_setup.import_bvh({clip!r}, global_scale=0.01)
head = scene_setup.import_ict_head({ict!r})
sc = bpy.context.scene
sc.winded.armature = arm
sc.winded.meshes.add().obj = head
assert bpy.ops.winded.bake_effort_face() == {{"FINISHED"}}
report = sc.winded.last_report
curves = scene_setup.shape_key_curves(head)
first, last = (int(round(f)) for f in arm.animation_data.action.frame_range)
frames = np.arange(first, last + 1)
score = sum(np.array([curves[k].evaluate(f) for f in frames]) for k in ("mouthStretch_L", "eyeSquint_L", "browDown_L", "jawOpen"))
peak = int(frames[int(score.argmax())])

# the ICT overlay shells (eye wetness, shadows) are transparent in its own viewer: drop them
bm = bmesh.new()
bm.from_mesh(head.data)
drop = {{i for i, m in enumerate(head.data.materials) if m and m.name.split(".")[0] in ("M_EyeOcclusion", "M_LacrimalFluid", "M_EyeBlend")}}
bmesh.ops.delete(bm, geom=[f for f in bm.faces if f.material_index in drop], context="FACES_ONLY")
bm.to_mesh(head.data)
bm.free()
colors = {{"M_Face": (0.80, 0.60, 0.50), "M_BackHead": (0.80, 0.60, 0.50), "M_Teeth": (0.9, 0.88, 0.8),
          "M_GumsTongue": (0.6, 0.3, 0.3), "M_Sclera": (0.95, 0.95, 0.95), "M_Iris": (0.25, 0.16, 0.09),
          "M_EyeLashes": (0.2, 0.15, 0.1)}}
for m in head.data.materials:
    if m is not None:
        c = next((v for k, v in colors.items() if m.name.startswith(k)), (0.6, 0.6, 0.6))
        m.diffuse_color = (*c, 1.0)

sc.render.engine = "BLENDER_WORKBENCH"
sh = sc.display.shading
sh.light, sh.color_type = "STUDIO", "MATERIAL"
sh.show_cavity = True
sc.render.resolution_x = sc.render.resolution_y = {size}
sc.render.film_transparent = False
sc.world = sc.world or bpy.data.worlds.new("World")
cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
sc.collection.objects.link(cam)
sc.camera = cam

def frame_camera(lo, hi, margin):
    # orthographic, looking along +Y at the bounding box (the BVH and OBJ importers face -Y)
    c = 0.5 * (lo + hi)
    cam.data.type = "ORTHO"
    cam.data.ortho_scale = margin * max(hi[0] - lo[0], hi[2] - lo[2])
    cam.location = (c[0], lo[1] - 3.0, c[2])
    cam.rotation_euler = (np.pi / 2, 0.0, 0.0)
    cam.data.clip_end = 100.0

def render(path):
    sc.render.filepath = path
    bpy.ops.render.render(write_still=True)

# head at the first frame and at the peak
verts = np.array([head.matrix_world @ v.co for v in head.data.vertices])
frame_camera(verts.min(0), verts.max(0), 1.08)
shots = []
for f in (first, peak):
    sc.frame_set(f)
    shots.append({tmp!r} + f"/head_{{f}}.png")
    render(shots[-1])

# the body at the peak: the evaluated bones as rods (armatures do not render)
sc.frame_set(peak)
ev = arm.evaluated_get(bpy.context.evaluated_depsgraph_get())
bm = bmesh.new()
pts = []
helpers = ("Twist", "Share", "Breast", "BoneRoot")  # Character Creator's helper bones
for pb in ev.pose.bones:
    # a rod from each joint to its parent joint (the bone heads: where the BVH joints are)
    if pb.parent is None or any(w in pb.name for w in helpers) or any(w in pb.parent.name for w in helpers[-1:]):
        continue
    a, b = ev.matrix_world @ pb.parent.head, ev.matrix_world @ pb.head
    d = b - a
    if d.length < 0.01:
        continue
    rot = d.to_track_quat("Z", "Y").to_matrix().to_4x4()
    m = Matrix.Translation((a + b) / 2) @ rot
    bmesh.ops.create_cone(bm, cap_ends=True, segments=12, radius1=0.03, radius2=0.022, depth=d.length, matrix=m)
    pts += [a, b]
body_mesh = bpy.data.meshes.new("body")
bm.to_mesh(body_mesh)
bm.free()
body = bpy.data.objects.new("body", body_mesh)
sc.collection.objects.link(body)
mat = bpy.data.materials.new("body")
mat.diffuse_color = (0.35, 0.45, 0.6, 1.0)
body_mesh.materials.append(mat)
head.hide_render = True
p = np.array(pts)
frame_camera(p.min(0), p.max(0), 1.15)
shots.insert(0, {tmp!r} + "/body.png")
render(shots[0])

# side by side
imgs = [bpy.data.images.load(s) for s in shots]
w, h = imgs[0].size
px = [np.array(im.pixels[:]).reshape(h, w, 4) for im in imgs]
strip = np.concatenate(px, axis=1)
out = bpy.data.images.new("strip", width=w * len(px), height=h)
out.pixels = strip.ravel()
out.filepath_raw = {out!r}
out.file_format = "PNG"
out.save()
json.dump({{"peak": peak, "first": first, "report": report, "fps": sc.render.fps / sc.render.fps_base}}, open(OUT, "w"))
"""


def main(argv=None) -> int:
    from bpy_env import find_bpy_python, run_in_blender
    import build_blender_extension as build_ext

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--output", type=Path, default=REPO / "docs" / "img" / "blender_bake.png")
    ap.add_argument("--clip", type=Path, default=REPO.parent / "shared" / "data" / "mocap" / "cmu_iclone" / "002_04.bvh")
    ap.add_argument("--ict", type=Path, default=REPO.parent / "shared" / "data" / "heads" / "ict_facekit")
    ap.add_argument("--size", type=int, default=480, help="pixels per view (square)")
    args = ap.parse_args(argv)
    py = find_bpy_python()
    if py is None:
        raise SystemExit("no Blender Python (bpy): run ./install.sh --test or set WINDED_BPY_PYTHON")
    with tempfile.TemporaryDirectory() as tmp:
        name, data = build_ext.build()
        zip_path = Path(tmp) / name
        zip_path.write_bytes(data)
        staged = Path(tmp) / "strip.png"
        body = BODY.format(tests=str(REPO / "tests"), zip=str(zip_path), clip=str(args.clip.resolve()),
                           ict=str(args.ict.resolve()), size=args.size, tmp=tmp, out=str(staged))
        env = {"BLENDER_USER_RESOURCES": str(Path(tmp) / "blender_user"), "PYTHONPATH": ""}
        res = run_in_blender(str(py), Path(tmp), body, env=env, timeout=1200)
        args.output.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(staged), str(args.output) + ".part")
        os.replace(str(args.output) + ".part", args.output)
    print(f"wrote {args.output}: body at frame {res['peak']} (peak effort), head at frames {res['first']} and "
          f"{res['peak']} of {args.clip.name}\n{res['report']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
