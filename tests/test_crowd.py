"""Crowds on a shared run clip: seeded sampling, member == single animate, fitness, seeds,
offsets, and the `winded crowd` command."""
import csv

import numpy as np
import pytest

from conftest import MOCAP
from winded.character import Character
from winded.cli import main
from winded.crowd import CrowdSpec, animate_crowd, sample_characters, sample_offsets
from winded.errors import ParameterError
from winded.export.curves import read_csv
from winded.pipeline import ClipSpec, animate, prepare

RUN = MOCAP / "cmu_iclone" / "002_03.bvh"  # a 1.4 s run cycle; looped 40 times = 57 s
FPS = 30.0


@pytest.fixture(scope="module")
def prepared():
    return prepare([ClipSpec(path=RUN, loop=40)])


def test_sampling_is_reproducible_and_in_range():
    spec = CrowdSpec(50, ranges={"age": (20, 60), "mass": (55, 95), "training_level": (0, 10),
                                 "expressiveness": (0.7, 1.3)}, sex_mix={"female": 1, "male": 1}, seed=7,
                     offset_max_s=30)
    a = sample_characters(Character(), spec)
    b = sample_characters(Character(), spec)
    c = sample_characters(Character(), CrowdSpec(50, ranges=spec.ranges, sex_mix=spec.sex_mix, seed=8))
    assert [x.to_flat() for x in a] == [x.to_flat() for x in b]
    assert [x.to_flat() for x in a] != [x.to_flat() for x in c]
    ages = np.array([x.person.age_years for x in a])
    masses = np.array([x.person.mass_kg for x in a])
    tl = np.array([x.person.training_level for x in a])
    expr = np.array([x.expressiveness for x in a])
    assert ages.min() >= 20 and ages.max() <= 60 and np.ptp(ages) > 20
    assert masses.min() >= 55 and masses.max() <= 95 and np.ptp(tl) > 5
    assert np.allclose(expr, expr[:, :1]) and expr.min() >= 0.7 and expr.max() <= 1.3
    assert {x.person.sex for x in a} == {"female", "male"}
    assert len({x.seed for x in a}) == 50  # every member its own event seed
    off = sample_offsets(spec)
    assert np.array_equal(off, sample_offsets(spec)) and off.min() >= 0 and off.max() <= 30 and np.ptp(off) > 10


@pytest.mark.parametrize("kwargs, message", [
    ({"ranges": {"mass": (5, 90)}}, "mass must be between 20 and 300"),
    ({"ranges": {"age": (60, 20)}}, "low end is above the high end"),
    ({"ranges": {"wings": (0, 1)}}, "not a varied field"),
    ({"sex_mix": {"robot": 1}}, "unknown sex"),
    ({"count": 0}, "crowd count"),
])
def test_bad_specs_name_the_field(kwargs, message):
    kw = {"count": 3, **kwargs}
    with pytest.raises(ParameterError, match=message):
        CrowdSpec(**kw)


def _same(a, b, tol=1e-9):
    m, n = a.mechanics, b.mechanics
    for name in ("power_w", "power_w_per_kg", "work_j"):
        assert np.allclose(getattr(m, name), getattr(n, name), rtol=tol, atol=tol), name
    for r in m.power_w_by_region:
        assert np.allclose(m.power_w_by_region[r], n.power_w_by_region[r], rtol=tol, atol=tol)
    assert m.displaced_mass_kg == pytest.approx(n.displaced_mass_kg)
    for name in ("nhr", "hr_bpm", "epoc_ml_kg", "fatigue", "energy_kcal", "respiration_rate_bpm"):
        assert np.allclose(getattr(a.physiology, name), getattr(b.physiology, name), rtol=tol, atol=tol), name
    assert np.allclose(a.expression.components, b.expression.components, atol=tol)
    assert np.allclose(a.arkit_weights, b.arkit_weights, atol=tol)
    assert a.expression.event_times == b.expression.event_times


def test_every_kind_of_member_equals_a_single_animate(prepared):
    base = Character()
    spec = CrowdSpec(6, ranges={"mass": (55, 95), "training_level": (0, 10), "expressiveness": (0.7, 1.3)},
                     sex_mix={"female": 1, "male": 1}, seed=3)
    chars = sample_characters(base, spec)
    loaded = sample_characters(base, CrowdSpec(2, ranges={"mass": (60, 80), "load_back": (5, 15)}, seed=4))
    tall = sample_characters(base, CrowdSpec(2, ranges={"height": (1.6, 1.9)}, seed=5))
    chars = chars + loaded + tall
    crowd = animate_crowd(prepared, chars, fps=FPS)
    # 2 sexes without loads share 2 bodies (mass-scaled); each loaded or resized member has its own
    assert crowd.info["bodies"] == 6
    assert crowd[-1].placements[0].motion.info["height_scale"] != 1.0  # the resized body did move
    for i, c in enumerate(chars):
        _same(crowd[i], animate(prepared, c, fps=FPS))
    assert crowd[0].physiology.nhr.max() > 0.3  # a real effort, not a resting trace


def test_fitter_members_have_lower_peak_nhr(prepared):
    chars = sample_characters(Character(), CrowdSpec(16, ranges={"training_level": (0, 10)}, seed=11))
    crowd = animate_crowd(prepared, chars, fps=FPS)
    tl = np.array([c.person.training_level for c in chars])
    peak = np.array([r["peak_nhr"] for r in crowd.summary_rows()])
    fit = tl > np.median(tl)
    assert peak[fit].mean() < peak[~fit].mean() - 0.02
    assert np.corrcoef(tl, peak)[0, 1] < -0.8


def test_seeds_and_offsets_break_the_unison(prepared):
    # identical bodies: only the event seed and the start offset differ
    spec = CrowdSpec(8, seed=5, offset_max_s=20)
    chars = sample_characters(Character(), spec)
    same = animate_crowd(prepared, chars, fps=FPS)
    times = [tuple(s.expression.event_times["breath_puff"]) + tuple(s.expression.event_times["gulp"]) for s in same]
    assert sum(bool(t) for t in times) >= 4
    assert len(set(times)) == len(times)  # nobody puffs or gulps in unison
    shifted = animate_crowd(prepared, chars, fps=FPS, offsets_s=sample_offsets(spec))
    ref = same[0].mechanics.power_w
    for s in shifted:
        k = int(round(s.info["offset_s"] * FPS))
        assert np.array_equal(s.mechanics.power_w, np.roll(ref, -k))
    assert len({s.info["offset_s"] for s in shifted}) == 8


def test_offsets_move_each_member_along_the_session():
    # 29 s of running then 30 s of rest: a member offset by o s ends its effort o s earlier
    prep = prepare([ClipSpec(path=RUN, loop=20, rest_after_s=30)])
    spec = CrowdSpec(6, seed=9, offset_max_s=10)
    chars = sample_characters(Character(), spec)
    crowd = animate_crowd(prep, chars, fps=FPS, offsets_s=sample_offsets(spec))
    effort_s = prep.clips[0].motion.duration_s * 20
    for s in crowd:
        o, t = s.info["offset_s"], s.time_s
        rest = (t > effort_s - o + 0.5) & (t < s.duration_s - o - 0.5)
        run_ = t < effort_s - o - 0.5
        assert np.all(s.mechanics.power_w_per_kg[rest] == 0) and s.mechanics.power_w_per_kg[run_].mean() > 5
        nhr = s.physiology.nhr[rest]
        assert nhr[-1] < nhr[0] - 0.03, o  # this member is recovering while the others still run
    assert np.ptp([s.info["offset_s"] for s in crowd]) > 4


def run(args, capsys):
    with pytest.raises(SystemExit) as e:
        main(args)
    out = capsys.readouterr()
    return e.value.code, out.err


def test_cli_writes_one_file_per_member_and_the_crowd_table(tmp_path, capsys):
    out = tmp_path / "crowd"
    code, err = run(["crowd", str(RUN), "--loop", "20", "--fps", "30", "--count", "3", "--vary", "training_level=0:10",
                     "--vary", "mass=55:95", "--offset-max", "5", "--crowd-seed", "2", "--age", "40", "-o", str(out)], capsys)
    assert code in (0, None), err
    names = sorted(p.name for p in out.iterdir())
    assert names == ["character_000.csv", "character_000.json", "character_001.csv", "character_001.json",
                     "character_002.csv", "character_002.json", "crowd.csv"]
    with open(out / "crowd.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3 and {r["age"] for r in rows} == {"40"}  # base option kept
    for r in ("peak_hr_bpm", "peak_nhr", "peak_epoc_ml_kg", "mean_mouth_stretch", "puffs", "gulps"):
        assert r in rows[0]
    table = read_csv(out / "character_001.csv")
    assert float(rows[1]["peak_nhr"]) == pytest.approx(table.columns["nhr"].max(), rel=1e-5)
    assert float(rows[1]["training_level"]) == pytest.approx(table.meta["character"]["training_level"], rel=1e-5)
    assert int(rows[1]["seed"]) == table.meta["character"]["seed"]
    assert table.meta["crowd_index"] == 1


@pytest.mark.parametrize("args, message", [
    (["--vary", "mass"], "FIELD=LO:HI"),
    (["--vary", "mass=a:b"], "expected numbers"),
    (["--vary", "mass=90:55"], "low end 90 is above the high end 55"),
    (["--vary", "mass=5:90"], "mass must be between 20 and 300"),
    (["--vary", "wings=1:2"], "unknown field 'wings'"),
    (["--count", "0"], "crowd count"),
    (["--format", "csv,tiff"], "unknown format(s) tiff"),
])
def test_cli_bad_input_exits_2_and_writes_nothing(tmp_path, capsys, args, message):
    out = tmp_path / "never"
    code, err = run(["crowd", str(RUN), "-o", str(out), *args], capsys)
    assert code == 2
    assert err.startswith("winded: error:") and message in err and err.count("\n") == 1
    assert not out.exists()


def test_cli_writes_all_members_or_none(tmp_path, capsys, monkeypatch):
    """A failure while writing member 3 of 4 (disk full, a bad head) leaves the output folder as
    it was: no member files, no table, no staging folder; files already there are kept."""
    import dataclasses

    from winded.export import EXPORTERS

    out = tmp_path / "crowd"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    real_write = EXPORTERS["json"].write
    calls = []

    def failing_write(session, path, **kw):
        calls.append(path.name)
        if len(calls) == 3:
            raise OSError(28, "No space left on device")
        return real_write(session, path, **kw)

    monkeypatch.setitem(EXPORTERS, "json", dataclasses.replace(EXPORTERS["json"], write=failing_write))
    code, err = run(["crowd", str(RUN), "--loop", "4", "--fps", "30", "--count", "4", "-o", str(out)], capsys)
    assert code == 1 and calls == ["character_000.json", "character_001.json", "character_002.json"]
    assert err.splitlines()[-1] == "winded: error: No space left on device"  # one line, no traceback
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["crowd"]  # the staging folder is gone
    monkeypatch.setitem(EXPORTERS, "json", dataclasses.replace(EXPORTERS["json"], write=real_write))
    code, err = run(["crowd", str(RUN), "--loop", "4", "--fps", "30", "--count", "4", "-o", str(out)], capsys)
    assert code in (0, None), err
    assert len(list(out.glob("character_*"))) == 8 and (out / "crowd.csv").exists() and (out / "notes.txt").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["crowd"]


def test_cli_parquet_holds_every_member_as_its_csv(tmp_path, capsys):
    """--format csv,parquet: one curves.parquet with a member column equal to each member's CSV
    (9 significant digits there, float32 in Parquet), and a fraction of the CSV files' size."""
    from winded.export.parquet import read_parquet

    out = tmp_path / "crowd"
    code, err = run(["crowd", str(RUN), "--loop", "10", "--fps", "30", "--count", "3", "--vary", "training_level=0:10",
                     "--format", "csv,parquet", "-o", str(out)], capsys)
    assert code in (0, None), err
    assert sorted(p.name for p in out.iterdir()) == ["character_000.csv", "character_001.csv", "character_002.csv",
                                                      "crowd.csv", "curves.parquet"]
    members = read_parquet(out / "curves.parquet")
    assert len(members) == 3
    for i, t in enumerate(members):
        csv_table = read_csv(out / f"character_{i:03d}.csv")
        assert t.names == csv_table.names and t.units == csv_table.units
        assert t.meta["crowd_index"] == i == csv_table.meta["crowd_index"]
        np.testing.assert_allclose(t.matrix(), csv_table.matrix(), rtol=1.2e-7, atol=1e-30)
        np.testing.assert_allclose(t.time_s, csv_table.time_s, rtol=5e-9)
    assert members[0].columns["nhr"].max() != members[2].columns["nhr"].max()  # not one member thrice
    csv_bytes = sum((out / f"character_{i:03d}.csv").stat().st_size for i in range(3))
    assert (out / "curves.parquet").stat().st_size < csv_bytes / 4


def test_cli_says_when_every_member_is_the_same_person(tmp_path, capsys):
    code, err = run(["crowd", str(RUN), "--loop", "3", "--fps", "30", "--count", "2", "-o", str(tmp_path / "a")], capsys)
    assert code in (0, None), err
    assert "every member has the same body and person" in " ".join(err.split())
    code, err = run(["crowd", str(RUN), "--loop", "3", "--fps", "30", "--count", "2", "--vary", "age=20:60",
                     "-o", str(tmp_path / "b")], capsys)
    assert code in (0, None), err
    assert "same body and person" not in " ".join(err.split())
