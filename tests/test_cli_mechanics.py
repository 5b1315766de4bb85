"""`winded mechanics`: CSV output, summary, --demo, bad input exits 2 without leaving files."""
from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import MOCAP

from winded.body import Loads, build_body
from winded.cli import main
from winded.export.curves import read_csv
from winded.humanoid import map_humanoid
from winded.mechanics import compute_mechanics
from winded.motion.bvh import load_bvh

RUN = MOCAP / "cmu_iclone" / "002_03.bvh"


def run(argv):
    with pytest.raises(SystemExit) as e:
        main(argv)
    return e.value.code


def test_writes_csv_with_units_and_matches_the_library(tmp_path, capsys):
    out = tmp_path / "run.csv"
    code = run(["mechanics", str(RUN), "-o", str(out), "--mass", "80", "--sex", "male", "--load-back", "5"])
    assert code in (0, None)
    printed = capsys.readouterr().out
    for word in ("duration", "frames", "60 fps", "cm (detected)", "height", "mean", "peak", "work"):
        assert word in printed
    header = [line for line in out.read_text().splitlines() if not line.startswith("#")][0]
    for cell in ("time_s [s]", "potential_j [J]", "kinetic_translational_j [J]", "kinetic_rotational_j [J]",
                 "power_w [W]", "power_w_per_kg [W/kg]", "work_j [J]", "power_legs_w [W]"):
        assert cell in header
    table = read_csv(out)
    m = load_bvh(RUN, skip_frames="auto")
    body = build_body(m, map_humanoid(m.skeleton), mass_kg=80, sex="male", loads=Loads(back_kg=5))
    mech = compute_mechanics(m, body)
    assert table.frame_count == m.n_frames
    np.testing.assert_allclose(table.columns["power_w"], mech.power_w, rtol=1e-8)
    np.testing.assert_allclose(table.columns["power_w_per_kg"], mech.power_w / 80, rtol=1e-8)
    np.testing.assert_allclose(table.columns["potential_j"], mech.potential_j.sum(axis=1), rtol=1e-8)
    assert table.meta["displaced_mass_kg"] == 85 and table.meta["method"] == "segments"
    assert f"{mech.power_w.mean():.1f} W" in printed


def test_method_and_height_options(tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert run(["mechanics", str(RUN), "-o", str(a), "--method", "com", "-q"]) in (0, None)
    assert run(["mechanics", str(RUN), "-o", str(b), "--height", "1.95", "-q"]) in (0, None)
    com = read_csv(a)
    tall = read_csv(b)
    assert com.meta["method"] == "com"
    assert tall.meta["standing_height_m"] == pytest.approx(1.95)
    seg = compute_mechanics(*(lambda m: (m, build_body(m, map_humanoid(m.skeleton), mass_kg=70)))(load_bvh(RUN, skip_frames="auto")))
    assert com.columns["power_w"].mean() < seg.power_w.mean()       # the CoM misses internal work
    assert tall.columns["power_w"].mean() > seg.power_w.mean()      # a taller body moves faster


def test_demo(tmp_path, capsys):
    out = tmp_path / "demo.csv"
    assert run(["mechanics", "--demo", "-o", str(out)]) in (0, None)
    assert "generated workout" in capsys.readouterr().out
    t = read_csv(out)
    assert t.time_s[-1] > 240
    p = t.columns["power_w_per_kg"]
    assert p[:300].mean() < 0.5 < p.mean()                        # stands first, then moves


def test_bone_map_option(tmp_path):
    bmap = tmp_path / "map.json"
    bmap.write_text(json.dumps({"leftHand": "CC_Base_L_Hand", "rightHand": "CC_Base_R_Hand"}))
    out = tmp_path / "x.csv"
    assert run(["mechanics", str(RUN), "-o", str(out), "--bone-map", str(bmap), "-q"]) in (0, None)
    assert out.is_file()


def _no_files(folder):
    return [p.name for p in folder.iterdir()]


@pytest.mark.parametrize("args, message", [
    (["{missing}"], "no such clip file"),
    (["{truncated}"], "truncated.bvh"),
    (["{run}", "--mass", "5"], "--mass"),
    (["{run}", "--sex", "robot"], "--sex"),
    (["{run}", "--method", "magic"], "--method"),
    (["{run}", "--cutoff-hz", "0"], "--cutoff-hz"),
    (["{run}", "--load-left", "-3"], "left hand"),
    (["{run}", "--unit", "furlong"], "unit"),
    (["{run}", "--bone-map", "{badmap}"], "badmap.json"),
    (["{run}", "--fps", "10"], "cut-off"),
    ([], "either a BVH clip or --demo"),
])
def test_bad_input_exits_2_without_output(tmp_path, capsys, args, message):
    src = RUN.read_bytes()
    trunc = tmp_path / "in" / "truncated.bvh"
    trunc.parent.mkdir()
    trunc.write_bytes(src[: len(src) // 2])
    badmap = tmp_path / "in" / "badmap.json"
    badmap.write_text("{not json")
    subs = {"{missing}": str(tmp_path / "nope.bvh"), "{truncated}": str(trunc), "{run}": str(RUN),
            "{badmap}": str(badmap)}
    outdir = tmp_path / "out"
    outdir.mkdir()
    argv = ["mechanics", *[subs.get(a, a) for a in args], "-o", str(outdir / "m.csv")]
    assert run(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    # one error line; warnings may precede it (--fps 10 on a run: the motion contradicts it)
    errors = [line for line in err if not line.startswith("winded: warning:")]
    assert len(errors) == 1 and errors[0].startswith("winded: error:") and message in errors[0], err
    assert _no_files(outdir) == []


def test_output_must_be_a_csv_file(tmp_path, capsys):
    assert run(["mechanics", str(RUN), "-o", str(tmp_path / "m.json")]) == 2
    assert ".csv" in capsys.readouterr().err
    assert _no_files(tmp_path) == []
