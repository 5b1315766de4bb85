"""Benchmark: winded's face outputs in real Blender (bpy from PyPI), on a long session.

    python bench/blender_import.py [--python BPY_PYTHON] [--minutes 5] [--head ict|procedural]

Runs the pipeline on a shared run/jog clip looped for the given minutes, writes the .glb (ICT
FaceKit head by default) and the Blender script, then in Blender (a subprocess of the bpy
interpreter, see install.sh --test):
  1. imports the .glb with Blender's glTF importer and reads every shape-key f-curve back;
  2. runs the generated script on the imported mesh (a second action, keyed by the script);
and prints the sizes, the times and the largest difference between the curves winded wrote and
the f-curve values Blender holds (at the keys, and evaluated half-way between keys).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data"
CLIP = SHARED / "mocap" / "cmu_iclone" / "002_03.bvh"

BLENDER_SIDE = r'''
import bpy, json, sys, time, runpy
glb, script, out = sys.argv[1:4]

def fcurves(key):
    ad = key.animation_data
    act = ad.action
    if hasattr(act, "layers") and len(act.layers):
        return list(act.layers[0].strips[0].channelbag(ad.action_slot).fcurves), "slotted"
    return list(act.fcurves), "legacy"

def dump(fcs):
    res = {}
    for fc in fcs:
        name = fc.data_path.split('"')[1]
        co = [0.0] * (2 * len(fc.keyframe_points))
        fc.keyframe_points.foreach_get("co", co)
        f, v = co[0::2], co[1::2]
        mids = [fc.evaluate(0.5 * (f[i] + f[i + 1])) for i in range(0, len(f) - 1, max(1, len(f) // 200))]
        res[name] = {"frames": f, "values": v, "mid_index": list(range(0, len(f) - 1, max(1, len(f) // 200))), "mid": mids}
    return res

bpy.ops.wm.read_factory_settings(use_empty=True)
t0 = time.perf_counter()
bpy.ops.import_scene.gltf(filepath=glb)
t1 = time.perf_counter()
obj = [o for o in bpy.data.objects if o.type == "MESH"][0]
key = obj.data.shape_keys
fcs, api = fcurves(key)
imported = dump(fcs)
sc = bpy.context.scene
fps = sc.render.fps / sc.render.fps_base
key.animation_data.action = None
bpy.context.view_layer.objects.active = obj
sys.argv = ["blender", "--", "--object", obj.name]
t2 = time.perf_counter()
runpy.run_path(script, run_name="__main__")
t3 = time.perf_counter()
fcs2, api2 = fcurves(key)
scripted = dump(fcs2)
json.dump({"version": bpy.app.version_string, "fps": fps, "start": sc.frame_start, "import_s": t1 - t0,
           "script_s": t3 - t2, "api": api, "script_api": api2, "imported": imported, "scripted": scripted,
           "keys": [k.name for k in key.key_blocks][1:]}, open(out, "w"))
'''


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sys.path.insert(0, str(REPO / "tests"))  # tests/bpy_env.py: where install.sh --test put bpy
    from bpy_env import find_bpy_python
    ap.add_argument("--python", default=str(find_bpy_python()), help="interpreter with bpy (default: install.sh --test's)")
    ap.add_argument("--minutes", type=float, default=5.0)
    ap.add_argument("--head", choices=["ict", "procedural"], default="ict")
    a = ap.parse_args(argv)
    if not Path(a.python).is_file():
        raise SystemExit(f"no bpy interpreter at {a.python}; run ./install.sh --test or pass --python")

    from winded.character import Character
    from winded.export.blender import write_blender_script
    from winded.export.curves import arkit_columns
    from winded.export.gltf import write_glb
    from winded.export.heads import load_head, procedural_head
    from winded.pipeline import ClipSpec, animate

    t0 = time.perf_counter()
    loops = max(1, int(round(a.minutes * 60 / 1.43)))
    table = animate([ClipSpec(path=CLIP, loop=loops, rest_after_s=30.0)], Character()).table()
    t1 = time.perf_counter()
    head = load_head(SHARED / "heads" / "ict_facekit") if a.head == "ict" else procedural_head()
    names, w = arkit_columns(table)
    t = table.time_s - table.time_s[0]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        glb, script, out = tmp / "face.glb", tmp / "face.blender.py", tmp / "result.json"
        write_glb(glb, head, names, t, w)
        t2 = time.perf_counter()
        write_blender_script(script, table)
        t3 = time.perf_counter()
        side = tmp / "blender_side.py"
        side.write_text(textwrap.dedent(BLENDER_SIDE))
        tb = time.perf_counter()
        proc = subprocess.run([a.python, str(side), str(glb), str(script), str(out)], capture_output=True, text=True)
        te = time.perf_counter()
        if proc.returncode != 0:
            raise SystemExit(proc.stdout[-3000:] + proc.stderr[-3000:])
        res = json.loads(out.read_text())
        glb_mb, script_mb = glb.stat().st_size / 1e6, script.stat().st_size / 1e6

    col = {n: k for k, n in enumerate(names)}
    worst_key = worst_mid = worst_time = 0.0
    worst_script = 0.0
    for name, c in res["imported"].items():
        want = w[:, col[name]] if name in col else np.zeros(len(t))
        worst_key = max(worst_key, float(np.max(np.abs(np.array(c["values"]) - np.clip(want, 0, 1)))))
        worst_time = max(worst_time, float(np.max(np.abs(np.array(c["frames"]) / res["fps"] - t))))
        i = np.array(c["mid_index"])
        mid_want = 0.5 * (np.clip(want[i], 0, 1) + np.clip(want[i + 1], 0, 1))
        worst_mid = max(worst_mid, float(np.max(np.abs(np.array(c["mid"]) - mid_want))))
    for name, c in res["scripted"].items():
        want = np.clip(w[:, col[name]], 0, 1)
        worst_script = max(worst_script, float(np.max(np.abs(np.array(c["values"]) - want))))
    print(f"Blender {res['version']} ({res['api']} actions); head {a.head}: {len(head.positions)} vertices, "
          f"{len(head.target_names)} morph targets")
    print(f"session {t[-1]:.1f} s, {len(t)} keyframes; pipeline {t1 - t0:.1f} s; GLB {glb_mb:.1f} MB written in "
          f"{t2 - t1:.2f} s; Blender script {script_mb:.1f} MB in {t3 - t2:.2f} s")
    print(f"Blender: glTF import {res['import_s']:.2f} s, generated script {res['script_s']:.2f} s "
          f"({res['script_api']} actions), whole subprocess {te - tb:.1f} s")
    print(f"imported f-curves: {len(res['imported'])}; max |value - curve| at keys {worst_key:.2e}, "
          f"half-way between keys {worst_mid:.2e}; max |frame/fps - t| {worst_time:.2e} s")
    print(f"script-keyed f-curves: {len(res['scripted'])}; max |value - curve| {worst_script:.2e}")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from conditions import run

    run(main)
