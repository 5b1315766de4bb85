"""Retargeting: ARKit-52 names and spellings, the DESIGN.md table, FACS, custom mapping files."""
from __future__ import annotations

import json

import numpy as np
import pytest

from winded.errors import InputError
from winded.retarget import (ARKIT_NAMES, BROW_GAIN, DEFAULT_ARKIT_MAPPING, apply_mapping, canonical_arkit_name, load_mapping,
                             to_arkit, to_facs)

# Live Link Face CSV header (PascalCase, its own column order), as recorded by the iOS app
LIVE_LINK = ("EyeBlinkLeft,EyeLookDownLeft,EyeLookInLeft,EyeLookOutLeft,EyeLookUpLeft,EyeSquintLeft,EyeWideLeft,"
             "EyeBlinkRight,EyeLookDownRight,EyeLookInRight,EyeLookOutRight,EyeLookUpRight,EyeSquintRight,EyeWideRight,"
             "JawForward,JawRight,JawLeft,JawOpen,MouthClose,MouthFunnel,MouthPucker,MouthRight,MouthLeft,"
             "MouthSmileLeft,MouthSmileRight,MouthFrownLeft,MouthFrownRight,MouthDimpleLeft,MouthDimpleRight,"
             "MouthStretchLeft,MouthStretchRight,MouthRollLower,MouthRollUpper,MouthShrugLower,MouthShrugUpper,"
             "MouthPressLeft,MouthPressRight,MouthLowerDownLeft,MouthLowerDownRight,MouthUpperUpLeft,MouthUpperUpRight,"
             "BrowDownLeft,BrowDownRight,BrowInnerUp,BrowOuterUpLeft,BrowOuterUpRight,CheekPuff,CheekSquintLeft,"
             "CheekSquintRight,NoseSneerLeft,NoseSneerRight,TongueOut").split(",")


def test_arkit_names_are_the_52_in_apples_order():
    assert len(ARKIT_NAMES) == 52 and len(set(ARKIT_NAMES)) == 52
    # ARFaceAnchor.BlendShapeLocation order (= Unreal's ARFaceBlendShape enum values)
    assert ARKIT_NAMES.index("eyeBlinkLeft") == 0 and ARKIT_NAMES.index("eyeBlinkRight") == 7
    assert ARKIT_NAMES.index("jawForward") == 14 and ARKIT_NAMES.index("jawOpen") == 17
    assert ARKIT_NAMES.index("browDownLeft") == 41 and ARKIT_NAMES.index("cheekPuff") == 46
    assert ARKIT_NAMES[-1] == "tongueOut"
    assert sorted(canonical_arkit_name(n) for n in LIVE_LINK) == sorted(ARKIT_NAMES)


@pytest.mark.parametrize("spelling, canonical", [
    ("eyeBlink_L", "eyeBlinkLeft"), ("EyeBlinkRight", "eyeBlinkRight"), ("mouthStretch_R", "mouthStretchRight"),
    ("BROWDOWNLEFT", "browDownLeft"), ("brow_down_left", "browDownLeft"), ("cheekSquint.L", "cheekSquintLeft"),
    ("  JawOpen ", "jawOpen"), ("browInnerUp", "browInnerUp"), ("mouthclose", "mouthClose"),
    ("mouthUpperUp_l", "mouthUpperUpLeft"),
])
def test_canonical_arkit_name_accepts_common_spellings(spelling, canonical):
    assert canonical_arkit_name(spelling) == canonical


@pytest.mark.parametrize("bad", ["", "eyeBlink", "mouthStretch", "jawOpenLeft", "smile", None, 3])
def test_canonical_arkit_name_rejects_non_arkit_names(bad):
    assert canonical_arkit_name(bad) is None


def _col(W, name):
    return W[:, ARKIT_NAMES.index(name)]


def test_to_arkit_follows_the_design_table():
    c = np.array([[0.8, 0.0, 0.0, 0.0],    # stretch
                  [0.0, 0.6, 0.0, 0.0],    # open
                  [0.0, 0.0, 0.7, 0.0],    # squint
                  [0.0, 0.0, 0.0, 0.3],    # brows lowered (effort)
                  [0.0, 0.0, 0.0, -0.4]])  # brows raised (fatigue)
    W = to_arkit(c, {})
    assert W.shape == (5, 52) and W.min() >= 0 and W.max() <= 1
    assert _col(W, "mouthStretchLeft")[0] == _col(W, "mouthStretchRight")[0] == pytest.approx(0.8)
    assert 0 < _col(W, "mouthUpperUpLeft")[0] < 0.8       # "+ some mouthUpperUp"
    assert _col(W, "jawOpen")[1] == pytest.approx(0.6)
    assert _col(W, "eyeSquintLeft")[2] == _col(W, "eyeSquintRight")[2] == pytest.approx(0.7)
    assert 0 < _col(W, "cheekSquintLeft")[2] < 0.7
    assert 0 < _col(W, "eyeBlinkLeft")[2] == _col(W, "eyeBlinkRight")[2] < 0.35   # the upper lid's part of AU7
    # brows with their gain (ARKit's browDown moves the ICT FaceKit's brows 2.3 mm at 1): +0.3 -> 0.6
    assert _col(W, "browDownLeft")[3] == pytest.approx(0.3 * BROW_GAIN) and _col(W, "browInnerUp")[3] == 0
    assert 0 < _col(W, "noseSneerLeft")[3] < _col(W, "browDownLeft")[3]           # AU9 with effort only
    assert _col(W, "browInnerUp")[4] == pytest.approx(min(1.0, 0.4 * BROW_GAIN)) and _col(W, "browDownLeft")[4] == 0
    assert _col(W, "noseSneerLeft")[4] == 0
    assert to_arkit(np.array([[0, 0, 0, 1.0]]))[0].max() == 1.0                   # clipped
    # each row lights only its own shapes
    assert np.count_nonzero(W[1]) == 1


def test_events_breath_cycle_and_mouthclose_never_above_jawopen(rng):
    F = 400
    c = np.zeros((F, 4))
    c[:, 1] = rng.uniform(0, 0.5, F)
    events = {"breath_puff": rng.uniform(0, 1, F), "gulp": rng.uniform(0, 1, F)}
    cycle = rng.uniform(0, 0.3, F)
    W = to_arkit(c, events, breath_cycle=cycle)
    assert np.all(_col(W, "mouthClose") <= _col(W, "jawOpen") + 1e-12)
    assert np.all(_col(W, "cheekPuff") == np.clip(events["breath_puff"], 0, 1))
    assert np.all(_col(W, "mouthPressLeft") > 0) or np.all(events["gulp"] == 0)
    # the breathing cycle opens the jaw (with no gulp)
    W0 = to_arkit(c, {}, breath_cycle=cycle)
    np.testing.assert_allclose(_col(W0, "jawOpen"), np.clip(c[:, 1] + cycle, 0, 1))
    # a gulp closes the jaw
    g = to_arkit(np.tile([0, 0.5, 0, 0], (2, 1)), {"gulp": np.array([0.0, 1.0])})
    assert _col(g, "jawOpen")[1] < 0.3 * _col(g, "jawOpen")[0]


def test_to_facs_action_units():
    c = np.array([[0.6, 0.9, 0.5, 0.4], [0.0, 0.0, 0.0, -0.7]])
    au = to_facs(c, {"breath_puff": np.array([0.0, 1.0]), "gulp": np.zeros(2)})
    assert au["AU20"][0] == pytest.approx(0.6) and au["AU7"][0] == pytest.approx(0.5)
    assert au["AU4"][0] == pytest.approx(min(1.0, 0.4 * BROW_GAIN)) and au["AU1"][1] == pytest.approx(min(1.0, 0.7 * BROW_GAIN))
    assert au["AU9"][0] > 0 and au["AU9"][1] == 0 and au["AU43"][0] > 0
    assert au["AU27"][0] > 0 and au["AU27"][1] == 0           # wide opening only
    assert au["AU34"][1] == pytest.approx(1.0) and au["AU34"][0] == 0
    assert all(v.shape == (2,) and v.min() >= 0 and v.max() <= 1 for v in au.values())


def test_custom_mapping_file_for_a_vrm_style_rig(tmp_path):
    path = tmp_path / "vrm.json"
    path.write_text(json.dumps({"version": 1, "scale": 100, "map": {
        "mouth_open": [["A", 1.0]], "mouth_stretch": [["Grimace", 1.0], {"target": "A", "weight": 0.2}],
        "brows_up": ["Sorrow"], "gulp": [["Swallow", 0.5]]}}))
    m = load_mapping(path)
    c = np.array([[0.5, 0.4, 0.0, -0.3]])
    names, W = apply_mapping(c, {"gulp": np.array([1.0])}, m)
    got = dict(zip(names, W[0]))
    assert names == ["A", "Grimace", "Sorrow", "Swallow"]
    assert got["A"] == pytest.approx(100 * (0.4 + 0.2 * 0.5))
    assert got["Grimace"] == pytest.approx(50) and got["Sorrow"] == pytest.approx(30)
    assert got["Swallow"] == pytest.approx(50)
    # the built-in ARKit table is itself a valid mapping and gives the same weights as to_arkit
    names2, W2 = apply_mapping(c, {}, {k: [list(p) for p in v] for k, v in DEFAULT_ARKIT_MAPPING.items()})
    ref = to_arkit(c, {})
    for n, w in zip(names2, W2[0]):
        if n not in ("jawOpen", "mouthClose"):
            assert w == pytest.approx(ref[0, ARKIT_NAMES.index(n)])


@pytest.mark.parametrize("text, expected", [
    ("{not json", "not valid JSON"),
    ('{"mouth_strech": [["A", 1]]}', "'mouth_strech' is not a source"),
    ('{"mouth_open": [["A", "big"]]}', "weight must be a number"),
    ('{"mouth_open": [["", 1]]}', "target name must be a non-empty string"),
    ('{"mouth_open": {"A": 1}}', "expected a list"),
    ('{"mouth_open": [["A", 1, 2]]}', "expected [target name, weight]"),
    ('{"map": {"jaw": []}, "scale": 1}', "'jaw' is not a source"),
    ('{"map": {"mouth_open": [["A", 1]]}, "scale": -3}', "scale must be a number"),
    ('{}', "mapping is empty"),
    ('[1, 2]', "expected a JSON object"),
])
def test_bad_mapping_files_get_one_clear_error(tmp_path, text, expected):
    path = tmp_path / "m.json"
    path.write_text(text)
    with pytest.raises(InputError) as e:
        load_mapping(path)
    assert str(path) in str(e.value) and expected in str(e.value)
    assert "\n" not in str(e.value)
