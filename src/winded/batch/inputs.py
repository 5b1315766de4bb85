"""Batch inputs: clips (files, folders searched recursively, manifest CSVs) and casts (CSV or TOML
lists of characters, or a crowd spec).  Every error names the file, line and field."""
from __future__ import annotations

import csv
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Sequence

from winded.character import FLAT_KEYS, Character, load_character, normalize_keys
from winded.errors import InputError, ParameterError

from winded.motion.load import MOTION_SUFFIXES as CLIP_SUFFIXES  # BVH, FBX, glTF/GLB, VRM, VRMA

MANIFEST_COLUMNS = ("clip", "loop", "rest_s", "name", "take")


@dataclass(frozen=True)
class BatchClip:
    """One clip of the library: a motion file, looped, then rest; `name` is its output stem, `take`
    the file's animation (FBX stack, glTF animation; None: the only one)."""

    path: Path
    loop: int = 1
    rest_s: float = 0.0
    name: str = ""
    take: str | None = None


@dataclass(frozen=True)
class BatchCharacter:
    """One member of the cast: `name` is its output folder."""

    name: str
    character: Character


# ---------------------------------------------------------------- inputs

_SAFE = re.compile(r"[^A-Za-z0-9._-]+")


def _safe_name(text: str) -> str:
    name = _SAFE.sub("_", text).strip("._") or "item"
    return name[:120]


def _unique(names: list[str]) -> list[str]:
    seen: dict = {}
    out = []
    for n in names:
        k = n.lower()
        seen[k] = seen.get(k, 0) + 1
        out.append(n if seen[k] == 1 else f"{n}_{seen[k]}")
    return out


def _number_field(text: str, where: str, what: str, lo: float, hi: float, kind=float):
    """`kind(text)` within [lo, hi] (NaN refused), or InputError naming the place and field."""
    try:
        v = kind(text)
    except ValueError:
        raise InputError(f"{where}: {what} must be {'a whole number' if kind is int else 'a number'}, got {text!r}") from None
    if not lo <= v <= hi:
        raise InputError(f"{where}: {what} must be from {lo:g} to {hi:g}, got {text!r}")
    return v


def read_manifest(path: Path) -> list[BatchClip]:
    """A CSV with a header naming `clip` and optionally `loop`, `rest_s`, `name`, `take` (the
    animation of an FBX/glTF clip); relative clip paths are taken from the manifest's folder."""
    from winded.textfile import read_text_file

    path = Path(path)
    text = read_text_file(path, what="batch manifest (CSV: clip,loop,rest_s,name)")
    rows = list(csv.reader(text.splitlines()))
    if not rows or "clip" not in [c.strip() for c in rows[0]]:
        raise InputError(f"{path}:1: expected a header naming the column 'clip' (and optionally loop, rest_s, name, take)")
    header = [c.strip() for c in rows[0]]
    unknown = [c for c in header if c not in MANIFEST_COLUMNS]
    if unknown:
        raise InputError(f"{path}:1: unknown column(s) {', '.join(unknown)}; expected some of {', '.join(MANIFEST_COLUMNS)}")
    clips = []
    for lineno, row in enumerate(rows[1:], 2):
        if not row or not any(c.strip() for c in row) or row[0].lstrip().startswith("#"):
            continue
        if len(row) != len(header):
            raise InputError(f"{path}:{lineno}: {len(row)} fields, expected {len(header)} ({','.join(header)})")
        rec = dict(zip(header, (c.strip() for c in row)))
        where = f"{path}:{lineno}"
        clip_path = Path(rec["clip"])
        if not clip_path.is_absolute():
            clip_path = path.parent / clip_path
        if not clip_path.is_file():
            raise InputError(f"{where}: clip {rec['clip']!r} not found (looked at {clip_path})")
        loop = _number_field(rec.get("loop") or "1", where, "loop", 1, 10000, kind=int)
        rest = _number_field(rec.get("rest_s") or "0", where, "rest_s", 0.0, 24 * 3600.0)
        clips.append(BatchClip(clip_path, loop, rest, rec.get("name") or "", rec.get("take") or None))
    if not clips:
        raise InputError(f"{path}: no clips listed")
    return clips


def find_clips(paths: Sequence[Path], *, loop: int = 1, rest_s: float = 0.0) -> list[BatchClip]:
    """Clips from files, folders (searched recursively for motion files) and manifest CSVs; output names
    are the file stems (folder-relative paths joined by '_' when stems repeat), made unique."""
    clips: list[BatchClip] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(q for q in p.rglob("*") if q.suffix.lower() in CLIP_SUFFIXES and q.is_file())
            if not found:
                raise InputError(f"{p}: no {'/'.join(CLIP_SUFFIXES)} clips in this folder or below")
            clips += [BatchClip(q, loop, rest_s, "_".join(q.relative_to(p).with_suffix("").parts)) for q in found]
        elif p.suffix.lower() == ".csv":
            clips += read_manifest(p)
        elif p.is_file():
            if p.suffix.lower() not in CLIP_SUFFIXES:
                raise InputError(f"{p}: not a clip ({'/'.join(CLIP_SUFFIXES)}) or a manifest (.csv)")
            clips.append(BatchClip(p, loop, rest_s, ""))
        else:
            raise InputError(f"{p}: no such clip, folder or manifest")
    if not clips:
        raise ParameterError("a batch needs at least one clip")
    names = _unique([_safe_name(c.name or c.path.stem) for c in clips])
    return [replace(c, name=n) for c, n in zip(clips, names)]


def _cast_member(values: dict, base: Character, where: str, index: int, folder: Path) -> BatchCharacter:
    values = normalize_keys(values, where)
    name = values.pop("name", None)
    file = values.pop("file", None)
    if name is not None and not isinstance(name, str):
        raise InputError(f"{where}: name must be text, got {name!r}")
    char_base = base
    if file is not None:
        if not isinstance(file, str) or not file:
            raise InputError(f"{where}: file must name a character file, got {file!r}")
        fp = Path(file)
        char_base = load_character(fp if fp.is_absolute() else folder / fp, base=base)
        name = name or fp.stem
    character = Character.from_flat(values, base=char_base, source=where)
    return BatchCharacter(_safe_name(name or f"character_{index:03d}"), character)


def _csv_value(key: str, text: str, where: str):
    text = text.strip()
    if text == "":
        return None
    if key in ("name", "file", "sex", "heart_model", "engine"):
        return text
    if key == "expressiveness":
        parts = re.split(r"[;\s]+", text)
        try:
            return [float(x) for x in parts] if len(parts) == 4 else float(text)
        except ValueError:
            raise InputError(f"{where}: expressiveness must be 4 numbers separated by ';', got {text!r}") from None
    try:
        v = float(text)
    except ValueError:
        raise InputError(f"{where}: {key} must be a number, got {text!r}") from None
    return int(v) if key == "seed" and v.is_integer() else v


def read_cast(path: Path, base: Character) -> list[BatchCharacter]:
    """The cast: a CSV (header of character fields, plus optional `name` and `file`) or a TOML
    file of `[[character]]` tables with the same keys.  Names are made unique."""
    from winded.textfile import read_text_file, read_toml_file

    path = Path(path)
    allowed = set(FLAT_KEYS) | {"name", "file"}
    members = []
    if path.suffix.lower() == ".toml":
        doc = read_toml_file(path, what="cast (TOML: [[character]] tables of character fields)")
        tables = doc.get("character") if isinstance(doc, dict) else None
        if not isinstance(tables, list) or not tables or not all(isinstance(t, dict) for t in tables):
            raise InputError(f"{path}: expected one or more [[character]] tables of character fields")
        for i, t in enumerate(tables):
            members.append(_cast_member(dict(t), base, f"{path}: character {i + 1}", i, path.parent))
    elif path.suffix.lower() == ".csv":
        text = read_text_file(path, what="cast (CSV: a header of character fields)")
        rows = list(csv.reader(text.splitlines()))
        if not rows:
            raise InputError(f"{path}: empty; expected a header of character fields (name, age, sex, mass, ...)")
        header = [c.strip().replace("-", "_") for c in rows[0]]
        unknown = [c for c in header if c not in allowed]
        if unknown:
            raise InputError(f"{path}:1: unknown column(s) {', '.join(unknown)}; expected some of {', '.join(sorted(allowed))}")
        for lineno, row in enumerate(rows[1:], 2):
            if not row or not any(c.strip() for c in row) or row[0].lstrip().startswith("#"):
                continue
            where = f"{path}:{lineno}"
            if len(row) != len(header):
                raise InputError(f"{where}: {len(row)} fields, expected {len(header)} ({','.join(header)})")
            values = {k: _csv_value(k, v, where) for k, v in zip(header, row)}
            if isinstance(values.get("expressiveness"), float):
                values["expressiveness"] = [values["expressiveness"]] * 4
            members.append(_cast_member({k: v for k, v in values.items() if v is not None}, base, where,
                                        len(members), path.parent))
    else:
        raise InputError(f"{path}: a cast is a .csv or .toml file")
    if not members:
        raise InputError(f"{path}: no characters listed")
    names = _unique([m.name for m in members])
    return [replace(m, name=n) for m, n in zip(members, names)]


def crowd_cast(base: Character, spec) -> list[BatchCharacter]:
    """A cast drawn as `winded crowd` draws its members (`winded.crowd.CrowdSpec`)."""
    from winded.crowd import sample_characters

    return [BatchCharacter(f"character_{i:03d}", c) for i, c in enumerate(sample_characters(base, spec))]
