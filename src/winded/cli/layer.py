"""`winded layer PERFORMANCE (--effort winded.json | --clip CLIP.bvh ...) -o OUT`: the face of effort
layered over a speech performance (Live Link Face CSV, Audio2Face export, winded curves, Rhubarb
mouth cues), with breath cues for sound and an optional breathing track."""
from __future__ import annotations

from pathlib import Path
from typing import Annotated, List, Optional

import typer

from winded.cli import options as o

L = "Layering"
OUT = "Output"
LAYER_FORMATS = ("csv", "json", "glb", "livelink", "blender", "cues", "cues_csv", "breath_bvh")


def register(app: typer.Typer) -> None:
    @app.command("layer")
    @o.with_character
    def layer_cmd(
        performance: Annotated[Path, typer.Argument(help="The facial performance: Live Link Face CSV, Audio2Face JSON/CSV, winded CSV/JSON, or Rhubarb TSV/JSON mouth cues.")],
        effort: Annotated[Optional[Path], typer.Option("--effort", help="The effort: a winded session's curves (winded.json or .csv from `winded animate`).", rich_help_panel=L)] = None,
        clip: Annotated[Optional[List[Path]], typer.Option("--clip", help="Instead of --effort: BVH clips whose effort is computed for the character (repeatable, chained).", rich_help_panel=L)] = None,
        loop: Annotated[Optional[List[int]], typer.Option("--loop", help="With --clip: times to play each clip.", rich_help_panel=L)] = None,
        rest: Annotated[Optional[List[float]], typer.Option("--rest", help="With --clip: seconds of rest after each clip.", rich_help_panel=L)] = None,
        offset: Annotated[float, typer.Option("--offset", help="Where the performance starts in the effort session, s.", rich_help_panel=L)] = 0.0,
        audio: Annotated[Optional[Path], typer.Option("--audio", help="The performance's audio (WAV): its silences place the breaths (default: the mouth's movement).", rich_help_panel=L)] = None,
        keep_timing: Annotated[bool, typer.Option("--keep-timing", help="Keep the performance's timing (default: pauses grow as the character runs out of breath; the voice given with --audio is warped with them).", rich_help_panel=L)] = False,
        weights: Annotated[Optional[str], typer.Option("--weights", help="Per-group effort weights, e.g. breath=1,brows=1.5,squint=1,nose=0.5 (0-3).", rich_help_panel=L)] = None,
        output: Annotated[Path, typer.Option("-o", "--output", help="Folder (or one file by its suffix) of the layered take.", rich_help_panel=OUT)] = Path("layer_out"),
        formats: Annotated[Optional[str], typer.Option("--format", help=f"Comma list of: {','.join(LAYER_FORMATS)} (default csv,json,livelink,cues).", rich_help_panel=OUT)] = None,
        breath_audio: Annotated[Optional[Path], typer.Option("--breath-audio", help="Also write a procedural breathing track (WAV) following the cues.", rich_help_panel=OUT)] = None,
        head: Annotated[Optional[Path], typer.Option("--head", help="Head for glb output (GLB/glTF or OBJ folder).", rich_help_panel=OUT)] = None,
        quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No summary.")] = False,
        char=None,
    ):
        """Layer the face of effort over a facial performance (speech)."""
        from winded.cli.common import clip_specs, head_option, parse_output, stderr
        from winded.errors import InputError, ParameterError
        from winded.export import EXPORTERS, write_all
        from winded.export.atomic import atomic_folder
        from winded.layer import LayerWeights, layer, parse_weights
        from winded.layer.performance import read_performance

        if (effort is None) == (not clip):
            raise ParameterError("give the effort with exactly one of --effort SESSION.json or --clip CLIP.bvh")
        out_dir, fmts, single = parse_output(output, formats)
        fmts = fmts or ["csv", "json", "livelink", "cues"]
        bad = [f for f in fmts if f not in LAYER_FORMATS]
        if bad:
            raise ParameterError(f"--format: {', '.join(bad)} cannot be layered; expected some of {', '.join(LAYER_FORMATS)}")
        lw = LayerWeights(**parse_weights(weights))
        perf = read_performance(performance)
        sound = None
        if audio is not None:
            from winded.layer.audio import read_wav
            sound = read_wav(audio)
        head_model = head_option(head)
        if effort is not None:
            from winded.export.curves import read_csv, read_json
            effort_table = read_json(effort) if effort.suffix.lower() == ".json" else read_csv(effort)
        else:
            from winded.pipeline import animate
            effort_session = animate(clip_specs(clip, loop, rest), char)
            effort_table = effort_session.table()
        take = layer(perf, effort_table, weights=lw, offset_s=offset, audio=sound, grow_pauses=not keep_timing)
        if effort is None:
            take.skeleton = effort_session.placements[0].motion.skeleton
        added_s = take.meta["layer"]["added_s"]
        if single is not None:
            EXPORTERS[fmts[0]].write(take, single, head=head_model)
            written = [single]
        else:
            with atomic_folder(out_dir) as stage:
                staged = write_all(take, stage, fmts, stem="winded", head=head_model)
                if sound is not None and added_s > 0:  # the voice on the lengthened timeline
                    from winded.breath import write_wav
                    write_wav(stage / "winded.voice.wav", take.audio[0], take.audio[1])
                    staged.append(stage / "winded.voice.wav")
            written = [out_dir / p.name for p in staged]
        if breath_audio is not None:
            from winded.breath import breath_audio as make_audio, write_wav
            write_wav(breath_audio, make_audio(take.cues, float(take.time_s[-1])))
            written.append(breath_audio)
        if not quiet:
            info = take.meta["layer"]
            inhales = sum(c.kind == "inhale" for c in take.cues)
            print(f"layered {perf.kind} performance of {take.time_s[-1]:.1f} s: speech {100 * info['speech_fraction']:.0f}% "
                  f"of the frames, {len(info['silences_s'])} silences, {inhales} breaths placed in them")
            if added_s > 0:
                print(f"pauses lengthened by {added_s:.2f} s in all ({len(info['pauses_grown'])} pauses); "
                      + ("the voice is warped with them (winded.voice.wav)" if sound is not None else
                         "warp the voice track by the performance_time_s column, or give --audio (--keep-timing keeps the timing)"))
            for p in written:
                stderr.print(f"wrote {p}")
        if not written:
            raise InputError("nothing written")
