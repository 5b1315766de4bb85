"""Curve tables: the session's time series (mechanics, physiology, the four components, events,
ARKit weights) as CSV and JSON, versioned formats with a unit for every column.

Format version 1 (documented in docs/formats.md):

CSV::

    # winded-curves 1
    # meta: {"winded_version": "0.1.0", "character": {...}, ...}
    time_s [s],power_w [W],nhr [1],...,jawOpen [1]
    0,12.5,0.031,...,0.002

  Comment lines (``#``) come first: the first names the format and its version, ``# meta:``
  holds the metadata as one line of JSON.  The header row gives every column as
  ``name [unit]`` (``1`` = dimensionless), the first column is always ``time_s [s]``.  Numbers
  are written with 9 significant digits (exact for float32, 1e-9 relative for float64); a
  missing value is ``nan``.  Readers that skip ``#`` lines (pandas ``comment="#"``) work.

JSON::

    {"format": "winded-curves", "format_version": 1, "winded_version": "0.1.0",
     "frame_count": F, "names": [...], "units": {"time_s": "s", ...}, "meta": {...},
     "time_s": [...], "columns": {"power_w": [...], ...}}

  ``names`` gives the column order (JSON objects have none by the standard); a missing value
  is ``null``.

ARKit weight columns are named ``arkit_`` + the canonical camelCase ARKit name
(``arkit_jawOpen``) with unit ``1``; `arkit_columns` picks them out for the face formats (glTF,
Live Link, Blender).

Written by hand on numpy (no pandas dependency): the formats are small and fixed; numbers are
formatted by a vectorized %.9g (`winded.export.numfmt`, byte for byte Python's) and parsed by
numpy in one go.
"""
from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from winded.textfile import CSV_NAME_FORBIDDEN as _BAD_NAME  # shared with mappings' target names
from winded.errors import InputError, ParameterError
from winded.export.atomic import atomic_write_bytes

FORMAT_NAME = "winded-curves"
FORMAT_VERSION = 1
ARKIT_PREFIX = "arkit_"
_HEADER_CELL = re.compile(r"^\s*([^\[\]]+?)\s*\[([^\[\]]*)\]\s*$")


def _winded_version() -> str:
    from winded import __version__
    return __version__


@dataclass(frozen=True)
class CurveTable:
    """Ordered named time series on one time line.

    time_s : (F,) float64, seconds, strictly increasing.
    columns : dict name -> (F,) float64 array, in output order (``time_s`` is not a column).
    units : dict name -> unit string (``"W"``, ``"W/kg"``, ``"bpm"``, ``"1"`` = dimensionless).
    meta : JSON-serialisable dict (character, clips, event times, ...).
    """
    time_s: np.ndarray
    columns: dict
    units: dict
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        t = np.asarray(self.time_s, dtype=np.float64)
        if t.ndim != 1:
            raise ParameterError(f"time_s must be 1-D, got shape {t.shape}")
        if t.size and not np.all(np.isfinite(t)):
            raise ParameterError("time_s must be finite")
        if t.size > 1 and np.any(np.diff(t) <= 0):
            i = int(np.argmax(np.diff(t) <= 0))
            raise ParameterError(f"time_s must be strictly increasing; frame {i + 1} is at {t[i + 1]} s after {t[i]} s")
        cols = {}
        for name, values in self.columns.items():
            name = str(name)
            if not name or name == "time_s" or _BAD_NAME.search(name) or name != name.strip():
                raise ParameterError(f"column name {name!r} is not allowed; expected a non-empty name other than "
                                     "'time_s' without , [ ] # \" or line breaks")
            v = np.asarray(values, dtype=np.float64)
            if v.shape != t.shape:
                raise ParameterError(f"column {name!r} has shape {v.shape}; expected {t.shape} like time_s")
            v = v.copy()
            v.flags.writeable = False
            cols[name] = v
        missing = [n for n in cols if n not in self.units]
        if missing:
            raise ParameterError(f"no unit given for column(s) {', '.join(missing)}; use '1' for dimensionless")
        units = {n: str(self.units[n]) for n in cols}
        for n, u in units.items():
            if _BAD_NAME.search(u):
                raise ParameterError(f"unit {u!r} of column {n!r} must not contain , [ ] # \" or line breaks")
        t = t.copy()
        t.flags.writeable = False
        try:
            meta = json.loads(json.dumps(dict(self.meta)))
        except (TypeError, ValueError) as e:
            raise ParameterError(f"meta must be JSON-serialisable: {e}") from None
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "columns", cols)
        object.__setattr__(self, "units", units)
        object.__setattr__(self, "meta", meta)

    @property
    def names(self) -> list[str]:
        return list(self.columns)

    @property
    def frame_count(self) -> int:
        return int(self.time_s.size)

    def matrix(self, names=None) -> np.ndarray:
        """(F, K) float64 of the named columns (all by default), in that order."""
        names = self.names if names is None else list(names)
        unknown = [n for n in names if n not in self.columns]
        if unknown:
            raise ParameterError(f"no column(s) {', '.join(unknown)}; the table has {', '.join(self.names)}")
        if not names:
            return np.zeros((self.frame_count, 0))
        return np.stack([self.columns[n] for n in names], axis=1)


def arkit_columns(table: CurveTable) -> tuple[list[str], np.ndarray]:
    """The ARKit weight columns of `table`: (canonical names in table order, (F, K) weights 0..1).

    A column counts when its name is ``arkit_<name>`` (or a bare ``<name>``) with ``<name>`` one
    of the 52 canonical ARKit names; the prefixed spelling wins if both are there.
    """
    from winded.retarget import ARKIT_NAMES
    arkit = set(ARKIT_NAMES)
    chosen: dict[str, str] = {}
    for col in table.names:
        if col.startswith(ARKIT_PREFIX) and col[len(ARKIT_PREFIX):] in arkit:
            chosen[col[len(ARKIT_PREFIX):]] = col
    for col in table.names:
        if col in arkit and col not in chosen:
            chosen[col] = col
    order = {c: i for i, c in enumerate(table.names)}
    names = sorted(chosen, key=lambda n: order[chosen[n]])
    return names, table.matrix([chosen[n] for n in names])


def _full_meta(table: CurveTable) -> dict:
    meta = dict(table.meta)
    meta.setdefault("winded_version", _winded_version())
    return meta


# ---------------------------------------------------------------- CSV

def csv_bytes(table: CurveTable) -> bytes:
    """The winded-curves CSV file of `table` (UTF-8): header lines, then F comma-joined rows of
    '%.9g' numbers ('nan' for missing), vectorized (export/numfmt.py; byte for byte Python's)."""
    from winded.export.numfmt import format_g9

    names = table.names
    head = (f"# {FORMAT_NAME} {FORMAT_VERSION}\n"
            "# meta: " + json.dumps(_full_meta(table), separators=(",", ":"), allow_nan=False) + "\n"
            + ",".join(["time_s [s]"] + [f"{n} [{table.units[n]}]" for n in names]) + "\n").encode("utf-8")
    if not table.frame_count:
        return head
    m = np.empty((table.frame_count, len(names) + 1))  # rows as written: one copy of each column
    m[:, 0] = table.time_s
    for i, n in enumerate(names, 1):
        m[:, i] = table.columns[n]
    return format_g9(m, b",", b"\n", prefix=head)


def csv_text(table: CurveTable) -> str:
    return csv_bytes(table).decode("utf-8")


def write_csv(path, table: CurveTable) -> None:
    """Write `table` as winded-curves CSV (format 1), atomically."""
    atomic_write_bytes(path, csv_bytes(table))


def read_csv(path) -> CurveTable:
    """Read a winded-curves CSV written by `write_csv`; InputError names the line at fault."""
    from winded.textfile import read_text_file

    path = Path(path)
    lines = read_text_file(path, what="a winded-curves CSV").splitlines()
    meta: dict = {}
    version = None
    i = 0
    while i < len(lines) and lines[i].startswith("#"):
        body = lines[i][1:].strip()
        if body.startswith(FORMAT_NAME):
            try:
                version = int(body[len(FORMAT_NAME):].strip())
            except ValueError:
                raise InputError(f"{path}:{i + 1}: bad format line {lines[i]!r}; expected '# {FORMAT_NAME} {FORMAT_VERSION}'") from None
        elif body.startswith("meta:"):
            from winded.textfile import parse_json  # huge integers, deep nesting: one line too
            meta = parse_json(body[5:], where=str(path), line=i + 1, what="a meta line '# meta: {...}'")
            if not isinstance(meta, dict):
                raise InputError(f"{path}:{i + 1}: meta must be a JSON object")
        i += 1
    if version is None:
        raise InputError(f"{path}:1: missing '# {FORMAT_NAME} N' line; expected a winded-curves CSV")
    if version > FORMAT_VERSION:
        raise InputError(f"{path}:1: {FORMAT_NAME} format {version} is newer than this winded reads ({FORMAT_VERSION}); update winded")
    if i >= len(lines):
        raise InputError(f"{path}: no header row; expected 'time_s [s],name [unit],...'")
    header_line = i + 1
    names, units = [], {}
    for j, cell in enumerate(lines[i].split(",")):
        m = _HEADER_CELL.match(cell)
        if not m:
            raise InputError(f"{path}:{header_line}: column {j + 1} header {cell!r}; expected 'name [unit]'")
        names.append(m.group(1))
        units[m.group(1)] = m.group(2).strip()
    if names[0] != "time_s":
        raise InputError(f"{path}:{header_line}: first column is {names[0]!r}; expected 'time_s [s]'")
    if len(set(names)) != len(names):
        raise InputError(f"{path}:{header_line}: duplicate column names")
    rows = [ln for ln in lines[i + 1:] if ln.strip()]
    k = len(names)
    if rows:
        flat = ",".join(rows).split(",")
        if len(flat) != k * len(rows):
            for r, ln in enumerate(lines[i + 1:], start=header_line + 1):
                if ln.strip() and ln.count(",") != k - 1:
                    raise InputError(f"{path}:{r}: {ln.count(',') + 1} fields; expected {k} like the header")
        try:
            data = np.array(flat, dtype=np.float64).reshape(len(rows), k)
        except ValueError:
            for r, ln in enumerate(lines[i + 1:], start=header_line + 1):
                for j, c in enumerate(ln.split(",") if ln.strip() else []):
                    try:
                        float(c)
                    except ValueError:
                        raise InputError(f"{path}:{r}: field {names[j]!r} is {c!r}; expected a number") from None
            raise
    else:
        data = np.zeros((0, k))
    try:
        return CurveTable(time_s=data[:, 0], columns={n: data[:, j] for j, n in enumerate(names) if j > 0},
                          units={n: units[n] for n in names[1:]}, meta=meta)
    except ParameterError as e:
        raise InputError(f"{path}: {e}") from None


# ---------------------------------------------------------------- JSON



def json_bytes(table: CurveTable) -> bytes:
    """The winded-curves JSON file of `table` (ASCII: json.dumps escapes the rest): the
    header, then time_s and every column as an array of '%.9g' numbers (null for missing),
    formatted in one call (export/numfmt.py) with the keys written between the arrays."""
    from winded.export.numfmt import format_g9

    names = table.names
    head = {
        "format": FORMAT_NAME, "format_version": FORMAT_VERSION, "winded_version": _winded_version(),
        "frame_count": table.frame_count, "names": names,
        "units": {"time_s": "s", **table.units}, "meta": _full_meta(table),
    }
    prefix = json.dumps(head, indent=1, allow_nan=False)[:-2].encode("ascii")  # drop the closing "\n}"
    keys = [b'\n  ' + json.dumps(n).encode("ascii") + b": [" for n in names]
    heads = [b',\n "time_s": ['] + [(b',\n "columns": {' if i == 0 else b",") + k for i, k in enumerate(keys)]
    suffix = b"\n }\n}\n" if names else b',\n "columns": {\n }\n}\n'
    if table.frame_count == 0:
        return prefix + b"".join(h + b"]" for h in heads) + suffix
    m = np.empty((len(names) + 1, table.frame_count))  # a row per array: contiguous copies
    m[0] = table.time_s
    for i, n in enumerate(names, 1):
        m[i] = table.columns[n]
    return format_g9(m, b",", b"]", null=True, prefix=prefix, row_heads=heads, suffix=suffix)


def json_text(table: CurveTable) -> str:
    return json_bytes(table).decode("ascii")


def write_json(path, table: CurveTable) -> None:
    """Write `table` as winded-curves JSON (format 1), atomically."""
    atomic_write_bytes(path, json_bytes(table))


def _floats(path, field_name, values, n) -> np.ndarray:
    if not isinstance(values, list):
        raise InputError(f"{path}: field {field_name!r} must be a list of numbers")
    if len(values) != n:
        raise InputError(f"{path}: field {field_name!r} has {len(values)} values; expected {n} (frame_count)")
    try:
        return np.array([math.nan if x is None else x for x in values], dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{path}: field {field_name!r} holds a non-number; expected numbers or null") from None


def read_json(path) -> CurveTable:
    """Read a winded-curves JSON written by `write_json`; InputError names the field at fault."""
    from winded.textfile import read_json_file

    path = Path(path)
    doc = read_json_file(path, what="a winded-curves JSON file", format=FORMAT_NAME)
    version = doc.get("format_version")
    if not isinstance(version, int) or version < 1:
        raise InputError(f"{path}: field 'format_version' is {version!r}; expected an integer >= 1")
    if version > FORMAT_VERSION:
        raise InputError(f"{path}: {FORMAT_NAME} format {version} is newer than this winded reads ({FORMAT_VERSION}); update winded")
    for key, typ in (("names", list), ("units", dict), ("columns", dict), ("time_s", list)):
        if not isinstance(doc.get(key), typ):
            raise InputError(f"{path}: field {key!r} missing or not a {typ.__name__}")
    t = doc["time_s"]
    n = len(t)
    if "frame_count" in doc and doc["frame_count"] != n:
        raise InputError(f"{path}: field 'frame_count' is {doc['frame_count']!r} but time_s has {n} values")
    time_s = _floats(path, "time_s", t, n)
    cols = {}
    for name in doc["names"]:
        if name not in doc["columns"]:
            raise InputError(f"{path}: column {name!r} listed in 'names' is missing from 'columns'")
        if name not in doc["units"]:
            raise InputError(f"{path}: column {name!r} has no entry in 'units'")
        cols[name] = _floats(path, f"columns.{name}", doc["columns"][name], n)
    meta = doc.get("meta", {})
    if not isinstance(meta, dict):
        raise InputError(f"{path}: field 'meta' must be an object")
    try:
        return CurveTable(time_s=time_s, columns=cols, units={k: doc["units"][k] for k in cols}, meta=meta)
    except ParameterError as e:
        raise InputError(f"{path}: {e}") from None


def read_curves(path) -> CurveTable:
    """Read a curves file by its extension (.json or .csv)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".json":
        return read_json(path)
    if suffix == ".csv":
        return read_csv(path)
    raise InputError(f"{path}: unknown curves file type {suffix!r}; expected .json or .csv")
