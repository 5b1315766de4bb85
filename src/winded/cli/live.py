"""`winded live`: a live node between a skeleton stream and a face receiver.

    winded live [character options] --in vmc://127.0.0.1:39539 --out vmc://127.0.0.1:39540
                [--out osc://127.0.0.1:9000] [--out ws://127.0.0.1:8766] [--record FILE.csv]

Runs until Ctrl-C (SIGINT) or SIGTERM, or `--duration` seconds, then prints a summary on
stderr (frames in/out, dropped and malformed packets, latency percentiles).  See docs/live.md.
"""
from __future__ import annotations

import json
import signal
import sys
import threading
from pathlib import Path
from typing import Annotated, List, Optional

import typer

from winded.cli import options as o

NET = "Network"


def register(app: typer.Typer) -> None:
    @app.command("live")
    @o.with_character
    def live_cmd(
        inp: Annotated[Optional[List[str]], typer.Option("--in", help="Pose input: vmc://HOST:PORT (VMC bones over UDP) or ws://HOST:PORT (JSON over WebSocket); default vmc://127.0.0.1:39539. Also, beside it: livelink://HOST:PORT, a performer's Live Link Face stream, relayed to the livelink:// outputs (or, with --layer, layered under the effort). Binds to HOST (loopback by default).", rich_help_panel=NET)] = None,
        out: Annotated[Optional[List[str]], typer.Option("--out", help="Output, repeatable: vmc://HOST:PORT (VMC blend shapes), osc://HOST:PORT (/avatar/parameters), ws://HOST:PORT (JSON feed server), livelink://HOST[:PORT] (Live Link Face packets for Unreal, port 11111 by default). Default vmc://127.0.0.1:39540.", rich_help_panel=NET)] = None,
        subject: Annotated[str, typer.Option("--subject", help="Live Link subject name of the livelink:// output (the name to pick in Unreal).", rich_help_panel=NET)] = "winded",
        device_id: Annotated[Optional[str], typer.Option("--device-id", help="Live Link device id of the livelink:// output (default: a UUID stable for this machine).", rich_help_panel=NET)] = None,
        record: Annotated[Optional[Path], typer.Option("--record", help="Also write every output frame to this CSV file (written when the session stops).", rich_help_panel=NET)] = None,
        param_names: Annotated[Optional[str], typer.Option("--param-names", help="OSC parameter names, KEY=NAME comma list; keys mouth_stretch, mouth_open, eye_squint, brows, nhr, hr (defaults WindedMouthStretch ... WindedHR).", rich_help_panel=NET)] = None,
        blend_names: Annotated[str, typer.Option("--blend-names", help="VMC blend-shape names: pascal (Perfect Sync clip names, JawOpen) or arkit (jawOpen).", rich_help_panel=NET)] = "pascal",
        layer: Annotated[bool, typer.Option("--layer", help="Layer winded's effort over the performer's face (a livelink:// face input, or blend shapes in the vmc:// input) instead of sending winded's face alone.", rich_help_panel=NET)] = False,
        layer_weights: Annotated[Optional[str], typer.Option("--layer-weights", help="With --layer: per-group effort weights, e.g. breath=1,brows=1.5,squint=1,nose=0.5 (0-3).", rich_help_panel=NET)] = None,
        forward_bones: Annotated[bool, typer.Option("--forward-bones", help="Relay the incoming VMC bone packets to the vmc:// outputs too (one receiver port gets body and face).", rich_help_panel=NET)] = False,
        gap: Annotated[float, typer.Option("--gap", help="Seconds without frames after which the body rests and idle frames are sent.", rich_help_panel=NET)] = 0.5,
        clock: Annotated[str, typer.Option("--clock", help="auto: the sender's /VMC/Ext/T (or t_s) when usable, else arrival time; receive: arrival time only.", rich_help_panel=NET)] = "auto",
        duration: Annotated[Optional[float], typer.Option("--duration", help="Stop after this many seconds (default: run until Ctrl-C).", rich_help_panel=NET)] = None,
        summary_json: Annotated[Optional[Path], typer.Option("--summary-json", help="Also write the final summary as JSON here.", rich_help_panel=NET)] = None,
        allow_origin: Annotated[Optional[List[str]], typer.Option("--allow-origin", help="Web page origin allowed to open the ws:// servers, repeatable, e.g. http://studio.local:8080 (or * for any). Pages on this machine are always allowed; programs (no Origin header) too.", rich_help_panel=NET)] = None,
        runtime: Annotated[str, typer.Option("--runtime", help="Pipeline implementation: native (libwinded, the C library in runtime/, same results), python (the reference), or auto: native when it is built.", rich_help_panel=NET)] = "auto",
        quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Only the final summary.")] = False,
        char: Character = None,
    ):
        """Stream blend shapes, HR and effort from a live skeleton (VMC or WebSocket)."""
        from winded.errors import check_range
        from winded.export.atomic import atomic_write_text
        from winded.live.server import LiveConfig, LiveServer, format_summary, parse_param_names

        if duration is not None:
            check_range("--duration", duration, 0.01, 1e7, unit="s")
        from winded.errors import ParameterError

        faces = [u for u in inp or () if u.lower().startswith("livelink://")]
        poses = [u for u in inp or () if not u.lower().startswith("livelink://")]
        if len(faces) > 1 or len(poses) > 1:
            raise ParameterError("--in: give one pose input (vmc:// or ws://) and at most one livelink:// face input")
        cfg = LiveConfig(input_url=poses[0] if poses else "vmc://127.0.0.1:39539",
                         face_input_url=faces[0] if faces else None, subject=subject, device_id=device_id,
                         outputs=tuple(out) if out else ("vmc://127.0.0.1:39540",),
                         record_path=record, param_names=parse_param_names(param_names),
                         blend_names=blend_names, gap_s=gap, clock=clock,
                         forward_bones=forward_bones, allow_origins=tuple(allow_origin or ()),
                         layer=layer, layer_weights=_layer_weights(layer_weights))

        def notice(text: str) -> None:
            if not quiet:
                sys.stderr.write(f"winded live: {text}\n")
                sys.stderr.flush()

        factory = _engine_factory(runtime, char, cfg, notice)
        if factory is not None and any(u.lower().startswith("livelink://") for u in cfg.outputs):
            notice("the native pipeline does not give the pose's rotations: the livelink:// head yaw, pitch and roll "
                   "are 0 (--runtime python computes them)")
        server = LiveServer(char, cfg, on_notice=notice, engine_factory=factory)
        server.start()
        stop = threading.Event()

        def on_signal(signum, frame):
            stop.set()

        old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        timer = None
        if duration is not None:
            timer = threading.Timer(duration, stop.set)
            timer.daemon = True
            timer.start()
        outs = ", ".join(cfg.outputs)
        face_in = ""
        if server.face_input is not None:
            face_in = f" and livelink://{server.face_input.address[0]}:{server.face_input.address[1]}"
        notice(f"listening on {server.input_kind}://{server.input_address[0]}:{server.input_address[1]}{face_in}, "
               f"sending to {outs}; {'native' if factory else 'python'} pipeline; Ctrl-C stops")
        try:
            server.run(stop)
        finally:
            if timer is not None:
                timer.cancel()
            for s, h in old.items():
                signal.signal(s, h)
            server.close()
        s = server.summary()
        sys.stderr.write(format_summary(s) + "\n")
        if summary_json is not None:
            atomic_write_text(summary_json, json.dumps(s, indent=2) + "\n")


def _layer_weights(text):
    from winded.layer import parse_weights
    return parse_weights(text, "--layer-weights")


def _engine_factory(runtime: str, char, cfg, notice):
    """None (the server's Python StreamingPipeline) or a factory of winded.native pipelines."""
    from winded.errors import ParameterError

    if runtime not in ("auto", "native", "python"):
        raise ParameterError(f"--runtime must be auto, native or python, got {runtime!r}")
    if runtime == "python":
        return None
    from winded import native

    if native.load() is None:
        if runtime == "native":
            native.require()  # says how to build it
        return None
    return lambda frame: native.NativePipeline.from_first_frame(char, frame, gap_s=cfg.gap_s, on_notice=notice)
