"""BVH files as exporters write them: any whitespace, CR-only line ends, lower-case keywords,
with errors still naming the right line (docs/motion.md, "What the reader accepts")."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from test_bvh import SMALL
from winded.errors import InputError
from winded.motion import load_bvh
from winded.motion.bvh import parse_bvh

# The classic example.bvh layout of the Biovision specification and of the tutorials that copy
# it: tab-indented, tab after every keyword, tab-separated numbers and motion rows.
EXAMPLE_TABS = (
    "HIERARCHY\n"
    "ROOT\tHips\n"
    "{\n"
    "\tOFFSET\t0.00\t0.00\t0.00\n"
    "\tCHANNELS\t6\tXposition\tYposition\tZposition\tZrotation\tXrotation\tYrotation\n"
    "\tJOINT\tChest\n"
    "\t{\n"
    "\t\tOFFSET\t 0.00\t 5.21\t 0.00\n"
    "\t\tCHANNELS\t3\tZrotation\tXrotation\tYrotation\n"
    "\t\tEnd\tSite\n"
    "\t\t{\n"
    "\t\t\tOFFSET\t 0.00\t 3.87\t 0.00\n"
    "\t\t}\n"
    "\t}\n"
    "\tJOINT\tLeftHip\n"
    "\t{\n"
    "\t\tOFFSET\t 3.91\t 0.00\t 0.00\n"
    "\t\tCHANNELS\t3\tZrotation\tXrotation\tYrotation\n"
    "\t\tEnd Site\n"
    "\t\t{\n"
    "\t\t\tOFFSET\t0.00\t-8.2\t0.00\n"
    "\t\t}\n"
    "\t}\n"
    "}\n"
    "MOTION\n"
    "Frames:\t2\n"
    "Frame Time:\t0.033333\n"
    "8.03\t35.01\t88.36\t-3.41\t14.78\t-164.35\t13.09\t40.30\t-24.60\t7.88\t43.80\t0.00\n"
    "7.81\t35.10\t86.47\t-3.78\t12.94\t-166.97\t12.64\t42.57\t-22.34\t7.67\t43.61\t0.00\n"
)
# the same file written with single spaces, the form the reader always accepted
EXAMPLE_SPACES = "\n".join(" ".join(line.split()) for line in EXAMPLE_TABS.split("\n"))


def _write(tmp_path: Path, text: str, name: str = "clip.bvh", newline: str = "\n") -> Path:
    p = tmp_path / name
    p.write_bytes(text.replace("\n", newline).encode())
    return p


def _same_as(a, b):
    assert a.skeleton.names == b.skeleton.names
    assert np.array_equal(a.skeleton.parents, b.skeleton.parents)
    assert np.array_equal(a.values, b.values)
    assert np.array_equal(a.skeleton.offsets_m, b.skeleton.offsets_m)
    assert a.frame_time_s == b.frame_time_s


def test_spec_example_with_tabs_reads_like_spaces(tmp_path):
    tabs = parse_bvh(_write(tmp_path, EXAMPLE_TABS, "tabs.bvh"))
    spaces = parse_bvh(_write(tmp_path, EXAMPLE_SPACES, "spaces.bvh"))
    _same_as(tabs, spaces)
    assert tabs.skeleton.names == ("Hips", "Chest", "Chest_End", "LeftHip", "LeftHip_End")
    assert tabs.values.shape == (2, 12)
    assert tabs.values[1, 2] == 86.47


@pytest.mark.parametrize("newline", ["\r", "\r\n", "\n"])
def test_line_ends(tmp_path, newline):
    ref = parse_bvh(_write(tmp_path, SMALL, "ref.bvh"))
    got = parse_bvh(_write(tmp_path, SMALL, "cr.bvh", newline=newline))
    _same_as(got, ref)


def test_mixed_cr_and_lf_line_ends(tmp_path):
    lines = SMALL.split("\n")
    text = "".join(line + ("\r" if i % 3 == 0 else "\r\n" if i % 3 == 1 else "\n") for i, line in enumerate(lines))
    p = tmp_path / "mixed.bvh"
    p.write_bytes(text.encode())
    _same_as(parse_bvh(p), parse_bvh(_write(tmp_path, SMALL, "ref.bvh")))


def test_lower_case_and_mixed_case_keywords(tmp_path):
    text = (SMALL.replace("HIERARCHY", "hierarchy").replace("ROOT", "root").replace("JOINT", "Joint")
            .replace("OFFSET", "offset").replace("CHANNELS", "channels").replace("End Site", "end site")
            .replace("MOTION", "Motion").replace("Frames:", "frames:").replace("Frame Time:", "frame\ttime:")
            .replace("Xrotation", "xrotation").replace("Yposition", "YPOSITION"))
    assert "HIERARCHY" not in text and "MOTION" not in text
    _same_as(parse_bvh(_write(tmp_path, text)), parse_bvh(_write(tmp_path, SMALL, "ref.bvh")))


def test_other_whitespace_runs(tmp_path):
    # several blanks, tabs and spaces mixed, trailing blanks, a form feed inside a line
    text = (SMALL.replace("ROOT Hips", "ROOT \t  Hips  ").replace("OFFSET 0 10 0", "OFFSET\t \t0\t10 \x0c 0")
            .replace("End Site", "End \t Site"))
    _same_as(parse_bvh(_write(tmp_path, text)), parse_bvh(_write(tmp_path, SMALL, "ref.bvh")))


def _line_of(text: str, needle: str) -> int:
    return text.split("\n").index(needle) + 1


@pytest.mark.parametrize("newline", ["\r", "\n", "\r\n"])
@pytest.mark.parametrize("case", ["offset", "channels", "row", "end_site_word"])
def test_errors_name_the_right_line_in_tab_and_cr_files(tmp_path, newline, case):
    if case == "offset":
        bad, needle, what = EXAMPLE_TABS.replace("\t\tOFFSET\t 3.91\t 0.00\t 0.00", "\t\tOFFSET\t 3.91\t 0.00"), \
            "\t\tOFFSET\t 3.91\t 0.00", "OFFSET"
    elif case == "channels":
        bad, needle, what = EXAMPLE_TABS.replace("\t\tCHANNELS\t3\tZrotation\tXrotation\tYrotation\n\t\tEnd\tSite",
                                                 "\t\tCHANNELS\t3\tZrotation\tXrotation\n\t\tEnd\tSite"), \
            "\t\tCHANNELS\t3\tZrotation\tXrotation", "declares 3 channels"
    elif case == "row":
        row = "7.81\t35.10\t86.47\t-3.78\t12.94\t-166.97\t12.64\t42.57\t-22.34\t7.67\t43.61\t0.00"
        bad, needle, what = EXAMPLE_TABS.replace(row, row.replace("86.47", "8x6")), row.replace("86.47", "8x6"), \
            "non-numeric"
    else:  # "End Sites" is not "End Site"
        bad, needle, what = EXAMPLE_TABS.replace("\t\tEnd\tSite", "\t\tEnd\tSites"), "\t\tEnd\tSites", "unexpected"
    p = _write(tmp_path, bad, newline=newline)
    with pytest.raises(InputError) as e:
        parse_bvh(p)
    msg = str(e.value)
    assert msg.startswith(f"{p}:{_line_of(bad, needle)}:"), msg
    assert what in msg and "\n" not in msg


def test_load_bvh_of_tab_file_is_the_space_file(tmp_path):
    a = load_bvh(_write(tmp_path, EXAMPLE_TABS, "a.bvh"), unit="cm")
    b = load_bvh(_write(tmp_path, EXAMPLE_SPACES, "b.bvh"), unit="cm")
    assert np.array_equal(a.positions_m, b.positions_m)
    assert a.dt_s == b.dt_s == 0.033333


# ---------------------------------------------------------------------------------------
# warnings: files accepted that no human body or header-correct capture would give

import re  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import warnings  # noqa: E402

from conftest import ALL_CLIPS, MOCAP  # noqa: E402
from winded.errors import WindedWarning  # noqa: E402


def rewrite(src: Path, dst: Path, *, frame_time: float | None = None, scale: float = 1.0,
            offset_scale: dict | None = None, add=None) -> Path:
    """A shared clip written again with another Frame Time, lengths scaled by `scale` (OFFSETs
    and position channels), single joints' OFFSETs scaled (`offset_scale` {joint: factor}) or
    `add(values, bvh)` applied to the rows."""
    bvh = parse_bvh(src)
    text = src.read_bytes().decode()
    head = text[:re.search(r"^\s*MOTION\s*$", text, re.M).start()]
    values = bvh.values.copy()
    col = 0
    for chans in bvh.channels:
        for c in chans:
            if c.endswith("position"):
                values[:, col] *= scale
            col += 1
    if add is not None:
        add(values, bvh)
    lines = head.split("\n")
    current = None
    for i, line in enumerate(lines):
        words = line.split()
        if words[:1] and words[0] in ("ROOT", "JOINT"):
            current = " ".join(words[1:])
        elif words[:1] == ["End"]:
            current = None
        elif words[:1] == ["OFFSET"]:
            f = scale * ((offset_scale or {}).get(current, 1.0) if current else 1.0)
            lines[i] = "OFFSET " + " ".join(repr(float(v) * f) for v in words[1:4])
    ft = bvh.frame_time_s if frame_time is None else frame_time
    rows = "\n".join(" ".join(repr(float(v)) for v in row) for row in values)
    dst.write_text("\n".join(lines) + f"MOTION\nFrames: {values.shape[0]}\nFrame Time: {ft}\n{rows}\n")
    return dst


def _warnings_of(path, **kw):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", WindedWarning)
        m = load_bvh(path, skip_frames="auto", **kw)
    lines = [str(w.message) for w in caught if issubclass(w.category, WindedWarning)]
    assert lines == m.info.get("warnings", []), (lines, m.info.get("warnings"))
    return m, lines


@pytest.mark.parametrize("path", ALL_CLIPS, ids=lambda p: p.stem)
def test_no_warning_on_any_shared_clip(path):
    m, lines = _warnings_of(path)
    assert lines == [] and "warnings" not in m.info


def test_rewrite_helper_is_faithful(tmp_path):
    src = MOCAP / "cmu_max" / "131_01.bvh"
    a, b = load_bvh(src), load_bvh(rewrite(src, tmp_path / "same.bvh"))
    np.testing.assert_allclose(b.positions_m, a.positions_m, atol=1e-9)


def test_feet_below_the_floor(tmp_path):
    src = MOCAP / "cmu_max" / "131_01.bvh"   # absolute root position channels, cmu units
    drop = 1.4 / 0.056444                     # 1.4 m in cmu units

    def lower(values, bvh):
        values[:, 1] -= drop                  # the root's Yposition column

    m, lines = _warnings_of(rewrite(src, tmp_path / "low.bvh", add=lower))
    assert len(lines) == 1 and "below the floor" in lines[0] and str(tmp_path / "low.bvh") in lines[0]
    got = float(re.search(r"is ([\d.]+) m below", lines[0]).group(1))
    assert abs(got - (1.4 - 0.0)) < 0.05 + 0.02  # the clip's own lowest joint sits at -0.01 .. +0.05 m


@pytest.mark.parametrize("scale, unit, what", [(0.56, None, "2.5"), (0.56, "cm", "0.99"), (1.41, "cm", "2.5")])
def test_stature_outside_adults(tmp_path, scale, unit, what):
    src = MOCAP / "cmu_iclone" / "002_03.bvh"  # 177.3 cm
    m, lines = _warnings_of(rewrite(src, tmp_path / "s.bvh", scale=scale), unit=unit)
    assert any("tall" in line and f"stands {what}" in line for line in lines), lines
    assert all("--unit" in line for line in lines if "tall" in line)


def test_a_thigh_twice_as_long(tmp_path):
    src = MOCAP / "cmu_mb" / "13_29.bvh"
    m, lines = _warnings_of(rewrite(src, tmp_path / "t.bvh", offset_scale={"LeftLeg": 2.0}))
    assert any("left thigh" in line and "times the" in line for line in lines), lines
    assert any("left thigh is" in line and "right" in line and "within 30 %" in line for line in lines), lines
    assert not any("right thigh is" in line and "times" in line for line in lines)


def test_warnings_reach_stderr_once_each_and_the_metadata(tmp_path):
    from winded.export.curves import read_csv

    src = MOCAP / "cmu_max" / "131_01.bvh"
    low = rewrite(src, tmp_path / "low.bvh", add=lambda v, b: v.__setitem__((slice(None), 1), v[:, 1] - 25))
    out = tmp_path / "mech.csv"
    r = subprocess.run([sys.executable, "-m", "winded", "mechanics", str(low), "-o", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    lines = [line for line in r.stderr.splitlines() if line.startswith("winded: warning:")]
    assert len(lines) == 1 and "below the floor" in lines[0], r.stderr
    assert "Traceback" not in r.stderr and "warnings.warn" not in r.stderr
    assert read_csv(out).meta["warnings"] == [lines[0][len("winded: warning: "):]]


def test_session_metadata_carries_the_clip_warnings(tmp_path):
    from winded.character import Character
    from winded.pipeline import ClipSpec, animate

    src = MOCAP / "cmu_max" / "131_01.bvh"
    low = rewrite(src, tmp_path / "low.bvh", add=lambda v, b: v.__setitem__((slice(None), 1), v[:, 1] - 25))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", WindedWarning)
        session = animate([ClipSpec(path=low), ClipSpec(path=src)], Character())
    meta = session.table().meta
    assert len(meta["warnings"]) == 1 and "below the floor" in meta["warnings"][0]
    assert "warnings" not in animate([ClipSpec(path=src)], Character()).table().meta


def test_crowd_members_carry_the_clip_warnings(tmp_path):
    from winded.character import Character
    from winded.crowd import animate_crowd
    from winded.pipeline import ClipSpec

    src = MOCAP / "cmu_max" / "131_01.bvh"
    low = rewrite(src, tmp_path / "low.bvh", add=lambda v, b: v.__setitem__((slice(None), 1), v[:, 1] - 25))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", WindedWarning)
        crowd = animate_crowd([ClipSpec(path=low)], [Character(seed=1), Character(seed=2)])
    assert all("below the floor" in " ".join(s.table().meta["warnings"]) for s in crowd.sessions)


def _suggested_fps(line: str) -> float:
    return float(re.search(r"suggests about (\d+)\)", line).group(1))


@pytest.mark.parametrize("name, true_fps, frame_time, evidence", [
    ("cmu_mb/13_29", 120, 0.04, "flight phases"),      # the case: 0.04 s for 120 fps data
    ("cmu_mb/13_29", 120, 1 / 60, "flight phases"),
    ("cmu_mb/13_29", 120, 1 / 240, "flight phases"),   # too short: falls at 4 g
    ("cmu_iclone/001_01", 60, 0.04, "flight phases"),
    ("cmu_iclone/002_03", 60, 1 / 30, "gait"),         # a run labelled 30 fps
    ("cmu_iclone/002_01", 60, 0.04, "gait"),           # a walk labelled 25 fps
    ("cmu_iclone/007_12", 60, 1 / 120, "gait"),        # a brisk walk labelled 120 fps
    ("cmu_iclone/007_04", 60, 1 / 30, "gait"),
])
def test_wrong_header_frame_time_is_warned_with_the_evidence_and_the_fix(tmp_path, name, true_fps, frame_time,
                                                                          evidence):
    path = rewrite(MOCAP / f"{name}.bvh", tmp_path / "relabelled.bvh", frame_time=frame_time)
    m, lines = _warnings_of(path)
    assert len(lines) == 1, lines
    line = lines[0]
    assert line.startswith(f"{path}: the header's Frame Time {frame_time:.6g} s") and evidence in line, line
    # flights give the rate within 10 % on the shared clips, the gait within 35 %
    assert abs(_suggested_fps(line) / true_fps - 1) < (0.15 if evidence == "flight phases" else 0.4), line
    # the fix it names silences it
    m, lines = _warnings_of(path, fps=true_fps)
    assert lines == [], lines


def test_fps_override_that_the_motion_contradicts_is_named_as_such():
    m, lines = _warnings_of(MOCAP / "cmu_mb" / "13_29.bvh", fps=25)
    assert len(lines) == 1 and "the frame time of --fps" in lines[0]


def test_motion_that_shows_no_clock_is_not_judged(tmp_path):
    """Punching, bending and dribbling in place have neither flights nor a gait: any frame time
    is accepted in silence (nothing in the motion says otherwise)."""
    for name in ("002_05", "002_06", "006_10"):
        path = rewrite(MOCAP / "cmu_iclone" / f"{name}.bvh", tmp_path / f"{name}.bvh", frame_time=0.04)
        assert _warnings_of(path)[1] == []


def test_absurd_coordinates_are_warned_about_not_crashed_on(tmp_path):
    """1e150 cm offsets: squares overflow to inf; the checks still give lines, no traceback."""
    src = MOCAP / "cmu_iclone" / "002_03.bvh"
    m, lines = _warnings_of(rewrite(src, tmp_path / "huge.bvh", scale=1e150), unit="cm")
    assert any("tall" in line for line in lines), lines
