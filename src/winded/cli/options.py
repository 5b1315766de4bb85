"""Options shared by the commands that take a character (animate, physiology, preview, live).

Use `CharacterOptions` via `character_options()` defaults in a command's signature, then
`build_character(...)`: a character file gives the base, explicit options override it.
"""
from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from winded.export import DEFAULT_TOLERANCE  # a number (winded.export imports nothing heavy)
from winded.cli import spec
from winded.cli.common import build_character  # noqa: F401  (typer-free: the quick path builds it too)


def typer_annotation(opt: spec.Opt):
    """The typer annotation of a spec.Opt (the one list of the option's names, type and help)."""
    info = (typer.Argument(help=opt.help) if opt.argument else
            typer.Option(*opt.decls, help=opt.help, rich_help_panel=opt.panel))
    return Annotated[opt.annotation, info]


def typer_signature(opts) -> list:
    """inspect.Parameters (keyword-only) of spec.Opts, for a command built from them."""
    import inspect

    return [inspect.Parameter(o.name, inspect.Parameter.KEYWORD_ONLY, annotation=typer_annotation(o),
                              **({} if o.default is spec.REQUIRED else {"default": o.default}))
            for o in opts]


KeyTolerance = typer_annotation(spec.KEY_TOLERANCE)
Take = typer_annotation(spec.TAKE)            # the motion readers' --take and --sample-fps,
SampleFps = typer_annotation(spec.SAMPLE_FPS)  # for the commands that declare options one by one


def spec_command(app: typer.Typer, name: str, opts, run, exclude: tuple[str, ...] = ()) -> None:
    """Register `name`, whose options are spec.Opts and which takes the character's options too:
    `run(**values, char=Character)` does the work (the quick path calls the same `run`)."""
    import inspect

    params = typer_signature(opts)

    def command(**kwargs):
        return run(**kwargs)

    command.__name__ = command.__qualname__ = f"{name.replace('-', '_')}_cmd"
    command.__doc__ = run.__doc__
    command.__signature__ = inspect.Signature(params + [inspect.Parameter("char", inspect.Parameter.KEYWORD_ONLY)])
    command.__annotations__ = {p.name: p.annotation for p in params}
    app.command(name)(with_character(command, exclude=exclude))


# name -> annotated type of every character option, in --help order
CHARACTER_OPTIONS = {o.name: typer_annotation(o) for o in spec.CHARACTER}
# the ones other commands (fit-heart, mechanics) declare one by one
Age, Sex, Height, Mass, TrainingLevel, HrRest, HrMax, LoadLeft, LoadRight, LoadBack = (
    CHARACTER_OPTIONS[n] for n in ("age", "sex", "height", "mass", "training_level", "hr_rest", "hr_max",
                                   "load_left", "load_right", "load_back"))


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
