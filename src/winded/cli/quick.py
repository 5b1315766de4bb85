"""The quick path of `winded animate`: the plain command lines parsed without typer.

typer 0.29 imports pydantic and its own copy of click, and builds every command's parameters
before it parses one: about 0.15-0.3 s of CPU before any work, as much as the work of a
9-second clip (bench/cli_startup.py).  This parser reads the same option table
(winded.cli.spec) and takes only what it can read without doubt: known options given once
(`--name value`, `--name=value`, the repeatable ones any number of times), values that are
plain numbers where numbers are expected, and positional clips.  Anything else (`--help`,
an unknown or repeated option, a missing value, a value that starts with '-', a number typer
might read otherwise, `--`) returns None and the command line goes to typer, so help and
error messages are typer's own.  tests/test_cli_quick.py checks that both parsers give the
command the same values.
"""
from __future__ import annotations

import os
import re
import sys
from pathlib import Path

from winded.cli import spec

# plain decimals only; signs, underscores, inf/nan, hex... are typer's to judge
_INT = re.compile(r"(?:0|[1-9][0-9]*)\Z")
_FLOAT = re.compile(r"(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?\Z")


def _convert(kind, text: str):
    if not text or text.startswith("-"):
        return None
    if kind is int:
        return int(text) if _INT.match(text) else None
    if kind is float:
        return float(text) if _FLOAT.match(text) else None
    if kind is Path:
        return Path(text)
    if kind is str:
        return text
    return None


def parse(args: list[str], opts) -> dict | None:
    """{parameter name: value} of every parameter (defaults filled in) of `args`, or None when
    the command line is not a plain one (typer then parses it)."""
    by_decl = {d: o for o in opts for d in o.decls}
    argument = [o for o in opts if o.argument]
    if len(argument) != 1 or not argument[0].base[1]:
        return None  # one repeatable positional (the clips) is all this parser knows
    values: dict = {}
    positional: list = []
    i = 0
    while i < len(args):
        a = args[i]
        i += 1
        if not a.startswith("-"):
            v = _convert(argument[0].base[0], a)
            if v is None:
                return None
            positional.append(v)
            continue
        name, eq, text = a.partition("=") if a.startswith("--") else (a, "", "")
        o = by_decl.get(name)
        if o is None:
            return None
        kind, multiple = o.base
        if kind is bool:
            if eq or o.name in values:
                return None
            values[o.name] = True
            continue
        if not eq:
            if i >= len(args):
                return None
            text = args[i]
            i += 1
        v = _convert(kind, text)
        if v is None:
            return None
        if multiple:
            values.setdefault(o.name, []).append(v)
        elif o.name in values:
            return None
        else:
            values[o.name] = v
    if not positional:
        return None
    values[argument[0].name] = positional
    for o in opts:
        if o.name not in values:
            if o.default is spec.REQUIRED:
                return None
            values[o.name] = o.default
    return values


def run_animate(args: list[str]) -> bool:
    """Run `winded animate ARGS` when they are plain; False (nothing done) when typer should.
    Ends as typer's standalone mode does: exit 0 after the work, 130 on Ctrl+C, 1 on a closed
    stdout (EPIPE); winded's errors propagate to winded.cli.main, which maps them."""
    if any(k.startswith("_WINDED_COMPLETE") for k in os.environ):
        return False  # shell completion: typer's
    from winded.cli import animate

    values = parse(args, animate.OPTIONS + spec.CHARACTER)
    if values is None:
        return False
    from winded.cli.common import build_character

    try:
        char = build_character(**{o.name: values.pop(o.name) for o in spec.CHARACTER})
        animate.run(**values, char=char)
    except KeyboardInterrupt:
        raise SystemExit(130) from None
    except EOFError:
        sys.stderr.write("\nAborted!\n")
        raise SystemExit(1) from None
    except BrokenPipeError:
        _quiet_closed_streams()
        raise SystemExit(1) from None
    raise SystemExit(0)


def _quiet_closed_streams() -> None:
    """As click does on EPIPE: no second error when the interpreter flushes the closed stdout."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
