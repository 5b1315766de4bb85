"""The VMC protocol (OSC over UDP) in and out: Unity HumanBodyBones, handedness, parsing of
bone bundles into pose frames, and fast encoders of blend-shape, bone and avatar-parameter
packets.

VMC (https://protocol.vmc.info, DESIGN.md section 5): one OSC bundle per frame holding
`/VMC/Ext/Root/Pos` (s "root", 3 f position, 4 f quaternion [, 3 f scale, 3 f offset]),
`/VMC/Ext/Bone/Pos` per bone (s Unity HumanBodyBones name, 3 f local position, 4 f local
quaternion x y z w), `/VMC/Ext/OK` (i loaded ...), `/VMC/Ext/T` (f time, s).  Blend shapes go
as `/VMC/Ext/Blend/Val` (s name, f value 0..1) per shape, then `/VMC/Ext/Blend/Apply`.
Unity space: left-handed, Y up, metres.

Parsing: the OSC framing of a datagram (bundle element sizes, nesting, alignment) is walked
here, the two pose messages with the exact type tags ',sfffffff' (Bone/Pos, Root/Pos, 20-55 per
frame) are read straight from their fixed layout with one `struct` call each, and every other
message goes to python-osc's `OscMessage`.  Measured on this machine: python-osc alone took
~220 us for a 22-bone frame (~8 us per message), the fast path ~40 us; it matters because
the whole packet-in to blend-out budget is 2 ms (bench/live_latency.py).  The tests check the
fast path against python-osc on the same packets.

Encoding is hand-written for the same reason: the packets winded sends have a fixed layout
(the same addresses, names and type tags every frame, only the floats change), so each
encoder builds its byte template once and writes the new big-endian floats into their fixed
offsets with one numpy scatter.  python-osc's builders take ~570 us for the 52-shape blend
bundle and ~440 us for a 22-bone bundle; the templates ~4-20 us.
The tests read every encoded packet back with python-osc.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

import numpy as np
from pythonosc import osc_message

# ---------------------------------------------------------------------------------------
# Unity HumanBodyBones (UnityEngine.HumanBodyBones, 55 bones) in an order where every parent
# comes before its children, with the humanoid parent of each (Unity's HumanTrait hierarchy).
# Optional bones (UpperChest, Shoulders, Neck, Toes, Eyes, Jaw, fingers) may be absent from a
# stream: a bone's parent is then its nearest present ancestor.
_SIDE_CHAIN = (("Shoulder", None), ("UpperArm", "Shoulder"), ("LowerArm", "UpperArm"),
               ("Hand", "LowerArm"))
_FINGERS = ("Thumb", "Index", "Middle", "Ring", "Little")
_PHALANGES = ("Proximal", "Intermediate", "Distal")


def _unity_tree() -> tuple[tuple[str, ...], dict[str, str | None]]:
    parent: dict[str, str | None] = {"Hips": None, "Spine": "Hips", "Chest": "Spine",
                                     "UpperChest": "Chest", "Neck": "UpperChest", "Head": "Neck",
                                     "LeftEye": "Head", "RightEye": "Head", "Jaw": "Head"}
    for side in ("Left", "Right"):
        parent[f"{side}UpperLeg"] = "Hips"
        parent[f"{side}LowerLeg"] = f"{side}UpperLeg"
        parent[f"{side}Foot"] = f"{side}LowerLeg"
        parent[f"{side}Toes"] = f"{side}Foot"
        parent[f"{side}Shoulder"] = "UpperChest"
        for bone, par in _SIDE_CHAIN[1:]:
            parent[f"{side}{bone}"] = f"{side}{par}"
        for finger in _FINGERS:
            prev = f"{side}Hand"
            for ph in _PHALANGES:
                parent[f"{side}{finger}{ph}"] = prev
                prev = f"{side}{finger}{ph}"
    # topological order: breadth-first from Hips
    order, frontier = [], ["Hips"]
    while frontier:
        order.extend(frontier)
        frontier = [b for b in parent if parent[b] in frontier]
    return tuple(order), parent


UNITY_BONES, UNITY_PARENT = _unity_tree()
"""The 55 Unity HumanBodyBones names, parents first; `UNITY_PARENT[name]` is the humanoid parent."""
UNITY_INDEX = {name: i for i, name in enumerate(UNITY_BONES)}


def unity_to_canonical(name: str) -> str:
    """'LeftUpperArm' -> 'leftUpperArm' (winded canonical bones are Unity's, camelCase)."""
    return name[:1].lower() + name[1:]


def canonical_to_unity(name: str) -> str:
    """'leftUpperArm' -> 'LeftUpperArm'."""
    return name[:1].upper() + name[1:]


def present_parents(present: list[str] | tuple[str, ...]) -> np.ndarray:
    """Parent index of each bone within `present` (nearest present humanoid ancestor), -1 for
    the root.  `present` must be in UNITY_BONES order and contain Hips first."""
    pos = {b: i for i, b in enumerate(present)}
    out = np.full(len(present), -1, dtype=int)
    for i, b in enumerate(present):
        p = UNITY_PARENT[b]
        while p is not None and p not in pos:
            p = UNITY_PARENT[p]
        out[i] = -1 if p is None else pos[p]
    return out


# ---------------------------------------------------------------------------------------
# Handedness.  Unity is left-handed (x right, y up, z forward); winded is right-handed, Y up.
# Mirroring the x axis (M = diag(-1, 1, 1), as UniVRM does between glTF and Unity) maps one to
# the other: p' = M p, and R' = M R M, which for a unit quaternion (x, y, z, w) is (x, -y, -z, w)
# (the axis is mirrored and, M having determinant -1, the rotation sense flips).  The map is
# its own inverse; tests check R' p' = M (R p) numerically.

def unity_to_winded_positions(p: np.ndarray) -> np.ndarray:
    """Positions [shape=(..., 3)], m, Unity left-handed -> winded right-handed (and back)."""
    out = np.array(p, dtype=float, copy=True)
    out[..., 0] *= -1.0
    return out


def unity_to_winded_quaternions(q: np.ndarray) -> np.ndarray:
    """Quaternions [shape=(..., 4)] (x, y, z, w), Unity left-handed -> winded right-handed (and back)."""
    out = np.array(q, dtype=float, copy=True)
    out[..., 1] *= -1.0
    out[..., 2] *= -1.0
    return out


winded_to_unity_positions = unity_to_winded_positions
winded_to_unity_quaternions = unity_to_winded_quaternions


# ---------------------------------------------------------------------------------------
# Parsing

@dataclass
class ParseStats:
    """Counters of one input stream (all since start)."""

    packets: int = 0
    bytes: int = 0
    messages: int = 0
    malformed: int = 0
    """Packets or messages skipped: garbage, truncated, wrong types, missing args, NaN."""
    malformed_reasons: dict = field(default_factory=dict)
    unknown_addresses: int = 0
    unknown_bones: int = 0
    frames: int = 0
    blend_frames: int = 0
    """`/VMC/Ext/Blend/Apply` received after blend values: faces in the stream (for `--layer`)."""

    def bad(self, reason: str) -> None:
        self.malformed += 1
        self.malformed_reasons[reason] = self.malformed_reasons.get(reason, 0) + 1


@dataclass
class PoseFrame:
    """One received pose, in winded's right-handed space.

    local_positions_m : (55, 3) per UNITY_BONES, local translation from the humanoid parent
    local_rotations_xyzw : (55, 4) local rotation relative to the parent
    present : (55,) bool, bones received so far in this stream
    root_position_m (3,), root_rotation_xyzw (4,): the model root in the world
    t_sender_s : the sender's /VMC/Ext/T time (s), or None
    t_recv_s : time.perf_counter() when the packet that completed the frame arrived
    kind : "local" (VMC, WebSocket local) or "world" (WebSocket world positions: then
           local_positions_m holds world positions and rotations are world or NaN)
    """

    local_positions_m: np.ndarray
    local_rotations_xyzw: np.ndarray
    present: np.ndarray
    root_position_m: np.ndarray
    root_rotation_xyzw: np.ndarray
    t_sender_s: float | None
    t_recv_s: float
    kind: str = "local"


_BONE_POS = "/VMC/Ext/Bone/Pos"
_ROOT_POS = "/VMC/Ext/Root/Pos"
_TIME = "/VMC/Ext/T"
_BLEND_VAL = "/VMC/Ext/Blend/Val"
_BLEND_APPLY = "/VMC/Ext/Blend/Apply"
# Addresses a performer may send that winded does not need: accepted silently.
_IGNORED = frozenset({"/VMC/Ext/OK",
                      "/VMC/Ext/Cam", "/VMC/Ext/Hmd/Pos", "/VMC/Ext/Con/Pos", "/VMC/Ext/Tra/Pos",
                      "/VMC/Ext/Hmd/Pos/Local", "/VMC/Ext/Con/Pos/Local", "/VMC/Ext/Tra/Pos/Local",
                      "/VMC/Ext/Con", "/VMC/Ext/Key", "/VMC/Ext/Midi/Note", "/VMC/Ext/Midi/CC/Val",
                      "/VMC/Ext/Midi/CC/Bit", "/VMC/Ext/Light", "/VMC/Ext/VRM", "/VMC/Ext/Remote",
                      "/VMC/Ext/Opt", "/VMC/Ext/Setting/Color", "/VMC/Ext/Setting/Win",
                      "/VMC/Ext/Config", "/VMC/Ext/Rcv", "/VMC/Ext/Root/Pos/Local"})


class _Malformed(Exception):
    pass


_BUNDLE_HEAD = b"#bundle\0"
_MAX_DEPTH = 8
_POSE_PREFIX = {  # address + type tags of the two pose messages, as they sit on the wire
    b"/VMC/Ext/Bone/Pos\0\0\0,sfffffff\0\0\0": _BONE_POS,
    b"/VMC/Ext/Root/Pos\0\0\0,sfffffff\0\0\0": _ROOT_POS,
}
_PREFIX_LEN = 32
_SEVEN_FLOATS = struct.Struct(">7f")
_INT32 = struct.Struct(">i")


def _message_spans(dgram: bytes) -> list[tuple[int, int]]:
    """(start, end) byte spans of every message in a datagram, nested bundles flattened in
    order.  Checks the OSC framing (sizes, 4-byte alignment); raises _Malformed."""
    n = len(dgram)
    if n == 0 or n % 4:
        raise _Malformed("not an OSC packet (empty or not a multiple of 4 bytes)")
    if dgram[0:1] == b"/":
        return [(0, n)]
    if not dgram.startswith(_BUNDLE_HEAD):
        raise _Malformed("not an OSC packet")
    out: list[tuple[int, int]] = []
    _bundle_spans(dgram, 0, n, 0, out)
    return out


def _bundle_spans(dgram: bytes, start: int, end: int, depth: int, out: list) -> None:
    if depth > _MAX_DEPTH:
        raise _Malformed("OSC bundles nested too deep")
    pos = start + 16  # '#bundle\0' + 8-byte time tag
    if pos > end:
        raise _Malformed("truncated OSC bundle header")
    while pos < end:
        if pos + 4 > end:
            raise _Malformed("truncated OSC bundle element size")
        size = _INT32.unpack_from(dgram, pos)[0]
        pos += 4
        if size <= 0 or size % 4 or pos + size > end:
            raise _Malformed("truncated OSC bundle (element size past the end)")
        if dgram.startswith(_BUNDLE_HEAD, pos):
            _bundle_spans(dgram, pos, pos + size, depth + 1, out)
        elif dgram[pos:pos + 1] == b"/":
            out.append((pos, pos + size))
        else:
            raise _Malformed("OSC bundle element is neither a message nor a bundle")
        pos += size


def _fast_pose_args(dgram: bytes, s: int, e: int):
    """(address, [name, 7 floats]) for a Bone/Pos or Root/Pos message with exactly the type
    tags ',sfffffff', read straight from the bytes; None for anything else (python-osc then
    parses it).  The floats follow the 4-byte padded name."""
    addr = _POSE_PREFIX.get(dgram[s:s + _PREFIX_LEN])
    if addr is None:
        return None
    p = s + _PREFIX_LEN
    z = dgram.find(b"\0", p, e)
    if z < 0:
        return None
    a = z + 4 - ((z - s) % 4)  # first byte after the string's padding
    if e - a != 28:
        return None
    try:
        name = dgram[p:z].decode("utf-8")
    except UnicodeDecodeError:
        return None
    return addr, [name, *_SEVEN_FLOATS.unpack_from(dgram, a)]


class VmcParser:

    """Turns VMC datagrams into pose frames.

    The pose state persists between frames (a sender may send only the bones that changed).
    A frame is complete at the end of a datagram that carried `/VMC/Ext/T`, or, for a sender
    that never sends `/VMC/Ext/T`, at the end of any datagram that carried bone data.

    `on_notice(text)` is called once per new unknown bone name or address (not per frame).
    """

    def __init__(self, *, on_notice=None):
        self.stats = ParseStats()
        # pose state as plain lists (one small write per bone message is ~10x cheaper than a
        # numpy item assignment); arrays are made once per completed frame
        self._pos = [[0.0, 0.0, 0.0] for _ in range(55)]
        self._rot = [[0.0, 0.0, 0.0, 1.0] for _ in range(55)]
        self._present = [False] * 55
        self._root_pos = [0.0, 0.0, 0.0]
        self._root_rot = [0.0, 0.0, 0.0, 1.0]
        self._t_sender: float | None = None
        self._seen_time = False
        self._noticed: set[str] = set()
        self._on_notice = on_notice or (lambda text: None)
        self.unknown_bone_names: list[str] = []
        # blend shapes in the stream (a performer's face beside the body, for `winded live --layer`):
        # values persist like the pose; a face is complete at /VMC/Ext/Blend/Apply
        self._blend_vals = np.zeros(52)
        self._blend_seen = False
        self.face: np.ndarray | None = None
        """The latest complete face (52,) in ARKIT_NAMES order, or None."""
        self.face_recv_s: float | None = None

    def _notice(self, key: str, text: str) -> None:
        if key not in self._noticed and len(self._noticed) < 1000:  # bounded
            self._noticed.add(key)
            self._on_notice(text)

    def feed(self, dgram: bytes, t_recv_s: float) -> PoseFrame | None:
        """Parse one datagram; return the completed frame, if this datagram completed one."""
        st = self.stats
        st.packets += 1
        st.bytes += len(dgram)
        try:
            spans = _message_spans(dgram)
        except _Malformed as e:
            st.bad(str(e))
            return None
        had_bones = had_time = False
        bone = self._bone
        for s, e in spans:
            st.messages += 1
            fast = _fast_pose_args(dgram, s, e)
            if fast is not None:  # the common case: Bone/Pos or Root/Pos with ,sfffffff
                if fast[0] is _BONE_POS:
                    had_bones |= bone(fast[1])
                else:
                    had_bones |= self._root(fast[1])
                continue
            try:
                m = osc_message.OscMessage(dgram[s:e])
                addr = m.address
                args = m.params
            except Exception:  # python-osc: ParseError, and on some garbage IndexError/struct.error
                st.bad("corrupt OSC message")
                continue
            if addr == _BONE_POS:
                had_bones |= bone(args)
            elif addr == _ROOT_POS:
                had_bones |= self._root(args)
            elif addr == _TIME:
                if len(args) >= 1 and type(args[0]) is float and math.isfinite(args[0]):
                    self._t_sender = float(args[0])
                    had_time = True
                    self._seen_time = True
                else:
                    st.bad("/VMC/Ext/T: expected f time")
            elif addr == _BLEND_VAL:
                self._blend_value(args)
            elif addr == _BLEND_APPLY:
                if self._blend_seen:
                    self.face = self._blend_vals.copy()
                    self.face_recv_s = t_recv_s
                    st.blend_frames += 1
            elif addr in _IGNORED:
                pass
            else:
                st.unknown_addresses += 1
                self._notice("addr:" + str(addr)[:80], f"ignoring unknown OSC address {str(addr)[:80]!r}")
        if not (had_time or (had_bones and not self._seen_time)):
            return None
        if not self._present[0]:
            return None  # no Hips yet: nothing to animate
        st.frames += 1
        return PoseFrame(np.array(self._pos), np.array(self._rot), np.array(self._present),
                         np.array(self._root_pos), np.array(self._root_rot),
                         self._t_sender if had_time else None, t_recv_s)

    def _blend_value(self, args) -> None:
        from winded.retarget import ARKIT_INDEX, canonical_arkit_name

        if len(args) < 2 or type(args[0]) is not str or type(args[1]) is not float or not math.isfinite(args[1]):
            self.stats.bad("/VMC/Ext/Blend/Val: expected s name, f value")
            return
        name = canonical_arkit_name(args[0])  # JawOpen, jawOpen, jaw_open: any ARKit spelling
        if name is None:
            self._notice("blend:" + args[0][:80], f"ignoring blend shape {args[0][:80]!r} (not an ARKit name)")
            return
        self._blend_vals[ARKIT_INDEX[name]] = min(max(args[1], 0.0), 1.0)
        self._blend_seen = True

    def _pose_values(self, args, what: str):
        """(x, y, z, qx, qy, qz, qw) in winded space from [name, 7 floats], or None (counted)."""
        st = self.stats
        if len(args) < 8 or type(args[0]) is not str:
            st.bad(f"{what}: expected s name, 3 f position, 4 f quaternion")
            return None
        x, y, z, qx, qy, qz, qw = args[1:8]
        if not (type(x) is type(y) is type(z) is type(qx) is type(qy) is type(qz) is type(qw) is float):
            st.bad(f"{what}: expected 7 floats after the name")  # OSC 'f' or 'd'; no ints, strings, blobs
            return None
        total = x + y + z + qx + qy + qz + qw
        if total - total != 0.0:  # NaN or infinity among them (float32 values cannot overflow the sum)
            st.bad(f"{what}: NaN or infinite value")
            return None
        n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        if n < 1e-6:
            st.bad(f"{what}: zero quaternion")
            return None
        # Unity left-handed -> winded right-handed (see unity_to_winded_*)
        return (-x, y, z), (qx / n, -qy / n, -qz / n, qw / n)

    def _bone(self, args) -> bool:
        v = self._pose_values(args, "/VMC/Ext/Bone/Pos")
        if v is None:
            return False
        i = UNITY_INDEX.get(args[0])
        if i is None:
            st = self.stats
            st.unknown_bones += 1
            name = args[0][:80]
            if name not in self.unknown_bone_names and len(self.unknown_bone_names) < 100:
                self.unknown_bone_names.append(name)
            self._notice("bone:" + name, f"ignoring unknown bone name {name!r} (expected Unity HumanBodyBones names)")
            return False
        self._pos[i] = v[0]
        self._rot[i] = v[1]
        self._present[i] = True
        return True

    def _root(self, args) -> bool:
        v = self._pose_values(args, "/VMC/Ext/Root/Pos")
        if v is None:
            return False
        self._root_pos, self._root_rot = v
        return True


# ---------------------------------------------------------------------------------------
# Encoding (hand-written templates, see the module docstring)

def _osc_string(s: str) -> bytes:
    b = s.encode("utf-8") + b"\0"
    return b + b"\0" * (-len(b) % 4)


class _Template:
    """A bundle (or a message) of fixed layout whose float arguments are rewritten per packet."""

    def __init__(self, messages: list[tuple[str, str, list]], *, bundle: bool = True):
        # messages: (address, typetags without ',', args); float args given as None are slots
        parts, offsets, pos = [], [], 0
        if bundle:
            head = b"#bundle\0" + struct.pack(">Q", 1)  # timetag 1 = immediately
            parts.append(head)
            pos = len(head)
        for addr, tags, args in messages:
            body = bytearray(_osc_string(addr) + _osc_string("," + tags))
            slots = []
            for tag, a in zip(tags, args):
                if tag == "s":
                    body += _osc_string(a)
                elif tag == "i":
                    body += struct.pack(">i", int(a))
                elif tag == "f":
                    if a is None:
                        slots.append(len(body))
                        body += b"\0\0\0\0"
                    else:
                        body += struct.pack(">f", float(a))
                else:
                    raise ValueError(f"unsupported OSC tag {tag!r}")
            if bundle:
                parts.append(struct.pack(">i", len(body)))
                pos += 4
            offsets.extend(pos + s for s in slots)
            parts.append(bytes(body))
            pos += len(body)
        self.template = b"".join(parts)
        self.n_floats = len(offsets)
        base = np.asarray(offsets, dtype=np.intp)
        self._byte_index = (base[:, None] + np.arange(4)[None, :]).ravel()
        self._buf = np.frombuffer(bytearray(self.template), dtype=np.uint8)

    def fill(self, values: np.ndarray) -> bytes:
        """The packet with `values` [shape=(n_floats,)] written into the float slots."""
        be = np.ascontiguousarray(values, dtype=">f4")
        self._buf[self._byte_index] = be.view(np.uint8)
        return self._buf.tobytes()


class BlendEncoder:
    """`/VMC/Ext/Blend/Val` (s name, f value) per blend shape, then `/VMC/Ext/Blend/Apply`, and
    `/VMC/Ext/T` (f, the time of the pose the face was computed from), in one bundle."""

    def __init__(self, names: list[str] | tuple[str, ...]):
        self.names = tuple(names)
        msgs = [("/VMC/Ext/Blend/Val", "sf", [n, None]) for n in self.names]
        msgs.append(("/VMC/Ext/Blend/Apply", "", []))
        msgs.append(("/VMC/Ext/T", "f", [None]))
        self._t = _Template(msgs)
        self._vals = np.zeros(len(self.names) + 1)

    def encode(self, weights: np.ndarray, t_s: float) -> bytes:
        """weights [shape=(K,)], 0..1 (clipped); t_s seconds."""
        v = self._vals
        np.clip(weights, 0.0, 1.0, out=v[:-1])
        v[-1] = t_s
        return self._t.fill(v)


class BoneEncoder:
    """One VMC frame: `/VMC/Ext/Root/Pos`, `/VMC/Ext/Bone/Pos` per bone (Unity names, Unity
    left-handed space), `/VMC/Ext/OK` (i 1), `/VMC/Ext/T` (f time), in one bundle."""

    def __init__(self, bone_names: list[str] | tuple[str, ...]):
        self.bone_names = tuple(bone_names)
        msgs = [("/VMC/Ext/Root/Pos", "sfffffff", ["root"] + [None] * 7)]
        msgs += [("/VMC/Ext/Bone/Pos", "sfffffff", [b] + [None] * 7) for b in self.bone_names]
        msgs.append(("/VMC/Ext/OK", "i", [1]))
        msgs.append(("/VMC/Ext/T", "f", [None]))
        self._t = _Template(msgs)
        self._vals = np.zeros(self._t.n_floats)

    def encode(self, root_position_m, root_rotation_xyzw, local_positions_m, local_rotations_xyzw,
               t_s: float, *, winded_space: bool = True) -> bytes:
        """Positions [shape=(B,3)] m and quaternions [shape=(B,4)] per bone; root (3,), (4,).
        With winded_space (default) the values are converted to Unity's left-handed space."""
        p = np.vstack([np.reshape(root_position_m, (1, 3)), local_positions_m])
        q = np.vstack([np.reshape(root_rotation_xyzw, (1, 4)), local_rotations_xyzw])
        if winded_space:
            p = winded_to_unity_positions(p)
            q = winded_to_unity_quaternions(q)
        v = self._vals
        v[:-1] = np.hstack([p, q]).ravel()
        v[-1] = t_s
        return self._t.fill(v)


class ParamEncoder:
    """OSC avatar parameters for VRChat-style receivers: one `/avatar/parameters/<name>` (f)
    message per value, each its own datagram (receivers differ in bundle support)."""

    def __init__(self, names: list[str] | tuple[str, ...]):
        self.names = tuple(names)
        self._t = [_Template([(f"/avatar/parameters/{n}", "f", [None])], bundle=False) for n in self.names]

    def encode(self, values: np.ndarray) -> list[bytes]:
        return [t.fill(np.asarray([v])) for t, v in zip(self._t, values)]
