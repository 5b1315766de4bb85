"""Options shared by the commands that take a character (animate, physiology, preview, live).

Use `CharacterOptions` via `character_options()` defaults in a command's signature, then
`build_character(...)`: a character file gives the base, explicit options override it.
"""
from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from winded.character_help import FIELD_HELP  # text only (winded.character needs numpy)
from winded.export import DEFAULT_TOLERANCE  # a number (winded.export imports nothing heavy)

KeyTolerance = Annotated[float, typer.Option(
    "--key-tolerance", help="glb and Blender keys: drop the frames linear interpolation reproduces within this "
    "weight (0 = every frame); the CSV, JSON and Live Link curves stay complete.", rich_help_panel="Output")]

P = "Character"  # help panel

CharacterFile = Annotated[Optional[Path], typer.Option("--character", help="Character file (TOML or JSON) with the same keys as these options.", rich_help_panel=P)]
Age = Annotated[Optional[float], typer.Option("--age", help=FIELD_HELP["age"], rich_help_panel=P)]
Sex = Annotated[Optional[str], typer.Option("--sex", help=FIELD_HELP["sex"], rich_help_panel=P)]
Height = Annotated[Optional[float], typer.Option("--height", help=FIELD_HELP["height"], rich_help_panel=P)]
Mass = Annotated[Optional[float], typer.Option("--mass", help=FIELD_HELP["mass"], rich_help_panel=P)]
TrainingLevel = Annotated[Optional[float], typer.Option("--training-level", "--tl", help=FIELD_HELP["training_level"], rich_help_panel=P)]
HrRest = Annotated[Optional[float], typer.Option("--hr-rest", help=FIELD_HELP["hr_rest"], rich_help_panel=P)]
HrMax = Annotated[Optional[float], typer.Option("--hr-max", help=FIELD_HELP["hr_max"], rich_help_panel=P)]
Vo2max = Annotated[Optional[float], typer.Option("--vo2max", help=FIELD_HELP["vo2max"], rich_help_panel=P)]
Expressiveness = Annotated[Optional[str], typer.Option("--expressiveness", help=FIELD_HELP["expressiveness"], rich_help_panel=P)]
LoadLeft = Annotated[Optional[float], typer.Option("--load-left", help=FIELD_HELP["load_left"], rich_help_panel=P)]
LoadRight = Annotated[Optional[float], typer.Option("--load-right", help=FIELD_HELP["load_right"], rich_help_panel=P)]
LoadBack = Annotated[Optional[float], typer.Option("--load-back", help=FIELD_HELP["load_back"], rich_help_panel=P)]
HeartModel = Annotated[Optional[str], typer.Option("--heart-model", help=FIELD_HELP["heart_model"], rich_help_panel=P)]
Engine = Annotated[Optional[str], typer.Option("--engine", help=FIELD_HELP["engine"], rich_help_panel=P)]
Seed = Annotated[Optional[int], typer.Option("--seed", help=FIELD_HELP["seed"], rich_help_panel=P)]


def parse_expressiveness(text: str | None):
    if text is None:
        return None
    from winded.errors import ParameterError

    parts = [p for p in text.replace(" ", ",").split(",") if p]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ParameterError(f"--expressiveness must be four numbers like '1,1,1,1', got {text!r}") from None
    if len(values) != 4:
        raise ParameterError(f"--expressiveness must be four numbers (stretch, open, squint, brows), got {len(values)}")
    return values


def build_character(*, character: Path | None = None, age=None, sex=None, height=None, mass=None,
                    training_level=None, hr_rest=None, hr_max=None, vo2max=None, expressiveness=None,
                    load_left=None, load_right=None, load_back=None, heart_model=None, engine=None,
                    seed=None) -> Character:
    from winded.character import Character, load_character  # numpy and the stages: not for --help

    base = load_character(character) if character is not None else Character()
    values = dict(age=age, sex=sex, height=height, mass=mass, training_level=training_level,
                  hr_rest=hr_rest, hr_max=hr_max, vo2max=vo2max,
                  expressiveness=parse_expressiveness(expressiveness), load_left=load_left,
                  load_right=load_right, load_back=load_back, heart_model=heart_model,
                  engine=engine, seed=seed)
    return Character.from_flat(values, base=base, source="command line")


# name -> annotated type of every character option, in --help order
CHARACTER_OPTIONS = {
    "character": CharacterFile, "age": Age, "sex": Sex, "height": Height, "mass": Mass,
    "training_level": TrainingLevel, "hr_rest": HrRest, "hr_max": HrMax, "vo2max": Vo2max,
    "expressiveness": Expressiveness, "load_left": LoadLeft, "load_right": LoadRight,
    "load_back": LoadBack, "heart_model": HeartModel, "engine": Engine, "seed": Seed,
}


def with_character(func=None, *, exclude: tuple[str, ...] = ()):
    """Decorator for a typer command taking a `char: Character` parameter: adds every character
    option (less `exclude`) to the command line and passes the built character as `char`, so
    the commands share one list of options and one way of building them."""
    import functools
    import inspect

    def decorate(f):
        sig = inspect.signature(f)
        if "char" not in sig.parameters:
            raise TypeError(f"{f.__name__} needs a 'char' parameter to receive the character")
        # the command's own annotations, evaluated where it was written; `char`'s is not (the
        # command modules do not import winded.character before the command runs)
        own = [p.replace(annotation=eval(p.annotation, f.__globals__)) if isinstance(p.annotation, str) else p
               for p in sig.parameters.values() if p.name != "char"]
        names = [n for n in CHARACTER_OPTIONS if n not in exclude]
        extra = [inspect.Parameter(n, inspect.Parameter.KEYWORD_ONLY, default=None, annotation=CHARACTER_OPTIONS[n])
                 for n in names]
        own_kinds = [p.replace(kind=inspect.Parameter.KEYWORD_ONLY) if p.kind == inspect.Parameter.POSITIONAL_OR_KEYWORD else p
                     for p in own]

        @functools.wraps(f)
        def wrapper(**kwargs):
            values = {n: kwargs.pop(n, None) for n in names}
            kwargs["char"] = build_character(**values)
            return f(**kwargs)

        wrapper.__signature__ = sig.replace(parameters=own_kinds + extra)
        wrapper.__annotations__ = {p.name: p.annotation for p in own_kinds + extra}
        return wrapper

    return decorate(func) if func is not None else decorate
