"""Batch work: items and their input hashes (`plan_batch`), the task run on a worker (`run_task`),
the cluster (`run_on_cluster`, `run_batch`), the index (`write_index`) and crowds split across a
cluster (`run_crowd_on_cluster`).  See `winded.batch`."""
from __future__ import annotations

import csv
import hashlib
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from winded.batch.inputs import BatchCharacter, BatchClip
from winded.errors import InputError, ParameterError, WindedError

CHARACTERS_PER_TASK = 8
"""Characters per task: enough that a task's seconds of pipeline work dwarf Dask's ~1 ms per
task of scheduling, few enough that a 2-worker machine stays busy on a small cast."""
MARKER_SUFFIX = ".item.json"
INDEX_FORMAT = "winded-batch-index 1"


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
                                               "skip_frames": read.skip_frames, "bone_map": read.bone_map,
                                               "take": read.take, "sample_fps": read.sample_fps},
            "head": str(config.head_path) if config.head_path else None}


def item_hash(clip: BatchClip, member: BatchCharacter, config: BatchConfig, digests: dict) -> str:
    """sha256 of everything an item's result depends on: the clip's bytes, loop and rest, the
    character's fields (and its face model's bytes), the shared options and winded's version."""
    from winded import __version__

    flat = member.character.to_flat()
    engine_digest = None if flat["engine"] == "rules" else _file_digest(Path(flat["engine"]), digests)
    doc = {"clip": _file_digest(clip.path, digests), "loop": clip.loop, "rest_s": clip.rest_s, "take": clip.take,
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
    prep = prepare([ClipSpec(path=clip.path, loop=clip.loop, rest_after_s=clip.rest_s, take=clip.take)],
                   read=read or ReadOptions())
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
    import dask

    # A heartbeat that misses its deadline on a saturated machine is logged by the workers as an
    # ERROR with two tracebacks, then retried and recovered (seen in bench/batch.py at load 18):
    # longer comm deadlines, and worker logs only when critical, since winded itself reports every
    # item that fails (index.csv, the exit status) and Dask retries the tasks of dead workers.
    dask.config.set({"distributed.comm.timeouts.connect": "120s", "distributed.comm.timeouts.tcp": "120s"})
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=logging.CRITICAL)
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

def merge_item_parquets(out: Path, rows: list[dict]) -> Path | None:
    """OUT/curves.parquet: the curves of every item that has them (done now or before: its own
    `<character>/<clip>.parquet`), in index order; each member's metadata names its character,
    clip and `index_row` (its row of index.parquet; a failed item has no member)."""
    from winded.export.parquet import merge_parquet

    out = Path(out)
    files, extra = [], []
    for i, r in enumerate(rows):
        for f in (r["outputs"] or "").split(";") if r["status"] in ("done", "skipped") else ():
            if f.endswith(".parquet"):
                files.append(out / f)
                extra.append({"batch": {"character": r["character"], "clip": r["clip"], "index_row": i}})
    if not files:
        return None
    merge_parquet(out / "curves.parquet", files, extra)
    return out / "curves.parquet"


def crowd_task(chunk: tuple, specs, fps, stage: str, formats, head_path, livelink_fps, read=None) -> list[dict]:
    """Members [start, start + n) of a crowd: animate them, write their files into `stage`."""
    from winded.crowd import animate_crowd
    from winded.export import write_all

    start, characters, offsets = chunk
    crowd = animate_crowd(specs, characters, fps=fps, offsets_s=offsets, read=read, first_index=start)
    head = _head(BatchConfig(head_path=head_path)) if "glb" in formats else None
    rows = crowd.summary_rows()
    for k, session in enumerate(crowd):
        if formats:  # none: the summary rows only (benchmarks)
            write_all(session, stage, formats, stem=f"character_{start + k:03d}", head=head, livelink_fps=livelink_fps)
        rows[k]["index"] = start + k
    return rows


def run_crowd_on_cluster(specs, characters, offsets, *, stage: Path, formats, fps=None, head_path=None,
                         livelink_fps=60, scheduler=None, n_workers=None, progress=None,
                         per_task: int | None = None, worker_peak_rss_mb: dict | None = None,
                         read=None) -> list[dict]:
    """`winded crowd --scheduler`: the crowd's members cut into tasks of `per_task`; each member is
    computed exactly as in a local run (members of `animate_crowd` do not depend on each other).
    Default `per_task`: about 8 tasks, at most 256 members each (a task's mechanics is shared only
    within it, so fewer, larger tasks repeat less of it)."""
    per_task = per_task or max(1, min(256, -(-len(characters) // 8)))
    chunks = [(i, list(characters[i:i + per_task]), list(offsets[i:i + per_task]))
              for i in range(0, len(characters), per_task)]

    def lost(chunk, msg):
        raise WindedError(f"crowd members {chunk[0]}-{chunk[0] + len(chunk[1]) - 1}: {msg}")

    rows = run_on_cluster(crowd_task, chunks, (specs, fps, str(stage), list(formats), head_path, livelink_fps, read),
                          scheduler=scheduler, n_workers=n_workers, progress=progress, on_lost=lost,
                          worker_peak_rss_mb=worker_peak_rss_mb)
    return sorted(rows, key=lambda r: r["index"])
