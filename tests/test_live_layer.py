"""`winded live --layer`: the effort layered over a performer's live face, causally
(winded.layer.live), against the offline `winded layer` on the same talk, and over real loopback
sockets with a Live Link Face stream (pylivelinkface's encoder, as the iPhone app sends it) or
blend shapes in the VMC stream (python-osc's encoder), beside the streamed body of a shared clip."""
from __future__ import annotations

import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import MOCAP
from live_support import HOST, PacketCollector, free_udp_port, osc_bundle, osc_message, run_server_in_thread, wait_until

RUN = MOCAP / "cmu_iclone" / "002_03.bvh"
WALK = MOCAP / "cmu_iclone" / "007_04.bvh"


def test_live_layer_follows_the_offline_rules_causally():
    from winded.character import Character
    from winded.layer import MOUTH_SHAPES, UPPER_SHAPES, layer
    from winded.layer.live import LiveLayer
    from winded.layer.performance import Performance
    from winded.layer.synth import talking_face
    from winded.pipeline import ClipSpec, animate
    from winded.retarget import ARKIT_INDEX, ARKIT_NAMES

    run = animate([ClipSpec(path=RUN, loop=100, rest_after_s=60.0)], Character.from_flat({"training_level": 3.0})).table()
    t, w, phrases, talking = talking_face(20.0)
    offset = float(run.time_s[-1] - 58.0)  # the talk starts 2 s after the run ends
    offline = layer(Performance(t, w, "talk", "test"), run, offset_s=offset, grow_pauses=False)
    te = run.time_s - offset
    col = lambda n: np.interp(t, te, run.columns[n])  # noqa: E731
    effort = np.stack([col(f"arkit_{n}") for n in ARKIT_NAMES], axis=1)
    rr, nhr, ve = col("respiration_rate_bpm"), col("nhr"), col("ventilation_l_min")
    live = LiveLayer()
    out = np.array([live.step(float(t[k]), w[k], effort[k], rr_bpm=rr[k], nhr=nhr[k], tidal_l=ve[k] / rr[k])
                    for k in range(t.size)])
    # the upper face: speech + effort, frame for frame the offline result
    upper = [ARKIT_INDEX[n] for n in UPPER_SHAPES]
    np.testing.assert_allclose(out[:, upper], offline.arkit_weights[:, upper], atol=1e-9)
    # the mouth inside phrases: the performer's, exactly (speech onsets are not delayed)
    inner = np.zeros(t.size, bool)
    for a, b in phrases:
        inner |= (t >= a) & (t < b - 0.05)
    mouth = [ARKIT_INDEX[n] for n in MOUTH_SHAPES]
    np.testing.assert_allclose(out[np.ix_(inner, mouth)], w[np.ix_(inner, mouth)], atol=1e-12)
    # eyes: the performer's
    blink = ARKIT_INDEX["eyeBlinkLeft"]
    np.testing.assert_array_equal(out[:, blink], w[:, blink])
    # every pause of the breathless talker takes a breath: the mouth opens in it
    jaw = ARKIT_INDEX["jawOpen"]
    pauses = [(b, a2) for (_, b), (a2, _) in zip(phrases[:-1], phrases[1:])]
    for g0, g1 in pauses:
        m = (t > g0 + 0.2) & (t < g1)
        assert out[m, jaw].max() > 0.1, (g0, g1)
    assert live.inhalations >= len(pauses)
    # past the causal hand-over (speech held BRIDGE_S, then CROSSFADE_S), the pause's mouth is the
    # effort's, at least, as offline (plus the gasp): same rule, later start
    from winded.layer import BRIDGE_S, CROSSFADE_S
    handed = np.zeros(t.size, bool)
    for g0, g1 in pauses:
        handed |= (t > g0 + BRIDGE_S + CROSSFADE_S + 0.02) & (t < g1 - CROSSFADE_S - 0.02)  # offline fades in early
    assert handed.sum() > 50
    for arr in (out, offline.arkit_weights):
        assert np.all(arr[handed, jaw] >= effort[handed, jaw] - 1e-9)
    np.testing.assert_allclose(out[np.ix_(handed, upper)], offline.arkit_weights[np.ix_(handed, upper)], atol=1e-9)


@pytest.fixture(scope="module")
def walk_clip():
    from winded.humanoid import map_humanoid
    from winded.live.replay import vmc_clip
    from winded.motion.bvh import load_bvh

    motion = load_bvh(WALK, skip_frames="auto")
    return vmc_clip(motion, map_humanoid(motion.skeleton))


# the performer's face: talking (jaw open, tongue out: mouth shapes effort never makes), eyes wide
# (the performer's own group), inner brows up (added to the effort's); then silent
TALK = {"jawOpen": 0.3, "tongueOut": 0.77, "eyeWideLeft": 0.5, "browInnerUp": 0.2}
SILENT = {"jawOpen": 0.0, "tongueOut": 0.0, "eyeWideLeft": 0.5, "browInnerUp": 0.2}


def _run_layered(config, rx, in_port, clip, send_face):
    """Run a LiveServer on `config`, stream the clip's bones to its VMC port at the clip's rate
    with send_face(socket, talking) beside each frame (talking for the first 60 %), and return
    (every packet winded sent to the collector `rx`, the server's summary)."""
    from winded.character import Character
    from winded.live.server import LiveServer
    from winded.live.vmc import BoneEncoder

    server = LiveServer(Character(), config)
    stop, th = run_server_in_thread(server)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    enc = BoneEncoder(clip.bone_names)
    try:
        for f in range(clip.n_frames):
            send_face(tx, f < 0.6 * clip.n_frames)
            tx.sendto(enc.encode(np.zeros(3), np.array([0, 0, 0, 1.0]), clip.local_positions_m[f],
                                 clip.local_rotations_xyzw[f], f * clip.dt_s), (HOST, in_port))
            time.sleep(clip.dt_s)
        assert wait_until(lambda: server.frames_out >= 10)
        stop.set()
        th.join(10)
        server.close()
        n = server.frames_out + server.idle_frames_out  # all it sent, idle frames included, arrives
        assert wait_until(lambda: len(rx.packets) >= n)
    finally:
        stop.set()
        th.join(10)
        server.close()
        tx.close()
        rx.close()
    return rx.packets, server.summary()


def _check_layered(packets, summary, decode):
    """Output frames: before the face, winded's own; once it came, the performer's mouth and eyes
    while talking, with the brows added; the silence takes a breath."""
    faces = [decode(d) for d in packets]
    talking = [f for f in faces if abs(f["tongueOut"] - 0.77) < 1e-6]
    assert len(talking) >= 10
    for f in talking:
        assert f["jawOpen"] == pytest.approx(0.3, abs=1e-6) and f["eyeWideLeft"] == pytest.approx(0.5, abs=1e-6)
        assert f["browInnerUp"] >= 0.2 - 1e-6
    assert all(f["eyeWideLeft"] == pytest.approx(0.5, abs=1e-6) or f["eyeWideLeft"] < 1e-6 for f in faces)
    assert summary["layer"]["speech_frames"] >= 10 and summary["layer"]["inhalations"] >= 1
    after = faces[faces.index(talking[-1]) + 1:]
    assert any(f["jawOpen"] > 0.1 and f["tongueOut"] < 0.7 for f in after)  # the breath after the talk


def test_live_layers_a_live_link_face_stream_instead_of_relaying_it(walk_clip):
    from pylivelinkface import FaceBlendShape, PyLiveLinkFace

    from winded.live.livelink import decode_packet
    from winded.live.server import LiveConfig
    from winded.retarget import ARKIT_NAMES

    rx = PacketCollector()
    in_port, face_port = free_udp_port(), free_udp_port()
    cfg = LiveConfig(input_url=f"vmc://{HOST}:{in_port}", layer=True,
                     face_input_url=f"livelink://{HOST}:{face_port}",
                     outputs=(f"livelink://{HOST}:{rx.port}",))
    phone = PyLiveLinkFace("Performer_iPhone", fps=60)

    def send_face(tx, talking):
        for name, v in (TALK if talking else SILENT).items():
            phone.set_blendshape(FaceBlendShape[name[0].upper() + name[1:]], v, no_filter=True)
        tx.sendto(phone.encode(), (HOST, face_port))

    packets, s = _run_layered(cfg, rx, in_port, walk_clip, send_face)
    assert all(decode_packet(d).subject == "winded" for d in packets)  # layered, not relayed
    assert s["livelink_in"]["relayed"] == 0 and s["livelink_in"]["packets"] > 0
    _check_layered(packets, s, lambda d: dict(zip(ARKIT_NAMES, decode_packet(d).arkit())))


def test_live_layers_blend_shapes_that_come_in_the_vmc_stream(walk_clip):
    from pythonosc.osc_bundle import OscBundle

    from winded.live.server import LiveConfig

    rx = PacketCollector()
    in_port = free_udp_port()
    cfg = LiveConfig(input_url=f"vmc://{HOST}:{in_port}", layer=True, blend_names="arkit",
                     outputs=(f"vmc://{HOST}:{rx.port}",))

    def send_face(tx, talking):  # Perfect Sync clip names (JawOpen), as VMC senders write them
        face = TALK if talking else SILENT
        msgs = [osc_message("/VMC/Ext/Blend/Val", n[0].upper() + n[1:], v) for n, v in face.items()]
        tx.sendto(osc_bundle(*msgs, osc_message("/VMC/Ext/Blend/Apply")), (HOST, in_port))

    packets, s = _run_layered(cfg, rx, in_port, walk_clip, send_face)
    assert s["layer"]["faces_in_vmc"] > 0 and s["malformed"] == 0

    def decode(d):
        return {m.params[0]: m.params[1] for m in OscBundle(d) if m.address == "/VMC/Ext/Blend/Val"}

    _check_layered(packets, s, decode)


def test_layer_options_are_checked_in_one_line():
    for args, msg in ((["--layer", "--in", "ws://127.0.0.1:0"], "--layer needs the performer's face"),
                      (["--layer", "--layer-weights", "chin=2"], "--layer-weights: unknown group 'chin'")):
        r = subprocess.run([sys.executable, "-m", "winded", "live", *args, "--duration", "1"],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
        assert msg in r.stderr.strip().splitlines()[-1]
