"""VMC layer of `winded live`: Unity bones and handedness, packet types per the VMC spec (read
back with python-osc, not winded's parser), the parser on packets built by python-osc the way
performers send them, and the live loop end to end over real UDP sockets on loopback:
`winded replay` streams a shared clip, the live server processes it, a python-osc listener
receives the blend shapes, and the curves match `winded animate`'s offline result."""
from __future__ import annotations

import re
import socket
import threading
import time

import numpy as np
import pytest
from pythonosc.osc_bundle import OscBundle
from pythonosc.osc_message import OscMessage
from scipy.spatial.transform import Rotation

from conftest import MOCAP
from live_support import free_udp_port, interrupt, kill_if_running, osc_bundle, osc_message, osc_typetags, run_server_in_thread
from winded.live.vmc import (UNITY_BONES, UNITY_PARENT, BlendEncoder, BoneEncoder, ParamEncoder, VmcParser,
                             present_parents, unity_to_winded_positions, unity_to_winded_quaternions)


# ------------------------------------------------------------------------- tables, space
def test_unity_bone_table_is_humanbodybones_in_parent_order():
    assert len(UNITY_BONES) == 55 and len(set(UNITY_BONES)) == 55
    for name in ("Hips", "UpperChest", "LeftToes", "RightLittleDistal", "Jaw", "LeftEye", "LeftThumbProximal"):
        assert name in UNITY_BONES
    seen = set()
    for b in UNITY_BONES:
        p = UNITY_PARENT[b]
        assert p is None or p in seen, f"{b} before its parent {p}"
        seen.add(b)
    # optional bones missing: the nearest present ancestor becomes the parent
    bones = ("Hips", "Spine", "Chest", "Neck", "Head", "LeftUpperArm")
    par = present_parents(bones)
    assert [bones[p] if p >= 0 else None for p in par] == [None, "Hips", "Spine", "Chest", "Neck", "Chest"]


def test_left_handed_conversion_preserves_rotation_of_mirrored_vectors(rng):
    # Unity (left-handed) -> winded (right-handed) is the x mirror M: R' p' must equal M (R p)
    q_unity = Rotation.random(200, random_state=1).as_quat()
    p_unity = rng.normal(size=(200, 3))
    rotated_unity = Rotation.from_quat(q_unity).apply(p_unity)
    q_w = unity_to_winded_quaternions(q_unity)
    p_w = unity_to_winded_positions(p_unity)
    np.testing.assert_allclose(Rotation.from_quat(q_w).apply(p_w), unity_to_winded_positions(rotated_unity), atol=1e-12)
    # and it is an involution
    np.testing.assert_allclose(unity_to_winded_quaternions(q_w), q_unity)


# ------------------------------------------------------------------------- encoders
def test_blend_bundle_follows_the_vmc_spec_read_by_python_osc():
    names = ["JawOpen", "MouthStretchLeft", "BrowInnerUp"]
    enc = BlendEncoder(names)
    dgram = enc.encode(np.array([0.25, 1.5, -0.2]), 12.5)
    assert OscBundle.dgram_is_bundle(dgram)
    msgs = list(OscBundle(dgram))
    assert [m.address for m in msgs] == ["/VMC/Ext/Blend/Val"] * 3 + ["/VMC/Ext/Blend/Apply", "/VMC/Ext/T"]
    assert [m.params[0] for m in msgs[:3]] == names
    np.testing.assert_allclose([m.params[1] for m in msgs[:3]], [0.25, 1.0, 0.0])  # clipped to 0..1
    assert msgs[3].params == []
    assert msgs[4].params == [12.5]
    assert [osc_typetags(m.dgram) for m in msgs] == [",sf", ",sf", ",sf", ",", ",f"]
    # the template is reused: a second packet carries the new values only
    again = list(OscBundle(enc.encode(np.array([0.5, 0.0, 0.75]), 13.0)))
    np.testing.assert_allclose([m.params[1] for m in again[:3]], [0.5, 0.0, 0.75])


def test_param_messages_are_single_float_osc_messages():
    enc = ParamEncoder(["WindedNHR", "WindedHR"])
    packets = enc.encode([0.42, 151.0])
    parsed = [OscMessage(p) for p in packets]
    assert [m.address for m in parsed] == ["/avatar/parameters/WindedNHR", "/avatar/parameters/WindedHR"]
    assert [osc_typetags(p) for p in packets] == [",f", ",f"]
    np.testing.assert_allclose([m.params[0] for m in parsed], [0.42, 151.0], rtol=1e-6)


def test_bone_bundle_types_and_roundtrip_through_parser(rng):
    bones = ("Hips", "Spine", "Chest", "Neck", "Head", "LeftUpperLeg")
    enc = BoneEncoder(bones)
    pos = rng.normal(size=(len(bones), 3))
    rot = Rotation.random(len(bones), random_state=3).as_quat()
    root_p, root_q = np.array([0.1, 0.0, -0.2]), Rotation.from_euler("y", 30, degrees=True).as_quat()
    dgram = enc.encode(root_p, root_q, pos, rot, 3.25)
    msgs = list(OscBundle(dgram))
    assert msgs[0].address == "/VMC/Ext/Root/Pos" and msgs[0].params[0] == "root"
    assert [m.address for m in msgs[1:-2]] == ["/VMC/Ext/Bone/Pos"] * len(bones)
    assert [m.params[0] for m in msgs[1:-2]] == list(bones)
    assert all(osc_typetags(m.dgram) == ",sfffffff" for m in msgs[:-2])
    assert msgs[-2].address == "/VMC/Ext/OK" and osc_typetags(msgs[-2].dgram) == ",i"
    assert msgs[-1].address == "/VMC/Ext/T" and msgs[-1].params == [3.25]
    # on the wire: Unity left-handed (x of positions, y and z of quaternions negated)
    np.testing.assert_allclose(msgs[1].params[1:4], [-pos[0, 0], pos[0, 1], pos[0, 2]], rtol=1e-6, atol=1e-6)
    parser = VmcParser()
    frame = parser.feed(dgram, 0.0)
    assert frame is not None and frame.t_sender_s == 3.25
    idx = [UNITY_BONES.index(b) for b in bones]
    np.testing.assert_allclose(frame.local_positions_m[idx], pos, atol=1e-6)
    q = frame.local_rotations_xyzw[idx]
    np.testing.assert_allclose(np.abs(np.einsum("bc,bc->b", q, rot)), 1.0, atol=1e-6)
    np.testing.assert_allclose(frame.root_position_m, root_p, atol=1e-6)
    assert frame.present[idx].all() and frame.present.sum() == len(bones)


# ------------------------------------------------------------------------- parser
def test_parser_reads_performer_packets_built_with_python_osc():
    """As VirtualMotionCapture/VSeeFace send: Root/Pos with the v2.1 scale+offset extras,
    /VMC/Ext/OK with several ints, blend values mixed in, time last."""
    parser = VmcParser()
    dgram = osc_bundle(
        osc_message("/VMC/Ext/OK", 1, 3, 0, ints=True),
        osc_message("/VMC/Ext/Root/Pos", "root", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0),
        osc_message("/VMC/Ext/Bone/Pos", "Hips", 0.1, 0.9, 0.2, 0.0, 0.0, 0.0, 1.0),
        osc_message("/VMC/Ext/Bone/Pos", "Spine", 0.0, 0.1, 0.0, 0.0, 0.7071068, 0.0, 0.7071068),
        osc_message("/VMC/Ext/Blend/Val", "Joy", 0.5),
        osc_message("/VMC/Ext/Blend/Apply"),
        osc_message("/VMC/Ext/T", 100.5),
    )
    f = parser.feed(dgram, 1.0)
    assert f is not None and f.t_sender_s == pytest.approx(100.5)
    np.testing.assert_allclose(f.local_positions_m[UNITY_BONES.index("Hips")], [-0.1, 0.9, 0.2], atol=1e-6)
    # Unity +90 deg about y becomes -90 deg about y in winded's mirrored space
    np.testing.assert_allclose(f.local_rotations_xyzw[UNITY_BONES.index("Spine")], [0, -0.7071068, 0, 0.7071068], atol=1e-6)
    assert parser.stats.malformed == 0 and parser.stats.unknown_addresses == 0 and parser.stats.frames == 1


def test_parser_frames_unbundled_senders_and_keeps_pose_state():
    parser = VmcParser()
    # a sender without /VMC/Ext/T: every datagram with bone data completes a frame
    assert parser.feed(osc_message("/VMC/Ext/Bone/Pos", "Spine", 0, 0.1, 0, 0, 0, 0, 1).dgram, 0.0) is None  # no Hips yet
    f1 = parser.feed(osc_message("/VMC/Ext/Bone/Pos", "Hips", 0, 1, 0, 0, 0, 0, 1).dgram, 0.1)
    assert f1 is not None and f1.t_sender_s is None
    assert f1.present[UNITY_BONES.index("Spine")]  # kept from the earlier packet
    # once a sender sends time, frames end at /VMC/Ext/T only (bones may come in several packets)
    assert parser.feed(osc_message("/VMC/Ext/T", 1.0).dgram, 0.2) is not None
    assert parser.feed(osc_message("/VMC/Ext/Bone/Pos", "Hips", 0, 1.1, 0, 0, 0, 0, 1).dgram, 0.3) is None
    f3 = parser.feed(osc_message("/VMC/Ext/T", 1.1).dgram, 0.3)
    assert f3.local_positions_m[0, 1] == pytest.approx(1.1)


def test_unknown_bones_are_reported_once():
    notices = []
    parser = VmcParser(on_notice=notices.append)
    for k in range(50):
        parser.feed(osc_bundle(osc_message("/VMC/Ext/Bone/Pos", "Hips", 0, 1, 0, 0, 0, 0, 1),
                               osc_message("/VMC/Ext/Bone/Pos", "LeftWing", 0, 1, 0, 0, 0, 0, 1),
                               osc_message("/VMC/Ext/Foo", 1.0), osc_message("/VMC/Ext/T", float(k))), float(k))
    assert parser.stats.unknown_bones == 50 and parser.stats.unknown_addresses == 50
    assert parser.unknown_bone_names == ["LeftWing"]
    assert len(notices) == 2 and any("LeftWing" in n for n in notices) and any("/VMC/Ext/Foo" in n for n in notices)
    assert parser.stats.frames == 50


# ------------------------------------------------------------------------- engine
CLIP = MOCAP / "cmu_max" / "131_03.bvh"  # start, hop, stop: 9.2 s at 120 fps


@pytest.fixture(scope="module")
def vclip():
    from winded.humanoid import map_humanoid
    from winded.live.replay import vmc_clip
    from winded.motion.bvh import load_bvh

    motion = load_bvh(CLIP, skip_frames="auto")
    return motion, vmc_clip(motion, map_humanoid(motion.skeleton))


def _frames(clip, times=None, start=0, stop=None):
    """PoseFrames as the live server gets them: encoded by BoneEncoder, parsed by VmcParser."""
    enc, parser = BoneEncoder(clip.bone_names), VmcParser()
    stop = clip.n_frames if stop is None else stop
    for f in range(start, stop):
        t = f * clip.dt_s if times is None else times[f]
        data = enc.encode(np.zeros(3), np.array([0, 0, 0, 1.0]), clip.local_positions_m[f], clip.local_rotations_xyzw[f], t)
        yield parser.feed(data, 0.0)


def test_engine_fk_matches_winded_fk_and_the_clip(vclip):
    from winded.character import Character
    from winded.humanoid import map_humanoid
    from winded.live.engine import StreamingPipeline
    from winded.motion.fk import forward_kinematics

    motion, clip = vclip
    frame = next(_frames(clip, start=500, stop=501))
    eng = StreamingPipeline.from_first_frame(Character(), frame)
    pos, rot = eng.world_pose(frame)
    assert eng.bones == clip.bone_names and eng.humanoid.index["leftUpperLeg"] == clip.bone_names.index("LeftUpperLeg")
    ref_pos, ref_rot = forward_kinematics(clip.parents, clip.local_positions_m[500:501], clip.local_rotations_xyzw[500:501])
    np.testing.assert_allclose(pos, ref_pos[0], atol=1e-5)  # float32 on the wire
    np.testing.assert_allclose(np.abs(np.einsum("bc,bc->b", rot, ref_rot[0])), 1.0, atol=1e-5)
    # and the humanoid joints of the clip itself, in the world
    h = map_humanoid(motion.skeleton)
    joints = [h.index[b[:1].lower() + b[1:]] for b in clip.bone_names]
    np.testing.assert_allclose(pos, motion.positions_m[500, joints], atol=1e-4)
    # a bone that appears after the first frame is reported once, and ignored
    notices = []
    eng2 = StreamingPipeline.from_first_frame(Character(), frame, on_notice=notices.append)
    frame.present[UNITY_BONES.index("LeftEye")] = True
    for _ in range(3):
        np.testing.assert_allclose(eng2.world_pose(frame)[0], pos)
    assert len(notices) == 1 and "LeftEye" in notices[0]
    # a model root (/VMC/Ext/Root/Pos) moves and turns the whole body rigidly
    r = Rotation.from_euler("y", 90, degrees=True)
    frame.root_position_m = np.array([1.0, 0.0, -2.0])
    frame.root_rotation_xyzw = r.as_quat()
    pos2, rot2 = eng.world_pose(frame)
    np.testing.assert_allclose(pos2, r.apply(pos) + [1.0, 0.0, -2.0], atol=1e-9)
    np.testing.assert_allclose(np.abs(np.einsum("bc,bc->b", rot2, (r * Rotation.from_quat(rot)).as_quat())), 1.0, atol=1e-9)


def test_engine_gap_recovers_at_rest_and_resumes_without_a_jump(vclip):
    from winded.character import Character
    from winded.live.engine import StreamingPipeline
    from winded.physiology import step

    motion, clip = vclip
    frames = list(_frames(clip))
    eng = StreamingPipeline.from_first_frame(Character(), frames[0])
    outs = [eng.push(f, k * clip.dt_s) for k, f in enumerate(frames[:400])]
    t_stop = 399 * clip.dt_s
    state_before = eng.state.copy()
    # tracker lost for 4 s: idle frames at 30 Hz, the body at rest
    idle = [eng.idle(t_stop + k / 30) for k in range(1, 121)]
    assert all(o.at_rest and o.power_w_per_kg == 0.0 for o in idle)
    nhr_idle = np.array([o.nhr for o in idle])
    # the heart lags its (filtered) input, which decays toward rest: its rise slows down
    assert np.all(np.diff(nhr_idle, 2) < 0) and float(eng.state.mets_filtered[0]) < float(state_before.mets_filtered[0])
    # exactly the physiology of 4 s at rest from the state before the gap (the step is exact)
    expected = state_before
    for _ in range(120):
        expected = step(expected, np.array([0.0]), 1 / 30, eng.params)
    assert idle[-1].nhr == pytest.approx(float(expected.nhr[0]), abs=1e-9)
    assert eng.gaps == 1
    # resume 2 m to the side (the actor walked while untracked): no velocity spike
    moved = frames[400]
    moved.root_position_m = moved.root_position_m + np.array([2.0, 0.0, 0.0])
    t_resume = t_stop + 4.0 + clip.dt_s
    after = [eng.push(moved, t_resume)]
    for k, f in enumerate(frames[401:560]):
        f.root_position_m = f.root_position_m + np.array([2.0, 0.0, 0.0])
        after.append(eng.push(f, t_resume + (k + 1) * clip.dt_s))
    p_after = np.array([o.power_w_per_kg for o in after])
    # reference: the same frames streamed without a gap or a shift
    ref_frames = list(_frames(clip, start=300, stop=560))  # 0.8 s of filter history before frame 400
    ref = StreamingPipeline.from_first_frame(Character(), ref_frames[0])
    p_ref = np.array([ref.push(f, k * clip.dt_s).power_w_per_kg for k, f in enumerate(ref_frames)])[100:]
    print(f"after the gap: peak power {p_after[:24].max():.2f} W/kg in the first 0.2 s "
          f"(no-gap stream {p_ref[:24].max():.2f})")
    assert p_after[:24].max() <= 1.5 * p_ref[:24].max() + 0.5
    assert np.abs(p_after[60:] - p_ref[60:]).mean() < 0.1 * p_ref[60:].mean()  # the filter has re-converged
    # the face continues from where the rest left it (rate-limited, no step)
    assert np.abs(after[0].components - idle[-1].components).max() < 0.1


def test_engine_irregular_frame_times_give_the_same_physiology(vclip, rng):
    from winded.character import Character
    from winded.live.engine import StreamingPipeline

    motion, clip = vclip
    n = 480  # 4 s
    regular = np.arange(n) * clip.dt_s
    jitter = regular + rng.uniform(-0.4, 0.4, n) * clip.dt_s  # +-40 % of a frame
    jitter[0] = 0.0
    runs = {}
    for name, times in (("regular", regular), ("jittered", jitter)):
        frames = list(_frames(clip, times=times, stop=n))
        eng = StreamingPipeline.from_first_frame(Character(), frames[0])
        outs = [eng.push(f, t) for f, t in zip(frames, times)]
        runs[name] = (np.array([o.nhr for o in outs]), np.array([o.components for o in outs]))
    nhr_r, comp_r = runs["regular"]
    nhr_j, comp_j = runs["jittered"]
    print(f"jitter +-40%: max |NHR diff| {np.abs(nhr_r - nhr_j).max():.4f}, "
          f"max |component diff| {np.abs(comp_r - comp_j).max():.3f}, NHR at end {nhr_r[-1]:.3f}")
    assert nhr_r[-1] > 0.015  # the clip does raise the heart rate
    assert np.abs(nhr_r - nhr_j).max() < 0.01
    assert np.abs(comp_r - comp_j).mean() < 0.02


# ------------------------------------------------------------------------- end to end
class OscListener:
    """A VMC blend-shape / OSC parameter receiver built on python-osc's server and dispatcher."""

    def __init__(self):
        from pythonosc.dispatcher import Dispatcher
        from pythonosc.osc_server import BlockingOSCUDPServer

        self.frames, self.params, self._cur, self.bad_types = [], {}, {}, []
        d = Dispatcher()
        d.map("/VMC/Ext/Blend/Val", self._val)
        d.map("/VMC/Ext/Blend/Apply", self._apply)
        d.map("/VMC/Ext/T", self._time)
        d.map("/avatar/parameters/*", self._param)
        self.applied = 0
        self.server = BlockingOSCUDPServer(("127.0.0.1", 0), d)
        self.port = self.server.server_address[1]
        self.thread = threading.Thread(target=self.server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
        self.thread.start()

    def _val(self, addr, *args):
        if len(args) != 2 or type(args[0]) is not str or type(args[1]) is not float:
            self.bad_types.append((addr, args))
            return
        self._cur[args[0]] = args[1]

    def _apply(self, addr, *args):
        self.applied += 1

    def _time(self, addr, *args):
        self.frames.append((args[0], dict(self._cur)))
        self._cur.clear()

    def _param(self, addr, *args):
        if len(args) != 1 or type(args[0]) is not float:
            self.bad_types.append((addr, args))
        self.params.setdefault(addr.rsplit("/", 1)[1], []).append(args[0])

    def close(self):
        self.server.shutdown()
        self.server.server_close()


def _compare_with_offline(t, live_w, session, *, mean_max, p95_max, r_min):
    """Per active ARKit shape (offline maximum > 0.1): live vs offline at the live frames' times.
    Live is causal (one-pass Butterworth, trailing outlier window), offline zero-phase, so live
    curves lag by a few frames and differ most on steep onsets (the maximum is printed)."""
    from winded.retarget import ARKIT_NAMES

    off_w = np.stack([np.interp(t, session.time_s, session.arkit_weights[:, k]) for k in range(52)], axis=1)
    active = [k for k in range(52) if off_w[:, k].max() > 0.1]
    assert len(active) >= 6
    for k in active:
        d = np.abs(live_w[:, k] - off_w[:, k])
        r = np.corrcoef(live_w[:, k], off_w[:, k])[0, 1]
        # the causal lag: the shift of the offline curve that fits the live one best
        lags_ms = np.arange(0, 101, 5)
        fit = [np.mean(np.abs(live_w[:, k] - np.interp(t - lag / 1e3, session.time_s, session.arkit_weights[:, k])))
               for lag in lags_ms]
        print(f"{ARKIT_NAMES[k]:18s} mean |diff| {d.mean():.3f}  p95 {np.percentile(d, 95):.3f}  max {d.max():.3f}  "
              f"r {r:.3f}  best lag {lags_ms[int(np.argmin(fit))]} ms (mean |diff| {min(fit):.3f})")
        assert d.mean() < mean_max and np.percentile(d, 95) < p95_max and r > r_min, ARKIT_NAMES[k]


@pytest.fixture(scope="module")
def offline_session():
    from pathlib import Path

    from winded.character import Character
    from winded.pipeline import ClipSpec, animate

    return animate([ClipSpec(path=Path(CLIP))], Character())


@pytest.mark.parametrize("every", [1, 5])
def test_engine_fed_the_stream_matches_offline_animate(vclip, offline_session, every):
    """The live engine on every pose of the 120 fps clip (what `winded live` computes when no frame
    is superseded), and on every 5th (24 fps: a machine that keeps up with a fifth of the poses),
    against offline `animate`.  Tolerance (stated in docs/live.md): per active shape the mean
    absolute difference < 0.05, its 95th percentile < 0.15, correlation > 0.95."""
    from winded.character import Character
    from winded.live.engine import StreamingPipeline

    motion, clip = vclip
    frames = list(_frames(clip))[::every]
    eng = StreamingPipeline.from_first_frame(Character(), frames[0])
    t = np.arange(0, clip.n_frames, every) * clip.dt_s
    live_w = np.stack([eng.push(f, tf).arkit for f, tf in zip(frames, t)])
    _compare_with_offline(t, live_w, offline_session, mean_max=0.05, p95_max=0.15, r_min=0.95)


def test_replay_to_live_to_python_osc_listener_matches_offline_animate(tmp_path, offline_session):
    """`winded replay` -> `winded live` -> python-osc listener, real UDP on loopback.  Replay sends
    at twice real time (240 poses/s); on a busy machine live supersedes the poses it cannot keep up
    with (counted), so how many frames come out depends on the load: this test checks the chain
    (every pose accounted for, complete Perfect Sync frames, pose times echoed, the avatar
    parameters); the numbers against offline are test_engine_fed_the_stream_matches_offline_animate's."""
    import subprocess
    import sys

    from winded.retarget import ARKIT_NAMES

    vmc_rx, osc_rx = OscListener(), OscListener()
    live_port = free_udp_port()
    record = tmp_path / "session.csv"
    live = subprocess.Popen([sys.executable, "-m", "winded", "live", "--in", f"vmc://127.0.0.1:{live_port}",
                             "--out", f"vmc://127.0.0.1:{vmc_rx.port}", "--out", f"osc://127.0.0.1:{osc_rx.port}",
                             "--param-names", "nhr=HeartNorm", "--record", str(record), "--duration", "600"],
                            stderr=subprocess.PIPE, text=True)
    try:
        first = live.stderr.readline()  # the live node says it listens before the replay starts
        assert "listening on vmc://127.0.0.1" in first, first
        rep = subprocess.run([sys.executable, "-m", "winded", "replay", str(CLIP), "--out", f"vmc://127.0.0.1:{live_port}",
                              "--speed", "2"], capture_output=True, text=True, timeout=120)
        assert rep.returncode == 0, rep.stderr
        time.sleep(0.3)
        err = interrupt(live, 20)  # Ctrl-C: clean stop and its summary
    finally:
        kill_if_running(live)
        vmc_rx.close()
        osc_rx.close()
    print(err)
    assert live.returncode == 0
    for text in ("frames in", "dropped", "malformed 0", "latency packet-in to blend-out: median", "p99"):
        assert text in err
    assert not vmc_rx.bad_types and not osc_rx.bad_types
    # packets are processed, or superseded by a newer pose while the machine was busy (how many
    # depends on the load: speed is bench/live_latency.py's; on a starved machine some may still
    # wait in the socket when Ctrl-C comes), and every processed frame (+ idle frames) reached
    # the receiver
    count = {key: int(re.search(rf"{key} (\d+)", err).group(1))
             for key in ("frames in", "out", "dropped", "too close", "kernel")}
    count["idle"] = int(re.search(r"\+(\d+) idle", err).group(1))
    # too-close frames are counted in and dropped; kernel drops never reached the socket
    assert 1 <= count["frames in"] and count["frames in"] + count["dropped"] - count["too close"] <= 1102
    assert vmc_rx.applied == len(vmc_rx.frames) == count["out"] + count["idle"] >= 1
    # Perfect Sync names, every frame complete
    names = [n[:1].upper() + n[1:] for n in ARKIT_NAMES]
    assert all(set(f[1]) == set(names) for f in vmc_rx.frames)
    t = np.array([f[0] for f in vmc_rx.frames])
    assert np.all(np.diff(t) > 0) and 0 <= t[0]  # /VMC/Ext/T echoes the clip time of the pose, forward
    live_w = np.array([[f[1][n] for n in names] for f in vmc_rx.frames])
    assert np.all((live_w >= 0) & (live_w <= 1))
    # OSC avatar parameters: the four components, NHR (renamed) and HR, floats
    assert set(osc_rx.params) == {"WindedMouthStretch", "WindedMouthOpen", "WindedEyeSquint", "WindedBrows", "HeartNorm", "WindedHR"}
    hr = np.array(osc_rx.params["WindedHR"])
    assert 40 < hr.min() <= hr.max() < 220
    # the recording: one row per frame sent, the same numbers as the two streams
    import csv

    with open(record, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) >= len(vmc_rx.frames) and "arkit_jawOpen" in rows[0] and "hr_bpm" in rows[0]
    assert float(rows[-1]["nhr"]) == pytest.approx(osc_rx.params["HeartNorm"][-1], abs=1e-5)
    assert float(rows[-1]["arkit_jawOpen"]) == pytest.approx(vmc_rx.frames[-1][1]["JawOpen"], abs=1e-5)


def test_forward_bones_relays_the_body_and_adds_the_face(vclip):
    """--forward-bones: one receiver port gets the performer's bones (relayed untouched) and
    winded's blend shapes; malformed packets are not relayed."""
    from winded.character import Character
    from winded.live.server import LiveConfig, LiveServer

    motion, clip = vclip
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(0.002)
    in_port = free_udp_port()
    server = LiveServer(Character(), LiveConfig(input_url=f"vmc://127.0.0.1:{in_port}",
                                                outputs=(f"vmc://127.0.0.1:{rx.getsockname()[1]}",), forward_bones=True))
    stop, th = run_server_in_thread(server)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    enc = BoneEncoder(clip.bone_names)
    sent = []
    got = []
    try:
        for f in range(60):
            data = enc.encode(np.zeros(3), np.array([0, 0, 0, 1.0]), clip.local_positions_m[f], clip.local_rotations_xyzw[f], f * clip.dt_s)
            sent.append(data)
            tx.sendto(data, ("127.0.0.1", in_port))
            tx.sendto(b"garbage!", ("127.0.0.1", in_port))
            time.sleep(1 / 120)
            if f == 59:
                time.sleep(0.2)
            while True:
                try:
                    got.append(rx.recv(65536))
                except (socket.timeout, TimeoutError):
                    break
    finally:
        stop.set()
        th.join(5)
        server.close()
        tx.close()
        rx.close()
    bones = [d for d in got if b"/VMC/Ext/Bone/Pos" in d]
    blends = [d for d in got if b"/VMC/Ext/Blend/Apply" in d]
    assert bones == sent  # relayed byte for byte, garbage left out
    s = server.summary()
    # one blend bundle per processed frame (frames queued while the body model was built are
    # superseded, not answered)
    assert len(blends) == s["frames_out"] >= 10 and s["malformed"] == 60


def test_server_clock_busy_loop_is_no_gap_but_a_silent_stream_is(vclip):
    """The live loop's clock: frames superseded while the machine was busy (received, not
    processed) are no gap; an interval between received frames over --gap is; a sender that
    restarts its clock falls back to arrival times."""
    from winded.character import Character
    from winded.live.server import LiveConfig, LiveServer

    motion, clip = vclip
    server = LiveServer(Character(), LiveConfig(input_url="vmc://127.0.0.1:0", outputs=()))
    server.start()  # binds its sockets; the frames below are handed to it directly
    frames = list(_frames(clip, stop=400))
    for k, f in enumerate(frames):
        f.t_recv_s = 100.0 + k * clip.dt_s
    sender = [f.t_sender_s for f in frames]

    def receive(ks, process_last=True):
        for k in ks:
            server._seen(frames[k])
        if process_last:
            server._process(frames[ks[-1]])

    for k in range(100):
        receive([k])
    receive(list(range(100, 190)))  # a 0.75 s stall of this loop: 89 frames superseded, no gap
    eng = server.engine
    assert eng.gaps == 0 and eng.t_last_s == pytest.approx(sender[189] - sender[0], abs=1e-6)
    for k in range(190, 200):
        receive([k])
    # the performer goes silent for 2 s (its clock runs on): a gap, rested through
    for k in range(200, 300):
        frames[k].t_sender_s += 2.0
        frames[k].t_recv_s += 2.0
        receive([k])
    assert eng.gaps == 1
    assert eng.t_last_s == pytest.approx(frames[299].t_sender_s - sender[0], abs=1e-6)
    # the performer restarts with its clock at 0: arrival times take over, time keeps increasing
    t_before = eng.t_last_s
    for j, k in enumerate(range(300, 400)):
        frames[k].t_sender_s = j * clip.dt_s
        frames[k].t_recv_s += 2.0
        receive([k])
    assert eng.t_last_s == pytest.approx(t_before + 100 * clip.dt_s, abs=1e-6)
    assert server.frames_in == 100 + 1 + 10 + 100 + 100
    server.close()


def test_engine_takes_all_55_humanoid_bones_with_fingers_eyes_and_jaw():
    """A VSeeFace-like full humanoid stream (fingers, eyes, jaw) builds the same body."""
    from winded.character import Character
    from winded.live.engine import StreamingPipeline, default_local_offsets

    off = default_local_offsets(1.75)
    for i, b in enumerate(UNITY_BONES):
        if not off[i].any() and b != "Hips":  # no default: small offsets, as on a real model
            off[i] = (0.02 if "Left" in b else -0.02, 0.0, 0.01)
    enc = BoneEncoder(UNITY_BONES)
    body_bones = [b for b in UNITY_BONES if "Proximal" not in b and "Intermediate" not in b and "Distal" not in b
                  and b not in ("LeftEye", "RightEye", "Jaw")]
    enc_body = BoneEncoder(body_bones)
    runs = {}
    for name, e, bones in (("full", enc, UNITY_BONES), ("body", enc_body, body_bones)):
        parser = VmcParser()
        eng = None
        for k in range(90):
            idx = [UNITY_BONES.index(b) for b in bones]
            pos = off[idx].copy()
            pos[0] = (0.0, 0.93 + 0.05 * np.sin(k / 5), 0.02 * k)  # bobbing forward: effort
            fr = parser.feed(e.encode(np.zeros(3), np.array([0, 0, 0, 1.0]), pos, np.tile([0, 0, 0, 1.0], (len(bones), 1)), k / 60), 0.0)
            eng = eng or StreamingPipeline.from_first_frame(Character(), fr)
            out = eng.push(fr, k / 60)
        runs[name] = (eng, out)
    full, body = runs["full"][0], runs["body"][0]
    assert len(full.bones) == 55 and len(body.bones) == len(body_bones)
    assert full.body.total_mass_kg == pytest.approx(body.body.total_mass_kg)
    assert runs["full"][1].power_w_per_kg == pytest.approx(runs["body"][1].power_w_per_kg, rel=0.2)
    assert runs["full"][1].power_w_per_kg > 0.1
