"""Real Blender (the `bpy` module from PyPI): the .glb imports with its shape keys and f-curves
holding the exported weights, and the generated script keys a mesh's shape keys (slotted
actions on Blender 4.4+).

bpy pins numpy < 2, so it lives in its own virtual environment (install.sh --test makes it, by
default under ~/.cache/winded/; tests/bpy_env.py finds it); Blender runs in a subprocess of that
interpreter.  WINDED_BPY_PYTHON overrides the interpreter."""
from __future__ import annotations

import subprocess
import textwrap

import numpy as np

from bpy_env import run_in_blender
from winded.export.blender import write_blender_script
from winded.export.curves import CurveTable
from winded.export.gltf import write_glb
from winded.export.heads import procedural_head


_run = run_in_blender


def _fcurves_dump():
    # shared Blender-side code: every shape-key f-curve of a Key's action, slotted or legacy
    return """
    def fcurves_of(key):
        ad = key.animation_data
        act = ad.action
        if hasattr(act, "layers") and len(act.layers):
            bag = act.layers[0].strips[0].channelbag(ad.action_slot)
            return list(bag.fcurves), [s.identifier for s in act.slots], ad.action_slot.identifier
        return list(act.fcurves), [], ""

    def dump(fcs):
        out = {}
        for fc in fcs:
            name = fc.data_path.split('"')[1]
            co = [0.0] * (2 * len(fc.keyframe_points))
            fc.keyframe_points.foreach_get("co", co)
            out[name] = {"frames": co[0::2], "values": co[1::2],
                         "interp": sorted({k.interpolation for k in fc.keyframe_points}),
                         "mid": [fc.evaluate(0.5 * (co[2 * i] + co[2 * i + 2])) for i in range(len(co) // 2 - 1)]}
        return out
    """


def test_blender_imports_the_glb_with_the_weights(bpy_python, tmp_path):
    head = procedural_head()
    names = ["jawOpen", "mouthStretchLeft", "eyeSquintRight", "browDownLeft", "cheekPuff"]
    t = np.arange(48) / 24.0
    rng = np.random.default_rng(3)
    w = rng.uniform(0, 1, (t.size, len(names)))
    glb = tmp_path / "face.glb"
    write_glb(glb, head, names, t, w)
    res = _run(bpy_python, tmp_path, f"""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    assert bpy.ops.import_scene.gltf(filepath={str(glb)!r}) == {{"FINISHED"}}
    obj = [o for o in bpy.data.objects if o.type == "MESH"][0]
    key = obj.data.shape_keys
    {textwrap.indent(textwrap.dedent(_fcurves_dump()), "    ").strip()}
    fcs, slots, slot = fcurves_of(key)
    json.dump({{"version": bpy.app.version_string, "keys": [k.name for k in key.key_blocks],
               "fps": bpy.context.scene.render.fps / bpy.context.scene.render.fps_base,
               "verts": len(obj.data.vertices), "curves": dump(fcs), "slots": slots}}, open(OUT, "w"))
    """)
    assert res["keys"] == ["Basis"] + head.target_names
    assert res["verts"] == len(head.positions)
    curves = res["curves"]
    assert set(curves) == set(head.target_names)
    for k, n in enumerate(names):
        c = curves[n]
        np.testing.assert_allclose(np.array(c["frames"]) / res["fps"], t, atol=1e-4, err_msg=n)
        np.testing.assert_allclose(c["values"], w[:, k], atol=1e-6, err_msg=n)
        assert c["interp"] == ["LINEAR"]
        np.testing.assert_allclose(c["mid"], 0.5 * (w[1:, k] + w[:-1, k]), atol=1e-5, err_msg=n)
    for n in set(head.target_names) - set(names):
        assert max(curves[n]["values"]) == 0.0


def test_generated_script_keys_shape_keys_across_spellings(bpy_python, tmp_path):
    t = np.arange(0, 2.0, 1 / 30)
    cols = {"power_w": 100 * t, "arkit_jawOpen": 0.5 + 0.5 * np.sin(3 * t), "arkit_browDownLeft": t / 2,
            "arkit_cheekPuff": t / 4, "arkit_eyeSquintRight": np.abs(np.cos(t)), "arkit_tongueOut": t * 0}
    table = CurveTable(t, cols, {k: "1" for k in cols})
    script = tmp_path / "winded.blender.py"
    write_blender_script(script, table)
    res = _run(bpy_python, tmp_path, f"""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.mesh.primitive_cube_add()
    obj = bpy.context.active_object
    obj.name = "Face"
    for n in ["Basis", "JawOpen", "browDown_L", "cheekPuff_L", "cheekPuff_R", "eyeSquint.R", "smile"]:
        obj.shape_key_add(name=n)
    bpy.ops.mesh.primitive_cube_add()              # another active object: --object picks the face
    sys.argv = ["blender", "--", "--object", "Face"]
    runpy.run_path({str(script)!r}, run_name="__main__")
    key = obj.data.shape_keys
    {textwrap.indent(textwrap.dedent(_fcurves_dump()), "    ").strip()}
    fcs, slots, slot = fcurves_of(key)
    sc = bpy.context.scene
    json.dump({{"curves": dump(fcs), "slots": slots, "slot": slot, "fps": sc.render.fps / sc.render.fps_base,
               "start": sc.frame_start, "end": sc.frame_end, "has_layers": hasattr(key.animation_data.action, "layers")}},
              open(OUT, "w"))
    """)
    curves = res["curves"]
    assert set(curves) == {"JawOpen", "browDown_L", "cheekPuff_L", "cheekPuff_R", "eyeSquint.R"}
    if res["has_layers"]:                    # Blender 4.4+: one slot for the Key, assigned
        assert res["slots"] == [res["slot"]] and res["slot"].startswith("KE")
    expect = {"JawOpen": cols["arkit_jawOpen"], "browDown_L": cols["arkit_browDownLeft"],
              "cheekPuff_L": cols["arkit_cheekPuff"], "cheekPuff_R": cols["arkit_cheekPuff"],
              "eyeSquint.R": cols["arkit_eyeSquintRight"]}
    for name, values in expect.items():
        c = curves[name]
        np.testing.assert_allclose((np.array(c["frames"]) - res["start"]) / res["fps"], t, atol=1e-4)
        np.testing.assert_allclose(c["values"], values, atol=2e-6, err_msg=name)
        assert c["interp"] == ["LINEAR"]
    assert res["end"] >= res["start"] + t[-1] * res["fps"]


def test_generated_script_keys_every_selected_mesh(bpy_python, tmp_path):
    # a face split into meshes (face + teeth): both selected, one slotted action, a slot each
    t = np.arange(0, 1.0, 1 / 24)
    cols = {"arkit_jawOpen": t, "arkit_mouthClose": 1 - t}
    script = tmp_path / "winded.blender.py"
    write_blender_script(script, CurveTable(t, cols, {k: "1" for k in cols}))
    res = _run(bpy_python, tmp_path, f"""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    objs = []
    for name, keys in (("Face", ["Basis", "jawOpen", "mouthClose"]), ("Teeth", ["Basis", "JawOpen"]), ("Hat", [])):
        bpy.ops.mesh.primitive_cube_add()
        o = bpy.context.active_object
        o.name = name
        for k in keys:
            o.shape_key_add(name=k)
        objs.append(o)
    for o in objs:
        o.select_set(True)
    sys.argv = ["blender"]
    runpy.run_path({str(script)!r}, run_name="__main__")
    out = {{}}
    for o in objs[:2]:
        ad = o.data.shape_keys.animation_data
        act = ad.action
        if hasattr(act, "layers"):
            fcs = act.layers[0].strips[0].channelbag(ad.action_slot).fcurves
            out[o.name] = {{"action": act.name, "slots": len(act.slots), "slot": ad.action_slot.identifier,
                           "curves": {{fc.data_path: [fc.evaluate(f) for f in (1, 13)] for fc in fcs}}}}
        else:
            out[o.name] = {{"action": act.name, "slots": 0, "slot": "",
                           "curves": {{fc.data_path: [fc.evaluate(f) for f in (1, 13)] for fc in act.fcurves}}}}
    out["hat_animated"] = objs[2].data.shape_keys is not None
    json.dump(out, open(OUT, "w"))
    """)
    face, teeth = res["Face"], res["Teeth"]
    assert not res["hat_animated"]
    assert set(face["curves"]) == {'key_blocks["jawOpen"].value', 'key_blocks["mouthClose"].value'}
    assert set(teeth["curves"]) == {'key_blocks["JawOpen"].value'}
    np.testing.assert_allclose(face["curves"]['key_blocks["jawOpen"].value'], [0.0, 0.5], atol=1e-6)
    np.testing.assert_allclose(face["curves"]['key_blocks["mouthClose"].value'], [1.0, 0.5], atol=1e-6)
    np.testing.assert_allclose(teeth["curves"]['key_blocks["JawOpen"].value'], [0.0, 0.5], atol=1e-6)
    if face["slots"]:                        # Blender 4.4+: one action, one slot per mesh's Key
        assert face["action"] == teeth["action"] and face["slots"] == 2 and face["slot"] != teeth["slot"]


def test_generated_script_refuses_a_mesh_without_arkit_keys(bpy_python, tmp_path):
    import sys

    from winded.export.curves import write_json
    t = np.arange(3) / 30
    write_json(tmp_path / "c.json", CurveTable(t, {"arkit_jawOpen": t, "hr_bpm": t}, {"arkit_jawOpen": "1", "hr_bpm": "1/min"}))
    script = tmp_path / "s.py"
    r = subprocess.run([sys.executable, "-m", "winded", "export", "blender", str(tmp_path / "c.json"), "-o", str(script)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    res = _run(bpy_python, tmp_path, f"""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.mesh.primitive_cube_add()
    obj = bpy.context.active_object
    obj.shape_key_add(name="Basis"); obj.shape_key_add(name="smile")
    try:
        runpy.run_path({str(script)!r}, run_name="__main__")
        msg = None
    except SystemExit as e:
        msg = str(e)
    json.dump({{"msg": msg}}, open(OUT, "w"))
    """)
    assert res["msg"] and "none of the 1 curves matches a shape key" in res["msg"] and "smile" in res["msg"]


def test_reduced_keys_play_the_full_curves_within_tolerance_in_blender(bpy_python, tmp_path):
    """The default key reduction, through Blender: the glTF importer's f-curves and the script's
    f-curves, evaluated by Blender at every frame of a real clip's session, stay within the
    tolerance of the full curves (+ float32 rounding in the glb)."""
    from conftest import CLIP_PER_CONVENTION
    from winded.character import Character
    from winded.export import DEFAULT_TOLERANCE
    from winded.export.curves import arkit_columns
    from winded.pipeline import ClipSpec, animate

    session = animate([ClipSpec(path=CLIP_PER_CONVENTION["cmu_iclone"], rest_after_s=5)], Character(), fps=24)
    table = session.table()
    names, w = arkit_columns(table)
    w = np.clip(w, 0, 1)
    head = procedural_head()
    glb, script = tmp_path / "face.glb", tmp_path / "winded.blender.py"
    rg = write_glb(glb, head, names, table.time_s, w, key_tolerance=DEFAULT_TOLERANCE)
    rb = write_blender_script(script, table, key_tolerance=DEFAULT_TOLERANCE)
    assert rg.keys < rg.full_keys and rb.keys < 0.5 * rb.full_keys
    n = table.frame_count
    res = _run(bpy_python, tmp_path, f"""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    sc = bpy.context.scene
    sc.render.fps, sc.render.fps_base, sc.frame_start = 24, 1.0, 1
    assert bpy.ops.import_scene.gltf(filepath={str(glb)!r}) == {{"FINISHED"}}
    obj = [o for o in bpy.data.objects if o.type == "MESH"][0]
    key = obj.data.shape_keys
    {textwrap.indent(textwrap.dedent(_fcurves_dump()), "    ").strip()}
    fcs, _, _ = fcurves_of(key)
    # the importer keys at time * scene fps (from frame 0 or 1, whichever it chose: read it back)
    first = min(fc.keyframe_points[0].co[0] for fc in fcs)
    imported = {{fc.data_path.split('"')[1]: [fc.evaluate(first + f) for f in range({n})] for fc in fcs}}
    bpy.ops.wm.read_factory_settings(use_empty=True)
    sc = bpy.context.scene
    sc.render.fps, sc.render.fps_base, sc.frame_start = 24, 1.0, 1
    bpy.ops.mesh.primitive_cube_add()
    face = bpy.context.active_object
    face.shape_key_add(name="Basis")
    for nm in {list(names)!r}:
        face.shape_key_add(name=nm)
    sys.argv = ["blender"]
    runpy.run_path({str(script)!r}, run_name="__main__")
    fcs, _, _ = fcurves_of(face.data.shape_keys)
    scripted = {{fc.data_path.split('"')[1]: [fc.evaluate(1 + f) for f in range({n})] for fc in fcs}}
    json.dump({{"imported": imported, "scripted": scripted}}, open(OUT, "w"))
    """)
    tol = DEFAULT_TOLERANCE
    worst = {"imported": 0.0, "scripted": 0.0}
    for k, name in enumerate(names):
        for kind in worst:
            if name in res[kind]:
                worst[kind] = max(worst[kind], np.abs(np.array(res[kind][name]) - w[:, k]).max())
    print(f"Blender at every frame, tolerance {tol}: glb f-curves off by {worst['imported']:.5f}, "
          f"script f-curves by {worst['scripted']:.5f}; keys {rg.describe()} / {rb.describe()}")
    assert len(res["scripted"]) == len(names) and len(res["imported"]) == len(head.target_names)
    assert worst["scripted"] <= tol + 1e-5
    assert worst["imported"] <= tol + 2e-4  # float32 key times (the glb's) at steep slopes
