"""End to end: `winded animate` on a clip of each shared skeleton convention, outputs checked
against each other (CSV vs JSON vs glTF vs Live Link at the same times), and `winded demo`."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import CLIP_PER_CONVENTION, MOCAP


def run_winded(*args, check=True):
    proc = subprocess.run([sys.executable, "-m", "winded", *map(str, args)], capture_output=True, text=True, timeout=600)
    if check and proc.returncode != 0:
        raise AssertionError(f"winded {' '.join(map(str, args))} failed ({proc.returncode}):\n{proc.stderr}")
    return proc


@pytest.fixture(scope="module", params=sorted(CLIP_PER_CONVENTION))
def animated(request, tmp_path_factory):
    clip = CLIP_PER_CONVENTION[request.param]
    out = tmp_path_factory.mktemp(request.param)
    run_winded("animate", clip, "--loop", "3", "--rest", "5", "-o", out, "--quiet", "--training-level", "3")
    return clip, out


def test_outputs_agree(animated):
    from winded.export.curves import read_csv, read_json
    from winded.export.gltf import read_glb_weights
    from winded.export.livelink import read_livelink_csv
    from winded.retarget import ARKIT_NAMES

    clip, out = animated
    csv_t = read_csv(out / "winded.csv")
    json_t = read_json(out / "winded.json")
    np.testing.assert_allclose(csv_t.time_s, json_t.time_s, atol=1e-6)
    assert set(csv_t.columns) == set(json_t.columns)
    for name in csv_t.columns:
        np.testing.assert_allclose(csv_t.columns[name], json_t.columns[name], atol=1e-5, err_msg=name)
    # session length: 3 loops + 5 s rest
    assert csv_t.time_s[-1] > 5.0
    names, times, weights = read_glb_weights(out / "winded.glb")
    assert len(names) > 0 and weights.shape == (len(times), len(names))
    for k, name in enumerate(names):
        col = csv_t.columns[f"arkit_{name}"]
        np.testing.assert_allclose(np.interp(times, csv_t.time_s, col), weights[:, k], atol=1e-4, err_msg=name)
    take = read_livelink_csv(out / "winded.livelink.csv")
    assert take.names == tuple(ARKIT_NAMES) and not take.missing
    # rows at the app's 60 fps whatever the clip's rate: the curves at those whole frames
    assert take.fps == 60
    np.testing.assert_allclose(np.diff(take.time_s), 1 / 60, atol=1e-9)
    assert take.time_s[-1] == pytest.approx(csv_t.time_s[-1] - csv_t.time_s[0], abs=1 / 60)
    t_rel = csv_t.time_s - csv_t.time_s[0]
    for j, name in enumerate(ARKIT_NAMES):
        np.testing.assert_allclose(take.weights[:, j], np.interp(take.time_s, t_rel, csv_t.columns[f"arkit_{name}"]),
                                   atol=1e-4, err_msg=name)
    # the face moves: something other than zero in the effort shapes
    assert np.max(csv_t.columns["mouth_stretch"]) > 0.0
    assert (out / "winded.png").stat().st_size > 10_000
    assert "bpy" in (out / "winded.blender.py").read_text()
    assert json_t.meta["character"]["training_level"] == 3


def test_units_in_metadata(animated):
    from winded.export.curves import read_json

    _, out = animated
    t = read_json(out / "winded.json")
    assert t.units["power_w"] == "W" and t.units["hr_bpm"] == "1/min"


def test_demo_writes_every_format(tmp_path):
    proc = run_winded("demo", "-o", tmp_path / "demo", "--fps", "20")
    files = sorted(p.name for p in (tmp_path / "demo").iterdir())
    for suffix in (".csv", ".json", ".glb", ".livelink.csv", ".blender.py", ".png"):
        assert any(f.endswith(suffix) for f in files), (suffix, files)
    # the same files as animate, and the summary on stdout, progress on stderr
    assert sorted(f.split(".", 1)[0] for f in files) == ["winded"] * 6
    assert "peak HR" in proc.stdout and "peak HR" not in proc.stderr
    assert "reading built-in workout" in proc.stderr and "reading" not in proc.stdout
    from winded.export.curves import read_csv
    t = read_csv(tmp_path / "demo" / "winded.csv")
    # the workout sprints: the heart must climb well above rest, then recover somewhat
    peak = int(np.argmax(t.columns["hr_bpm"]))
    assert t.columns["nhr"][peak] > 0.5
    assert t.columns["hr_bpm"][-1] < t.columns["hr_bpm"][peak] - 10


def test_progress_names_every_clip_and_the_summary_is_one_line_per_item(tmp_path):
    """Without a terminal: a progress line for every clip read (stderr), and the summary on stdout
    as plain lines, not wrapped in the middle of a value (rich would wrap at 80 columns)."""
    a, b = MOCAP / "cmu_mb" / "13_29.bvh", MOCAP / "cmu_iclone" / "007_04.bvh"
    proc = run_winded("animate", a, b, a, "-o", tmp_path / "s", "--format", "csv,blender", "--fps", "20")
    err = proc.stderr.splitlines()
    assert [l for l in err if l.startswith("reading ")] == ["reading 13_29.bvh", "reading 007_04.bvh", "reading 13_29.bvh"]
    assert any(l.startswith("mechanics of 007_04.bvh") for l in err)
    out = proc.stdout.splitlines()
    assert out[0].startswith("session ") and out[0].endswith("gulps") and "peak HR" in out[0] and len(out[0]) > 80
    assert out[1].startswith("time active (>0.1): mouth_stretch")
    wrote = [l for l in out if l.startswith("wrote ")]
    assert [l.split()[1] for l in wrote] == [str(tmp_path / "s" / "winded.csv"), str(tmp_path / "s" / "winded.blender.py")]
    assert "keys" in wrote[1] and "max error" in wrote[1] and "MB" in wrote[0] + wrote[1] or "kB" in wrote[0]
    assert not any("session" in l or "wrote" in l for l in err)


def test_chained_session_carries_state(tmp_path):
    """Rest after a hard clip starts from the raised heart rate, not from rest."""
    from winded.export.curves import read_csv

    run_winded("animate", MOCAP / "cmu_mb" / "13_29.bvh", MOCAP / "cmu_iclone" / "007_04.bvh",
               "--loop", "4", "--loop", "10", "-o", tmp_path / "s.csv", "--quiet", "--fps", "30")
    t = read_csv(tmp_path / "s.csv")
    hard_end = 4 * 38.3
    i = int(np.searchsorted(t.time_s, hard_end + 2))
    assert t.columns["nhr"][i] > t.columns["nhr"][0] + 0.1


@pytest.mark.parametrize("args,needle", [
    (["animate", "nope.bvh", "-o", "{tmp}/x.csv"], "nope.bvh"),
    (["animate", str(MOCAP / "cmu_mb" / "13_29.bvh"), "-o", "{tmp}/x.csv", "--age", "200"], "age"),
    (["animate", str(MOCAP / "cmu_mb" / "13_29.bvh"), "-o", "{tmp}/x.csv", "--format", "mp4"], "format"),
    (["animate", str(MOCAP / "cmu_mb" / "13_29.bvh"), "-o", "{tmp}/x.csv", "--nhr-key", "oops"], "nhr-key"),
    (["animate", str(MOCAP / "cmu_mb" / "13_29.bvh"), "-o", "{tmp}/x.csv", "--expressiveness", "1,2"], "expressiveness"),
])
def test_bad_input_one_line_exit_2(tmp_path, args, needle):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    proc = run_winded(*args, check=False)
    assert proc.returncode == 2, proc.stderr
    lines = [l for l in proc.stderr.strip().splitlines() if l.strip()]
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in proc.stderr
    assert not (tmp_path / "x.csv").exists()


def test_custom_rig_mapping_and_facs_columns(tmp_path):
    """--mapping adds the rig's curves (a VRM-style expression set here), FACS AUs are always there,
    and both follow the components they are mapped from."""
    from winded.export.curves import read_csv

    mapping = {"mouth_stretch": [["Fcl_MTH_Stretch", 1.0]], "eye_squint": [["Fcl_EYE_Squint", 0.5]],
               "breath_puff": [["Fcl_MTH_Puff", 1.0]]}
    (tmp_path / "vrm.json").write_text(json.dumps(mapping))
    run_winded("animate", MOCAP / "cmu_iclone" / "002_03.bvh", "--loop", "40", "-o", tmp_path / "s.csv",
               "--mapping", tmp_path / "vrm.json", "--quiet")
    t = read_csv(tmp_path / "s.csv")
    np.testing.assert_allclose(t.columns["rig_Fcl_MTH_Stretch"], np.clip(t.columns["mouth_stretch"], 0, 1), atol=1e-6)
    np.testing.assert_allclose(t.columns["rig_Fcl_EYE_Squint"], 0.5 * np.clip(t.columns["eye_squint"], 0, 1), atol=1e-6)
    assert np.corrcoef(t.columns["facs_AU20"], t.columns["mouth_stretch"])[0, 1] > 0.95
    assert np.max(t.columns["facs_AU4"]) > 0 and np.all(t.columns["facs_AU4"] >= 0)


def test_bad_mapping_file_one_line(tmp_path):
    (tmp_path / "bad.json").write_text('{"mouth_stretch": "nope"}')
    proc = run_winded("animate", MOCAP / "cmu_iclone" / "002_03.bvh", "-o", tmp_path / "s.csv",
                      "--mapping", tmp_path / "bad.json", check=False)
    assert proc.returncode == 2 and "bad.json" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "s.csv").exists()


def test_given_height_rescales_the_motion():
    """--height rescales the skeleton: a taller character moving the same clip does more work per kg
    (potential energy scales with height, kinetic with its square)."""
    from winded.character import Character
    from winded.pipeline import ClipSpec, animate, prepare

    prepared = prepare([ClipSpec(path=MOCAP / "cmu_iclone" / "002_03.bvh", loop=2)])
    standing = prepared.clips[0].motion.info["standing_height_m"]
    own = animate(prepared, Character())
    tall = animate(prepared, Character.from_flat({"height": 1.25 * standing}))
    assert tall.placements[0].motion.info["height_scale"] == pytest.approx(1.25)
    ratio = tall.mechanics.power_w_per_kg.mean() / own.mechanics.power_w_per_kg.mean()
    assert 1.25 < ratio < 1.25 ** 2 + 0.05


def test_parquet_output_reads_back_as_the_csv(tmp_path):
    """--format parquet (one session: member 0) and -o FILE.parquet, written atomically, equal to
    the CSV of the same run (float32 there, 9 digits in the CSV)."""
    from winded.export.curves import read_csv
    from winded.export.parquet import read_parquet

    clip = MOCAP / "cmu_iclone" / "002_03.bvh"
    run_winded("animate", clip, "--format", "csv,parquet", "-o", tmp_path / "both", "-q")
    assert sorted(p.name for p in (tmp_path / "both").iterdir()) == ["winded.csv", "winded.parquet"]
    run_winded("animate", clip, "-o", tmp_path / "one.parquet", "-q")
    c = read_csv(tmp_path / "both" / "winded.csv")
    for path in (tmp_path / "both" / "winded.parquet", tmp_path / "one.parquet"):
        [t] = read_parquet(path)
        assert t.names == c.names and t.units == c.units and t.meta["clips"] == c.meta["clips"]
        np.testing.assert_allclose(t.matrix(), c.matrix(), rtol=1.2e-7, atol=1e-30)
        np.testing.assert_allclose(t.time_s, c.time_s, rtol=5e-9)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging left behind
