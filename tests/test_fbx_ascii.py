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
"""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from winded.dsp import quat_to_matrix
from winded.errors import InputError
from winded.motion.load import load_motion

FBX61 = Path(__file__).parent / "data" / "fbx" / "maya_game_sausage_6100_ascii_wiggle.fbx"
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
    assert code == 2 and len(errors) == 1 and "Traceback" not in err and "head.fbx: not a readable FBX" in errors[0]
    assert not (tmp_path / "o.csv").exists()
