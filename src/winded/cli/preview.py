"""`winded preview [CLIP.bvh ...]`: the paper's real-time prototype as a local web page.

Starts the preview server (winded.preview.server) on the loopback interface unless `--host` is
given, prints its address and, when a desktop session is there, opens it in the browser.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Annotated, List, Optional

import typer

from winded.cli import options as o

S = "Server"
R = "Reading motion"


def _can_open_browser() -> bool:
    # on Linux without a display, webbrowser would start a text browser in this terminal
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def register(app: typer.Typer) -> None:
    @app.command("preview")
    @o.with_character
    def preview_cmd(
        clips: Annotated[Optional[List[Path]], typer.Argument(help="Motion clips (BVH, FBX, glTF/GLB, VRM, VRMA) chained into one session (default: the built-in workout).")] = None,
        loop: Annotated[Optional[List[int]], typer.Option("--loop", help="Times to play each clip (once for all, or once per clip).", rich_help_panel=R)] = None,
        rest: Annotated[Optional[List[float]], typer.Option("--rest", help="Seconds of rest after each clip (once for all, or once per clip).", rich_help_panel=R)] = None,
        fps: Annotated[Optional[float], typer.Option("--fps", help="Session frame rate, Hz (default: the first clip's; 30 for the workout).", rich_help_panel=R)] = None,
        head: Annotated[Optional[Path], typer.Option("--head", help="Your head: a GLB/glTF with ARKit morph targets, or a folder of OBJ shapes (ICT FaceKit layout).")] = None,
        port: Annotated[int, typer.Option("--port", help="TCP port (0: any free port).", rich_help_panel=S)] = 8765,
        host: Annotated[str, typer.Option("--host", help="Interface to listen on; the default is this machine only.", rich_help_panel=S)] = "127.0.0.1",
        live: Annotated[Optional[str], typer.Option("--live", help="Show a running `winded live --out ws://HOST:PORT` feed live: the head, the scrolling curves and the streamed skeleton.", rich_help_panel=S)] = None,
        take: o.Take = None,
        sample_fps: o.SampleFps = None,
        open_browser: Annotated[bool, typer.Option("--open/--no-open", help="Open the page in a browser (when a desktop is there).", rich_help_panel=S)] = True,
        char: Character = None,
    ):
        """Preview the face of effort beside the body in a web page, with live character changes."""
        from winded.cli.common import clip_specs, stderr, workout_specs
        from winded.errors import ParameterError
        from winded.preview.model import PreviewModel
        from winded.preview.server import PreviewServer

        if not 0 <= port <= 65535:
            raise ParameterError(f"--port must be 0..65535, got {port}")
        if live is not None:
            from winded.live.server import parse_ws_url

            lhost, lport = parse_ws_url(live, "--live")
            if not 1 <= lport <= 65535:
                raise ParameterError(f"--live {live!r}: expected a port 1..65535")
            live = f"ws://[{lhost}]:{lport}" if ":" in lhost else f"ws://{lhost}:{lport}"
        if clips:
            specs = clip_specs(clips, loop, rest, take)
        else:
            fps = fps or 30.0
            specs = workout_specs(char, fps)
        stderr.print("[dim]preparing the session...[/dim]")
        from winded.motion.scene import check_sample_fps
        from winded.pipeline import ReadOptions
        model = PreviewModel(specs, head=head, fps=fps,
                             read=ReadOptions(take=take, sample_fps=check_sample_fps(sample_fps)))
        try:
            server = PreviewServer(model, char, host=host, port=port, live_url=live)
        except OSError as e:
            raise ParameterError(f"cannot listen on {host}:{port} ({e.strerror}); pick another --port or --host") from None
        r = server.current
        stderr.print(f"session {r.session.duration_s:.1f} s computed in {r.compute_s * 1000:.0f} ms; "
                     f"head: {model.head_label}")
        print(f"winded preview: {server.url}", flush=True)
        if live:
            stderr.print(f"live mode: the page shows the feed at {live} (and reconnects when it restarts)")
        if host not in ("127.0.0.1", "localhost", "::1"):
            stderr.print(f"[yellow]listening on {host}: other machines on the network can reach it[/yellow]")
        if open_browser and _can_open_browser():
            import webbrowser
            webbrowser.open(server.url)
        stderr.print("[dim]Ctrl+C to stop[/dim]")
        try:
            server.serve_forever()
        finally:
            server.close()
