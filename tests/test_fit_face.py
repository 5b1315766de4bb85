"""`winded fit-face` on capture-session folders with a known ground truth.

No public recording of faces during exercise exists, so each participant's face.csv is made
by the rules engine (times the participant's expressiveness, plus keying noise) on real CMU
clips through the real stages, with the participant's heart recording written from the
simulated heart rate.  The learned engine must recover that relation on held-out participants.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from conftest import MOCAP
from winded.cli import main
from winded.character import Character
from winded.expression import express
from winded.expression.learned import fit_face, load_face_model
from winded.capture import build_dataset, load_session, write_face_csv
from winded.physiology import Person, simulate
from winded.pipeline import ClipSpec, prepare, session_mechanics

RUN, WALK, MIXED = "cmu_iclone/002_03.bvh", "cmu_iclone/002_01.bvh", "cmu_mb/13_29.bvh"
BRISK, JUMPS = "cmu_iclone/007_12.bvh", "cmu_iclone/001_01.bvh"

# participant: (age, sex, height, mass, TL, expressiveness, plan of (clip, loops, rest_s))
PARTICIPANTS = {
    "P1": (24, "male", 1.80, 78.0, 2.0, (1.0, 0.9, 0.8, 1.0), ((WALK, 10, 0), (RUN, 60, 30), (MIXED, 1, 20))),
    "P2": (38, "female", 1.65, 60.0, 6.0, (0.6, 0.7, 0.9, 0.5), ((RUN, 50, 20), (BRISK, 20, 20), (RUN, 30, 25))),
    "P3": (45, "male", 1.75, 85.0, 0.0, (0.8, 1.0, 0.6, 0.8), ((BRISK, 25, 10), (RUN, 70, 40))),
    "P4": (30, "female", 1.70, 65.0, 4.0, (0.9, 0.6, 1.0, 0.7), ((MIXED, 1, 10), (RUN, 55, 20), (JUMPS, 1, 20))),
}


def _ground_truth(pid):
    age, sex, h, m, tl, expr, plan = PARTICIPANTS[pid]
    ch = Character(person=Person(age_years=age, sex=sex, height_m=h, mass_kg=m, training_level=tl),
                   expressiveness=expr)
    clips = [ClipSpec(path=MOCAP / c, loop=n, rest_after_s=float(r)) for c, n, r in plan]
    mech, _ = session_mechanics(prepare(clips), ch, fps=30.0)
    phys = simulate(mech.power_w_per_kg, mech.time_s, ch.person)
    return ch, clips, mech, phys, express(mech, phys, ch)


def write_session(folder: Path, pid: str, rng) -> None:
    """A session folder as a studio would record it (motion by reference to the shared clips)."""
    ch, clips, mech, phys, ex = _ground_truth(pid)
    age, sex, h, m, tl, expr, plan = PARTICIPANTS[pid]
    folder.mkdir(parents=True)
    clip_lines = "".join(f'\n[[motion.clips]]\npath = "{c.path}"\nloop = {c.loop}\nrest_after_s = {c.rest_after_s}\n'
                         for c in clips)
    (folder / "participant.toml").write_text(
        f'id = "{pid}"\nage = {age}\nsex = "{sex}"\nheight = {h}\nmass = {m}\ntraining_level = {tl}\n'
        f'exercise = "chained CMU clips"\nload_left = 0\nload_right = 0\nload_back = 0\n' + clip_lines)
    # heart recording at 1 Hz (a chest strap's rate), as the CSV a device export gives
    t1 = np.arange(0, mech.time_s[-1], 1.0)
    hr = np.interp(t1, phys.time_s, phys.hr_bpm) + rng.normal(0, 1.0, t1.size)
    (folder / "heart.csv").write_text("time_s,heart_rate_bpm\n" + "".join(f"{a:.1f},{b:.1f}\n" for a, b in zip(t1, hr)))
    # keyed every 0.5 s with keying noise (the paper's annotators agreed within 11 %)
    tk = np.arange(0, mech.time_s[-1], 0.5)
    keys = np.stack([np.interp(tk, ex.time_s, ex.components[:, k]) for k in range(4)], axis=1)
    keys += rng.normal(0, 0.03, keys.shape)
    keys[:, :3] = np.clip(keys[:, :3], 0, 1)
    keys[:, 3] = np.clip(keys[:, 3], -1, 1)
    write_face_csv(folder / "face.csv", tk, keys)


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("sessions")
    rng = np.random.default_rng(4)
    for pid in PARTICIPANTS:
        write_session(folder / pid, pid, rng)
    return folder


def test_session_folder_is_read_with_its_participant_and_keys(root):
    s = load_session(root / "P2")
    assert s.participant == "P2" and s.character.person.mass_kg == 60.0 and s.character.person.training_level == 6.0
    assert len(s.clips) == 3 and s.clips[0].loop == 50 and s.heart_path.name == "heart.csv"
    assert s.face_weights.shape[1] == 4 and s.face_weights[:, :3].max() <= 1.0


@pytest.fixture(scope="module")
def dataset(root):
    return build_dataset([root / p for p in PARTICIPANTS], sample_hz=0.5)


def test_expressiveness_normalization_per_participant(dataset):
    data = dataset
    for pid, (*_, expr, _plan) in PARTICIPANTS.items():
        rows = data.groups == pid
        assert np.max(np.abs(data.Y[rows]), axis=0) == pytest.approx(np.ones(4), abs=1e-9)
        # the participant's max per shape is their expressiveness x the rules' max
        e = np.array(data.info["expressiveness"][pid])
        assert np.all(e <= np.array(expr) + 0.1)
    assert set(np.unique(data.groups)) == set(PARTICIPANTS)


def test_fit_face_cli_recovers_the_relation_on_held_out_participants(root, tmp_path, capsys):
    out = tmp_path / "model.json"
    args = ["fit-face", *[str(root / p) for p in PARTICIPANTS], "-o", str(out),
            "--c-grid", "1,10", "--gamma-grid", "0.1,1", "--folds", "4", "--sample-hz", "0.5", "--max-samples", "500"]
    with pytest.raises(SystemExit) as e:
        main(args)
    assert e.value.code in (0, None)
    assert "held-out" in capsys.readouterr().err
    model = load_face_model(out)
    rep = model.report
    assert rep["n_participants"] == 4 and rep["cv_folds"] == 4
    for name, c in rep["components"].items():
        assert c["C"] in (1.0, 10.0) and c["gamma"] in (0.1, 1.0)
        # measured: r 0.90-0.97, RMSE 8-14 % of full scale (the paper's models: 17-26 %)
        assert c["heldout_r"] > 0.75, (name, c)
        assert c["heldout_rmse_pct"] < 20.0, (name, c)


def test_model_trained_without_a_participant_predicts_their_face(dataset):
    from winded.expression.learned import FaceDataset

    d = dataset
    keep = d.groups != "P4"   # P4 is never seen in training, not even for its expressiveness
    data = FaceDataset(d.X[keep], d.Y[keep], d.groups[keep], d.sessions[keep])
    model = fit_face(data, C_grid=(3.0,), gamma_grid=(0.3,), n_splits=3, max_samples=400)
    ch, clips, mech, phys, truth = _ground_truth("P4")
    expr = np.array(PARTICIPANTS["P4"][5])
    learned = express(mech, phys, ch, engine=model)
    for k in (0, 1, 3):   # stretch, open, brows: clearly varying on this session
        r = np.corrcoef(learned.components[:, k], truth.components[:, k])[0, 1]
        assert r > 0.75, (k, r)
    assert learned.components.shape == truth.components.shape


def _bad_session(root, tmp_path, edit):
    src = root / "P1"
    dst = tmp_path / "bad"
    dst.mkdir()
    for f in src.iterdir():
        (dst / f.name).write_bytes(f.read_bytes())
    edit(dst)
    return dst


@pytest.mark.parametrize("edit, expected", [
    (lambda d: (d / "face.csv").unlink(), "no face.csv"),
    (lambda d: (d / "face.csv").write_text("time_s,mouth_stretch,mouth_open,eye_squint,brows\n0,1,2,3,4\n1,5,x,3,4\n"),
     "face.csv:3: column mouth_open = 'x' is not a number"),
    (lambda d: (d / "face.csv").write_text("time_s,mouth_stretch,mouth_open,eye_squint,brows\n0,1,2,3,4\n1,150,2,3,4\n"),
     "face.csv:3: mouth_stretch = 150 is outside 0..100"),
    (lambda d: (d / "face.csv").write_text("time_s,mouth_stretch,mouth_open\n0,1,2\n"), "missing column(s) eye_squint, brows"),
    (lambda d: (d / "participant.toml").write_text("shoe_size = 44\n" + (d / "participant.toml").read_text()),
     "unknown field(s) shoe_size"),
    (lambda d: (d / "participant.toml").write_text((d / "participant.toml").read_text() + "\nspeed = 3\n"),
     "unknown field(s) speed in motion.clips[2]"),
    (lambda d: (d / "participant.toml").write_text('id = "X"\nage = 30\nsex = "male"\nheight = 1.8\nmass = 900\ntraining_level = 3\n'),
     "mass must be between"),
    (lambda d: (d / "participant.toml").write_text("id = [unclosed\n"), "not valid TOML"),
])
def test_bad_session_folders_exit_2_with_one_line(root, tmp_path, capsys, edit, expected):
    bad = _bad_session(root, tmp_path, edit)
    with pytest.raises(SystemExit) as e:
        main(["fit-face", str(bad), str(root / "P2"), "-o", str(tmp_path / "m.json"), "-q",
              "--c-grid", "1", "--gamma-grid", "1", "--max-samples", "50", "--sample-hz", "0.2"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("winded: error:") and expected in err and len(err.splitlines()) == 1
    assert not (tmp_path / "m.json").exists()


def test_brows_may_be_keyed_as_two_shapes(root, tmp_path):
    bad = _bad_session(root, tmp_path, lambda d: (d / "face.csv").write_text(
        "time_s,mouth_stretch,mouth_open,eye_squint,brows_down,brows_up\n0,10,0,5,40,0\n1,20,5,5,0,30\n"))
    s = load_session(bad)
    np.testing.assert_allclose(s.face_weights[:, 3], [0.4, -0.3])
