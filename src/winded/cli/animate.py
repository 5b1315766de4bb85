"""`winded animate CLIP.bvh [...] -o OUT`: the main job, from motion clips to facial animation."""
from __future__ import annotations

from pathlib import Path
from typing import Annotated, List, Optional

import typer

from winded.cli import options as o

R = "Reading motion"
H = "Heart inputs"
OUT = "Output"


def parse_output(output: Path, formats: str | None):
    """Decide (folder, formats, single file) from -o and --format."""
    from winded.errors import ParameterError
    from winded.export import EXPORTERS

    chosen = None
    if formats:
        chosen = [f.strip() for f in formats.split(",") if f.strip()]
        bad = [f for f in chosen if f not in EXPORTERS]
        if bad:
            raise ParameterError(f"--format: unknown format(s) {', '.join(bad)}; expected some of {', '.join(EXPORTERS)}")
    name = output.name.lower()
    for fmt, exp in sorted(EXPORTERS.items(), key=lambda kv: -len(kv[1].suffix)):
        if name.endswith(exp.suffix):
            if chosen and chosen != [fmt]:
                raise ParameterError(f"-o {output} names one {fmt} file but --format asks for {', '.join(chosen)}")
            return None, [fmt], output
    return output, chosen, None


def parse_nhr_keys(keys: list[str] | None, keys_file: Path | None):
    from winded.errors import InputError, ParameterError

    out = []
    for k in keys or []:
        try:
            t, v = k.split(":")
            out.append((float(t), float(v)))
        except ValueError:
            raise ParameterError(f"--nhr-key must look like TIME_S:NHR (e.g. 120:0.6), got {k!r}") from None
    if keys_file is not None:
        import csv
        try:
            with open(keys_file, newline="", encoding="utf-8") as f:
                for lineno, row in enumerate(csv.reader(f), 1):
                    if not row or row[0].strip().startswith("#"):
                        continue
                    try:
                        out.append((float(row[0]), float(row[1])))
                    except (ValueError, IndexError):
                        if lineno == 1:
                            continue  # header
                        raise InputError(f"{keys_file}:{lineno}: expected 'time_s,nhr' numbers, got {','.join(row)!r}") from None
        except OSError as e:
            raise InputError(f"{keys_file}: cannot read NHR keyframes ({e.strerror})") from None
    for t, v in out:
        if not (0 <= v <= 1) or t < 0:
            raise ParameterError(f"NHR keyframe {t}:{v} out of range: time >= 0 s and NHR in [0, 1]")
    return tuple(sorted(out))


def per_clip(values, n, name, default):
    from winded.errors import ParameterError

    if not values:
        return [default] * n
    if len(values) == 1:
        return list(values) * n
    if len(values) != n:
        raise ParameterError(f"{name} given {len(values)} times for {n} clips; give it once (for all) or once per clip")
    return list(values)


def run_session(clip_specs, character, *, output: Path, formats, fps, head_path, heart, read,
                method, cutoff_hz, plot, quiet, stem="winded", mapping_path=None, livelink_fps=60):
    """Shared by `animate` and `demo`: run, write, summarize."""
    from winded.cli.common import print_summary, progress_sink
    from winded.export import EXPORTERS, write_all
    from winded.export.atomic import atomic_folder
    from winded.pipeline import animate

    out_dir, fmts, single = parse_output(output, formats)
    if livelink_fps not in (30, 60):  # checked before the long work (winded.export.livelink.CSV_FPS)
        from winded.errors import ParameterError
        raise ParameterError(f"--livelink-fps must be 30 or 60, got {livelink_fps}")
    head = None
    if head_path is not None:
        from winded.export.heads import load_head
        head = load_head(head_path)
    mapping = None
    if mapping_path is not None:
        from winded.retarget import load_mapping
        mapping = load_mapping(mapping_path)
    with progress_sink(not quiet) as progress:
        session = animate(clip_specs, character, fps=fps, heart=heart, read=read, method=method,
                          cutoff_hz=cutoff_hz, mapping=mapping, progress=progress)
        progress("writing", 0.0)
        if single is not None:
            EXPORTERS[fmts[0]].write(session, single, head=head, livelink_fps=livelink_fps)
            written = [single]
        else:  # all files or none: staged beside the folder, moved in when every one is written
            with atomic_folder(out_dir) as stage:
                staged = write_all(session, stage, fmts, stem=stem, head=head, livelink_fps=livelink_fps)
            written = [out_dir / p.name for p in staged]
        if plot is not None:
            EXPORTERS["plot"].write(session, plot)
            written.append(plot)
    if not quiet:
        print_summary(session.summary(), written)
    return session


def register(app: typer.Typer) -> None:
    @app.command("animate")
    @o.with_character
    def animate_cmd(
        clips: Annotated[List[Path], typer.Argument(help="BVH clips, chained into one session in this order.")],
        output: Annotated[Path, typer.Option("-o", "--output", help="A folder (every format, or --format) or one file: .csv .json .glb .livelink.csv .blender.py .png", rich_help_panel=OUT)],
        formats: Annotated[Optional[str], typer.Option("--format", help="Comma list of: csv,json,glb,livelink,blender,plot.", rich_help_panel=OUT)] = None,
        loop: Annotated[Optional[List[int]], typer.Option("--loop", help="Times to play each clip (once for all, or once per clip).", rich_help_panel=R)] = None,
        rest: Annotated[Optional[List[float]], typer.Option("--rest", help="Seconds of rest after each clip (once for all, or once per clip).", rich_help_panel=R)] = None,
        fps: Annotated[Optional[float], typer.Option("--fps", help="Output frame rate, Hz (default: the first clip's).", rich_help_panel=OUT)] = None,
        head: Annotated[Optional[Path], typer.Option("--head", help="Your head: a GLB/glTF with ARKit morph targets, or a folder of OBJ shapes (ICT FaceKit layout).", rich_help_panel=OUT)] = None,
        plot: Annotated[Optional[Path], typer.Option("--plot", help="Also write a PNG plot here.", rich_help_panel=OUT)] = None,
        livelink_fps: Annotated[int, typer.Option("--livelink-fps", help="Frame rate of the Live Link Face CSV: 60 (the app's default) or 30, whatever the session's rate.", rich_help_panel=OUT)] = 60,
        mapping: Annotated[Optional[Path], typer.Option("--mapping", help="JSON mapping of components/events to your rig's shape names (VRM expressions, studio names); adds rig_<name> curves to the CSV/JSON.", rich_help_panel=OUT)] = None,
        unit: Annotated[Optional[str], typer.Option("--unit", help="BVH length unit: cmu, cm, m, inch, mm or metres per unit (default: detected).", rich_help_panel=R)] = None,
        bvh_fps: Annotated[Optional[float], typer.Option("--bvh-fps", help="Override the BVH header's frame rate.", rich_help_panel=R)] = None,
        skip_frames: Annotated[Optional[str], typer.Option("--skip-frames", help="Frames to drop at the start, or 'auto' (default: detect a T-pose).", rich_help_panel=R)] = "auto",
        bone_map: Annotated[Optional[Path], typer.Option("--bone-map", help="JSON {canonical bone: name in the file}.", rich_help_panel=R)] = None,
        method: Annotated[str, typer.Option("--method", help="Mechanical work method: segments, com, upper_lower, within_segment, between_segments.", rich_help_panel=R)] = "segments",
        cutoff_hz: Annotated[float, typer.Option("--cutoff-hz", help="Low-pass cut-off before differentiation, Hz.", rich_help_panel=R)] = 6.0,
        hr_recording: Annotated[Optional[Path], typer.Option("--hr-recording", help="Measured HR (FIT, TCX or CSV) replacing the heart model.", rich_help_panel=H)] = None,
        hr_offset: Annotated[float, typer.Option("--hr-offset", help="Recording time (s) at the session start: recording t = session t + offset.", rich_help_panel=H)] = 0.0,
        nhr_key: Annotated[Optional[List[str]], typer.Option("--nhr-key", help="Artist keyframe TIME_S:NHR steering the heart model (repeatable).", rich_help_panel=H)] = None,
        nhr_keys: Annotated[Optional[Path], typer.Option("--nhr-keys", help="CSV of time_s,nhr keyframes.", rich_help_panel=H)] = None,
        heart_fit: Annotated[Optional[Path], typer.Option("--heart-fit", help="Heart constants learned by `winded fit-heart` (JSON) for this character.", rich_help_panel=H)] = None,
        heart_fit_recording: Annotated[int, typer.Option("--heart-fit-recording", help="Which recording of the fit file to take (paper model: its population laws when present).", rich_help_panel=H)] = 0,
        quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress or summary.")] = False,
        char: Character = None,
    ):
        """Animate the face of effort for a session of motion clips."""
        from winded.cli.common import clip_specs
        from winded.pipeline import HeartInputs, ReadOptions

        specs = clip_specs(clips, loop, rest)
        if heart_fit is not None:  # check before the long work
            from winded.physiology.fitted import fitted_params
            fitted_params(heart_fit, char.person, char.heart_model, recording=heart_fit_recording)
        read = ReadOptions(unit=_unit(unit), fps=bvh_fps, skip_frames=_skip(skip_frames),
                           bone_map=_bone_map(bone_map))
        heart = HeartInputs(recording_path=hr_recording, recording_offset_s=hr_offset,
                            nhr_keyframes=parse_nhr_keys(nhr_key, nhr_keys), fit_path=heart_fit,
                            fit_recording=heart_fit_recording)
        run_session(specs, char, output=output, formats=formats, fps=fps, head_path=head, heart=heart,
                    read=read, method=method, cutoff_hz=cutoff_hz, plot=plot, quiet=quiet,
                    mapping_path=mapping, livelink_fps=livelink_fps)


def _unit(unit):
    if unit is None:
        return None
    try:
        return float(unit)
    except ValueError:
        return unit


def _skip(skip):
    from winded.errors import ParameterError

    if skip is None or skip == "auto":
        return skip
    try:
        n = int(skip)
    except ValueError:
        raise ParameterError(f"--skip-frames must be a frame count or 'auto', got {skip!r}") from None
    if n < 0:
        raise ParameterError(f"--skip-frames must be >= 0, got {n}")
    return n


def _bone_map(path):
    if path is None:
        return None
    from winded.humanoid import load_bone_map
    return load_bone_map(path)
