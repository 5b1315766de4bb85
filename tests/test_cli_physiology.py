"""`winded physiology` end to end on a shared clip: CSV columns, plot, recording, errors."""
import numpy as np
import pytest

from conftest import HEART, MOCAP, run_cli
from winded.export.curves import read_csv

RUN = MOCAP / "cmu_iclone" / "002_03.bvh"


def test_physiology_csv_plot_and_summary(tmp_path, capsys):
    out, png = tmp_path / "run.csv", tmp_path / "run.png"
    code, stdout, _ = run_cli(["physiology", str(RUN), "--age", "30", "--sex", "male", "--mass", "70",
                           "--training-level", "4", "--loop", "40", "-o", str(out), "--plot", str(png)], capsys)
    assert code == 0
    table = read_csv(out)
    for name in ("power_w_per_kg", "nhr", "hr_bpm", "vo2_ml_kg_min", "respiration_rate_bpm", "ventilation_l_min",
                 "energy_kcal", "epoc_ml_kg", "fatigue"):
        assert name in table.columns
    hr = table.columns["hr_bpm"]
    assert table.units["hr_bpm"] == "bpm"
    assert hr[0] == pytest.approx(table.meta["person"]["hr_rest_bpm"], abs=0.5)
    assert hr[-1] > hr[0] + 40  # a minute of running raises the heart rate
    assert np.all(np.diff(table.columns["energy_kcal"]) >= 0)
    assert table.meta["heart_model"] == "improved"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    assert "peak" in stdout and "t_root" in stdout


def test_physiology_with_a_recording_and_paper_model(tmp_path, capsys):
    out = tmp_path / "rec.csv"
    code, stdout, _ = run_cli(["physiology", str(RUN), "--loop", "20", "--heart-model", "paper",
                           "--hr-recording", str(HEART / "fit" / "sample-activity-indoor-trainer.fit"),
                           "--hr-offset", "600", "-o", str(out)], capsys)
    assert code == 0
    table = read_csv(out)
    assert table.meta["heart_source"] == "recording"
    # 600 s into the ride the rider was at ~150-170 bpm (fit_csv copy of the same file)
    assert 140 < np.median(table.columns["hr_bpm"]) < 175


@pytest.mark.parametrize("args, message", [
    (["--training-level", "14"], "training level must be between 0 and 10"),
    (["--age", "200"], "age must be between"),
    (["--nhr-key", "abc"], "--nhr-key must look like"),
])
def test_bad_options_exit_2_with_one_line(tmp_path, capsys, args, message):
    code, _, err = run_cli(["physiology", str(RUN), "-o", str(tmp_path / "x.csv"), *args], capsys)
    assert code == 2
    assert message in err and err.count("\n") == 1
    assert not (tmp_path / "x.csv").exists()


def test_bad_recording_file(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,watts\n0,100\n")
    code, _, err = run_cli(["physiology", str(RUN), "--hr-recording", str(bad), "-o", str(tmp_path / "x.csv")], capsys)
    assert code == 2 and "bad.csv:1: no heart-rate column" in err
