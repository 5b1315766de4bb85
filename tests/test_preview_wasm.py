"""The preview page computing the face itself (compute: in page): libwinded as WebAssembly in
headless Chromium (Debian's, through Playwright) against the real preview server on a shared
CMU clip (looped, then a rest).  The page takes the session's poses (GET /api/poses) and
computes HR, NHR, power, components and the 52 ARKit weights as it plays, with no request to
the server per frame; they equal the Python live pipeline (StreamingPipeline) on the same
stream within 1e-6, and the head shows them.  In live mode the page runs the WebSocket feed's
joints through its own character: equal to StreamingPipeline on the same joints."""
from __future__ import annotations

import json
import shutil
import threading
import urllib.request

import numpy as np
import pytest

from conftest import MOCAP
from test_preview_browser import CHROMIUM_ARGS
from wasm_support import built_wasm, wasm_tools

CLIP = MOCAP / "cmu_max" / "131_03.bvh"  # hops, 9.2 s at 120 fps
LONG_MS = 120_000  # deadline of a wait for the page: generous, the machine may be busy
TOL = 1e-6


@pytest.fixture(scope="module")
def static_dir(tmp_path_factory):
    """The built page with the runtime built from this checkout's sources (runtime/wasm/build.sh)."""
    from winded.preview.server import STATIC_DIR

    assert wasm_tools() is None, f"the WebAssembly build needs clang, lld and wasi-libc ({wasm_tools()})"
    d = tmp_path_factory.mktemp("static") / "static"
    shutil.copytree(STATIC_DIR, d)
    (d / "vendor" / "winded").mkdir(parents=True, exist_ok=True)
    for f in ("winded-runtime.mjs", "winded-runtime.wasm"):
        shutil.copy2(built_wasm() / f, d / "vendor" / "winded" / f)
    return d


@pytest.fixture(scope="module")
def feed():
    """A WebSocket feed in `winded live --out ws://` format (docs/live.md, "The JSON feed"):
    a client gets the clip's joints (1 mm, 30 fps), an idle stretch (frames without joints),
    then more poses; the feed's own face values are zeros (the page must not show them)."""
    from websockets.sync.server import serve

    from winded.motion import load_bvh
    from winded.native import humanoid_columns

    m = load_bvh(CLIP)
    names, joints = humanoid_columns(m)
    step = max(1, int(round(m.fps / 30)))
    pos = np.round(m.positions_m[::step][:, joints], 3)[:240]
    frames, t = [], 0.0
    for k in range(len(pos)):
        if k == 150:
            for _ in range(30):  # 1 s without a pose: winded live's idle frames
                t += 1 / 30
                frames.append({"t_s": round(t, 6)})
        t += 1 / 30
        frames.append({"t_s": round(t, 6), "joints_m": pos[k].ravel().tolist(),
                       **({"skeleton": {"bones": names, "parents": [-1] * len(names)}} if k == 0 else {})})
    zeros = {"type": "frame", "nhr": 0.0, "hr_bpm": 0.0, "power_w_per_kg": 0.0, "respiration_rate_bpm": 0.0,
             "fatigue": 0.0, "at_rest": False, "epoc_ml_kg": 0.0,
             "components": {"mouth_stretch": 0.0, "mouth_open": 0.0, "eye_squint": 0.0, "brows": 0.0},
             "events": {"breath_puff": 0.0, "gulp": 0.0}, "arkit": {"jawOpen": 0.0}}

    def handler(ws):
        for f in frames:
            ws.send(json.dumps({**zeros, **f}))
        ws.recv()  # hold the connection open until the client goes

    srv = serve(handler, "127.0.0.1", 0)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    yield {"url": f"ws://127.0.0.1:{srv.socket.getsockname()[1]}", "frames": frames, "bones": names}
    srv.shutdown()


@pytest.fixture(scope="module")
def server(static_dir):
    from winded.character import Character
    from winded.physiology.person import Person
    from winded.pipeline import ClipSpec
    from winded.preview.model import PreviewModel
    from winded.preview.server import PreviewServer

    model = PreviewModel([ClipSpec(path=CLIP, loop=2, rest_after_s=4.0)], fps=30)
    ch = Character(person=Person(age_years=41, training_level=3, mass_kg=82), seed=9)
    srv = PreviewServer(model, ch, port=0, log=lambda m: None, static_dir=static_dir).start()
    yield srv
    srv.close()


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_ARGS)
        yield b
        b.close()


def _open(browser, url):
    pg = browser.new_page(viewport={"width": 1280, "height": 800})
    pg.console_errors, pg.api_requests = [], []
    pg.on("console", lambda m: pg.console_errors.append(f"{m.type}: {m.text}")
          if m.type == "error" or (m.type == "warning" and "GL Driver Message" not in m.text) else None)
    pg.on("pageerror", lambda e: pg.console_errors.append(f"pageerror: {e}"))
    pg.on("request", lambda r: pg.api_requests.append(r.url) if "/api/" in r.url else None)
    pg.goto(url)
    pg.wait_for_selector("body[data-ready='1']", timeout=LONG_MS)
    return pg


def _pose_frame(bones, positions, rotations=None):
    from winded.live.vmc import UNITY_INDEX, PoseFrame

    idx = np.array([UNITY_INDEX[b] for b in bones])
    lp, lr, present = np.zeros((55, 3)), np.full((55, 4), np.nan), np.zeros(55, bool)
    lp[idx], present[idx] = positions, True
    if rotations is not None:
        lr[idx] = rotations
    return PoseFrame(lp, lr, present, np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), None, 0.0, kind="world")


def test_page_computes_the_session_itself_equal_to_the_live_pipeline(server, browser):
    from dataclasses import replace

    from winded.live.engine import StreamingPipeline
    from winded.preview.model import decode_b64_array

    pg = _open(browser, server.url + "?compute=page&paused")
    assert pg.evaluate("window.winded.inPage.on") and pg.evaluate("document.body.dataset.compute") == "page"
    doc = json.loads(urllib.request.urlopen(server.url + "api/poses", timeout=60).read())
    t, pose_of = decode_b64_array(doc["t_s"]), decode_b64_array(doc["pose_of"]).astype(int)
    pos = decode_b64_array(doc["positions"]).astype(float)
    rot = decode_b64_array(doc["rotations"]).astype(float)
    assert (pose_of < 0).sum() >= 100 and (pose_of >= 0).sum() >= 100  # clip frames and a 4 s rest
    # play from the start to past the rest: the page computes as it plays
    n_api = len(pg.api_requests)
    pg.evaluate("window.winded.setTime(0); window.winded.setPlaying(true)")
    pg.wait_for_function("window.winded.time > 1.5", timeout=LONG_MS)
    assert pg.api_requests[n_api:] == [], "the page asked the server while playing"
    end_s = float(t[-1])
    pg.evaluate(f"window.winded.setPlaying(false); window.winded.setTime({end_s})")
    F = len(t)
    pg.wait_for_function(f"window.winded.inPage.computed >= {F}", timeout=LONG_MS)
    page = {k: np.array(pg.evaluate(f"window.winded.inPage.exact('{k}', 0, {F})"))
            for k in ("hr_bpm", "nhr", "power_w_per_kg", "respiration_rate_bpm", "epoc_ml_kg", "components", "arkit")}
    # the Python live pipeline on the same stream
    ch = replace(server.current.character, height_given=False)
    B = len(doc["bones"])
    first = int(pose_of[pose_of >= 0][0])
    py = StreamingPipeline.from_first_frame(ch, _pose_frame(doc["bones"], pos[first], rot[first]))
    worst = 0.0
    for i in range(F):
        if pose_of[i] < 0:
            f = py.idle(float(t[i]))
        else:
            f = py.push(_pose_frame(doc["bones"], pos[pose_of[i]], rot[pose_of[i]]), float(t[i]))
        for key, ref in (("hr_bpm", f.hr_bpm), ("nhr", f.nhr), ("power_w_per_kg", f.power_w_per_kg),
                         ("respiration_rate_bpm", f.respiration_rate_bpm), ("epoc_ml_kg", f.epoc_ml_kg)):
            d = abs(page[key][i] - ref)
            assert d <= TOL, f"frame {i} ({t[i]:.3f} s): {key} page {page[key][i]} python {ref}"
            worst = max(worst, d)
        d = max(np.max(np.abs(page["components"][4 * i:4 * i + 4] - f.components)),
                np.max(np.abs(page["arkit"][52 * i:52 * i + 52] - f.arkit)))
        assert d <= TOL, f"frame {i}: components/ARKit differ by {d:.3g}"
        worst = max(worst, d)
    assert np.ptp(page["hr_bpm"]) > 10 and np.max(page["arkit"]) > 0.05  # the clip works the character
    assert B == pos.shape[1]
    # the head shows the page's weights at the playhead
    probe = pg.evaluate("""() => { const w = window.winded, s = w.session, f = Math.min(w.time * s.pageFps, s.F - 1);
        const f0 = Math.floor(f), a = f - f0, f1 = Math.min(f0 + 1, s.F - 1), hw = w.headWeights(), out = {};
        for (const n of Object.keys(hw)) { const k = s.arkitNames.findIndex((x) => x.toLowerCase() === n.toLowerCase());
          if (k >= 0) out[n] = [hw[n], s.arkit[f0 * s.K + k] * (1 - a) + s.arkit[f1 * s.K + k] * a]; }
        return out; }""")
    assert len(probe) >= 20 and all(abs(h - c) < 1e-6 for h, c in probe.values()), probe
    # the offline session's curves (server) and the page's live ones: same workout, causal filters
    offline_hr = server.current.session.physiology.hr_bpm
    # and they match the server's (offline) curves of the same session: the live pipeline's
    # causal filters differ from the offline zero-phase ones by design (docs/live.md), by
    # 0.15 bpm on average here; 1 bpm would mean the page computed another workout
    assert np.mean(np.abs(page["hr_bpm"] - offline_hr[:F])) < 1.0
    print(f"\nin page: {F} frames, largest difference to StreamingPipeline {worst:.3g}; HR page vs offline "
          f"session: mean |d| {np.mean(np.abs(page['hr_bpm'] - offline_hr[:F])):.2f} bpm, peak {page['hr_bpm'].max():.1f} "
          f"vs {offline_hr.max():.1f} bpm")
    assert pg.console_errors == []
    pg.close()


def test_live_view_computes_the_feed_joints_in_the_page(server, browser, feed):
    from dataclasses import replace

    from winded.live.engine import StreamingPipeline

    pg = _open(browser, server.url + "?compute=page&live=" + feed["url"])
    n = len(feed["frames"])
    pg.wait_for_function(f"window.winded.inPage.liveOut().length >= {n}", timeout=LONG_MS)
    out = pg.evaluate("window.winded.inPage.liveOut()")
    assert pg.evaluate("window.winded.inPage.liveErrors") == 0
    ch = replace(server.current.character, height_given=False)
    bones = feed["bones"]
    B = len(bones)
    fr = feed["frames"]
    py = StreamingPipeline.from_first_frame(ch, _pose_frame(bones, np.array(fr[0]["joints_m"]).reshape(B, 3)))
    worst = 0.0
    for k, (msg, got) in enumerate(zip(fr, out)):
        assert got["t_s"] == msg["t_s"] and got["pose"] == ("joints_m" in msg)
        f = (py.push(_pose_frame(bones, np.array(msg["joints_m"]).reshape(B, 3)), msg["t_s"]) if "joints_m" in msg
             else py.idle(msg["t_s"]))
        d = max(abs(got["hr_bpm"] - f.hr_bpm), abs(got["nhr"] - f.nhr), abs(got["power_w_per_kg"] - f.power_w_per_kg),
                float(np.max(np.abs(np.array(got["components"]) - f.components))),
                float(np.max(np.abs(np.array(got["arkit"]) - f.arkit))))
        assert d <= TOL, f"feed frame {k} at {msg['t_s']} s: the page differs from StreamingPipeline by {d:.3g}"
        worst = max(worst, d)
    assert max(o["hr_bpm"] for o in out) > 60  # the page's own values, not the feed's zeros
    # the head shows the page's weights (the feed's are all 0)
    pg.wait_for_function("Object.values(window.winded.headWeights()).some((v) => v > 1e-3)", timeout=LONG_MS)
    print(f"\nlive in page: {n} feed frames, largest difference {worst:.3g}")
    assert pg.console_errors == []
    pg.close()
