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
  `index.parquet` and `index.csv`; `merge_item_parquets(out, rows)` (with --format parquet) all
  items' curves in `curves.parquet`.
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

from winded.batch.inputs import BatchCharacter, BatchClip, crowd_cast, find_clips, read_cast, read_manifest
from winded.batch.work import (CHARACTERS_PER_TASK, BatchConfig, BatchItem, BatchPlan, item_hash, marker_path,
                               merge_item_parquets, plan_batch, run_batch, run_crowd_on_cluster, run_on_cluster,
                               run_task, write_index)

__all__ = ["BatchCharacter", "BatchClip", "BatchConfig", "BatchItem", "BatchPlan", "CHARACTERS_PER_TASK",
           "crowd_cast", "find_clips", "item_hash", "marker_path", "merge_item_parquets", "plan_batch", "read_cast", "read_manifest",
           "run_batch", "run_crowd_on_cluster", "run_on_cluster", "run_task", "write_index"]
