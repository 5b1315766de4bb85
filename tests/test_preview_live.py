"""The preview page in live mode, end to end over real sockets: `winded replay` streams a shared
CMU clip as VMC bones to a `winded live --out ws://...` process, the preview page (Debian's
chromium through Playwright) shows the feed: the head's morph weights follow the streamed ARKit
weights, the scrolling NHR / HR / component plots grow, the body view draws the streamed
skeleton; the page reconnects when `winded live` restarts, and says so plainly when nothing
listens at the address.  Every subprocess is bounded (--duration) and stopped at the end."""
from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
from playwright.sync_api import sync_playwright

from conftest import MOCAP

CLIP = MOCAP / "cmu_max" / "131_03.bvh"  # hops, 9.2 s at 120 fps
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run"]
WINDED = [sys.executable, "-m", "winded"]
LONG_MS = 120_000  # deadline of a wait for the page: generous, the machine may be busy (no fixed waits)


def free_port(kind=socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_live(vmc_port: int, ws_port: int, duration_s: float = 180.0) -> subprocess.Popen:
    proc = subprocess.Popen(WINDED + ["live", "--in", f"vmc://127.0.0.1:{vmc_port}", "--out", f"ws://127.0.0.1:{ws_port}",
                                      "--duration", str(duration_s), "-q"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60  # generous: a busy machine
    while time.monotonic() < deadline:  # until its feed server listens
        if proc.poll() is not None:
            raise RuntimeError(f"winded live exited: {proc.stderr.read()}")
        try:
            socket.create_connection(("127.0.0.1", ws_port), timeout=0.2).close()
            return proc
        except OSError:
            time.sleep(0.05)
    proc.kill()
    raise RuntimeError("winded live did not start listening")


def stop(proc: subprocess.Popen | None) -> None:
    if proc is None or proc.poll() is not None:
        return
    proc.send_signal(signal.SIGINT)  # a clean stop (the summary), then the hard way
    try:
        proc.wait(5)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(5)


@pytest.fixture(scope="module")
def ports():
    return {"vmc": free_port(socket.SOCK_DGRAM), "ws": free_port()}


@pytest.fixture(scope="module")
def server(ports):
    from winded.character import Character
    from winded.pipeline import ClipSpec
    from winded.preview.model import PreviewModel
    from winded.preview.server import PreviewServer

    # the offline session is the short clip itself; the page is told the feed's address the
    # way `winded preview --live ws://...` tells it (in /api/status)
    model = PreviewModel([ClipSpec(path=CLIP)])
    srv = PreviewServer(model, Character(), port=0, log=lambda m: None,
                        live_url=f"ws://127.0.0.1:{ports['ws']}").start()
    yield srv
    srv.close()


@pytest.fixture(scope="module")
def browser():
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_ARGS)
        yield b
        b.close()


def page_error(m) -> bool:
    # the page's errors; not the browser's own line for each refused WebSocket attempt (the
    # retries while `winded live` restarts), nor the GL driver's performance notes
    if "WebSocket connection to" in m.text and "ERR_CONNECTION_REFUSED" in m.text:
        return False
    return m.type == "error" or (m.type == "warning" and "GL Driver Message" not in m.text)


def open_page(browser, url):
    pg = browser.new_page(viewport={"width": 1280, "height": 800})
    pg.console_errors, pg.sockets = [], []
    pg.on("console", lambda m: pg.console_errors.append(f"{m.type}: {m.text}") if page_error(m) else None)
    pg.on("pageerror", lambda e: pg.console_errors.append(f"pageerror: {e}"))
    pg.on("websocket", lambda ws: pg.sockets.append(ws.url))
    pg.goto(url)
    pg.wait_for_selector("body[data-ready='1']", timeout=LONG_MS)
    return pg


PROBE = """() => { const w = window.winded, L = w.live;
  return {state: L.state, frames: L.frames, connects: L.connects, sessions: L.sessions, t: L.last && L.last.t_s,
          arkit: L.last && L.last.arkit, shown: L.shown, head: w.headWeights(), joints: L.joints, skeleton: L.skeleton,
          bodyShown: L.bodyShown, nhr: w.plotted('nhr'), hr: w.plotted('hr_bpm'), stretch: w.plotted('mouth_stretch'),
          squint: w.plotted('eye_squint'), times: w.plottedTime(), status: document.getElementById('live-status').textContent}; }"""


def test_page_shows_the_live_feed_and_reconnects(server, browser, ports):
    live = replay = live2 = None
    try:
        live = start_live(ports["vmc"], ports["ws"])
        page = open_page(browser, server.url)
        assert page.evaluate("window.winded.mode") == "live"
        page.wait_for_function("window.winded.live.state === 'connected'", timeout=LONG_MS)
        # before any pose the body view says it waits; the feed has not sent a frame yet
        assert page.evaluate("window.winded.live.frames") == 0
        assert not page.is_hidden("#body-note")
        replay = subprocess.Popen(WINDED + ["replay", str(CLIP), "--out", f"vmc://127.0.0.1:{ports['vmc']}", "--loop", "10", "-q"],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        page.wait_for_function("window.winded.live.frames > 60 && window.winded.plotted('nhr').length > 10", timeout=LONG_MS)
        first = page.evaluate(PROBE)
        t_first = time.perf_counter()
        # more of the stream (how fast it comes depends on the machine's load: no fixed wait)
        page.wait_for_function(f"""(() => {{ const w = window.winded, L = w.live;
            return L.frames > {first['frames'] + 50} && L.last.t_s > {first['t'] + 1.0}
                && ['nhr', 'hr_bpm', 'mouth_stretch', 'eye_squint'].every(k => w.plotted(k).length > {len(first['nhr'])}); }})()""",
                               timeout=LONG_MS)
        second = page.evaluate(PROBE)
        dt_probe = time.perf_counter() - t_first

        assert second["state"] == "connected" and second["connects"] == 1
        assert second["frames"] > first["frames"] + 50
        assert second["t"] > first["t"] + 1.0
        # the head follows the streamed ARKit weights: it moves, and it shows a frame of this stream
        moved = max(abs(second["head"][n] - first["head"][n]) for n in second["head"])
        assert moved > 0.01, moved
        for snap in (second,):
            mapped = [n for n in snap["head"] if n in snap["arkit"]]
            assert len(mapped) >= 15  # the built-in head: 19 ARKit targets
            # the head holds exactly the weights of the message applied at the last animation
            # frame (float32 morph influences), one received after the first probe; how many
            # messages that is behind the newest depends on the machine's load (up to 0.07 in the
            # weights once beside two busy loops), so the test does not ask for the newest
            shown = snap["shown"]
            assert first["t"] < shown["t_s"] <= snap["t"]
            err = max(abs(snap["head"][n] - shown["arkit"][n]) for n in mapped)
            assert err < 1e-6, err
        # the scrolling plots grow with the stream, and show its values
        for key in ("nhr", "hr", "stretch", "squint"):
            assert len(second[key]) > len(first[key]), key
        assert 0 < second["nhr"][-1] <= 1 and 40 < second["hr"][-1] < 220
        nhr = np.array(second["nhr"], dtype=float)
        assert nhr[-1] > nhr[0]  # hopping raises the heart rate
        assert np.ptp(np.array(second["stretch"], dtype=float)) > 0.005
        # the body view draws the streamed skeleton (the feed carries joint positions)
        assert second["bodyShown"] and page.is_hidden("#body-note")
        bones = second["skeleton"]["bones"]
        assert bones[0] == "Hips" and "Head" in bones and "LeftHand" in bones
        assert len(second["joints"]) == 3 * len(bones)
        assert np.abs(np.subtract(second["joints"], first["joints"])).max() > 0.01
        assert "connected" in second["status"] and "frames" in second["status"]

        # winded live restarts: the page says so, reconnects by itself and starts new plots
        stop(live)
        page.wait_for_function("window.winded.live.state === 'reconnecting'", timeout=LONG_MS)
        assert "reconnecting" in page.text_content("#live-status")
        live2 = start_live(ports["vmc"], ports["ws"])
        t_up = time.perf_counter()
        page.wait_for_function("window.winded.live.connects === 2", timeout=LONG_MS)
        t_reconnect = time.perf_counter() - t_up
        page.wait_for_function("window.winded.live.sessions === 1", timeout=LONG_MS)
        third = page.evaluate(PROBE)
        assert third["state"] == "connected" and third["frames"] > second["frames"]
        assert third["t"] < second["t"]  # the new session's clock
        # the plots restarted with the new session: its clock from 0, nothing of the old one
        times = np.array(third["times"])
        assert len(times) == len(third["nhr"]) > 0
        # (an old point left behind would show as time stepping back; how late the first new point
        # arrives depends on the machine's load: 1.02 s once at load 20)
        assert 0 <= times[0] <= third["t"] and np.all(np.diff(times) > 0) and times[-1] <= third["t"]
        # the page connected only to the address it was given
        assert set(page.sockets) == {f"ws://127.0.0.1:{ports['ws']}/"}
        assert page.console_errors == []
        rate = (second["frames"] - first["frames"]) / dt_probe
        print(f"\nlive page: {rate:.0f} feed frames/s received (replay sends 120/s), head moved by up to {moved:.3f}, "
              f"{len(second['nhr'])} points plotted after {second['t']:.1f} s; reconnected {t_reconnect:.2f} s "
              f"after the restarted feed listened")
        page.close()
    finally:
        for p in (replay, live, live2):
            stop(p)


def test_cannot_connect_status_and_back_to_the_session(server, browser):
    nobody = free_port()
    page = open_page(browser, server.url + f"?live=ws://127.0.0.1:{nobody}")
    page.wait_for_function("window.winded.live.state === 'error' && "
                           "document.getElementById('live-status').textContent.includes('cannot connect')", timeout=LONG_MS)
    text = page.text_content("#live-status")
    assert "cannot connect" in text and f"127.0.0.1:{nobody}" in text and "retrying" in text
    deadline = time.monotonic() + LONG_MS / 1000
    while len(page.sockets) < 2 and time.monotonic() < deadline:  # it retries
        page.wait_for_timeout(100)
    assert page.evaluate("window.winded.live.state") == "error"  # still trying, still saying so
    assert len(page.sockets) >= 2 and set(page.sockets) == {f"ws://127.0.0.1:{nobody}/"}
    # disconnecting returns to the offline session, unchanged
    page.click("#live-connect")
    assert page.evaluate("window.winded.mode") == "session"
    assert page.is_hidden("#live-status")
    assert len(page.evaluate("window.winded.plotted('nhr')")) == page.evaluate("window.winded.session.F")
    # the field: an address typed in and connected to
    n_before = len(page.sockets)
    page.fill("#live-url", f"ws://localhost:{nobody}")
    page.click("#live-connect")
    page.wait_for_function("window.winded.live.state === 'error'", timeout=LONG_MS)
    assert page.evaluate("window.winded.mode") == "live" and f"localhost:{nobody}" in page.text_content("#live-status")
    assert page.sockets[n_before:] and set(page.sockets[n_before:]) == {f"ws://localhost:{nobody}/"}
    assert page.console_errors == []
    page.close()

    # an address that is not ws:// is refused without any connection attempt
    page = open_page(browser, server.url + "?live=http://example.com:80/")
    page.wait_for_function("window.winded.live.state === 'error'", timeout=LONG_MS)
    assert "expected ws://HOST:PORT" in page.text_content("#live-status")
    page.wait_for_timeout(300)
    assert page.sockets == []
    page.close()


def test_preview_command_tells_the_page_the_live_address():
    import json
    import urllib.request

    for bad in ("http://127.0.0.1:8766", "ws://127.0.0.1", "ws://127.0.0.1:0"):
        r = subprocess.run(WINDED + ["preview", str(CLIP), "--live", bad, "--no-open", "--port", "0"],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, bad
        assert "--live" in r.stderr and "Traceback" not in r.stderr, r.stderr
    proc = subprocess.Popen(WINDED + ["preview", str(CLIP), "--live", "ws://127.0.0.1:8766/", "--no-open", "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("winded preview: http://127.0.0.1:"), line
        url = line.split(": ", 1)[1].strip()
        status = json.load(urllib.request.urlopen(url + "api/status", timeout=10))
        assert status["live"] == "ws://127.0.0.1:8766"
    finally:
        stop(proc)
        proc.stdout.close()
        proc.stderr.close()


def test_feed_carries_the_skeleton_and_its_joint_positions():
    """The feed's additions (docs/live.md): every client's first message describes the
    skeleton, every streamed frame carries the world joint positions (they are the clip's own,
    through VMC and the live forward kinematics), every frame EPOC; the older fields stay."""
    import json
    import threading

    from websockets.sync.client import connect

    from winded.character import Character
    from winded.humanoid import map_humanoid
    from winded.live.replay import replay, vmc_clip
    from winded.live.server import LiveConfig, LiveServer
    from winded.motion.bvh import load_bvh

    motion = load_bvh(CLIP, skip_frames="auto")
    vclip = vmc_clip(motion, map_humanoid(motion.skeleton))
    server = LiveServer(Character(), LiveConfig(input_url="vmc://127.0.0.1:0", outputs=("ws://127.0.0.1:0",)))
    server.start()
    stop = threading.Event()
    loop = threading.Thread(target=server.run, args=(stop,), daemon=True)
    loop.start()
    got = {"a": [], "b": []}

    def read(name, n):
        with connect(f"ws://127.0.0.1:{server.feed_port}", open_timeout=5) as ws:
            while len(got[name]) < n:
                got[name].append(json.loads(ws.recv(timeout=60)))

    try:
        a = threading.Thread(target=read, args=("a", 60), daemon=True)
        a.start()
        time.sleep(0.2)
        sender = threading.Thread(target=replay, args=(vclip, "127.0.0.1", server.input_address[1]),
                                  kwargs={"stop": stop, "loop": 100}, daemon=True)  # until stopped
        sender.start()
        a.join(120)
        b = threading.Thread(target=read, args=("b", 5), daemon=True)  # a client that comes later
        b.start()
        b.join(120)
    finally:
        stop.set()
        loop.join(10)
        server.close()
    for name in ("a", "b"):
        msgs = got[name]
        assert len(msgs) >= 5, name
        assert "skeleton" in msgs[0] and all("skeleton" not in m for m in msgs[1:]), name
    sk = got["a"][0]["skeleton"]
    assert sk["bones"] == list(vclip.bone_names) and sk["parents"] == vclip.parents.tolist()
    by_unity = {b: j for j, b in enumerate(vclip.bone_names)}
    hierarchy = map_humanoid(motion.skeleton)
    from winded.live.vmc import canonical_to_unity

    joints = np.array([hierarchy.index[c] for b in vclip.bone_names for c in hierarchy.index if canonical_to_unity(c) == b])
    checked = 0
    for m in got["a"]:
        assert {"t_s", "t_pose_s", "nhr", "hr_bpm", "components", "arkit", "events"} <= set(m)
        assert np.isfinite(m["epoc_ml_kg"]) and m["epoc_ml_kg"] >= 0
        if m["at_rest"]:
            continue
        J = np.array(m["joints_m"]).reshape(-1, 3)
        assert J.shape == (len(sk["bones"]), 3)
        # the pose time continues across the replay's loops (on a busy machine the 60th message
        # comes after the first loop): the clip frame is the index modulo the clip's length
        f = int(round(m["t_pose_s"] / vclip.dt_s)) % vclip.n_frames
        # the clip's own world positions of those bones (1 mm rounding, float32 FK)
        np.testing.assert_allclose(J, motion.positions_m[f, joints], atol=2e-3)
        checked += 1
    assert checked >= 30
    assert J[by_unity["Head"], 1] > J[by_unity["Hips"], 1] > J[by_unity["LeftFoot"], 1]


def test_a_feed_without_joint_positions_greys_the_body(server, browser):
    """A feed of an older `winded live` (no `skeleton`, no `joints_m`, no `epoc_ml_kg`), with a
    few broken messages among the frames: the face and the curves still follow, the body view is
    greyed with a note, the broken messages are skipped.  Its session clock starts at 100 s (a
    page joining a long session): the plots show the last 60 s, scrolling."""
    import json
    import threading

    from websockets.sync.server import serve

    from winded.live.engine import LiveFrame

    sent = []

    def frames(ws):
        for k in range(400):
            a = 0.5 + 0.5 * np.sin(np.arange(52) * 0.3 + k * 0.05)
            f = LiveFrame(t_s=100 + k / 60, components=np.array([0.3, 0.1, 0.2, 0.1]) * (1 + np.sin(k / 20)), arkit=a,
                          nhr=0.2 + k / 2000, hr_bpm=90 + k / 10, power_w_per_kg=3.0, respiration_rate_bpm=20.0,
                          fatigue=0.05, events={"breath_puff": 0.0, "gulp": 0.0})
            msg = f.to_json()
            assert "joints_m" not in msg and "epoc_ml_kg" not in msg  # what an older feed sent
            try:
                ws.send(json.dumps(msg))
                if k % 50 == 7:
                    ws.send("{not json")
                    ws.send(json.dumps({"type": "frame", "t_s": "late"}))
            except Exception:
                return
            sent.append(k)
            time.sleep(1 / 60)

    with serve(frames, "127.0.0.1", 0) as old_feed:
        port = old_feed.socket.getsockname()[1]
        threading.Thread(target=old_feed.serve_forever, daemon=True).start()
        page = open_page(browser, server.url + f"?live=ws://127.0.0.1:{port}")
        page.wait_for_function("window.winded.live.frames > 40", timeout=LONG_MS)
        first = page.evaluate(PROBE)
        page.wait_for_function(f"window.winded.plotted('nhr').length > {len(first['nhr']) + 20}", timeout=LONG_MS)
        # the probe and the plot's x range in one evaluate: the stream goes on between two calls
        # (0.6 s of it between two evaluates on a machine at load 20)
        snap = page.evaluate(f"() => ({{probe: ({PROBE})(), x: window.winded.live.xRange()}})")
        second, x_range = snap["probe"], snap["x"]
        live_state = page.get_attribute("#live-status", "data-state")
        malformed = page.evaluate("window.winded.live.malformed")
        note = page.text_content("#body-note")
        body_hidden = page.is_hidden("#body-note")
        page.close()
        old_feed.shutdown()
    assert live_state == "connected"
    assert not body_hidden and "no joint positions" in note
    assert second["bodyShown"] is False and second["joints"] is None
    assert max(abs(second["head"][n] - first["head"][n]) for n in second["head"]) > 0.01
    assert len(second["nhr"]) > len(first["nhr"]) + 20
    # the window ends at the newest frame, 60 s wide, and every plotted point is in it
    times = second["times"]
    assert abs(x_range[1] - second["t"]) < 0.5 and abs(x_range[1] - x_range[0] - 60) < 1e-6
    assert x_range[0] <= times[0] and times[-1] <= x_range[1] + 1e-6 and times[0] >= 100
    # the broken messages were skipped, not counted as frames
    assert malformed >= 2
    assert second["frames"] <= len(sent) + 1
