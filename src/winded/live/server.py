"""The live loop: receive poses (VMC over UDP, or JSON over WebSocket), run the streaming
pipeline, send blend shapes (VMC), avatar parameters (OSC) and a JSON feed (WebSocket), and
count everything.

Threading: with VMC input the loop runs in the caller's thread and reads the UDP socket
itself (no hand-off between the packet and its answer).  With WebSocket input, the websockets
thread parses messages and hands frames over through a bounded queue.  The WebSocket feed
runs in its own thread.

Overload: after each packet the loop drains whatever else is already queued in the socket
(up to 512 datagrams) and runs the pipeline once, on the newest complete frame; the older
frames of that batch are counted as dropped (the pose state still takes their bones).  The
pipeline is time-step independent, so skipped frames only thin the input.  Memory stays
bounded: nothing grows per packet (the kernel's receive buffer, 1 MiB requested, absorbs
bursts and drops beyond it, and those drops are read back from /proc/net/udp{,6}).

Time: the pipeline's clock is the session time, advanced per processed frame by the
sender's `/VMC/Ext/T` (or the message's `t_s`) difference when it is positive and consistent
with the arrival times (a restarted sender falls back to them), otherwise by the arrival-time
difference.  Sender time removes network jitter.  A gap is an interval over `gap_s` between
two *received* frames (so frames superseded while this machine was busy are no gap); when
no frame arrives for `gap_s`, the loop emits idle frames at `idle_hz` in which the body
recovers at rest, and the next frame resumes without a jump (see winded.live.engine).

Size: one module because `LiveServer` is one event loop whose receive, timing, gap, output and
summary paths share its counters and clocks; the per-protocol codecs already live in `vmc` and
`ws`, and the per-frame computation in `engine`.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import queue
import socket
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlsplit

import numpy as np

from winded.errors import ParameterError, WindedError, check_range
from winded.live.replay import parse_udp_url
from winded.live.vmc import BlendEncoder, ParamEncoder, VmcParser

PARAM_KEYS = ("mouth_stretch", "mouth_open", "eye_squint", "brows", "nhr", "hr")
DEFAULT_PARAM_NAMES = {"mouth_stretch": "WindedMouthStretch", "mouth_open": "WindedMouthOpen",
                       "eye_squint": "WindedEyeSquint", "brows": "WindedBrows",
                       "nhr": "WindedNHR", "hr": "WindedHR"}
BLEND_NAME_STYLES = ("pascal", "arkit")
"""pascal: 'JawOpen', the BlendShapeClip names of VRM "Perfect Sync" avatars (VMagicMirror,
VSeeFace); arkit: Apple's camelCase 'jawOpen'."""

LATENCY_RING = 1 << 16
FACE_STALE_S = 0.5
"""--layer: a performer's face older than this is gone (winded's own face is sent again)."""


def parse_param_names(text: str | None) -> dict[str, str]:
    """'nhr=HeartNorm,hr=HeartRate' -> full name table (unlisted keys keep their default)."""
    names = dict(DEFAULT_PARAM_NAMES)
    if not text:
        return names
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        key, eq, value = part.partition("=")
        key = key.strip().replace("-", "_")
        value = value.strip()
        if not eq or key not in names or not value or "/" in value or " " in value:
            raise ParameterError(f"--param-names {text!r}: expected KEY=NAME pairs with KEY one of {', '.join(PARAM_KEYS)} and NAME without '/' or spaces")
        names[key] = value
    return names


def parse_livelink_url(url: str, what: str) -> tuple[str, int]:
    """'livelink://HOST[:PORT]' -> (host, port); the port defaults to 11111 (the app's)."""
    from winded.live.livelink import DEFAULT_PORT

    if not url.lower().startswith("livelink://"):
        raise ParameterError(f"{what} {url!r}: expected livelink://HOST:PORT")
    rest = url.split("://", 1)[1].rstrip("/")
    if rest and ("]:" not in rest if rest.startswith("[") else ":" not in rest):
        url = f"livelink://{rest}:{DEFAULT_PORT}"
    _, host, port = parse_udp_url(url, schemes=("livelink",), what=what)
    return host, port


def parse_ws_url(url: str, what: str) -> tuple[str, int]:
    if not url.lower().startswith("ws://"):
        raise ParameterError(f"{what} {url!r}: expected ws://HOST:PORT")
    _, host, port = parse_udp_url(url, schemes=("ws",), what=what)
    return host, port


@dataclass
class LiveConfig:
    """What `winded live` connects to (URLs as on the command line)."""

    input_url: str = "vmc://127.0.0.1:39539"
    outputs: tuple[str, ...] = ("vmc://127.0.0.1:39540",)
    record_path: Path | None = None
    param_names: dict = field(default_factory=lambda: dict(DEFAULT_PARAM_NAMES))
    blend_names: str = "pascal"
    gap_s: float = 0.5
    idle_hz: float = 30.0
    clock: str = "auto"
    """auto: sender time when it is usable, else receive time; receive: always receive time."""
    forward_bones: bool = False
    """Relay every well-formed incoming VMC packet (bones, root, time) to the vmc:// outputs, so
    one receiver port gets the performer's body and winded's face."""
    face_input_url: str | None = None
    """livelink://HOST:PORT: a performer's Live Link Face stream, relayed unchanged to the
    livelink:// outputs beside winded's own subject (docs/live.md)."""
    layer: bool = False
    """Layer winded's effort over the performer's face (the livelink:// face input, or blend
    shapes in the vmc:// pose input) instead of sending winded's face alone
    (winded.layer.live; docs/live.md).  The face input is then layered, not relayed."""
    layer_weights: dict = field(default_factory=dict)
    """Per-group effort weights of the layer (winded.layer.LayerWeights fields)."""
    subject: str = "winded"
    """Live Link subject name of winded's packets."""
    device_id: str | None = None
    """Live Link device id (default: a UUID stable for this machine)."""
    allow_origins: tuple[str, ...] = ()
    """Browser origins (scheme://host[:port], or "*") allowed on the ws:// servers besides pages
    on this machine (winded.live.ws.origin_allowed)."""

    def __post_init__(self):
        check_range("gap", self.gap_s, 0.05, 60, unit="s")
        check_range("idle rate", self.idle_hz, 1, 240, unit="Hz")
        if self.blend_names not in BLEND_NAME_STYLES:
            raise ParameterError(f"--blend-names must be one of {', '.join(BLEND_NAME_STYLES)}, got {self.blend_names!r}")
        if self.clock not in ("auto", "receive"):
            raise ParameterError(f"--clock must be auto or receive, got {self.clock!r}")
        if self.layer:
            from winded.layer import LayerWeights

            LayerWeights(**self.layer_weights)  # checks the groups' weights
            if self.face_input_url is None and not self.input_url.lower().startswith("vmc://"):
                raise ParameterError("--layer needs the performer's face: --in livelink://HOST:PORT beside the pose "
                                     "input, or blend shapes in a vmc:// pose input")
        for origin in self.allow_origins:
            parts = urlsplit(origin)
            if origin != "*" and (parts.scheme not in ("http", "https") or not parts.netloc
                                  or parts.path not in ("", "/") or parts.query or parts.fragment):
                raise ParameterError(f"--allow-origin {origin!r}: expected scheme://host[:port] "
                                     f"(e.g. http://studio.local:8080) or *")
        self.allow_origins = tuple(o.rstrip("/") for o in self.allow_origins)


def _pascal(name: str) -> str:
    return name[:1].upper() + name[1:]


def read_rss_bytes() -> int:
    """Resident set size of this process (Linux /proc), bytes; 0 where unavailable."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def _udp_drops(matches) -> int:
    """Sum of the kernel's drop counts (receive buffer full) over the rows of /proc/net/udp{,6}
    for which matches(columns) holds; 0 where unavailable."""
    total = 0
    for path in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            with open(path) as fh:
                next(fh)
                for line in fh:
                    cols = line.split()
                    if len(cols) > 12 and matches(cols):
                        total += int(cols[12])
        except (OSError, StopIteration, ValueError):
            continue
    return total


def kernel_drops(sock: socket.socket) -> int:
    """Datagrams the kernel dropped for this socket (receive buffer full), by socket inode."""
    try:
        inode = str(os.fstat(sock.fileno()).st_ino)
    except OSError:
        return 0
    return _udp_drops(lambda cols: cols[9] == inode)


def port_drops(port: int) -> int:
    """Datagrams the kernel dropped for the UDP sockets bound to local `port` now."""
    return _udp_drops(lambda cols: int(cols[1].rsplit(":", 1)[1], 16) == port)


class LiveServer:
    """One live session.  `start()` binds every socket (errors are ParameterError/InputError
    before anything runs), `run(stop)` blocks until `stop` (a threading.Event) is set, then
    `close()`; `summary()` gives the counters."""

    def __init__(self, character, config: LiveConfig | None = None, *, on_notice=None, engine_factory=None):
        self.character = character
        self.config = config or LiveConfig()
        self.on_notice = on_notice or (lambda text: None)
        self._engine_factory = engine_factory
        self.engine = None
        self._udp_in: socket.socket | None = None
        self._udp_out: socket.socket | None = None
        self._ws_servers: dict[tuple[str, int], object] = {}
        self._ws_in = None
        self._ws_feeds: list = []
        self._queue: queue.Queue | None = None
        self.vmc_dests: list[tuple[str, int]] = []
        self.osc_dests: list[tuple[str, int]] = []
        self.livelink_dests: list[tuple] = []
        self._livelink = None
        self.face_input = None
        self._layer = None
        self._last_head = None
        self.recorder = None
        self.parser = None
        self.input_kind = ""
        self.input_address: tuple[str, int] = ("", 0)
        # counters
        self.frames_in = 0
        self.frames_out = 0
        self.idle_frames_out = 0
        self.dropped_superseded = 0
        self.dropped_queue = 0
        self.dropped_too_close = 0
        self.send_errors = 0
        self.rejected_frames = 0
        self._rejections: set[str] = set()
        self._lat = np.zeros(LATENCY_RING)
        self._lat_n = 0
        self._t_start = None
        self._t_stop = None
        self.rss_start = 0
        self.rss_peak = 0
        self._last_recv = None    # arrival time of the last processed frame
        self._last_echo = None    # (time echoed, session time) of the last frame sent
        self._last_sender = None  # its sender time
        self._seen_last = None    # (sender time, arrival time) of the last received frame
        self._pending_gap = False
        self._t_session_last_frame = 0.0
        self._last_idle = 0.0
        self._closed = False
        self._kernel_drops_final = None

    # -------------------------------------------------------------------- setup
    def start(self) -> None:
        from winded.retarget import ARKIT_NAMES

        cfg = self.config
        names = [_pascal(n) for n in ARKIT_NAMES] if cfg.blend_names == "pascal" else list(ARKIT_NAMES)
        self.blend_names = tuple(names)
        self._blend = BlendEncoder(self.blend_names)
        self._params = ParamEncoder([cfg.param_names[k] for k in PARAM_KEYS])
        for url in cfg.outputs:  # every URL checked before anything binds
            if url.lower().startswith("ws://"):
                parse_ws_url(url, "--out")
            elif url.lower().startswith("livelink://"):
                parse_livelink_url(url, "--out")
            else:
                parse_udp_url(url, what="--out", schemes=("vmc", "osc", "ws", "livelink"))
        if any(u.lower().startswith("livelink://") for u in cfg.outputs):
            from winded.live.livelink import LiveLinkEncoder

            self._livelink = LiveLinkEncoder(cfg.subject, cfg.device_id)
        if cfg.face_input_url is not None:
            parse_livelink_url(cfg.face_input_url, "--in")
        in_scheme = cfg.input_url.split("://", 1)[0].lower() if "://" in cfg.input_url else ""
        if in_scheme == "ws":
            parse_ws_url(cfg.input_url, "--in")
        else:
            parse_udp_url(cfg.input_url, what="--in", schemes=("vmc", "ws"))
        try:
            self._bind_input(cfg.input_url)
            self._udp_out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._udp_out6 = None
            for url in cfg.outputs:
                scheme = url.split("://", 1)[0].lower() if "://" in url else ""
                if scheme == "ws":
                    host, port = parse_ws_url(url, "--out")
                    self._ws_feeds.append(self._ws_server(host, port))
                elif scheme == "livelink":
                    self.livelink_dests.append(self._resolve(*parse_livelink_url(url, "--out")))
                else:
                    scheme, host, port = parse_udp_url(url, what="--out", schemes=("vmc", "osc", "ws"))
                    (self.vmc_dests if scheme == "vmc" else self.osc_dests).append(self._resolve(host, port))
            if cfg.face_input_url is not None:
                from winded.live.livelink import FaceInput

                host, port = parse_livelink_url(cfg.face_input_url, "--in")
                relay = self._relay_face if self.livelink_dests and not cfg.layer else None
                self.face_input = FaceInput(host, port, relay=relay, on_notice=self._face_notice)
                self.face_input.start()
            if cfg.layer:
                from winded.layer import LayerWeights
                from winded.layer.live import LiveLayer

                self._layer = LiveLayer(LayerWeights(**cfg.layer_weights))
            if cfg.record_path is not None:
                from winded.expression import COMPONENTS
                from winded.live.recorder import CsvRecorder

                self.recorder = CsvRecorder(cfg.record_path, ("power_w_per_kg", "nhr", "hr_bpm"),
                                            COMPONENTS, [f"arkit_{n}" for n in ARKIT_NAMES])
        except BaseException:
            self.close()
            raise
        # import the stages now, so that the first frame only builds the body
        import winded.body, winded.expression, winded.humanoid, winded.live.engine, winded.mechanics  # noqa: F401
        import winded.physiology  # noqa: F401

        self._t_start = time.perf_counter()
        self.rss_start = self.rss_peak = read_rss_bytes()

    def _relay_face(self, data: bytes) -> None:  # the face input's thread
        send = self._udp_out.sendto
        for d in self.livelink_dests:
            self._send(send, data, d)

    def _face_notice(self, text: str) -> None:
        self.on_notice(text)
        if self._livelink is not None and text.startswith("livelink input: subject ") \
                and f"subject {self.config.subject!r}" in text:
            self.on_notice(f"livelink input: the phone's subject is winded's own ({self.config.subject!r}); "
                           f"Unreal would mix the two streams: give winded another --subject")

    def _resolve(self, host: str, port: int) -> tuple:
        try:
            info = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
        except socket.gaierror as e:
            raise ParameterError(f"--out {host}:{port}: cannot resolve host ({e.strerror})") from None
        fam, _, _, _, addr = info[0]
        if fam == socket.AF_INET6:
            if self._udp_out6 is None:
                self._udp_out6 = socket.socket(socket.AF_INET6, socket.SOCK_DGRAM)
            return ("v6",) + tuple(addr)
        return tuple(addr)

    def _ws_server(self, host: str, port: int):
        from winded.live.ws import WsServer

        key = (host, port)
        srv = self._ws_servers.get(key) if port != 0 else None  # one server when --in and --out share a port
        if srv is None:
            srv = WsServer(host, port, name=f"ws-{port}", allow_origins=self.config.allow_origins,
                           on_notice=self.on_notice)
            self._ws_servers[key if port != 0 else (host, -len(self._ws_servers) - 1)] = srv
            srv.start()
        return srv

    def _bind_input(self, url: str) -> None:
        scheme = url.split("://", 1)[0].lower() if "://" in url else ""
        if scheme == "ws":
            from winded.live.ws import WsPoseParser

            host, port = parse_ws_url(url, "--in")
            self.parser = WsPoseParser(on_notice=self.on_notice)
            self._queue = queue.Queue(maxsize=64)
            srv = self._ws_server(host, port)
            srv.on_message = self._on_ws_message
            self._ws_in = srv
            self.input_kind = "ws"
            self.input_address = (host, srv.port)
            return
        _, host, port = parse_udp_url(url, what="--in", schemes=("vmc",))
        fam = socket.AF_INET6 if ":" in host else socket.AF_INET
        sock = socket.socket(fam, socket.SOCK_DGRAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            sock.bind((host, port))
        except OSError as e:
            sock.close()
            raise ParameterError(f"--in {url}: cannot listen on {host}:{port} ({e.strerror or e})") from None
        sock.setblocking(False)
        self._udp_in = sock
        self.parser = VmcParser(on_notice=self.on_notice)
        self.input_kind = "vmc"
        self.input_address = sock.getsockname()[:2]

    def _on_ws_message(self, text, t_recv_s: float) -> None:  # websockets thread
        frame = self.parser.feed(text, t_recv_s)
        if frame is None:
            return
        try:
            self._queue.put_nowait(frame)
        except queue.Full:  # the oldest waiting pose goes, not this one: a live node wants the newest
            try:
                self._queue.get_nowait()
            except queue.Empty:
                pass
            self.dropped_queue += 1
            try:
                self._queue.put_nowait(frame)
            except queue.Full:  # another connection's thread filled it meanwhile
                self.dropped_queue += 1
            try:  # keep the newest: drop the oldest
                self._queue.get_nowait()
                self._queue.put_nowait(frame)
            except (queue.Empty, queue.Full):
                pass

    @property
    def feed_port(self) -> int | None:
        return self._ws_feeds[0].port if self._ws_feeds else None

    # -------------------------------------------------------------------- loop
    def run(self, stop: threading.Event) -> None:
        if self._t_start is None:
            self.start()
        try:
            if self.input_kind == "vmc":
                self._run_udp(stop)
            else:
                self._run_queue(stop)
        finally:
            self._t_stop = time.perf_counter()

    def _run_udp(self, stop) -> None:
        import select

        sock = self._udp_in
        feed = self.parser.feed
        stats = self.parser.stats
        forward = self.config.forward_bones and bool(self.vmc_dests)
        send = self._udp_out.sendto
        poller = select.poll()
        poller.register(sock, select.POLLIN)
        wait_ms = int(1000 * min(0.05, 1.0 / self.config.idle_hz))
        n_check = 0
        while not stop.is_set():
            if not poller.poll(wait_ms):
                self._maybe_idle()
                continue
            # read the first datagram and everything already queued behind it (non-blocking
            # socket), then run the pipeline once on the newest complete frame
            frame = None
            for _ in range(512):
                try:
                    data = sock.recv(65536)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    break
                bad_before = stats.malformed
                f = feed(data, time.perf_counter())
                if forward and stats.malformed == bad_before:
                    for d in self.vmc_dests:
                        self._send(send, data, d)
                if f is not None:
                    self._seen(f)
                    if frame is not None:
                        self.dropped_superseded += 1
                    frame = f
            if frame is not None:
                self._process(frame)
            if not poller.poll(0):  # idle frames only when nothing is waiting (e.g. a garbage flood)
                self._maybe_idle()
            n_check += 1
            if n_check % 256 == 0:
                self.rss_peak = max(self.rss_peak, read_rss_bytes())

    def _run_queue(self, stop) -> None:
        q = self._queue
        timeout = min(0.05, 1.0 / self.config.idle_hz)
        n_check = 0
        while not stop.is_set():
            try:
                frame = q.get(timeout=timeout)
            except queue.Empty:
                self._maybe_idle()
                continue
            self._seen(frame)
            while True:  # newest wins
                try:
                    newer = q.get_nowait()
                except queue.Empty:
                    break
                self._seen(newer)
                self.dropped_superseded += 1
                frame = newer
            self._process(frame)
            self._maybe_idle()
            n_check += 1
            if n_check % 256 == 0:
                self.rss_peak = max(self.rss_peak, read_rss_bytes())

    def _seen(self, frame) -> None:
        """Every complete frame received, processed or superseded, in arrival order: a gap is
        an interval between received frames (sender time, else arrival time) over gap_s, not a
        pause of this loop (frames superseded while the machine was busy are no gap)."""
        prev = self._seen_last
        if prev is not None:
            d = None
            if self.config.clock == "auto" and frame.t_sender_s is not None and prev[0] is not None:
                d = frame.t_sender_s - prev[0]
                if d <= 0.0:
                    d = None  # sender restarted: arrival time decides
            if d is None:
                d = frame.t_recv_s - prev[1]
            if d > self.config.gap_s:
                self._pending_gap = True
        self._seen_last = (frame.t_sender_s, frame.t_recv_s)

    def _session_time(self, frame) -> float:
        """Pipeline time of a frame about to be processed (see the module docstring)."""
        if self._last_recv is None:
            return 0.0
        d_recv = frame.t_recv_s - self._last_recv
        dt = d_recv
        if (not self._pending_gap and self.config.clock == "auto" and frame.t_sender_s is not None
                and self._last_sender is not None):
            d = frame.t_sender_s - self._last_sender
            if 0.0 < d <= d_recv + 1.0:  # sender clock, unless it restarted or leapt ahead
                dt = d
        return self._t_session_last_frame + dt

    def _get_engine(self, frame):
        if self.engine is None:
            if self._engine_factory is not None:
                self.engine = self._engine_factory(frame)
            else:
                from winded.live.engine import StreamingPipeline

                self.engine = StreamingPipeline.from_first_frame(self.character, frame, gap_s=self.config.gap_s,
                                                                 on_notice=self.on_notice)
            if self.livelink_dests:
                self.engine.want_head = True
        return self.engine

    def _process(self, frame) -> None:
        self.frames_in += 1
        t = self._session_time(frame)
        engine = self.engine
        if engine is not None and engine.t_last_s is not None:
            if engine.in_gap:  # idle frames moved the clock on: resume after them
                t = max(t, engine.t_last_s + 1e-3)
            elif t - engine.t_last_s < 1e-3:  # closer than 1 ms (a burst): keep the pose, skip the step
                self.dropped_too_close += 1
                return
        gap = self._pending_gap
        self._pending_gap = False
        try:
            engine = self._get_engine(frame)
            out = engine.push(frame, t, gap=gap)
        except WindedError as e:  # e.g. a first frame without legs: wait for a usable one
            self.rejected_frames += 1
            msg = str(e)
            if msg not in self._rejections and len(self._rejections) < 100:
                self._rejections.add(msg)
                self.on_notice(f"skipping frame: {msg}")
            return
        except (ArithmeticError, ValueError, IndexError) as e:
            # a frame that trips a stage (degenerate pose...): a live node must not stop for
            # one frame; the first traceback of each kind is shown, every one is counted
            self.rejected_frames += 1
            key = f"{type(e).__name__}: {e}"
            if key not in self._rejections and len(self._rejections) < 100:
                import traceback

                self._rejections.add(key)
                self.on_notice("skipping frame after an internal error:\n" + traceback.format_exc().rstrip())
            return
        self._last_recv = frame.t_recv_s
        self._last_sender = frame.t_sender_s
        self._t_session_last_frame = t
        if out is None:
            return
        t_echo = frame.t_sender_s if frame.t_sender_s is not None else t
        self._emit(out, t_echo)
        self._last_echo = (t_echo, t)
        self.frames_out += 1
        i = self._lat_n % LATENCY_RING
        self._lat[i] = time.perf_counter() - frame.t_recv_s
        self._lat_n += 1

    def _maybe_idle(self) -> None:
        engine = self.engine
        if engine is None or self._last_recv is None or self._seen_last is None:
            return
        now = time.perf_counter()
        silent = now - self._seen_last[1]
        if silent < self.config.gap_s or now - self._last_idle < 1.0 / self.config.idle_hz:
            return
        self._last_idle = now
        t = self._t_session_last_frame + (now - self._last_recv)
        if engine.t_last_s is not None and t <= engine.t_last_s:
            return
        out = engine.idle(t)
        # the echoed time goes on from the last frame's (its sender's clock, which the session
        # clock can fall behind of when this machine was too busy to read for a while)
        echo, t_frame = self._last_echo if self._last_echo is not None else (t, t)
        self._emit(out, echo + (t - t_frame))
        self.idle_frames_out += 1

    def _performer_face(self):
        """The performer's latest face (52,) for `--layer`, or None when none has come within
        FACE_STALE_S (then winded's own face goes out, as without --layer)."""
        fi = self.face_input
        if fi is not None and fi.latest is not None:
            face, t = fi.latest.arkit(), fi.latest_recv_s
        elif isinstance(self.parser, VmcParser) and self.parser.face is not None:
            face, t = self.parser.face, self.parser.face_recv_s
        else:
            return None
        return face if time.perf_counter() - t <= FACE_STALE_S else None

    def _layered(self, out):
        face = self._performer_face()
        if face is None:
            return out
        rr = out.respiration_rate_bpm
        if math.isfinite(out.ventilation_l_min):
            tidal = out.ventilation_l_min / max(rr, 1e-6)
        else:  # the native pipeline reports no ventilation: tidal volume from NHR, rest to full
            from winded.breath import TIDAL_FULL_L
            from winded.layer import TIDAL_REST_L
            tidal = TIDAL_REST_L + float(np.clip(out.nhr, 0, 1)) * (TIDAL_FULL_L - TIDAL_REST_L)
        arkit = self._layer.step(out.t_s, face, out.arkit, rr_bpm=rr, nhr=out.nhr, tidal_l=tidal)
        return dataclasses.replace(out, arkit=arkit)

    def _emit(self, out, t_echo: float) -> None:
        if self._layer is not None:
            out = self._layered(out)
        send = self._udp_out.sendto
        if self.vmc_dests:
            data = self._blend.encode(out.arkit, t_echo)
            for d in self.vmc_dests:
                self._send(send, data, d)
        if self.livelink_dests:
            if out.head_ypr is not None:
                self._last_head = out.head_ypr  # idle frames: the pose holds
            data = self._livelink.encode(out.arkit, out.t_s, self._last_head)
            for d in self.livelink_dests:
                self._send(send, data, d)
        if self.osc_dests:
            c = out.components
            vals = (c[0], c[1], c[2], c[3], out.nhr, out.hr_bpm)
            packets = self._params.encode(vals)
            for d in self.osc_dests:
                for p in packets:
                    self._send(send, p, d)
        if self._ws_feeds:
            text = hello = None
            for srv in self._ws_feeds:
                if srv.clients:
                    if text is None:
                        msg = out.to_json(t_echo)
                        text = json.dumps(msg, separators=(",", ":"))
                    if hello is None and srv.needs_hello():
                        hello = self._hello(msg)
                    srv.broadcast(text, hello)
        if self.recorder is not None:
            self.recorder.write(out.t_s, (out.power_w_per_kg, out.nhr, out.hr_bpm), out.components, out.arkit)

    def _hello(self, msg: dict) -> str | None:
        """The feed message with the skeleton (bone names, parents), for a new client."""
        engine = self.engine
        bones, parents = getattr(engine, "bones", None), getattr(engine, "parents", None)
        if bones is None or parents is None:
            return None
        return json.dumps({**msg, "skeleton": {"bones": list(bones), "parents": [int(p) for p in parents]}},
                          separators=(",", ":"))

    def _send(self, send, data, dest) -> None:
        try:
            if dest[0] == "v6":
                self._udp_out6.sendto(data, dest[1:])
            else:
                send(data, dest)
        except OSError:
            self.send_errors += 1  # e.g. ICMP port unreachable: the receiver is not up yet

    # -------------------------------------------------------------------- end
    def latencies_ms(self) -> np.ndarray:
        n = min(self._lat_n, LATENCY_RING)
        return self._lat[:n] * 1e3

    def summary(self) -> dict:
        lat = self.latencies_ms()
        st = self.parser.stats if self.parser is not None else None
        if self._kernel_drops_final is not None:
            kdrops = self._kernel_drops_final
        else:
            kdrops = kernel_drops(self._udp_in) if self._udp_in is not None else 0
        self.rss_peak = max(self.rss_peak, read_rss_bytes())
        end = self._t_stop or time.perf_counter()
        pct = {f"p{q}": float(np.percentile(lat, q)) for q in (50, 90, 99)} if lat.size else {}
        return {
            "input": f"{self.input_kind}://{self.input_address[0]}:{self.input_address[1]}",
            "duration_s": (end - self._t_start) if self._t_start else 0.0,
            "packets_in": st.packets if st else 0,
            "frames_in": self.frames_in,
            "frames_out": self.frames_out,
            "idle_frames_out": self.idle_frames_out,
            "dropped": self.dropped_superseded + self.dropped_queue + self.dropped_too_close + kdrops,
            "dropped_superseded": self.dropped_superseded,
            "dropped_queue": self.dropped_queue,
            "dropped_too_close": self.dropped_too_close,
            "dropped_kernel": kdrops,
            "malformed": st.malformed if st else 0,
            "malformed_reasons": dict(st.malformed_reasons) if st else {},
            "unknown_addresses": st.unknown_addresses if st else 0,
            "unknown_bones": list(self.parser.unknown_bone_names) if self.parser else [],
            "gaps": self.engine.gaps if self.engine is not None else 0,
            "send_errors": self.send_errors,
            "rejected_frames": self.rejected_frames,
            "latency_ms": {**pct, "max": float(lat.max()) if lat.size else None, "n": int(lat.size)},
            "rss_start_mb": self.rss_start / 2**20,
            "rss_peak_mb": self.rss_peak / 2**20,
            "recorded_rows": self.recorder.rows if self.recorder is not None else 0,
            "ws_origins_refused": sum(srv.origins_refused for srv in self._ws_servers.values()),
            **({"layer": {"speech_frames": self._layer.speech_frames, "inhalations": self._layer.inhalations,
                          "faces_in_vmc": self.parser.stats.blend_frames if isinstance(self.parser, VmcParser) else 0}}
               if self._layer is not None else {}),
            **({"livelink_in": {"packets": self.face_input.packets, "malformed": self.face_input.malformed,
                                "relayed": self.face_input.relayed, "subjects": dict(self.face_input.subjects)}}
               if self.face_input is not None else {}),
        }

    def close(self, *, keep_recording: bool = True) -> None:
        if self._closed:
            return
        self._closed = True
        if self._udp_in is not None:
            self._kernel_drops_final = kernel_drops(self._udp_in)
        for srv in self._ws_servers.values():
            srv.stop()
        if self.face_input is not None:
            self.face_input.stop()
        for s in (self._udp_in, self._udp_out, getattr(self, "_udp_out6", None)):
            if s is not None:
                s.close()
        if self.recorder is not None:
            if keep_recording:
                self.recorder.close()
            else:
                self.recorder.abort()


def format_summary(s: dict) -> str:
    lat = s["latency_ms"]
    if lat.get("n"):
        lat_txt = (f"latency packet-in to blend-out: median {lat['p50']:.2f} ms, p90 {lat['p90']:.2f} ms, "
                   f"p99 {lat['p99']:.2f} ms, max {lat['max']:.2f} ms over {lat['n']} frames")
    else:
        lat_txt = "latency: no frames processed"
    lines = [
        f"winded live: {s['duration_s']:.1f} s on {s['input']}",
        f"frames in {s['frames_in']}, out {s['frames_out']} (+{s['idle_frames_out']} idle during {s['gaps']} gap(s)); "
        f"packets {s['packets_in']}",
        f"dropped {s['dropped']} (superseded {s['dropped_superseded']}, queue {s['dropped_queue']}, "
        f"too close {s['dropped_too_close']}, kernel {s['dropped_kernel']}); malformed {s['malformed']}; "
        f"unknown addresses {s['unknown_addresses']}; frames rejected by the pipeline {s['rejected_frames']}",
        lat_txt,
        f"memory RSS {s['rss_start_mb']:.0f} MB at start, peak {s['rss_peak_mb']:.0f} MB",
    ]
    if s["unknown_bones"]:
        lines.append("unknown bones (ignored): " + ", ".join(s["unknown_bones"][:20]))
    if s["malformed_reasons"]:
        lines.append("malformed: " + "; ".join(f"{k} x{v}" for k, v in sorted(s["malformed_reasons"].items(), key=lambda kv: -kv[1])[:6]))
    if s["recorded_rows"]:
        lines.append(f"recorded {s['recorded_rows']} rows")
    if "livelink_in" in s:
        f = s["livelink_in"]
        lines.append(f"livelink input: {f['packets']} packets, {f['malformed']} malformed, {f['relayed']} relayed; "
                     f"subjects {', '.join(sorted(f['subjects'])) or '(none)'}")
    if s.get("ws_origins_refused"):
        lines.append(f"refused {s['ws_origins_refused']} WebSocket connection(s) from other web sites (--allow-origin)")
    return "\n".join(lines)
