"""winded's Blender add-on (engines/blender, built by scripts/build_blender_extension.py) in real
Blender (bpy 5.0.1): installed from its zip like a user would, it bakes the face of a BVH clip
imported by Blender's own importer onto the ICT FaceKit head imported by Blender's OBJ importer,
and the keyed shape keys play what `winded animate` computes from the same file.

The extension zip is built once per run (a session fixture); Blender runs once for the bake
checks (installing, importing and baking twice take about 20 s at idle)."""
from __future__ import annotations

import base64
import hashlib
import io
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest

from bpy_env import run_in_blender
from conftest import ICT_HEAD, MOCAP, REPO

sys.path.insert(0, str(REPO / "scripts"))
import build_blender_extension as build_ext  # noqa: E402

CLIP = MOCAP / "cmu_iclone" / "002_04.bvh"  # jump, balance: 241 frames at 60 fps, no T-pose frame


@pytest.fixture(scope="session")
def extension_zip(tmp_path_factory) -> Path:
    name, data = build_ext.build()
    path = tmp_path_factory.mktemp("blender_ext") / name
    path.write_bytes(data)
    return path


def test_extension_zip_holds_the_manifest_the_add_on_and_a_valid_winded_wheel(extension_zip):
    z = zipfile.ZipFile(extension_zip)
    manifest = tomllib.loads(z.read("blender_manifest.toml").decode())
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    assert manifest["id"] == "winded_effort_face" and manifest["type"] == "add-on"
    assert manifest["version"] == project["version"] and manifest["blender_version_min"] == "4.2.0"
    assert "wheels" not in manifest["permissions"]  # a top-level key, not inside [permissions]
    wheels = manifest["wheels"]
    assert wheels == [f"./wheels/winded-{project['version']}-py3-none-any.whl"]
    assert {"__init__.py", "bake.py"} <= set(z.namelist())
    wheel = zipfile.ZipFile(io.BytesIO(z.read(wheels[0][2:])))
    names = set(wheel.namelist())
    modules = {p.relative_to(REPO / "src").as_posix() for p in (REPO / "src" / "winded").rglob("*.py")
               if "__pycache__" not in p.parts}
    assert modules <= names and "winded/export/blender_keying.py" in names
    assert not any("/static/" in n for n in names)
    dist = f"winded-{project['version']}.dist-info"
    meta = wheel.read(f"{dist}/METADATA").decode()
    assert f"Version: {project['version']}" in meta and "Requires-Python: >=3.11" in meta
    assert "Tag: py3-none-any" in wheel.read(f"{dist}/WHEEL").decode()
    # RECORD: every file with its sha256 and size (what pip and Blender's wheel manager check)
    rows = [r.split(",") for r in wheel.read(f"{dist}/RECORD").decode().splitlines()]
    assert {r[0] for r in rows} == names
    for path, digest, size in rows:
        if path.endswith("RECORD"):
            continue
        data = wheel.read(path)
        assert digest == "sha256=" + base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
        assert int(size) == len(data)
    assert build_ext.build()[1] == extension_zip.read_bytes()  # reproducible: same sources, same bytes


def test_manifest_version_must_be_winded_s(tmp_path):
    text = (REPO / "engines" / "blender" / "blender_manifest.toml").read_text()
    with pytest.raises(SystemExit, match="differs from pyproject.toml's '9.9.9'"):
        build_ext.manifest_with_wheels(text, ["w.whl"], "9.9.9")


def _animate_csv(tmp_path: Path):
    from winded.export.curves import arkit_columns, read_csv

    out = tmp_path / "animate.csv"
    r = subprocess.run([sys.executable, "-m", "winded", "animate", str(CLIP), "--format", "csv", "-o", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    table = read_csv(out)
    names, w = arkit_columns(table)
    return table.time_s, dict(zip(names, np.clip(w, 0, 1).T))


BAKE = r"""
sys.path.insert(0, {tests!r})
import blender_addon_scene as scene_setup
bpy.ops.wm.read_factory_settings(use_empty=True)
scene_setup.install_extension({zip!r})
import winded
from winded.character import Character
arm = scene_setup.import_bvh({clip!r})
head = scene_setup.import_ict_head({ict!r})
sc = bpy.context.scene
s = sc.winded
ext = sys.modules["bl_ext.user_default.winded_effort_face"]
defaults_are_winded_s = ext.character_from(sc.winded_character) == Character()
s.armature = arm
s.meshes.add().obj = head
s.key_tolerance = 0.0                        # a key every frame: compared frame by frame
# Blender's UI pushes an undo step after an operator with UNDO in bl_options finishes; bpy.ops
# calls in background mode do not, so the steps the UI would push are pushed here
undo_flag = "UNDO" in ext.WINDED_OT_bake_effort_face.bl_options
bpy.ops.ed.undo_push(message="before the bake")
r = bpy.ops.winded.bake_effort_face()
bpy.ops.ed.undo_push(message="Bake effort face")
head = bpy.data.objects["ICT_head"]
curves = scene_setup.shape_key_curves(head)
first, last = (int(round(f)) for f in arm.animation_data.action.frame_range)
frames = list(range(first, last + 1))
keyed = {{name: [fc.evaluate(f) for f in frames] for name, fc in curves.items()}}
ad = head.data.shape_keys.animation_data
slotted = hasattr(ad.action, "layers")
slot = ad.action_slot.identifier if slotted else ""
report = s.last_report
fps = sc.render.fps / sc.render.fps_base
n_keys = {{name: len(fc.keyframe_points) for name, fc in curves.items()}}
interp = sorted({{k.interpolation for fc in curves.values() for k in fc.keyframe_points}})
# modules the bake loaded from outside Blender: the extension's wheels
site = bpy.utils.user_resource("EXTENSIONS", path=".local")
from_wheels = sorted({{m.split(".")[0] for m, mod in list(sys.modules.items())
                      if getattr(mod, "__file__", None) and mod.__file__.startswith(site)}})
heavy = sorted(m for m in ("scipy", "sklearn", "matplotlib", "pygltflib", "typer") if m in sys.modules)

# a retargeted rig: a copy of the armature with no animation of its own, each bone following the
# BVH rig through a Copy Transforms constraint, bones renamed into a namespace ("rig:CC_Base_Hip")
bpy.ops.object.select_all(action="DESELECT")
arm.select_set(True)
bpy.context.view_layer.objects.active = arm
bpy.ops.object.duplicate()
copy = bpy.context.active_object
copy.animation_data_clear()
for pb in copy.pose.bones:
    c = pb.constraints.new("COPY_TRANSFORMS")
    c.target, c.subtarget = arm, pb.name
for b in copy.data.bones:
    b.name = "rig:" + b.name
bone_names = [b.name for b in copy.data.bones][:3]
s.armature = copy
s.range_mode = "CUSTOM"
s.frame_start, s.frame_end = first, last
r2 = bpy.ops.winded.bake_effort_face()
bpy.ops.ed.undo_push(message="Bake effort face (retargeted)")
curves2 = scene_setup.shape_key_curves(bpy.data.objects["ICT_head"])
retargeted = {{name: [fc.evaluate(f) for f in frames] for name, fc in curves2.items()}}
n_actions = len(bpy.data.actions)

# undo: the retargeted bake goes (the first bake's action is back), then the first bake goes
bpy.ops.ed.undo()
ad_after = bpy.data.objects["ICT_head"].data.shape_keys.animation_data
undone = [ad_after is not None and ad_after.action is not None and ad_after.action.name == "winded",
          "002_04.001" not in bpy.data.objects]
bpy.ops.ed.undo()
undone.append(bpy.data.objects["ICT_head"].data.shape_keys.animation_data is None)

# an armature with no action: a one-line error, nothing keyed
empty = bpy.data.objects.new("EmptyRig", bpy.data.armatures.new("EmptyRig"))
bpy.context.scene.collection.objects.link(empty)
s = bpy.context.scene.winded
s.armature, s.range_mode = empty, "ACTION"
try:
    r3 = bpy.ops.winded.bake_effort_face()
    err = None
except RuntimeError as e:
    r3, err = None, str(e)
json.dump({{"result": sorted(r), "result2": sorted(r2), "keyed": keyed, "retargeted": retargeted, "slotted": slotted,
           "slot": slot, "report": report, "n_keys": n_keys, "interp": interp, "from_wheels": from_wheels,
           "heavy": heavy, "winded_file": winded.__file__, "site": site, "defaults": defaults_are_winded_s,
           "fps": fps, "frames": frames, "bone_names": bone_names,
           "undone": undone, "undo_flag": undo_flag, "n_actions": n_actions, "error": err, "version": bpy.app.version_string}},
          open(OUT, "w"))
"""


@pytest.fixture(scope="module")
def baked(bpy_python, extension_zip, tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp("blender_bake")
    body = BAKE.format(tests=str(REPO / "tests"), zip=str(extension_zip), clip=str(CLIP), ict=str(ICT_HEAD))
    # no PYTHONPATH: winded must come from the extension's wheel, not from this checkout
    env = {"BLENDER_USER_RESOURCES": str(tmp / "blender_user"), "PYTHONPATH": ""}
    return run_in_blender(bpy_python, tmp, body, env=env, timeout=420)


def test_the_bake_keys_what_winded_animate_computes_from_the_same_bvh(baked, tmp_path):
    time_s, animate = _animate_csv(tmp_path)
    assert baked["result"] == ["FINISHED"]
    assert baked["winded_file"].startswith(baked["site"])  # winded came from the bundled wheel
    frames = np.array(baked["frames"])
    assert len(frames) == len(time_s) == 241
    np.testing.assert_allclose((frames - frames[0]) / baked["fps"], time_s, atol=1e-6)
    # the 25 ICT shapes (browDown_L, ..., jawOpen) matched their ARKit curves across spellings;
    # mouthClose / cheekPuff ... included
    ict_shapes = sorted(p.name[:-len(".obj.gz")] for p in ICT_HEAD.glob("*.obj.gz") if not p.name.startswith("generic"))
    assert sorted(baked["keyed"]) == ict_shapes
    assert "keyed 25 shape keys over frames 1-241" in baked["report"] and "browDown_L" in baked["report"]
    assert "29 ARKit curves had no shape key" in baked["report"] and "tongueOut" in baked["report"]
    from winded.retarget import canonical_arkit_name

    worst, where, active = 0.0, "", 0
    for shape, values in baked["keyed"].items():
        # an unsided ARKit curve (cheekPuff) keys both halves of a split shape (cheekPuff_L, _R)
        ref = animate[canonical_arkit_name(shape) or canonical_arkit_name(shape.rsplit("_", 1)[0])]
        diff = np.abs(np.asarray(values) - ref)
        if diff.max() > worst:
            worst, where = float(diff.max()), f"{shape} at frame {frames[int(diff.argmax())]}"
        active += ref.max() > 0.05
    print(f"Blender bake vs winded animate on {CLIP.name}, {len(frames)} frames, 25 shape keys: "
          f"max |difference| {worst:.2e} ({where})")
    assert active >= 10  # the comparison is not between zero curves
    assert worst <= 1e-3
    assert all(n == len(frames) for n in baked["n_keys"].values()) and baked["interp"] == ["LINEAR"]
    if baked["slotted"]:  # Blender 4.4+: a slotted action, one slot for the head's Key
        assert baked["slot"].startswith("KE")


def test_the_add_on_s_defaults_are_winded_s_and_it_needs_only_winded_from_its_wheels(baked):
    assert baked["defaults"] is True
    assert baked["from_wheels"] == ["winded"]
    assert baked["heavy"] == []  # scipy, scikit-learn, matplotlib... are not bundled and not needed


def test_a_retargeted_rig_bakes_the_same_face_through_its_constraints(baked):
    assert baked["result2"] == ["FINISHED"] and baked["bone_names"][0].startswith("rig:")
    worst = max(np.abs(np.asarray(baked["retargeted"][k]) - np.asarray(baked["keyed"][k])).max() for k in baked["keyed"])
    print(f"retargeted (Copy Transforms) rig vs the BVH rig: max |difference| {worst:.2e}")
    assert worst <= 1e-4


def test_the_bake_is_one_undo_step_and_bad_settings_are_one_line(baked):
    assert baked["n_actions"] >= 3  # the BVH's action and one per bake
    assert baked["undo_flag"] is True
    assert baked["undone"] == [True, True, True]
    assert baked["error"] is not None and "has no active action" in baked["error"] and "\n" not in baked["error"].strip()
