"""The Live Link Face app's UDP packets, out (winded's face as a MetaHuman-ready subject) and in
(a performer's iPhone face capture).

Layout (packet version 6), as Unreal's publisher writes it and its remote listener reads it
(Engine/Plugins/Runtime/AR/AppleAR/AppleARKitFaceSupport/.../AppleARKitLiveLinkSource.cpp,
FAppleARKitLiveLinkRemotePublisher::PublishBlendShapes and FAppleARKitLiveLinkRemoteListener::Tick),
serialised with FNboSerializeToBuffer, i.e. network byte order (big-endian) throughout::

    u8     packet version, 6
    i32    device id length, then that many bytes (FName -> FString; the app: a 36-char UUID)
    i32    subject name length, then that many bytes (the app: the phone's name)
    i32    frame number  \\
    f32    sub-frame      | FQualifiedFrameTime: FFrameTime (frame, sub-frame 0..1)
    i32    rate numerator | and FFrameRate (numerator / denominator frames per second)
    i32    rate denominator /
    u8     blend-shape count, 61 (EARFaceBlendShape::MAX)
    f32 x 61  the values in EARFaceBlendShape order (winded.export.livelink.LIVELINK_NAMES):
              52 ARKit shapes 0..1, then HeadYaw, HeadPitch, HeadRoll, LeftEye{Yaw,Pitch,Roll},
              RightEye{Yaw,Pitch,Roll}

Unreal's listener drops a packet whose version is not 6, whose count is not 61, or that is
shorter than its minimum size; strings are written as their length and bytes (winded sends
ASCII only, where bytes and characters agree).  The same layout is decoded by PyPI's
pylivelinkface and by other open-source receivers (docs/live.md).

Head rotation: yaw, pitch, roll of the head relative to the upper body (the first present of
UpperChest, Chest, Spine), from the rest pose, in radians as the app reports them (yaw > 0 the
performer turns to their own left, pitch > 0 nods up, roll > 0 tilts to their right; see
docs/live.md for the sources and the one disagreement).  Eyes: winded has no eye tracking, 0.

Encoding and decoding are a few `struct` calls on a fixed layout: no library writes it.
"""
from __future__ import annotations

import math
import socket
import struct
import threading
import time
import uuid
from dataclasses import dataclass

import numpy as np

from winded.errors import ParameterError
from winded.export.livelink import LIVELINK_NAMES, arkit_columns

PACKET_VERSION = 6
VALUE_COUNT = len(LIVELINK_NAMES)  # 61
DEFAULT_PORT = 11111
"""The app's and Unreal's default Live Link Face port."""
DEFAULT_SUBJECT = "winded"
RATE_HZ = 60
"""The frame time's rate: the app's 60 fps; winded's time is carried exactly as frame + sub-frame."""
MAX_NAME_BYTES = 256
"""Unreal's receive buffer holds 256 characters each for subject and device id."""
_TAIL = struct.Struct(">ifiiB61f")
_ARKIT_TO_PACKET = arkit_columns(LIVELINK_NAMES)
_HEAD = 52  # index of HeadYaw


def default_device_id() -> str:
    """A UUID like the app's device id, stable for this machine (so Unreal sees one source across
    restarts), 36 characters (pylivelinkface decodes only that length)."""
    return str(uuid.uuid5(uuid.NAMESPACE_DNS, f"winded.{socket.gethostname()}")).upper()


def _name_bytes(value: str, what: str) -> bytes:
    if not value or not value.isascii() or not value.isprintable():
        raise ParameterError(f"{what} {value!r}: expected printable ASCII text")
    data = value.encode("ascii")
    if len(data) > MAX_NAME_BYTES:
        raise ParameterError(f"{what}: at most {MAX_NAME_BYTES} characters, got {len(data)}")
    return data


def frame_time(t_s: float, rate_hz: int = RATE_HZ) -> tuple[int, float]:
    """Seconds -> (frame number, sub-frame in [0, 1)) at rate_hz, as FFrameTime holds it."""
    x = float(t_s) * rate_hz
    frame = math.floor(x)
    sub = x - frame
    if np.float32(sub) >= 1.0:  # rounds up to a whole frame in float32
        frame, sub = frame + 1, 0.0
    return int(frame), sub


class LiveLinkEncoder:
    """Packets of one subject: the header (version, device id, subject) built once, the frame
    time and the 61 floats packed per frame."""

    def __init__(self, subject: str = DEFAULT_SUBJECT, device_id: str | None = None, rate_hz: int = RATE_HZ):
        device_id = default_device_id() if device_id is None else device_id
        dev = _name_bytes(device_id, "--device-id")
        sub = _name_bytes(subject, "--subject")
        self.subject, self.device_id, self.rate_hz = subject, device_id, int(rate_hz)
        self._head = (struct.pack(">B", PACKET_VERSION) + struct.pack(">i", len(dev)) + dev
                      + struct.pack(">i", len(sub)) + sub)
        self._values = np.zeros(VALUE_COUNT)

    def encode_values(self, values61, t_s: float) -> bytes:
        """61 values already in LIVELINK_NAMES order at time t_s (s) -> one packet."""
        frame, sub = frame_time(t_s, self.rate_hz)
        return self._head + _TAIL.pack(frame, sub, self.rate_hz, 1, VALUE_COUNT, *values61)

    def encode(self, arkit52, t_s: float, head_ypr=None) -> bytes:
        """52 ARKit weights (winded.retarget.ARKIT_NAMES order, clipped to 0..1) and the head's
        (yaw, pitch, roll) radians (default 0) at time t_s -> one packet."""
        v = self._values
        v[:52] = np.clip(np.asarray(arkit52, dtype=np.float64)[_ARKIT_TO_PACKET], 0.0, 1.0)
        v[_HEAD:_HEAD + 3] = (0.0, 0.0, 0.0) if head_ypr is None else head_ypr
        return self.encode_values(v.tolist(), t_s)


@dataclass(frozen=True)
class LiveLinkPacket:
    """One decoded packet. values: (61,) float in LIVELINK_NAMES order."""

    version: int
    device_id: str
    subject: str
    frame: int
    sub_frame: float
    rate_numerator: int
    rate_denominator: int
    values: np.ndarray

    @property
    def time_s(self) -> float:
        """The frame time in seconds (nan when the rate is invalid)."""
        if self.rate_numerator <= 0 or self.rate_denominator <= 0:
            return float("nan")
        return (self.frame + self.sub_frame) * self.rate_denominator / self.rate_numerator

    def arkit(self) -> np.ndarray:
        """The 52 shapes in winded.retarget.ARKIT_NAMES order."""
        out = np.zeros(52)
        out[_ARKIT_TO_PACKET] = self.values[:52]
        return out


class MalformedPacket(ValueError):
    pass


def decode_packet(data: bytes) -> LiveLinkPacket:
    """Bytes of one datagram -> LiveLinkPacket; MalformedPacket (the reason) if it is not a
    complete version-6 packet with 61 finite values (as Unreal's listener, which drops those)."""
    n = len(data)
    if n < 1 + 4 + 4 + _TAIL.size:
        raise MalformedPacket(f"{n} bytes, shorter than any complete packet")
    if data[0] != PACKET_VERSION:
        raise MalformedPacket(f"packet version {data[0]}, expected {PACKET_VERSION}")
    o = 1
    names = []
    for what in ("device id", "subject name"):
        (length,) = struct.unpack_from(">i", data, o)
        o += 4
        if not 0 <= length <= MAX_NAME_BYTES or o + length > n:
            raise MalformedPacket(f"{what} length {length} does not fit the packet")
        names.append(data[o:o + length].decode("utf-8", "replace"))
        o += length
    if n - o != _TAIL.size:
        raise MalformedPacket(f"{n - o} bytes after the names, expected {_TAIL.size} (frame time, count, 61 floats)")
    frame, sub, num, den, count, *values = _TAIL.unpack_from(data, o)
    if count != VALUE_COUNT:
        raise MalformedPacket(f"blend-shape count {count}, expected {VALUE_COUNT}")
    v = np.array(values)
    if not np.isfinite(v).all():
        raise MalformedPacket("non-finite value")
    return LiveLinkPacket(PACKET_VERSION, names[0], names[1], frame, sub, num, den, v)


# ------------------------------------------------------------------------- head rotation
_TORSO = ("UpperChest", "Chest", "Spine")


def head_bones(bones) -> tuple[int, int] | None:
    """(head index, torso index) in a list of Unity HumanBodyBones names, or None."""
    bones = list(bones)
    if "Head" not in bones:
        return None
    for t in _TORSO:
        if t in bones:
            return bones.index("Head"), bones.index(t)
    return None


def body_basis(left_m, right_m) -> np.ndarray:
    """(4,) x, y, z, w: the rotation taking the body's axes (x left, y up, z forward) to the
    world, from rest positions of a left and a right joint (hips or shoulders); forward = left x up."""
    from winded.dsp import matrix_to_quat

    lat = np.asarray(left_m, dtype=np.float64) - np.asarray(right_m, dtype=np.float64)
    lat[1] = 0.0
    n = float(np.linalg.norm(lat))
    lat = np.array([1.0, 0.0, 0.0]) if n < 1e-6 else lat / n
    up = np.array([0.0, 1.0, 0.0])
    return matrix_to_quat(np.stack([lat, up, np.cross(lat, up)], axis=1))


def _qmul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def head_angles(head_xyzw, torso_xyzw, basis_xyzw=None) -> np.ndarray:
    """World rotations (..., 4) of the head and of the upper body, both from the rest pose ->
    (..., 3) yaw, pitch, roll, radians, signed as the app reports them (yaw > 0 turn to the own
    left, pitch > 0 nod up, roll > 0 tilt to the own right).

    basis_xyzw : body_basis() of the rest pose (default: facing +z, left +x, as VRM/Unity avatars).
    The head relative to the torso, in body axes (x left, y up, z forward), is
    R = Ry(yaw) Rx(-pitch) Rz(roll) (about up, then the lateral axis, then forward: Unreal's
    FRotator order), read off the rotation matrix of q = b* t* h b.  Element-wise arithmetic,
    so one frame (plain floats: ~10 us, the live path) and (F, 4) arrays run the same lines."""
    h = np.asarray(head_xyzw, dtype=np.float64)
    t = np.asarray(torso_xyzw, dtype=np.float64)
    one = h.ndim == 1
    hq = h.tolist() if one else tuple(np.moveaxis(h, -1, 0))
    tq = t.tolist() if one else tuple(np.moveaxis(t, -1, 0))
    x, y, z, w = _qmul((-tq[0], -tq[1], -tq[2], tq[3]), hq)
    if basis_xyzw is not None:
        bx, by, bz, bw = (float(v) for v in basis_xyzw)
        x, y, z, w = _qmul(_qmul((-bx, -by, -bz, bw), (x, y, z, w)), (bx, by, bz, bw))
    norm2 = x * x + y * y + z * z + w * w
    r02, r22 = 2 * (x * z + w * y) / norm2, 1 - 2 * (x * x + y * y) / norm2
    r12 = 2 * (y * z - w * x) / norm2
    r10, r11 = 2 * (x * y + w * z) / norm2, 1 - 2 * (x * x + z * z) / norm2
    if one:
        return np.array([math.atan2(r02, r22), -math.asin(min(1.0, max(-1.0, -r12))), math.atan2(r10, r11)])
    return np.stack([np.arctan2(r02, r22), -np.arcsin(np.clip(-r12, -1.0, 1.0)), np.arctan2(r10, r11)], axis=-1)


# ------------------------------------------------------------------------- face input
class FaceInput:
    """A thread that receives Live Link Face packets (a performer's phone) on one UDP socket,
    keeps the newest, and relays each valid packet unchanged to `relay(data)`."""

    def __init__(self, host: str, port: int, *, relay=None, on_notice=None):
        fam = socket.AF_INET6 if ":" in host else socket.AF_INET
        sock = socket.socket(fam, socket.SOCK_DGRAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 18)
            sock.bind((host, port))
        except OSError as e:
            sock.close()
            raise ParameterError(f"--in livelink://{host}:{port}: cannot listen ({e.strerror or e})") from None
        sock.settimeout(0.1)
        self.sock = sock
        self.address = sock.getsockname()[:2]
        self.relay = relay
        self.on_notice = on_notice or (lambda text: None)
        self.packets = 0
        self.malformed = 0
        self.relayed = 0
        self.subjects: dict[str, int] = {}
        self.latest: LiveLinkPacket | None = None
        self.latest_recv_s: float | None = None
        """time.perf_counter() when `latest` arrived."""
        self._reasons: set[str] = set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="livelink-in", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(4096)
            except (socket.timeout, InterruptedError):
                continue
            except OSError:
                return
            self.packets += 1
            try:
                pkt = decode_packet(data)
            except MalformedPacket as e:
                self.malformed += 1
                if str(e) not in self._reasons and len(self._reasons) < 20:
                    self._reasons.add(str(e))
                    self.on_notice(f"livelink input: malformed packet ({e}), skipped")
                continue
            if pkt.subject not in self.subjects:
                if len(self.subjects) >= 64:
                    continue
                self.on_notice(f"livelink input: subject {pkt.subject!r} (device {pkt.device_id})")
            self.subjects[pkt.subject] = self.subjects.get(pkt.subject, 0) + 1
            self.latest_recv_s = time.perf_counter()
            self.latest = pkt
            if self.relay is not None:
                self.relay(data)
                self.relayed += 1

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self.sock.close()
