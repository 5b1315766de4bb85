"""ASCII FBX with animation, and FBX 6.1, read by winded's FBX reader (winded.motion.fbx, ufbx in a
child process), checked against the file's own keys.

tests/data/fbx/maya_game_sausage_6100_ascii_wiggle.fbx is a real export: Maya 2019 (FBX SDK
2019.2), ASCII FBX 6.1, a four-joint chain skinning a box, take "wiggle" (20 keys at 24 fps
rotating the joints about Z), from ufbx's test data (tests/data/fbx/README.md: source, licence).
Assimp cannot read it (its FBX importer refuses FBX before 7.1: "FBX-DOM unsupported, old
format version"), so the reference is computed here from the file's text by the FBX SDK's
transform order (world = parent x T x PreRotation x R, R = Rz Ry Rx for RotationOrder 0; the
file has no pivots, offsets, post-rotations or scaling): the Take's keys parsed with a regular
expression, the local translations and pre-rotations from the Models' Properties60, the rest
from the BindPose.  At the key times the reader's curve evaluation must give the keys' values.

maya_game_sausage_7500_ascii_wiggle.fbx is the same scene exported by the same Maya as ASCII FBX
7.5 (AnimationStack / AnimationCurveNode / AnimationCurve objects instead of 6.1's Takes): there
Assimp 5.2 (Debian's assimp-utils, installed by ./install.sh --test) is the independent
reader, through `assimp dump` (its XML scene dump: node matrices and animation keys).
"""
from __future__ import annotations

import re
import shutil
import subprocess
import xml.etree.ElementTree as ET
import sys
from pathlib import Path

import numpy as np
import pytest

from winded.dsp import quat_to_matrix
from winded.errors import InputError
from winded.motion.load import load_motion

FBX61 = Path(__file__).parent / "data" / "fbx" / "maya_game_sausage_6100_ascii_wiggle.fbx"
FBX75 = FBX61.with_name("maya_game_sausage_7500_ascii_wiggle.fbx")  # the same Maya scene as ASCII FBX 7.5
KTIME_PER_S = 46186158000  # FBX time unit: 1/46186158000 s (FBX SDK FbxTime)
CM = 0.01                  # GlobalSettings UnitScaleFactor 1: centimetres


def _rot(axis: str, deg):
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    i, j = {"X": (1, 2), "Y": (2, 0), "Z": (0, 1)}[axis]
    m = np.eye(3)
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


def _euler_xyz(x, y, z):
    return _rot("Z", z) @ _rot("Y", y) @ _rot("X", x)  # FBX eEulerXYZ: X first


def _vec(text, name):
    m = re.search(r'Property: "%s", "[^"]*", "[^"]*",([-\d.e,]+)\n' % re.escape(name), text)
    return np.array([float(v) for v in m.group(1).split(",")])


def reference(path: Path):
    """{joint: (times_s, world 4x4 per key)} and {joint: rest 4x4} from the file's text alone."""
    text = path.read_text()
    objects, takes = text.split("\nTakes:  {", 1)
    models = dict(re.findall(r'\tModel: "Model::(joint\d)", "LimbNode" \{(.*?)\n\t\}', objects, re.S))
    parent = dict((c, p) for c, p in re.findall(r'Connect: "OO", "Model::(joint\d)", "Model::(joint\d|Scene)"', objects))
    keys = {}
    for joint, body in re.findall(r'\t\tModel: "Model::(joint\d)" \{(.*?)\n\t\t\}', takes, re.S):
        for ch, axes in re.findall(r'Channel: "([TRS])" \{(.*?)LayerType', body, re.S):
            for axis, chan in re.findall(r'Channel: "([XYZ])" \{(.*?)Color', axes, re.S):
                flat = re.sub(r"\s+", "", chan.split("Key:", 1)[1])
                pairs = re.findall(r"(\d{9,}),([-\d.e]+),U,s,[-\d.e]+,[-\d.e]+,n", flat)
                keys[joint, ch, axis] = np.array([[int(t), float(v)] for t, v in pairs])
    times = keys["joint1", "R", "Z"][:, 0]
    local = {}
    for joint, body in models.items():
        pre = _euler_xyz(*_vec(body, "PreRotation"))
        m = np.tile(np.eye(4), (len(times), 1, 1))
        if (joint, "R", "Z") in keys:  # animated: the take's curves
            assert all(np.array_equal(keys[joint, c, a][:, 0], times) for c in "TRS" for a in "XYZ")
            t = np.stack([keys[joint, "T", a][:, 1] for a in "XYZ"], axis=1)
            r = np.stack([keys[joint, "R", a][:, 1] for a in "XYZ"], axis=1)
            assert np.all(np.stack([keys[joint, "S", a][:, 1] for a in "XYZ"]) == 1.0)
        else:                            # not in the take: its properties
            t = np.tile(_vec(body, "Lcl Translation"), (len(times), 1))
            r = np.tile(_vec(body, "Lcl Rotation"), (len(times), 1))
        m[:, :3, 3] = t
        m[:, :3, :3] = [pre @ _euler_xyz(*ri) for ri in r]
        local[joint] = m
    world = {}

    def world_of(j):
        if j not in world:
            world[j] = local[j] if parent[j] == "Scene" else world_of(parent[j]) @ local[j]
        return world[j]

    for j in local:
        world_of(j)
    rest = {}
    for node, mat in re.findall(r'Node: "Model::(joint\d)"\n\t+Matrix: ([-\d.e,]+)', objects):
        rest[node] = np.array([float(v) for v in mat.split(",")]).reshape(4, 4).T  # column-major
    for j in sorted(local):          # a joint the bind pose lacks: on its parent by its own local transform
        if j not in rest:
            rest[j] = rest[parent[j]] @ local[j][0]
    return times / KTIME_PER_S, world, rest


@pytest.fixture(scope="module")
def maya61():
    with pytest.warns(Warning, match="stands 0.03 m tall"):  # a 3 cm test rig, not a person
        return load_motion(FBX61)


def test_fbx_6_1_ascii_from_maya_reads_its_take_as_its_keys_say(maya61):
    m = maya61
    assert m.info["fbx_version"] == 6100 and m.info["fbx_ascii"] is True
    assert m.info["takes"] == ["wiggle"] and m.info["file_fps"] == 24.0 and m.info["rest_pose"] == "bind pose"
    assert m.info["file_unit_m"] == pytest.approx(CM)
    times_s, world, rest = reference(FBX61)
    assert len(times_s) == m.n_frames == 20
    np.testing.assert_allclose(m.info["start_time_s"] + np.arange(m.n_frames) * m.dt_s, times_s, atol=1e-9)
    names = list(m.skeleton.names)
    assert sorted(names) == ["joint1", "joint2", "joint3", "joint4"]
    worst_mm, worst_deg = 0.0, 0.0
    for j, name in enumerate(names):
        w = world[name]
        np.testing.assert_allclose(m.positions_m[:, j], w[:, :3, 3] * CM, atol=1e-7, err_msg=name)
        worst_mm = max(worst_mm, float(np.abs(m.positions_m[:, j] - w[:, :3, 3] * CM).max()) * 1e3)
        # winded's rotations are relative to the rest (bind) pose, as BVH's are
        ref = w[:, :3, :3] @ rest[name][:3, :3].T
        got = quat_to_matrix(m.rotations_xyzw[:, j])
        worst = float(np.abs(got - ref).max())  # rotation-matrix entries: ~radians for small angles
        worst_deg = max(worst_deg, np.degrees(worst))
    print(f"Maya FBX 6.1 ASCII, 4 joints x 20 keys vs the keys in its text: positions within {worst_mm:.1e} mm, "
          f"rotations within {worst_deg:.1e} deg")
    assert worst_deg < 1e-4
    # the take moves: the chain's tip sweeps (not a still pose compared with itself)
    tip = names.index("joint4")
    assert np.ptp(m.positions_m[:, tip, 0]) > 0.01


def test_bad_and_truncated_ascii_fbx_get_one_line(tmp_path, capsys):
    from conftest import run_cli

    src = FBX61.read_bytes()
    cases = {"head.fbx": src[:300], "ninety_percent.fbx": src[:int(len(src) * 0.9)],
             "brace.fbx": src.replace(b"Objects:  {", b"Objects:  {{", 1),
             "junk_key.fbx": src.replace(b"Key: 1924423250,-46.01", b"Key: 1924423250,@@-46.01", 1),
             "no_takes.fbx": src[:src.index(b";Takes and animation section")]}
    for name, data in cases.items():
        p = tmp_path / name
        p.write_bytes(data)
        with pytest.raises(InputError) as e:
            load_motion(p)
        msg = str(e.value)
        assert msg.startswith(str(p)) and "\n" not in msg, msg
        assert "expected" in msg, msg
    code, out, err = run_cli(["animate", str(tmp_path / "head.fbx"), "-o", str(tmp_path / "o.csv")], capsys)
    errors = [line for line in err.splitlines() if line.startswith("winded: error")]  # beside its progress line
    assert code == 2 and len(errors) == 1 and "Traceback" not in err and "head.fbx: the file ends inside 2 unclosed block(s)" in errors[0]
    assert not (tmp_path / "o.csv").exists()


def _assimp_world(path: Path, tmp_path: Path):
    """{node: (K, 4, 4) world matrices at Assimp's K animation keys} from `assimp dump` (file units)."""
    assimp = shutil.which("assimp")
    assert assimp, "assimp not found: ./install.sh --test installs Debian's assimp-utils"
    out = tmp_path / "dump.xml"
    proc = subprocess.run([assimp, "dump", str(path), str(out)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    scene = ET.parse(out).getroot().find("Scene")
    static, parent = {}, {}

    def walk(el, up):
        name = el.get("name")
        static[name] = np.array(el.find("Matrix4").text.split(), dtype=float).reshape(4, 4)  # rows
        parent[name] = up
        for child in el.findall("NodeList/Node"):
            walk(child, name)

    walk(scene.find("Node"), None)
    (animation,) = list(scene.iter("Animation"))
    assert float(animation.get("tick_cnt")) == 24.0
    keys = {}
    for na in animation.iter("NodeAnim"):
        times = [float(k.get("time")) for k in na.iter("PositionKey")]
        assert times == list(range(20))  # Assimp's ticks: frames from the stack's start
        pos, rot, scl = (np.array([k.text.split() for k in na.iter(tag)], dtype=float)
                         for tag in ("PositionKey", "RotationKey", "ScalingKey"))
        m = np.tile(np.eye(4), (len(times), 1, 1))
        m[:, :3, :3] = quat_to_matrix(rot) * scl[:, None, :]  # Assimp's dump writes x y z w
        m[:, :3, 3] = pos
        keys[na.get("node")] = m
    # Assimp keeps a joint's pre-rotation as a static helper node above it
    # ("joint1_$AssimpFbx$_PreRotation") and also bakes it into the joint's own channel when the
    # joint is animated: the channel is the joint's whole local transform, so an animated joint's
    # helpers are not applied again (applied, joint2 sits 4 cm off the FBX SDK's placement)
    def local(name):
        if name in keys:
            return keys[name]
        if "_$AssimpFbx$_" in name and name.split("_$AssimpFbx$_")[0] in keys:
            return np.eye(4)
        return static[name]

    def world(name):
        return local(name) if parent[name] is None else world(parent[name]) @ local(name)

    return {n: np.broadcast_to(world(n), (20, 4, 4)) for n in static if "$AssimpFbx$" not in n}


def test_fbx_7_5_ascii_from_maya_matches_assimp_and_the_6_1_export(maya61, tmp_path):
    with pytest.warns(Warning, match="stands 0.03 m tall"):
        m = load_motion(FBX75)
    assert m.info["fbx_version"] == 7500 and m.info["fbx_ascii"] is True and m.info["takes"] == ["wiggle"]
    assert m.skeleton.names == maya61.skeleton.names and m.n_frames == 20
    world = _assimp_world(FBX75, tmp_path)
    worst_m, worst_rot = 0.0, 0.0
    for j, name in enumerate(m.skeleton.names):
        w = world[name]
        worst_m = max(worst_m, float(np.abs(m.positions_m[:, j] - w[:, :3, 3] * CM).max()))
        # rotations from the first frame on (Assimp has no rest: winded's is the bind pose)
        ref = w[:, :3, :3] @ w[0, :3, :3].T
        q = quat_to_matrix(m.rotations_xyzw[:, j])
        worst_rot = max(worst_rot, float(np.abs(q @ q[0].T - ref).max()))
    # the 6.1 and 7.5 exports of one scene: the same motion (7.5 keeps its keys as float32)
    same_m = float(np.abs(m.positions_m - maya61.positions_m).max())
    print(f"Maya FBX 7.5 ASCII vs assimp dump: positions within {worst_m * 1e3:.1e} mm, rotations within "
          f"{np.degrees(worst_rot):.1e} deg (its text has 6 decimals); vs the 6.1 export {same_m * 1e3:.1e} mm")
    assert worst_m < 2e-7 and worst_rot < 1e-5   # Assimp's dump prints 6 decimals (cm, quaternion)
    assert same_m < 1e-8
    np.testing.assert_allclose(np.abs(np.sum(m.rotations_xyzw * maya61.rotations_xyzw, axis=-1)), 1.0, atol=1e-9)


@pytest.mark.parametrize("scan_bytes", [None, 997])  # the file in one piece, and in line-aligned pieces
def test_every_truncation_of_an_ascii_fbx_is_one_line(tmp_path, monkeypatch, scan_bytes):
    # ufbx alone reads the 7.5 file cut at 95 % (inside Connections) as complete, its last
    # curves silently unconnected: winded counts the blocks first
    import winded.motion.fbx as fbx

    if scan_bytes:
        monkeypatch.setattr(fbx, "ASCII_SCAN_BYTES", scan_bytes)
    for src_path in (FBX61, FBX75):
        src = src_path.read_bytes()
        for i in range(1, 20):
            p = tmp_path / f"{src_path.stem}_{i}.fbx"
            p.write_bytes(src[:len(src) * i // 20])
            with pytest.raises(InputError) as e:
                load_motion(p)
            msg = str(e.value)
            assert msg.startswith(str(p)) and "\n" not in msg and "expected" in msg, msg
            if src_path == FBX75 and i == 19:
                assert "ends inside 1 unclosed block(s), the outermost opened at line 1279" in msg
    # braces in strings and comments are not blocks; a stray closing brace names its line
    text = FBX61.read_text()
    p = tmp_path / "braces.fbx"
    p.write_text(text.replace('Name: ""', 'Name: "a { b"', 1).replace("; Object definitions", "; Object { definitions", 1))
    with pytest.warns(Warning, match="stands 0.03 m tall"):
        assert load_motion(p).n_frames == 20
    p.write_text(text.replace("References:  {\n}", "References:  {\n}\n}", 1))
    line = text[:text.index("References:  {")].count("\n") + 3
    with pytest.raises(InputError, match=f"line {line}: '}}' closes no block"):
        load_motion(p)
