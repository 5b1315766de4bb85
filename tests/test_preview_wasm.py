"""The preview page computing the face itself (compute: in page): libwinded as WebAssembly in
headless Chromium (Debian's, through Playwright) against the real preview server on a shared
CMU clip (looped, then a rest).  The page takes the session's poses (GET /api/poses) and
computes HR, NHR, power, components and the 52 ARKit weights as it plays, with no request to
the server per frame; they equal the Python live pipeline (StreamingPipeline) on the same
stream within 1e-6, and the head shows them.  In live mode the page runs the WebSocket feed's
joints through its own character: equal to StreamingPipeline on the same joints.  And the
three.js example (runtime/wasm/examples/three_face.html, served by the preview): the head
animated from a shared BVH clip in real time, weights equal to the reference."""
from __future__ import annotations

import json
import shutil
import threading
import urllib.request

import numpy as np
import pytest

from conftest import MOCAP
from test_preview_browser import CHROMIUM_ARGS
from wasm_support import WASM_DIR, built_wasm, chromium, wasm_tools

CLIP = MOCAP / "cmu_max" / "131_03.bvh"  # hops, 9.2 s at 120 fps
EXAMPLE_CLIP = MOCAP / "cmu_mb" / "13_29.bvh"  # jumping jacks, MotionBuilder names, CMU units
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
    for f in ("winded-runtime.mjs", "winded-runtime.wasm", "winded-runtime-nosimd.wasm"):  # as web/build.mjs
        shutil.copy2(built_wasm() / f, d / "vendor" / "winded" / f)
    shutil.copytree(WASM_DIR / "examples", d / "examples", dirs_exist_ok=True)  # this checkout's example
    shutil.copy2(EXAMPLE_CLIP, d / "clip.bvh")  # read from the shared data at run time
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
    yield from chromium(CHROMIUM_ARGS)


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


def _open_example(browser, url):
    pg = browser.new_page(viewport={"width": 960, "height": 600})
    pg.console_errors = []
    pg.on("console", lambda m: pg.console_errors.append(f"{m.type}: {m.text}")
          if m.type == "error" or (m.type == "warning" and "GL Driver Message" not in m.text) else None)
    pg.on("pageerror", lambda e: pg.console_errors.append(f"pageerror: {e}"))
    pg.goto(url)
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


def test_three_example_animates_the_head_from_a_bvh_clip(server, browser):
    from winded.live.engine import StreamingPipeline
    from winded.character import Character
    from winded.motion import load_bvh
    from winded.physiology.person import Person

    # fixed-step playback (1/30 s of the clip per displayed frame): on a busy machine software
    # WebGL may draw a frame or two a second, and wall-clock frames more than 0.5 s apart are gaps
    # (rests: the face stayed still, max weight 0.0017 over 20 such frames in a busy run)
    pg = _open_example(browser, server.url + "examples/three_face.html?bvh=../clip.bvh&step=" + repr(1 / 30))
    # 60 frames: 2 s of the clip
    pg.wait_for_function("window.example.error || window.example.ready && window.example.frames >= 60",
                         timeout=LONG_MS)
    ex = pg.evaluate("({error: window.example.error, bones: window.example.bones, joints: window.example.bvhJoints, "
                     "unit: window.example.unit_m, log: window.example.log.slice(0, 120), frames: window.example.frames})")
    assert ex["error"] is None and len(ex["bones"]) >= 15
    # frames keep advancing
    pg.wait_for_function(f"window.example.frames > {ex['frames'] + 10}", timeout=LONG_MS)
    assert all(abs(e["t_s"] - k / 30) < 1e-9 for k, e in enumerate(ex["log"]))  # the fixed step
    # the poses are the clip's: the same joints' distances as winded's BVH reader gives (metres)
    m = load_bvh(EXAMPLE_CLIP)
    cols = [m.skeleton.names.index(j) for j in ex["joints"]]
    P_py = m.positions_m[0][cols]
    P_js = np.array(ex["log"][0]["pos"]).reshape(-1, 3)
    dist = lambda P: np.linalg.norm(P[:, None] - P[None], axis=2)  # noqa: E731
    assert np.max(np.abs(dist(P_js) - dist(P_py))) < 1e-3, f"unit {ex['unit']}"
    # the weights: the Python live pipeline on the poses the page pushed
    ch = Character(person=Person(age_years=30, training_level=4), seed=1)
    log = ex["log"]
    B = len(ex["bones"])
    py = StreamingPipeline.from_first_frame(ch, _pose_frame(ex["bones"], np.array(log[0]["pos"]).reshape(B, 3)))
    worst = 0.0
    for k, e in enumerate(log):
        f = py.push(_pose_frame(ex["bones"], np.array(e["pos"]).reshape(B, 3)), e["t_s"])
        if k % 10 == 0 or k == len(log) - 1:  # sampled times
            d = max(float(np.max(np.abs(np.array(e["arkit"]) - f.arkit))), abs(e["hr_bpm"] - f.hr_bpm))
            assert d <= TOL, f"example frame {k} at {e['t_s']:.3f} s differs by {d:.3g}"
            worst = max(worst, d)
    assert max(max(e["arkit"]) for e in log) > 0.01  # the face moves
    # the head's morph influences are the last frame's weights, target by target
    n_cols, off = pg.evaluate("""() => { const e = window.example, w = e.head.morphTargetInfluences;
        return [e.columns.length, Math.max(...e.columns.map(([k, i]) => Math.abs(w[k] - e.last.arkit[i])))]; }""")
    assert n_cols >= 20 and off == 0.0  # the procedural head has 23 ARKit targets
    fps = pg.evaluate("window.example.fps")
    print(f"\nthree.js example: {len(ex['bones'])} bones, unit {ex['unit']:.4g} m, {fps:.0f} fps in headless Chromium; "
          f"largest difference {worst:.3g}")
    assert pg.console_errors == []
    pg.close()
