"""The preview page in headless Chromium (Debian's chromium, driven by Playwright) against the
real server: the built-in workout through the real pipeline, the shared ICT FaceKit head.

One page serves the whole module (loading the 26,719-vertex head takes a few seconds): it loads
without console errors, its head's morph weights follow the ARKit curves as the clip plays,
moving the training-level slider from 10 to 0 raises the plotted NHR and the mouth-stretch
curve, and the export and save buttons give files that winded's readers accept."""
from __future__ import annotations


import numpy as np
import pytest
from playwright.sync_api import sync_playwright

from conftest import ICT_HEAD

CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run"]


@pytest.fixture(scope="module")
def server():
    from winded.character import Character
    from winded.motion.synth import workout
    from winded.pipeline import ClipSpec
    from winded.preview.model import PreviewModel
    from winded.preview.server import PreviewServer

    model = PreviewModel([ClipSpec(motion=workout(fps=30), label="built-in workout")], head=ICT_HEAD, fps=30)
    srv = PreviewServer(model, Character(), port=0, log=lambda m: None).start()
    yield srv
    srv.close()


@pytest.fixture(scope="module")
def page(server):
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_ARGS)
        context = browser.new_context(viewport={"width": 1280, "height": 800}, accept_downloads=True)
        pg = context.new_page()
        pg.console_errors = []
        # errors of the page; the GL driver's performance notes (SwiftShader's "GPU stall due
        # to ReadPixels" when the software compositor reads the canvas back) are not the page's
        pg.on("console", lambda m: pg.console_errors.append(f"{m.type}: {m.text}")
              if m.type == "error" or (m.type == "warning" and "GL Driver Message" not in m.text) else None)
        pg.on("pageerror", lambda e: pg.console_errors.append(f"pageerror: {e}"))
        pg.goto(server.url)
        pg.wait_for_selector("body[data-ready='1']", timeout=60_000)
        yield pg
        browser.close()


def wait_generation_change(page, old: str):
    page.wait_for_function(f"document.getElementById('status').dataset.generation !== '{old}' "
                           "&& document.getElementById('status').dataset.state === 'ok'", timeout=60_000)


def test_page_loads_without_console_errors(page):
    page.wait_for_function("Number(document.getElementById('fps').dataset.fps) > 0", timeout=20_000)
    assert page.console_errors == []
    label = page.text_content("#head-label")
    assert "ict_facekit" in label and "morph targets" in label
    # every control shows the server's character
    assert page.input_value("#training_level") == "5"
    assert page.input_value("#heart_model") == "improved"
    # four plots: power, heart, breathing, components; nine curves
    assert page.locator(".plot").count() == 4
    assert page.evaluate("window.winded.plotted('nhr').length") == page.evaluate("window.winded.session.F")


def test_head_weights_follow_the_curves_while_playing(page):
    page.evaluate("window.winded.setTime(120); window.winded.setPlaying(true)")
    probe = """() => { const w = window.winded; const s = w.session; const t = w.time;
        const f = Math.min(t * s.pageFps, s.F - 1), f0 = Math.floor(f), a = f - f0;
        const c = (n) => { const k = s.arkitNames.indexOf(n); if (k < 0) return 0;
            const f1 = Math.min(f0 + 1, s.F - 1); return s.arkit[f0 * s.K + k] * (1 - a) + s.arkit[f1 * s.K + k] * a; };
        const hw = w.headWeights();
        return {t, head: hw, curve: Object.fromEntries(Object.keys(hw).map(n => [n, c(n)]))}; }"""
    page.wait_for_function("window.winded.time > 120", timeout=60_000)  # it plays
    first = page.evaluate(probe)
    # 0.3 s further on the page's clock: how long that takes depends on the machine's load
    page.wait_for_function(f"window.winded.time > {first['t'] + 0.3}", timeout=60_000)
    second = page.evaluate(probe)
    assert second["t"] > first["t"] + 0.3
    # the weights move ...
    changes = [abs(second["head"][n] - first["head"][n]) for n in first["head"]]
    assert max(changes) > 1e-3
    # ... and they are the session's ARKit curves at the page's time (one frame of lag at most)
    for snap in (first, second):
        for name in ("jawOpen", "mouthStretchLeft", "eyeSquintRight", "browDownLeft"):
            assert abs(snap["head"][name] - snap["curve"][name]) < 0.05, (name, snap["t"])
    assert max(second["head"].values()) > 0.05


def test_training_level_slider_raises_nhr_and_mouth_stretch(page):
    def set_tl(value):
        old = page.get_attribute("#status", "data-generation")
        page.fill("#training_level", str(value))
        wait_generation_change(page, old)
        return {
            "nhr": np.mean(page.evaluate("window.winded.plotted('nhr')")),
            "stretch_plot": np.mean(page.evaluate("window.winded.plotted('mouth_stretch')")),
            "stretch_arkit": np.mean(page.evaluate("window.winded.arkitCurve('mouthStretchLeft')")),
            "tl": page.evaluate("window.winded.session.character.training_level"),
        }

    fit = set_tl(10)
    unfit = set_tl(0)
    assert fit["tl"] == 10 and unfit["tl"] == 0
    assert unfit["nhr"] > fit["nhr"] + 0.02
    assert unfit["stretch_plot"] > fit["stretch_plot"]
    assert unfit["stretch_arkit"] > fit["stretch_arkit"]
    assert page.text_content("output[for='training_level']") == "0.0"
    assert page.console_errors == []


def test_export_button_files_read_back(page, server, tmp_path):
    from winded.export.curves import read_csv, read_json
    from winded.export.gltf import read_glb_weights

    session = server.current.session
    for fmt in ("csv", "json", "glb"):
        page.select_option("#export-format", fmt)
        with page.expect_download(timeout=60_000) as dl:
            page.click("#export")
        path = tmp_path / dl.value.suggested_filename
        dl.value.save_as(path)
        if fmt == "glb":
            assert path.name == "winded.glb"
            names, times, w = read_glb_weights(path)
            k = names.index("jawOpen")
            ref = session.arkit_weights[:, list(session.arkit_names).index("jawOpen")]
            np.testing.assert_allclose(w[:, k], np.interp(times, session.time_s, ref), atol=1e-4)
        else:
            table = (read_csv if fmt == "csv" else read_json)(path)
            # the file holds what the page shows: the character of the last slider move
            assert table.meta["character"]["training_level"] == 0
            plotted = page.evaluate("window.winded.plotted('nhr')")
            np.testing.assert_allclose(table.columns["nhr"], plotted, atol=1e-5)


def test_save_character_file(page, tmp_path):
    from winded.character import load_character

    with page.expect_download(timeout=30_000) as dl:
        page.click("#save-character")
    path = tmp_path / dl.value.suggested_filename
    dl.value.save_as(path)
    assert path.suffix == ".toml"
    character = load_character(path)
    assert character.to_flat() == page.evaluate("window.winded.session.character")
    assert page.console_errors == []


def test_body_view_breathes_with_the_session(page):
    """At the session's deepest breath the body view's chest tilts back (the head moves against
    the way the toes point) by the chest-extension curve, and both shoulders rise; with
    breathing off the pose is the clip's own.  Curves and joints from the server (/api/session,
    /api/body), directions from the drawn pose itself."""
    import json
    import urllib.request

    srv = page.evaluate("location.origin")
    doc = json.loads(urllib.request.urlopen(srv + "/api/session", timeout=60).read())
    from winded.preview.model import decode_b64_array
    t = decode_b64_array(doc["time_s"])
    chest = decode_b64_array(doc["breath"]["chest_deg"])
    clav = decode_b64_array(doc["breath"]["clavicle_deg"])
    k = int(np.argmax(chest + clav))
    assert chest[k] > 1.0 and clav[k] > 0.3  # the workout's sprint breathes deeply
    body = json.loads(urllib.request.urlopen(srv + "/api/body", timeout=60).read())
    clip = body["clips"][0]
    names = clip["joints"]
    on = np.array(page.evaluate(f"window.winded.bodyPose({t[k]}, true)")).reshape(-1, 3)
    off = np.array(page.evaluate(f"window.winded.bodyPose({t[k]}, false)")).reshape(-1, 3)
    I = names.index
    forward = off[I("LeftToeBase")] - off[I("LeftFoot")]
    forward[1] = 0
    forward /= np.linalg.norm(forward)
    moved = on[I("Head")] - off[I("Head")]
    assert moved @ forward < -0.001  # tilted back
    # the size: the chest bones' extension turns the head about them by the curve's angle in all
    pivot = off[I(names[clip["breath_joints"]["chest"][0]])]
    reach = np.linalg.norm(off[I("Head")] - pivot)
    assert np.linalg.norm(moved) == pytest.approx(np.radians(chest[k]) * reach, rel=0.35)
    for arm in ("LeftArm", "RightArm"):
        assert on[I(arm)][1] - off[I(arm)][1] > 0  # shoulders rise
    # legs and hips do not breathe
    for j in ("Hips", "LeftUpLeg", "RightFoot"):
        np.testing.assert_allclose(on[I(j)], off[I(j)], atol=1e-6)
    # the page's breathing is the Python reference's (winded.breath.breathe_pose), joint by joint,
    # at the angles of the session's curves at that time
    from winded.breath import breathe_pose
    angles = page.evaluate(f"window.winded.breathAt({t[k]})")
    assert angles["chest"] == pytest.approx(float(np.interp(t[k], t, chest)), abs=1e-5)
    assert angles["clav"] == pytest.approx(float(np.interp(t[k], t, clav)), abs=1e-5)
    ref = breathe_pose(off, clip["parents"], clip["breath_joints"], angles["chest"], angles["clav"])
    np.testing.assert_allclose(on, ref, atol=2e-5)
    assert page.console_errors == []
