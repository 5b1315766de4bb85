"""libwinded as WebAssembly in headless Chromium (and Node) against the native library, in one run.

    python3 bench/wasm_browser.py [--crowd 1,100,1000] [--seconds 3] [--opts O2,O3,Oz]

Prints, for crowds of 1, 100 and 1,000 characters on a shared clip's world poses (60 fps
clip, looped, each member at its own point of it, seeds 0..N-1): frames per second computed
in the page (one frame = every member stepped and its 52 ARKit weights copied out; weights
only, nothing drawn; runtime/wasm/tests/bench.mjs) for the SIMD128 module and the scalar one
(winded-runtime-nosimd.wasm), alternated size by size in the same page (--rounds times), the
same in Node, and the native library (runtime/tests/bench_winded.c, the same crowd loop) with
the native/wasm ratio; the modules' sizes; with --opts, Node's figure for other optimisation
levels of the build.  Conformance is tests/test_wasm_conformance.py's job, not this one's.
"""
from __future__ import annotations

import argparse
import functools
import http.server
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from conditions import load_line, machine_line  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
WASM = REPO / "runtime" / "wasm"
CLIP = REPO.parent / "shared" / "data" / "mocap" / "cmu_iclone" / "002_03.bvh"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--no-first-run"]

NODE_DRIVER = """
import { readFileSync } from 'node:fs';
const [runtimeUrl, benchUrl, posesPath, sizes, seconds, rounds, ...wasmPaths] = process.argv.slice(1);
const { load } = await import(runtimeUrl);
const { benchCrowd } = await import(benchUrl);
const rts = [];
for (const w of wasmPaths) rts.push(await load(readFileSync(w)));
const doc = JSON.parse(readFileSync(posesPath + '.json', 'utf8'));
const b = readFileSync(posesPath);
const all = new Float64Array(b.buffer, b.byteOffset, b.byteLength / 8), B = doc.bones.length, F = doc.frames;
const poses = { ...doc, pos: all.subarray(0, 3 * B * F), rot: all.subarray(3 * B * F) };
// out[module][size]: the best of the rounds, the modules alternated size by size
const out = rts.map(() => sizes.split(',').map(() => null));
sizes.split(',').map(Number).forEach((n, si) => {
  for (let r = 0; r < Number(rounds); r++)
    rts.forEach((rt, m) => {
      const x = benchCrowd(rt, poses, n, Number(seconds));
      if (!out[m][si] || x.fps > out[m][si].fps) out[m][si] = x;
    });
});
console.log(JSON.stringify(out));
"""

PAGE_DRIVER = """async ([sizes, seconds, rounds, urls]) => {
  const { load } = await import('./winded-runtime.mjs');
  const { benchCrowd } = await import('./bench.mjs');
  const rts = [];
  for (const u of urls) rts.push(await load(u));
  const doc = await (await fetch('./poses.json')).json();
  const all = new Float64Array(await (await fetch('./poses.f64')).arrayBuffer()), B = doc.bones.length, F = doc.frames;
  const poses = { ...doc, pos: all.subarray(0, 3 * B * F), rot: all.subarray(3 * B * F) };
  const out = rts.map(() => sizes.map(() => null));  // the best of the rounds, modules alternated
  sizes.forEach((n, si) => {
    for (let r = 0; r < rounds; r++)
      rts.forEach((rt, m) => {
        const x = benchCrowd(rt, poses, n, seconds);
        x.simd = rt.simd;
        if (!out[m][si] || x.fps > out[m][si].fps) out[m][si] = x;
      });
  });
  return out;
}"""
MODULES = ["winded-runtime.wasm", "winded-runtime-nosimd.wasm"]  # SIMD128, scalar


class _Quiet(http.server.SimpleHTTPRequestHandler):
    extensions_map = {**http.server.SimpleHTTPRequestHandler.extensions_map, ".mjs": "text/javascript",
                      ".wasm": "application/wasm"}

    def log_message(self, *a):
        pass


def build_wasm(out_dir: Path, opt: str = "-O2") -> Path:
    subprocess.run([str(WASM / "build.sh"), str(out_dir)], check=True, capture_output=True, text=True,
                   env={**os.environ, "WASM_OPT": opt})
    return out_dir / "winded-runtime.wasm"


def node_bench(wasms: list, poses: Path, sizes: str, seconds: float, rounds: int) -> list:
    r = subprocess.run(["node", "--input-type=module", "-e", NODE_DRIVER, (WASM / "winded-runtime.mjs").as_uri(),
                        (WASM / "tests" / "bench.mjs").as_uri(), str(poses), sizes, str(seconds), str(rounds),
                        *map(str, wasms)],
                       capture_output=True, text=True, timeout=3600)
    if r.returncode:
        raise SystemExit(f"node bench failed: {r.stderr.strip()}")
    return json.loads(r.stdout)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--crowd", default="1,100,1000")
    ap.add_argument("--seconds", type=float, default=3.0, help="timed seconds per crowd size (at least 20 frames)")
    ap.add_argument("--rounds", type=int, default=2, help="runs of each module per size, alternated (best kept)")
    ap.add_argument("--opts", default="", help="also time these optimisation levels in Node, e.g. O3,Oz")
    a = ap.parse_args(argv)
    from playwright.sync_api import sync_playwright

    from winded import native
    from winded.motion import load_bvh

    print(machine_line())
    sizes = [int(x) for x in a.crowd.split(",")]
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        site = d / "site"
        site.mkdir()
        wasm = build_wasm(site)
        shutil.copy2(WASM / "winded-runtime.mjs", site)
        shutil.copy2(WASM / "tests" / "bench.mjs", site)
        (site / "index.html").write_text('<!doctype html><link rel=icon href="data:,"><title>bench</title>')
        motion = load_bvh(CLIP)
        names, joints = native.humanoid_columns(motion)
        pos = np.ascontiguousarray(motion.positions_m[:, joints], "<f8")
        rot = np.ascontiguousarray(motion.rotations_xyzw[:, joints], "<f8")
        np.concatenate([pos.ravel(), rot.ravel()]).tofile(site / "poses.f64")
        meta = {"bones": names, "frames": int(motion.n_frames), "fps": float(motion.fps)}
        (site / "poses.json").write_text(json.dumps(meta))
        shutil.copy2(site / "poses.f64", d / "poses")
        shutil.copy2(site / "poses.json", d / "poses.json")
        print(f"clip: {CLIP.name}, {len(names)} bones, {motion.fps:g} fps, {motion.n_frames} frames, looped; "
              f"modules: winded-runtime.wasm (SIMD128) {wasm.stat().st_size:,} B, winded-runtime-nosimd.wasm "
              f"{(site / MODULES[1]).stat().st_size:,} B, .mjs {(WASM / 'winded-runtime.mjs').stat().st_size:,} B")

        # native: the same crowd loop in C (bench_winded), same poses
        import hashlib

        # one CMake build folder per checkout (CMake refuses a folder configured from another)
        build = Path(tempfile.gettempdir()) / f"winded-bench-runtime-{hashlib.sha256(str(REPO).encode()).hexdigest()[:12]}"
        native.build(build)
        native.write_poses(motion, d / "clip.poses")
        nat = []
        for n in sizes:
            steps = max(200_000, 5 * n) if n > 1 else 60_000
            r = subprocess.run([str(build / "bench_winded"), str(d / "clip.poses"), str(steps), str(n)],
                               capture_output=True, text=True, timeout=3600)
            if r.returncode:
                raise SystemExit(f"bench_winded failed for N={n}: {r.stderr.strip()}")
            x = json.loads(r.stdout.strip().splitlines()[-1])
            nat.append({"members": n, "fps": x["character_frames_per_s"] / n, "us_per_character_frame": x["us_per_character_frame"]})

        srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(_Quiet, directory=str(site)))
        threading.Thread(target=srv.serve_forever, daemon=True).start()
        with sync_playwright() as p:
            b = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_ARGS)
            pg = b.new_page()
            pg.goto(f"http://127.0.0.1:{srv.server_address[1]}/index.html")
            chrome = pg.evaluate(PAGE_DRIVER, [sizes, a.seconds, a.rounds, [f"./{m}" for m in MODULES]])
            version = b.version
            b.close()
        srv.shutdown()
        assert [c[0]["simd"] for c in chrome] == [True, False], "the page did not load the two builds"
        node = node_bench([site / m for m in MODULES], d / "poses", a.crowd, a.seconds, a.rounds)
        node_version = subprocess.run(["node", "--version"], capture_output=True, text=True).stdout.strip()
        print(f"frames per second (each frame: every character stepped, 52 weights read; nothing drawn); "
              f"Chromium {version} headless, Node {node_version}, native = libwinded -O3 (CMake Release); "
              f"best of {a.rounds} alternated runs of {a.seconds:g} s per module and size")
        print(f"{'characters':>10} {'chromium simd':>13} {'no simd':>9} {'simd gain':>9} {'us/char-frame':>13} "
              f"{'node simd':>10} {'no simd':>9} {'native fps':>11} {'us/char-frame':>13} {'native/chromium':>15}")
        for c, c0, n_, n0, x in zip(chrome[0], chrome[1], node[0], node[1], nat):
            print(f"{c['members']:>10} {c['fps']:>13.1f} {c0['fps']:>9.1f} {c['fps'] / c0['fps']:>8.2f}x "
                  f"{c['us_per_character_frame']:>13.2f} {n_['fps']:>10.1f} {n0['fps']:>9.1f} {x['fps']:>11.1f} "
                  f"{x['us_per_character_frame']:>13.2f} {x['fps'] / c['fps']:>14.2f}x")
        for opt in [o for o in a.opts.split(",") if o]:
            od = d / f"opt-{opt}"
            w = build_wasm(od, f"-{opt}")
            r = node_bench([w], d / "poses", a.crowd, a.seconds, 1)[0]
            print(f"-{opt} (SIMD128): {w.stat().st_size:,} B; node fps " + ", ".join(f"N={x['members']}: {x['fps']:.1f}" for x in r))
    print(load_line())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
