"""BVH reader: conventions, every shared clip, units, frame time, T-pose trimming, bad input."""
from __future__ import annotations

import subprocess
import sys
from itertools import permutations
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import ALL_CLIPS, CLIP_PER_CONVENTION, MOCAP
from winded.errors import InputError, ParameterError
from winded.humanoid import map_humanoid
from winded.motion import load_bvh
from winded.motion.units import METRES_PER_UNIT, detection_window_m

# ---------------------------------------------------------------------------------------
# small hand-written files

SMALL = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 10 0
    CHANNELS 3 Xrotation Yrotation Zrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
  JOINT Leg
  {
    OFFSET 2 -3 0
    CHANNELS 6 Xposition Yposition Zposition Yrotation Zrotation Xrotation
    End Site
    {
      OFFSET 0 -4 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
1 2 3 10 20 30 5 -15 25 2 -3 0 40 -50 60
4 5 6 -30 45 5 0 0 90 2.5 -3 0.5 0 0 0
"""
SMALL_ROW1_LINE = SMALL.splitlines().index("1 2 3 10 20 30 5 -15 25 2 -3 0 40 -50 60") + 1


def _write(tmp_path: Path, text: str, name: str = "clip.bvh") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_small_file_against_independent_kinematics(tmp_path):
    m = load_bvh(_write(tmp_path, SMALL), unit="m")
    sk = m.skeleton
    assert sk.names == ("Hips", "Chest", "Chest_End", "Leg", "Leg_End")
    assert list(sk.parents) == [-1, 0, 1, 0, 3]
    assert list(sk.is_end_site) == [False, False, True, False, True]
    rows = np.array([[float(v) for v in line.split()] for line in SMALL.strip().splitlines()[-2:]])
    for f, row in enumerate(rows):
        # root: intrinsic Z, X, Y as listed; channels are absolute (root OFFSET is 0)
        r_root = Rotation.from_euler("ZXY", row[3:6], degrees=True)
        r_chest = r_root * Rotation.from_euler("XYZ", row[6:9], degrees=True)
        p_root = row[0:3]
        p_chest = p_root + r_root.apply([0, 10, 0])
        p_chest_end = p_chest + r_chest.apply([0, 5, 0])
        # non-root position channels equal to the OFFSET (2, -3, 0) on its largest axis -> absolute
        r_leg = r_root * Rotation.from_euler("YZX", row[12:15], degrees=True)
        p_leg = p_root + r_root.apply(row[9:12])
        p_leg_end = p_leg + r_leg.apply([0, -4, 0])
        assert np.allclose(m.positions_m[f], [p_root, p_chest, p_chest_end, p_leg, p_leg_end], atol=1e-9)
        for j, r in ((0, r_root), (1, r_chest), (3, r_leg)):
            assert abs(abs(np.dot(m.rotations_xyzw[f, j], r.as_quat())) - 1) < 1e-9
    assert m.dt_s == pytest.approx(0.04)
    assert m.info["fps_source"] == "header" and m.info["unit_source"] == "override"
    assert m.info["position_channels"] == {"Hips": "absolute", "Leg": "absolute"}


@pytest.mark.parametrize("order", ["".join(p) for p in permutations("XYZ")])
def test_every_rotation_order(tmp_path, order):
    chans = " ".join(f"{a}rotation" for a in order)
    text = f"""HIERARCHY
ROOT A
{{
  OFFSET 0 0 0
  CHANNELS 3 {chans}
  End Site
  {{
    OFFSET 1 2 3
  }}
}}
MOTION
Frames: 3
Frame Time: 0.01
30 -70 110
-200 390 179.9999999
-540 0.5 -181
"""
    m = load_bvh(_write(tmp_path, text), unit="m")
    angles = [[30, -70, 110], [-200, 390, 179.9999999], [-540, 0.5, -181]]  # beyond +-180 too
    r = Rotation.from_euler(order, angles, degrees=True)
    assert np.allclose(m.positions_m[:, 1], r.apply([1, 2, 3]), atol=1e-9)
    assert np.allclose(np.abs(np.sum(m.rotations_xyzw[:, 0] * r.as_quat(), axis=1)), 1.0, atol=1e-12)


@pytest.mark.parametrize("axes", ["Y", "X", "ZX", "XZ", "YX", "XY", "ZY"])
def test_one_or_two_rotation_channels(tmp_path, axes):
    chans = " ".join(f"{a}rotation" for a in axes)
    rows = [[-150.0, 40.0][:len(axes)], [300.0, -200.0][:len(axes)]]
    text = (f"HIERARCHY\nROOT A\n{{\n OFFSET 0 0 0\n CHANNELS {len(axes)} {chans}\n End Site\n {{\n"
            f"  OFFSET 1 2 3\n }}\n}}\nMOTION\nFrames: 2\nFrame Time: 0.01\n"
            + "\n".join(" ".join(map(str, r)) for r in rows) + "\n")
    m = load_bvh(_write(tmp_path, text), unit="m")
    r = Rotation.from_euler(axes, rows, degrees=True)
    assert np.allclose(m.positions_m[:, 1], r.apply([1, 2, 3]), atol=1e-9)


def test_position_channels_added_to_offset_when_they_hover_around_zero(tmp_path):
    # Character Creator style: root OFFSET holds the hip height, channels the displacement
    text = SMALL.replace("ROOT Hips\n{\n  OFFSET 0 0 0", "ROOT Hips\n{\n  OFFSET 0 100 0")
    m = load_bvh(_write(tmp_path, text), unit="m")
    assert m.info["position_channels"]["Hips"] == "offset+channels"
    assert np.allclose(m.positions_m[:, 0], [[1, 102, 3], [4, 105, 6]])
    # the same channels near the OFFSET are absolute
    text2 = text.replace("\n1 2 3 10", "\n1 99 3 10").replace("\n4 5 6 -30", "\n4 101 6 -30")
    m2 = load_bvh(_write(tmp_path, text2, "b.bvh"), unit="m")
    assert m2.info["position_channels"]["Hips"] == "absolute"
    assert np.allclose(m2.positions_m[:, 0], [[1, 99, 3], [4, 101, 6]])


def test_names_with_spaces_crlf_bom_tabs_and_blank_lines(tmp_path):
    text = SMALL.replace("JOINT Chest", "JOINT Bip001 Spine").replace("\n", "\r\n")
    text = "\ufeff" + text.replace("1 2 3 10 20", "1\t2 3  10 20").replace("Frame Time: 0.04\r\n",
                                                                         "Frame Time: 0.04\r\n\r\n")
    p = tmp_path / "clip.bvh"
    p.write_bytes(text.encode("utf-8"))
    m = load_bvh(p, unit="m")
    assert np.allclose(m.positions_m[:, 0], [[1, 2, 3], [4, 5, 6]])
    assert "Bip001 Spine" in m.skeleton.names and "Bip001 Spine_End" in m.skeleton.names
    assert m.n_frames == 2


# ---------------------------------------------------------------------------------------
# a stick figure of known height, in any unit

def figure_bvh(metres_per_unit: float = 0.01, frames: int = 4, tpose_first: bool = False) -> str:
    """A 1.75 m Mixamo-named stick figure (head End Site at the vertex, toe tip at the floor)."""
    k = 1.0 / metres_per_unit

    def o(x, y, z):
        return f"OFFSET {x * k:.6f} {y * k:.6f} {z * k:.6f}"

    rot = "CHANNELS 3 Zrotation Xrotation Yrotation"
    leg = lambda s, x: f"""
  JOINT {s}UpLeg
  {{ {o(x, -0.05, 0)}
    {rot}
    JOINT {s}Leg
    {{ {o(0, -0.43, 0)}
      {rot}
      JOINT {s}Foot
      {{ {o(0, -0.42, 0)}
        {rot}
        JOINT {s}ToeBase
        {{ {o(0, -0.06, 0.12)}
          {rot}
          End Site
          {{ {o(0, -0.02, 0.05)} }}
        }}
      }}
    }}
  }}"""
    arm = lambda s, x: f"""
        JOINT {s}Shoulder
        {{ {o(0.05 * x, 0.05, 0)}
          {rot}
          JOINT {s}Arm
          {{ {o(0.12 * x, 0, 0)}
            {rot}
            JOINT {s}ForeArm
            {{ {o(0.28 * x, 0, 0)}
              {rot}
              JOINT {s}Hand
              {{ {o(0.26 * x, 0, 0)}
                {rot}
                End Site
                {{ {o(0.1 * x, 0, 0)} }}
              }}
            }}
          }}
        }}"""
    text = f"""HIERARCHY
ROOT Hips
{{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation{leg("Left", 0.1)}{leg("Right", -0.1)}
  JOINT Spine
  {{ {o(0, 0.1, 0)}
    {rot}
    JOINT Spine1
    {{ {o(0, 0.15, 0)}
      {rot}
      JOINT Spine2
      {{ {o(0, 0.15, 0)}
        {rot}
        JOINT Neck
        {{ {o(0, 0.1, 0)}
          {rot}
          JOINT Head
          {{ {o(0, 0.1, 0)}
            {rot}
            End Site
            {{ {o(0, 0.17, 0)} }}
          }}
        }}{arm("Left", 1)}{arm("Right", -1)}
      }}
    }}
  }}
}}
MOTION
Frames: {frames}
Frame Time: 0.0333333
"""
    n_rot = 3 * (2 * 4 + 3 + 2 + 2 * 4)
    rows = []
    arm_cols = {}  # column of LeftArm / RightArm Z rotation
    col = 6
    order = ["LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "RightUpLeg", "RightLeg", "RightFoot",
             "RightToeBase", "Spine", "Spine1", "Spine2", "Neck", "Head", "LeftShoulder", "LeftArm",
             "LeftForeArm", "LeftHand", "RightShoulder", "RightArm", "RightForeArm", "RightHand"]
    for name in order:
        arm_cols[name] = col
        col += 3
    assert col == 6 + n_rot
    for f in range(frames):
        vals = np.zeros(6 + n_rot)
        vals[0:3] = np.array([0.0, 0.98, 0.01 * f]) * k
        if tpose_first and f > 0:
            vals[arm_cols["LeftArm"]] = -80.0   # arms down after the T-pose frame
            vals[arm_cols["RightArm"]] = 80.0
        rows.append(" ".join(f"{v:.6f}" for v in vals))
    return text + "\n".join(rows) + "\n"


@pytest.mark.parametrize("unit", sorted(METRES_PER_UNIT))
def test_unit_detected_from_standing_height(tmp_path, unit):
    m = load_bvh(_write(tmp_path, figure_bvh(METRES_PER_UNIT[unit])))
    assert m.info["unit"] == unit and m.info["unit_source"] == "detected"
    assert m.info["metres_per_unit"] == METRES_PER_UNIT[unit]
    assert m.info["standing_height_m"] == pytest.approx(1.75, abs=1e-6)
    assert m.info["standing_height_method"] == "bones"
    # head End Site is the vertex at 1.75 m, toe tip on the floor
    assert m.positions_m[0, :, 1].max() == pytest.approx(1.75, abs=1e-6)
    assert m.positions_m[0, :, 1].min() == pytest.approx(0.0, abs=1e-6)


def test_detection_windows_cover_human_heights():
    for unit in METRES_PER_UNIT:
        lo, hi = detection_window_m(unit)
        assert lo < 1.2 and hi > 2.4, unit


def test_unit_and_fps_overrides(tmp_path):
    p = _write(tmp_path, figure_bvh(0.01))
    m = load_bvh(p, unit="m")  # wrong on purpose: 100x too tall
    assert m.info["unit"] == "m" and m.info["unit_source"] == "override"
    assert m.info["standing_height_m"] == pytest.approx(175.0, rel=1e-6)
    m2 = load_bvh(p, unit=0.02)  # metres per unit as a number
    assert m2.info["unit"] == "custom" and m2.info["standing_height_m"] == pytest.approx(3.5, rel=1e-6)
    m3 = load_bvh(p, fps=60)
    assert m3.dt_s == pytest.approx(1 / 60) and m3.info["fps_source"] == "override"
    assert m3.info["frame_time_header_s"] == pytest.approx(0.0333333)
    for bad in ("furlong", -1, 0, float("nan"), 1e9):
        with pytest.raises(ParameterError, match="unit"):
            load_bvh(p, unit=bad)
    for bad in (0, -5, "fast", 1e6):
        with pytest.raises(ParameterError, match="fps"):
            load_bvh(p, fps=bad)


def test_skip_frames(tmp_path):
    p = _write(tmp_path, figure_bvh(0.01, frames=12, tpose_first=True))
    full = load_bvh(p)
    assert full.n_frames == 12 and full.info["skipped_frames"] == 0
    m = load_bvh(p, skip_frames=3)
    assert m.n_frames == 9 and m.info["skipped_frames"] == 3
    assert np.allclose(m.positions_m, full.positions_m[3:])
    auto = load_bvh(p, skip_frames="auto")
    assert auto.info["skipped_frames"] == 1 and auto.info["skipped_frames_source"] == "auto"
    # no T-pose: nothing trimmed
    assert load_bvh(_write(tmp_path, figure_bvh(0.01, frames=12), "b.bvh"), skip_frames="auto").n_frames == 12
    for bad in (-1, 12, 2.5, "some"):
        with pytest.raises(ParameterError, match="skip_frames"):
            load_bvh(p, skip_frames=bad)


# ---------------------------------------------------------------------------------------
# the shared clips

# (unit, fps, leading T-pose frames) per SOURCES.md and inspection of the first frames
EXPECTED = {"cmu_mb": ("cmu", 120), "cmu_max": ("cmu", 120), "cmu_iclone": ("cm", 60)}
TPOSE_CLIPS = {"13_29.bvh": 1, "007_04.bvh": 1, "007_12.bvh": 1}


def test_all_shared_clips_present():
    assert len(ALL_CLIPS) == 14


@pytest.mark.parametrize("clip", ALL_CLIPS, ids=lambda p: p.name)
def test_shared_clip_loads_maps_and_is_human_sized(clip):
    m = load_bvh(clip, skip_frames="auto")
    unit, fps = EXPECTED[clip.parent.name]
    assert m.info["unit"] == unit and m.info["unit_source"] == "detected"
    assert m.fps == pytest.approx(fps, rel=1e-3)
    assert m.info["skipped_frames"] == TPOSE_CLIPS.get(clip.name, 0)
    assert 1.4 <= m.info["standing_height_m"] <= 2.0
    assert m.positions_m.shape == (m.n_frames, m.skeleton.n_joints, 3)
    assert np.isfinite(m.positions_m).all()
    assert np.allclose(np.linalg.norm(m.rotations_xyzw, axis=2), 1.0, atol=1e-9)
    hm = map_humanoid(m.skeleton, source=str(clip))
    # world Y up: the head is above the hips and the feet in nearly every frame
    head, hips = m.positions_m[:, hm.index["head"], 1], m.positions_m[:, hm.index["hips"], 1]
    feet = m.positions_m[:, [hm.index["leftFoot"], hm.index["rightFoot"]], 1].min(axis=1)
    # (001_14 climbs and pushes its legs up against the bars: hips below the feet 13 % of the time)
    assert np.mean(head > hips) > 0.9 and np.mean(hips > feet) > 0.8
    # the floor is near y = 0: the lowest point of the clip is within 0.2 m of it
    assert abs(m.positions_m[..., 1].min()) < 0.2


def test_z_up_rig_comes_out_y_up():
    # 002_03 has RL_BoneRoot rotated -90 deg about X (a Z-up rig); its hips OFFSET is along Z
    m = load_bvh(CLIP_PER_CONVENTION["cmu_iclone"])
    assert m.skeleton.names[0] == "RL_BoneRoot"
    hip = m.skeleton.index("CC_Base_Hip")
    assert abs(m.skeleton.offsets_m[hip, 2]) > 0.9  # 1.05 m along local Z
    assert np.all(m.positions_m[:, hip, 1] > 0.8)  # ... but 0.8+ m up in world Y


def test_same_world_positions_as_bvhio():
    """The PyPI peer computes the same joint positions (it keeps no End Sites, float32)."""
    import bvhio  # a test dependency (pyproject [test])
    clip = CLIP_PER_CONVENTION["cmu_iclone"]
    m = load_bvh(clip, unit=1.0)  # file units, as bvhio
    root = bvhio.readAsHierarchy(str(clip))
    layout = root.layout()
    idx = [m.skeleton.index(j.Name) for j, _, _ in layout]
    for f in (0, 40, m.n_frames - 1):
        root.loadPose(f)
        theirs = np.array([list(j.PositionWorld) for j, _, _ in layout])
        assert np.abs(theirs - m.positions_m[f, idx]).max() < 1e-3  # cm


def test_largest_clip_is_read_fully():
    clip = MOCAP / "cmu_iclone" / "001_01.bvh"
    m = load_bvh(clip)
    assert m.n_frames == 1376 and m.info["n_channels"] == 303
    assert m.skeleton.n_joints == 141  # 100 joints + 41 End Sites


# ---------------------------------------------------------------------------------------
# malformed files: one InputError naming FILE:LINE and what was expected

def _line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


ROW2 = "4 5 6 -30 45 5 0 0 90 2.5 -3 0.5 0 0 0"
BAD_CASES = {
    # name: (text, line or None, pattern in message)
    "truncated motion": (SMALL.replace(ROW2 + "\n", ""), SMALL_ROW1_LINE + 1, r"motion ends after 1 of 2 frames"),
    "truncated last row": (SMALL.replace(ROW2, "4 5 6 -30 45"), SMALL_ROW1_LINE + 1,
                           r"truncated row of frame 2 has 5 values; expected 15"),
    "row too long": (SMALL.replace("1 2 3 10", "1 2 3 7 10"), SMALL_ROW1_LINE,
                     r"row of frame 1 has 16 values; expected 15"),
    "extra row": (SMALL + ROW2 + "\n", SMALL_ROW1_LINE + 2, r"beyond the 2 frames declared"),
    "non-numeric": (SMALL.replace("2.5 -3 0.5", "2.5 abc 0.5"), SMALL_ROW1_LINE + 1, r"non-numeric value 'abc'"),
    "nan": (SMALL.replace("2.5 -3 0.5", "2.5 nan 0.5"), SMALL_ROW1_LINE + 1, r"nan.*Leg Yposition.*expected finite"),
    "inf": (SMALL.replace("40 -50 60", "40 -inf 60"), SMALL_ROW1_LINE, r"inf.*frame 1.*expected finite"),
    "channels count": (SMALL.replace("CHANNELS 3 Xrotation", "CHANNELS 4 Xrotation"),
                       _line_of(SMALL, "CHANNELS 3 Xrotation"), r"declares 4 channels but lists 3"),
    "channel name": (SMALL.replace("Yrotation Zrotation\n", "Yrotation Zrot\n", 1),
                     _line_of(SMALL, "CHANNELS 3 Xrotation"), r"unknown channel 'Zrot'"),
    "zero frames": (SMALL.replace("Frames: 2", "Frames: 0"), _line_of(SMALL, "Frames:"), r"zero frames"),
    "frames text": (SMALL.replace("Frames: 2", "Frames: two"), _line_of(SMALL, "Frames:"), r"whole number"),
    "no frames line": (SMALL.replace("Frames: 2\n", ""), _line_of(SMALL, "Frames:"), r"expected 'Frames: <value>'"),
    "frame time zero": (SMALL.replace("Frame Time: 0.04", "Frame Time: 0"), _line_of(SMALL, "Frame Time"),
                        r"Frame Time: '0'; expected seconds per frame"),
    "frame time text": (SMALL.replace("Frame Time: 0.04", "Frame Time: fast"), _line_of(SMALL, "Frame Time"),
                        r"expected seconds per frame"),
    "no hierarchy": (SMALL.replace("HIERARCHY\n", ""), 1, r"expected 'HIERARCHY'"),
    "no motion": (SMALL[:SMALL.index("MOTION")], None, r"no MOTION section"),
    "unclosed brace": (SMALL.replace("}\nMOTION", "MOTION"), None, r"still open; expected 1 more '}'"),
    "bad offset": (SMALL.replace("OFFSET 0 10 0", "OFFSET 0 10"), _line_of(SMALL, "OFFSET 0 10 0"),
                   r"expected three finite numbers"),
    "empty file": ("", 1, r"no HIERARCHY"),
    "not bvh": ("ply\nformat ascii 1.0\n", 1, r"expected a BVH file"),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_malformed_file_gets_one_line_error(tmp_path, case):
    text, line, pattern = BAD_CASES[case]
    p = _write(tmp_path, text, "bad.bvh")
    with pytest.raises(InputError, match=pattern) as exc:
        load_bvh(p, unit="m")
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.startswith(f"{p}:"), msg
    if line is not None:
        assert msg.startswith(f"{p}:{line}: "), msg
    assert "expected" in msg


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match=r"cannot read"):
        load_bvh(tmp_path / "nope.bvh")


# ---------------------------------------------------------------------------------------
# through the command line: exit code 2, one line, no traceback, no output file

def test_cli_mechanics_on_malformed_file_subprocess(tmp_path):
    text, line, _ = BAD_CASES["truncated last row"]
    bad = _write(tmp_path, text, "bad.bvh")
    out = tmp_path / "out.csv"
    r = subprocess.run([sys.executable, "-m", "winded", "mechanics", str(bad), "-o", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines() == [f"winded: error: {bad}:{line}: truncated row of frame 2 has 5 values; "
                                             "expected 15 (the total of the CHANNELS lines)"]
    assert not out.exists() and list(tmp_path.iterdir()) == [bad]


@pytest.mark.parametrize("case", ["truncated motion", "row too long", "non-numeric", "nan", "channels count",
                                  "zero frames", "no hierarchy", "no motion", "frame time zero"])
def test_cli_mechanics_on_malformed_file(tmp_path, capsys, case):
    from winded.cli import main

    text, line, pattern = BAD_CASES[case]
    bad = _write(tmp_path, text, "bad.bvh")
    out = tmp_path / "out.csv"
    with pytest.raises(SystemExit) as exc:
        main(["mechanics", str(bad), "-o", str(out)])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"winded: error: {bad}:")
    if line is not None:
        assert err[0].startswith(f"winded: error: {bad}:{line}: ")
    import re
    assert re.search(pattern, err[0])
    assert not out.exists()


def test_non_humanoid_skeleton_uses_the_vertical_extent(tmp_path):
    # SMALL is no humanoid: its height is the 95th percentile of its vertical extent (file units)
    m = load_bvh(_write(tmp_path, SMALL))
    assert m.info["standing_height_method"] == "extent"
    y = m.positions_m[..., 1]
    assert m.info["standing_height_m"] == pytest.approx(np.percentile(y.max(1) - y.min(1), 95))
    assert m.info["unit_source"] == "detected" and m.info["skipped_frames"] == 0
    assert load_bvh(_write(tmp_path, SMALL, "b.bvh"), skip_frames="auto").info["skipped_frames"] == 0


def test_find_motion_is_the_motion_line_regex():
    """The MOTION line found without the regex's byte-by-byte search: the same line as the
    regex on random texts of MOTION/motion pieces, blanks and line ends, and on shared clips."""
    import random

    from winded.motion import bvh as B

    rng = random.Random(3)
    cases = [b"HIERARCHY\nMOTION\nx", b"a motion b\nMoTiOn\n", b"xmotion\nmotionx\n\tMOTION\t", b"MOTION", b"no"]
    # whole pieces (a byte at a time, "motion" would almost never be spelled: 1 case in 3000)
    pieces = [b"MOTION", b"motion", b"MoTiOn", b"xmotion", b"motionx", b"MOTIO", b" ", b"\t", b"\r", b"\n", b"x"]
    cases += [b"".join(rng.choice(pieces) for _ in range(rng.randint(0, 12))) for _ in range(3000)]
    cases += [b"x" * 65530 + b"\n MOTION\nFrames: 1"]  # across the 64 KiB pieces
    assert sum(B._MOTION_RE.search(c) is not None for c in cases) > 100  # matches are tested, not only misses (323 of 3000)
    for case in cases:
        m = B._MOTION_RE.search(case)
        assert B._find_motion(case) == (None if m is None else m.span()), case
    clips = sorted(MOCAP.glob("*/*.bvh"))
    assert len(clips) >= 10
    for clip in clips:
        data = clip.read_bytes()
        m = B._MOTION_RE.search(data)
        assert m is not None and B._find_motion(data) == m.span()
