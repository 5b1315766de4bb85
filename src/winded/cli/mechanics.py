"""`winded mechanics CLIP.bvh -o OUT.csv`: per-frame segment energies, mechanical power and work.

Writes a winded-curves CSV (format in winded.export.curves: `# winded-curves 1`, a `# meta:`
line, then `time_s [s],potential_j [J],...`) atomically, and prints a summary.  `--demo`
runs on the built-in procedural workout instead of a file.
"""
from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from winded.cli import options as o

R = "Reading motion"
M = "Mechanics"


def mechanics_table(mech, motion, body):
    """The CurveTable written by the command: energies summed over segments, power, work."""
    from winded.export.curves import CurveTable

    cols = {
        "potential_j": mech.potential_total_j,
        "kinetic_translational_j": mech.kinetic_translational_total_j,
        "kinetic_rotational_j": mech.kinetic_rotational_total_j,
        "power_w": mech.power_w,
        "power_w_per_kg": mech.power_w_per_kg,
        "work_j": mech.work_j,
    }
    units = {"potential_j": "J", "kinetic_translational_j": "J", "kinetic_rotational_j": "J",
             "power_w": "W", "power_w_per_kg": "W/kg", "work_j": "J"}
    for region, values in mech.power_w_by_region.items():
        cols[f"power_{region}_w"] = values
        units[f"power_{region}_w"] = "W"
    meta = {
        "source": str(motion.source), "method": mech.method, "cutoff_hz": mech.info.get("cutoff_hz"),
        "window_s": mech.window_s, "fps": motion.fps, "body_mass_kg": body.body_mass_kg,
        "displaced_mass_kg": body.total_mass_kg, "sex": body.sex, "trunk": body.trunk,
        "segments": list(body.segment_names),
        "unit": motion.info.get("unit"), "standing_height_m": motion.info.get("standing_height_m"),
        "skipped_frames": motion.info.get("skipped_frames"),
        "repaired_frames": mech.info.get("repaired_frames", []),
        "warnings": list(motion.info.get("warnings", [])),
    }
    return CurveTable(time_s=mech.time_s, columns=cols, units=units, meta=meta)


def summary_lines(mech, motion) -> list[str]:
    info = motion.info
    h = info.get("standing_height_m")
    lines = [
        f"clip      {motion.source}",
        f"duration  {motion.duration_s:.2f} s, {motion.n_frames} frames at {motion.fps:.4g} fps ({info.get('fps_source', 'given')})",
        f"unit      {info.get('unit', 'm')} ({info.get('unit_source', 'given')}), skipped frames {info.get('skipped_frames', 0)}",
        f"height    {h:.3f} m" + (f" (scaled x{info['height_scale']:.3f})" if "height_scale" in info else "") if h else "height    unknown",
        f"method    {mech.method}, cut-off {mech.info.get('cutoff_hz')} Hz, work window {mech.window_s:g} s"
        + (f", {len(mech.info['repaired_frames'])} glitch frame(s) repaired" if mech.info.get("repaired_frames") else ""),
        f"power     mean {mech.power_w.mean():.1f} W ({mech.power_w_per_kg.mean():.2f} W/kg), "
        f"peak {mech.power_w.max():.1f} W ({mech.power_w_per_kg.max():.2f} W/kg)",
        f"work      total {float((mech.power_w * mech.dt_s).sum()):.0f} J, "
        f"peak over {mech.window_s:g} s {mech.work_j.max():.1f} J",
    ]
    return lines


def register(app: typer.Typer) -> None:
    @app.command("mechanics")
    def mechanics_cmd(
        clip: Annotated[Optional[Path], typer.Argument(help="Motion clip: BVH, FBX, glTF/GLB, VRM or VRMA (omit with --demo).")] = None,
        output: Annotated[Path, typer.Option("-o", "--output", help="CSV file to write (winded-curves format).")] = Path("mechanics.csv"),
        demo: Annotated[bool, typer.Option("--demo", help="Use the built-in procedural workout instead of a clip.")] = False,
        mass: o.Mass = None, sex: o.Sex = None, height: o.Height = None,
        load_left: o.LoadLeft = None, load_right: o.LoadRight = None, load_back: o.LoadBack = None,
        method: Annotated[str, typer.Option("--method", help="segments (default), com, upper_lower, within_segment, between_segments.", rich_help_panel=M)] = "segments",
        cutoff_hz: Annotated[float, typer.Option("--cutoff-hz", help="Low-pass cut-off before differentiation, Hz.", rich_help_panel=M)] = 6.0,
        window_s: Annotated[float, typer.Option("--window-s", help="Trailing window of the work column, s.", rich_help_panel=M)] = 1.0,
        trunk: Annotated[str, typer.Option("--trunk", help="whole (one trunk segment) or split (upper/middle/lower).", rich_help_panel=M)] = "whole",
        unit: Annotated[Optional[str], typer.Option("--unit", help="BVH length unit: cmu, cm, m, inch, mm or metres per unit (default: detected).", rich_help_panel=R)] = None,
        fps: Annotated[Optional[float], typer.Option("--fps", help="Override the BVH header's frame rate (with --demo: the generated rate, default 30).", rich_help_panel=R)] = None,
        skip_frames: Annotated[Optional[str], typer.Option("--skip-frames", help="Frames to drop at the start, or 'auto' (default: detect a T-pose).", rich_help_panel=R)] = "auto",
        bone_map: Annotated[Optional[Path], typer.Option("--bone-map", help="JSON {canonical bone: name in the file}.", rich_help_panel=R)] = None,
        take: o.Take = None,
        sample_fps: o.SampleFps = None,
        quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No summary.")] = False,
    ):
        """Segment energies, mechanical power (W, W/kg) and work of a clip, per frame, as CSV."""
        from winded.body import Loads, build_body
        from winded.cli.common import bone_map_option, skip_option, unit_option
        from winded.errors import InputError, ParameterError, check_range
        from winded.export.curves import write_csv
        from winded.humanoid import map_humanoid
        from winded.mechanics import METHODS, compute_mechanics

        # validate every option before the long work
        mass_kg = check_range("--mass", 70.0 if mass is None else mass, 20, 300, unit="kg")
        sex_v = "unspecified" if sex is None else sex
        if sex_v not in ("female", "male", "unspecified"):
            raise ParameterError(f"--sex must be female, male or unspecified, got {sex_v!r}")
        if height is not None:
            check_range("--height", height, 1.0, 2.5, unit="m")
        loads = Loads(load_left or 0.0, load_right or 0.0, load_back or 0.0)
        if output.suffix.lower() != ".csv":
            raise ParameterError(f"-o {output}: expected a .csv file name")
        if output.is_dir():
            raise ParameterError(f"-o {output}: is a folder; expected a .csv file name")
        if demo == (clip is not None):
            raise ParameterError("give either a BVH clip or --demo")
        if method not in METHODS:
            raise ParameterError(f"--method must be one of {', '.join(METHODS)}, got {method!r}")
        if trunk not in ("whole", "split"):
            raise ParameterError(f"--trunk must be whole or split, got {trunk!r}")
        check_range("--cutoff-hz", cutoff_hz, 0.5, 50, unit="Hz")
        check_range("--window-s", window_s, 0.05, 600, unit="s")
        bmap = bone_map_option(bone_map)

        if demo:
            from winded.motion.synth import workout

            motion = workout(fps=30.0 if fps is None else fps,
                             height_m=1.75 if height is None else height)
        else:
            from winded.motion.load import load_motion
            from winded.motion.scene import check_sample_fps

            if not clip.is_file():
                raise InputError(f"{clip}: no such clip file")
            motion = load_motion(clip, unit=unit_option(unit), fps=fps, skip_frames=skip_option(skip_frames),
                                 take=take, sample_fps=check_sample_fps(sample_fps))
            if height is not None:
                standing = motion.info.get("standing_height_m")
                if not standing:
                    raise InputError(f"{clip}: cannot measure the skeleton's standing height to rescale it to --height")
                motion = motion.scaled(height / float(standing))
                motion.info["standing_height_m"] = float(height)
        hmap = map_humanoid(motion.skeleton, bone_map=bmap, source=str(motion.source))
        body = build_body(motion, hmap, mass_kg=mass_kg, sex=sex_v, loads=loads, trunk=trunk)
        mech = compute_mechanics(motion, body, method=method, cutoff_hz=cutoff_hz, window_s=window_s)
        write_csv(output, mechanics_table(mech, motion, body))
        if not quiet:
            for line in summary_lines(mech, motion):
                typer.echo(line)
            typer.echo(f"wrote     {output}")
