"""`winded calibrate` (person from one recording of HR with power) and `winded physiology
--work-recording` (the body model on a workout file, with or without HR) end to end on the
shared recordings."""
import csv

import numpy as np
import pytest

from conftest import HEART, run_cli
from winded.character import load_character
from winded.export.curves import read_csv
from winded.physiology import load_hr_recording
from winded.physiology.person import Person

TRAINER = HEART / "fit" / "sample-activity-indoor-trainer.fit"
EDGE = HEART / "fit" / "garmin-edge-500-activity-records.csv"


def test_calibrate_writes_a_character_the_other_commands_read(tmp_path, capsys):
    me = tmp_path / "me.toml"
    code, out, _ = run_cli(["calibrate", str(TRAINER), "--age", "35", "--sex", "male", "--mass", "75", "-o", str(me)], capsys)
    assert code == 0, out
    p = load_character(me).person
    chart = Person(age_years=35, sex="male", mass_kg=75)
    rec = load_hr_recording(TRAINER)
    # HRmax/HRrest: the chart widened by the recording (its highest HR 176 is below Tanaka's 183.5)
    assert p.hr_max() == pytest.approx(max(chart.hr_max(), np.nanmax(rec.hr_bpm)), abs=2)
    assert p.hr_rest() <= chart.hr_rest()
    # VO2max from HR against ACSM power: far from the chart (this rider holds 200+ W near HR 150)
    assert abs(p.vo2max() - chart.vo2max()) > 3
    assert "VO2max" in out and "chart" in out
    csv_out = tmp_path / "w.csv"
    code, out, _ = run_cli(["physiology", "--work-recording", str(TRAINER), "--character", str(me), "-o", str(csv_out)], capsys)
    assert code == 0, out
    table = read_csv(csv_out)
    assert table.meta["person"]["vo2max_ml_kg_min"] == pytest.approx(p.vo2max())
    # the HR is the recording's (measured everywhere here) and VO2/breathing/EPOC come with it
    assert np.all(table.columns["hr_measured"] == 1)
    ok = np.isfinite(rec.hr_bpm)
    assert np.max(np.abs(table.columns["hr_bpm"][ok] - rec.hr_bpm[ok])) < 1.0
    assert table.columns["respiration_rate_bpm"].max() > 30 and table.columns["epoc_ml_kg"].max() > 20
    assert "measured" in out


def test_work_recording_without_heart_rate_is_all_modelled(tmp_path, capsys):
    rows = list(csv.reader(EDGE.read_text().splitlines()))
    drop = rows[0].index("heart_rate")
    no_hr = tmp_path / "ride.csv"
    no_hr.write_text("\n".join(",".join(c for i, c in enumerate(r) if i != drop) for r in rows) + "\n")
    out_csv = tmp_path / "ride_phys.csv"
    code, out, _ = run_cli(["physiology", "--work-recording", str(no_hr), "--mass", "75", "-o", str(out_csv)], capsys)
    assert code == 0, out
    table = read_csv(out_csv)
    assert "hr_measured" not in table.columns and table.meta["heart_source"] == "model"
    assert "no heart rate" in out
    hr = table.columns["hr_bpm"]
    assert hr.max() > hr[0] + 30  # a road ride raises the modelled heart rate


def test_work_recording_with_a_clip_is_refused(tmp_path, capsys):
    code, _, err = run_cli(["physiology", "--demo", "--work-recording", str(TRAINER), "-o", str(tmp_path / "x.csv")], capsys)
    assert code == 2 and "--work-recording" in err and "Traceback" not in err
    code, _, err = run_cli(["calibrate", str(TRAINER), "-o", str(tmp_path / "x.txt")], capsys)
    assert code == 2 and ".toml" in err


def test_calibration_ignores_a_vo2max_override_and_a_short_effort():
    """The fitted VO2max and the training level it implies do not depend on a VO2max the person
    was given (the level comes from Jackson's equation, not from the override), and a recording
    with under MIN_EFFORT_S of effort keeps the person's VO2max (the kinetics hide the steady state)."""
    from winded.physiology.calibrate import MIN_EFFORT_S, calibrate_person
    from winded.physiology.work import mets_from_cycling_power

    rec = load_hr_recording(TRAINER)
    ok = np.isfinite(rec.hr_bpm)
    t, hr = rec.time_s[ok], rec.hr_bpm[ok]
    mets = mets_from_cycling_power(np.nan_to_num(rec.power_w[ok]), 75.0)
    plain = Person(age_years=35, sex="male", mass_kg=75)
    given = Person(age_years=35, sex="male", mass_kg=75, vo2max_ml_kg_min=80.0)
    a, b = calibrate_person(plain, t, hr, t, mets), calibrate_person(given, t, hr, t, mets)
    assert a.vo2max() == pytest.approx(b.vo2max(), rel=0.02)
    assert a.training_level == pytest.approx(b.training_level, abs=0.2)
    effort = np.flatnonzero(mets > 1.5)
    short = np.ones_like(mets)
    short[effort[: int(MIN_EFFORT_S / 2)]] = mets[effort[: int(MIN_EFFORT_S / 2)]]
    assert calibrate_person(given, t, hr, t, short).vo2max() == 80.0
