"""Live Link Face CSV as the app writes it (issue 11, part 4): the app's column order, read by a
reader that goes by position; 60 (or 30) fps rows from any session rate, with timecodes that a
reader inferring 30 or 60 fps (Unreal's LiveLinkFaceImporter) maps back exactly."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from conftest import MOCAP
from winded.errors import ParameterError
from winded.export.livelink import CSV_COLUMNS, LIVELINK_NAMES, read_livelink_csv, write_livelink_csv
from winded.retarget import ARKIT_NAMES

# The header of real Live Link Face takes, written out here as the position-based readers carry
# it (nmfisher/blender_livelinkface LIVE_LINK_FACE_HEADER; the same string in several other
# importers): the reference the writer must match, independent of winded's constants.
APP_HEADER = (
    "Timecode,BlendShapeCount,EyeBlinkLeft,EyeLookDownLeft,EyeLookInLeft,EyeLookOutLeft,EyeLookUpLeft,"
    "EyeSquintLeft,EyeWideLeft,EyeBlinkRight,EyeLookDownRight,EyeLookInRight,EyeLookOutRight,EyeLookUpRight,"
    "EyeSquintRight,EyeWideRight,JawForward,JawRight,JawLeft,JawOpen,MouthClose,MouthFunnel,MouthPucker,"
    "MouthRight,MouthLeft,MouthSmileLeft,MouthSmileRight,MouthFrownLeft,MouthFrownRight,MouthDimpleLeft,"
    "MouthDimpleRight,MouthStretchLeft,MouthStretchRight,MouthRollLower,MouthRollUpper,MouthShrugLower,"
    "MouthShrugUpper,MouthPressLeft,MouthPressRight,MouthLowerDownLeft,MouthLowerDownRight,MouthUpperUpLeft,"
    "MouthUpperUpRight,BrowDownLeft,BrowDownRight,BrowInnerUp,BrowOuterUpLeft,BrowOuterUpRight,CheekPuff,"
    "CheekSquintLeft,CheekSquintRight,NoseSneerLeft,NoseSneerRight,TongueOut,HeadYaw,HeadPitch,HeadRoll,"
    "LeftEyeYaw,LeftEyePitch,LeftEyeRoll,RightEyeYaw,RightEyePitch,RightEyeRoll").split(",")


def read_by_position(path):
    """A reader that knows only the app's layout: column i is APP_HEADER[i], whatever the header
    says; the timecode mapped as Unreal's LiveLinkFaceImporter does (InferFrameRate: 60 fps when any
    frame field exceeds 30, else 30; time = h*3600 + m*60 + s + frames / rate)."""
    lines = path.read_text().splitlines()
    rows = [ln.split(",") for ln in lines[1:] if ln]
    frames = []
    for r in rows:
        h, m, s, f = r[0].split(":")
        frames.append((int(h), int(m), int(s), float(f)))
    rate = 60 if any(f > 30.0 for *_, f in frames) else 30
    t = np.array([h * 3600 + m * 60 + s + f / rate for h, m, s, f in frames])
    values = {name: np.array([float(r[i]) for r in rows]) for i, name in enumerate(APP_HEADER) if i >= 2}
    return rate, t, values, lines[0].split(",")


def _pascal(n):
    return n[0].upper() + n[1:]


def test_columns_are_the_app_header_and_a_positional_reader_gets_every_channel(tmp_path):
    # every channel its own level, so any swap of two columns shows
    n = 121
    t = np.arange(n) / 60.0
    levels = (np.arange(52) + 1) / 100.0
    w = np.tile(levels, (n, 1))
    path = tmp_path / "take.csv"
    write_livelink_csv(path, t, w)
    rate, _, values, header = read_by_position(path)
    assert header == APP_HEADER
    assert rate == 60
    for k, name in enumerate(ARKIT_NAMES):
        np.testing.assert_allclose(values[_pascal(name)], levels[k], atol=5e-7, err_msg=name)
    # the one table: the CSV's columns are the packets' names with the two pairs swapped
    assert sorted(CSV_COLUMNS) == sorted(LIVELINK_NAMES)
    assert [c for c, p in zip(CSV_COLUMNS, LIVELINK_NAMES) if c != p] == ["JawRight", "JawLeft", "MouthRight", "MouthLeft"]


@pytest.mark.parametrize("session_fps, fps", [(120, 60), (120, 30), (50, 60), (24, 60), (30, 30)])
def test_rows_at_the_app_rate_from_any_session_rate_with_exact_timecodes(tmp_path, rng, session_fps, fps):
    n = int(7.3 * session_fps)
    t = np.arange(n) / session_fps
    t[1:-1] += rng.uniform(-0.3, 0.3, n - 2) / session_fps  # irregular, still increasing
    w = rng.random((n, 52))
    path = tmp_path / "take.csv"
    start = 3 * 3600 + 25 * 60 + 7 + 11 / fps  # a time-of-day start on a frame
    write_livelink_csv(path, t, w, fps=fps, start_s=start)
    rate, t_read, values, _ = read_by_position(path)
    assert rate == fps
    k = np.arange(t_read.size)
    assert t_read.size == int(np.floor((t[-1] - t[0]) * fps + 1e-6)) + 1
    np.testing.assert_allclose(t_read, start + k / fps, rtol=0, atol=1e-9)  # whole frames, exact
    assert np.all(np.diff(t_read) > 0)
    for j in (0, 17, 29, 51):  # values are the curves at the frame times (linear interpolation)
        name = _pascal(ARKIT_NAMES[j])
        np.testing.assert_allclose(values[name], np.interp(k / fps, t - t[0], w[:, j]), atol=5e-7, err_msg=name)
    # winded's own reader (by name) gets the same take back
    take = read_livelink_csv(path)
    assert take.fps == fps
    np.testing.assert_allclose(take.start_s, start, atol=1e-9)
    np.testing.assert_allclose(take.time_s, k / fps, atol=1e-9)
    np.testing.assert_allclose(take.weights[:, 17], values["JawOpen"], atol=0)


def test_animate_writes_a_120_fps_clip_at_60_fps(tmp_path):
    clip = MOCAP / "cmu_max" / "131_03.bvh"  # CMU hop, 120 fps
    out = tmp_path / "hop.livelink.csv"
    csv = tmp_path / "hop.csv"
    for target, extra in ((out, []), (tmp_path / "hop30.livelink.csv", ["--livelink-fps", "30"]), (csv, [])):
        r = subprocess.run([sys.executable, "-m", "winded", "animate", str(clip), "-o", str(target), "-q", *extra],
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr
    from winded.export.curves import read_csv

    full = read_csv(csv)
    assert np.median(np.diff(full.time_s)) == pytest.approx(1 / 120, rel=1e-3)
    for path, fps in ((out, 60), (tmp_path / "hop30.livelink.csv", 30)):
        rate, t, values, header = read_by_position(path)
        assert header == APP_HEADER and rate == fps
        np.testing.assert_allclose(np.diff(t), 1 / fps, atol=1e-9)
        assert t.size == int(np.floor((full.time_s[-1] - full.time_s[0]) * fps + 1e-6)) + 1
        for name in ("mouthStretchLeft", "jawOpen", "eyeSquintRight", "browDownLeft"):
            ref = np.interp(t - t[0], full.time_s - full.time_s[0], full.columns[f"arkit_{name}"])
            np.testing.assert_allclose(values[_pascal(name)], ref, atol=2e-6, err_msg=name)
        assert max(values["MouthStretchLeft"].max(), values["JawOpen"].max()) > 0.01  # a face that moves


def test_other_rates_are_refused(tmp_path, rng):
    for fps in (24, 120, 59.94):
        with pytest.raises(ParameterError, match="30 or 60"):
            write_livelink_csv(tmp_path / "a.csv", np.arange(3) / 60, rng.random((3, 52)), fps=fps)
    assert not (tmp_path / "a.csv").exists()
    from winded.export.curves import CurveTable, write_json

    src = tmp_path / "c.json"
    write_json(src, CurveTable(np.arange(90) / 60, {"arkit_jawOpen": rng.random(90)}, {"arkit_jawOpen": "1"}))
    r = subprocess.run([sys.executable, "-m", "winded", "export", "livelink", str(src),
                        "-o", str(tmp_path / "b.csv"), "--fps", "24"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "30 or 60" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "b.csv").exists()
