"""Latency and robustness of `winded live` over real loopback sockets.

1. Latency: a real clip (CMU 13_29, jumping jacks, 120 fps) is sent as VMC bone bundles at
   120 frames per second to a `winded live` subprocess; a receiver socket gets the blend-shape
   bundles.  Latency = receive time of the blend bundle - send time of the bone bundle it
   answers (matched by /VMC/Ext/T, which the live node echoes), both `time.perf_counter`
   (CLOCK_MONOTONIC, one clock for every process on the machine).  Goal (issue 7): median
   < 2 ms, 99th percentile < 10 ms.
2. Flood: 20,000 packets per second for 10 s (half malformed, half valid frames) into the
   same live process; its RSS is sampled from /proc during the flood; afterwards it must
   still answer a normal stream.
3. Where the time goes: the stages of one frame, in process.

With --livelink the live process also sends Live Link Face packets (`--out livelink://`) to a
second receiver: the packet of each frame follows that frame's blend bundle (one `_emit`), so
the k-th packet pairs with the k-th bundle; reported: bone send -> packet receipt, and the time
the packet arrives after its bundle; in process, the head angles and the packet encoding.

    python bench/live_latency.py [--seconds 10] [--fps 120] [--flood-seconds 10] [--rate 20000]

(run from anywhere; it imports tests/live_support.py by inserting tests/ into sys.path)
"""
from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
CLIP = REPO.parent / "shared" / "data" / "mocap" / "cmu_mb" / "13_29.bvh"

# The free-port, RSS and threaded-receiver helpers are the live tests' own (tests/live_support.py),
# so bench and tests measure with one piece of code; tests/ is not a package, hence the path insert.
sys.path.insert(0, str(REPO / "tests"))
from live_support import free_udp_port, interrupt, kill_if_running, rss_mb, UdpReceiver  # noqa: E402
sys.path.insert(0, str(Path(__file__).resolve().parent))
from conditions import run, verdict  # noqa: E402


class Receiver(UdpReceiver):
    """Blend bundles: arrival time by the echoed /VMC/Ext/T (the bundle's last 4 bytes)."""

    def __init__(self):
        self.arrivals: dict[bytes, float] = {}
        self.order: list[tuple[bytes, float]] = []
        self.count = 0
        super().__init__(rcvbuf_bytes=1 << 20)

    def on_packet(self, data, t_s):
        self.count += 1
        self.arrivals.setdefault(data[-4:], t_s)
        self.order.append((data[-4:], t_s))


class PacketTimes(UdpReceiver):
    """Live Link Face packets: arrival times in order."""

    def __init__(self):
        self.times: list[float] = []
        super().__init__(rcvbuf_bytes=1 << 20)

    def on_packet(self, data, t_s):
        self.times.append(t_s)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--fps", type=float, default=120.0)
    ap.add_argument("--flood-seconds", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=20000.0)
    ap.add_argument("--clip", type=Path, default=CLIP)
    ap.add_argument("--nice", type=int, default=0,
                    help="run the live process under `nice -n N` (negative needs privileges): shows how much "
                         "of the tail latency is the machine's other load")
    ap.add_argument("--skip-flood", action="store_true")
    ap.add_argument("--livelink", action="store_true", help="also send Live Link Face packets (--out livelink://)")
    args = ap.parse_args()

    from winded.humanoid import map_humanoid
    from winded.live.replay import vmc_clip
    from winded.live.vmc import BoneEncoder
    from winded.motion.bvh import load_bvh

    motion = load_bvh(args.clip, skip_frames="auto")
    clip = vmc_clip(motion, map_humanoid(motion.skeleton))
    enc = BoneEncoder(clip.bone_names)
    n = int(args.seconds * args.fps)
    packets = []
    for k in range(n):
        f = k % clip.n_frames
        data = enc.encode(np.zeros(3), np.array([0, 0, 0, 1.0]), clip.local_positions_m[f], clip.local_rotations_xyzw[f], k / args.fps)
        packets.append(data)
    keys = [p[-4:] for p in packets]  # /VMC/Ext/T float32 bytes: unique per frame

    rx = Receiver()
    llrx = PacketTimes() if args.livelink else None
    port = free_udp_port()
    summary_path = Path(tempfile.mkdtemp()) / "summary.json"
    prefix = ["nice", "-n", str(args.nice)] if args.nice else []
    live = subprocess.Popen(prefix + [sys.executable, "-m", "winded", "live", "--in", f"vmc://127.0.0.1:{port}",
                                      "--out", f"vmc://127.0.0.1:{rx.port}", "--summary-json", str(summary_path)]
                            + (["--out", f"livelink://127.0.0.1:{llrx.port}"] if llrx else []),
                            stderr=subprocess.PIPE, text=True)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        print(live.stderr.readline().strip())
        # warm-up: the first frame builds the body model
        for k in range(60):
            tx.sendto(packets[k], ("127.0.0.1", port))
            time.sleep(1 / args.fps)
        time.sleep(1.0)
        rx.arrivals.clear()
        sent_at = []
        base = 60
        t0 = time.perf_counter()
        for k in range(base, n):
            deadline = t0 + (k - base) / args.fps
            now = time.perf_counter()
            if deadline > now:
                time.sleep(deadline - now)
            s = time.perf_counter()
            tx.sendto(packets[k], ("127.0.0.1", port))
            sent_at.append((keys[k], s))
        time.sleep(0.5)
        lat = np.array([(rx.arrivals[key] - s) * 1e3 for key, s in sent_at if key in rx.arrivals])
        lost = len(sent_at) - len(lat)
        print(f"\nlatency, bone bundle sent -> blend bundle received, {len(sent_at)} frames at {args.fps:.0f} fps "
              f"({len(clip.bone_names)} bones, 52 blend shapes):")
        print(f"  median {np.median(lat):.2f} ms   p90 {np.percentile(lat, 90):.2f} ms   "
              f"p99 {np.percentile(lat, 99):.2f} ms   max {lat.max():.2f} ms   unanswered {lost}")
        print(f"  goal: median < 2 ms {verdict(np.median(lat) < 2)}, "
              f"p99 < 10 ms {verdict(np.percentile(lat, 99) < 10)}")
        if llrx is not None:
            sent_of = dict(sent_at)
            if len(llrx.times) != len(rx.order):
                print(f"  livelink: {len(llrx.times)} packets for {len(rx.order)} blend bundles: not paired")
            else:
                pairs = [(sent_of[key], t_vmc, t_ll) for (key, t_vmc), t_ll in zip(rx.order, llrx.times)
                         if key in sent_of]
                ll = np.array([(t_ll - s) * 1e3 for s, _, t_ll in pairs])
                after = np.array([(t_ll - t_vmc) * 1e3 for _, t_vmc, t_ll in pairs])
                print(f"latency, bone bundle sent -> Live Link Face packet received ({len(ll)} frames): median "
                      f"{np.median(ll):.2f} ms   p90 {np.percentile(ll, 90):.2f} ms   p99 {np.percentile(ll, 99):.2f} ms"
                      f"   max {ll.max():.2f} ms")
                print(f"  the packet after its blend bundle: median {np.median(after) * 1e3:.0f} us, "
                      f"p99 {np.percentile(after, 99) * 1e3:.0f} us")

        # ---------------------------------------------------------------- flood
        if args.skip_flood:
            args.flood_seconds = 0.0
        garbage = [bytes(np.random.default_rng(i).integers(0, 256, 64 + 8 * i, dtype=np.uint8)) for i in range(20)]
        garbage += [packets[0][: len(packets[0]) // 2 + 1], b"/VMC/Ext/Bone/Pos\0\0\0,sfff\0\0\0\0Hips\0\0\0\0" + bytes(12)]
        pool = [p for pair in zip(garbage * 3, packets[:len(garbage) * 3]) for p in pair]
        rss0 = rss_mb(live.pid)
        samples = [rss0]
        sent = 0
        t0 = time.perf_counter()
        next_sample = 0.5
        while True:
            el = time.perf_counter() - t0
            if el >= args.flood_seconds:
                break
            target = int(el * args.rate)
            while sent < target:
                try:
                    tx.sendto(pool[sent % len(pool)], ("127.0.0.1", port))
                except OSError:
                    pass
                sent += 1
            if el >= next_sample:
                samples.append(rss_mb(live.pid))
                next_sample += 0.5
            time.sleep(0.0005)
        el = time.perf_counter() - t0
        samples.append(rss_mb(live.pid))
        time.sleep(1.0)  # let the live node read the backlog left in its receive buffer
        before = rx.count
        for k in range(120):
            tx.sendto(packets[k], ("127.0.0.1", port))
            time.sleep(1 / args.fps)
        time.sleep(0.3)
        answered = rx.count - before
        alive = live.poll() is None
        print(f"\nflood: {sent} packets in {el:.1f} s ({sent / el:.0f}/s, half malformed); live RSS "
              f"{rss0:.0f} MB before, max {max(samples):.0f} MB during, {samples[-1]:.0f} MB after; "
              f"alive {alive}; answered {answered}/120 frames of a normal stream afterwards")
        err = interrupt(live, 30)  # Ctrl-C: clean stop and its summary
    finally:
        kill_if_running(live)
        tx.close()
        rx.close()
        if llrx is not None:
            llrx.close()
    print("\nlive's own summary (SIGINT):")
    print("  " + err.strip().replace("\n", "\n  "))
    s = json.loads(summary_path.read_text())
    print(f"  (its internal latency covers the flood too: p50 {s['latency_ms']['p50']:.2f} ms)")

    # ---------------------------------------------------------------- stages
    from winded.character import Character
    from winded.live.engine import StreamingPipeline
    from winded.live.vmc import BlendEncoder, VmcParser
    from winded.retarget import ARKIT_NAMES

    parser = VmcParser()
    frames = [parser.feed(p, 0.0) for p in packets[:600]]
    eng = StreamingPipeline.from_first_frame(Character(), frames[0])
    for k, fr in enumerate(frames[:120]):
        eng.push(fr, k / args.fps)
    benc = BlendEncoder(ARKIT_NAMES)

    def per_call_us(fn, reps):
        t = time.perf_counter()
        for i in range(reps):
            fn(i)
        return (time.perf_counter() - t) / reps * 1e6

    parse_us = per_call_us(lambda i: VmcParser().feed(packets[i % len(packets)], 0.0), 300)
    fk_us = per_call_us(lambda i: eng.world_pose(frames[i % len(frames)]), 300)
    pos, rot = eng.world_pose(frames[min(200, len(frames) - 1)])
    tt = [1000.0]

    def push(i):
        tt[0] += 1 / args.fps
        eng.push(frames[(120 + i) % len(frames)], tt[0])
    eng.idle(tt[0])
    push_us = per_call_us(push, 400)
    enc_us = per_call_us(lambda i: benc.encode(np.full(52, 0.5), 1.0), 1000)
    print(f"\nper frame, in process: parse {parse_us:.0f} us, forward kinematics {fk_us:.0f} us, "
          f"whole pipeline push (FK, mechanics, physiology, expression, ARKit) {push_us:.0f} us, "
          f"blend encode {enc_us:.0f} us")
    from winded.live.livelink import LiveLinkEncoder, head_angles

    from winded.live.livelink import body_basis

    h, t = eng._head
    basis = body_basis(*eng._rest_legs)
    head_us = per_call_us(lambda i: head_angles(rot[h], rot[t], basis), 2000)
    llenc = LiveLinkEncoder()
    ll_us = per_call_us(lambda i: llenc.encode(np.full(52, 0.5), 1.0 + i / 60, (0.1, 0.2, 0.3)), 2000)
    print(f"Live Link Face output, in process: head angles {head_us:.0f} us, packet encode {ll_us:.0f} us")
    import os
    print(f"load average {os.getloadavg()[0]:.1f} (1 min), {os.cpu_count()} cores")


if __name__ == "__main__":
    run(main)
