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
import os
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


def _animate_csv(tmp_path: Path, *options: str):
    from winded.export.curves import arkit_columns, read_csv

    out = tmp_path / "animate.csv"
    r = subprocess.run([sys.executable, "-m", "winded", "animate", str(CLIP), *options, "--format", "csv", "-o", str(out)],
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

# the panel's draw(), on a layout that records what it is asked to show (no UI without a window)
class Layout:
    shown, missing = [], []
    def __getattr__(self, name):             # column(), row(), box(), label(), ...: more layout
        return lambda *a, **k: self
    def prop(self, data, name, **k):
        (self.shown if name in data.bl_rna.properties else self.missing).append(name)
    def operator(self, idname, **k):
        mod, op = idname.split(".")
        (self.shown if hasattr(getattr(bpy.ops, mod), op) else self.missing).append(idname)
class Panel:
    layout = Layout()
ext.WINDED_PT_bake.draw(Panel(), bpy.context)
s.range_mode = "CUSTOM"; sc.winded_character.engine = "MODEL"
ext.WINDED_PT_bake.draw(Panel(), bpy.context)
s.range_mode = "ACTION"; sc.winded_character.engine = "RULES"
panel = {{"shown": sorted(set(Layout.shown)), "missing": Layout.missing}}
# Blender's UI pushes an undo step after an operator with UNDO in bl_options finishes; bpy.ops
# calls in background mode do not, so the steps the UI would push are pushed here
undo_flag = "UNDO" in ext.WINDED_OT_bake_effort_face.bl_options
bpy.ops.ed.undo_push(message="before the bake")
import time
t0 = time.perf_counter()
r = bpy.ops.winded.bake_effort_face()
bake_s = time.perf_counter() - t0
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
# a character other than the default and a learned face model, through the panel's properties
arm, head = bpy.data.objects["002_04"], bpy.data.objects["ICT_head"]
s.armature, s.range_mode = arm, "ACTION"
c = bpy.context.scene.winded_character
c.age, c.sex, c.mass, c.load_back, c.seed = 50, "male", 82, 8, 7
c.use_hr_max, c.hr_max = True, 175
c.expressiveness = (1.2, 1.0, 0.8, 1.0)
c.engine, c.face_model = "MODEL", {model!r}
r4 = bpy.ops.winded.bake_effort_face()
curves4 = scene_setup.shape_key_curves(head)
keyed_model = {{name: [fc.evaluate(f) for f in frames] for name, fc in curves4.items()}}
heavy_after_model = sorted(m for m in ("scipy", "sklearn") if m in sys.modules)

# the default character again, and the clip as an NLA strip instead of the active action
for k in c.bl_rna.properties.keys():
    if k != "rna_type":
        c.property_unset(k)
ad = arm.animation_data
act = ad.action
track = ad.nla_tracks.new()
track.strips.new("take", int(act.frame_range[0]), act)
ad.action = None
s.range_mode = "NLA"
r5 = bpy.ops.winded.bake_effort_face()
curves5 = scene_setup.shape_key_curves(head)
keyed_nla = {{name: [fc.evaluate(f) for f in frames] for name, fc in curves5.items()}}
nla_report = s.last_report

# the modal operator, as Blender's window manager drives it: background bpy has no event loop
# (no timer events arrive, invoke() runs blocking there), so the operator's modal() is called
# here with the events the WM would send, and the status bar's header is drawn on a recording
# layout after each step, as the WM redraws it
class Ev:
    def __init__(self, type, value="NOTHING"):
        self.type, self.value = type, value
class Op:                                    # the operator's state modal() uses, and report()
    def __init__(self, job):
        self._job, self._timer, self.reports = job, None, []
    def report(self, kind, text):
        self.reports.append(text)
class StatusLayout:
    def __init__(self):
        self.calls = []
    def row(self, **k):
        return self
    def progress(self, **k):
        self.calls.append(("progress", round(k["factor"], 6), k["text"], k.get("type")))
    def label(self, **k):
        self.calls.append(("label", k["text"]))
class Header:
    def __init__(self):
        self.layout = StatusLayout()
def status():
    h = Header()
    ext.draw_status(h, bpy.context)
    return h.layout.calls
def start_modal():
    job = ext.new_job(bpy.context, threaded=True, step_s=0.0)   # one frame per step
    ext._running["job"] = job                                     # as invoke() does
    return job, Op(job)
op_cls = ext.WINDED_OT_bake_effort_face
head_action = lambda: bpy.data.objects["ICT_head"].data.shape_keys.animation_data.action.name
progress_api = [p.identifier for p in bpy.types.UILayout.bl_rna.functions["progress"].parameters]
status_hooked = ext.draw_status in bpy.types.STATUSBAR_HT_header._dyn_ui_initialize()
bpy.context.scene.frame_set(17)
action_before_modal, n_actions_before_modal = head_action(), len(bpy.data.actions)
bpy.ops.ed.undo_push(message="before the modal bake")
job, op = start_modal()
seen, held = [], []
deadline = time.monotonic() + 200
while True:
    held.append(sorted(op_cls.modal(op, bpy.context, Ev("MOUSEMOVE"))))
    r6 = op_cls.modal(op, bpy.context, Ev("TIMER"))
    seen.append(status())
    if r6 != {{"RUNNING_MODAL"}}:
        break
    if job._thread is not None:              # the pipeline's thread: poll as the timer would
        job._thread.join(0.01)
    assert time.monotonic() < deadline, "the modal bake did not finish"
bpy.ops.ed.undo_push(message="Bake effort face")  # what the WM does when an UNDO operator finishes
modal_frame = bpy.context.scene.frame_current
action_modal = head_action()
keyed_modal = {{name: [fc.evaluate(f) for f in frames] for name, fc in scene_setup.shape_key_curves(bpy.data.objects["ICT_head"]).items()}}
modal = {{"result": sorted(r6), "held": sorted(set(map(tuple, held))), "seen": seen, "times_s": job.times_s,
         "frame": modal_frame, "action": action_modal, "action_before": action_before_modal,
         "reports": op.reports}}
bpy.ops.ed.undo()                             # one step back: the NLA bake's action again
modal["undone_action"] = head_action()
modal["undone_n_actions"] = len(bpy.data.actions)
modal["n_actions_before"] = n_actions_before_modal
# the button's call (INVOKE_DEFAULT) in background Blender: invoke() falls back to the blocking bake
r_invoke = bpy.ops.winded.bake_effort_face("INVOKE_DEFAULT")
modal["invoke_result"] = sorted(r_invoke)
modal["invoke_keyed"] = {{name: [fc.evaluate(f) for f in frames]
                          for name, fc in scene_setup.shape_key_curves(bpy.data.objects["ICT_head"]).items()}}

# Esc at each stage: before sampling ends, while the pipeline's thread runs, before keying
cancels = {{}}
for stop_at in ("sampling", "pipeline", "keying"):
    bpy.context.scene.frame_set(17)
    before = (head_action(), len(bpy.data.actions))
    job, op = start_modal()
    steps = 0
    while job.state != stop_at or (stop_at == "sampling" and steps < 3):
        op_cls.modal(op, bpy.context, Ev("TIMER"))
        steps += 1
        if job._thread is not None:
            job._thread.join(0.01)
        assert time.monotonic() < deadline + 200, f"the bake did not reach {{stop_at}}"
    r_esc = op_cls.modal(op, bpy.context, Ev("ESC", "PRESS"))
    stopped = job.wait(60)
    cancels[stop_at] = {{"result": sorted(r_esc), "frame": bpy.context.scene.frame_current, "same": (head_action(), len(bpy.data.actions)) == before,
                        "status": status(), "thread_ended": stopped, "reports": op.reports, "steps": steps,
                        "thread_outcome": None if job._outcome is None or job._outcome[0] is None
                                          else type(job._outcome[0]).__name__, "running": ext._running["job"] is not None}}
json.dump({{"pipeline_end": ext._bake.PIPELINE_END, "modal": modal, "keyed_modal": keyed_modal, "cancels": cancels, "progress_api": progress_api,
           "status_hooked": status_hooked,"result5": sorted(r5), "keyed_nla": keyed_nla, "nla_report": nla_report, "result4": sorted(r4), "keyed_model": keyed_model, "heavy_after_model": heavy_after_model,
           "result": sorted(r), "result2": sorted(r2), "keyed": keyed, "retargeted": retargeted, "slotted": slotted,
           "slot": slot, "report": report, "n_keys": n_keys, "interp": interp, "from_wheels": from_wheels,
           "heavy": heavy, "winded_file": winded.__file__, "site": site, "defaults": defaults_are_winded_s,
           "fps": fps, "frames": frames, "bone_names": bone_names,
           "undone": undone, "undo_flag": undo_flag, "panel": panel, "bake_s": bake_s, "n_actions": n_actions, "error": err, "version": bpy.app.version_string}},
          open(OUT, "w"))
"""


# the non-default character of the last bake, as `winded animate` options
CHARACTER_OPTIONS = ["--age", "50", "--sex", "male", "--mass", "82", "--load-back", "8", "--seed", "7",
                     "--hr-max", "175", "--expressiveness", "1.2,1,0.8,1"]


def _face_model(path: Path) -> Path:
    """A small learned face model (RBF SVRs), fitted to the rules engine on the clip itself."""
    from winded.character import Character
    from winded.expression import features_from
    from winded.expression.learned import FaceDataset, fit_face
    from winded.pipeline import ClipSpec, animate

    session = animate([ClipSpec(path=CLIP)], Character())
    X = features_from(session.mechanics, session.physiology)
    Y = session.expression.components
    idx = np.arange(0, len(X), 2)
    data = FaceDataset(X[idx], Y[idx], np.where(idx < len(X) // 2, "a", "b"), np.array(["s"] * len(idx)))
    fit_face(data, C_grid=(3.0,), gamma_grid=(0.3,), n_splits=2, max_samples=200).save(path)
    return path


@pytest.fixture(scope="module")
def face_model(tmp_path_factory) -> Path:
    return _face_model(tmp_path_factory.mktemp("face_model") / "face.json")


@pytest.fixture(scope="module")
def baked(bpy_python, extension_zip, face_model, tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp("blender_bake")
    body = BAKE.format(tests=str(REPO / "tests"), zip=str(extension_zip), clip=str(CLIP), ict=str(ICT_HEAD),
                       model=str(face_model))
    # no PYTHONPATH: winded must come from the extension's wheel, not from this checkout
    env = {"BLENDER_USER_RESOURCES": str(tmp / "blender_user"), "PYTHONPATH": ""}
    return run_in_blender(bpy_python, tmp, body, env=env, timeout=420)


@pytest.fixture(scope="module")
def animate_default(tmp_path_factory):
    """`winded animate` on the clip with the default character: (time_s, {ARKit name: weights})."""
    return _animate_csv(tmp_path_factory.mktemp("animate"))


def test_the_bake_keys_what_winded_animate_computes_from_the_same_bvh(baked, animate_default):
    time_s, animate = animate_default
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
    worst, where, active = _compare(baked["keyed"], animate, frames)
    print(f"Blender bake vs winded animate on {CLIP.name}, {len(frames)} frames, 25 shape keys: "
          f"max |difference| {worst:.2e} ({where}); the bake took {baked['bake_s']:.2f} s "
          f"(load average {os.getloadavg()[0]:.1f})")
    assert active >= 10  # the comparison is not between zero curves
    assert worst <= 1e-3
    assert all(n == len(frames) for n in baked["n_keys"].values()) and baked["interp"] == ["LINEAR"]
    if baked["slotted"]:  # Blender 4.4+: a slotted action, one slot for the head's Key
        assert baked["slot"].startswith("KE")


def _compare(keyed: dict, animate: dict, frames) -> tuple[float, str, int]:
    """(largest |keyed - animate|, where, curves above 0.05 somewhere) over the shape keys."""
    from winded.retarget import canonical_arkit_name

    worst, where, active = 0.0, "", 0
    for shape, values in keyed.items():
        # an unsided ARKit curve (cheekPuff) keys both halves of a split shape (cheekPuff_L, _R)
        ref = animate[canonical_arkit_name(shape) or canonical_arkit_name(shape.rsplit("_", 1)[0])]
        diff = np.abs(np.asarray(values) - ref)
        if diff.max() > worst:
            worst, where = float(diff.max()), f"{shape} at frame {frames[int(diff.argmax())]}"
        active += ref.max() > 0.05
    return worst, where, active


def test_the_character_and_a_learned_face_model_reach_winded_through_the_panel(baked, face_model, animate_default,
                                                                             tmp_path):
    _, animate = _animate_csv(tmp_path, *CHARACTER_OPTIONS, "--engine", str(face_model))
    default = animate_default[1]
    assert baked["result4"] == ["FINISHED"]
    frames = baked["frames"]
    worst, where, active = _compare(baked["keyed_model"], animate, frames)
    print(f"Blender bake vs winded animate, age 50 male 82 kg + 8 kg pack, learned face model: "
          f"max |difference| {worst:.2e} ({where})")
    assert active >= 5 and worst <= 1e-3
    # and it is not the default character's face
    assert _compare(baked["keyed_model"], default, frames)[0] > 0.05
    assert baked["heavy_after_model"] == []  # the SVRs are evaluated by winded's numpy code


def test_the_add_on_s_defaults_are_winded_s_and_it_needs_only_winded_from_its_wheels(baked):
    from winded.character import FLAT_KEYS, OPTIONAL_NUMBER_FIELDS

    assert baked["defaults"] is True
    # the panel shows every character field (optional ones with their switch), the range and the button
    panel = baked["panel"]
    assert panel["missing"] == []
    want = {k for k in FLAT_KEYS} | {f"use_{k}" for k in OPTIONAL_NUMBER_FIELDS} | {"face_model"}
    want |= {"armature", "range_mode", "frame_start", "frame_end", "key_tolerance", "winded.bake_effort_face"}
    assert want <= set(panel["shown"])
    assert baked["from_wheels"] == ["winded"]
    assert baked["heavy"] == []  # scipy, scikit-learn, matplotlib... are not bundled and not needed


def test_a_retargeted_rig_bakes_the_same_face_through_its_constraints(baked):
    assert baked["result2"] == ["FINISHED"] and baked["bone_names"][0].startswith("rig:")
    worst = max(np.abs(np.asarray(baked["retargeted"][k]) - np.asarray(baked["keyed"][k])).max() for k in baked["keyed"])
    print(f"retargeted (Copy Transforms) rig vs the BVH rig: max |difference| {worst:.2e}")
    assert worst <= 1e-4


def test_nla_strips_give_the_same_bake_as_the_active_action(baked):
    assert baked["result5"] == ["FINISHED"] and "over frames 1-241" in baked["nla_report"]
    worst = max(np.abs(np.asarray(baked["keyed_nla"][k]) - np.asarray(baked["keyed"][k])).max() for k in baked["keyed"])
    assert worst <= 1e-6


def test_the_bake_is_one_undo_step_and_bad_settings_are_one_line(baked):
    assert baked["n_actions"] >= 3  # the BVH's action and one per bake
    assert baked["undo_flag"] is True
    assert baked["undone"] == [True, True, True]
    assert baked["error"] is not None and "has no active action" in baked["error"] and "\n" not in baked["error"].strip()


def test_the_modal_bake_shows_its_stages_in_the_status_bar_and_is_one_undo_step(baked):
    modal = baked["modal"]
    assert modal["result"] == ["FINISHED"] and modal["held"] == [["RUNNING_MODAL"]]
    assert baked["status_hooked"] is True  # draw_status is appended to STATUSBAR_HT_header
    assert {"factor", "type", "text"} <= set(baked["progress_api"])  # UILayout.progress as called
    bars = [calls[0] for calls in modal["seen"] if calls]
    factors = [b[1] for b in bars]
    assert all(b[0] == "progress" and b[3] == "BAR" for b in bars)
    assert factors == sorted(factors) and factors[0] < 0.01 and factors[-1] == baked["pipeline_end"]
    stages = [b[2] for b in bars]
    n = len(baked["frames"])
    sampling = [f"Effort face: sampling frame {i} of {n}" for i in range(1, n)]
    assert stages[:n - 1] == sampling  # one frame per step (step_s=0), the last one starts the pipeline
    pipeline = [st for st in stages[n - 1:-1]]
    print("modal bake: stages drawn after sampling:", sorted(set(pipeline)))
    assert pipeline and all(st.split(": ")[1].split()[0] in ("reading", "mechanics", "physiology", "expression", "done")
                            for st in pipeline)
    assert stages[-1] == "Effort face: keying shape keys"  # the last step drawn: keying, then the bar goes
    assert all(["label", "Esc: cancel"] in calls for calls in modal["seen"] if calls)
    assert modal["seen"][-1] == []  # finished: the bar is gone
    # the same keys as the blocking bake of the same settings (the NLA one, default character)
    worst = max(np.abs(np.asarray(baked["keyed_modal"][k]) - np.asarray(baked["keyed_nla"][k])).max()
                for k in baked["keyed_nla"])
    assert worst == 0.0
    assert modal["frame"] == 17  # sampling put the scene back on its frame
    assert modal["action"] != modal["action_before"]
    # one undo step takes the whole bake back: the earlier action, no new one
    assert modal["undone_action"] == modal["action_before"] and modal["undone_n_actions"] == modal["n_actions_before"]
    assert modal["invoke_result"] == ["FINISHED"]  # background: invoke() ran the blocking bake
    assert modal["invoke_keyed"] == baked["keyed_nla"]
    times = modal["times_s"]
    print("modal bake stage times (s): " + ", ".join(f"{k} {v:.2f}" for k, v in times.items())
          + f" (load average {os.getloadavg()[0]:.1f})")


def test_esc_cancels_the_modal_bake_at_any_stage_with_nothing_applied(baked):
    cancels = baked["cancels"]
    assert set(cancels) == {"sampling", "pipeline", "keying"}
    for stage, c in cancels.items():
        assert c["result"] == ["CANCELLED"], stage
        assert c["same"] is True and c["frame"] == 17, stage  # no new action, head's action and frame as before
        assert c["status"] == [] and c["running"] is False and c["thread_ended"] is True, stage
        assert c["reports"] == ["winded: bake cancelled; nothing was keyed"], stage
    assert cancels["sampling"]["steps"] == 3
    # the pipeline's thread stopped at its next progress call, not at its end
    assert cancels["pipeline"]["thread_outcome"] == "Cancelled"
    assert cancels["keying"]["thread_outcome"] is None  # it had finished: Esc came before the keying step
