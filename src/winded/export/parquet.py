"""Curves of many sessions (a crowd, a batch) as one Parquet file with a `member` column.

Written by `winded crowd --format parquet` (DIR/curves.parquet, member = crowd index), by
`winded batch --format parquet` (each item's OUT/<character>/<clip>.parquet, then all of them
in OUT/curves.parquet, member = the item's row of index.parquet, merged by `merge_parquet` one
item at a time) and by `winded animate --format parquet` (one session: member 0).

Format (winded-curves-parquet 1, docs/formats.md): one row per member and frame; columns
`member` (int32, 0-based, as in crowd.csv), `time_s` (float64) and every curve column of the
members' CurveTables (float32, the same names as the CSV and JSON curves); the schema's
metadata holds ``winded`` = JSON {"format": "winded-curves-parquet", "format_version": 1,
"units": {...}, "members": [meta of each member's table]}.  zstd with byte-stream-split floats.

Curves are float32 (about 7 significant digits; the CSV has 9): blend-shape weights are float32
in every consumer (glTF, Unreal, Blender), and on a 3-member crowd of a 57 s clip float32 with
byte-stream-split takes 114 kB against 249 kB for float64 and 681 kB for the CSV files.

Written with pyarrow (the well-kept Parquet library; imported only when this format is asked
for: its import costs about 0.1 s).  Against the folder of per-member CSV files, a crowd's
curves take a fraction of the space (bench/crowd.py prints both) and load in one call,
e.g. ``pandas.read_parquet(path)`` or `read_parquet` here.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from winded.errors import InputError

FORMAT_NAME = "winded-curves-parquet"
FORMAT_VERSION = 1
SUFFIX = ".parquet"


def _schema(names, units: dict, members: list):
    import pyarrow as pa

    meta = {"format": FORMAT_NAME, "format_version": FORMAT_VERSION,
            "units": {"time_s": "s", **units}, "members": members}
    return pa.schema([("member", pa.int32()), ("time_s", pa.float64())] + [(n, pa.float32()) for n in names],
                     metadata={"winded": json.dumps(meta, separators=(",", ":"), allow_nan=False)})


_WRITE_OPTIONS = dict(compression="zstd", use_dictionary=["member"])


def write_parquet(path, tables) -> None:
    """Write CurveTables (one per member, the same column names) as one Parquet file, atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from winded.export.atomic import atomic_path

    tables = list(tables)
    if not tables:
        raise ValueError("no tables to write")
    names = tables[0].names
    for i, t in enumerate(tables):
        if t.names != names:
            raise ValueError(f"member {i} has other columns than member 0")
    counts = [t.frame_count for t in tables]
    member = np.repeat(np.arange(len(tables), dtype=np.int32), counts)
    arrays = [pa.array(member), pa.array(np.concatenate([t.time_s for t in tables]))]
    arrays += [pa.array(np.concatenate([t.columns[n] for t in tables]).astype(np.float32)) for n in names]
    schema = _schema(names, tables[0].units, [t.meta for t in tables])
    table = pa.Table.from_arrays(arrays, schema=schema)
    with atomic_path(path) as tmp:
        pq.write_table(table, str(tmp), **_WRITE_OPTIONS, use_byte_stream_split=["time_s", *names])


def merge_parquet(path, sources, extra_meta=None) -> None:
    """One file of the members of `sources` (files of `write_parquet`, the same columns), in
    order and numbered again from 0, atomically; one source in memory at a time (a batch's
    items can outgrow the memory together).  extra_meta: a dict per source, added to the
    metadata of its members (a batch item's character and clip)."""
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    from winded.export.atomic import atomic_path

    sources = [Path(s) for s in sources]
    if not sources:
        raise ValueError("no files to merge")
    metas = [_file_meta(s) for s in sources]
    first = pq.read_schema(str(sources[0]))
    names = [n for n in first.names if n not in ("member", "time_s")]
    extra = list(extra_meta) if extra_meta is not None else [{}] * len(sources)
    members = [{**m, **x} for meta, x in zip(metas, extra) for m in meta["members"]]
    schema = _schema(names, {n: metas[0]["units"][n] for n in names}, members)
    base = 0
    with atomic_path(path) as tmp:
        with pq.ParquetWriter(str(tmp), schema, **_WRITE_OPTIONS,
                              use_byte_stream_split=["time_s", *names]) as writer:
            for src, meta in zip(sources, metas):
                t = pq.read_table(str(src))
                if [n for n in t.column_names if n not in ("member", "time_s")] != names:
                    raise ValueError(f"{src} has other columns than {sources[0]}")
                member = pc.add(t.column("member"), pa.scalar(base, pa.int32()))
                writer.write_table(pa.Table.from_arrays([member] + [t.column(n) for n in ["time_s", *names]],
                                                        schema=schema))
                base += len(meta["members"])


def _file_meta(path: Path) -> dict:
    """The winded metadata of a Parquet file, checked (one clear line when it is not winded's)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        raw = (pq.read_schema(str(path)).metadata or {}).get(b"winded")
    except (OSError, pa.ArrowException) as e:  # ArrowInvalid: not Parquet at all
        raise InputError(f"{path}: not a readable Parquet file ({e}); expected a {FORMAT_NAME} file") from None
    try:
        meta = json.loads(raw) if raw else None
    except (ValueError, RecursionError):  # not JSON, a 5000-digit integer, deep nesting
        meta = None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME:
        raise InputError(f"{path}: no '{FORMAT_NAME}' metadata; expected a file written by winded "
                         "(animate, crowd or batch --format parquet)")
    if meta.get("format_version", 0) > FORMAT_VERSION:
        raise InputError(f"{path}: {FORMAT_NAME} format {meta['format_version']} is newer than this winded reads "
                         f"({FORMAT_VERSION}); update winded")
    return meta


def read_parquet(path) -> list:
    """The members' CurveTables of a file written by `write_parquet`, in member order."""
    import pyarrow.parquet as pq

    from winded.export.curves import CurveTable

    path = Path(path)
    meta = _file_meta(path)
    try:
        table = pq.read_table(str(path))
    except OSError as e:
        raise InputError(f"{path}: not a readable Parquet file ({e}); expected a {FORMAT_NAME} file") from None
    cols = {n: table.column(n).to_numpy().astype(np.float64) if n != "member" else table.column(n).to_numpy()
            for n in table.column_names}
    member = cols.pop("member")
    time_s = cols.pop("time_s")
    units = meta["units"]
    out = []
    for i, m in enumerate(meta["members"]):
        sel = member == i
        out.append(CurveTable(time_s=time_s[sel], columns={n: v[sel] for n, v in cols.items()},
                              units={n: units[n] for n in cols}, meta=m))
    return out
