"""Live Link Face CSV: the take format of Epic's Live Link Face app, which Unreal (LiveLinkFace
importer) and Blender add-ons read.

Layout (DESIGN.md section 5)::

    Timecode,BlendShapeCount,EyeBlinkLeft,...,TongueOut,HeadYaw,HeadPitch,HeadRoll,
    LeftEyeYaw,LeftEyePitch,LeftEyeRoll,RightEyeYaw,RightEyePitch,RightEyeRoll
    00:00:00:00.000,61,0.000000,...

* Columns after BlendShapeCount are the app's (CSV_COLUMNS): the 52 ARKit shapes in PascalCase
  in Unreal's ``EARFaceBlendShape`` order except ``JawRight,JawLeft`` and ``MouthRight,MouthLeft``
  (the app's CSV swaps those two pairs against its packets), then the head and eye rotations.
  Offline, the head and eye rotations are written as 0.
* Rows at exactly 60 (or 30) fps, the app's rates, whatever the session's rate: Unreal's
  importer infers 30 or 60 from the timecodes, and a 120 fps take would be misread.
* ``Timecode`` is ``HH:MM:SS:FF.fff``: FF is the frame inside the second at the take's frame
  rate and ``.fff`` the sub-frame fraction (000 for winded's rows: every row is a whole frame).
* ``BlendShapeCount`` is 61 (52 shapes + 9 rotations), as the app writes it.
* Weights 0..1 with 6 decimals.

winded's reader parses by header name (any ARKit spelling); the app's order also serves readers
that go by position (Blender add-ons).  Written by hand on
numpy: the layout is a fixed CSV and no library writes it.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from winded.errors import InputError, ParameterError
from winded.export.atomic import atomic_write_text

BLEND_SHAPE_COUNT = 61
ROTATION_NAMES = ("HeadYaw", "HeadPitch", "HeadRoll", "LeftEyeYaw", "LeftEyePitch", "LeftEyeRoll",
                  "RightEyeYaw", "RightEyePitch", "RightEyeRoll")
# The app's 61 values in Unreal's EARFaceBlendShape enum order (AugmentedReality module,
# ARTypes.h; indices 0-60): the order of the app's UDP packets, which Unreal's remote listener
# reads index by index (AppleARKitLiveLinkSource.cpp, FAppleARKitLiveLinkRemoteListener::Tick),
# and of PyPI's pylivelinkface (FaceBlendShape).  The one table both the packet code
# (winded.live.livelink) and the CSV writer below use.
LIVELINK_NAMES = (
    "EyeBlinkLeft", "EyeLookDownLeft", "EyeLookInLeft", "EyeLookOutLeft", "EyeLookUpLeft",
    "EyeSquintLeft", "EyeWideLeft", "EyeBlinkRight", "EyeLookDownRight", "EyeLookInRight",
    "EyeLookOutRight", "EyeLookUpRight", "EyeSquintRight", "EyeWideRight", "JawForward", "JawLeft",
    "JawRight", "JawOpen", "MouthClose", "MouthFunnel", "MouthPucker", "MouthLeft", "MouthRight",
    "MouthSmileLeft", "MouthSmileRight", "MouthFrownLeft", "MouthFrownRight", "MouthDimpleLeft",
    "MouthDimpleRight", "MouthStretchLeft", "MouthStretchRight", "MouthRollLower", "MouthRollUpper",
    "MouthShrugLower", "MouthShrugUpper", "MouthPressLeft", "MouthPressRight", "MouthLowerDownLeft",
    "MouthLowerDownRight", "MouthUpperUpLeft", "MouthUpperUpRight", "BrowDownLeft", "BrowDownRight",
    "BrowInnerUp", "BrowOuterUpLeft", "BrowOuterUpRight", "CheekPuff", "CheekSquintLeft",
    "CheekSquintRight", "NoseSneerLeft", "NoseSneerRight", "TongueOut",
) + ROTATION_NAMES
# The app's CSV takes differ from its packets in two places: "...,JawForward,JawRight,JawLeft,
# JawOpen,...,MouthPucker,MouthRight,MouthLeft,..." (the header of real Live Link Face takes, as
# the Blender importers that read them by position hard-code it, e.g. nmfisher's
# blender_livelinkface LIVE_LINK_FACE_HEADER).  Readers by position need exactly that order.
_CSV_SWAPS = (("JawLeft", "JawRight"), ("MouthLeft", "MouthRight"))


def _csv_columns() -> tuple:
    cols = list(LIVELINK_NAMES)
    for a, b in _CSV_SWAPS:
        i, j = cols.index(a), cols.index(b)
        cols[i], cols[j] = cols[j], cols[i]
    return tuple(cols)


CSV_COLUMNS = _csv_columns()
"""The 61 value columns of the app's CSV, after Timecode and BlendShapeCount."""
LIVELINK_ORDER = CSV_COLUMNS[:52]
"""The 52 blend-shape columns of the app's CSV (PascalCase ARKit names)."""
CSV_FPS = (30, 60)
"""The app records at 30 or 60 fps, and Unreal's LiveLinkFaceImporter infers one of these two
from the timecodes (InferFrameRate: 60 when any frame field exceeds 30, else 30)."""
_TIMECODE = re.compile(r"^(\d{2,}):(\d{2}):(\d{2}):(\d+)(?:\.(\d+))?$")


def _camel(pascal: str) -> str:
    return pascal[0].lower() + pascal[1:]


@dataclass(frozen=True)
class LiveLinkTake:
    """A Live Link Face take read back.

    time_s : (F,) s from the first row's timecode (``start_s`` is that timecode in seconds).
    names : the 52 canonical camelCase ARKit names (winded.retarget.ARKIT_NAMES order).
    weights : (F, 52) 0..1; shapes absent from the file are 0 and listed in ``missing``.
    rotations : (F, 9) head and eye yaw/pitch/roll as stored (ROTATION_NAMES order; 0 if absent).
    """
    time_s: np.ndarray
    names: tuple
    weights: np.ndarray
    rotations: np.ndarray
    fps: float
    start_s: float
    missing: tuple


def format_timecode(time_s: np.ndarray, fps: float) -> np.ndarray:
    """(F,) seconds >= 0 -> (F,) 'HH:MM:SS:FF.fff' strings at `fps` frames per second."""
    t = np.asarray(time_s, dtype=np.float64)
    # round to 1/1000 frame first so 0.9999 frames never prints as frame 0 of the next second
    milliframes = np.rint(t * fps * 1000.0).astype(np.int64)
    per_second = int(round(fps * 1000))
    whole_s = milliframes // per_second
    rem = milliframes - whole_s * per_second
    frame = rem // 1000
    frac = rem - frame * 1000
    hh, mm, ss = whole_s // 3600, (whole_s // 60) % 60, whole_s % 60
    width = max(2, len(str(int(np.ceil(fps)) - 1)))

    def z(x, n):
        return np.char.zfill(x.astype(str), n)
    out = z(hh, 2)
    for part, n, sep in ((mm, 2, ":"), (ss, 2, ":"), (frame, width, ":"), (frac, 3, ".")):
        out = np.char.add(np.char.add(out, sep), z(part, n))
    return out


def parse_timecode(code: str, fps: float) -> float:
    """'HH:MM:SS:FF.fff' -> seconds at `fps`; ValueError if malformed."""
    m = _TIMECODE.match(code.strip())
    if not m:
        raise ValueError(code)
    hh, mm, ss, ff = (int(g) for g in m.groups()[:4])
    frac = float("0." + m.group(5)) if m.group(5) else 0.0
    return hh * 3600 + mm * 60 + ss + (ff + frac) / fps


def arkit_columns(order) -> np.ndarray:
    """Index into winded.retarget.ARKIT_NAMES of each of the first 52 names of `order`
    (LIVELINK_NAMES or CSV_COLUMNS): `weights[:, arkit_columns(order)]` reorders (F, 52) curves."""
    from winded.retarget import ARKIT_NAMES

    where = {n: k for k, n in enumerate(ARKIT_NAMES)}
    return np.array([where[_camel(p)] for p in order[:52]])


def resample_to_fps(time_s, values, fps: float, *, start_s: float = 0.0):
    """Curves at any (even irregular) times -> (t (N,), values (N, K)) on the grid start_s + k/fps
    spanning time_s, by linear interpolation (every column at once)."""
    t = np.asarray(time_s, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    if t.size == 0:
        return np.zeros(0), v.reshape(0, v.shape[1] if v.ndim == 2 else 0)
    n = int(np.floor((t[-1] - t[0]) * fps + 1e-6)) + 1
    k = np.arange(n)
    t_rel = k / fps
    src = t - t[0]
    i1 = np.clip(np.searchsorted(src, t_rel, side="left"), 1, max(t.size - 1, 1))
    if t.size == 1:
        return start_s + t_rel, np.repeat(v, n, axis=0)
    i0 = i1 - 1
    span = src[i1] - src[i0]
    a = np.clip((t_rel - src[i0]) / span, 0.0, 1.0)[:, None]
    return start_s + t_rel, v[i0] * (1.0 - a) + v[i1] * a


def write_livelink_csv(path, time_s, arkit_weights, fps: float = 60, *, names=None, start_s: float = 0.0,
                       rotations=None) -> None:
    """Write a Live Link Face CSV take as the app does, atomically.

    time_s : (F,) s, strictly increasing, any rate (even irregular): the curves are resampled
        (linear interpolation) onto frames of exactly 1/fps s from the first time, so each row's
        timecode is a whole frame (``FF.000``) that a 30/60 fps reader maps back exactly.
    arkit_weights : (F, K) 0..1 (clipped), columns named by `names` (any ARKit spelling;
        default winded.retarget.ARKIT_NAMES, K = 52).  Shapes not given are written as 0.
    fps : 60 (the app's default) or 30.
    start_s : the first row's timecode, s (>= 0).
    rotations : optional (F, 9) head and eye yaw/pitch/roll (ROTATION_NAMES order, radians as
        the app writes them); default 0.
    """
    from winded.retarget import ARKIT_NAMES, canonical_arkit_name

    if fps not in CSV_FPS:
        raise ParameterError(f"Live Link fps must be 30 or 60 (the app's rates, the only ones Unreal's "
                             f"LiveLinkFaceImporter infers), got {fps!r}")
    if not (np.isfinite(start_s) and start_s >= 0):
        raise ParameterError(f"Live Link start_s must be >= 0 s, got {start_s!r}")
    t = np.asarray(time_s, dtype=np.float64)
    w = np.asarray(arkit_weights, dtype=np.float64)
    names = list(ARKIT_NAMES) if names is None else list(names)
    if t.ndim != 1 or w.shape != (t.size, len(names)):
        raise ParameterError(f"Live Link weights must be (frames, {len(names)}) = ({t.size}, {len(names)}), got {w.shape}")
    if t.size > 1 and np.any(np.diff(t) <= 0):
        raise ParameterError("Live Link time_s must be strictly increasing")
    if np.isnan(w).any():
        raise ParameterError("Live Link weights contain NaN; expected numbers in 0..1")
    rot = np.zeros((t.size, len(ROTATION_NAMES))) if rotations is None else np.asarray(rotations, dtype=np.float64)
    if rot.shape != (t.size, len(ROTATION_NAMES)) or not np.isfinite(rot).all():
        raise ParameterError(f"Live Link rotations must be finite, (frames, 9) = ({t.size}, 9), got {rot.shape}")
    column_of = {}
    for k, n in enumerate(names):
        c = canonical_arkit_name(n)
        if c is None:
            raise ParameterError(f"Live Link: {n!r} is not an ARKit blend-shape name")
        column_of[c] = k
    shapes = np.zeros((t.size, 52))
    for j, pascal in enumerate(CSV_COLUMNS[:52]):
        k = column_of.get(_camel(pascal))
        if k is not None:
            shapes[:, j] = w[:, k]
    # the rotations follow the shapes in both orders (CSV_COLUMNS[52:] == ROTATION_NAMES)
    t_out, values = resample_to_fps(t, np.concatenate([np.clip(shapes, 0.0, 1.0), rot], axis=1), fps,
                                    start_s=start_s)
    codes = format_timecode(t_out, fps)
    header = ",".join(("Timecode", "BlendShapeCount") + CSV_COLUMNS)
    row = "%s," + str(BLEND_SHAPE_COUNT) + "," + ",".join(["%.6f"] * values.shape[1])  # one %-format per row
    rows = [row % (c, *r) for c, r in zip(codes.tolist(), values.tolist())]
    atomic_write_text(path, header + "\n" + "".join(r + "\n" for r in rows))


def read_livelink_csv(path, *, fps: float | None = None) -> LiveLinkTake:
    """Read a Live Link Face CSV by header name.

    fps : the timecode frame rate; default: inferred as the highest FF field + 1 when the take
        spans at least one whole second (a take's frames number 0..fps-1 in each second).
    """
    from winded.retarget import ARKIT_NAMES, canonical_arkit_name

    from winded.textfile import read_text_file

    path = Path(path)
    lines = read_text_file(path, what="a Live Link Face CSV").splitlines()
    if not lines:
        raise InputError(f"{path}:1: empty file; expected a 'Timecode,BlendShapeCount,...' header")
    header = [h.strip() for h in lines[0].split(",")]
    if "Timecode" not in header:
        raise InputError(f"{path}:1: no 'Timecode' column; expected a Live Link Face CSV header")
    tc_col = header.index("Timecode")
    shape_cols, rot_cols = {}, {}
    for j, h in enumerate(header):
        if h in ROTATION_NAMES:
            rot_cols[h] = j
        elif h not in ("Timecode", "BlendShapeCount"):
            c = canonical_arkit_name(h)
            if c is not None:
                shape_cols[c] = j
    if not shape_cols:
        raise InputError(f"{path}:1: no ARKit blend-shape columns in the header; expected EyeBlinkLeft, JawOpen, ...")
    rows = [(i + 1, ln) for i, ln in enumerate(lines[1:], start=1) if ln.strip()]
    n = len(header)
    codes = []
    cells = []
    for lineno, ln in rows:
        parts = ln.split(",")
        if parts[-1] == "" and len(parts) == n + 1:  # some writers end rows with a comma
            parts = parts[:-1]
        if len(parts) != n:
            raise InputError(f"{path}:{lineno}: {len(parts)} fields; expected {n} like the header")
        codes.append(parts[tc_col].strip())
        cells.append(parts)
    frames = []
    for (lineno, _), code in zip(rows, codes):
        m = _TIMECODE.match(code)
        if not m:
            raise InputError(f"{path}:{lineno}: Timecode {code!r}; expected HH:MM:SS:FF.fff")
        frames.append(int(m.group(4)))
    if fps is None:
        if not rows:
            fps = 60.0
        else:
            seconds = {c.rsplit(":", 1)[0] for c in codes}
            if len(seconds) < 2:
                raise ParameterError(f"{path}: the take is shorter than one whole second, so its frame rate cannot be "
                                     "inferred from the timecodes; give fps")
            fps = float(max(frames) + 1)
    elif not (np.isfinite(fps) and fps > 0):
        raise ParameterError(f"fps must be > 0 Hz, got {fps!r}")
    for (lineno, _), ff in zip(rows, frames):
        if ff >= fps:
            raise InputError(f"{path}:{lineno}: Timecode frame {ff} >= {fps:g} frames per second; expected 0..{fps - 1:g}")
    abs_s = np.array([parse_timecode(c, fps) for c in codes], dtype=np.float64)
    want = [shape_cols[c] for c in ARKIT_NAMES if c in shape_cols] + [rot_cols[r] for r in ROTATION_NAMES if r in rot_cols]
    try:
        table = np.array(cells, dtype=str).reshape(len(rows), n)
        data = table[:, want].astype(np.float64)
    except ValueError:
        for (lineno, _), row in zip(rows, cells):
            for j in want:
                try:
                    float(row[j])
                except ValueError:
                    raise InputError(f"{path}:{lineno}: {header[j]} is {row[j]!r}; expected a number") from None
        raise
    present = [c for c in ARKIT_NAMES if c in shape_cols]
    weights = np.zeros((len(rows), len(ARKIT_NAMES)))
    idx = {c: k for k, c in enumerate(ARKIT_NAMES)}
    for j, c in enumerate(present):
        weights[:, idx[c]] = data[:, j]
    rotations = np.zeros((len(rows), len(ROTATION_NAMES)))
    rpresent = [r for r in ROTATION_NAMES if r in rot_cols]
    for j, r in enumerate(rpresent):
        rotations[:, ROTATION_NAMES.index(r)] = data[:, len(present) + j]
    start = float(abs_s[0]) if abs_s.size else 0.0
    if abs_s.size > 1 and np.any(np.diff(abs_s) < 0):
        # a take that crosses midnight would wrap; anything else is a broken file
        k = int(np.argmax(np.diff(abs_s) < 0))
        raise InputError(f"{path}:{rows[k + 1][0]}: Timecode goes back in time ({codes[k + 1]} after {codes[k]})")
    return LiveLinkTake(time_s=abs_s - start, names=tuple(ARKIT_NAMES), weights=weights, rotations=rotations,
                        fps=float(fps), start_s=start,
                        missing=tuple(c for c in ARKIT_NAMES if c not in shape_cols))
