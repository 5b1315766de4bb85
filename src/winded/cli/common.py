"""Helpers shared by the commands that run the pipeline: progress rendering and summaries."""
from __future__ import annotations

import sys
from contextlib import contextmanager

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

stderr = Console(stderr=True)


@contextmanager
def progress_sink(enabled: bool = True):
    """Yield a `progress(stage, fraction)` callback rendered as a bar on stderr."""
    if not enabled or not sys.stderr.isatty():
        last = {"stage": ""}

        def quiet(stage: str, fraction: float) -> None:
            # a line per step: "reading a.bvh", "reading b.bvh", ... (the same clip twice in a row
            # too: its fraction differs); the closing "reading" after the last clip is not news
            if enabled and (stage, fraction) != last.get("key") and not last["stage"].startswith(stage + " "):
                last.update(stage=stage, key=(stage, fraction))
                stderr.print(f"[dim]{stage}[/dim]", soft_wrap=True)

        yield quiet
        return
    with Progress(TextColumn("{task.description}"), BarColumn(), TimeElapsedColumn(),
                  console=stderr, transient=True) as bar:
        task = bar.add_task("starting", total=1.0)

        def update(stage: str, fraction: float) -> None:
            bar.update(task, description=stage, completed=fraction)

        yield update


def print_summary(summary: dict, written=()) -> None:
    """The results, on stdout (progress and warnings go to stderr), one plain line each: never
    wrapped in the middle of a value when stdout is a file or a pipe."""
    s = summary
    print(
        f"session {s['duration_s']:.1f} s, {s['frames']} frames; mean power {s['mean_power_w_per_kg']:.2f} W/kg; "
        f"peak HR {s['peak_hr_bpm']:.0f} bpm (NHR {s['peak_nhr']:.2f}); peak EPOC {s['peak_epoc_ml_kg']:.1f} ml/kg; "
        f"energy {s['energy_kcal']:.1f} kcal; {s['puffs']} breath puffs, {s['gulps']} gulps")
    active = ", ".join(f"{k} {100 * v:.0f}%" for k, v in s["active_fraction"].items())
    print(f"time active (>0.1): {active}")
    for path in written:
        print(f"wrote {path}")


def clip_specs(clips, loop, rest):
    """ClipSpecs of the command line's clips with their --loop / --rest (once for all, or once per
    clip); missing files are refused before any work."""
    from winded.cli.animate import per_clip
    from winded.errors import InputError
    from winded.pipeline import ClipSpec

    for c in clips:
        if not c.is_file():
            raise InputError(f"{c}: no such clip file")
    loops = per_clip(loop, len(clips), "--loop", 1)
    rests = per_clip(rest, len(clips), "--rest", 0.0)
    return [ClipSpec(path=c, loop=n, rest_after_s=r) for c, n, r in zip(clips, loops, rests)]


def workout_specs(character, fps: float):
    """The built-in workout (winded.motion.synth) as the session, at the character's height if given."""
    from winded.motion.synth import workout
    from winded.pipeline import ClipSpec

    height = character.person.height_m if character.height_given else 1.75
    return [ClipSpec(motion=workout(fps=fps, height_m=height, seed=character.seed), label="built-in workout")]
