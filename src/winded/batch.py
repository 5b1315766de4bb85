"""Batches: a motion library x a cast of characters, one result per (clip, character), run on Dask.

Public surface:
- `find_clips(paths) -> list[BatchClip]`: BVH files, folders searched recursively, or manifest
  CSVs (`clip,loop,rest_s,name`; paths relative to the manifest).
- `read_cast(path, base) -> list[BatchCharacter]` (CSV rows or TOML `[[character]]` tables of
  character fields, or `file = ...` naming a character file); `crowd_cast(base, spec)`.
- `plan_batch(clips, cast, out, config, force=False) -> BatchPlan`: every item with its input
  hash; the items whose outputs exist with the same hash are done already (restartable).
- `run_batch(plan, *, scheduler=None, n_workers=None, progress=None) -> list[dict]`: runs the
  items left on a Dask cluster (a local one sized to the machine by default, or an existing
  scheduler's address) and returns one index row per item; `write_index(out, rows)` writes
  `index.parquet` and `index.csv`.
- `run_crowd_on_cluster(...)`: `winded crowd --scheduler`: a crowd split across workers.

How the work is cut (docs/batch.md): one task is one clip with up to `CHARACTERS_PER_TASK`
characters; the task reads and maps the clip once per worker process (`_prepared`, a small
cache) and runs its characters through `winded.crowd.animate_crowd` (mechanics once per distinct
body, physiology and expression vectorized over the characters), so each item equals its own
`winded.pipeline.animate` run (tests/test_batch.py).  Workers write their items' files
themselves (a shared file system, as on a render farm) and send back only the index rows.

Restart: each item's files are written atomically, then a marker `<clip>.item.json` holding the
input hash and the index row; an item counts as done only when its marker has the same hash and
every file it names exists, so a worker killed half-way leaves the item to be redone.

Why Dask: it is the scheduler studios already run (dask.distributed), retries the tasks of a
worker that died, and its local cluster needs no setup; winded adds only the cutting of tasks.
"""
from __future__ import annotations

import csv
import hashlib
import json
import os
import re
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Sequence

from winded.character import FLAT_KEYS, Character, load_character, normalize_keys
from winded.errors import InputError, ParameterError, WindedError

CHARACTERS_PER_TASK = 8
"""Characters per task: enough that a task's seconds of pipeline work dwarf Dask's ~1 ms per
task of scheduling, few enough that a 2-worker machine stays busy on a small cast."""
CLIP_SUFFIXES = (".bvh",)
MANIFEST_COLUMNS = ("clip", "loop", "rest_s", "name")
MARKER_SUFFIX = ".item.json"
INDEX_FORMAT = "winded-batch-index 1"


@dataclass(frozen=True)
class BatchClip:
    """One clip of the library: a BVH file, looped, then rest; `name` is its output stem."""

    path: Path
    loop: int = 1
    rest_s: float = 0.0
    name: str = ""


@dataclass(frozen=True)
class BatchCharacter:
    """One member of the cast: `name` is its output folder."""

    name: str
    character: Character


@dataclass(frozen=True)
class BatchConfig:
    """What every item shares: formats, frame rate, reading options, head, mechanics options."""

    formats: tuple = ("csv", "json")
    fps: float | None = None
    read: object = None  # winded.pipeline.ReadOptions
    head_path: Path | None = None
    method: str = "segments"
    cutoff_hz: float = 6.0
    livelink_fps: int = 60


@dataclass(frozen=True)
class BatchItem:
    clip: BatchClip
    member: BatchCharacter
    input_hash: str
    outputs: tuple  # relative paths under the batch folder


@dataclass
class BatchPlan:
    out: Path
    config: BatchConfig
    todo: list = field(default_factory=list)   # BatchItem
    done: list = field(default_factory=list)   # index rows of items already done (same hash)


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


def _int_field(text: str, where: str, what: str, lo: int, hi: int) -> int:
    try:
        v = int(text)
    except ValueError:
        raise InputError(f"{where}: {what} must be a whole number, got {text!r}") from None
    if not lo <= v <= hi:
        raise InputError(f"{where}: {what} must be from {lo} to {hi}, got {v}")
    return v


def _float_field(text: str, where: str, what: str, lo: float, hi: float) -> float:
    try:
        v = float(text)
    except ValueError:
        raise InputError(f"{where}: {what} must be a number, got {text!r}") from None
    if not lo <= v <= hi:  # also refuses NaN
        raise InputError(f"{where}: {what} must be from {lo:g} to {hi:g}, got {text!r}")
    return v


def read_manifest(path: Path) -> list[BatchClip]:
    """A CSV with a header naming `clip` and optionally `loop`, `rest_s`, `name`; relative clip
    paths are taken from the manifest's folder."""
    from winded.textfile import read_text_file

    path = Path(path)
    text = read_text_file(path, what="batch manifest (CSV: clip,loop,rest_s,name)")
    rows = list(csv.reader(text.splitlines()))
    if not rows or "clip" not in [c.strip() for c in rows[0]]:
        raise InputError(f"{path}:1: expected a header naming the column 'clip' (and optionally loop, rest_s, name)")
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
        loop = _int_field(rec.get("loop") or "1", where, "loop", 1, 10000)
        rest = _float_field(rec.get("rest_s") or "0", where, "rest_s", 0.0, 24 * 3600.0)
        clips.append(BatchClip(clip_path, loop, rest, rec.get("name") or ""))
    if not clips:
        raise InputError(f"{path}: no clips listed")
    return clips


def find_clips(paths: Sequence[Path], *, loop: int = 1, rest_s: float = 0.0) -> list[BatchClip]:
    """Clips from files, folders (searched recursively for .bvh) and manifest CSVs; output names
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


# ---------------------------------------------------------------- plan

def _file_digest(path: Path, cache: dict) -> str:
    key = str(path)
    if key not in cache:
        h = hashlib.sha256()
        try:
            with open(path, "rb") as f:
                for block in iter(lambda: f.read(1 << 20), b""):
                    h.update(block)
        except OSError as e:
            raise InputError(f"{path}: cannot read ({e.strerror})") from None
        cache[key] = h.hexdigest()
    return cache[key]


def _config_view(config: BatchConfig) -> dict:
    read = config.read
    return {"formats": list(config.formats), "fps": config.fps, "method": config.method,
            "cutoff_hz": config.cutoff_hz, "livelink_fps": config.livelink_fps,
            "read": None if read is None else {"unit": read.unit, "fps": read.fps,
                                               "skip_frames": read.skip_frames, "bone_map": read.bone_map},
            "head": str(config.head_path) if config.head_path else None}


def item_hash(clip: BatchClip, member: BatchCharacter, config: BatchConfig, digests: dict) -> str:
    """sha256 of everything an item's result depends on: the clip's bytes, loop and rest, the
    character's fields (and its face model's bytes), the shared options and winded's version."""
    from winded import __version__

    flat = member.character.to_flat()
    engine_digest = None if flat["engine"] == "rules" else _file_digest(Path(flat["engine"]), digests)
    doc = {"clip": _file_digest(clip.path, digests), "loop": clip.loop, "rest_s": clip.rest_s,
           "character": flat, "engine_file": engine_digest, "config": _config_view(config),
           "winded": __version__}
    if config.head_path is not None and Path(config.head_path).is_file():
        doc["head_file"] = _file_digest(Path(config.head_path), digests)
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()


def _outputs(clip: BatchClip, member: BatchCharacter, config: BatchConfig) -> tuple:
    from winded.export import EXPORTERS

    return tuple(f"{member.name}/{clip.name}{EXPORTERS[f].suffix}" for f in config.formats)


def marker_path(out: Path, clip: BatchClip, member: BatchCharacter) -> Path:
    return Path(out) / member.name / f"{clip.name}{MARKER_SUFFIX}"


def _read_marker(path: Path):
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) and doc.get("format") == INDEX_FORMAT else None


def plan_batch(clips: Sequence[BatchClip], cast: Sequence[BatchCharacter], out: Path, config: BatchConfig,
               *, force: bool = False) -> BatchPlan:
    """Every (clip, character) item with its hash; those already done with the same hash (and
    every output present) are kept as done unless `force`."""
    from winded.export import EXPORTERS

    bad = [f for f in config.formats if f not in EXPORTERS]
    if bad or not config.formats:
        raise ParameterError(f"--format: unknown format(s) {', '.join(bad) or '(none)'}; expected some of {', '.join(EXPORTERS)}")
    if not cast:
        raise ParameterError("a batch needs at least one character")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a folder; -o needs a folder")
    plan = BatchPlan(out=out, config=config)
    digests: dict = {}
    for member in cast:
        for clip in clips:
            h = item_hash(clip, member, config, digests)
            outputs = _outputs(clip, member, config)
            marker = _read_marker(marker_path(out, clip, member)) if not force else None
            if (marker is not None and marker.get("input_hash") == h
                    and all((out / p).is_file() for p in outputs)):
                plan.done.append(dict(marker["row"], status="skipped"))
            else:
                plan.todo.append(BatchItem(clip, member, h, outputs))
    return plan


# ---------------------------------------------------------------- the work (runs on workers)

_PREPARED: dict = {}
_PREPARED_MAX = 8


def _prepared(clip: BatchClip, read):
    """The clip read and mapped once per worker process (a few clips kept, least recent dropped)."""
    from winded.pipeline import ClipSpec, ReadOptions, prepare

    st = clip.path.stat()
    key = (str(clip.path), st.st_size, st.st_mtime_ns, clip.loop, clip.rest_s, repr(read))
    if key in _PREPARED:
        _PREPARED[key] = _PREPARED.pop(key)  # most recent last
        return _PREPARED[key]
    prep = prepare([ClipSpec(path=clip.path, loop=clip.loop, rest_after_s=clip.rest_s)], read=read or ReadOptions())
    _PREPARED[key] = prep
    while len(_PREPARED) > _PREPARED_MAX:
        _PREPARED.pop(next(iter(_PREPARED)))
    return prep


def _row(item: BatchItem, status: str, *, session=None, error: str = "", elapsed_s: float = 0.0) -> dict:
    from winded import __version__
    from winded.expression import COMPONENTS

    c = item.member.character
    p = c.person
    row = {"character": item.member.name, "clip": item.clip.name, "clip_path": str(item.clip.path),
           "loop": item.clip.loop, "rest_s": item.clip.rest_s, "status": status, "error": error,
           "age": p.age_years, "sex": p.sex, "height_m": p.height_m, "mass_kg": p.mass_kg,
           "training_level": p.training_level, "heart_model": c.heart_model, "engine": c.engine, "seed": c.seed,
           "load_left_kg": c.loads.left_hand_kg, "load_right_kg": c.loads.right_hand_kg, "load_back_kg": c.loads.back_kg}
    for name, v in zip(COMPONENTS, c.expressiveness):
        row[f"expressiveness_{name}"] = float(v)
    nan = float("nan")
    sm = session.summary() if session is not None else None
    row.update(duration_s=sm["duration_s"] if sm else nan, peak_hr_bpm=sm["peak_hr_bpm"] if sm else nan,
               peak_nhr=sm["peak_nhr"] if sm else nan, peak_epoc_ml_kg=sm["peak_epoc_ml_kg"] if sm else nan)
    for k, name in enumerate(COMPONENTS):
        row[f"mean_{name}"] = float(session.expression.components[:, k].mean()) if sm else nan
    row.update(puffs=sm["puffs"] if sm else -1, gulps=sm["gulps"] if sm else -1,
               outputs=";".join(item.outputs) if status == "done" else "",
               winded_version=__version__, input_hash=item.input_hash, elapsed_s=float(elapsed_s))
    return row


def _head(config: BatchConfig):
    if config.head_path is None:
        return None
    from winded.export.heads import load_head

    return load_head(config.head_path)


def run_task(items: Sequence[BatchItem], out: str, config: BatchConfig) -> list[dict]:
    """One task: items of one clip.  Writes each item's files and marker; returns index rows.
    Expected errors (a bad clip) fail the task's items with the one-line message."""
    from winded.crowd import animate_crowd
    from winded.export import EXPORTERS
    from winded.export.atomic import atomic_write_text

    out = Path(out)
    t0 = time.perf_counter()
    try:
        prep = _prepared(items[0].clip, config.read)
        crowd = animate_crowd(prep, [it.member.character for it in items], fps=config.fps,
                              method=config.method, cutoff_hz=config.cutoff_hz)
        head = _head(config) if "glb" in config.formats else None
    except WindedError as e:
        return [_row(it, "failed", error=str(e)) for it in items]
    rows = []
    per_item = (time.perf_counter() - t0) / len(items)
    for it, session in zip(items, crowd):
        t1 = time.perf_counter()
        try:
            for fmt, rel in zip(config.formats, it.outputs):
                EXPORTERS[fmt].write(session, out / rel, head=head, livelink_fps=config.livelink_fps)
        except WindedError as e:
            rows.append(_row(it, "failed", error=str(e)))
            continue
        row = _row(it, "done", session=session, elapsed_s=per_item + time.perf_counter() - t1)
        atomic_write_text(marker_path(out, it.clip, it.member),
                          json.dumps({"format": INDEX_FORMAT, "input_hash": it.input_hash, "row": row}, default=str))
        rows.append(row)
    return rows


def tasks_of(todo: Sequence[BatchItem], per_task: int = CHARACTERS_PER_TASK) -> list[list[BatchItem]]:
    """Items grouped by clip, up to `per_task` characters a task."""
    by_clip: dict = {}
    for it in todo:
        by_clip.setdefault(str(it.clip.path) + "\0" + it.clip.name, []).append(it)
    return [group[i:i + per_task] for group in by_clip.values() for i in range(0, len(group), per_task)]


# ---------------------------------------------------------------- the cluster

def _client(scheduler: str | None, n_workers: int | None):
    """A dask.distributed Client: on `scheduler` (tcp://HOST:PORT or a scheduler JSON file), or
    on a local cluster of worker processes (one per core, one thread each: the pipeline is numpy
    on small arrays, where threads would fight over the GIL)."""
    import logging

    from distributed import Client, LocalCluster

    logging.getLogger("distributed").setLevel(logging.ERROR)
    if scheduler:
        try:
            if scheduler.endswith(".json") and Path(scheduler).is_file():
                return Client(scheduler_file=scheduler, timeout="30s"), None
            return Client(scheduler, timeout="30s"), None
        except (OSError, TimeoutError, ValueError) as e:
            raise InputError(f"--scheduler {scheduler}: cannot connect ({e}); expected tcp://HOST:PORT of a running "
                             "`dask scheduler`") from None
    n = n_workers or max(1, os.cpu_count() or 1)
    if not 1 <= n <= 1024:
        raise ParameterError(f"--workers must be from 1 to 1024, got {n}")
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=logging.ERROR)
    return Client(cluster), cluster


def _peak_rss_mb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_on_cluster(task_fn, tasks: list, args: tuple, *, scheduler=None, n_workers=None, progress=None,
                   on_lost=None, worker_peak_rss_mb: dict | None = None) -> list:
    """Run `task_fn(task, *args)` for every task on a cluster; results (lists of rows) stream back
    as they finish.  A task whose workers died too often becomes `on_lost(task, message)`.
    `worker_peak_rss_mb`, if given, is filled with each worker's peak resident memory."""
    from distributed import as_completed
    from distributed.client import FutureCancelledError
    from distributed.scheduler import KilledWorker

    client, cluster = _client(scheduler, n_workers)
    rows: list = []
    try:
        futures = {client.submit(task_fn, t, *args, pure=False, retries=2): t for t in tasks}
        for k, fut in enumerate(as_completed(futures), 1):
            try:
                rows.extend(fut.result())
            except (KilledWorker, FutureCancelledError) as e:
                rows.extend(on_lost(futures[fut], f"worker lost: {type(e).__name__}"))
            if progress is not None:
                progress(f"task {k}/{len(tasks)}", k / len(tasks))
        if worker_peak_rss_mb is not None:
            worker_peak_rss_mb.update(client.run(_peak_rss_mb))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return rows


def run_batch(plan: BatchPlan, *, scheduler: str | None = None, n_workers: int | None = None,
              progress=None, per_task: int = CHARACTERS_PER_TASK) -> list[dict]:
    """Run the plan's items left to do; returns every item's index row (done, skipped, failed)."""
    tasks = tasks_of(plan.todo, per_task)
    rows = list(plan.done)
    if tasks:
        rows += run_on_cluster(run_task, tasks, (str(plan.out), plan.config), scheduler=scheduler,
                               n_workers=n_workers, progress=progress,
                               on_lost=lambda items, msg: [_row(it, "failed", error=msg) for it in items])
    order = {(it.member.name, it.clip.name): i for i, it in enumerate(plan.todo)}
    rows.sort(key=lambda r: (r["status"] != "skipped", order.get((r["character"], r["clip"]), -1), r["character"], r["clip"]))
    return rows


def write_index(out: Path, rows: list[dict]) -> list[Path]:
    """`index.parquet` (pyarrow) and `index.csv`, one row per item, atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from winded.export.atomic import atomic_path, atomic_write_text

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    table = pa.Table.from_pylist(rows)
    with atomic_path(out / "index.parquet") as tmp:
        pq.write_table(table, tmp)
    import io

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    atomic_write_text(out / "index.csv", buf.getvalue())
    return [out / "index.parquet", out / "index.csv"]


# ---------------------------------------------------------------- crowds on a cluster

def crowd_task(chunk: tuple, specs, fps, stage: str, formats, head_path, livelink_fps) -> list[dict]:
    """Members [start, start + n) of a crowd: animate them, write their files into `stage`."""
    from winded.crowd import animate_crowd
    from winded.export import write_all

    start, characters, offsets = chunk
    crowd = animate_crowd(specs, characters, fps=fps, offsets_s=offsets, first_index=start)
    head = _head(BatchConfig(head_path=head_path)) if "glb" in formats else None
    rows = crowd.summary_rows()
    for k, session in enumerate(crowd):
        if formats:  # none: the summary rows only (benchmarks)
            write_all(session, stage, formats, stem=f"character_{start + k:03d}", head=head, livelink_fps=livelink_fps)
        rows[k]["index"] = start + k
    return rows


def run_crowd_on_cluster(specs, characters, offsets, *, stage: Path, formats, fps=None, head_path=None,
                         livelink_fps=60, scheduler=None, n_workers=None, progress=None,
                         per_task: int | None = None, worker_peak_rss_mb: dict | None = None) -> list[dict]:
    """`winded crowd --scheduler`: the crowd's members cut into tasks of `per_task`; each member is
    computed exactly as in a local run (members of `animate_crowd` do not depend on each other).
    Default `per_task`: about 8 tasks, at most 256 members each (a task's mechanics is shared only
    within it, so fewer, larger tasks repeat less of it)."""
    per_task = per_task or max(1, min(256, -(-len(characters) // 8)))
    chunks = [(i, list(characters[i:i + per_task]), list(offsets[i:i + per_task]))
              for i in range(0, len(characters), per_task)]

    def lost(chunk, msg):
        raise WindedError(f"crowd members {chunk[0]}-{chunk[0] + len(chunk[1]) - 1}: {msg}")

    rows = run_on_cluster(crowd_task, chunks, (specs, fps, str(stage), list(formats), head_path, livelink_fps),
                          scheduler=scheduler, n_workers=n_workers, progress=progress, on_lost=lost,
                          worker_peak_rss_mb=worker_peak_rss_mb)
    return sorted(rows, key=lambda r: r["index"])
