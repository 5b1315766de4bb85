"""libwinded compiled to WebAssembly (runtime/wasm/) against the Python reference: the native
conformance test's vectors (tests/wasm_support.py: the three skeleton conventions at 30/60/120
fps, local and world poses, loops, a gap, idle frames, loads, both heart models, a height
rescale, jittered times, measured and steered HR, the face stage over long sessions with the
rules and the learned engine, the heart step, FACS) replayed through winded-runtime.mjs in
Node's built-in WebAssembly and in headless Chromium: every output within 1e-6, events at the
same frames.  And the module's shipped size, its API's errors and its crowd against single
characters."""
from __future__ import annotations

import base64
import functools
import http.server
import json
import subprocess
import threading

import numpy as np
import pytest

from conftest import MOCAP
from wasm_support import WASM_DIR, built_wasm, chromium, vectors, wasm_tools, world_clip

CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run"]


@pytest.fixture(scope="module")
def wasm_dir():
    missing = wasm_tools()
    assert missing is None, f"the WebAssembly build needs clang, lld and wasi-libc ({missing}); ./install.sh --test installs them"
    return built_wasm()


@pytest.fixture(scope="module")
def vec_files(wasm_dir, tmp_path_factory):
    d = tmp_path_factory.mktemp("wasm-vectors")
    v = vectors()
    v.array().tofile(d / "ops.f64")
    for i, b in enumerate(v.blobs):
        (d / f"model{i}.wdface").write_bytes(b)
    return v, d


def _report(v, out, where):
    worst = v.check(out)
    n_events = sum(len(e) for e in v.events.values())
    print(f"\n{where}: {len(v.checks)} outputs, largest difference {worst:.3g}, {n_events} events at the reference's frames")
    assert len(v.events["face 30 fps"]) >= 6 and {e for _, e in v.events["face 30 fps"]} == {"breath_puff", "gulp"}


def test_module_and_wasm_are_small_enough(wasm_dir):
    """A page loads the .mjs and one of the two modules."""
    for name in ("winded-runtime.wasm", "winded-runtime-nosimd.wasm"):
        size = (wasm_dir / name).stat().st_size + (WASM_DIR / "winded-runtime.mjs").stat().st_size
        assert size < 300_000, f"winded-runtime.mjs + {name} are {size} bytes (the issue asks for < 300 KB)"


def _node_replay(wasm_dir, v, d, wasm_name):
    out = d / f"node-out-{wasm_name}.f64"
    r = subprocess.run(["node", str(WASM_DIR / "tests" / "replay.mjs"), str(wasm_dir / "winded-runtime.mjs"),
                        str(wasm_dir / wasm_name), str(d / "ops.f64"), str(out),
                        *[str(d / f"model{i}.wdface") for i in range(len(v.blobs))]],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    return np.fromfile(out, dtype="<f8")


def test_node_replays_the_conformance_vectors_within_1e_6_with_and_without_simd(wasm_dir, vec_files):
    """The SIMD128 module and the scalar one: each within 1e-6 of Python, and equal to each other to
    the bit (the vectorized lane loops do the same IEEE operations in the same order)."""
    v, d = vec_files
    simd = _node_replay(wasm_dir, v, d, "winded-runtime.wasm")
    _report(v, simd, "node, SIMD128")
    scalar = _node_replay(wasm_dir, v, d, "winded-runtime-nosimd.wasm")
    _report(v, scalar, "node, no SIMD")
    assert simd.shape == scalar.shape and np.array_equal(simd.view(np.uint64), scalar.view(np.uint64))


def test_load_picks_the_simd_module_where_the_engine_has_simd128(wasm_dir):
    """load() with no source: the SIMD128 build where WebAssembly.validate accepts the probe
    (Node 20), the scalar build where it does not (an engine without SIMD128, simulated by a
    validate that refuses the 31-byte SIMD probe and passes anything else to the real one, so
    simdSupported() must ask about the probe itself); each module reports what it is."""
    script = r"""
    const { load, simdSupported } = await import(%s);
    const res = { supported: simdSupported(), picked: (await load()).simd };
    const validate = WebAssembly.validate;
    WebAssembly.validate = (b) => b.byteLength !== 31 && validate(b);  // an engine without SIMD128
    res.supportedOff = simdSupported();
    const rt = await load();
    res.pickedOff = rt.simd;
    WebAssembly.validate = validate;
    res.works = rt.createHeart({ options: { age_years: 40 } }) !== null;
    console.log(JSON.stringify(res));
    """ % json.dumps((wasm_dir / "winded-runtime.mjs").as_uri())
    r = subprocess.run(["node", "--input-type=module", "-e", script], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == {"supported": True, "picked": True, "supportedOff": False, "pickedOff": False,
                                    "works": True}


class _Quiet(http.server.SimpleHTTPRequestHandler):
    extensions_map = {**http.server.SimpleHTTPRequestHandler.extensions_map, ".mjs": "text/javascript",
                      ".wasm": "application/wasm"}

    def log_message(self, *a):
        pass


@functools.lru_cache(maxsize=None)
def _serve(root: str):
    """A static HTTP server on a free port over root (real socket; the page fetches the .wasm)."""
    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(_Quiet, directory=root))
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    return srv


@pytest.fixture(scope="module")
def browser():
    yield from chromium(CHROMIUM_ARGS)


def test_chromium_replays_the_conformance_vectors_within_1e_6(wasm_dir, vec_files, browser, tmp_path):
    import shutil

    v, d = vec_files
    root = tmp_path / "site"
    root.mkdir()
    for name in ("winded-runtime.mjs", "winded-runtime.wasm", "winded-runtime-nosimd.wasm"):
        shutil.copy2(wasm_dir / name, root / name)
    shutil.copy2(WASM_DIR / "tests" / "replay.mjs", root / "replay.mjs")
    for f in d.glob("*"):
        shutil.copy2(f, root / f.name)
    (root / "index.html").write_text("<!doctype html><link rel=icon href=\"data:,\"><title>wasm conformance</title>")
    srv = _serve(str(root))
    page = browser.new_page()
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.goto(f"http://127.0.0.1:{srv.server_address[1]}/index.html")
    b64 = page.evaluate("""async (n) => {
        const { load } = await import('./winded-runtime.mjs');
        const { replay } = await import('./replay.mjs');
        const rt = await load();  // fetched over HTTP, next to the module
        const ops = new Float64Array(await (await fetch('./ops.f64')).arrayBuffer());
        const blobs = [];
        for (let i = 0; i < n; i++) blobs.push(new Uint8Array(await (await fetch(`./model${i}.wdface`)).arrayBuffer()));
        const out = new Uint8Array(replay(rt, ops, blobs).buffer);
        let s = '';
        for (let i = 0; i < out.length; i += 0x8000) s += String.fromCharCode.apply(null, out.subarray(i, i + 0x8000));
        return [rt.simd, btoa(s)];
    }""", len(v.blobs))
    assert errors == []
    simd, b64 = b64
    assert simd is True  # Debian's Chromium runs SIMD128: the page loaded winded-runtime.wasm
    _report(v, np.frombuffer(base64.b64decode(b64), dtype="<f8"), "chromium, SIMD128")
    srv.shutdown()
    _serve.cache_clear()


def test_api_errors_name_the_problem_and_a_crowd_equals_its_members(wasm_dir, tmp_path):
    """Bad options and poses throw a WindedError with the library's message; a crowd of three
    (different seeds and loads, out of step on a real clip) gives each member's frames as three
    single characters do."""
    clip = tmp_path / "clip.json"
    bones, pos = world_clip(MOCAP / "cmu_iclone" / "002_03.bvh", 400)
    clip.write_text(json.dumps({"bones": bones, "frames": pos.reshape(len(pos), -1).tolist()}))
    script = r"""
    import { load, WindedError, normalizeName } from %s;
    import { readFileSync } from 'node:fs';
    const rt = await load(readFileSync(%s));
    const res = {};
    const tryErr = (f) => { try { f(); return null; } catch (e) { return [e instanceof WindedError, e.message, e.code]; } };
    res.age = tryErr(() => rt.createHeart({ options: { age_years: 5 } }));
    res.unknown = tryErr(() => rt.createHeart({ options: { agee: 5 } }));
    res.bone = tryErr(() => rt.createCharacter({ bones: ['Hips', 'Tail'], rest: [0, 1, 0, 0, 0.1, 0] }));
    const { bones, frames } = JSON.parse(readFileSync(%s, 'utf8'));
    const B = bones.length, rest = frames[0];
    const ch = rt.createCharacter({ bones, rest, mode: 'world' });
    ch.pushWorld(rest, null, 0);
    res.time = tryErr(() => ch.pushWorld(rest, null, 0));
    res.size = tryErr(() => ch.pushWorld(rest.slice(3), null, 1));
    res.B = B;
    const opts = [{ seed: 1 }, { seed: 2, load_back_kg: 10 }, { seed: 3, training_level: 1, sex: 'female' }];
    const crowd = rt.createCrowd({ count: 3, bones, rest, options: opts });
    const singles = opts.map((o) => rt.createCharacter({ bones, rest, mode: 'world', options: o }));
    let worst = 0, moved = 0;
    for (let k = 0; k < 400; k++) {
      const t = k / 60, all = [];
      const poses = opts.map((_, m) => frames[(k + 37 * m) %% frames.length]);  // the members out of step
      crowd.pushWorld(poses.flat(), null, t);
      singles.forEach((s, m) => {
        const f = s.pushWorld(poses[m], null, t);
        for (let j = 0; j < 52; j++) worst = Math.max(worst, Math.abs(f.arkit[j] - crowd.arkit[m * 52 + j]));
        worst = Math.max(worst, Math.abs(f.hr_bpm - crowd.hr_bpm[m]), Math.abs(f.hr_bpm - crowd.frame(m).hr_bpm));
        moved = Math.max(moved, f.hr_bpm - singles[m]._hr0 || 0);
        if (k === 0) s._hr0 = f.hr_bpm;
      });
    }
    const f = singles[0].pushWorld(rest, null, 10);
    res.worst = worst; res.moved = moved;
    res.byName = [f.weight('jawOpen'), f.weight('jaw_open'), f.weights().jawOpen, f.arkit[rt.arkitNames.indexOf('jawOpen')]];
    res.norm = [normalizeName('browDown_L'), normalizeName('BrowDownLeft'), normalizeName('brow_down.l')];
    res.hrDiffers = crowd.frame(0).hr_bpm !== crowd.frame(2).hr_bpm;
    res.components = Object.keys(f.components);
    console.log(JSON.stringify(res));
    """ % (json.dumps((wasm_dir / "winded-runtime.mjs").as_uri()), json.dumps(str(wasm_dir / "winded-runtime.wasm")),
           json.dumps(str(clip)))
    r = subprocess.run(["node", "--input-type=module", "-e", script], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    assert res["age"] == [True, "age must be 10-100 years, got 5", 1]
    assert res["unknown"][0] and "unknown option agee" in res["unknown"][1]
    assert res["bone"][0] and "Tail" in res["bone"][1]
    assert res["time"][0] and res["time"][2] == 2 and "time" in res["time"][1]
    B = res["B"]
    assert res["size"][0] and f"expected {3 * B} numbers, got {3 * B - 3}" in res["size"][1]
    assert res["worst"] <= 1e-12 and res["moved"] > 1.0 and res["hrDiffers"]
    assert len(set(res["byName"])) == 1
    assert res["norm"] == ["browdownleft"] * 3
    assert res["components"] == ["mouth_stretch", "mouth_open", "eye_squint", "brows"]
