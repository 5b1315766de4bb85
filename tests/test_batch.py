"""winded batch: a library of shared clips x a cast, on a real Dask scheduler with two worker
processes on loopback; a worker killed mid-batch; outputs equal to local `animate` runs; a rerun
does nothing; bad inputs are one-line errors; crowds split across workers equal a local run."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import MOCAP

CLIPS = [MOCAP / "cmu_iclone" / "002_01.bvh", MOCAP / "cmu_iclone" / "002_03.bvh",
         MOCAP / "cmu_iclone" / "007_12.bvh", MOCAP / "cmu_max" / "131_01.bvh"]
CAST_CSV = "name,age,sex,mass,training_level,load_back\nada,25,female,58,8,0\nbob,52,male,92,2,0\ncy,35,,70,5,6\n"


def winded(*args, timeout=600, **kw):
    return subprocess.run([sys.executable, "-m", "winded", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, **kw)


def wait_for(cond, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(0.2)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


@pytest.fixture
def cluster(tmp_path):
    """A real `dask scheduler` and two `dask worker` processes (no nanny: a killed worker stays dead)."""
    sched_file = tmp_path / "scheduler.json"
    procs = []
    common = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                                   "--port", "0", "--no-dashboard", "--scheduler-file", str(sched_file)], **common))
    wait_for(lambda: sched_file.is_file() and sched_file.stat().st_size > 0, 120, "the scheduler file")
    workers = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", "--scheduler-file",
                                 str(sched_file), "--nthreads", "1", "--no-nanny", "--no-dashboard",
                                 "--host", "127.0.0.1"], **common) for _ in range(2)]
    procs += workers
    from distributed import Client

    with Client(scheduler_file=str(sched_file), timeout="60s") as c:
        c.wait_for_workers(2, timeout=180)
    try:
        yield sched_file, workers
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)


def local_csv(clip: Path, character, path: Path) -> Path:
    from winded.export import EXPORTERS
    from winded.pipeline import ClipSpec, animate

    EXPORTERS["csv"].write(animate([ClipSpec(path=clip)], character), path)
    return path


def assert_same_curves(a: Path, b: Path):
    from winded.export.curves import read_csv

    ta, tb = read_csv(a), read_csv(b)
    assert list(ta.columns) == list(tb.columns)
    np.testing.assert_allclose(ta.time_s, tb.time_s, atol=1e-9)
    for name in ta.columns:
        np.testing.assert_allclose(ta.columns[name], tb.columns[name], rtol=1e-6, atol=1e-6, err_msg=name)


def test_batch_on_a_real_cluster_survives_a_killed_worker_and_reruns_nothing(tmp_path, cluster):
    sched_file, workers = cluster
    cast = tmp_path / "cast.csv"
    cast.write_text(CAST_CSV)
    out = tmp_path / "out"
    n_items = len(CLIPS) * 3
    proc = subprocess.Popen([sys.executable, "-m", "winded", "batch", *map(str, CLIPS), "--cast", str(cast),
                             "-o", str(out), "--scheduler", str(sched_file), "--per-task", "1"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        markers = lambda: list(out.glob("*/*.item.json")) if out.is_dir() else []  # noqa: E731
        wait_for(lambda: len(markers()) >= 1 or proc.poll() is not None, 600, "the first finished item")
        done_at_kill = len(markers())
        assert proc.poll() is None and done_at_kill < n_items, "the batch ended before a worker could be killed"
        os.killpg(workers[0].pid, signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=900)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr
    assert "Traceback" not in stderr
    assert f"{n_items} items done" in stdout

    import pyarrow.parquet as pq

    index = pq.read_table(out / "index.parquet").to_pylist()
    assert len(index) == n_items and {r["status"] for r in index} == {"done"}
    assert all(len(r["input_hash"]) == 64 for r in index) and len({r["input_hash"] for r in index}) == n_items
    from winded.batch import read_cast
    from winded.character import Character

    cast_members = {m.name: m.character for m in read_cast(cast, Character())}
    for row in index:
        batch_csv = out / row["character"] / f"{row['clip']}.csv"
        assert row["outputs"].split(";") == [f"{row['character']}/{row['clip']}.csv", f"{row['character']}/{row['clip']}.json"]
        clip = Path(row["clip_path"])
        assert_same_curves(batch_csv, local_csv(clip, cast_members[row["character"]], tmp_path / "local.csv"))
    # peaks in the index are the items' own
    bob = [r for r in index if r["character"] == "bob"]
    ada = [r for r in index if r["character"] == "ada"]
    assert np.mean([r["peak_hr_bpm"] for r in bob]) > np.mean([r["peak_hr_bpm"] for r in ada])  # untrained vs trained

    stamps = {p: p.stat().st_mtime_ns for p in out.glob("*/*.csv")}
    again = winded("batch", *CLIPS, "--cast", cast, "-o", out, "--scheduler", sched_file)
    assert again.returncode == 0, again.stderr
    assert f"0 items done, {n_items} skipped" in again.stdout
    assert {p: p.stat().st_mtime_ns for p in out.glob("*/*.csv")} == stamps


def test_an_interrupted_item_is_redone_and_changed_inputs_rerun(tmp_path):
    from winded.batch import BatchConfig, find_clips, marker_path, plan_batch, read_cast
    from winded.character import Character

    cast = tmp_path / "cast.csv"
    cast.write_text(CAST_CSV)
    members = read_cast(cast, Character())
    clips = find_clips(CLIPS[:2])
    out = tmp_path / "out"
    plan = plan_batch(clips, members, out, BatchConfig())
    assert len(plan.todo) == 6 and not plan.done
    # an item whose marker was written but one of whose files is gone (a worker killed between
    # writes is the other way round: files without a marker) is not done
    it = plan.todo[0]
    for rel in it.outputs:
        (out / rel).parent.mkdir(parents=True, exist_ok=True)
        (out / rel).write_text("x")
    m = marker_path(out, it.clip, it.member)
    m.write_text(json.dumps({"format": "winded-batch-index 1", "input_hash": it.input_hash, "row": {"character": it.member.name}}))
    assert len(plan_batch(clips, members, out, BatchConfig()).todo) == 5
    (out / it.outputs[0]).unlink()
    assert len(plan_batch(clips, members, out, BatchConfig()).todo) == 6
    (out / it.outputs[0]).write_text("x")
    assert len(plan_batch(clips, members, out, BatchConfig(), force=True).todo) == 6
    # another character value or another format changes the hash
    heavier = read_cast(cast, Character.from_flat({"mass": 71.0}))
    assert {i.input_hash for i in plan_batch(clips, heavier, out, BatchConfig()).todo} != {i.input_hash for i in plan.todo}
    assert len(plan_batch(clips, members, out, BatchConfig(formats=("csv",))).todo) == 6


def test_local_cluster_batch_reports_a_bad_clip_and_goes_on(tmp_path):
    bad = tmp_path / "lib" / "broken.bvh"
    bad.parent.mkdir()
    bad.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n")
    (tmp_path / "lib" / "sub").mkdir()
    (tmp_path / "lib" / "sub" / "walk.bvh").write_bytes(CLIPS[0].read_bytes())
    manifest = tmp_path / "manifest.csv"
    manifest.write_text(f"clip,loop,rest_s,name\n{CLIPS[1]},3,5,jog3\n")
    out = tmp_path / "out"
    r = winded("batch", tmp_path / "lib", manifest, "--count", "2", "--vary", "training_level=0:10", "-o", out,
               "--workers", "1", "--format", "csv,parquet")
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("winded: error: 2 of 6 items failed") and "broken" in last and "index.csv" in last
    import csv

    rows = list(csv.DictReader((out / "index.csv").open()))
    status = {(x["character"], x["clip"]): x["status"] for x in rows}
    assert status == {(c, n): ("failed" if n == "broken" else "done")
                      for c in ("character_000", "character_001") for n in ("broken", "sub_walk", "jog3")}
    assert all(x["error"] for x in rows if x["status"] == "failed")
    jog = [x for x in rows if x["clip"] == "jog3"][0]
    assert jog["loop"] == "3" and float(jog["rest_s"]) == 5.0
    assert float(jog["duration_s"]) > 5.0 + 3 * 1.0   # three loops of the 1.4 s jog and 5 s of rest
    assert (out / "character_000" / "sub_walk.csv").is_file()
    assert not list(out.rglob("broken.csv"))
    # --format parquet: each item's curves, and every item that has curves in OUT/curves.parquet
    # (one file, a member column), read back equal to the item's CSV (float32 there, 9 digits here)
    from winded.export.curves import read_csv
    from winded.export.parquet import read_parquet

    members = read_parquet(out / "curves.parquet")
    done = [(i, x) for i, x in enumerate(rows) if x["status"] == "done"]
    assert len(members) == len(done) == 4
    for t, (i, x) in zip(members, done):
        assert t.meta["batch"] == {"character": x["character"], "clip": x["clip"], "index_row": i}
        for source in (out / x["character"] / f"{x['clip']}.csv",):
            c = read_csv(source)
            assert t.names == c.names and t.frame_count == c.frame_count
            np.testing.assert_allclose(t.matrix(), c.matrix(), rtol=1.2e-7, atol=1e-30)
            np.testing.assert_allclose(t.time_s, c.time_s, rtol=5e-9)  # the CSV: 9 digits
        own = read_parquet(out / x["character"] / f"{x['clip']}.parquet")
        assert len(own) == 1 and np.array_equal(own[0].matrix(), t.matrix())
    assert members[0].columns["nhr"].max() != members[1].columns["nhr"].max()


@pytest.mark.parametrize("args, message", [
    (["--cast", "{tmp}/cast.csv", "--count", "3"], "exactly one of --cast FILE or --count N"),
    (["--cast", "{tmp}/nope.csv"], "nope.csv"),
    (["--cast", "{tmp}/badcol.csv"], "badcol.csv:1: unknown column(s) weight"),
    (["--cast", "{tmp}/badval.csv"], "badval.csv:2: age must be a number, got 'old'"),
    (["--cast", "{tmp}/cast.toml"], "cast.toml: character 1"),
    (["--count", "2", "--format", "csv,wav"], "unknown format(s) wav"),
    (["--count", "2", "--scheduler", "tcp://127.0.0.1:9"], "--scheduler tcp://127.0.0.1:9: cannot connect"),
])
def test_bad_batch_inputs_are_one_line_errors(tmp_path, args, message):
    (tmp_path / "cast.csv").write_text(CAST_CSV)
    (tmp_path / "badcol.csv").write_text("name,weight\na,80\n")
    (tmp_path / "badval.csv").write_text("name,age\na,old\n")
    (tmp_path / "cast.toml").write_text('[[character]]\nname = "a"\nage = "35"\n')
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    r = winded("batch", CLIPS[1], *args, "-o", tmp_path / "out", timeout=300)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) >= 1 and "Traceback" not in r.stderr
    assert lines[-1].startswith("winded: error:") and message in lines[-1], lines[-1]
    assert not (tmp_path / "out").exists()


def test_cast_files_read_every_way(tmp_path):
    from winded.batch import read_cast
    from winded.character import Character, save_character

    save_character(Character.from_flat({"age": 61.0, "mass": 80.0}), tmp_path / "gran.toml")
    (tmp_path / "cast.toml").write_text('[[character]]\nname = "x"\ntraining-level = 9\n'
                                        '[[character]]\nfile = "gran.toml"\nseed = 4\n'
                                        '[[character]]\nname = "x"\nexpressiveness = [1.2, 1, 1, 0.5]\n')
    members = read_cast(tmp_path / "cast.toml", Character.from_flat({"mass": 65.0}))
    assert [m.name for m in members] == ["x", "gran", "x_2"]
    assert members[0].character.person.training_level == 9 and members[0].character.person.mass_kg == 65
    assert members[1].character.person.age_years == 61 and members[1].character.seed == 4
    assert members[2].character.expressiveness == (1.2, 1.0, 1.0, 0.5)
    (tmp_path / "c.csv").write_text("name,expressiveness,sex\n,1.5,female\nz,1;1;0.5;2,\n")
    a, b = read_cast(tmp_path / "c.csv", Character())
    assert a.name == "character_000" and a.character.expressiveness == (1.5,) * 4 and a.character.person.sex == "female"
    assert b.character.expressiveness == (1.0, 1.0, 0.5, 2.0)


def test_crowd_split_across_workers_equals_the_local_crowd(tmp_path):
    args = ["crowd", CLIPS[1], "--loop", "4", "--count", "5", "--vary", "training_level=0:10", "--vary",
            "mass=55:95", "--offset-max", "2", "--crowd-seed", "3", "--format", "csv", "-q"]
    local = winded(*args, "-o", tmp_path / "local")
    assert local.returncode == 0, local.stderr
    split = winded(*args, "-o", tmp_path / "split", "--workers", "2")
    assert split.returncode == 0, split.stderr
    names = sorted(p.name for p in (tmp_path / "local").iterdir())
    assert names == sorted(p.name for p in (tmp_path / "split").iterdir()) and len(names) == 6
    for n in names:
        assert (tmp_path / "local" / n).read_bytes() == (tmp_path / "split" / n).read_bytes(), n
