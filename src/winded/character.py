"""A character: the person (physiology), carried loads (body), and the face settings
(expressiveness, expression engine, seed), plus the heart model.  Read from TOML or JSON
character files; the command line overrides file values."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from winded.body import Loads
from winded.character_help import FIELD_HELP  # noqa: F401  (re-exported)
from winded.errors import InputError, ParameterError, check_range
from winded.physiology.person import SEXES, Person

HEART_MODELS = ("improved", "paper")
EXPRESSIVENESS_RANGE = (0, 5)  # 1 = as predicted; 5x is already a caricature
SEED_MAX = 2**31 - 1  # numpy seeds take any size; this bound keeps seeds portable (int32)


@dataclass(frozen=True)
class Character:
    person: Person = field(default_factory=Person)
    loads: Loads = field(default_factory=Loads)
    expressiveness: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    """Scale of mouth_stretch, mouth_open, eye_squint, brows: 1 = as predicted."""
    heart_model: str = "improved"
    engine: str = "rules"
    """'rules' or the path of a trained face-model JSON file."""
    seed: int = 0
    height_given: bool = False
    """True when the user set the height: the motion is then rescaled to it."""

    def __post_init__(self):
        if len(self.expressiveness) != 4:
            raise ParameterError(f"expressiveness must be 4 numbers (mouth stretch, mouth open, eye squint, brows), got {len(self.expressiveness)}")
        for name, v in zip(("mouth stretch", "mouth open", "eye squint", "brows"), self.expressiveness):
            check_range(f"expressiveness of {name}", v, *EXPRESSIVENESS_RANGE)
        if self.heart_model not in HEART_MODELS:
            raise ParameterError(f"heart model must be one of {', '.join(HEART_MODELS)}, got {self.heart_model!r}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or not 0 <= self.seed <= SEED_MAX:
            raise ParameterError(f"seed must be an integer from 0 to {SEED_MAX}, got {self.seed!r}")

    # flat view: the keys of character files and of the preview's requests
    def to_flat(self) -> dict:
        p = self.person
        return {
            "age": p.age_years, "sex": p.sex, "height": p.height_m if self.height_given else None,
            "mass": p.mass_kg, "training_level": p.training_level,
            "hr_rest": p.hr_rest_bpm, "hr_max": p.hr_max_bpm, "vo2max": p.vo2max_ml_kg_min,
            "expressiveness": list(self.expressiveness),
            "load_left": self.loads.left_hand_kg, "load_right": self.loads.right_hand_kg,
            "load_back": self.loads.back_kg,
            "heart_model": self.heart_model, "engine": self.engine, "seed": self.seed,
        }

    @classmethod
    def from_flat(cls, values: dict, *, base: "Character | None" = None, source: str = "character") -> "Character":
        """Build from flat keys (see `FLAT_KEYS`); unknown keys and wrong types are refused (every
        message names `source` and the field); None means 'keep base'."""
        base = base or cls()
        check_flat_types(values, source)
        flat = base.to_flat()
        flat.update({k: v for k, v in values.items() if v is not None})
        try:
            height = flat["height"]
            person = Person(
                age_years=float(flat["age"]), sex=flat["sex"],
                height_m=float(height) if height is not None else base.person.height_m,
                mass_kg=float(flat["mass"]), training_level=float(flat["training_level"]),
                hr_rest_bpm=_opt_float(flat["hr_rest"]), hr_max_bpm=_opt_float(flat["hr_max"]),
                vo2max_ml_kg_min=_opt_float(flat["vo2max"]),
            )
            loads = Loads(float(flat["load_left"]), float(flat["load_right"]), float(flat["load_back"]))
            expr = tuple(float(x) for x in flat["expressiveness"])
            return cls(person=person, loads=loads, expressiveness=expr,
                       heart_model=flat["heart_model"], engine=flat["engine"],
                       seed=int(flat["seed"]), height_given=height is not None)
        except (TypeError, ValueError) as e:
            raise ParameterError(f"{source}: {e}") from None

    def with_height(self, height_m: float) -> "Character":
        return replace(self, person=replace(self.person, height_m=height_m))


FLAT_KEYS = ("age", "sex", "height", "mass", "training_level", "hr_rest", "hr_max", "vo2max",
             "expressiveness", "load_left", "load_right", "load_back", "heart_model", "engine", "seed")

# What each field means (FIELD_HELP, winded.character_help: the CLI's --help and the Blender
# add-on's tooltips), its valid range and its choices: one place for every interface that asks
# for a character.
def _field_ranges() -> dict:
    from winded.body import LOAD_KG_RANGE
    from winded.physiology import person as p

    return {"age": p.AGE_YEARS_RANGE, "height": p.HEIGHT_M_RANGE, "mass": p.MASS_KG_RANGE,
            "training_level": p.TRAINING_LEVEL_RANGE, "hr_rest": p.HR_REST_BPM_RANGE,
            "hr_max": p.HR_MAX_BPM_RANGE, "vo2max": p.VO2MAX_ML_KG_MIN_RANGE,
            "expressiveness": EXPRESSIVENESS_RANGE, "load_left": LOAD_KG_RANGE,
            "load_right": LOAD_KG_RANGE, "load_back": LOAD_KG_RANGE, "seed": (0, SEED_MAX)}


FIELD_RANGES = _field_ranges()
"""Valid range of each numeric field (the checks of Person, Loads and Character use the same)."""
FIELD_CHOICES = {"sex": SEXES, "heart_model": HEART_MODELS}


def _opt_float(v):
    return None if v is None else float(v)


# field types of character files and preview requests (ranges: Character, Person, Loads)
NUMBER_FIELDS = ("age", "mass", "training_level", "load_left", "load_right", "load_back")
OPTIONAL_NUMBER_FIELDS = ("height", "hr_rest", "hr_max", "vo2max")
STRING_FIELDS = ("sex", "heart_model", "engine")


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _show(v) -> str:
    text = json.dumps(v) if isinstance(v, (str, bool, type(None))) or _is_number(v) else repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def check_flat_types(values: dict, source: str) -> None:
    """Refuse unknown fields and values of the wrong type (a string age, a boolean seed, a
    string of digits for expressiveness): ParameterError 'SOURCE: field F must be ...'."""
    unknown = sorted(set(values) - set(FLAT_KEYS), key=str)
    if unknown:
        raise ParameterError(f"{source}: unknown field(s) {', '.join(map(str, unknown))}; "
                             f"expected some of {', '.join(FLAT_KEYS)}")
    for k, v in values.items():
        if k in NUMBER_FIELDS and not _is_number(v) and v is not None:
            raise ParameterError(f"{source}: {k} must be a number, got {_show(v)}")
        if k in OPTIONAL_NUMBER_FIELDS and v is not None and not _is_number(v):
            raise ParameterError(f"{source}: {k} must be a number or null, got {_show(v)}")
        if k in STRING_FIELDS and v is not None and not isinstance(v, str):
            raise ParameterError(f"{source}: {k} must be a string, got {_show(v)}")
    e = values.get("expressiveness")
    if e is not None and not (isinstance(e, (list, tuple)) and len(e) == 4 and all(_is_number(x) for x in e)):
        raise ParameterError(f"{source}: expressiveness must be a list of 4 numbers (mouth stretch, "
                             f"mouth open, eye squint, brows), got {_show(e)}")
    s = values.get("seed")
    if s is not None and not (isinstance(s, int) and not isinstance(s, bool) and 0 <= s <= SEED_MAX
                              or isinstance(s, float) and s.is_integer() and 0 <= s <= SEED_MAX):
        raise ParameterError(f"{source}: seed must be an integer from 0 to {SEED_MAX}, got {_show(s)}")


def normalize_keys(values: dict, source: str) -> dict:
    """Keys with '-' read as '_' (TOML style 'training-level'); both spellings of one field
    in one file are refused rather than letting the last win."""
    out = {}
    for k, v in values.items():
        key = str(k).replace("-", "_")
        if key in out:
            raise ParameterError(f"{source}: field {key!r} given twice (as {key!r} and {key.replace('_', '-')!r}); "
                                 "keep one")
        out[key] = v
    return out


def load_character(path: str | Path, *, base: Character | None = None) -> Character:
    """Read a character file (.toml or .json) of flat keys; errors name the file."""
    from winded.textfile import read_json_file, read_toml_file

    path = Path(path)
    what = "character file (a table of character fields)"
    values = read_toml_file(path, what=what) if path.suffix.lower() == ".toml" else read_json_file(path, what=what)
    if not isinstance(values, dict):
        raise InputError(f"{path}: expected a table of character fields at the top level")
    return Character.from_flat(normalize_keys(values, str(path)), base=base, source=str(path))


def save_character(character: Character, path: str | Path) -> None:
    """Write a character file (.toml or .json, by suffix), atomically."""
    from winded.export.atomic import atomic_write_text

    flat = {k: v for k, v in character.to_flat().items() if v is not None}
    path = Path(path)
    if path.suffix.lower() == ".toml":
        lines = []
        for k, v in flat.items():
            if isinstance(v, str):
                lines.append(f'{k} = "{v}"')
            elif isinstance(v, list):
                lines.append(f"{k} = [{', '.join(repr(float(x)) for x in v)}]")
            else:
                lines.append(f"{k} = {v!r}")
        atomic_write_text(path, "\n".join(lines) + "\n")
    else:
        atomic_write_text(path, json.dumps(flat, indent=2) + "\n")
