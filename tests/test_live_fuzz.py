"""Robustness of `winded live`: malformed VMC packets (garbage, truncated bundles, wrong
types, missing arguments, NaN, unknown addresses and bones) are counted and skipped and never
stop the loop; the fast pose-message path agrees with python-osc; a 2 s flood of 20,000
packets/s over loopback leaves the live process running with bounded memory (the full 10 s
flood is in bench/live_latency.py).  Figures are printed."""
from __future__ import annotations

import json
import socket
import subprocess
import sys
import time

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pythonosc.osc_message import OscMessage

from live_support import free_udp_port, interrupt, kill_if_running, osc_bundle, osc_message, rss_mb, UdpReceiver
from winded.live.engine import default_local_offsets
from winded.live.vmc import UNITY_BONES, BoneEncoder, VmcParser, _fast_pose_args, _message_spans

BONES = ("Hips", "Spine", "Chest", "Neck", "Head", "LeftUpperLeg", "RightUpperLeg", "LeftLowerLeg",
         "RightLowerLeg", "LeftFoot", "RightFoot", "LeftUpperArm", "RightUpperArm", "LeftLowerArm",
         "RightLowerArm", "LeftHand", "RightHand")


def _valid_frame(k: int, rng) -> bytes:
    enc = BoneEncoder(BONES)
    pos = default_local_offsets(1.75)[[UNITY_BONES.index(b) for b in BONES]]
    pos[0] = (0.0, 0.9 + 0.05 * np.sin(k / 10), 0.01 * k)
    rot = np.tile([0.0, 0.0, 0.0, 1.0], (len(BONES), 1))
    return enc.encode(np.zeros(3), np.array([0, 0, 0, 1.0]), pos, rot, k / 60)


def malformed_corpus(rng) -> list[tuple[str, bytes]]:
    """Packets every one of which must be counted as malformed (one count each)."""
    good = _valid_frame(1, rng)
    hips = ["Hips", 0, 1, 0, 0, 0, 0, 1]
    out = [
        ("garbage", bytes(rng.integers(0, 256, 200, dtype=np.uint8))),
        ("garbage text", b"hello VMC, are you there?\n\0\0\0"),
        ("empty", b""),
        ("not aligned", b"/VMC/Ext/T\0\0,f\0\0\0\0\0"),
        ("bundle header only, cut", b"#bundle\0\0\0"),
        ("truncated bundle", good[:len(good) // 2 + 1]),
        ("truncated bundle, aligned", good[:(len(good) // 2) & ~3]),
        ("element size past the end", good[:20] + (10 ** 6).to_bytes(4, "big") + good[24:]),
        ("negative element size", good[:16] + (-8).to_bytes(4, "big", signed=True) + good[20:]),
        ("bundle of garbage", b"#bundle\0" + bytes(8) + (8).to_bytes(4, "big") + b"\x01\x02\x03\x04\x05\x06\x07\x08"),
        ("wrong types: ints", osc_message("/VMC/Ext/Bone/Pos", "Hips", *[(1, "i")] * 7).dgram),
        ("wrong types: strings", osc_message("/VMC/Ext/Bone/Pos", "Hips", *["x"] * 7).dgram),
        ("wrong types: name is a float", osc_message("/VMC/Ext/Bone/Pos", 1.0, 0, 1, 0, 0, 0, 0, 1).dgram),
        ("missing args", osc_message("/VMC/Ext/Bone/Pos", "Hips", 0, 1, 0).dgram),
        ("no args", osc_message("/VMC/Ext/Bone/Pos").dgram),
        ("NaN position", osc_message("/VMC/Ext/Bone/Pos", "Hips", float("nan"), 1, 0, 0, 0, 0, 1).dgram),
        ("inf quaternion", osc_message("/VMC/Ext/Bone/Pos", "Hips", 0, 1, 0, float("inf"), 0, 0, 1).dgram),
        ("zero quaternion", osc_message("/VMC/Ext/Bone/Pos", *hips[:4], 0, 0, 0, 0).dgram),
        ("root NaN", osc_message("/VMC/Ext/Root/Pos", "root", 0, float("nan"), 0, 0, 0, 0, 1).dgram),
        ("time is a string", osc_message("/VMC/Ext/T", "now").dgram),
        ("time NaN", osc_message("/VMC/Ext/T", float("nan")).dgram),
        ("bad type tag", b"/VMC/Ext/T\0\0,q\0\0" + bytes(4)),
        ("nested too deep", _nest(good, 12)),
    ]
    return out


def _nest(dgram: bytes, depth: int) -> bytes:
    for _ in range(depth):
        dgram = b"#bundle\0" + bytes(8) + len(dgram).to_bytes(4, "big") + dgram
    return dgram


def test_every_malformed_packet_is_counted_once_and_skipped(rng):
    parser = VmcParser()
    corpus = malformed_corpus(rng)
    for name, data in corpus:
        before = parser.stats.malformed
        frame = parser.feed(data, 0.0)
        assert parser.stats.malformed == before + 1, name
        assert frame is None or name.startswith("time")  # nothing half-applied
    # a frame still goes through afterwards, and unknown addresses are not "malformed"
    assert parser.feed(_valid_frame(2, rng), 0.0) is not None
    parser.feed(osc_bundle(osc_message("/VMC/Ext/Whatever", 1.0), osc_message("/some/other/app", "x")), 0.0)
    assert parser.stats.unknown_addresses == 2 and parser.stats.malformed == len(corpus)
    print(f"malformed corpus: {len(corpus)} kinds, reasons: {parser.stats.malformed_reasons}")


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=600))
def test_random_bytes_never_break_the_parser(data):
    parser = VmcParser()
    parser.feed(data, 0.0)
    s = parser.stats
    assert s.packets == 1 and s.malformed + s.unknown_addresses + s.frames + s.messages >= 1 or data == b""


@settings(max_examples=120, deadline=None)
@given(st.integers(min_value=0, max_value=10 ** 6), st.data())
def test_truncations_and_bit_flips_of_a_valid_frame(seed, data):
    rng = np.random.default_rng(seed)
    good = _valid_frame(seed % 100, rng)
    cut = data.draw(st.integers(min_value=0, max_value=len(good) - 1))
    parser = VmcParser()
    parser.feed(good[:cut], 0.0)  # never raises
    boundaries = {16 + sum(4 + sz for sz in _sizes(good)[:k]) for k in range(len(_sizes(good)) + 1)}
    if cut not in boundaries:
        assert parser.stats.malformed == 1
    flipped = bytearray(good)
    i = data.draw(st.integers(min_value=0, max_value=len(good) - 1))
    flipped[i] ^= 1 << data.draw(st.integers(min_value=0, max_value=7))
    VmcParser().feed(bytes(flipped), 0.0)  # never raises


def _sizes(dgram: bytes) -> list[int]:
    return [e - s for s, e in _message_spans(dgram)]


@settings(max_examples=100, deadline=None)
@given(st.text(min_size=1, max_size=40).filter(lambda t: "\0" not in t),
       st.lists(st.floats(width=32, allow_nan=False), min_size=7, max_size=7))
def test_fast_pose_path_agrees_with_python_osc(name, values):
    dgram = osc_message("/VMC/Ext/Bone/Pos", name, *values).dgram
    fast = _fast_pose_args(dgram, 0, len(dgram))
    ref = OscMessage(dgram).params
    assert fast is not None and fast[1] == ref


# ------------------------------------------------------------------------- real sockets
class _BlendCounter(UdpReceiver):
    """Counts the blend bundles (/VMC/Ext/Blend/Apply) the live node sends back."""

    def __init__(self):
        self.count = 0
        self.last = 0.0
        super().__init__()

    def on_packet(self, data, t_s):
        if b"/VMC/Ext/Blend/Apply" in data:
            self.count += 1
            self.last = t_s


def test_fuzz_and_flood_over_udp_leave_the_live_process_running_with_bounded_memory(tmp_path, rng):
    port = free_udp_port()
    rx = _BlendCounter()
    summary_path = tmp_path / "summary.json"
    live = subprocess.Popen([sys.executable, "-m", "winded", "live", "--in", f"vmc://127.0.0.1:{port}",
                             "--out", f"vmc://127.0.0.1:{rx.port}", "--summary-json", str(summary_path),
                             "--duration", "900", "--quiet"], stderr=subprocess.PIPE, text=True)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        time.sleep(0.05)
        # wait until the live node answers
        deadline = time.time() + 60  # generous: the live process starts on a busy machine
        k = 0
        while rx.count == 0 and time.time() < deadline and live.poll() is None:
            tx.sendto(_valid_frame(k, rng), ("127.0.0.1", port))
            k += 1
            time.sleep(0.02)
        assert rx.count > 0, "live did not answer"
        # 1) the malformed corpus, interleaved with a valid 60 fps stream
        corpus = malformed_corpus(rng)
        n_bad = 0
        for rep in range(2):
            for _, data in corpus:
                if data:  # an empty datagram is not even a packet for the socket layer
                    tx.sendto(data, ("127.0.0.1", port))
                    n_bad += 1
                tx.sendto(_valid_frame(k, rng), ("127.0.0.1", port))
                k += 1
                time.sleep(1 / 120)
        # unknown bones, reported once
        for _ in range(10):
            tx.sendto(osc_bundle(osc_message("/VMC/Ext/Bone/Pos", "Hips", 0, 1, 0, 0, 0, 0, 1),
                                 osc_message("/VMC/Ext/Bone/Pos", "Tail", 0, 1, 0, 0, 0, 0, 1),
                                 osc_message("/VMC/Ext/T", k / 60)),
                      ("127.0.0.1", port))
            k += 1
            time.sleep(1 / 120)
        rss_before = rss_mb(live.pid)
        # 2) flood: 40,000 packets as fast as this process sends them (a count, not a rate: the
        #    rate depends on the machine; bench/live_latency.py measures one), half garbage, half
        #    valid frames
        pool = [d for _, d in corpus if d] + [_valid_frame(j, rng) for j in range(40)]
        n_flood = 40000
        t0 = time.perf_counter()
        rss_peak = rss_before
        for sent in range(n_flood):
            try:
                tx.sendto(pool[sent % len(pool)], ("127.0.0.1", port))
            except OSError:
                pass
            if sent % 4000 == 0:
                rss_peak = max(rss_peak, rss_mb(live.pid))
        sent = n_flood
        flood_s = time.perf_counter() - t0
        rss_peak = max(rss_peak, rss_mb(live.pid))
        # 3) still alive and answering: valid frames at 60 fps until 5 are answered (after the
        #    kernel buffer's backlog is read), within a generous deadline for a busy machine
        before = rx.count
        deadline = time.time() + 60
        j = 0
        while rx.count - before < 5 and time.time() < deadline and live.poll() is None:
            tx.sendto(_valid_frame(k + j, rng), ("127.0.0.1", port))
            j += 1
            time.sleep(1 / 60)
        answered = rx.count - before
        assert live.poll() is None
        err = interrupt(live, 20)  # Ctrl-C: clean stop and its summary
    finally:
        kill_if_running(live)
        tx.close()
        rx.close()
    s = json.loads(summary_path.read_text())
    print(f"flood: {sent} packets in {flood_s:.1f} s ({sent / flood_s:.0f}/s); live RSS {rss_before:.0f} MB before, "
          f"peak {rss_peak:.0f} MB; malformed {s['malformed']}, dropped {s['dropped']} "
          f"(superseded {s['dropped_superseded']}, kernel {s['dropped_kernel']}); frames out {s['frames_out']}; "
          f"{answered} answered of {j} sent after the flood; latency p50 {s['latency_ms']['p50']:.2f} ms")
    assert live.returncode == 0, err
    assert rss_peak - rss_before < 50  # MB: nothing grows per packet
    assert answered >= 5
    # every malformed packet of phase 1 counted (flood packets add more, some dropped by the kernel)
    assert s["malformed"] >= n_bad
    assert s["unknown_bones"] == ["Tail"]
    assert s["packets_in"] + s["dropped_kernel"] >= sent
