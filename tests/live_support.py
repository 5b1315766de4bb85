"""Shared plumbing for the live-mode tests (test_live_fuzz, test_live_vmc, test_replay) and
bench/live_latency.py: a free loopback UDP port, a process's resident memory, OSC messages
and bundles built with python-osc (the reference encoder, not winded's), the type-tag string
of a raw OSC datagram, a threaded UDP receiver that hands every packet to a callback, and
the Ctrl-C stop of a winded subprocess (`interrupt`, `kill_if_running`).

Not a test module (pytest collects only test_*.py); the tests import it as `live_support`
because pytest puts tests/ on sys.path, and the bench inserts tests/ into sys.path itself.
"""
from __future__ import annotations

import signal
import socket
import subprocess
import threading
import time
from typing import Callable

from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
from pythonosc.osc_message import OscMessage
from pythonosc.osc_message_builder import OscMessageBuilder

HOST = "127.0.0.1"


def free_udp_port() -> int:
    """A loopback UDP port that was free a moment ago (bound to port 0, then released)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((HOST, 0))
    port = s.getsockname()[1]
    s.close()
    return port


def rss_mb(pid: int) -> float:
    """Resident set size of process `pid` in MiB, from /proc/<pid>/status (NaN if absent)."""
    with open(f"/proc/{pid}/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024  # the kernel reports kB
    return float("nan")


def osc_message(addr: str, *args, ints: bool = False) -> OscMessage:
    """An OSC message built by python-osc.  Each argument: a (value, tag) tuple is added with
    that explicit type tag; a str is 's'; a Python int is 'i' when ints=True; anything else
    becomes float32 'f' (so ints are sent as floats by default, as VMC senders do)."""
    m = OscMessageBuilder(addr)
    for a in args:
        if isinstance(a, tuple):
            m.add_arg(*a)
        elif isinstance(a, str):
            m.add_arg(a, "s")
        elif ints and isinstance(a, int):
            m.add_arg(a, "i")
        else:
            m.add_arg(float(a), "f")
    return m.build()


def osc_bundle(*msgs: OscMessage) -> bytes:
    """The datagram of an immediate OSC bundle holding `msgs` in order."""
    b = OscBundleBuilder(IMMEDIATELY)
    for m in msgs:
        b.add_content(m)
    return b.build().dgram


def osc_typetags(dgram: bytes) -> str:
    """The OSC type-tag string (',sf' ...) of a message datagram, read from the raw bytes."""
    end = dgram.index(b"\0")
    start = (end + 4) & ~3  # the address is NUL-padded to a multiple of 4 bytes
    return dgram[start:dgram.index(b"\0", start)].decode()


class UdpReceiver:
    """A UDP socket on 127.0.0.1 (an OS-chosen port, `self.port`) read by a daemon thread;
    every datagram is passed to `on_packet(data, t_s)`, with t_s = time.perf_counter() right
    after it was received.  Pass `on_packet`, or subclass and override the method (set the
    subclass's own state before calling `super().__init__`, the thread starts there).

    poll_s: socket timeout, how often the thread checks for close(); rcvbuf_bytes: SO_RCVBUF
    to ask for before binding (None: the system default)."""

    def __init__(self, on_packet: Callable[[bytes, float], None] | None = None, *, poll_s: float = 0.1,
                 rcvbuf_bytes: int | None = None):
        if on_packet is not None:
            self.on_packet = on_packet
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if rcvbuf_bytes is not None:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf_bytes)
        self.sock.bind((HOST, 0))
        self.sock.settimeout(poll_s)
        self.port = self.sock.getsockname()[1]
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.start()

    def on_packet(self, data: bytes, t_s: float) -> None:
        """Called from the receiver thread for every datagram; the default drops it."""

    def start(self) -> None:
        """Start the receiver thread (called by __init__)."""
        self.thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65536)
            except (socket.timeout, TimeoutError):
                continue
            self.on_packet(data, time.perf_counter())

    def close(self) -> None:
        """Stop the thread (within poll_s) and close the socket."""
        self._stop.set()
        self.thread.join(2)
        self.sock.close()


def udp_drops(port: int) -> int:
    """Datagrams the kernel dropped (receive buffer full) at the UDP sockets bound to local
    `port` now: a receiver that a busy machine did not read in time (winded.live.server)."""
    from winded.live.server import port_drops
    return port_drops(port)


def in_order_subset(got: list, sent: list) -> bool:
    """Whether `got` is `sent` with some items left out (UDP may lose datagrams, never reorders
    them on loopback)."""
    it = iter(sent)
    return all(any(g == s for s in it) for g in got)


class PacketCollector(UdpReceiver):
    """A UdpReceiver that keeps every datagram, in order, in `self.packets`."""

    def __init__(self):
        self.packets: list[bytes] = []
        super().__init__()

    def on_packet(self, data, t_s):
        self.packets.append(data)


def wait_until(cond, deadline_s: float = 90.0) -> bool:
    """Poll cond() every 50 ms until it holds or the (generous) deadline passes; its last value."""
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.05)
    return cond()


def run_server_in_thread(server) -> tuple[threading.Event, threading.Thread]:
    """Start an in-process `LiveServer` and run its loop on a daemon thread; set the returned
    event to stop it, then join the thread."""
    server.start()
    stop = threading.Event()
    th = threading.Thread(target=server.run, args=(stop,), daemon=True)
    th.start()
    return stop, th


def interrupt(proc: subprocess.Popen, timeout_s: float = 20.0) -> str:
    """Stop a winded subprocess the way Ctrl-C does (SIGINT: a clean stop that prints its
    summary) and return its stderr.  One that has not stopped within timeout_s raises
    subprocess.TimeoutExpired: call `kill_if_running` in a finally."""
    proc.send_signal(signal.SIGINT)
    return proc.communicate(timeout=timeout_s)[1]


def kill_if_running(proc: subprocess.Popen) -> None:
    """The hard way, for a process still running after a test or bench failed."""
    if proc.poll() is None:
        proc.kill()
