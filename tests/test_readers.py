"""FBX, glTF/GLB, VRM and VRMA motion readers: the same motion read from a shared CMU BVH and from
Blender's own FBX and glTF exports of it (tests/blender_exports.py) gives the same mechanics;
takes, sampling, the VRM humanoid map, and hostile files.

Frame-by-frame tolerance: 0.05 W/kg on the power per kg.  The exporters store float32 (positions
agree to 0.23 mm on a 1.45 m body) and the BVH header's Frame Time 0.0083333 s is 120.0005 fps
where the exports are 120 fps; on the slow walk 131_01 (RMS power 7.2 W/kg) the largest
frame difference measured is 0.012 W/kg for FBX and 0.009 W/kg for glTF (docs/motion.md), so
0.05 W/kg (0.7 % of the RMS power) leaves four times that margin and still fails on any real
error (a wrong frame rate, axis or joint moves the power by whole W/kg).
"""
from __future__ import annotations

import functools
import json
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
from dataclasses import replace
import pygltflib
import pytest

from blender_exports import EXTRA_TAKE, EXTRA_TAKE_FRAMES, MAIN_TAKE, blender_exports
from conftest import MOCAP
from winded.body import build_body
from winded.errors import InputError
from winded.humanoid import map_humanoid
from winded.mechanics import compute_mechanics
from winded.motion import load_bvh
from winded.motion.gltf import sample_channel
from winded.motion.load import load_motion

CLIP = MOCAP / "cmu_max" / "131_01.bvh"   # slow walk, 994 frames at 120 fps, 31 joints + End Sites
VRMA = MOCAP / "vrma" / "test.vrma"
POWER_TOL_W_PER_KG = 0.05


@functools.lru_cache(maxsize=16)
def _cached(path: str, take, sample_fps=None):
    with warnings.catch_warnings():
        warnings.simplefilter("error")      # no sense-check warning on a sound export
        return load_motion(path, take=take, sample_fps=sample_fps)


def loaded(path, take=None, sample_fps=None):
    """load_motion, read once per run (an FBX read starts a child process)."""
    return _cached(str(path), take, sample_fps)


def mechanics_of(motion):
    hm = map_humanoid(motion.skeleton, source=motion.source)
    return compute_mechanics(motion, build_body(motion, hm, mass_kg=70.0, sex="unspecified"))


@pytest.fixture(scope="module")
def exports():
    bvh = load_bvh(CLIP)
    return blender_exports(CLIP, bvh.info["metres_per_unit"])


@pytest.fixture(scope="module")
def bvh_mechanics():
    m = load_bvh(CLIP)
    return m, mechanics_of(m)


@pytest.mark.parametrize("kind", ["fbx", "glb"])
def test_export_gives_the_bvh_mechanics(exports, bvh_mechanics, kind):
    bvh, mb = bvh_mechanics
    m = loaded(exports[kind], MAIN_TAKE)
    assert m.n_frames == bvh.n_frames and m.fps == 120.0
    assert m.info["format"] == kind and m.info["unit_source"] == "file"
    # the same joints (End Sites from the exporters' leaf bones), at the same places
    hb, hm = map_humanoid(bvh.skeleton), map_humanoid(m.skeleton)
    assert hm.as_dict() == hb.as_dict()
    assert sum(m.skeleton.is_end_site) == sum(bvh.skeleton.is_end_site)
    for canon, j in hb.index.items():
        np.testing.assert_allclose(m.positions_m[:, hm.index[canon]], bvh.positions_m[:, j], atol=1e-3, err_msg=canon)
    assert abs(m.info["standing_height_m"] - bvh.info["standing_height_m"]) < 1e-3
    # the rest pose is Blender's rest, the BVH's zero pose: the same offsets, and rotations
    # relative to it as the BVH's are (FBX keeps Euler curves in float32: 0.54 degrees at the
    # 1 cm thumb bone, under 0.15 elsewhere; glTF quaternions 0.007 degrees)
    if kind == "fbx":
        assert m.info["rest_pose"] == "bind pose" and m.info["bind_pose_bones"] == 31
    at = {n: j for j, n in enumerate(bvh.skeleton.names)}
    from scipy.spatial.transform import Rotation
    for j, name in enumerate(m.skeleton.names):
        k = at[name.replace("_leaf", "_End").replace("_end", "_End")]
        np.testing.assert_allclose(m.skeleton.offsets_m[j], bvh.skeleton.offsets_m[k], atol=1e-5, err_msg=name)
        if not bvh.skeleton.is_end_site[k]:
            diff = Rotation.from_quat(m.rotations_xyzw[:, j]) * Rotation.from_quat(bvh.rotations_xyzw[:, k]).inv()
            assert np.degrees(diff.magnitude().max()) < 1.0, name
    mech = mechanics_of(m)
    assert abs(mech.power_w_per_kg.mean() / mb.power_w_per_kg.mean() - 1) < 0.01
    assert np.abs(mech.power_w_per_kg - mb.power_w_per_kg).max() < POWER_TOL_W_PER_KG


def test_fbx_axis_system_from_the_file(exports, bvh_mechanics):
    # Blender's FBX written Z up: ufbx turns the file's axis system to Y up, the same motion
    z = loaded(exports["fbx_zup"], MAIN_TAKE)
    y = loaded(exports["fbx"], MAIN_TAKE)
    assert z.info["standing_height_m"] == pytest.approx(y.info["standing_height_m"], abs=1e-3)
    # heights above the floor are axis-free: the same for every joint and frame
    np.testing.assert_allclose(z.positions_m[..., 1], y.positions_m[..., 1], atol=1e-3)
    assert np.abs(mechanics_of(z).power_w_per_kg - bvh_mechanics[1].power_w_per_kg).max() < POWER_TOL_W_PER_KG


def test_fbx_file_facts(exports):
    m = loaded(exports["fbx"], MAIN_TAKE)
    assert m.info["fbx_version"] == 7400 and m.info["fbx_ascii"] is False
    assert m.info["file_unit_m"] == pytest.approx(0.01)   # Blender writes centimetres + a 100x armature
    assert m.info["fbx_creator"].startswith("Blender")


def test_ascii_fbx_from_assimp(tmp_path, exports):
    # Assimp 5.2 (Debian's assimp-utils, installed by ./install.sh --test) rewrites Blender's
    # binary FBX as ASCII FBX 7.5 (with an armature node above the hips).  Its key times are in frames where its
    # stack is in seconds (docs/motion.md), so only the skeleton and the first pose are compared.
    assimp = shutil.which("assimp")
    assert assimp, "assimp not found: ./install.sh --test installs Debian's assimp-utils"
    out = tmp_path / "ascii.fbx"
    proc = subprocess.run([assimp, "export", str(exports["fbx"]), str(out), "-ffbxa"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0 and out.read_bytes().startswith(b"; FBX 7.5.0 project file"), proc.stdout + proc.stderr
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")    # its broken timing contradicts the gait: warned about
        a = load_motion(out, take=MAIN_TAKE)
    b = loaded(exports["fbx"], MAIN_TAKE)
    assert a.info["fbx_ascii"] is True and b.info["fbx_ascii"] is False and a.info["fbx_version"] == 7500
    ha, hb = map_humanoid(a.skeleton), map_humanoid(b.skeleton)
    assert ha.as_dict() == hb.as_dict()
    ia = {n: i for i, n in enumerate(a.skeleton.names)}
    shared = [n for n in b.skeleton.names if n in ia]
    assert len(shared) >= 31          # every bone (Assimp writes Blender's leaf bones as Null nodes)
    for j, name in enumerate(b.skeleton.names):
        if name not in ia:
            continue
        np.testing.assert_allclose(a.positions_m[0, ia[name]], b.positions_m[0, j], atol=1e-4, err_msg=name)
        if b.skeleton.parents[j] >= 0:   # Assimp's armature node is one more root above the hips
            np.testing.assert_allclose(np.linalg.norm(a.skeleton.offsets_m[ia[name]]),
                                       np.linalg.norm(b.skeleton.offsets_m[j]), atol=1e-5, err_msg=name)


@pytest.mark.parametrize("kind", ["fbx", "glb"])
def test_takes_are_listed_and_chosen(exports, kind):
    with pytest.raises(InputError) as exc:
        load_motion(exports[kind])
    msg = str(exc.value)
    assert msg.startswith(str(exports[kind])) and "\n" not in msg
    assert "2 animation" in msg and MAIN_TAKE in msg and EXTRA_TAKE in msg and "--take" in msg
    short = load_motion(exports[kind], take=EXTRA_TAKE)
    assert short.n_frames == EXTRA_TAKE_FRAMES
    full = loaded(exports[kind], MAIN_TAKE)
    # the same keys, exported twice (float32: 1.1 um apart at most, measured)
    np.testing.assert_allclose(short.positions_m, full.positions_m[:EXTRA_TAKE_FRAMES], atol=1e-5)
    with pytest.raises(InputError, match="no animation.* named 'run'; the file has"):
        load_motion(exports[kind], take="run")


def test_sample_fps_resamples(exports):
    m = loaded(exports["glb"], MAIN_TAKE, 60.0)
    full = loaded(exports["glb"], MAIN_TAKE)
    assert m.fps == 60 and m.info["fps_source"] == "override" and m.n_frames == (full.n_frames - 1) // 2 + 1
    # every other key: Blender's keys step by 1/120.0005 s (its scene rate), the 60 Hz grid by 1/60
    # s, 33 us apart after 8 s, under a millimetre at the joints' speeds
    np.testing.assert_allclose(m.positions_m, full.positions_m[::2], atol=1e-3)
    # the same motion at half the rate: mean power within 1 % (the mechanics stage's 120 Hz analysis grid)
    assert abs(mechanics_of(m).power_w_per_kg.mean() / mechanics_of(full).power_w_per_kg.mean() - 1) < 0.01


def test_vrma_uses_its_humanoid_map_exactly():
    m = load_motion(VRMA)
    doc = pygltflib.GLTF2().load_binary(str(VRMA))
    bones = doc.extensions["VRMC_vrm_animation"]["humanoid"]["humanBones"]
    hm = map_humanoid(m.skeleton)
    assert m.info["humanoid_source"] == "file" and m.info["humanoid_extension"] == "VRMC_vrm_animation"
    for canon, j in hm.index.items():
        assert m.skeleton.names[j] == doc.nodes[bones[canon]["node"]].name
    # 7 keys over 3 s (2 Hz): sampled at the default 60 Hz; the expression and lookAt nodes are no joints
    assert m.info["fps_source"] == "default" and m.fps == 60 and m.n_frames == 181
    assert "happy" not in m.skeleton.names and "lookAt" not in m.skeleton.names
    # the animated right upper arm passes through its keys (LINEAR).  Rotations are relative to
    # the rest pose (the nodes' own transforms) and nothing above the arm moves, so at a key
    # time the arm's rotation turns by the angle between the key and the node's rest rotation,
    # and every other joint stays at the identity
    anim = doc.animations[0]
    ch = next(c for c in anim.channels if c.target.path == "rotation" and doc.nodes[c.target.node].name == "rightUpperArm")
    from winded.gltfio import _accessor, _gltf_blob
    blob = _gltf_blob(doc, VRMA)
    times = _accessor(doc, blob, anim.samplers[ch.sampler].input, VRMA)[:, 0]
    keys = _accessor(doc, blob, anim.samplers[ch.sampler].output, VRMA)
    from scipy.spatial.transform import Rotation
    j = hm.index["rightUpperArm"]
    rest = Rotation.from_quat(doc.nodes[ch.target.node].rotation or [0, 0, 0, 1])
    moving = {j} | {k for k in range(len(m.skeleton.names)) if any(a == j for a in _ancestors(m.skeleton.parents, k))}
    still = [k for k in range(len(m.skeleton.names)) if k not in moving]
    assert np.abs(m.rotations_xyzw[:, still, 3]).min() > 1 - 1e-9
    turned = False
    for t, q in zip(times, keys):
        f = int(round(t * 60))
        want = (Rotation.from_quat(q) * rest.inv()).magnitude()
        assert abs(Rotation.from_quat(m.rotations_xyzw[f, j]).magnitude() - want) < 1e-6
        turned |= want > 0.1
    assert turned


def _ancestors(parents, k):
    p = parents[k]
    while p >= 0:
        yield p
        p = parents[p]


def test_samplers_linear_step_cubic():
    times = np.array([0.0, 1.0, 3.0])
    # CUBICSPLINE reproduces a cubic exactly with its true tangents: x(t) = t^3 - 2t, x'(t) = 3t^2 - 2
    x = times ** 3 - 2 * times
    d = 3 * times ** 2 - 2
    stored = np.stack([d, x, d], axis=1).reshape(-1, 1)          # in-tangent, value, out-tangent
    t = np.linspace(-0.5, 3.5, 41)
    got = sample_channel(times, stored, "CUBICSPLINE", t, rotation=False)[:, 0]
    tc = np.clip(t, 0, 3)
    np.testing.assert_allclose(got, tc ** 3 - 2 * tc, atol=1e-12)
    lin = sample_channel(times, x[:, None], "LINEAR", np.array([0.5, 2.0]), rotation=False)[:, 0]
    np.testing.assert_allclose(lin, [0.5 * (x[0] + x[1]), 0.5 * (x[1] + x[2])])
    step = sample_channel(times, x[:, None], "STEP", np.array([0.99, 1.0, 2.9, 5.0]), rotation=False)[:, 0]
    np.testing.assert_allclose(step, [x[0], x[1], x[1], x[2]])
    # LINEAR rotations: spherical, along the shorter arc (q and -q are the same rotation)
    q0 = np.array([0, 0, 0, 1.0])
    q1 = -np.array([0, np.sin(np.pi / 4), 0, np.cos(np.pi / 4)])     # 90 degrees about Y, negated
    mid = sample_channel(np.array([0.0, 1.0]), np.stack([q0, q1]), "LINEAR", np.array([0.5]), rotation=True)[0]
    np.testing.assert_allclose(np.abs(mid), [0, np.sin(np.pi / 8), 0, np.cos(np.pi / 8)], atol=1e-12)


def _gltf_doc(interp: str) -> pygltflib.GLTF2:
    """A two-joint node animation (no skin) written by pygltflib: a hip bobbing on a sine."""
    t = np.arange(0, 2.0001, 1 / 30, dtype=np.float32)
    y = (1.0 + 0.05 * np.sin(2 * np.pi * t)).astype(np.float32)
    tr = np.stack([0 * t, y, 0.5 * t], axis=1).astype(np.float32)
    if interp == "CUBICSPLINE":
        tr = np.stack([np.zeros_like(tr), tr, np.zeros_like(tr)], axis=1).reshape(-1, 3)
    blob = t.tobytes() + tr.tobytes()
    g = pygltflib.GLTF2(
        scene=0, scenes=[pygltflib.Scene(nodes=[0])],
        nodes=[pygltflib.Node(name="Hips", children=[1], translation=[0, 1, 0]), pygltflib.Node(name="Spine", translation=[0, 0.1, 0])],
        buffers=[pygltflib.Buffer(byteLength=len(blob))],
        bufferViews=[pygltflib.BufferView(buffer=0, byteOffset=0, byteLength=t.nbytes),
                     pygltflib.BufferView(buffer=0, byteOffset=t.nbytes, byteLength=tr.nbytes)],
        accessors=[pygltflib.Accessor(bufferView=0, componentType=5126, count=t.size, type="SCALAR",
                                      min=[float(t[0])], max=[float(t[-1])]),
                   pygltflib.Accessor(bufferView=1, componentType=5126, count=len(tr), type="VEC3")],
        animations=[pygltflib.Animation(name="bob", samplers=[pygltflib.AnimationSampler(input=0, output=1, interpolation=interp)],
                                        channels=[pygltflib.AnimationChannel(sampler=0, target=pygltflib.AnimationChannelTarget(node=0, path="translation"))])])
    g.set_binary_blob(blob)
    return g


@pytest.mark.parametrize("interp", ["LINEAR", "STEP", "CUBICSPLINE"])
def test_node_animation_without_skin(tmp_path, interp):
    p = tmp_path / f"bob_{interp}.glb"
    _gltf_doc(interp).save_binary(str(p))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")       # two joints: no humanoid, sense checks stay quiet or warn
        m = load_motion(p)
    assert m.info["joints_from"] == "animated nodes" and m.skeleton.names == ("Hips", "Spine")
    assert m.n_frames == 61 and m.fps == 30
    t = np.arange(61) / 30
    np.testing.assert_allclose(m.positions_m[:, 0, 1], 1 + 0.05 * np.sin(2 * np.pi * t), atol=1e-6)
    np.testing.assert_allclose(m.positions_m[:, 1, 1], 1.1 + 0.05 * np.sin(2 * np.pi * t), atol=1e-6)
    np.testing.assert_allclose(m.skeleton.offsets_m[1], [0, 0.1, 0], atol=1e-7)


# ---------------------------------------------------------------- hostile files

def _hostile(tmp_path, exports):
    glb = exports["glb"].read_bytes()
    fbx = exports["fbx"].read_bytes()
    return {
        "truncated.glb": glb[: len(glb) // 2],
        "truncated.fbx": fbx[: len(fbx) // 3],
        "garbage.fbx": bytes(range(256)) * 40,
        "garbage.glb": b"glTF\x02\x00\x00\x00" + b"\xff" * 500,
        "text.vrma": b"hello, not a motion\n",
        "empty.fbx": b"",
        "header_only.fbx": fbx[:27],
    }


def test_hostile_files_get_one_line(tmp_path, exports):
    for name, data in _hostile(tmp_path, exports).items():
        p = tmp_path / name
        p.write_bytes(data)
        with pytest.raises(InputError) as exc:
            load_motion(p, take=MAIN_TAKE)
        msg = str(exc.value)
        assert msg.startswith(str(p)) and "\n" not in msg and len(msg) < 400, (name, msg)


def test_cli_reads_fbx_and_refuses_a_broken_one(tmp_path, exports):
    out = tmp_path / "take.csv"
    env_py = [sys.executable, "-m", "winded"]
    ok = subprocess.run(env_py + ["animate", str(exports["fbx"]), "--take", MAIN_TAKE, "-o", str(out), "-q"],
                        capture_output=True, text=True, timeout=300)
    assert ok.returncode == 0, ok.stderr[-2000:]
    from winded.export.curves import read_csv
    table = read_csv(out)
    assert len(table.time_s) > 0.9 * 8.28 * 30   # the session's rate defaults to the clip's
    bad = tmp_path / "broken.fbx"
    bad.write_bytes(exports["fbx"].read_bytes()[:5000])
    proc = subprocess.run(env_py + ["animate", str(bad), "-o", str(tmp_path / "x.csv"), "-q"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"winded: error: {bad}") and "Traceback" not in proc.stderr
    several = subprocess.run(env_py + ["mechanics", str(exports["glb"]), "-o", str(tmp_path / "m.csv"), "-q"],
                             capture_output=True, text=True, timeout=300)
    assert several.returncode == 2 and "--take" in several.stderr and EXTRA_TAKE in several.stderr


def test_batch_manifest_take_column(tmp_path, exports):
    from winded.batch.inputs import read_manifest
    man = tmp_path / "clips.csv"
    man.write_text(f"clip,take,name\n{exports['glb']},{EXTRA_TAKE},start\n{CLIP},,walk\n")
    clips = read_manifest(man)
    assert [c.take for c in clips] == [EXTRA_TAKE, None]
    from winded.pipeline import ClipSpec, prepare
    prep = prepare([ClipSpec(path=c.path, take=c.take) for c in clips])
    assert prep.clips[0].motion.n_frames == EXTRA_TAKE_FRAMES and prep.clips[1].motion.info["format"] == "bvh"
    assert json.dumps(prep.clips[0].motion.info["takes"])  # plain data in the session metadata


def test_preview_and_crowd_take_the_new_inputs(exports):
    # the same clip as BVH and as FBX: the preview's session and a crowd's members agree
    from winded.character import Character
    from winded.crowd import CrowdSpec, animate_crowd, sample_characters
    from winded.pipeline import ClipSpec, ReadOptions
    from winded.preview.model import PreviewModel

    from_fbx = PreviewModel([ClipSpec(path=exports["fbx"], loop=3)], read=ReadOptions(take=MAIN_TAKE))
    from_bvh = PreviewModel([ClipSpec(path=CLIP, loop=3)])
    a, b = from_fbx.compute(Character()), from_bvh.compute(Character())
    assert a.session.duration_s == pytest.approx(b.session.duration_s, abs=0.02) and json.loads(a.payload)
    np.testing.assert_allclose(a.session.physiology.hr_bpm, b.session.physiology.hr_bpm, atol=0.05)
    members = sample_characters(Character(), CrowdSpec(count=2, ranges={"mass": (60.0, 90.0)}, seed=1))
    crowd = animate_crowd([ClipSpec(path=exports["glb"], take=MAIN_TAKE)], members)
    ref = animate_crowd([ClipSpec(path=CLIP)], members)
    for s, r in zip(crowd, ref):
        np.testing.assert_allclose(s.mechanics.power_w_per_kg, r.mechanics.power_w_per_kg, atol=POWER_TOL_W_PER_KG)


@pytest.mark.parametrize("version", ["1.0", "0.x"])
def test_vrm_humanoid_map_is_exact(tmp_path, exports, version):
    # Blender's glb with its humanoid bones renamed to names no rule maps, and a VRM humanoid extension
    # naming them: the reader maps exactly by the extension, and the mechanics are the glb's
    doc = pygltflib.GLTF2().load_binary(str(exports["glb"]))
    ref = loaded(exports["glb"], MAIN_TAKE)
    bones = map_humanoid(ref.skeleton).as_dict()                 # canonical -> Blender bone name
    node_of = {nd.name: i for i, nd in enumerate(doc.nodes)}
    for n in bones.values():                  # the humanoid bones only: fingers and leaf bones keep
        doc.nodes[node_of[n]].name = f"b{node_of[n]:02d}"   # the names body.py reads them by
    if version == "1.0":
        doc.extensions = {"VRMC_vrm": {"specVersion": "1.0", "humanoid": {
            "humanBones": {c: {"node": node_of[n]} for c, n in bones.items()}}}}
    else:
        doc.extensions = {"VRM": {"specVersion": "0.0", "humanoid": {
            "humanBones": [{"bone": c, "node": node_of[n], "useDefaultValues": True} for c, n in bones.items()]}}}
    doc.extensionsUsed = list(doc.extensions)
    p = tmp_path / "model.vrm"
    doc.save_binary(str(p))
    with pytest.raises(InputError):           # without the extension, no rule finds a humanoid in b00, b01...
        map_humanoid(replace(load_motion(p, take=MAIN_TAKE).skeleton, humanoid=None))
    m = load_motion(p, take=MAIN_TAKE)
    assert m.info["humanoid_extension"] == ("VRMC_vrm" if version == "1.0" else "VRM")
    hm = map_humanoid(m.skeleton)
    assert hm.as_dict() == {c: f"b{node_of[n]:02d}" for c, n in bones.items()}
    np.testing.assert_allclose(mechanics_of(m).power_w_per_kg, mechanics_of(ref).power_w_per_kg, atol=1e-9)
    # a map naming a node that is not there is one line naming the extension field
    key = "VRMC_vrm" if version == "1.0" else "VRM"
    if version == "1.0":
        doc.extensions[key]["humanoid"]["humanBones"]["head"] = {"node": 999}
    else:
        doc.extensions[key]["humanoid"]["humanBones"][0]["node"] = 999
    doc.save_binary(str(p))
    with pytest.raises(InputError, match=rf"{key}\.humanoid\.humanBones.*999; expected an integer") as exc:
        load_motion(p, take=MAIN_TAKE)
    assert "\n" not in str(exc.value)
