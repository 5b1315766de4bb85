"""`winded replay CLIP.bvh --out vmc://HOST:PORT [--loop N] [--speed S]`: play a BVH clip (or
`--demo`, the built-in workout) as a VMC bone stream at its own frame rate, bones renamed to
Unity HumanBodyBones through the humanoid map.  See docs/live.md."""
from __future__ import annotations

import signal
import sys
import threading
from pathlib import Path
from typing import Annotated, List, Optional

import typer

from winded.cli import options as o


def register(app: typer.Typer) -> None:
    @app.command("replay")
    @o.with_character
    def replay_cmd(
        clip: Annotated[Optional[Path], typer.Argument(help="BVH clip to stream.")] = None,
        out: Annotated[Optional[List[str]], typer.Option("--out", help="Destination, repeatable: vmc://HOST:PORT (the clip's bones: a VMC receiver, or `winded live --in`), livelink://HOST[:PORT] (the clip's effort face as Live Link Face packets, computed as `winded animate` does, port 11111 by default). Default vmc://127.0.0.1:39539.")] = None,
        subject: Annotated[str, typer.Option("--subject", help="Live Link subject name of the livelink:// output.")] = "winded",
        device_id: Annotated[Optional[str], typer.Option("--device-id", help="Live Link device id (default: a UUID stable for this machine).")] = None,
        loop: Annotated[int, typer.Option("--loop", help="Times to play the clip (the clip time keeps counting).")] = 1,
        speed: Annotated[float, typer.Option("--speed", help="Playback speed factor (1 = the clip's frame rate); /VMC/Ext/T stays clip time.")] = 1.0,
        demo: Annotated[bool, typer.Option("--demo", help="Stream the built-in workout instead of a file.")] = False,
        unit: Annotated[Optional[str], typer.Option("--unit", help="BVH length unit: cmu, cm, m, inch, mm or metres per unit (default: detected).")] = None,
        bvh_fps: Annotated[Optional[float], typer.Option("--bvh-fps", help="Override the BVH header's frame rate.")] = None,
        skip_frames: Annotated[Optional[str], typer.Option("--skip-frames", help="Frames to drop at the start, or 'auto' (default: detect a T-pose), as in `winded animate`.")] = "auto",
        bone_map: Annotated[Optional[Path], typer.Option("--bone-map", help="JSON {canonical bone: name in the file}.")] = None,
        take: o.Take = None,
        sample_fps: o.SampleFps = None,
        quiet: Annotated[bool, typer.Option("--quiet", "-q")] = False,
        char: Character = None,
    ):
        """Stream a BVH clip (or the built-in workout) as VMC bones and/or its face as Live Link Face packets."""
        import numpy as np

        from winded.cli.common import bone_map_option, skip_option, unit_option
        from winded.errors import InputError, ParameterError
        from winded.humanoid import map_humanoid
        from winded.live.replay import parse_udp_url, replay, vmc_clip
        from winded.live.server import parse_livelink_url

        host = port = None
        face_dests = []
        for url in out or ["vmc://127.0.0.1:39539"]:
            if url.lower().startswith("livelink://"):
                face_dests.append(parse_livelink_url(url, "--out"))
            elif host is not None:
                raise ParameterError("--out: at most one vmc:// destination")
            else:
                _, host, port = parse_udp_url(url, schemes=("vmc", "livelink"), what="--out")
        encoder = None
        if face_dests:
            from winded.live.livelink import LiveLinkEncoder

            encoder = LiveLinkEncoder(subject, device_id)  # bad names refused before the work
        if demo == (clip is not None):
            raise ParameterError("give either a BVH clip or --demo")
        if demo:
            from winded.motion.synth import workout

            motion = workout(fps=60.0)  # VMC performers stream at 60 fps or more
        else:
            from winded.motion.load import load_motion
            from winded.motion.scene import check_sample_fps

            if not clip.is_file():
                raise InputError(f"{clip}: no such clip file")
            motion = load_motion(clip, unit=unit_option(unit), fps=bvh_fps, skip_frames=skip_option(skip_frames),
                                 take=take, sample_fps=check_sample_fps(sample_fps))
        hmap = map_humanoid(motion.skeleton, bone_map=bone_map_option(bone_map), source=str(clip or motion.source))
        vclip = vmc_clip(motion, hmap)
        face = None
        if face_dests:
            from winded.live.replay import FaceTrack, clip_head_angles
            from winded.pipeline import ClipSpec, animate

            if not quiet:
                sys.stderr.write(f"winded replay: computing the face of {vclip.source} ...\n")
            session = animate([ClipSpec(motion=motion, loop=loop)], char)
            # the session's weights at the clip's frame times, over every loop
            t = np.arange(vclip.n_frames * loop) * vclip.dt_s
            arkit = np.stack([np.interp(t, session.time_s - session.time_s[0], session.arkit_weights[:, j])
                              for j in range(session.arkit_weights.shape[1])], axis=1)
            face = FaceTrack(arkit, clip_head_angles(motion, hmap), encoder, tuple(face_dests))
        stop = threading.Event()
        old = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
        if not quiet:
            sys.stderr.write(f"winded replay: {vclip.source}: {vclip.n_frames} frames at {1 / vclip.dt_s:.1f} fps, "
                             f"{len(vclip.bone_names)} bones, x{loop} at speed {speed:g} -> "
                             + ", ".join(([f"vmc://{host}:{port}"] if host else [])
                                         + [f"livelink://{h}:{p} (subject {subject!r})" for h, p in face_dests]) + "\n")
        try:
            stats = replay(vclip, host, port, loop=loop, speed=speed, stop=stop, face=face)
        finally:
            for s, h in old.items():
                signal.signal(s, h)
        if not quiet:
            sys.stderr.write(f"winded replay: sent {stats.frames_sent} frames in {stats.duration_s:.2f} s "
                             f"({stats.late_frames} late by more than a frame)\n")
