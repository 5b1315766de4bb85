"""JSON over WebSocket: a game engine's skeleton in (local rotations, or world positions
only), the live JSON feed out, VMC blend shapes to a python-osc listener; malformed messages
counted and skipped.  Real sockets on loopback, the live loop in a thread, always stopped."""
from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest
from websockets.sync.client import connect

from conftest import MOCAP
from winded.character import Character
from winded.humanoid import map_humanoid
from winded.live.replay import vmc_clip
from winded.live.server import LiveConfig, LiveServer
from winded.live.vmc import winded_to_unity_positions, winded_to_unity_quaternions
from winded.motion.bvh import load_bvh
from winded.retarget import ARKIT_NAMES

CLIP = MOCAP / "cmu_max" / "131_03.bvh"
N_FRAMES = 240  # 2 s of the clip at 120 fps, sent in real time


@pytest.fixture(scope="module")
def clip():
    motion = load_bvh(CLIP, skip_frames="auto")
    h = map_humanoid(motion.skeleton)
    return motion, h, vmc_clip(motion, h)


class Live:
    """A LiveServer running in a thread; stopped on exit."""

    def __init__(self, config):
        self.notices = []
        self.server = LiveServer(Character(), config, on_notice=self.notices.append)
        self.server.start()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.server.run, args=(self.stop,), daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join(10)
        self.server.close()
        assert not self.thread.is_alive()


def _local_messages(vclip, n, *, positions=True):
    """Unity-space local-pose messages as a game engine would send them (bones as a list)."""
    p = winded_to_unity_positions(vclip.local_positions_m[:n])
    q = winded_to_unity_quaternions(vclip.local_rotations_xyzw[:n])
    for f in range(n):
        bones = []
        for b, name in enumerate(vclip.bone_names):
            entry = {"name": name, "rotation": q[f, b].tolist()}
            if positions:
                entry["position"] = p[f, b].tolist()
            bones.append(entry)
        yield json.dumps({"type": "pose", "t_s": f * vclip.dt_s, "mode": "local", "space": "unity", "bones": bones})


def _send_paced(ws, messages, fps=120.0):
    t0 = time.perf_counter()
    for k, m in enumerate(messages):
        delay = t0 + k / fps - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        ws.send(m)


def _wait_until(condition, timeout_s=60.0):
    """Poll `condition()` until true or the (generous: a busy machine) deadline; returns its last value."""
    deadline = time.monotonic() + timeout_s
    while not (ok := condition()) and time.monotonic() < deadline:
        time.sleep(0.02)
    return ok


def _accounted(live, n):
    """Every one of the n frames sent processed or superseded (counted)."""
    s = live.server.summary()
    return s["frames_in"] + s["dropped"] >= n


def _collect_feed(port, out, stop):
    with connect(f"ws://127.0.0.1:{port}", open_timeout=5) as ws:
        out.append("connected")
        while not stop.is_set():
            try:
                out.append(json.loads(ws.recv(timeout=0.1)))
            except TimeoutError:
                continue


def test_local_pose_over_websocket_drives_the_feed_and_matches_the_vmc_path(clip):
    motion, h, vclip = clip
    cfg = LiveConfig(input_url="ws://127.0.0.1:0", outputs=("ws://127.0.0.1:0",))
    feed, feed_stop = [], threading.Event()
    with Live(cfg) as live:
        reader = threading.Thread(target=_collect_feed, args=(live.server.feed_port, feed, feed_stop), daemon=True)
        reader.start()
        deadline = time.time() + 5
        while not feed and time.time() < deadline:
            time.sleep(0.01)
        with connect(f"ws://127.0.0.1:{live.server.input_address[1]}", open_timeout=5) as ws:
            _send_paced(ws, _local_messages(vclip, N_FRAMES))
        # every frame handled, the newest (the last sent) processed, then (after the 0.5 s gap
        # threshold) idle frames in the feed
        t_last = round((N_FRAMES - 1) * vclip.dt_s, 6)
        _wait_until(lambda: _accounted(live, N_FRAMES) and any(
            isinstance(m, dict) and abs(m.get("t_pose_s", -1) - t_last) < 1e-5 for m in feed)
            and isinstance(feed[-1], dict) and feed[-1].get("at_rest"))
        feed_stop.set()
        reader.join(5)
        summary = live.server.summary()
    frames = [m for m in feed if isinstance(m, dict)]
    print(f"websocket local: {summary['frames_in']} frames in, {summary['frames_out']} out, "
          f"{len(frames)} feed messages, latency median {summary['latency_ms'].get('p50', float('nan')):.2f} ms")
    # frames that queue up while the machine is busy are superseded by newer ones (counted): every
    # frame is processed or superseded, how many of each depends on the load (bench/ measures speed)
    assert summary["malformed"] == 0 and summary["frames_in"] >= 1
    assert summary["frames_in"] + summary["dropped"] == N_FRAMES
    assert len(frames) >= summary["frames_out"] - 2
    moving = [f for f in frames if not f["at_rest"]]
    assert frames[-1]["at_rest"]  # after the client stopped: idle frames, the body at rest
    last = moving[-1]
    assert last["type"] == "frame" and set(last["arkit"]) == set(ARKIT_NAMES)
    assert set(last["components"]) == {"mouth_stretch", "mouth_open", "eye_squint", "brows"}
    assert all(0.0 <= v <= 1.0 for f in frames for v in f["arkit"].values())
    # the feed echoes the pose time sent by the client
    assert last["t_pose_s"] == pytest.approx((N_FRAMES - 1) * vclip.dt_s, abs=1e-6)
    # same numbers as the VMC path on the same poses (in-process engine): the poses the live
    # node processed (on a busy machine, the others were superseded), at their times
    from winded.live.engine import StreamingPipeline
    from winded.live.vmc import BoneEncoder, VmcParser

    # and with the live node's gaps: where the machine kept the stream silent for over gap_s
    # (idle frames in the feed between two moving frames), the body rested and the mechanics
    # restarted (docs/live.md): power 0 at the frame after (seen at load 15-23, busy_suite run 1)
    processed, rested = [], False
    for m in frames:
        if m["at_rest"]:
            rested = bool(processed)
            continue
        f = int(round(m["t_pose_s"] / vclip.dt_s))
        if not processed or f > processed[-1][0]:
            processed.append((f, rested))
        rested = False
    enc, parser = BoneEncoder(vclip.bone_names), VmcParser()
    eng = None
    for f, gap in processed:
        fr = parser.feed(enc.encode(np.zeros(3), np.array([0, 0, 0, 1.0]), vclip.local_positions_m[f],
                                    vclip.local_rotations_xyzw[f], f * vclip.dt_s), 0.0)
        eng = eng or StreamingPipeline.from_first_frame(Character(), fr)
        ref = eng.push(fr, f * vclip.dt_s, gap=gap or None)
    assert last["nhr"] == pytest.approx(ref.nhr, abs=0.003)
    assert last["power_w_per_kg"] == pytest.approx(ref.power_w_per_kg, rel=0.25, abs=0.3)


def test_world_positions_only_and_rotations_only_messages(clip):
    """An engine that only knows joint positions (world mode) or only rotations (local mode
    with the default humanoid's offsets) still gets a face."""
    motion, h, vclip = clip
    joints = [h.index[b[:1].lower() + b[1:]] for b in vclip.bone_names]
    n = 150
    world = motion.positions_m[:n, joints]  # right-handed, metres
    results = {}
    for kind in ("world", "rotations_only"):
        osc = _Listener()
        cfg = LiveConfig(input_url="ws://127.0.0.1:0", outputs=(f"vmc://127.0.0.1:{osc.port}",))
        try:
            with Live(cfg) as live:
                if kind == "world":
                    msgs = (json.dumps({"t_s": f * vclip.dt_s, "mode": "world", "space": "right_handed",
                                        "bones": {n: {"position": world[f, b].tolist()} for b, n in enumerate(vclip.bone_names)}})
                            for f in range(n))
                else:
                    msgs = _local_messages(vclip, n, positions=False)
                with connect(f"ws://127.0.0.1:{live.server.input_address[1]}", open_timeout=5) as ws:
                    _send_paced(ws, msgs)
                _wait_until(lambda: _accounted(live, n) and osc.frames >= live.server.summary()["frames_out"] - 1)
                results[kind] = (live.server.summary(), live.server.engine, list(live.notices))
        finally:
            osc.close()
        s, eng, notices = results[kind]
        # the rest superseded (counted) on a busy machine
        assert s["malformed"] == 0 and s["frames_out"] >= 1 and s["frames_in"] + s["dropped"] == n
        assert osc.frames >= s["frames_out"] - 1  # blend bundles arrived over UDP
        assert eng.mode == ("world" if kind == "world" else "local")
    # the default humanoid was used (and said so) for the rotations-only client
    assert any("default humanoid" in n for n in results["rotations_only"][2])
    # world mode derives bone rotations from positions: effort comparable to the full pose
    e_world = results["world"][1]
    assert e_world._last_out.power_w_per_kg > 0
    print(f"world-positions client: last power {e_world._last_out.power_w_per_kg:.2f} W/kg, "
          f"rotations-only client: {results['rotations_only'][1]._last_out.power_w_per_kg:.2f} W/kg")


class _Listener:
    """Counts VMC blend bundles (python-osc server)."""

    def __init__(self):
        from pythonosc.dispatcher import Dispatcher
        from pythonosc.osc_server import BlockingOSCUDPServer

        self.frames = 0
        d = Dispatcher()
        d.map("/VMC/Ext/Blend/Apply", self._apply)
        self.server = BlockingOSCUDPServer(("127.0.0.1", 0), d)
        self.port = self.server.server_address[1]
        self.thread = threading.Thread(target=self.server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
        self.thread.start()

    def _apply(self, *a):
        self.frames += 1

    def close(self):
        self.server.shutdown()
        self.server.server_close()


def test_malformed_websocket_messages_are_counted_and_skipped(clip):
    motion, h, vclip = clip
    good = list(_local_messages(vclip, 40))
    bad = [
        "not json at all",
        "[1, 2, 3]",
        json.dumps({"type": "hello"}),
        json.dumps({"t_s": 1.0, "bones": {}}),                                   # no Hips
        json.dumps({"t_s": 1.0, "bones": {"Hips": {"position": [0, 1, 0]}}}),    # local mode needs rotations
        json.dumps({"t_s": 1.0, "bones": {"Hips": {"rotation": [0, 0, 0]}}}),     # 3 numbers
        '{"t_s": 1.0, "bones": {"Hips": {"rotation": [NaN, 0, 0, 1]}}}',          # NaN
        json.dumps({"t_s": "soon", "bones": {"Hips": {"rotation": [0, 0, 0, 1]}}}),
        json.dumps({"mode": "sideways", "bones": {}}),
        json.dumps({"bones": {"Hips": {"rotation": [0, 0, 0, 0]}}}),              # zero quaternion
        b"\xff\xfe binary garbage",
        '{"bones": {"Hips": {"rotation": [1' + "0" * 400 + ', 0, 0, 1]}}}',     # an int too big for a float
        "[" * 100000 + "]" * 100000,                                              # deep nesting
    ]
    import socket

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    # --in and --out on one port: one server takes the poses and sends the feed back
    cfg = LiveConfig(input_url=f"ws://127.0.0.1:{port}", outputs=(f"ws://127.0.0.1:{port}",))
    feed = []
    with Live(cfg) as live:
        with connect(f"ws://127.0.0.1:{port}", open_timeout=5) as ws:
            _send_paced(ws, good[:20])
            for m in bad:
                ws.send(m)
            unknown = json.loads(good[20])
            unknown["bones"].append({"name": "Tail1", "rotation": [0, 0, 0, 1]})
            for _ in range(5):
                ws.send(json.dumps(unknown))
            _send_paced(ws, good[21:])
            _wait_until(lambda: _accounted(live, 40) and live.server.summary()["malformed"] >= len(bad))
            try:
                while True:
                    feed.append(json.loads(ws.recv(timeout=0.2)))
            except TimeoutError:
                pass
        time.sleep(0.1)
        s = live.server.summary()
        notices = list(live.notices)
    print(f"websocket fuzz: malformed {s['malformed']} of {len(bad)}: {s['malformed_reasons']}")
    assert s["malformed"] == len(bad)
    assert s["unknown_bones"] == ["Tail1"] and sum("Tail1" in n for n in notices) == 1
    assert s["frames_out"] >= 1 and s["frames_in"] + s["dropped"] >= 40  # the stream went on
    assert len(feed) >= s["frames_out"] and all(f["type"] == "frame" for f in feed)  # (+ idle frames)


def test_feed_refuses_pages_from_other_web_sites_and_counts_them():
    """A browser names the page that opens a WebSocket; a page on any other site must not be
    able to read the feed or inject poses on a loopback port.  Real handshakes over loopback."""
    from websockets.exceptions import InvalidStatus

    from winded.errors import ParameterError
    from winded.live.server import format_summary
    from winded.live.ws import origin_allowed

    cfg = LiveConfig(input_url="ws://127.0.0.1:0", outputs=("ws://127.0.0.1:0",),
                     allow_origins=("http://studio.example:8080/",))
    with Live(cfg) as live:
        port = live.server.feed_port
        url = f"ws://127.0.0.1:{port}"
        for origin in (None, "http://127.0.0.1:8765", "http://localhost:9000", "http://[::1]:8765",
                       "http://studio.example:8080"):  # programs, the preview page, the allowed site
            with connect(url, origin=origin, open_timeout=5) as ws:
                ws.ping().wait(5)
        for origin in ("https://evil.example", "http://127.0.0.1.evil.example", "null",
                       "http://studio.example:8081"):
            with pytest.raises(InvalidStatus) as err:
                connect(url, origin=origin, open_timeout=5)
            assert err.value.response.status_code == 403
            assert b"--allow-origin" in err.value.response.body
        # the pose input port is guarded the same way
        with pytest.raises(InvalidStatus):
            connect(f"ws://127.0.0.1:{live.server.input_address[1]}", origin="https://evil.example", open_timeout=5)
    summary = live.server.summary()
    assert summary["ws_origins_refused"] == 5
    assert "refused 5 WebSocket connection(s)" in format_summary(summary)
    assert sum("refused a browser page from 'https://evil.example'" in n for n in live.notices) == 2  # once per server
    # the rule itself, and bad --allow-origin values
    assert origin_allowed("http://10.0.0.5:8765", bind_host="10.0.0.5")
    assert not origin_allowed("http://10.0.0.5:8765", bind_host="0.0.0.0")
    assert origin_allowed("https://anything.example", ("*",))
    assert not origin_allowed("http://127.0.0.1:99999")  # malformed port
    for bad in ("studio.example", "ftp://studio.example", "http://studio.example/page"):
        with pytest.raises(ParameterError, match="--allow-origin"):
            LiveConfig(allow_origins=(bad,))
