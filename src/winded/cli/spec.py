"""Command-line options as plain data, read by two parsers: typer (which builds `--help`, the
error messages and every unusual case from them, winded.cli.options.typer_params) and the quick
path of the hot commands (winded.cli.quick), which parses the plain cases without importing
typer: typer 0.29 imports pydantic and its own click copy (about 0.15 s of CPU, more than
`winded animate`'s own imports; bench/cli_startup.py).

Imports nothing heavy (typing, winded.export's table): this module is on the path of every command.
"""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional, get_args, get_origin

from winded.character_help import FIELD_HELP  # text only (winded.character needs numpy)
from winded.export import DEFAULT_TOLERANCE  # a number (winded.export imports nothing heavy)

REQUIRED = ...  # the default of an option or argument without one


class Opt:
    """One parameter: the function's argument `name`, its command-line `decls` (none for an
    argument), its annotation (as typer reads it), default, help text and help panel."""

    __slots__ = ("name", "decls", "annotation", "default", "help", "panel", "argument")

    def __init__(self, name, decls, annotation, default=None, help="", panel=None, argument=False):
        self.name, self.decls, self.annotation, self.default = name, tuple(decls), annotation, default
        self.help, self.panel, self.argument = help, panel, argument

    @property
    def base(self):
        """(element type, multiple): Optional[List[int]] -> (int, True), Optional[Path] -> (Path, False)."""
        t, multiple = self.annotation, False
        while get_origin(t) is not None:
            args = [a for a in get_args(t) if a is not type(None)]
            if get_origin(t) in (list, List):
                multiple = True
            t = args[0]
        return t, multiple


P = "Character"  # help panel
CHARACTER = (
    Opt("character", ["--character"], Optional[Path], help="Character file (TOML or JSON) with the same keys as these options.", panel=P),
    Opt("age", ["--age"], Optional[float], help=FIELD_HELP["age"], panel=P),
    Opt("sex", ["--sex"], Optional[str], help=FIELD_HELP["sex"], panel=P),
    Opt("height", ["--height"], Optional[float], help=FIELD_HELP["height"], panel=P),
    Opt("mass", ["--mass"], Optional[float], help=FIELD_HELP["mass"], panel=P),
    Opt("training_level", ["--training-level", "--tl"], Optional[float], help=FIELD_HELP["training_level"], panel=P),
    Opt("hr_rest", ["--hr-rest"], Optional[float], help=FIELD_HELP["hr_rest"], panel=P),
    Opt("hr_max", ["--hr-max"], Optional[float], help=FIELD_HELP["hr_max"], panel=P),
    Opt("vo2max", ["--vo2max"], Optional[float], help=FIELD_HELP["vo2max"], panel=P),
    Opt("expressiveness", ["--expressiveness"], Optional[str], help=FIELD_HELP["expressiveness"], panel=P),
    Opt("load_left", ["--load-left"], Optional[float], help=FIELD_HELP["load_left"], panel=P),
    Opt("load_right", ["--load-right"], Optional[float], help=FIELD_HELP["load_right"], panel=P),
    Opt("load_back", ["--load-back"], Optional[float], help=FIELD_HELP["load_back"], panel=P),
    Opt("heart_model", ["--heart-model"], Optional[str], help=FIELD_HELP["heart_model"], panel=P),
    Opt("engine", ["--engine"], Optional[str], help=FIELD_HELP["engine"], panel=P),
    Opt("seed", ["--seed"], Optional[int], help=FIELD_HELP["seed"], panel=P),
)

KEY_TOLERANCE = Opt("key_tolerance", ["--key-tolerance"], float, default=DEFAULT_TOLERANCE, panel="Output",
                    help="glb and Blender keys: drop the frames linear interpolation reproduces within this "
                         "weight (0 = every frame); the CSV, JSON and Live Link curves stay complete.")

R, H, OUT = "Reading motion", "Heart inputs", "Output"
# reading FBX / glTF / VRM motion files (winded.motion.load.load_motion)
TAKE = Opt("take", ["--take"], Optional[str], None, "FBX animation stack / glTF animation to read, by name (or #N); a file with several needs it (the error lists them).", R)
SAMPLE_FPS = Opt("sample_fps", ["--sample-fps"], Optional[float], None, "FBX/glTF/VRMA sampling rate, Hz (default: the file's frame rate, or the key times when uniform at 20 Hz+, else 60).", R)
ANIMATE = (
    Opt("clips", [], List[Path], REQUIRED, "Motion clips (BVH, FBX, glTF/GLB, VRM, VRMA), chained into one session in this order.", argument=True),
    Opt("output", ["-o", "--output"], Path, REQUIRED, "A folder (every format, or --format) or one file: .csv .json .glb .livelink.csv .blender.py .png", OUT),
    Opt("formats", ["--format"], Optional[str], None, "Comma list of: csv,json,glb,livelink,blender,plot,parquet.", OUT),
    Opt("loop", ["--loop"], Optional[List[int]], None, "Times to play each clip (once for all, or once per clip).", R),
    Opt("rest", ["--rest"], Optional[List[float]], None, "Seconds of rest after each clip (once for all, or once per clip).", R),
    Opt("fps", ["--fps"], Optional[float], None, "Output frame rate, Hz (default: the first clip's).", OUT),
    Opt("head", ["--head"], Optional[Path], None, "Your head: a GLB/glTF with ARKit morph targets, or a folder of OBJ shapes (ICT FaceKit layout).", OUT),
    Opt("plot", ["--plot"], Optional[Path], None, "Also write a PNG plot here.", OUT),
    KEY_TOLERANCE,
    Opt("livelink_fps", ["--livelink-fps"], int, 60, "Frame rate of the Live Link Face CSV: 60 (the app's default) or 30, whatever the session's rate.", OUT),
    Opt("mapping", ["--mapping"], Optional[Path], None, "JSON mapping of components/events to your rig's shape names (VRM expressions, studio names); adds rig_<name> curves to the CSV/JSON.", OUT),
    Opt("unit", ["--unit"], Optional[str], None, "BVH length unit: cmu, cm, m, inch, mm or metres per unit (default: detected).", R),
    Opt("bvh_fps", ["--bvh-fps"], Optional[float], None, "Override the BVH header's frame rate.", R),
    Opt("skip_frames", ["--skip-frames"], Optional[str], "auto", "Frames to drop at the start, or 'auto' (default: detect a T-pose).", R),
    Opt("bone_map", ["--bone-map"], Optional[Path], None, "JSON {canonical bone: name in the file}.", R),
    TAKE,
    SAMPLE_FPS,
    Opt("method", ["--method"], str, "segments", "Mechanical work method: segments, com, upper_lower, within_segment, between_segments.", R),
    Opt("cutoff_hz", ["--cutoff-hz"], float, 6.0, "Low-pass cut-off before differentiation, Hz.", R),
    Opt("hr_recording", ["--hr-recording"], Optional[Path], None, "Measured HR (FIT, TCX or CSV) replacing the heart model.", H),
    Opt("hr_offset", ["--hr-offset"], float, 0.0, "Recording time (s) at the session start: recording t = session t + offset.", H),
    Opt("nhr_key", ["--nhr-key"], Optional[List[str]], None, "Artist keyframe TIME_S:NHR steering the heart model (repeatable).", H),
    Opt("nhr_keys", ["--nhr-keys"], Optional[Path], None, "CSV of time_s,nhr keyframes.", H),
    Opt("heart_fit", ["--heart-fit"], Optional[Path], None, "Heart constants learned by `winded fit-heart` (JSON) for this character.", H),
    Opt("heart_fit_recording", ["--heart-fit-recording"], int, 0, "Which recording of the fit file to take (paper model: its population laws when present).", H),
    Opt("quiet", ["--quiet", "-q"], bool, False, "No progress or summary."),
)
