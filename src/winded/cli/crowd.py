"""`winded crowd [CLIP.bvh ...] --count N --vary FIELD=LO:HI ... -o DIR`: a crowd doing one session.

Every member gets the chosen formats as DIR/character_000.<suffix> ..., except `parquet`: the
curves of all members in one file, DIR/curves.parquet, with a `member` column
(winded.export.parquet).  DIR/crowd.csv holds one row per member (its parameters and summary
figures).  All options are checked
before any work starts, so a bad option writes nothing.
"""
from __future__ import annotations

from pathlib import Path
from typing import Annotated, List, Optional

import typer

from winded.cli import options as o

C = "Crowd"
R = "Reading motion"
OUT = "Output"


def write_crowd_csv(path: Path, rows: list[dict]) -> None:
    import csv
    import io

    from winded.export.atomic import atomic_write_text

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    atomic_write_text(path, buf.getvalue())


def register(app: typer.Typer) -> None:
    @app.command("crowd")
    @o.with_character
    def crowd_cmd(
        clips: Annotated[Optional[List[Path]], typer.Argument(help="Motion clips (BVH, FBX, glTF/GLB, VRM, VRMA) chained into one session (default: the built-in workout).")] = None,
        output: Annotated[Path, typer.Option("-o", "--output", help="Folder for character_NNN.* files and crowd.csv.", rich_help_panel=OUT)] = Path("crowd_out"),
        count: Annotated[int, typer.Option("--count", "-n", help="Number of characters.", rich_help_panel=C)] = 10,
        vary: Annotated[Optional[List[str]], typer.Option("--vary", help="FIELD=LO:HI drawn uniformly per character (repeatable): age, mass, height, training_level, expressiveness (one scale of all four), mouth_stretch, mouth_open, eye_squint, brows, load_left, load_right, load_back.", rich_help_panel=C)] = None,
        sex_mix: Annotated[Optional[str], typer.Option("--sex-mix", help="Shares of each sex, e.g. female=0.5,male=0.5 (default: the base's sex for all).", rich_help_panel=C)] = None,
        offset_max: Annotated[float, typer.Option("--offset-max", help="Start offsets drawn from [0, S] s into the session (0: all in lock-step).", rich_help_panel=C)] = 0.0,
        crowd_seed: Annotated[int, typer.Option("--crowd-seed", help="Seed of the crowd's draws (same seed, same crowd).", rich_help_panel=C)] = 0,
        formats: Annotated[Optional[str], typer.Option("--format", help="Comma list of: csv,json,glb,livelink,blender,plot per member, parquet for all members in one file (default csv,json).", rich_help_panel=OUT)] = "csv,json",
        loop: Annotated[Optional[List[int]], typer.Option("--loop", help="Times to play each clip (once for all, or once per clip).", rich_help_panel=R)] = None,
        rest: Annotated[Optional[List[float]], typer.Option("--rest", help="Seconds of rest after each clip (once for all, or once per clip).", rich_help_panel=R)] = None,
        fps: Annotated[Optional[float], typer.Option("--fps", help="Output frame rate, Hz (default: the first clip's; 30 for the workout).", rich_help_panel=OUT)] = None,
        head: Annotated[Optional[Path], typer.Option("--head", help="Head for glb output (GLB/glTF or OBJ folder).", rich_help_panel=OUT)] = None,
        scheduler: Annotated[Optional[str], typer.Option("--scheduler", help="Split the crowd across a running Dask cluster (tcp://HOST:8786 or a scheduler JSON file); results equal a local run.", rich_help_panel=C)] = None,
        workers: Annotated[Optional[int], typer.Option("--workers", help="Split the crowd across N local worker processes (a local Dask cluster).", rich_help_panel=C)] = None,
        take: o.Take = None,
        sample_fps: o.SampleFps = None,
        quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress or summary.")] = False,
        char: Character = None,
    ):
        """Animate a crowd: N characters drawn around the base character doing one session."""
        from winded.cli.common import clip_specs, parse_sex_mix, parse_vary, progress_sink, stderr, workout_specs
        from winded.crowd import CrowdSpec, animate_crowd, sample_characters, sample_offsets
        from winded.errors import InputError, ParameterError
        from winded.export import EXPORTERS, write_all
        from winded.export.atomic import atomic_folder

        # every check before any work, so a bad option writes nothing
        fmts = [f.strip() for f in (formats or "csv,json").split(",") if f.strip()]
        bad = [f for f in fmts if f not in EXPORTERS]
        if bad or not fmts:
            raise ParameterError(f"--format: unknown format(s) {', '.join(bad) or '(none)'}; expected some of "
                                 f"{', '.join(EXPORTERS)}")
        parquet = "parquet" in fmts
        fmts = [f for f in fmts if f != "parquet"]
        if output.exists() and not output.is_dir():
            raise InputError(f"{output}: exists and is not a folder; -o needs a folder")
        spec = CrowdSpec(count=count, ranges=parse_vary(vary), sex_mix=parse_sex_mix(sex_mix), seed=crowd_seed,
                         offset_max_s=offset_max)
        characters = sample_characters(char, spec)
        offsets = sample_offsets(spec)
        from winded.motion.scene import check_sample_fps
        from winded.pipeline import ReadOptions
        read = ReadOptions(sample_fps=check_sample_fps(sample_fps))
        if clips:
            specs = clip_specs(clips, loop, rest, take)
        else:
            fps = 30.0 if fps is None else fps
            specs = workout_specs(char, fps)
        head_model = None
        if head is not None:
            from winded.export.heads import load_head
            head_model = load_head(head)
        if scheduler or workers:  # members cut into tasks on a Dask cluster; each computed as locally
            from winded.batch import run_crowd_on_cluster

            with progress_sink(not quiet) as progress:
                with atomic_folder(output) as stage:
                    rows = run_crowd_on_cluster(specs, characters, offsets, stage=stage, formats=fmts, fps=fps,
                                                head_path=head, scheduler=scheduler, n_workers=workers,
                                                progress=progress, read=read)
                    write_crowd_csv(stage / "crowd.csv", rows)
            if not quiet:
                stderr.print(f"crowd of {len(rows)} computed on the cluster; wrote {len(rows) * len(fmts)} character "
                             f"files and {output / 'crowd.csv'}")
            return
        with progress_sink(not quiet) as progress:
            crowd = animate_crowd(specs, characters, fps=fps, offsets_s=offsets, read=read, progress=progress)
            rows = crowd.summary_rows()
            staged = []
            with atomic_folder(output) as stage:  # every file of the crowd, or none
                for i, session in enumerate(crowd):
                    if fmts:
                        progress(f"writing character {i + 1}/{len(crowd)}", i / len(crowd))
                        staged += write_all(session, stage, fmts, stem=f"character_{i:03d}", head=head_model)
                if parquet:
                    from winded.export.parquet import write_parquet

                    progress("writing curves.parquet", 1.0)
                    write_parquet(stage / "curves.parquet", [s.table() for s in crowd])
                    staged.append(stage / "curves.parquet")
                write_crowd_csv(stage / "crowd.csv", rows)
            written = [output / p.name for p in staged]
        if not quiet:
            import numpy as np

            peak = np.array([r["peak_nhr"] for r in rows])
            stderr.print(f"crowd of {len(crowd)} ({crowd.info['bodies']} distinct bodies), "
                         f"{crowd[0].duration_s:.1f} s each; peak NHR {peak.min():.2f}-{peak.max():.2f} "
                         f"(mean {peak.mean():.2f}); {sum(r['puffs'] for r in rows)} puffs, "
                         f"{sum(r['gulps'] for r in rows)} gulps")
            if not spec.ranges and not spec.sex_mix:
                stderr.print(f"every member has the same body and person as the base character (only the event "
                             f"seeds{' and start offsets' if offset_max > 0 else ''} differ); --vary FIELD=LO:HI "
                             "and --sex-mix draw different ones")
            stderr.print(f"wrote {len(written)} files and {output / 'crowd.csv'}")
