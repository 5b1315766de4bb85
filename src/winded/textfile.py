"""Reading the text, JSON and TOML files winded takes (curves, Live Link takes, keyed face
weights, HR CSVs, character files, face models, heart fits, rig mappings, bone maps, capture
sessions, preview requests) with one kind of error: 'FILE: cannot read WHAT (reason)',
'FILE: not a text file; expected WHAT' or 'FILE:LINE: not valid JSON (reason); expected WHAT'.

`parse_json` / `parse_toml` are the hardened parsers every reader of JSON or TOML goes through:
an integer of more than `MAX_INT_DIGITS` digits (Python refuses > 4300 with a ValueError, and
no winded field needs more than 20) and nesting deeper than `MAX_NESTING` (the stdlib decoders
recurse: 100,000 '[' raise RecursionError) are refused as malformed input, not tracebacks.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

from winded.errors import InputError


def read_text_file(path, *, what: str) -> str:
    """The text of `path` (UTF-8, a byte-order mark dropped); `what` names the kind of file."""
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8-sig")
    except OSError as e:
        raise InputError(f"{path}: cannot read {what} ({e.strerror or e})") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a text file; expected {what}") from None


def read_json_file(path, *, what: str, format: str | None = None):
    """The parsed JSON of `path`; `what` names the kind of file in error messages.  With
    `format`, the document must be an object whose "format" field is that tag (winded's own
    file kinds: curves, heart fits)."""
    text = read_text_file(path, what=f"{what} (JSON)")
    doc = parse_json(text, where=str(path), what=what)
    if format is not None and (not isinstance(doc, dict) or doc.get("format") != format):
        got = doc.get("format") if isinstance(doc, dict) else None
        raise InputError(f"{path}: field 'format' is {got!r}; expected {format!r} ({what})")
    return doc


# characters a curve name or unit must not hold: winded-curves CSV headers are 'name [unit]',
# comma-separated, with '#' comment lines (winded.export.curves); mappings' target names become
# curve names, so they are checked with the same rule when the mapping is read
CSV_NAME_FORBIDDEN = re.compile(r"[,\[\]\n\r\"#]")

# winded's own documents nest 5 levels at most (face model: models -> component -> support
# vectors -> row -> number); 64 leaves room for user metadata and stays far from the stack
MAX_NESTING = 64
MAX_INT_DIGITS = 40  # 2**128 has 39 digits; seeds, counts and indices need far fewer


class _Refused(ValueError):
    pass


def _parse_int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise _Refused(f"an integer of {len(text.lstrip('-'))} digits (at most {MAX_INT_DIGITS})")
    return int(text)


def _check_nesting(doc, where: str, what: str) -> None:
    stack = [(doc, 1)]
    while stack:  # iterative: the depth check itself must not recurse
        node, depth = stack.pop()
        if depth > MAX_NESTING:
            raise InputError(f"{where}: nested more than {MAX_NESTING} levels deep; expected {what}")
        if isinstance(node, dict):
            stack.extend((v, depth + 1) for v in node.values())
        elif isinstance(node, list):
            stack.extend((v, depth + 1) for v in node)


def parse_json(text: str, *, where: str, what: str, line: int | None = None):
    """The parsed JSON `text`; InputError 'WHERE[:LINE]: not valid JSON (...); expected WHAT'.
    `line`: the line of `where` on which `text` starts (JSON embedded in another file)."""
    at = f"{where}:{line}" if line is not None else where
    try:
        doc = json.loads(text, parse_int=_parse_int)
    except json.JSONDecodeError as e:
        raise InputError(f"{where}:{e.lineno + (line or 1) - 1}: not valid JSON ({e.msg}); expected {what}") from None
    except RecursionError:
        raise InputError(f"{at}: not valid JSON (nested too deep); expected {what}") from None
    except _Refused as e:
        raise InputError(f"{at}: not valid JSON ({e}); expected {what}") from None
    _check_nesting(doc, at, what)
    return doc


def parse_toml(text: str, *, where: str, what: str) -> dict:
    """The parsed TOML `text` (a table), with the same refusals as `parse_json`."""
    import tomllib  # only for TOML files (a character file)

    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{where}: not valid TOML ({e}); expected {what}") from None
    except RecursionError:
        raise InputError(f"{where}: not valid TOML (nested too deep); expected {what}") from None
    except ValueError:  # an integer beyond Python's 4300-digit limit
        raise InputError(f"{where}: not valid TOML (an integer of more than 4300 digits); expected {what}") from None
    _check_nesting(doc, where, what)
    return doc


def read_toml_file(path, *, what: str) -> dict:
    """The parsed TOML of `path`; errors as `read_json_file`."""
    text = read_text_file(path, what=f"{what} (TOML)")
    return parse_toml(text, where=str(path), what=what)


def json_numbers(value, where: str, *, max_abs: float):
    """`value` (a number or nested lists of numbers from a JSON/TOML document) as a float64
    array, refusing booleans, strings, null, non-finite values and magnitudes over `max_abs`
    (a 1e308 coefficient overflows the arithmetic that follows)."""
    import math

    import numpy as np

    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, list):
            stack.extend(v)
        elif isinstance(v, bool) or not isinstance(v, (int, float)):
            raise InputError(f"{where}: {json.dumps(v)[:40] if isinstance(v, (str, type(None))) else type(v).__name__} "
                             "is not a number; expected numbers")
        elif not (math.isfinite(v) and abs(v) <= max_abs):
            raise InputError(f"{where}: {v!r} is out of range; expected finite numbers of magnitude at most {max_abs:g}")
    try:
        return np.asarray(value, dtype=np.float64)
    except ValueError:  # ragged lists
        raise InputError(f"{where}: rows of different lengths; expected a rectangular list of numbers") from None
