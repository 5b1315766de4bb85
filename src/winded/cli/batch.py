"""`winded batch CLIPS... (--cast CAST | --count N [--vary ...]) -o OUT`: a motion library x a cast,
one result per (clip, character) as OUT/<character>/<clip>.<ext>, and OUT/index.parquet + .csv.

Runs on Dask: a local cluster sized to the machine, or `--scheduler tcp://HOST:8786`.  Every check
runs before any work; a rerun skips the items already done with the same inputs (`--force`
redoes them); items that fail are listed in the index and counted in the exit status.
"""
from __future__ import annotations

from pathlib import Path
from typing import Annotated, List, Optional

import typer

from winded.cli import options as o

B = "Batch"
OUT = "Output"


def register(app: typer.Typer) -> None:
    @app.command("batch")
    @o.with_character
    def batch_cmd(
        clips: Annotated[List[Path], typer.Argument(help="BVH clips, folders (searched recursively) or manifest CSVs (clip,loop,rest_s,name).")],
        output: Annotated[Path, typer.Option("-o", "--output", help="Folder of the results: OUT/<character>/<clip>.<ext> and OUT/index.parquet/.csv.", rich_help_panel=OUT)] = Path("batch_out"),
        cast: Annotated[Optional[Path], typer.Option("--cast", help="The characters: a CSV (header of character fields, optional name and file columns) or a TOML of [[character]] tables.", rich_help_panel=B)] = None,
        count: Annotated[Optional[int], typer.Option("--count", "-n", help="Instead of --cast: N characters drawn around the base character, as `winded crowd` draws them.", rich_help_panel=B)] = None,
        vary: Annotated[Optional[List[str]], typer.Option("--vary", help="With --count: FIELD=LO:HI drawn per character (as in `winded crowd`).", rich_help_panel=B)] = None,
        sex_mix: Annotated[Optional[str], typer.Option("--sex-mix", help="With --count: shares of each sex, e.g. female=0.5,male=0.5.", rich_help_panel=B)] = None,
        crowd_seed: Annotated[int, typer.Option("--crowd-seed", help="With --count: seed of the draws.", rich_help_panel=B)] = 0,
        loop: Annotated[int, typer.Option("--loop", help="Times to play each clip not listed in a manifest.", rich_help_panel=B)] = 1,
        rest: Annotated[float, typer.Option("--rest", help="Seconds of rest after each clip not listed in a manifest.", rich_help_panel=B)] = 0.0,
        scheduler: Annotated[Optional[str], typer.Option("--scheduler", help="Address of a running Dask scheduler (tcp://HOST:8786) or its scheduler JSON file; default: a local cluster.", rich_help_panel=B)] = None,
        workers: Annotated[Optional[int], typer.Option("--workers", help="Worker processes of the local cluster (default: one per core).", rich_help_panel=B)] = None,
        per_task: Annotated[int, typer.Option("--per-task", help="Characters per task (one clip each): larger tasks share more work, smaller ones spread better.", rich_help_panel=B)] = 8,
        force: Annotated[bool, typer.Option("--force", help="Redo items whose outputs exist with the same inputs.", rich_help_panel=B)] = False,
        formats: Annotated[Optional[str], typer.Option("--format", help="Comma list of: csv,json,glb,livelink,blender,plot,parquet (default csv,json); parquet: each item's curves, and all items in OUT/curves.parquet (member = the item's row of the index).", rich_help_panel=OUT)] = "csv,json",
        fps: Annotated[Optional[float], typer.Option("--fps", help="Output frame rate, Hz (default: each clip's).", rich_help_panel=OUT)] = None,
        head: Annotated[Optional[Path], typer.Option("--head", help="Head for glb output (GLB/glTF or OBJ folder).", rich_help_panel=OUT)] = None,
        take: o.Take = None,
        sample_fps: o.SampleFps = None,
        quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress or summary.")] = False,
        char: Character = None,
    ):
        """Animate a motion library for a cast of characters, locally or on a Dask cluster."""
        from winded.batch import (BatchConfig, crowd_cast, find_clips, merge_item_parquets, plan_batch, read_cast,
                                  run_batch, write_index)
        from winded.cli.common import head_option, parse_sex_mix, parse_vary, progress_sink, stderr
        from winded.errors import ParameterError, WindedError
        from winded.motion.scene import check_sample_fps
        from winded.pipeline import ReadOptions

        if (cast is None) == (count is None):
            raise ParameterError("give the characters with exactly one of --cast FILE or --count N")
        if cast is None and count is not None:
            from winded.crowd import CrowdSpec
            members = crowd_cast(char, CrowdSpec(count=count, ranges=parse_vary(vary), sex_mix=parse_sex_mix(sex_mix),
                                                 seed=crowd_seed))
        else:
            if vary or sex_mix:
                raise ParameterError("--vary and --sex-mix go with --count, not with --cast")
            members = read_cast(cast, char)
        if not 1 <= per_task <= 10000:
            raise ParameterError(f"--per-task must be from 1 to 10000, got {per_task}")
        if not 1 <= loop <= 10000:
            raise ParameterError(f"--loop must be from 1 to 10000, got {loop}")
        found = find_clips(clips, loop=loop, rest_s=rest)
        head_option(head)  # a bad head fails here, not on every worker
        config = BatchConfig(formats=tuple(f.strip() for f in (formats or "").split(",") if f.strip()), fps=fps,
                             read=ReadOptions(take=take, sample_fps=check_sample_fps(sample_fps)), head_path=head)
        plan = plan_batch(found, members, output, config, force=force)
        n_items = len(plan.todo) + len(plan.done)
        if not quiet:
            stderr.print(f"batch: {len(found)} clips x {len(members)} characters = {n_items} items; "
                         f"{len(plan.done)} already done, {len(plan.todo)} to run")
        with progress_sink(not quiet) as progress:
            rows = run_batch(plan, scheduler=scheduler, n_workers=workers, progress=progress, per_task=per_task)
        written = write_index(output, rows)
        if "parquet" in config.formats and (merged := merge_item_parquets(output, rows)) is not None:
            written.append(merged)
        failed = [r for r in rows if r["status"] == "failed"]
        if not quiet:
            done = sum(r["status"] == "done" for r in rows)
            print(f"{done} items done, {len(plan.done)} skipped (same inputs), {len(failed)} failed; "
                  f"index: {written[0]} and {written[1]}" + (f"; curves of every item: {written[2]}" if len(written) > 2 else ""))
        if failed:
            first = failed[0]
            raise WindedError(f"{len(failed)} of {n_items} items failed (first: {first['character']}/{first['clip']}: "
                              f"{first['error']}); see {written[1]}")
