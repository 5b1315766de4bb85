"""libwinded builds from a clean checkout with CMake (the tests build it themselves into a
temporary directory), its own C tests pass under ctest, and the C example drives a character
from a shared BVH clip to the same face and heart as the Python pipeline."""
from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest

from conftest import MOCAP
from runtime_support import built, library
from winded import native


def test_ctest_runs_the_c_api_tests():
    d = built()
    r = subprocess.run(["ctest", "--output-on-failure"], cwd=d, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "100% tests passed" in r.stdout
    r = subprocess.run([str(d / "test_winded")], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0 and "libwinded API tests passed" in r.stdout, r.stderr


def test_example_drives_a_character_from_a_bvh_clip_like_python(tmp_path):
    from winded.body import Loads
    from winded.character import Character
    from winded.live.engine import StreamingPipeline
    from winded.live.vmc import present_parents
    from winded.motion import load_bvh
    from winded.physiology.person import Person

    clip = MOCAP / "cmu_iclone" / "007_12.bvh"
    poses = tmp_path / "clip.poses"
    assert subprocess.run([sys.executable, "-m", "winded.native", "poses", str(clip), "-o", str(poses)],
                          capture_output=True, text=True, timeout=300).returncode == 0
    loops = 6
    r = subprocess.run([str(built() / "bvh_character"), str(poses), str(loops)], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    last = r.stdout.strip().splitlines()[-1]
    got = dict(zip(("t", "power", "hr", "nhr", "jaw", "stretch"), map(float, re.findall(r"-?\d+\.\d+", last))))
    # the same frames through the Python reference (the example's character: 80 kg, 10 kg on the back)
    lines = poses.read_text().splitlines()
    names = lines[1].split()
    rows = np.array([[float(v) for v in ln.split()] for ln in lines[2:]])
    B = len(names)
    fps = float(lines[0].split()[4])
    ch = Character(person=Person(mass_kg=80), loads=Loads(back_kg=10))
    world0 = rows[0, :3 * B].reshape(B, 3)
    par = present_parents(names)
    local = world0.copy()
    local[par >= 0] = world0[par >= 0] - world0[par[par >= 0]]
    py = StreamingPipeline(ch, names, local, mode="world", rest_world_positions_m=world0)
    for k in range(len(rows) * loops):
        row = rows[k % len(rows)]
        out = py.push_world(row[:3 * B].reshape(B, 3), row[3 * B:].reshape(B, 4), k / fps)
    assert got["t"] == pytest.approx(out.t_s, abs=1e-3)
    assert got["hr"] == pytest.approx(out.hr_bpm, abs=0.06) and got["nhr"] == pytest.approx(out.nhr, abs=1e-4)
    assert got["stretch"] == pytest.approx(out.arkit[29], abs=1e-4) and got["power"] == pytest.approx(out.power_w_per_kg, abs=6e-3)
    assert got["power"] > 1.0  # a brisk walk: the example really moved the character
    assert len(load_bvh(clip).skeleton.names) > B  # from the clip's full skeleton to the humanoid bones


def test_bad_options_and_inputs_get_one_message_naming_the_field():
    import ctypes

    import winded.errors
    from winded.character import Character

    lib = library()
    o = native.options_for(Character())
    o.vo2max_ml_kg_min = 500.0
    err = ctypes.create_string_buffer(256)
    h = ctypes.c_void_p()
    assert lib.winded_heart_create(ctypes.byref(o), ctypes.byref(h), err, 256) == 1 and not h.value
    assert err.value.decode() == "VO2max must be 10-95 ml/kg/min, got 500"
    with pytest.raises(winded.errors.InputError, match="dt_s must be > 0"):
        native.NativeHeart(Character()).step(1.0, 0.0)
    with pytest.raises(winded.errors.InputError, match="power_w_by_region.2. is not finite"):
        native.NativeFace(Character(), body_mass_kg=70, displaced_mass_kg=70).push(100.0, [0, 0, np.nan, 0], 0, 0, 13, 0, 0.01)


def test_winded_live_runs_on_the_native_pipeline_and_refuses_a_missing_one(tmp_path):
    """`winded live --runtime native`: a VMC stream through a real UDP socket is stepped by
    libwinded (the engine is a NativePipeline); asking for native without the library, or for
    an unknown runtime, is one line, exit 2."""
    import os
    import socket
    import time

    from live_support import free_udp_port, run_server_in_thread
    from winded.character import Character
    from winded.cli.live import _engine_factory
    from winded.live.replay import vmc_clip
    from winded.live.server import LiveConfig, LiveServer
    from winded.live.vmc import BoneEncoder
    from winded.motion import load_bvh

    library()
    env = dict(os.environ, WINDED_NATIVE_LIB=str(tmp_path / "missing.so"))
    r = subprocess.run([sys.executable, "-m", "winded", "live", "--runtime", "native", "--duration", "1"], env=env,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "not built" in r.stderr and "Traceback" not in r.stderr, r.stderr
    r = subprocess.run([sys.executable, "-m", "winded", "live", "--runtime", "rust", "--duration", "1"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "--runtime must be auto, native or python" in r.stderr, r.stderr

    clip = vmc_clip(load_bvh(MOCAP / "cmu_iclone" / "002_03.bvh"))
    in_port = free_udp_port()
    cfg = LiveConfig(input_url=f"vmc://127.0.0.1:{in_port}", outputs=())
    ch = Character()
    server = LiveServer(ch, cfg, engine_factory=_engine_factory("native", ch, cfg, lambda t: None))
    stop, th = run_server_in_thread(server)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    enc = BoneEncoder(clip.bone_names)
    try:
        for f in range(clip.n_frames):
            tx.sendto(enc.encode(np.zeros(3), np.array([0, 0, 0, 1.0]), clip.local_positions_m[f],
                                 clip.local_rotations_xyzw[f], f * clip.dt_s), ("127.0.0.1", in_port))
            time.sleep(1 / 60)
        deadline = time.monotonic() + 60
        while server.summary()["frames_out"] < 20 and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        stop.set()
        th.join(10)
        server.close()
        tx.close()
    assert type(server.engine).__name__ == "NativePipeline" and server.summary()["frames_out"] >= 20
    # every frame out was stepped by the library; the clip moved the body there
    info = server.engine.info()
    assert info["frames"] >= server.summary()["frames_out"] - 1 and info["n_segments"] == 14
    assert server.engine.t_last_s is not None and server.engine._frame.power_w_per_kg > 0.5
