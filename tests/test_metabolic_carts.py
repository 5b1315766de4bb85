"""The metabolic bench's readers of the carts' own exports (bench/metabolic_carts.py) on the
shared originals (../shared/data/metabolic, read at run time): COSMED Excel, Cortex Excel XML,
Vyntus text.  Checked against each file's own redundant columns (VO2 against VO2/kg), so a wrong
column, unit or row offset fails."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from conftest import REPO

sys.path.insert(0, str(REPO / "bench"))
import metabolic_accuracy as bench  # noqa: E402
import metabolic_carts as carts  # noqa: E402


def _vo2_per_kg(path, sheet_col):
    """The export's own VO2/kg column, read independently of the reader under test."""
    if path.suffix == ".xlsx":
        import openpyxl

        ws = openpyxl.load_workbook(path, read_only=True, data_only=True).worksheets[0]
        rows = [r for r in ws.iter_rows(values_only=True)]
        j = list(rows[0]).index(sheet_col)
        return np.array([r[j] for r in rows[2:] if r[9] is not None], dtype=float)
    raise AssertionError(path)


def _one_mass(cols, per_kg, person):
    """One mass divides every row's VO2 into the file's VO2/kg, near the header's (the shared
    exports' VO2/kg imply 67.1 kg against a header 71.5 kg (COSMED) and 80.0 against 74.8 kg
    (Cortex): the bench, like spiro, takes the header's)."""
    mass = cols["vo2_ml_min"] / per_kg
    assert per_kg.size == cols["time_s"].size
    assert np.ptp(mass) < 0.01 * mass.mean() and 0.85 < mass.mean() / person["mass_kg"] < 1.15


def test_cosmed_rows_person_and_units_agree_with_the_files_own_columns():
    path = bench.DATA / "cosmed_test.xlsx"
    cols, person = carts.read_cosmed(path)
    assert person["sex"] == "male" and 15 < person["age_years"] < 90 and 1.4 < person["height_m"] < 2.2
    per_kg = _vo2_per_kg(path, "VO2/Kg")
    _one_mass(cols, per_kg, person)
    assert carts.averaged_interval_s(cols["time_s"]) == pytest.approx(10.0)  # COSMED's 10-s averages
    assert np.all(np.isnan(cols["heart_rate_bpm"]))  # the file's HF is 0: no strap
    assert np.all((cols["speed_km_h"] >= 12) & (cols["speed_km_h"] <= 20))


def test_cortex_xml_converts_litres_and_takes_the_age_from_birth_and_test_dates():
    path = bench.DATA / "cortex_test.xml"
    cols, person = carts.read_cortex(path)
    rows = carts._xml_rows(path)
    head = next(i for i, r in enumerate(rows) if r and r[0] == "h:mm:ss")
    j = rows[head - 1].index("V'O2/kg")
    per_kg = np.array([float(r[j]) for r in rows[head + 1:] if r and r[0]])
    _one_mass(cols, per_kg, person)  # L/min -> ml/min
    assert person["sex"] == "male" and 18 < person["age_years"] < 60
    assert carts.averaged_interval_s(cols["time_s"]) is None  # breath by breath
    assert np.nanmin(cols["heart_rate_bpm"]) > 30 and set(np.unique(cols["power_w"])) <= {0.0, 50.0}
    # the seated rest ("Ruhe") is 1 MET, not ACSM's 2 METs of unloaded pedalling; 50 W is effort
    mets = bench.work_mets(cols, person["mass_kg"])
    assert np.all(mets[cols["rest"] > 0] == 1.0) and np.all(mets[cols["power_w"] == 50.0] > 2.0)


def test_vyntus_minute_rows_recover_the_mass_and_drive_hr_only(capsys):
    path = bench.DATA / "vyntus_test.txt"
    cols, person = carts.read_vyntus(path)
    assert 40 < person["mass_kg"] < 120 and set(person) == {"mass_kg"}
    assert carts.averaged_interval_s(cols["time_s"]) == pytest.approx(60.0)
    assert "power_w" not in cols  # its load column is empty
    args = type("A", (), {})()
    p = bench.person_for(path, args, person)
    b = bench.load(path, None, p, cols)
    res = bench.evaluate(b, p)
    assert set(k for k in res if k.startswith("(")) == {"(c) measured HR only"}
    assert "assumed" not in capsys.readouterr().out  # evaluate() alone says nothing it was not told


def test_a_broken_export_is_one_line_and_exit_2(tmp_path):
    bad = tmp_path / "broken.xlsx"
    bad.write_bytes(b"PK\x03\x04 not really a zip")
    txt = tmp_path / "other.txt"
    txt.write_text("hello\n")
    for f in (bad, txt):
        r = subprocess.run([sys.executable, str(REPO / "bench" / "metabolic_accuracy.py"), str(f),
                            "--age", "30", "--sex", "male", "--height", "1.8", "--mass", "70"],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 2
        assert r.stderr.strip().count("\n") == 0 and str(f) in r.stderr and "Traceback" not in r.stderr


def test_averaged_rows_score_the_model_averaged_over_each_rows_interval():
    """A time-averaged export's row is the mean over the interval that ends at it: on a linear
    model curve that is the value mid-interval, and half-covered intervals are NaN."""
    t_rows = np.array([60.0, 120.0, 180.0, 240.0])
    b = bench.Breaths(bench.DATA / "x", t_rows, t_rows, t_rows, None, None, None, None, interval_s=60.0)
    fine = np.arange(0.0, 241.0, 1.0)
    np.testing.assert_allclose(bench.sample(b, fine, 2.0 * fine + 1.0, t_rows), 2.0 * (t_rows - 30.0) + 1.0)
    y = np.where(fine < 100.0, np.nan, fine)  # the second row has 20 s of values out of 60: NaN
    got = bench.sample(b, fine, y, t_rows)
    assert np.isnan(got[:2]).all() and got[2] == pytest.approx(150.0) and got[3] == pytest.approx(210.0)
