"""Live Link Face UDP packets (issue 23), checked against PyPI's pylivelinkface (an independent
encoder/decoder of the app's packets): winded's packets decode to the same 61 values and frame
times, pylivelinkface's packets are read by winded's input; `winded live --out livelink://` and
`winded replay --out livelink://` over real loopback sockets; the head rotation against scipy."""
from __future__ import annotations

import socket
import struct
import subprocess
import sys
import time

import numpy as np
import pytest
from pylivelinkface import FaceBlendShape, PyLiveLinkFace
from scipy.spatial.transform import Rotation

from conftest import MOCAP
from live_support import (HOST, PacketCollector, free_udp_port, interrupt, kill_if_running, run_server_in_thread,
                          wait_until)
from winded.export.livelink import LIVELINK_NAMES
from winded.live.livelink import (LiveLinkEncoder, MalformedPacket, body_basis, decode_packet, frame_time,
                                  head_angles)
from winded.retarget import ARKIT_NAMES

CLIP = MOCAP / "cmu_iclone" / "007_04.bvh"  # CMU walk, Character Creator skeleton, 60 fps, 225 frames


def _f32(x):
    return np.asarray(x, dtype=np.float32).astype(np.float64)


def _arkit_in_packet_order(w52):
    return np.array([w52[ARKIT_NAMES.index(n[0].lower() + n[1:])] for n in LIVELINK_NAMES[:52]])


def test_pylivelinkface_decodes_winded_packets(rng):
    enc = LiveLinkEncoder("winded-test", "0D6B1C1E-6A1B-4C5E-9A77-3C2B1E0F4A55")
    for t in (0.0, 1 / 60, 12.3456, 3600 * 7 + 0.1234567, 86399.99):
        w = rng.random(52)
        head = rng.uniform(-0.5, 0.5, 3)
        data = enc.encode(w, t, head)
        ok, face = PyLiveLinkFace.decode(data)
        assert ok
        assert face.name == "winded-test"
        # pylivelinkface reads the device id at fixed offsets 4..41: the low byte of the
        # big-endian length (0x24 = '$') and the 36 characters (docs/live.md)
        assert face.uuid == "$0D6B1C1E-6A1B-4C5E-9A77-3C2B1E0F4A55"
        assert face._version == 6
        assert (face.fps, face._denominator) == (60, 1)
        assert face._frames + face._sub_frame == pytest.approx(t * 60, abs=1e-3)
        assert 0 <= face._sub_frame < 1
        got = np.array([face.get_blendshape(FaceBlendShape(i)) for i in range(61)])
        want = np.concatenate([_arkit_in_packet_order(w), head, np.zeros(6)])
        np.testing.assert_array_equal(got, _f32(want))
        # the names pylivelinkface gives the 61 slots are winded's table
        assert [FaceBlendShape(i).name for i in range(61)] == list(LIVELINK_NAMES)
        back = decode_packet(data)
        assert back.time_s == pytest.approx(t, abs=1e-6) and back.subject == "winded-test"
        np.testing.assert_array_equal(back.arkit(), _f32(w))


def test_winded_reads_pylivelinkface_packets():
    for fps in (60, 30):
        face = PyLiveLinkFace("iPhone", fps=fps)
        values = np.linspace(0.0, 0.6, 61)
        for i, v in enumerate(values):
            face.set_blendshape(FaceBlendShape(i), float(v), no_filter=True)
        data = face.encode()
        pkt = decode_packet(data)
        assert pkt.subject == "iPhone" and pkt.version == 6
        assert pkt.device_id == face.uuid[1:]  # its '$' is the length byte (see above)
        np.testing.assert_array_equal(pkt.values, _f32(values))
        assert pkt.rate_numerator == fps
        # pylivelinkface writes the rate's denominator as int(fps / 60): 1 at 60 fps, 0 (an
        # invalid FFrameRate) at 30; winded reads the packet and leaves its time undefined
        if fps == 60:
            assert pkt.rate_denominator == 1 and np.isfinite(pkt.time_s)
        else:
            assert pkt.rate_denominator == 0 and np.isnan(pkt.time_s)


def test_malformed_packets_are_refused(rng):
    good = LiveLinkEncoder("s", "d").encode(rng.random(52), 1.0)
    for n in range(len(good)):
        with pytest.raises(MalformedPacket):
            decode_packet(good[:n])
    with pytest.raises(MalformedPacket, match="version 5"):
        decode_packet(b"\x05" + good[1:])
    with pytest.raises(MalformedPacket, match="count 52"):
        i = len(good) - 61 * 4 - 1
        decode_packet(good[:i] + b"\x34" + good[i + 1:])
    with pytest.raises(MalformedPacket, match="non-finite"):
        decode_packet(good[:-4] + struct.pack(">f", float("nan")))
    with pytest.raises(MalformedPacket, match="length"):
        decode_packet(good[:1] + struct.pack(">i", 10 ** 6) + good[5:])
    with pytest.raises(MalformedPacket):
        decode_packet(good + b"\0")


def test_frame_time_is_exact_and_sub_frame_below_one():
    for t in (0.0, 1 / 60, 1 / 60 - 1e-12, 10.0 + 59.9999999 / 60, 12345.678):
        f, sub = frame_time(t)
        assert 0.0 <= np.float32(sub) < 1.0
        assert (f + sub) / 60 == pytest.approx(t, abs=1e-9)


def test_head_angles_match_scipy_and_the_app_signs(rng):
    torso = Rotation.random(200, random_state=3)
    angles = rng.uniform(-0.7, 0.7, (200, 3))  # yaw, pitch, roll
    rel = Rotation.from_euler("YXZ", angles * [1, -1, 1])  # pitch up is a negative turn about +x
    got = head_angles((torso * rel).as_quat(), torso.as_quat())
    np.testing.assert_allclose(got, angles, atol=1e-9)
    # a body facing -z (its left at -x): the same head motion in its own axes
    basis = body_basis([-0.1, 1.0, 0.0], [0.1, 1.0, 0.0])
    b = Rotation.from_quat(basis)
    np.testing.assert_allclose(b.apply([[1, 0, 0], [0, 0, 1]]), [[-1, 0, 0], [0, 0, -1]], atol=1e-12)
    got = head_angles((torso * b * rel * b.inv()).as_quat(), torso.as_quat(), basis)
    np.testing.assert_allclose(got, angles, atol=1e-9)
    # one frame (the live path, plain floats) gives what the array path gives
    for k in range(5):
        np.testing.assert_allclose(head_angles((torso[k] * b * rel[k] * b.inv()).as_quat(), torso[k].as_quat(), basis),
                                   angles[k], atol=1e-9)
    # signs on a body facing +z, left +x: turn left, nod up, tilt right
    ident = [0, 0, 0, 1.0]
    forward_after = lambda q: Rotation.from_quat(q).apply([0, 0, 1.0])  # noqa: E731
    turn_left = Rotation.from_euler("y", 0.3).as_quat()
    assert forward_after(turn_left)[0] > 0 and head_angles(turn_left, ident)[0] == pytest.approx(0.3)
    nod_up = Rotation.from_euler("x", -0.2).as_quat()
    assert forward_after(nod_up)[1] > 0 and head_angles(nod_up, ident)[1] == pytest.approx(0.2)
    tilt_right = Rotation.from_euler("z", 0.1).as_quat()
    assert Rotation.from_quat(tilt_right).apply([0, 1.0, 0])[0] < 0  # the top of the head to the right (-x)
    assert head_angles(tilt_right, ident)[2] == pytest.approx(0.1)


@pytest.fixture(scope="module")
def walk():
    from winded.humanoid import map_humanoid
    from winded.live.replay import clip_head_angles, vmc_clip
    from winded.motion.bvh import load_bvh

    motion = load_bvh(CLIP, skip_frames="auto")  # as `winded replay` reads it
    hmap = map_humanoid(motion.skeleton)
    return motion, vmc_clip(motion, hmap), clip_head_angles(motion, hmap)


def test_live_sends_one_live_link_packet_per_output_frame_with_the_vmc_face_and_the_head(walk):
    from pythonosc.osc_bundle import OscBundle

    from winded.character import Character
    from winded.live.server import LiveConfig, LiveServer

    motion, clip, head = walk
    ll, vmc = PacketCollector(), PacketCollector()
    in_port = free_udp_port()
    server = LiveServer(Character(), LiveConfig(
        input_url=f"vmc://{HOST}:{in_port}", subject="effort",
        outputs=(f"livelink://{HOST}:{ll.port}", f"vmc://{HOST}:{vmc.port}")))
    stop, th = run_server_in_thread(server)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    from winded.live.vmc import BoneEncoder

    enc = BoneEncoder(clip.bone_names)
    try:
        for f in range(clip.n_frames):
            tx.sendto(enc.encode(np.zeros(3), np.array([0, 0, 0, 1.0]), clip.local_positions_m[f],
                                 clip.local_rotations_xyzw[f], f * clip.dt_s), (HOST, in_port))
            time.sleep(clip.dt_s)
        assert wait_until(lambda: server.frames_out >= 10)
        stop.set()
        th.join(10)
        server.close()
        # everything winded sent (idle frames included) is read before the receivers close
        n = server.frames_out + server.idle_frames_out
        assert wait_until(lambda: len(ll.packets) >= n and len(vmc.packets) >= n)
    finally:
        stop.set()
        th.join(10)
        server.close()
        tx.close()
        ll.close()
        vmc.close()
    s = server.summary()
    assert len(ll.packets) == len(vmc.packets) == n  # one packet per output frame
    assert n >= 10
    for data, bundle in zip(ll.packets, vmc.packets):
        ok, face = PyLiveLinkFace.decode(data)
        assert ok and face.name == "effort"
        b = OscBundle(bundle)
        msgs = [m for m in b]
        blend = {m.params[0]: m.params[1] for m in msgs if m.address == "/VMC/Ext/Blend/Val"}
        t_pose = [m.params[0] for m in msgs if m.address == "/VMC/Ext/T"][0]
        got = np.array([face.get_blendshape(FaceBlendShape(i)) for i in range(52)])
        np.testing.assert_allclose(got, [blend[n] for n in LIVELINK_NAMES[:52]], atol=1e-7)
        # the head: live FK over the streamed local rotations against the clip's world rotations
        k = int(round(t_pose / clip.dt_s))
        ypr = [face.get_blendshape(FaceBlendShape(52 + i)) for i in range(3)]
        np.testing.assert_allclose(ypr, head[k], atol=2e-4)
    heads = np.array([[PyLiveLinkFace.decode(d)[1].get_blendshape(FaceBlendShape(52 + i)) for i in range(3)]
                      for d in ll.packets])
    assert np.ptp(heads[:, 0]) > 0.01  # a walk turns the head a little: not zeros
    times = np.array([decode_packet(d).time_s for d in ll.packets])
    assert np.all(np.diff(times) > 0)


def test_live_relays_a_phone_face_stream_beside_its_own_subject():
    from winded.character import Character
    from winded.live.server import LiveConfig, LiveServer

    ll = PacketCollector()
    face_port = free_udp_port()
    notices = []
    server = LiveServer(Character(), LiveConfig(
        input_url=f"vmc://{HOST}:0", face_input_url=f"livelink://{HOST}:{face_port}",
        outputs=(f"livelink://{HOST}:{ll.port}",)), on_notice=notices.append)
    stop, th = run_server_in_thread(server)
    phone = PyLiveLinkFace("Performer_iPhone", fps=60)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sent = []
    try:
        for k in range(20):
            phone.set_blendshape(FaceBlendShape.JawOpen, k / 20, no_filter=True)
            data = phone.encode()
            sent.append(data)
            tx.sendto(data, (HOST, face_port))
            tx.sendto(b"\x06not a face", (HOST, face_port))
            time.sleep(0.005)
        assert wait_until(lambda: len(ll.packets) >= 20 and server.face_input.malformed >= 20)
    finally:
        stop.set()
        th.join(10)
        server.close()
        tx.close()
        ll.close()
    assert ll.packets == sent  # relayed byte for byte, the garbage left out
    s = server.summary()
    assert s["livelink_in"] == {"packets": 40, "malformed": 20, "relayed": 20, "subjects": {"Performer_iPhone": 20}}
    assert any("Performer_iPhone" in n for n in notices)


def test_replay_streams_the_clip_face_as_live_link_packets(walk):
    from winded.character import Character
    from winded.pipeline import ClipSpec, animate

    motion, clip, head = walk
    rx = PacketCollector()
    proc = subprocess.Popen([sys.executable, "-m", "winded", "replay", str(CLIP), "--out", f"livelink://{HOST}:{rx.port}",
                             "--subject", "walker", "--speed", "4", "-q"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        proc.wait(timeout=300)
        assert wait_until(lambda: len(rx.packets) >= clip.n_frames, 20)
    finally:
        kill_if_running(proc)
        rx.close()
    assert proc.returncode == 0, proc.stderr.read()
    assert len(rx.packets) == clip.n_frames
    session = animate([ClipSpec(motion=motion)], Character())
    t_rel = session.time_s - session.time_s[0]
    for k, data in enumerate(rx.packets):
        ok, face = PyLiveLinkFace.decode(data)
        assert ok and face.name == "walker"
        assert (face._frames + face._sub_frame) / 60 == pytest.approx(k * clip.dt_s, abs=1e-5)
        got = np.array([face.get_blendshape(FaceBlendShape(i)) for i in range(61)])
        w = np.array([np.interp(k * clip.dt_s, t_rel, session.arkit_weights[:, j]) for j in range(52)])
        np.testing.assert_allclose(got[:52], _arkit_in_packet_order(w), atol=1e-6)
        np.testing.assert_allclose(got[52:55], head[k], atol=1e-6)
        np.testing.assert_array_equal(got[55:], 0.0)


def test_bad_live_link_options_are_one_line(tmp_path):
    for args, msg in ((["live", "--out", "livelink://127.0.0.1:11111", "--subject", "bad\nname", "--duration", "1"], "--subject"),
                      (["live", "--in", "livelink://127.0.0.1:1", "--in", "livelink://127.0.0.1:2"], "--in"),
                      (["replay", str(CLIP), "--out", "livelink://127.0.0.1:x"], "port")):
        r = subprocess.run([sys.executable, "-m", "winded", *args], capture_output=True, text=True, timeout=120)
        assert r.returncode == 2, (args, r.stderr)
        assert msg in r.stderr and "Traceback" not in r.stderr
