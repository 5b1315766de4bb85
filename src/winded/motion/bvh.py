"""BVH reader: hierarchy, channels, motion block -> `Motion` (metres, world Y up).

Written by hand because no well-kept library reads BVH both correctly and fast: `bvhio`
(the PyPI peer) builds Python objects per joint per frame (0.5 s to parse the largest shared
clip, 6 s for its hierarchy; bench/mechanics.py), and the `bvh` package is pure Python too.
Here the header (a few hundred lines) is read line by line and the motion block by a vectorized
bulk number reader (`winded.motion.numtext`, float()'s values in a few numpy passes); only when
that fails, or the shape is not Frames x channels, are the rows re-read with vectorized token
counts per line to name the offending line.

Conventions (docs/motion.md):
- Rotation channels are applied in the order listed, intrinsically: "Zrotation Yrotation
  Xrotation" means R = Rz @ Ry @ Rx (scipy "ZYX", upper case = intrinsic), degrees.
- Position channels: a joint's local translation is its OFFSET with the position channels
  either replacing it (channels hold absolute local positions, as in the Biovision spec,
  bvhio and Blender) or added to it (the iClone / Character Creator exports, whose root
  OFFSET is the hip height and whose channels hover around 0).  Decided per joint from the
  data: on the axis where |OFFSET| is largest, channels whose median is nearer to the OFFSET
  than to 0 are absolute.  `Motion.info["position_channels"]` records the decision.
- End Sites become joints named "<parent>_End" with `is_end_site` True.
- World Y is up (the BVH convention); a rig that is Z-up inside (the RL_BoneRoot rigs of
  Character Creator) carries its -90 degree X rotation in the root channels and comes out
  Y-up from forward kinematics.

Size: one module because the hierarchy parser, the motion-block reader and their error
diagnosis share the header's byte offsets and line numbering (every error names its line), and
`load_bvh`'s unit, frame-rate and T-pose decisions are the reader's own contract.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from winded import dsp  # np.median / np.percentile import numpy.ma (0.1-0.4 s)
from winded.errors import InputError
from winded.motion.fk import forward_kinematics_joint_major
from winded.motion.numtext import read_rows
from winded.motion.types import Motion, Skeleton
from winded.motion.arrays import _check_fps, _check_skip_type, world_motion
from winded.motion.units import parse_unit

_CHANNELS = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_CHANNEL_LOOKUP = {c.lower(): c for c in _CHANNELS}
_BRACES = re.compile(r"([{}])")
# the MOTION line, any case, any blanks around it (Blender and 3ds Max write "MOTION", some
# hand-made and converted files "Motion")
_MOTION_RE = re.compile(rb"^[ \t]*MOTION[ \t]*\r?$", re.M | re.I)
_MOTION_LINE = re.compile(rb"[ \t]*MOTION[ \t]*\r?", re.I)


def _find_motion(data: bytes) -> tuple[int, int] | None:
    """(start, end) of the first line that is 'MOTION' (any case, blanks around): what
    `_MOTION_RE.search` finds, at a tenth of its cost (the regex tries every byte of the
    header: 1.3 ms on 001_01's; here: 'motion' found in the lower-cased text, its line checked)."""
    step = 1 << 16
    for at in range(0, len(data), step):
        low = data[at:at + step + 5].lower()  # an occurrence starting in this piece is whole
        i = low.find(b"motion")
        while 0 <= i < step:
            j = at + i
            start = data.rfind(b"\n", 0, j) + 1
            end = data.find(b"\n", j)
            end = len(data) if end < 0 else end
            if _MOTION_LINE.fullmatch(data, start, end):
                return start, end
            i = low.find(b"motion", i + 1)
    return None


class _Header:
    """What the HIERARCHY section declares."""

    def __init__(self):
        self.names: list[str] = []
        self.parents: list[int] = []
        self.offsets: list[tuple[float, float, float]] = []
        self.is_end: list[bool] = []
        self.channels: list[list[str]] = []  # per joint, canonical channel names
        self.offset_seen: list[bool] = []
        self.decl_line: list[int] = []


def _num(tok: str) -> float:
    return float(tok)


def _header_pieces(text: str):
    """(line number, statement) pairs; braces are statements of their own wherever they stand
    ("JOINT Knee {", "{ OFFSET 0 1 0 }" are both seen in the wild)."""
    # split on "\n" only (not str.splitlines, which also breaks at \x0b, \x0c, \x1c-\x1e, \x85,
    # U+2028): line numbers must agree with the motion block's, counted in "\n" bytes
    for lineno, raw in enumerate(text.split("\n"), start=1):
        if "{" in raw or "}" in raw:
            for piece in _BRACES.split(raw):
                piece = piece.strip()
                if piece:
                    yield lineno, piece
        else:
            piece = raw.strip()
            if piece:
                yield lineno, piece


def _parse_hierarchy(text: str, path: str) -> _Header:
    """Parse the HIERARCHY section (text before the MOTION line).  Line numbers are 1-based."""
    h = _Header()
    stack: list[int] = []      # open joints
    pending: int | None = None  # declared, waiting for "{"
    seen_hierarchy = False
    end_counts: dict[int, int] = {}
    for lineno, line in _header_pieces(text):
        # keyword and the rest, split at any run of whitespace: "ROOT\tHips", "End   Site"
        word, *more = line.split(None, 1)
        rest = more[0].strip() if more else ""
        if not seen_hierarchy:
            if word.upper() != "HIERARCHY" or rest:
                raise InputError(f"{path}:{lineno}: file starts with {line[:40]!r}; expected 'HIERARCHY' "
                                 "(is this a BVH file?)")
            seen_hierarchy = True
            continue
        kw = word.upper()
        if kw in ("ROOT", "JOINT") or (kw == "END" and rest.upper() == "SITE"):
            if pending is not None:
                raise InputError(f"{path}:{lineno}: {word} before the '{{' of the joint declared on "
                                 f"line {h.decl_line[pending]}; expected '{{'")
            if kw == "ROOT":
                if stack:
                    raise InputError(f"{path}:{lineno}: ROOT inside joint {h.names[stack[-1]]!r}; "
                                     "expected JOINT or End Site")
                parent = -1
            else:
                if not stack:
                    raise InputError(f"{path}:{lineno}: {word} outside any joint; expected ROOT")
                parent = stack[-1]
                if h.is_end[parent]:
                    raise InputError(f"{path}:{lineno}: {word} inside an End Site; expected '}}'")
            if kw == "END":
                k = end_counts.get(parent, 0)
                end_counts[parent] = k + 1
                name = f"{h.names[parent]}_End" + (str(k) if k else "")
                is_end = True
            else:
                name = rest
                if not name:
                    raise InputError(f"{path}:{lineno}: {word} without a name; expected '{word} <name>'")
                is_end = False
            h.names.append(name)
            h.parents.append(parent)
            h.offsets.append((0.0, 0.0, 0.0))
            h.is_end.append(is_end)
            h.channels.append([])
            h.offset_seen.append(False)
            h.decl_line.append(lineno)
            pending = len(h.names) - 1
        elif line == "{":
            if pending is None:
                raise InputError(f"{path}:{lineno}: '{{' without a ROOT, JOINT or End Site before it")
            stack.append(pending)
            pending = None
        elif line == "}":
            if pending is not None:
                raise InputError(f"{path}:{lineno}: '}}' before the '{{' of {h.names[pending]!r}; expected '{{'")
            if not stack:
                raise InputError(f"{path}:{lineno}: '}}' without a matching '{{'")
            j = stack.pop()
            if not h.offset_seen[j]:
                raise InputError(f"{path}:{lineno}: joint {h.names[j]!r} (line {h.decl_line[j]}) has no OFFSET; "
                                 "expected 'OFFSET x y z'")
        elif kw == "OFFSET":
            if not stack or pending is not None:
                raise InputError(f"{path}:{lineno}: OFFSET outside a joint's braces; expected it after '{{'")
            parts = rest.split()
            try:
                vals = tuple(_num(p) for p in parts)
            except ValueError:
                vals = ()
            if len(parts) != 3 or len(vals) != 3 or not all(math.isfinite(v) for v in vals):
                raise InputError(f"{path}:{lineno}: OFFSET {rest!r}; expected three finite numbers 'OFFSET x y z'")
            j = stack[-1]
            h.offsets[j] = vals
            h.offset_seen[j] = True
        elif kw == "CHANNELS":
            if not stack or pending is not None:
                raise InputError(f"{path}:{lineno}: CHANNELS outside a joint's braces; expected it after '{{'")
            j = stack[-1]
            parts = rest.split()
            if h.is_end[j]:
                raise InputError(f"{path}:{lineno}: CHANNELS in an End Site; expected only OFFSET")
            if not parts or not parts[0].isdigit():
                raise InputError(f"{path}:{lineno}: CHANNELS {rest!r}; expected 'CHANNELS <count> <names...>'")
            n = int(parts[0])
            names = parts[1:]
            if len(names) != n:
                raise InputError(f"{path}:{lineno}: CHANNELS declares {n} channels but lists {len(names)}; "
                                 f"expected {n} names")
            canon = []
            for c in names:
                cc = _CHANNEL_LOOKUP.get(c.lower())
                if cc is None:
                    raise InputError(f"{path}:{lineno}: unknown channel {c!r}; expected one of {', '.join(_CHANNELS)}")
                canon.append(cc)
            if len(set(canon)) != len(canon):
                raise InputError(f"{path}:{lineno}: CHANNELS {rest!r} repeats a channel; expected each at most once")
            if h.channels[j]:
                raise InputError(f"{path}:{lineno}: second CHANNELS line for {h.names[j]!r}; expected one per joint")
            h.channels[j] = canon
        elif kw == "HIERARCHY":
            raise InputError(f"{path}:{lineno}: second HIERARCHY; expected one per file")
        else:
            raise InputError(f"{path}:{lineno}: unexpected {line[:40]!r}; expected ROOT, JOINT, End Site, "
                             "OFFSET, CHANNELS, '{', '}' or MOTION")
    last = text.count("\n") + 1
    if not seen_hierarchy:
        raise InputError(f"{path}:1: no HIERARCHY section; expected a BVH file starting with 'HIERARCHY'")
    if pending is not None:
        raise InputError(f"{path}:{last}: joint {h.names[pending]!r} has no '{{'; expected '{{'")
    if stack:
        raise InputError(f"{path}:{last}: hierarchy ends with joint {h.names[stack[-1]]!r} (line "
                         f"{h.decl_line[stack[-1]]}) still open; expected {len(stack)} more '}}' before MOTION")
    if not h.names:
        raise InputError(f"{path}:{last}: no joints in HIERARCHY; expected 'ROOT <name>'")
    if not any(h.channels):
        raise InputError(f"{path}:{last}: no joint has CHANNELS; expected at least one 'CHANNELS' line")
    return h


def _line_of(data: bytes, pos: int) -> int:
    return data.count(b"\n", 0, pos) + 1


def _header_value(data: bytes, pos: int, key: str, path: str) -> tuple[str, int, int]:
    """Next non-empty line at `pos` must be 'key: value'. Returns (value, its line, position after)."""
    n = len(data)
    while True:
        end = data.find(b"\n", pos)
        end = n if end < 0 else end
        line = data[pos:end].decode("utf-8", "replace").strip()
        if line or end >= n:
            break
        pos = end + 1
    lineno = _line_of(data, pos)
    k, sep, v = line.partition(":")
    if not sep or " ".join(k.split()).lower() != key.lower():  # "Frame\tTime:", "frame time:"
        what = repr(line[:40]) if line else "end of file"
        raise InputError(f"{path}:{lineno}: {what}; expected '{key}: <value>'")
    return v.strip(), lineno, min(end + 1, n)


def _token_lines(block: bytes) -> tuple[np.ndarray, np.ndarray]:
    """Per line of `block`: number of whitespace-separated tokens.

    returns (counts [shape=(L,)], token_line [shape=(T,)]) with L lines and T tokens.
    Vectorized over bytes: a token starts where a byte > 32 follows a byte <= 32.
    """
    buf = np.frombuffer(block, dtype=np.uint8)
    if buf.size == 0:
        return np.zeros(1, np.int64), np.zeros(0, np.int64)
    nonws = buf > 32
    starts = np.flatnonzero(nonws[1:] > nonws[:-1]) + 1
    if nonws[0]:
        starts = np.concatenate(([0], starts))
    newlines = np.flatnonzero(buf == 10)
    token_line = np.searchsorted(newlines, starts)
    counts = np.bincount(token_line, minlength=newlines.size + 1)
    return counts, token_line


def _first_bad_token(block: bytes, row_lines: np.ndarray) -> tuple[int, str]:
    """(line index within block, token) of the first non-numeric token.  Error path only."""
    lines = block.split(b"\n")
    for li in row_lines:
        for tok in lines[li].split():
            try:
                float(tok)
            except ValueError:
                return int(li), tok.decode("utf-8", "replace")
    return int(row_lines[-1]), ""


def _diagnose_rows(block: bytes, n_frames: int, n_ch: int, first_line: int, frames_line: int,
                   path: str) -> None:
    """Find what is wrong with the motion rows and raise InputError naming the line (error path)."""
    counts, _ = _token_lines(block)
    row_lines = np.flatnonzero(counts)  # line index (in block) of each non-empty line
    row_counts = counts[row_lines]
    n_rows = row_lines.size
    bad = np.flatnonzero(row_counts[:n_frames] != n_ch)
    if bad.size:
        r = int(bad[0])
        what = "truncated row" if r == n_rows - 1 and row_counts[r] < n_ch else "row"
        raise InputError(f"{path}:{first_line + row_lines[r]}: {what} of frame {r + 1} has {row_counts[r]} values; "
                         f"expected {n_ch} (the total of the CHANNELS lines)")
    if n_rows < n_frames:
        last = first_line + (int(row_lines[-1]) + 1 if n_rows else 0)
        raise InputError(f"{path}:{last}: motion ends after {n_rows} of {n_frames} frames (truncated file?); "
                         f"expected {n_frames} rows as declared on line {frames_line}")
    if n_rows > n_frames:
        raise InputError(f"{path}:{first_line + row_lines[n_frames]}: frame row {n_frames + 1} beyond the "
                         f"{n_frames} frames declared on line {frames_line}; expected Frames: to match the rows")
    li, tok = _first_bad_token(block, row_lines)
    raise InputError(f"{path}:{first_line + li}: non-numeric value {tok!r}; expected numbers only in the "
                     "motion rows")


def _channel_label(h: _Header, col: int) -> str:
    k = 0
    for j, chans in enumerate(h.channels):
        if col < k + len(chans):
            return f"{h.names[j]} {chans[col - k]}"
        k += len(chans)
    return f"column {col + 1}"


def _read_motion(data: bytes, pos: int, h: _Header, path: str):
    """Parse 'Frames:', 'Frame Time:' and the rows.  Returns (values (F, C), frame_time_s)."""
    frames_txt, frames_line, pos = _header_value(data, pos, "Frames", path)
    try:
        n_frames = int(frames_txt)
    except ValueError:
        raise InputError(f"{path}:{frames_line}: Frames: {frames_txt!r}; expected a whole number of frames") from None
    if n_frames <= 0:
        raise InputError(f"{path}:{frames_line}: Frames: {n_frames} (zero frames); expected at least 1 frame")
    ft_txt, ft_line, pos = _header_value(data, pos, "Frame Time", path)
    try:
        frame_time = float(ft_txt)
    except ValueError:
        frame_time = float("nan")
    if not (math.isfinite(frame_time) and 1e-5 <= frame_time <= 10.0):
        raise InputError(f"{path}:{ft_line}: Frame Time: {ft_txt!r}; expected seconds per frame between "
                         "1e-05 and 10 (e.g. 0.0083333 for 120 fps)")
    n_ch = sum(len(c) for c in h.channels)
    first_line = ft_line + 1

    # one vectorized pass over the whole block (motion/numtext.py): float()'s values, None when
    # anything is unexpected, which is then re-diagnosed below, line by line
    values = read_rows(data, pos, n_frames, n_ch)
    if values is None:
        block = data[pos:]
        _diagnose_rows(block, n_frames, n_ch, first_line, frames_line, path)
        raise InputError(f"{path}:{first_line}: motion rows could not be read as {n_frames} x {n_ch} numbers; "
                         "expected one row of numbers per frame")  # not reached: _diagnose_rows raises
    finite = np.isfinite(values)
    if not finite.all():
        r, c = np.argwhere(~finite)[0]
        counts, _ = _token_lines(data[pos:])
        row_lines = np.flatnonzero(counts)
        raise InputError(f"{path}:{first_line + row_lines[r]}: value {float(values[r, c])!r} in frame {r + 1} "
                         f"({_channel_label(h, int(c))}); expected finite numbers")
    return values, frame_time


_BLOCK_FRAMES = 256  # frames per block: keeps temporaries small enough to be reused


def _euler_to_quat_jm(order: tuple[int, ...], angles_deg: np.ndarray) -> np.ndarray:
    """`_euler_block` over blocks of frames, into one (Jg, 4, F) array.

    Blocks of 256 frames keep every temporary near 0.5 MB: the allocator then reuses their
    memory from block to block, where whole-clip temporaries of several MB were handed back to
    the system after each use and cost a page fault per 4 kB on the next (3,000 faults and
    40 % of the time of this step on the largest shared clip).
    """
    n_j, k, n_f = angles_deg.shape
    q = np.empty((n_j, 4, n_f))
    for f0 in range(0, n_f, _BLOCK_FRAMES):
        _euler_block(order, angles_deg[:, :, f0:f0 + _BLOCK_FRAMES], q[:, :, f0:f0 + _BLOCK_FRAMES])
    return q


def _euler_block(order: tuple[int, ...], angles_deg: np.ndarray, q: np.ndarray) -> None:
    """Intrinsic Euler angles -> quaternions, joint-major, for joints sharing one axis order.

    order : tuple[int]  axis index (0 x, 1 y, 2 z) of each rotation channel, in file order
    angles_deg : np.ndarray [shape=(Jg, k, F)] degrees
    q : np.ndarray [shape=(Jg, 4, F)] written: (x, y, z, w); q = q_1 q_2 ... q_k (R = R_1 R_2 ... R_k)

    By hand rather than `Rotation.from_euler`, which took 240 ms for the 138,000 rotations
    of the largest shared clip: each factor is an axis quaternion (cos, sin on one axis), so
    every product only touches the terms that are not zero.  Checked against scipy for all
    six orders in tests/test_bvh.py.
    """
    half = np.radians(angles_deg)
    half *= 0.5
    wide = np.flatnonzero((half > 0.5 * np.pi) | (half < -0.5 * np.pi))  # |angle| > 180 deg
    half_wide = half.flat[wide]
    s = np.sin(half)
    # cos from sin: (1 - s)(1 + s) keeps full relative precision except within ~1e-6 rad of
    # 180 degrees, where the error is still below 3e-8 rad; 1.6x cheaper than np.cos here.
    c = np.subtract(1.0, s)
    c *= np.add(1.0, s, out=half)
    np.maximum(c, 0.0, out=c)
    np.sqrt(c, out=c)
    if wide.size:  # there cos may be negative
        c.flat[wide] = np.cos(half_wide)
    n_j, k, n_f = angles_deg.shape
    a0 = order[0]
    if k == 1:
        q[:, :3] = 0.0
        q[:, 3] = c[:, 0]
        q[:, a0] = s[:, 0]
        return
    # first product written out: (c0 + s0 e_a)(c1 + s1 e_b) = c0 c1 + s0 c1 e_a + c0 s1 e_b
    # + s0 s1 e_a x e_b, and e_a x e_b = +-e_c (+ when a, b, c are in cyclic order)
    a1 = order[1]
    a2 = 3 - a0 - a1
    s0, c0, s1, c1 = s[:, 0], c[:, 0], s[:, 1], c[:, 1]
    np.multiply(c0, c1, out=q[:, 3])
    np.multiply(s0, c1, out=q[:, a0])
    np.multiply(c0, s1, out=q[:, a1])
    np.multiply(s0, s1, out=q[:, a2])
    if (a1 - a0) % 3 != 1:
        np.negative(q[:, a2], out=q[:, a2])
    t1, t2 = np.empty((n_j, n_f)), np.empty((n_j, n_f))
    for i in range(2, k):
        # (v, w) * (s e_d, c) = (c v + w s e_d + s v x e_d,  w c - s v_d): two plane rotations,
        # (w, v_d) -> (w c - v_d s, v_d c + w s) and (v_f, v_e) -> (v_f c - v_e s, v_e c + v_f s)
        # where e, f follow d cyclically (v x e_d = +v_f on axis e, -v_e on axis f).
        d = order[i]
        e, f = (d + 1) % 3, (d + 2) % 3
        si, ci = s[:, i], c[:, i]
        for x, y in ((q[:, 3], q[:, d]), (q[:, f], q[:, e])):
            np.multiply(y, si, out=t1)
            np.multiply(x, si, out=t2)
            x *= ci
            x -= t1
            y *= ci
            y += t2


def _local_transforms(h: _Header, values: np.ndarray):
    """Channel values (F, C) -> joint-major local translations (J, 3, F) in file units,
    rotations (J, 4, F), which joints never rotate (J,), and the position-channel decisions."""
    n_frames = values.shape[0]
    n_j = len(h.names)
    offsets = np.asarray(h.offsets, dtype=np.float64)
    cols_major = np.ascontiguousarray(values.T)  # (C, F)
    trans = np.empty((n_j, 3, n_frames))
    trans[:] = offsets[:, :, None]
    rot = np.zeros((n_j, 4, n_frames))
    rot[:, 3] = 1.0
    no_rotation = np.ones(n_j, dtype=bool)
    groups: dict[tuple[int, ...], tuple[list[int], list[list[int]]]] = {}  # by axis order
    decisions: dict[str, str] = {}
    col = 0
    for j, chans in enumerate(h.channels):
        pos_cols = {}
        raxes, rcols = [], []
        for c in chans:
            if c.endswith("position"):
                pos_cols["XYZ".index(c[0])] = col
            else:
                raxes.append("XYZ".index(c[0]))
                rcols.append(col)
            col += 1
        if pos_cols:
            axes = sorted(pos_cols)
            ch = cols_major[[pos_cols[a] for a in axes]]  # (n, F)
            off = offsets[j, axes]
            k = int(np.argmax(np.abs(off)))
            med = float(dsp.median(ch[k]))
            absolute = abs(off[k]) < 1e-9 or abs(med - off[k]) < abs(med)
            if absolute:
                trans[j, axes] = ch
            else:
                trans[j, axes] += ch
            decisions[h.names[j]] = "absolute" if absolute else "offset+channels"
        if rcols:
            g = groups.setdefault(tuple(raxes), ([], []))
            g[0].append(j)
            g[1].append(rcols)
            no_rotation[j] = False
    # Channels that never change (Character Creator helper bones: ~1/4 of its columns) are
    # converted once and broadcast; all-zero ones are the identity and skipped by FK too.
    constant_col = np.all(cols_major == cols_major[:, :1], axis=1)
    zero_col = constant_col & (cols_major[:, 0] == 0.0)
    for order, (joints, cols) in groups.items():
        joints, cols = np.asarray(joints), np.asarray(cols)
        const = constant_col[cols].all(axis=1)
        no_rotation[joints[zero_col[cols].all(axis=1)]] = True
        var = ~const
        if var.any():
            rot[joints[var]] = _euler_to_quat_jm(order, cols_major[cols[var]])
        if const.any():
            rot[joints[const]] = _euler_to_quat_jm(order, cols_major[cols[const]][:, :, :1])
    return trans, rot, no_rotation, decisions


@dataclass(frozen=True)
class BvhData:
    """A parsed BVH file in its own units, before forward kinematics.

    skeleton : Skeleton                     offsets in file units
    channels : tuple[tuple[str, ...]]       per joint, e.g. ("Xposition", ..., "Zrotation")
    values : np.ndarray [shape=(F, C)]      the motion rows as read (degrees, file units)
    frame_time_s : float                    the header's Frame Time
    local_translations : np.ndarray [shape=(J, 3, F)]  joint-major, file units
    local_rotations_xyzw : np.ndarray [shape=(J, 4, F)]  joint-major
    no_rotation : np.ndarray[bool] [shape=(J,)]  joints whose local rotation is always identity
    position_channels : dict[str, str]      per joint with position channels: "absolute" or
                                            "offset+channels" (module docstring)
    """

    path: str
    skeleton: Skeleton
    channels: tuple
    values: np.ndarray
    frame_time_s: float
    local_translations: np.ndarray
    local_rotations_xyzw: np.ndarray
    no_rotation: np.ndarray
    position_channels: dict

    def world(self, *, contiguous: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Forward kinematics: (positions (F, J, 3) file units, rotations (F, J, 4)).

        contiguous=False returns (F, J, k) views of the joint-major result (each joint
        coordinate's frames contiguous) instead of C-ordered copies: same values, no copy.
        """
        pos, rot = forward_kinematics_joint_major(self.skeleton.parents, self.local_translations,
                                                  self.local_rotations_xyzw, self.no_rotation)
        pos, rot = pos.transpose(2, 0, 1), rot.transpose(2, 0, 1)
        if contiguous:
            return pos.copy(), rot.copy()
        return pos, rot


def parse_bvh(path) -> BvhData:
    """Read and validate a BVH file, and turn its channels into local joint transforms.

    Raises InputError ("FILE:LINE: what; expected ...") for malformed files.
    """
    p = Path(path)
    spath = str(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise InputError(f"{spath}: cannot read ({e.strerror or e}); expected a readable BVH file") from None
    if b"\r" in data and data.count(b"\r") != data.count(b"\r\n"):
        # CR-only line ends (classic Mac OS, some exporters), alone or mixed with others: one
        # "\n" per line end, so every line number below stays that of the file's own lines
        data = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    m = _find_motion(data)
    if m is None:
        last = data.count(b"\n") + 1
        head = data[:200].lstrip(b"\xef\xbb\xbf \t\r\n")
        if not head.upper().startswith(b"HIERARCHY"):
            raise InputError(f"{spath}:1: no HIERARCHY section; expected a BVH file starting with 'HIERARCHY'")
        raise InputError(f"{spath}:{last}: no MOTION section; expected 'MOTION' after the hierarchy")
    header_text = data[:m[0]].decode("utf-8", "replace").lstrip("\ufeff")  # byte-order mark
    h = _parse_hierarchy(header_text, spath)
    values, frame_time = _read_motion(data, m[1] + 1, h, spath)
    trans, lrot, no_rotation, decisions = _local_transforms(h, values)
    skeleton = Skeleton(
        names=tuple(h.names),
        parents=np.asarray(h.parents, dtype=np.int64),
        offsets_m=np.asarray(h.offsets, dtype=np.float64),
        is_end_site=np.asarray(h.is_end, dtype=bool),
    )
    return BvhData(path=spath, skeleton=skeleton, channels=tuple(tuple(c) for c in h.channels), values=values,
                   frame_time_s=frame_time, local_translations=trans, local_rotations_xyzw=lrot,
                   no_rotation=no_rotation, position_channels=decisions)


def load_bvh(path, *, unit=None, fps=None, skip_frames=None) -> Motion:
    """Read a BVH file into a `Motion` (metres, world Y up, scalar-last quaternions).

    path : str | Path
    unit : None (detect from the standing height), a name ("cmu", "cm", "m", "inch", "mm")
           or metres per file unit (float)
    fps : None (from the header's Frame Time) or frames per second > 0 overriding it
    skip_frames : None, an int >= 0 of leading frames to drop, or "auto" (drop a converter's
           prepended T-pose where it can be detected; see `winded.motion.arrays.detect_tpose_frames`)

    The arrays are (F, J, 3) and (F, J, 4) views of joint-major memory (frames contiguous for
    each joint coordinate); `np.ascontiguousarray` gives C order if a consumer needs it.
    Motion.info: format, unit, metres_per_unit, unit_source ("detected"/"override"), fps,
    fps_source ("header"/"override"), frame_time_header_s, skipped_frames,
    skipped_frames_source ("none"/"override"/"auto"), standing_height_m,
    standing_height_method ("bones"/"extent", see humanoid.estimate_standing_height),
    position_channels, n_channels, frames_in_file.
    Raises InputError ("FILE:LINE: what; expected ...") for malformed files, ParameterError
    for bad options (checked before the file is read).
    """
    override = None if unit is None else parse_unit(unit)
    fps_v = None if fps is None else _check_fps(fps)
    _check_skip_type(skip_frames)
    spath = str(path)
    bvh = parse_bvh(path)
    frame_time, values, skeleton_units = bvh.frame_time_s, bvh.values, bvh.skeleton
    if fps_v is not None:
        dt_s, fps_source = 1.0 / fps_v, "override"
    else:
        dt_s, fps_source = frame_time, "header"
    # (F, J, k) views of joint-major memory: each coordinate's time series is contiguous,
    # which suits filtering along time, and skipping the copy saves 10 % of load_bvh.
    pos, wrot = bvh.world(contiguous=False)
    info = {"format": "bvh", "fps": 1.0 / dt_s, "fps_source": fps_source, "frame_time_header_s": frame_time,
            "position_channels": bvh.position_channels, "n_channels": int(values.shape[1]),
            "frames_in_file": int(values.shape[0])}
    stated = "the header's Frame Time" if fps_source == "header" else "the frame time of --fps"
    return world_motion(skeleton_units, pos, wrot, dt_s, unit=override, skip_frames=skip_frames, source=spath,
                        info=info, stated=stated)


