"""Facial performances read as ARKit curves: the speech (or acting) that effort is layered over.

`read_performance(path) -> Performance` reads, by content:

* Live Link Face CSV (the iPhone app's take: ``Timecode,BlendShapeCount,EyeBlinkLeft,...``),
  through `winded.export.livelink.read_livelink_csv`.
* Audio2Face ARKit blend-shape exports: the Omniverse app's JSON (``exportFps``, ``numFrames``,
  ``facsNames``, ``weightMat`` frames x shapes, the layout its Blender and Babylon importers read)
  and Audio2Face-3D's CSV (``timeCode`` in seconds and one ``blendShapes.<Name>`` column per shape,
  the sample client's ``animation_frames.csv``).
* winded curves (CSV or JSON, the ``arkit_*`` columns of `winded animate`).
* Mouth cues of Rhubarb Lip Sync (its TSV ``start<TAB>shape`` and JSON ``mouthCues``), turned
  into ARKit mouth shapes by `RHUBARB_ARKIT` and sampled at `CUE_FPS`.

Written by hand: each format is a small fixed layout (no library reads them), parsed with the
project's text and JSON readers so errors name the file and line or field.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from winded.errors import InputError

CUE_FPS = 60.0
"""Rhubarb cues are intervals; they are sampled at 60 fps (the Live Link Face app's rate)."""
CUE_BLEND_S = 0.06
"""Cross-fade between Rhubarb shapes: Rhubarb's own guide says its cues are meant to be shown
with no in-betweens or short ones; 60 ms (a tenth of a syllable) keeps the jaw from snapping."""

# Rhubarb's mouth shapes (its README, "Mouth shapes"): A closed (M, B, P), B slightly open
# clenched teeth (most consonants), C open (EH, AE), D wide open (AA), E slightly rounded (AO, ER),
# F puckered (UW, OW, W), G upper teeth on lower lip (F, V), H tongue raised (long L), X idle.
# As ARKit weights (winded's choice, by the shapes' descriptions):
RHUBARB_ARKIT = {
    "A": {"mouthClose": 0.3, "mouthPressLeft": 0.3, "mouthPressRight": 0.3},
    "B": {"jawOpen": 0.1, "mouthStretchLeft": 0.15, "mouthStretchRight": 0.15},
    "C": {"jawOpen": 0.3, "mouthLowerDownLeft": 0.2, "mouthLowerDownRight": 0.2},
    "D": {"jawOpen": 0.6, "mouthLowerDownLeft": 0.3, "mouthLowerDownRight": 0.3},
    "E": {"jawOpen": 0.25, "mouthFunnel": 0.35},
    "F": {"jawOpen": 0.1, "mouthPucker": 0.6, "mouthFunnel": 0.2},
    "G": {"jawOpen": 0.1, "mouthRollLower": 0.5, "mouthUpperUpLeft": 0.2, "mouthUpperUpRight": 0.2},
    "H": {"jawOpen": 0.3, "tongueOut": 0.2},
    "X": {},
}


@dataclass(frozen=True)
class Performance:
    """A facial performance: time_s (F,) s from 0, weights (F, 52) 0..1 in ARKIT_NAMES order."""

    time_s: np.ndarray
    weights: np.ndarray
    source: str
    kind: str
    info: dict = field(default_factory=dict)


def _finish(path: Path, t, w, kind: str, **info) -> Performance:
    t = np.asarray(t, dtype=float)
    w = np.asarray(w, dtype=float)
    if t.size < 2:
        raise InputError(f"{path}: a performance needs at least 2 frames, got {t.size}")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise InputError(f"{path}: frame times must be finite and increasing")
    if not np.all(np.isfinite(w)):
        raise InputError(f"{path}: blend-shape weights must be finite numbers")
    return Performance(t - t[0], np.clip(w, 0.0, 1.0), str(path), kind, info)


def _columns_to_arkit(path: Path, names, values: np.ndarray) -> np.ndarray:
    from winded.retarget import ARKIT_INDEX, canonical_arkit_name

    w = np.zeros((values.shape[0], 52))
    found = 0
    for j, n in enumerate(names):
        c = canonical_arkit_name(str(n))
        if c is not None:
            w[:, ARKIT_INDEX[c]] = values[:, j]
            found += 1
    if not found:
        raise InputError(f"{path}: no ARKit blend-shape names among {list(names)[:5]}...; expected EyeBlinkLeft, JawOpen, ...")
    return w


def _a2f_json(path: Path, doc: dict) -> Performance:
    names, mat, fps = doc.get("facsNames"), doc.get("weightMat"), doc.get("exportFps")
    if not isinstance(names, list) or not isinstance(mat, list):
        raise InputError(f"{path}: an Audio2Face export needs 'facsNames' (list) and 'weightMat' (frames x shapes)")
    if not isinstance(fps, (int, float)) or isinstance(fps, bool) or not 1 <= fps <= 1000:
        raise InputError(f"{path}: exportFps must be a frame rate from 1 to 1000, got {fps!r}")
    try:
        values = np.asarray(mat, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{path}: weightMat must be a list of rows of numbers") from None
    if values.ndim != 2 or values.shape[1] != len(names):
        raise InputError(f"{path}: weightMat must have {len(names)} numbers per frame (one per facsNames), "
                         f"got shape {values.shape}")
    t = np.arange(values.shape[0]) / float(fps)
    return _finish(path, t, _columns_to_arkit(path, names, values), "audio2face-json", fps=float(fps))


def _rhubarb_cues(path: Path, cues: list[tuple[float, str]], end_s: float) -> Performance:
    from winded.retarget import ARKIT_INDEX

    shapes = np.zeros((len(RHUBARB_ARKIT), 52))
    order = list(RHUBARB_ARKIT)
    for k, name in enumerate(order):
        for shape, v in RHUBARB_ARKIT[name].items():
            shapes[k, ARKIT_INDEX[shape]] = v
    starts = np.array([c[0] for c in cues])
    if np.any(np.diff(starts) < 0):
        raise InputError(f"{path}: mouth cues must be in time order")
    t = np.arange(0.0, max(end_s, starts[-1] + 1.0 / CUE_FPS) + 1e-9, 1.0 / CUE_FPS)
    idx = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(cues) - 1)
    w = shapes[[order.index(cues[i][1]) for i in idx]]
    # a short moving average as the cross-fade between shapes
    n = max(1, int(round(CUE_BLEND_S * CUE_FPS)))
    kernel = np.ones(n) / n
    w = np.stack([np.convolve(np.pad(w[:, k], (n // 2, n - 1 - n // 2), mode="edge"), kernel, mode="valid")
                  for k in range(52)], axis=1)
    return _finish(path, t, w, "rhubarb", cues=len(cues))


def _rhubarb_json(path: Path, doc: dict) -> Performance:
    cues = doc.get("mouthCues")
    if not isinstance(cues, list) or not cues:
        raise InputError(f"{path}: a Rhubarb JSON needs a non-empty 'mouthCues' list")
    out = []
    end = 0.0
    for i, c in enumerate(cues):
        if not isinstance(c, dict) or c.get("value") not in RHUBARB_ARKIT:
            raise InputError(f"{path}: mouthCues[{i}] must have a 'value' among {', '.join(RHUBARB_ARKIT)}")
        s, e = c.get("start"), c.get("end")
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool) and np.isfinite(x) and x >= 0 for x in (s, e)) or e < s:
            raise InputError(f"{path}: mouthCues[{i}] needs start <= end, seconds >= 0")
        out.append((float(s), c["value"]))
        end = max(end, float(e))
    return _rhubarb_cues(path, out, end)


def _rhubarb_tsv(path: Path, text: str) -> Performance:
    out = []
    for lineno, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        parts = line.split("\t") if "\t" in line else line.split()
        try:
            t = float(parts[0])
        except (ValueError, IndexError):
            raise InputError(f"{path}:{lineno}: expected 'seconds<TAB>shape' (Rhubarb TSV), got {line[:40]!r}") from None
        if len(parts) != 2 or parts[1].strip() not in RHUBARB_ARKIT or not np.isfinite(t) or t < 0:
            raise InputError(f"{path}:{lineno}: expected 'seconds<TAB>shape' with a shape among "
                             f"{', '.join(RHUBARB_ARKIT)}, got {line[:40]!r}")
        out.append((t, parts[1].strip()))
    if not out:
        raise InputError(f"{path}: no mouth cues")
    return _rhubarb_cues(path, out, out[-1][0])


def _a2f_csv(path: Path, text: str) -> Performance:
    rows = list(csv.reader(text.splitlines()))
    header = [h.strip() for h in rows[0]]
    tcol = header.index("timeCode")
    shape_cols = [j for j, h in enumerate(header) if h.startswith("blendShapes.")]
    values = []
    for lineno, row in enumerate(rows[1:], 2):
        if not row:
            continue
        if len(row) != len(header):
            raise InputError(f"{path}:{lineno}: {len(row)} fields; expected {len(header)} like the header")
        try:
            values.append([float(row[tcol])] + [float(row[j]) for j in shape_cols])
        except ValueError:
            raise InputError(f"{path}:{lineno}: expected numbers (timeCode in seconds, weights 0..1)") from None
    if not values:
        raise InputError(f"{path}: no frames")
    v = np.asarray(values)
    names = [header[j][len("blendShapes."):] for j in shape_cols]
    return _finish(path, v[:, 0], _columns_to_arkit(path, names, v[:, 1:]), "audio2face-3d-csv")


def _winded_curves(path: Path, table) -> Performance:
    from winded.retarget import ARKIT_NAMES

    cols = [f"arkit_{n}" for n in ARKIT_NAMES]
    if not all(c in table.columns for c in cols):
        raise InputError(f"{path}: a winded curves file without the 52 arkit_* columns; expected `winded animate` output")
    return _finish(path, table.time_s, np.stack([table.columns[c] for c in cols], axis=1), "winded")


def read_performance(path) -> Performance:
    """Read a facial performance (see the module docstring for the formats), by content."""
    from winded.textfile import read_json_file, read_text_file

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".json":
        doc = read_json_file(path, what="a facial performance (Audio2Face, Rhubarb or winded JSON)")
        if not isinstance(doc, dict):
            raise InputError(f"{path}: expected a JSON object (Audio2Face export, Rhubarb cues or winded curves)")
        if "facsNames" in doc or "weightMat" in doc:
            return _a2f_json(path, doc)
        if "mouthCues" in doc:
            return _rhubarb_json(path, doc)
        from winded.export.curves import read_json
        return _winded_curves(path, read_json(path))
    text = read_text_file(path, what="a facial performance (CSV or TSV)")
    first = text.split("\n", 1)[0]
    if suffix in (".tsv", ".txt"):
        return _rhubarb_tsv(path, text)
    if first.startswith("Timecode"):
        from winded.export.livelink import read_livelink_csv

        take = read_livelink_csv(path)
        return _finish(path, take.time_s, take.weights, "livelink-face")
    if "timeCode" in first and "blendShapes." in first:
        return _a2f_csv(path, text)
    if first.startswith("#") or first.startswith("time_s"):
        from winded.export.curves import read_csv
        return _winded_curves(path, read_csv(path))
    raise InputError(f"{path}:1: not a known performance layout; expected a Live Link Face CSV (Timecode,...), "
                     "an Audio2Face-3D CSV (timeCode,blendShapes.*), a winded CSV, or Rhubarb TSV (.tsv)")
