"""Live Link Face CSV: header, timecodes, round trip, parse by header name, bad input."""
from __future__ import annotations

import numpy as np
import pytest

from winded.errors import InputError, ParameterError
from winded.export.livelink import (BLEND_SHAPE_COUNT, LIVELINK_ORDER, ROTATION_NAMES, format_timecode,
                                    parse_timecode, read_livelink_csv, write_livelink_csv)
from winded.retarget import ARKIT_NAMES


def test_header_is_the_live_link_face_layout(tmp_path, rng):
    path = tmp_path / "take.csv"
    t = np.arange(90) / 60.0
    write_livelink_csv(path, t, rng.random((90, 52)), fps=60)
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    assert header[:2] == ["Timecode", "BlendShapeCount"]
    assert len(header) == 2 + 52 + 9 == 2 + BLEND_SHAPE_COUNT
    assert header[2] == "EyeBlinkLeft" and header[2 + 17] == "JawOpen" and header[2 + 51] == "TongueOut"
    assert header[-9:] == list(ROTATION_NAMES)
    # every ARKit name appears once, in PascalCase
    assert sorted(h[0].lower() + h[1:] for h in header[2:54]) == sorted(ARKIT_NAMES)
    assert lines[1].startswith("00:00:00:00.000,61,")
    assert lines[61].startswith("00:00:01:00.000,61,")
    assert lines[62].startswith("00:00:01:01.000,61,")
    assert len(lines) == 91


def test_timecode_format_and_parse():
    codes = format_timecode(np.array([0.0, 1 / 60, 59.5, 3661.25, 0.999999]), 60)
    assert codes.tolist() == ["00:00:00:00.000", "00:00:00:01.000", "00:00:59:30.000", "01:01:01:15.000",
                              "00:00:01:00.000"]
    assert parse_timecode("01:01:01:15.500", 60) == pytest.approx(3661 + 15.5 / 60)
    # off-frame times keep their sub-frame fraction
    assert format_timecode(np.array([0.0125]), 60).tolist() == ["00:00:00:00.750"]


def test_round_trip_by_name(tmp_path, rng):
    path = tmp_path / "take.csv"
    t = np.arange(150) / 30.0
    w = rng.random((150, 52))
    write_livelink_csv(path, t, w, fps=30, start_s=3600.0)
    take = read_livelink_csv(path)
    assert take.fps == 30
    assert take.start_s == pytest.approx(3600.0)
    np.testing.assert_allclose(take.time_s, t, atol=1e-9)
    np.testing.assert_allclose(take.weights, w, atol=5e-7)
    assert take.missing == ()
    np.testing.assert_array_equal(take.rotations, 0.0)


def test_subset_of_names_in_other_spellings(tmp_path):
    path = tmp_path / "take.csv"
    t = np.arange(4) / 60.0
    w = np.array([[0.1, 0.2, 1.7], [0.3, 0.4, -0.2], [0.5, 0.6, 0.5], [0.7, 0.8, 0.25]])
    write_livelink_csv(path, t, w, fps=60, names=["JawOpen", "browDown_L", "mouthStretch_R"])
    take = read_livelink_csv(path, fps=60)
    idx = {n: k for k, n in enumerate(take.names)}
    np.testing.assert_allclose(take.weights[:, idx["jawOpen"]], w[:, 0], atol=1e-6)
    np.testing.assert_allclose(take.weights[:, idx["browDownLeft"]], w[:, 1], atol=1e-6)
    np.testing.assert_allclose(take.weights[:, idx["mouthStretchRight"]], np.clip(w[:, 2], 0, 1), atol=1e-6)
    assert take.weights[:, idx["eyeBlinkLeft"]].max() == 0


def test_reader_parses_by_header_name_in_any_order(tmp_path):
    # a take from another tool: columns shuffled, a trailing comma, rotations missing
    cols = ["JawOpen", "Timecode", "EyeSquintLeft", "BlendShapeCount", "HeadYaw"]
    rows = ["0.25,00:00:00:00.000,0.5,61,0.1,", "0.75,00:00:00:01.000,0.0,61,-0.2,"]
    path = tmp_path / "other.csv"
    path.write_text(",".join(cols) + "\n" + "\n".join(rows) + "\n")
    take = read_livelink_csv(path, fps=24)
    j, e = take.names.index("jawOpen"), take.names.index("eyeSquintLeft")
    np.testing.assert_allclose(take.weights[:, j], [0.25, 0.75])
    np.testing.assert_allclose(take.weights[:, e], [0.5, 0.0])
    np.testing.assert_allclose(take.time_s, [0, 1 / 24])
    np.testing.assert_allclose(take.rotations[:, 0], [0.1, -0.2])
    assert "tongueOut" in take.missing and "jawOpen" not in take.missing


def test_bad_input(tmp_path, rng):
    with pytest.raises(ParameterError, match="fps"):
        write_livelink_csv(tmp_path / "a.csv", np.arange(3.0), rng.random((3, 52)), fps=0)
    with pytest.raises(ParameterError, match="not an ARKit"):
        write_livelink_csv(tmp_path / "a.csv", np.arange(3.0), rng.random((3, 1)), fps=60, names=["smile"])
    with pytest.raises(ParameterError, match=r"\(frames, 52\)"):
        write_livelink_csv(tmp_path / "a.csv", np.arange(3.0), rng.random((3, 5)), fps=60)
    assert not (tmp_path / "a.csv").exists()

    path = tmp_path / "take.csv"
    write_livelink_csv(path, np.arange(3) / 60, rng.random((3, 52)), fps=60)
    lines = path.read_text().splitlines()
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join([lines[0], lines[1], lines[2].replace("00:00:00:01.000", "0:0:1"), lines[3]]) + "\n")
    with pytest.raises(InputError, match=r"bad\.csv:3: Timecode '0:0:1'; expected HH:MM:SS:FF.fff"):
        read_livelink_csv(bad, fps=60)
    bad.write_text("\n".join([lines[0], lines[1].replace(",61,", ",61,x,", 1)]) + "\n")
    with pytest.raises(InputError, match=r"bad\.csv:2: 64 fields; expected 63"):
        read_livelink_csv(bad, fps=60)
    cells = lines[1].split(",")
    cells[2 + LIVELINK_ORDER.index("JawOpen")] = "open"
    bad.write_text("\n".join([lines[0], ",".join(cells)]) + "\n")
    with pytest.raises(InputError, match=r"bad\.csv:2: JawOpen is 'open'; expected a number"):
        read_livelink_csv(bad, fps=60)
    with pytest.raises(ParameterError, match="shorter than one whole second"):
        read_livelink_csv(path)
    bad.write_text("Timecode,Foo\n00:00:00:00.000,1\n")
    with pytest.raises(InputError, match="no ARKit blend-shape columns"):
        read_livelink_csv(bad, fps=60)


def test_export_command_writes_live_link_from_curves(tmp_path, rng):
    import subprocess
    import sys

    from winded.export.curves import CurveTable, write_json
    t = np.arange(120) / 60.0
    cols = {"power_w": rng.random(120), "arkit_jawOpen": rng.random(120), "arkit_browDownLeft": rng.random(120)}
    src = tmp_path / "c.json"
    write_json(src, CurveTable(t, cols, {k: "1" for k in cols}))
    out = tmp_path / "take.csv"
    r = subprocess.run([sys.executable, "-m", "winded", "export", "livelink", str(src), "-o", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    take = read_livelink_csv(out)
    assert take.fps == 60
    np.testing.assert_allclose(take.time_s, t, atol=1e-9)
    # the JSON's rounded times put the 60 fps grid a hair off the samples: interpolation adds < 1e-6
    np.testing.assert_allclose(take.weights[:, take.names.index("jawOpen")], cols["arkit_jawOpen"], atol=2e-6)
    np.testing.assert_allclose(take.weights[:, take.names.index("browDownLeft")], cols["arkit_browDownLeft"], atol=2e-6)
