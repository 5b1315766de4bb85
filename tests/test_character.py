
import pytest

from winded.character import Character, load_character, save_character
from winded.errors import ParameterError, InputError


def test_defaults_valid():
    c = Character()
    assert c.person.training_level == 5.0 and c.expressiveness == (1, 1, 1, 1)


@pytest.mark.parametrize("field,value", [("age", 200), ("mass", -3), ("training_level", 14),
                                         ("sex", "robot"), ("expressiveness", [1, 1, 1]),
                                         ("load_back", -1), ("heart_model", "magic")])
def test_out_of_range_refused(field, value):
    with pytest.raises(ParameterError) as e:
        Character.from_flat({field: value})
    assert str(e.value)


def test_unknown_field_refused():
    with pytest.raises(ParameterError, match="unknown field"):
        Character.from_flat({"agee": 30})


@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_character_file_roundtrip(tmp_path, suffix):
    c = Character.from_flat({"age": 44, "sex": "female", "training_level": 2.5, "load_left": 4,
                             "expressiveness": [1, 0.5, 2, 1], "height": 1.62, "seed": 7})
    path = tmp_path / f"c{suffix}"
    save_character(c, path)
    back = load_character(path)
    assert back == c


def test_bad_character_file(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(InputError, match="bad.json"):
        load_character(p)


# issue #12: values of the wrong type were converted (age "35", expressiveness "1111" read as
# four digits, seed true) and both spellings of a field let the last one win
@pytest.mark.parametrize("text, words", [
    ('age = "35"', 'age must be a number, got "35"'),
    ('expressiveness = "1111"', 'expressiveness must be a list of 4 numbers'),
    ("seed = true", "seed must be an integer"),
    ("seed = 1e20", "seed must be an integer from 0 to 2147483647"),
    ("seed = " + "9" * 5000, "integer of more than 4300 digits"),
    ("training-level = 3\ntraining_level = 4", "'training_level' given twice"),
    ('sex = 1', "sex must be a string"),
    ("age = " + "[" * 100_000 + "]" * 100_000, "nested too deep"),
    ("mass = nan", "mass must be a number"),
])
def test_character_file_types_checked(tmp_path, text, words):
    path = tmp_path / "c.toml"
    path.write_text(text + "\n")
    with pytest.raises((ParameterError, InputError)) as e:
        load_character(path)
    msg = str(e.value)
    assert msg.startswith(str(path)) and words in msg and "\n" not in msg, msg


def test_character_json_file_types_checked(tmp_path):
    path = tmp_path / "c.json"
    path.write_text('{"age": 35, "seed": ' + "1" * 5000 + "}")
    with pytest.raises(InputError, match="integer of 5000 digits"):
        load_character(path)
    path.write_text('{"age": 35, "expressiveness": [1, 1, 1, true]}')
    with pytest.raises(ParameterError, match="expressiveness must be a list of 4 numbers"):
        load_character(path)


def test_cli_seed_overflow_is_one_line(tmp_path):
    import subprocess, sys, os
    from conftest import CLIP_PER_CONVENTION
    clip = str(CLIP_PER_CONVENTION["cmu_mb"])
    r = subprocess.run([sys.executable, "-m", "winded", "animate", clip, "--seed", "1" + "0" * 20, "-o", str(tmp_path / "x.csv")],
                       capture_output=True, text=True, env=dict(os.environ), timeout=300)
    assert r.returncode == 2 and "seed must be an integer from 0 to 2147483647" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
