"""VMC against an independent implementation (issue 23): PyPI's vmcp (with its osc4py3 backend)
sends a clip's bones, which drive `winded live`; vmcp's receiver reads winded's
/VMC/Ext/Blend/Val + Apply output and the bones relayed by --forward-bones.  Real UDP sockets on
loopback; conditions waited for with generous deadlines, no rate asserted."""
from __future__ import annotations

import threading
import time

import numpy as np
from pythonosc.osc_bundle import OscBundle

from conftest import MOCAP
from live_support import HOST, UdpReceiver, free_udp_port, in_order_subset, udp_drops
from winded.retarget import ARKIT_NAMES

CLIP = MOCAP / "cmu_iclone" / "007_04.bvh"  # CMU walk, 60 fps


def _f32(x):
    return float(np.float32(x))


def test_vmcp_bones_drive_winded_live_and_vmcp_reads_its_face_and_relayed_bones():
    from vmcp.events import (BlendShapeApplyEvent, BlendShapeEvent, BoneTransformEvent, RelativeTimeEvent,
                             RootTransformEvent)
    from vmcp.facades import on_receive
    from vmcp.osc import OSC
    from vmcp.osc.backend.osc4py3 import as_comthreads as backend
    from vmcp.osc.typing import Message
    from vmcp.protocol import bone_transform, root_transform
    from vmcp.protocol import time as vmc_time
    from vmcp.typing import Bone, CoordinateVector, Quaternion

    from winded.character import Character
    from winded.humanoid import map_humanoid
    from winded.live.replay import vmc_clip
    from winded.live.server import LiveConfig, LiveServer
    from winded.live.vmc import unity_to_winded_positions, unity_to_winded_quaternions
    from winded.motion.bvh import load_bvh

    motion = load_bvh(CLIP, skip_frames="auto")
    clip = vmc_clip(motion, map_humanoid(motion.skeleton))
    # Unity's left-handed space (the x mirror is its own inverse)
    pos_u = unity_to_winded_positions(clip.local_positions_m)
    rot_u = unity_to_winded_quaternions(clip.local_rotations_xyzw)
    n_frames = 90

    raw = []
    ref = UdpReceiver(lambda data, t: raw.append(data))  # the same output, read with python-osc
    events = []
    lock = threading.Lock()

    def got(ev):
        with lock:
            events.append(ev)

    in_port, vmcp_port = free_udp_port(), free_udp_port()
    server = LiveServer(Character(), LiveConfig(input_url=f"vmc://{HOST}:{in_port}", forward_bones=True,
                                                outputs=(f"vmc://{HOST}:{vmcp_port}", f"vmc://{HOST}:{ref.port}")))
    osc = OSC(backend)
    stop = threading.Event()
    th = threading.Thread(target=server.run, args=(stop,), daemon=True)
    sent_bones = []
    try:
        with osc.open():
            rx = osc.create_receiver(HOST, vmcp_port, "winded_out").open()
            for kind in (BlendShapeEvent, BlendShapeApplyEvent, BoneTransformEvent, RelativeTimeEvent, RootTransformEvent):
                on_receive(rx, kind, got)
            tx = osc.create_sender(HOST, in_port, "performer").open()
            server.start()
            th.start()
            for f in range(n_frames):
                msgs = [Message(*root_transform(CoordinateVector(0.0, 0.0, 0.0), Quaternion.identity()))]
                for b, name in enumerate(clip.bone_names):
                    p, q = pos_u[f, b], rot_u[f, b]
                    msgs.append(Message(*bone_transform(Bone(name), CoordinateVector(*map(float, p)),
                                                        Quaternion(*map(float, q)))))
                    sent_bones.append((name, *map(_f32, p), *map(_f32, q)))
                msgs.append(Message(*vmc_time(f * clip.dt_s)))
                tx.send(tuple(msgs))
                end = time.monotonic() + clip.dt_s
                while time.monotonic() < end:
                    osc.run()
                    time.sleep(0.002)
            deadline = time.monotonic() + 90
            while time.monotonic() < deadline and server.frames_out < 10:
                osc.run()
                time.sleep(0.01)
            # stop winded, then read everything it sent (idle frames included) on both receivers
            stop.set()
            th.join(10)
            server.close()

            def counts():
                with lock:
                    return (sum(isinstance(e, BlendShapeApplyEvent) for e in events),
                            sum(isinstance(e, BoneTransformEvent) for e in events))

            n_out = server.frames_out + server.idle_frames_out
            deadline = time.monotonic() + 90
            while time.monotonic() < deadline:
                osc.run()
                applies, bones = counts()
                if applies >= n_out and bones >= len(sent_bones) and sum(b"/VMC/Ext/Blend/Apply" in d for d in raw) >= n_out:
                    break
                time.sleep(0.01)
            # what a busy machine's kernel dropped at the two receivers (their buffers full)
            lost_vmcp, lost_ref = udp_drops(vmcp_port), udp_drops(ref.port)
    finally:
        stop.set()
        th.join(10)
        server.close()
        ref.close()
    s = server.summary()
    # vmcp's bone bundles drive winded: every packet well formed, every bone known, frames processed
    assert s["malformed"] == 0 and s["unknown_bones"] == [] and s["frames_out"] >= 10
    # --forward-bones: vmcp reads back exactly the bones it sent (float32), in order
    relayed = [(e.joint.value, e.position.x, e.position.y, e.position.z,
                e.rotation.x, e.rotation.y, e.rotation.z, e.rotation.w)
               for e in events if isinstance(e, BoneTransformEvent)]
    nb = len(clip.bone_names)
    sent_frames = [sent_bones[i:i + nb] for i in range(0, len(sent_bones), nb)]
    got_frames = [relayed[i:i + nb] for i in range(0, len(relayed), nb)]
    # every frame whole and in order; a frame may be missing only where a kernel dropped a
    # datagram (winded's input or vmcp's receiver, counted): on an idle machine none is
    assert len(relayed) % nb == 0 and in_order_subset(got_frames, sent_frames)
    # the face: per frame 52 /VMC/Ext/Blend/Val then one Apply, as python-osc reads the same bundles
    frames, cur = [], {}
    for e in events:
        if isinstance(e, BlendShapeEvent):
            cur[e.key] = e.value
        elif isinstance(e, BlendShapeApplyEvent):
            frames.append(cur)
            cur = {}
    expected = []
    for data in raw:
        if b"/VMC/Ext/Blend/Apply" in data:
            expected.append({m.params[0]: m.params[1] for m in OscBundle(data) if m.address == "/VMC/Ext/Blend/Val"})
    n_out = s["frames_out"] + s["idle_frames_out"]
    assert (len(sent_frames) - len(got_frames)) + (n_out - len(frames)) <= lost_vmcp + s["dropped_kernel"]
    assert len(expected) == n_out - lost_ref and len(frames) >= n_out - lost_vmcp >= 10
    pascal = {n[0].upper() + n[1:] for n in ARKIT_NAMES}
    for fr in frames:
        assert set(fr) == pascal
        assert all(0.0 <= v <= 1.0 for v in fr.values())
    if lost_ref == 0:
        assert in_order_subset(frames, expected)  # vmcp reads what python-osc reads
    # /VMC/Ext/T: winded echoes the time vmcp sent with the pose each face came from; an idle
    # frame (no pose for gap_s: after the stream, or mid-stream when a busy machine stalled the
    # sender, as once beside two busy loops) goes on from the last pose's time
    times = [e.delta for e in events if isinstance(e, RelativeTimeEvent)]
    sent_times = {_f32(f * clip.dt_s) for f in range(n_frames)}
    assert times and times[0] in sent_times
    idle_echoes = [i for i, t in enumerate(times) if t not in sent_times]
    assert len(idle_echoes) <= s["idle_frames_out"]
    for i in idle_echoes:
        last_pose_t = max(t for t in times[:i] if t in sent_times)
        assert times[i] > last_pose_t, (times[i], last_pose_t)
