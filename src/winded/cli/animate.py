"""`winded animate CLIP.bvh [...] -o OUT`: the main job, from motion clips to facial animation."""
from __future__ import annotations

from pathlib import Path
from typing import Annotated, List, Optional

import typer

from winded.cli import options as o

R = "Reading motion"
H = "Heart inputs"
OUT = "Output"


def register(app: typer.Typer) -> None:
    @app.command("animate")
    @o.with_character
    def animate_cmd(
        clips: Annotated[List[Path], typer.Argument(help="Motion clips (BVH, FBX, glTF/GLB, VRM, VRMA), chained into one session in this order.")],
        output: Annotated[Path, typer.Option("-o", "--output", help="A folder (every format, or --format) or one file: .csv .json .glb .livelink.csv .blender.py .png", rich_help_panel=OUT)],
        formats: Annotated[Optional[str], typer.Option("--format", help="Comma list of: csv,json,glb,livelink,blender,plot.", rich_help_panel=OUT)] = None,
        loop: Annotated[Optional[List[int]], typer.Option("--loop", help="Times to play each clip (once for all, or once per clip).", rich_help_panel=R)] = None,
        rest: Annotated[Optional[List[float]], typer.Option("--rest", help="Seconds of rest after each clip (once for all, or once per clip).", rich_help_panel=R)] = None,
        fps: Annotated[Optional[float], typer.Option("--fps", help="Output frame rate, Hz (default: the first clip's).", rich_help_panel=OUT)] = None,
        head: Annotated[Optional[Path], typer.Option("--head", help="Your head: a GLB/glTF with ARKit morph targets, or a folder of OBJ shapes (ICT FaceKit layout).", rich_help_panel=OUT)] = None,
        plot: Annotated[Optional[Path], typer.Option("--plot", help="Also write a PNG plot here.", rich_help_panel=OUT)] = None,
        key_tolerance: o.KeyTolerance = o.DEFAULT_TOLERANCE,
        livelink_fps: Annotated[int, typer.Option("--livelink-fps", help="Frame rate of the Live Link Face CSV: 60 (the app's default) or 30, whatever the session's rate.", rich_help_panel=OUT)] = 60,
        mapping: Annotated[Optional[Path], typer.Option("--mapping", help="JSON mapping of components/events to your rig's shape names (VRM expressions, studio names); adds rig_<name> curves to the CSV/JSON.", rich_help_panel=OUT)] = None,
        unit: Annotated[Optional[str], typer.Option("--unit", help="BVH length unit: cmu, cm, m, inch, mm or metres per unit (default: detected).", rich_help_panel=R)] = None,
        bvh_fps: Annotated[Optional[float], typer.Option("--bvh-fps", help="Override the BVH header's frame rate.", rich_help_panel=R)] = None,
        skip_frames: Annotated[Optional[str], typer.Option("--skip-frames", help="Frames to drop at the start, or 'auto' (default: detect a T-pose).", rich_help_panel=R)] = "auto",
        bone_map: Annotated[Optional[Path], typer.Option("--bone-map", help="JSON {canonical bone: name in the file}.", rich_help_panel=R)] = None,
        take: o.Take = None,
        sample_fps: o.SampleFps = None,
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
        from winded.cli.common import bone_map_option, clip_specs, parse_nhr_keys, run_session, skip_option, unit_option
        from winded.motion.scene import check_sample_fps
        from winded.pipeline import HeartInputs, ReadOptions

        specs = clip_specs(clips, loop, rest, take)
        if heart_fit is not None:  # check before the long work
            from winded.physiology.fitted import fitted_params
            fitted_params(heart_fit, char.person, char.heart_model, recording=heart_fit_recording)
        read = ReadOptions(unit=unit_option(unit), fps=bvh_fps, skip_frames=skip_option(skip_frames),
                           bone_map=bone_map_option(bone_map), take=take, sample_fps=check_sample_fps(sample_fps))
        heart = HeartInputs(recording_path=hr_recording, recording_offset_s=hr_offset,
                            nhr_keyframes=parse_nhr_keys(nhr_key, nhr_keys), fit_path=heart_fit,
                            fit_recording=heart_fit_recording)
        run_session(specs, char, output=output, formats=formats, fps=fps, head_path=head, heart=heart,
                    read=read, method=method, cutoff_hz=cutoff_hz, plot=plot, quiet=quiet,
                    mapping_path=mapping, livelink_fps=livelink_fps, key_tolerance=key_tolerance)


