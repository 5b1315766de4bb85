"""`winded replay`: BVH clips as VMC bone streams (Unity HumanBodyBones names, Unity space,
the spec's argument types), paced at the clip's frame rate, looped with a continuous clock;
the local transforms rebuild the clip's world pose exactly."""
from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from pythonosc.osc_bundle import OscBundle

from conftest import CLIP_PER_CONVENTION, MOCAP
from live_support import interrupt, kill_if_running, osc_typetags, UdpReceiver
from winded.errors import ParameterError
from winded.humanoid import map_humanoid
from winded.live.replay import parse_udp_url, replay, vmc_clip
from winded.live.vmc import UNITY_BONES, unity_to_winded_positions, unity_to_winded_quaternions
from winded.motion.bvh import load_bvh
from winded.motion.fk import forward_kinematics

SHORT = MOCAP / "cmu_iclone" / "002_03.bvh"  # run/jog, 86 frames at 60 fps


@pytest.mark.parametrize("convention", sorted(CLIP_PER_CONVENTION))
def test_local_transforms_rebuild_the_clip_world_pose(convention):
    motion = load_bvh(CLIP_PER_CONVENTION[convention], skip_frames="auto")
    h = map_humanoid(motion.skeleton)
    clip = vmc_clip(motion, h)
    assert clip.bone_names[0] == "Hips" and set(clip.bone_names) <= set(UNITY_BONES)
    for b in ("LeftUpperLeg", "RightLowerLeg", "LeftHand", "Head", "Spine"):
        assert b in clip.bone_names
    pos, rot = forward_kinematics(clip.parents, clip.local_positions_m, clip.local_rotations_xyzw)
    joints = [h.index[b[:1].lower() + b[1:]] for b in clip.bone_names]
    np.testing.assert_allclose(pos, motion.positions_m[:, joints], atol=1e-9)
    dots = np.abs(np.einsum("fbc,fbc->fb", rot, motion.rotations_xyzw[:, joints]))
    np.testing.assert_allclose(dots, 1.0, atol=1e-9)


class RawListener(UdpReceiver):
    """Plain UDP socket keeping (arrival perf_counter s, datagram); decoded with python-osc."""

    def __init__(self):
        self.packets: list[tuple[float, bytes]] = []
        super().__init__(poll_s=0.2)

    def on_packet(self, data, t_s):
        self.packets.append((t_s, data))


def test_replay_sends_vmc_bundles_per_spec_at_the_clip_rate_and_loops():
    motion = load_bvh(SHORT, skip_frames="auto")
    clip = vmc_clip(motion)
    rx = RawListener()
    try:
        stats = replay(clip, "127.0.0.1", rx.port, loop=2, speed=2.0)
        time.sleep(0.2)
    finally:
        rx.close()
    n = clip.n_frames
    assert stats.frames_sent == 2 * n and stats.loops_done == 2
    assert len(rx.packets) == 2 * n  # loopback does not lose datagrams at this rate
    times, first = [], None
    for _, data in rx.packets:
        assert OscBundle.dgram_is_bundle(data)
        msgs = list(OscBundle(data))
        assert msgs[0].address == "/VMC/Ext/Root/Pos" and osc_typetags(msgs[0].dgram) == ",sfffffff"
        bones = msgs[1:-2]
        assert all(m.address == "/VMC/Ext/Bone/Pos" and osc_typetags(m.dgram) == ",sfffffff" for m in bones)
        assert [m.params[0] for m in bones] == list(clip.bone_names)
        assert msgs[-2].address == "/VMC/Ext/OK" and osc_typetags(msgs[-2].dgram) == ",i" and msgs[-2].params == [1]
        assert msgs[-1].address == "/VMC/Ext/T" and osc_typetags(msgs[-1].dgram) == ",f"
        times.append(msgs[-1].params[0])
        if first is None:
            first = bones
    # the clip clock continues across loops; pacing follows --speed
    np.testing.assert_allclose(np.diff(times), clip.dt_s, atol=1e-5)
    arrival = np.array([t for t, _ in rx.packets])
    expected_s = (2 * n - 1) * clip.dt_s / 2.0
    print(f"replay: {2 * n} frames over {arrival[-1] - arrival[0]:.3f} s (expected {expected_s:.3f} s), "
          f"{stats.late_frames} late")
    assert arrival[-1] - arrival[0] == pytest.approx(expected_s, rel=0.1, abs=0.05)
    # first frame on the wire = the clip's first frame, in Unity's left-handed space
    p = np.array([m.params[1:4] for m in first])
    q = np.array([m.params[4:8] for m in first])
    np.testing.assert_allclose(unity_to_winded_positions(p), clip.local_positions_m[0], atol=1e-5)
    np.testing.assert_allclose(np.abs(np.einsum("bc,bc->b", unity_to_winded_quaternions(q), clip.local_rotations_xyzw[0])), 1.0, atol=1e-5)


def test_replay_stops_on_request_and_rejects_bad_arguments():
    clip = vmc_clip(load_bvh(SHORT, skip_frames="auto"))
    stop = threading.Event()
    seen = []

    def on_frame(k, t):
        seen.append(k)
        if k == 10:
            stop.set()

    stats = replay(clip, "127.0.0.1", 9, loop=5, stop=stop, on_frame=on_frame)  # port 9: discard, nobody listening
    assert stats.frames_sent == 10
    with pytest.raises(ParameterError, match="--loop"):
        replay(clip, "127.0.0.1", 9, loop=0)
    with pytest.raises(ParameterError, match="--speed"):
        replay(clip, "127.0.0.1", 9, speed=0)
    assert parse_udp_url("vmc://[::1]:39539", schemes=("vmc",)) == ("vmc", "::1", 39539)
    for bad, what in (("127.0.0.1:39539", "SCHEME://"), ("udp://127.0.0.1:1", "unsupported scheme"),
                      ("vmc://127.0.0.1", "missing port"), ("vmc://127.0.0.1:99999", "0-65535"),
                      ("vmc://127.0.0.1:abc", "integer")):
        with pytest.raises(ParameterError, match=what):
            parse_udp_url(bad, schemes=("vmc",))


def test_replay_and_live_command_errors_are_one_line_exit_2(tmp_path, capsys):
    from winded.cli import main

    bad = tmp_path / "broken.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n")
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", 0))  # a port already taken
    cases = ((["replay", str(tmp_path / "missing.bvh"), "--out", "vmc://127.0.0.1:9"], "no such clip file"),
             (["replay", str(bad), "--out", "vmc://127.0.0.1:9"], "broken.bvh"),
             (["replay", "--demo", "--out", "vmc://127.0.0.1"], "missing port"),
             (["live", "--in", f"vmc://127.0.0.1:{busy.getsockname()[1]}"], "cannot listen"),
             (["live", "--in", "vmc://127.0.0.1:0", "--out", "tcp://127.0.0.1:1"], "unsupported scheme"),
             (["live", "--in", "udp://127.0.0.1:0"], "unsupported scheme"),
             (["live", "--in", "vmc://127.0.0.1:0", "--param-names", "pulse=X"], "--param-names"),
             (["live", "--gap", "0"], "gap"))
    try:
        for args, needle in cases:
            with pytest.raises(SystemExit) as e:
                main(args)
            err = capsys.readouterr().err
            assert e.value.code == 2, (args, err)
            lines = err.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith("winded: error:") and needle in lines[0], (args, err)
    finally:
        busy.close()


def test_replay_demo_streams_the_workout_until_ctrl_c():

    rx = RawListener()
    try:
        proc = subprocess.Popen([sys.executable, "-m", "winded", "replay", "--demo", "--out", f"vmc://127.0.0.1:{rx.port}",
                                 "--speed", "4"], stderr=subprocess.PIPE, text=True)
        deadline = time.time() + 120  # generous: it builds the 320 s workout first, on a busy machine
        while len(rx.packets) < 60 and time.time() < deadline and proc.poll() is None:
            time.sleep(0.05)
        assert len(rx.packets) >= 60, "replay --demo sent nothing within the deadline"
        err = interrupt(proc, 30)  # Ctrl-C: clean stop and its summary
    finally:
        kill_if_running(proc)
        rx.close()
    assert proc.returncode == 0 and "sent" in err, err
    msgs = list(OscBundle(rx.packets[-1][1]))
    names = [m.params[0] for m in msgs if m.address == "/VMC/Ext/Bone/Pos"]
    assert names[0] == "Hips" and {"LeftUpperLeg", "RightHand", "Head"} <= set(names)
    t = [list(OscBundle(d))[-1].params[0] for _, d in rx.packets[:20]]
    np.testing.assert_allclose(np.diff(t), 1 / 60, atol=1e-5)  # the workout at 60 fps
