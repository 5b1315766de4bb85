"""`winded demo`: the main job on a built-in default, with no input files.

A procedurally animated skeleton (winded.motion.synth) stands, walks, runs, sprints and
recovers; the default character animates; every output format is written into a folder.
"""
from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from winded.cli import options as o


def register(app: typer.Typer) -> None:
    @app.command("demo")
    @o.with_character
    def demo_cmd(
        output: Annotated[Path, typer.Option("-o", "--output", help="Folder for every output format.")] = Path("demo_out"),
        fps: Annotated[float, typer.Option("--fps", help="Frame rate of the generated workout and of the output, Hz.")] = 30.0,
        formats: Annotated[Optional[str], typer.Option("--format", help="Comma list of: csv,json,glb,livelink,blender,plot (default: all).")] = None,
        head: Annotated[Optional[Path], typer.Option("--head", help="Your head (GLB/glTF or OBJ folder) instead of the built-in one.")] = None,
        key_tolerance: o.KeyTolerance = o.DEFAULT_TOLERANCE,
        quiet: Annotated[bool, typer.Option("--quiet", "-q")] = False,
        char: Character = None,
    ):
        """Run the built-in workout (stand, walk, run, sprint, recover) and write every output."""
        from winded.cli.common import run_session
        from winded.cli.common import workout_specs
        from winded.pipeline import HeartInputs, ReadOptions

        run_session(workout_specs(char, fps), char, output=output, formats=formats, fps=fps, head_path=head,
                    heart=HeartInputs(), read=ReadOptions(), method="segments", cutoff_hz=6.0,
                    plot=None, quiet=quiet, key_tolerance=key_tolerance)
