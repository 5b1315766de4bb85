"""`winded animate CLIP.bvh [...] -o OUT`: the main job, from motion clips to facial animation.

Its options are data (winded.cli.spec.ANIMATE, with the character's): typer builds the command
from them, and winded.cli.quick parses the plain command lines with them without typer."""
from __future__ import annotations

from winded.cli import spec

OPTIONS = spec.ANIMATE


def run(clips, output, formats=None, loop=None, rest=None, fps=None, head=None, plot=None,
        key_tolerance=None, livelink_fps=60, mapping=None, unit=None, bvh_fps=None, skip_frames="auto",
        bone_map=None, take=None, sample_fps=None, method="segments", cutoff_hz=6.0, hr_recording=None, hr_offset=0.0, nhr_key=None,
        nhr_keys=None, heart_fit=None, heart_fit_recording=0, quiet=False, *, char):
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


def register(app) -> None:
    from winded.cli import options as o

    o.spec_command(app, "animate", OPTIONS, run)
