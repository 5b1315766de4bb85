"""Render the strip of faces in docs/img/effort_strip.png: the ICT FaceKit head (top row) and
winded's procedural head (bottom row) at rest, walking, running, at the sprint's peak, 30 s and
2 min into the recovery, and at the peak of a lift.

    python docs/render_heads.py                 # -> docs/img/effort_strip.png
    python docs/render_heads.py -o strip.png --head procedural    # one row

The whole pipeline runs (`winded.pipeline.animate`) on two sessions with the default character:
winded's built-in workout (`winded.motion.synth`, as `winded demo` runs it, with the final
stand 30 s longer so that 2 min of recovery exist) and a lift (CMU 02_06 "bend over, scoop
up, rise, lift arm" from the shared mocap, 15 kg in each hand).  The ARKit curves of the chosen
frames go into a .glb per head (`winded.export.gltf.write_glb`, one keyframe per view), and
three.js's GLTFLoader plays it in headless Chromium (Debian's, through Playwright): each view is
the AnimationMixer at that keyframe.  The picture therefore shows what an importer shows.
"""
from __future__ import annotations

import argparse
import functools
import http.server
import json
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data"
LIFT_CLIP = SHARED / "mocap" / "cmu_iclone" / "002_06.bvh"   # CMU 02_06 bend over, scoop up, rise, lift arm
LIFT_LOAD_KG = 15.0                                           # in each hand
ICT_HEAD = SHARED / "heads" / "ict_facekit"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run"]
W, H = 300, 380  # pixels per view
COMPONENTS = ("mouth_stretch", "mouth_open", "eye_squint", "brows")

PAGE = """<!doctype html><html><head><meta charset="utf-8">
<style>
 body { margin: 0; background: #2c3038; font-family: 'DejaVu Sans', sans-serif; color: #e8e8e8; }
 #views { position: relative; width: __TW__px; height: __TH__px; }
 .label { position: absolute; width: __W__px; text-align: center; font-size: 19px; font-weight: bold; }
 .facts { position: absolute; width: __W__px; text-align: center; font-size: 12px; line-height: 1.35;
          color: #c9ccd3; white-space: pre; }
 .row { position: absolute; left: 10px; font-size: 14px; color: #aeb2ba; }
 #title { position: absolute; left: 0; bottom: 4px; width: __TW__px; text-align: center; font-size: 12px; color: #8c9099; }
</style>
<script type="importmap">{"imports": {"three": "./three/build/three.module.js",
                                      "three/addons/": "./three/examples/jsm/"}}</script></head>
<body><div id="views"></div>
<script type="module">
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
const cfg = __CFG__;
const views = document.getElementById('views');
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(1);
renderer.setSize(cfg.TW, cfg.TH);
renderer.outputColorSpace = THREE.SRGBColorSpace;
renderer.setClearColor(0x2c3038);
renderer.clear();
views.appendChild(renderer.domElement);
renderer.setScissorTest(true);
renderer.autoClear = false;
const loader = new GLTFLoader();
const text = (cls, x, y, s) => { const d = document.createElement('div'); d.className = cls; d.style.left = x + 'px';
                                 d.style.top = y + 'px'; d.textContent = s; views.appendChild(d); };
for (let r = 0; r < cfg.rows.length; r++) {
  const row = cfg.rows[r];
  const gltf = await loader.loadAsync(row.glb);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0x2c3038);
  scene.add(new THREE.HemisphereLight(0xfff4ea, 0x303848, 1.4));
  const key = new THREE.DirectionalLight(0xffffff, 2.2); key.position.set(0.6, 0.5, 1.0); scene.add(key);
  const rim = new THREE.DirectionalLight(0xbfd4ff, 0.9); rim.position.set(-0.8, 0.3, -0.6); scene.add(rim);
  scene.add(gltf.scene);
  gltf.scene.rotation.y = cfg.yaw;
  const mixer = new THREE.AnimationMixer(gltf.scene);
  const action = mixer.clipAction(gltf.animations[0]);
  action.setLoop(THREE.LoopOnce); action.clampWhenFinished = true; action.play();
  const cam = new THREE.PerspectiveCamera(20, cfg.W / cfg.VH, 0.01, 10);
  const c = row.center;
  cam.position.set(c[0] + row.dist * Math.sin(cfg.yaw) * 0.35, c[1] + 0.01 * row.dist, c[2] + row.dist);
  cam.lookAt(c[0], c[1], c[2]);
  const y0 = cfg.top + cfg.head + r * (cfg.VH + cfg.gap + cfg.head);
  for (let i = 0; i < cfg.shots.length; i++) {
    mixer.setTime(i);
    // viewport y counts from the bottom of the canvas
    renderer.setViewport(i * cfg.W, cfg.TH - y0 - cfg.VH, cfg.W, cfg.VH);
    renderer.setScissor(i * cfg.W, cfg.TH - y0 - cfg.VH, cfg.W, cfg.VH);
    renderer.render(scene, cam);
    text('facts', i * cfg.W, y0 + cfg.VH - 2, row.facts[i]);
  }
  text('row', 0, y0 - cfg.head + 2, row.label);
}
for (let i = 0; i < cfg.shots.length; i++) text('label', i * cfg.W, 8, cfg.shots[i]);
const title = document.createElement('div'); title.id = 'title'; title.textContent = cfg.title; views.appendChild(title);
window.done = true;
</script></body></html>"""


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


def workout_plan():
    """winded demo's workout with 90 s of standing at the end (2 min after the sprint)."""
    from winded.motion.synth import DEFAULT_PLAN

    plan = list(DEFAULT_PLAN)
    assert plan[-1][0] == "stand"
    plan[-1] = ("stand", plan[-1][1] + 30.0)
    return plan


def sessions(fps: float = 30.0):
    """(workout table, its plan, lift table) from the whole pipeline, default character."""
    from winded.body import Loads
    from winded.character import Character
    from winded.motion.synth import workout
    from winded.pipeline import ClipSpec, animate

    plan = workout_plan()
    run = animate([ClipSpec(motion=workout(plan, fps=fps), label="built-in workout")], Character()).table()
    lifter = Character(loads=Loads(LIFT_LOAD_KG, LIFT_LOAD_KG, 0.0))
    lift = animate([ClipSpec(path=LIFT_CLIP, rest_after_s=5.0)], lifter).table()
    return run, plan, lift


def effort(table) -> np.ndarray:
    return sum(np.abs(np.nan_to_num(table.columns[c])) for c in COMPONENTS)


def pick_moments(run, plan, lift) -> list[tuple[str, object, int]]:
    """[(label, table, frame)]: rest, walk, run, sprint peak, 30 s and 2 min after the sprint,
    lift peak.  Phases come from the plan: the middle of the first stand and of the walk, the
    last 5 s of the run, the largest effort of the sprint, then times after the sprint's end."""
    ends = np.cumsum([d for _, d in plan])
    starts = ends - np.array([d for _, d in plan])
    phase = {}
    for (name, _), s, e in zip(plan, starts, ends):
        phase.setdefault(name, (s, e))
    t = run.time_s - run.time_s[0]
    frame = lambda ts: int(np.argmin(np.abs(t - ts)))  # noqa: E731
    s0, s1 = phase["sprint"]
    in_sprint = (t >= s0) & (t <= s1)
    sprint_peak = int(np.flatnonzero(in_sprint)[np.argmax(effort(run)[in_sprint])])
    return [("at rest", run, frame(0.5 * sum(phase["stand"]))),
            ("walking", run, frame(0.5 * sum(phase["walk"]))),
            ("running", run, frame(phase["run"][1] - 5.0)),
            ("sprint peak", run, sprint_peak),
            ("30 s after", run, frame(s1 + 30.0)),
            ("2 min after", run, frame(s1 + 120.0)),
            ("lift peak", lift, int(np.argmax(effort(lift))))]


def _facts(table, i: int) -> str:
    c = table.columns
    return (f"t {table.time_s[i] - table.time_s[0]:.0f} s  HR {c['hr_bpm'][i]:.0f}\n"
            f"stretch {c['mouth_stretch'][i]:.2f} open {c['mouth_open'][i]:.2f}\n"
            f"squint {c['eye_squint'][i]:.2f} brows {c['brows'][i]:+.2f}")


def render(moments, heads, out: Path, *, title: str, yaw: float = 0.3) -> dict:
    """heads: [(row label, Head, framing)], framing = (height of the view's centre between the chin
    and the brows as a fraction, camera distance in chin-to-brow spans).  Writes the PNG atomically."""
    from playwright.sync_api import sync_playwright

    import winded
    from winded.export.atomic import atomic_path
    from winded.export.curves import arkit_columns
    from winded.export.gltf import write_glb
    from winded.export.heads.landmarks import landmark_points

    vendor = Path(winded.__file__).parent / "preview" / "static" / "vendor" / "three"
    if not (vendor / "build" / "three.module.js").is_file():
        raise SystemExit(f"three.js is not vendored at {vendor}; run `npm --prefix web ci && npm --prefix web run build`")
    labels = [m[0] for m in moments]
    rows_w = []
    for _, table, i in moments:
        names, w = arkit_columns(table)
        rows_w.append(dict(zip(names, w[i])))
    names = list(rows_w[0])
    weights = np.array([[r.get(n, 0.0) for n in names] for r in rows_w])
    VH, gap, top, head_h = H - 70, 58, 34, 20
    TH = top + len(heads) * (VH + gap + head_h) + 18
    cfg = {"W": W, "VH": VH, "gap": gap, "top": top, "head": head_h, "TW": W * len(moments), "TH": TH, "yaw": yaw, "title": title,
           "shots": labels, "rows": []}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for k, (label, head, (up, dist)) in enumerate(heads):
            write_glb(folder / f"head{k}.glb", head, names, np.arange(len(moments), dtype=float), weights)
            # frame the face on its landmarks: from above the brows to below the chin
            lm = landmark_points(head)
            brow, chin = 0.5 * (lm[21] + lm[22]), lm[8]
            span = float(brow[1] - chin[1])
            centre = [0.0, float(chin[1] + up * span), float(lm[30][2])]
            cfg["rows"].append({"glb": f"head{k}.glb", "label": label, "center": centre, "dist": float(dist * span),
                                "facts": [_facts(t, i) for _, t, i in moments]})
        html = (PAGE.replace("__CFG__", json.dumps(cfg)).replace("__TW__", str(cfg["TW"])).replace("__TH__", str(TH))
                .replace("__W__", str(W)))
        (folder / "index.html").write_text(html)
        os.symlink(vendor, folder / "three")
        server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(_Quiet, directory=str(folder)))
        threading.Thread(target=server.serve_forever, daemon=True).start()
        errors: list[str] = []
        try:
            with sync_playwright() as pw:
                browser = pw.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_ARGS)
                try:
                    page = browser.new_page(viewport={"width": cfg["TW"], "height": TH})
                    page.on("pageerror", lambda e: errors.append(str(e)))
                    page.goto(f"http://127.0.0.1:{server.server_port}/index.html")
                    page.wait_for_function("window.done === true", timeout=300_000)
                    out.parent.mkdir(parents=True, exist_ok=True)
                    with atomic_path(out) as tmp_png:
                        page.screenshot(path=str(tmp_png), type="png")
                finally:
                    browser.close()
        finally:
            server.shutdown()
            server.server_close()
        if errors:
            raise SystemExit("render page failed: " + "; ".join(errors))
    return {"frames": [(lab, float(t.time_s[i] - t.time_s[0])) for lab, t, i in moments]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--head", action="append", choices=["ict", "procedural"],
                    help="rows to draw (default: both, ICT FaceKit first)")
    ap.add_argument("-o", "--output", type=Path, default=REPO / "docs" / "img" / "effort_strip.png")
    a = ap.parse_args(argv)
    from winded.export.heads import load_head, procedural_head

    t0 = time.perf_counter()
    run, plan, lift = sessions()
    moments = pick_moments(run, plan, lift)
    heads = []
    for which in a.head or ["ict", "procedural"]:
        if which == "ict":
            heads.append(("ICT FaceKit head (MIT, USC ICT)", load_head(ICT_HEAD), (0.47, 3.9)))
        else:
            # its chin landmark sits under the jaw's curve, lower in the face than the ICT's
            heads.append(("winded's procedural head", procedural_head(resolution=2), (0.62, 3.9)))
    title = (f"driven by winded, default character: the built-in workout ({', '.join(f'{n} {d:g} s' for n, d in plan)}); "
             f"the lift: CMU 02_06 with {LIFT_LOAD_KG:g} kg in each hand")
    t1 = time.perf_counter()
    info = render(moments, heads, a.output, title=title)
    t2 = time.perf_counter()
    print(f"wrote {a.output}: " + ", ".join(f"{lab} t={t:.1f} s" for lab, t in info["frames"])
          + f"; pipeline {t1 - t0:.1f} s, render {t2 - t1:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
