"""The learned engine's model: winded's own RBF evaluation against scikit-learn, the JSON file
(round trip, malformed and mismatched files), and its use as an expression engine."""
from __future__ import annotations

import functools
import json

import numpy as np
import pytest

from conftest import MOCAP
from winded.character import Character
from winded.errors import InputError
from winded.expression import StreamingExpression, express, features_from
from winded.expression.learned import FaceDataset, fit_face, load_face_model, rbf_decision
from winded.physiology import simulate
from winded.pipeline import ClipSpec, prepare, session_mechanics


@functools.lru_cache(maxsize=None)
def real_rows():
    """Features and rules-engine targets of a real chained session (run, rest, jumping jacks)."""
    ch = Character()
    clips = [ClipSpec(path=MOCAP / "cmu_iclone" / "002_03.bvh", loop=60, rest_after_s=40.0),
             ClipSpec(path=MOCAP / "cmu_mb" / "13_29.bvh", loop=1)]
    mech, _ = session_mechanics(prepare(clips), ch, fps=30.0)
    phys = simulate(mech.power_w_per_kg, mech.time_s, ch.person)
    ex = express(mech, phys, ch)
    return ch, mech, phys, features_from(mech, phys), ex.components


@functools.lru_cache(maxsize=None)
def small_model():
    ch, mech, phys, X, Y = real_rows()
    idx = np.arange(0, len(X), 8)
    groups = np.where(idx < len(X) // 2, "a", "b")  # two pseudo-participants for the grouped CV
    data = FaceDataset(X[idx], Y[idx], groups, np.array(["s"] * len(idx)))
    return fit_face(data, C_grid=(1.0, 30.0), gamma_grid=(0.1, 1.0), n_splits=2, max_samples=500)


def test_own_rbf_evaluation_matches_sklearn_to_1e9():
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import SVR

    ch, mech, phys, X, Y = real_rows()
    model = small_model()
    rows = np.random.default_rng(1).choice(len(X), 500, replace=False)
    train = np.arange(0, len(X), 8)
    train = np.random.default_rng(0).choice(train, size=min(500, len(train)), replace=False)
    train.sort()
    sc = StandardScaler().fit(X[train])
    np.testing.assert_allclose(model.feature_mean, sc.mean_, rtol=1e-12)
    ours = model.predict(X)                                  # every frame of the session
    for k, name in enumerate(("mouth_stretch", "mouth_open", "eye_squint", "brows")):
        m = model.components[name]
        ref = SVR(C=m.C, gamma=m.gamma, epsilon=m.epsilon).fit(sc.transform(X[train]), Y[train, k])
        assert len(ref.support_) == len(m.dual_coef)
        np.testing.assert_allclose(ours[:, k], ref.predict(sc.transform(X)), rtol=0, atol=1e-9)
        np.testing.assert_allclose(ours[rows, k], ref.predict(sc.transform(X[rows])), rtol=0, atol=1e-9)
    # the evaluation is blockwise: block size does not change the result
    m = model.components["brows"]
    Xs = model.scale(X[:3000])
    np.testing.assert_allclose(rbf_decision(Xs, m.support_vectors, m.dual_coef, m.intercept, m.gamma, chunk_bytes=4096),
                               m.decision(Xs), atol=1e-13)


def test_json_round_trip_is_exact_and_carries_versions_and_report(tmp_path):
    model = small_model()
    path = tmp_path / "face.json"
    model.save(path)
    text = path.read_text()
    assert "pickle" not in text and json.loads(text)["format"] == "winded-face-model"
    back = load_face_model(path)
    X = real_rows()[3]
    np.testing.assert_array_equal(back.predict(X), model.predict(X))
    assert back.versions["scikit_learn"] and back.versions["numpy"] and back.versions["winded"]
    rep = back.report["components"]["mouth_open"]
    assert {"C", "gamma", "heldout_rmse_pct", "heldout_r", "n_support"} <= set(rep)


def _corrupt(d, how):
    if how == "format":
        d["format"] = "something-else"
    elif how == "version":
        d["format_version"] = 99
    elif how == "features":
        d["features"] = ["power_w", "work_j", "nhr", "epoc_ml_kg"]
    elif how == "components":
        del d["models"]["brows"]
    elif how == "sv_shape":
        d["models"]["eye_squint"]["support_vectors"] = [[1.0, 2.0, 3.0]]
    elif how == "coef_count":
        d["models"]["mouth_open"]["dual_coef"] = d["models"]["mouth_open"]["dual_coef"][:-1]
    elif how == "gamma":
        d["models"]["mouth_stretch"]["gamma"] = -1.0
    elif how == "scaling":
        d["feature_scaling"]["scale"] = [1.0, 0.0, 1.0, 1.0]
    elif how == "kernel":
        d["models"]["brows"]["kernel"] = "poly"
    elif how == "nonnumeric":
        d["models"]["brows"]["intercept"] = "zero"
    # issue #12: accepted before, each one nonsense in the face
    elif how == "inf_scaling":
        d["feature_scaling"]["scale"] = [1.0, float("inf"), 1.0, 1.0]  # written as Infinity
    elif how == "string_gamma":
        d["models"]["brows"]["gamma"] = "0.5"
    elif how == "bool_sv":
        d["models"]["brows"]["support_vectors"][0] = [True, False, True, False]
    elif how == "huge_coef":
        d["models"]["brows"]["dual_coef"][0] = 1e308
    elif how == "huge_int":
        d["models"]["brows"]["intercept"] = "__HUGE__"  # replaced by 5001 digits in the file text
    return d


@pytest.mark.parametrize("how, expected", [
    ("format", "not a winded face model"), ("version", "format version 99"), ("features", "features"),
    ("components", "one entry per component"), ("sv_shape", "support_vectors"), ("coef_count", "dual coefficients"),
    ("gamma", "gamma must be > 0"), ("scaling", "scale > 0"), ("kernel", "kernel 'rbf'"),
    ("nonnumeric", "is not a number"), ("inf_scaling", "feature_scaling.scale: inf is out of range"),
    ("string_gamma", 'models.brows.gamma: "0.5" is not a number'), ("bool_sv", "support_vectors: bool is not a number"),
    ("huge_coef", "dual_coef: 1e+308 is out of range"), ("huge_int", "integer of 5001 digits"),
])
def test_malformed_or_mismatched_model_files_get_a_clear_error(tmp_path, how, expected):
    path = tmp_path / f"{how}.json"
    path.write_text(json.dumps(_corrupt(small_model().to_dict(), how)).replace('"__HUGE__"', "9" * 5001))
    with pytest.raises(InputError) as e:
        load_face_model(path)
    msg = str(e.value)
    assert str(path) in msg and expected in msg and "\n" not in msg


@pytest.mark.parametrize("content, expected", [("{truncated", "not valid JSON"), ("[]", "expected a JSON object"),
                                               ("[" * 100_000 + "]" * 100_000, "nested too deep"),
                                               ("[" * 100 + "]" * 100, "nested more than 64 levels")])
def test_non_model_files(tmp_path, content, expected):
    path = tmp_path / "m.json"
    path.write_text(content)
    with pytest.raises(InputError, match=expected):
        load_face_model(path)
    with pytest.raises(InputError, match="cannot read face model"):
        load_face_model(tmp_path / "missing.json")


def test_model_file_drives_the_expression_stage_offline_and_live(tmp_path):
    ch, mech, phys, X, Y = real_rows()
    path = tmp_path / "face.json"
    small_model().save(path)
    ex = express(mech, phys, ch, engine=str(path))
    assert ex.engine == str(path)
    raw = np.clip(small_model().predict(X), [0, 0, 0, -1], [1, 1, 1, 1])
    assert np.corrcoef(ex.components[:, 0], raw[:, 0])[0, 1] > 0.98   # model output, cleaned
    assert np.corrcoef(ex.components[:, 0], Y[:, 0])[0, 1] > 0.8      # which follows the rules it learned
    live = StreamingExpression(Character(engine=str(path)), body_mass_kg=mech.body_mass_kg,
                               displaced_mass_kg=mech.displaced_mass_kg, dt_nominal_s=1 / 30)
    n = 300
    reg = mech.power_w_by_region
    got = np.array([live.push({"power_w": mech.power_w[i], "work_j": mech.work_j[i],
                               "power_w_by_region": {k: v[i] for k, v in reg.items()}},
                              {"nhr": phys.nhr[i], "respiration_rate_bpm": phys.respiration_rate_bpm[i],
                               "epoc_ml_kg": phys.epoc_ml_kg[i]}, 1 / 30).components for i in range(n)])
    causal = express(mech, phys, ch, engine=str(path), causal=True)
    np.testing.assert_allclose(got, causal.components[:n], atol=1e-9)
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    with pytest.raises(InputError, match="not a winded face model"):
        express(mech, phys, ch, engine=str(bad))


def test_a_component_fitted_to_a_flat_target_saves_and_loads(tmp_path):
    """A target that never leaves 0 (no mouth opening in a short clip) is fitted with no
    support vectors: the saved model loads back and predicts that constant."""
    ch, mech, phys, X, Y = real_rows()
    idx = np.arange(0, len(X), 8)
    Y = Y[idx].copy()
    Y[:, 1] = 0.0
    data = FaceDataset(X[idx], Y, np.where(idx < len(X) // 2, "a", "b"), np.array(["s"] * len(idx)))
    model = fit_face(data, C_grid=(3.0,), gamma_grid=(0.3,), n_splits=2, max_samples=200)
    assert model.components["mouth_open"].support_vectors.size == 0
    model.save(tmp_path / "flat.json")
    back = load_face_model(tmp_path / "flat.json")
    np.testing.assert_allclose(back.predict(X[:50]), model.predict(X[:50]), atol=1e-12)
    assert np.ptp(back.predict(X[:50])[:, 1]) == 0.0


def test_bad_face_model_is_refused_before_the_work(tmp_path):
    # issue #12: inputs are validated before the long work starts
    from conftest import CLIP_PER_CONVENTION
    from winded.character import Character
    from winded.pipeline import ClipSpec, animate
    bad = tmp_path / "face.json"
    bad.write_text('{"format": "winded-face-model", "format_version": 1}')
    stages = []
    with pytest.raises(InputError, match="face.json"):
        animate([ClipSpec(path=CLIP_PER_CONVENTION["cmu_mb"])], Character(engine=str(bad)),
                progress=lambda stage, f: stages.append(stage))
    assert stages == []
