"""Capture sessions: the folder format for training the learned engine (docs/capture_sessions.md).

This module sits above the pipeline (it runs the real motion, mechanics and physiology stages on
each session to build the training features), so it lives beside `pipeline`, not inside the
expression stage, which imports nothing above itself.

One folder per session:

    session_dir/
      participant.toml    who and what: id, age, sex, height, mass, training_level, loads,
                          exercise (or participant.json with the same keys); optional
                          [motion] (unit, fps, clips) and [timing] (heart_offset_s,
                          face_offset_s) tables
      motion.bvh          the body motion (any BVH winded reads); or [[motion.clips]] entries
      heart.fit|.tcx|.csv the heart-rate recording (optional: without it the heart is simulated)
      face.csv            blend-shape weights as keyed: time_s plus one column per component,
                          0-100 (brows: signed -100..100, or brows_down / brows_up 0-100)

`load_session(path) -> CaptureSession` reads and validates one folder;
`session_state(session)` computes its mechanics and physiology with the real stages;
`build_dataset(sessions, sample_hz=4)` returns the `learned.FaceDataset` the fit uses: features
(work, power, NHR, EPOC) and targets divided by each participant's expressiveness (the maximum
they showed per component over all their sessions, paper 3.3.2).
"""
from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from winded.errors import InputError, ParameterError

PARTICIPANT_FILES = ("participant.toml", "participant.json")
FACE_FILE = "face.csv"
HEART_FILES = ("heart.fit", "heart.tcx", "heart.csv")
FACE_COLUMNS = ("mouth_stretch", "mouth_open", "eye_squint", "brows")
PERSON_KEYS = ("age", "sex", "height", "mass", "training_level", "hr_rest", "hr_max", "vo2max",
               "load_left", "load_right", "load_back")
TOP_KEYS = ("id", "exercise", "notes", "motion", "timing") + PERSON_KEYS


@dataclass(frozen=True)
class CaptureSession:
    """A validated session folder.

    path : folder;  participant : id used for grouping and expressiveness;  exercise : text
    character : winded.character.Character (person and loads of the participant)
    clips : tuple of pipeline.ClipSpec;  read : pipeline.ReadOptions
    heart_path : Path or None;  heart_offset_s : recording time = motion time + offset
    face_time_s : (K,) key times, s (motion clock, face_offset_s applied)
    face_weights : (K, 4) keyed weights 0..1 (brows -1..1), COMPONENTS order
    """

    path: Path
    participant: str
    exercise: str
    character: object
    clips: tuple
    read: object
    heart_path: Path | None
    heart_offset_s: float
    face_time_s: np.ndarray
    face_weights: np.ndarray
    info: dict = field(default_factory=dict)


def _read_table(path: Path) -> dict:
    from winded.textfile import parse_json, parse_toml, read_text_file

    text = read_text_file(path, what="participant fields")
    parse = parse_toml if path.suffix == ".toml" else parse_json
    data = parse(text, where=str(path), what="participant fields")
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a table of participant fields")
    from winded.character import normalize_keys
    try:
        return normalize_keys(data, str(path))
    except ParameterError as e:
        raise InputError(str(e)) from None


def read_face_csv(path: Path, *, offset_s: float = 0.0):
    """Keyed blend-shape weights: (times (K,), weights (K, 4) in 0..1, brows -1..1)."""
    from winded.textfile import read_text_file

    rows = list(csv.reader(read_text_file(path, what="face weights (CSV)").splitlines()))
    if not rows:
        raise InputError(f"{path}: empty; expected a header time_s,{','.join(FACE_COLUMNS)}")
    header = [h.strip().lower() for h in rows[0]]
    if "time_s" not in header:
        raise InputError(f"{path}:1: no time_s column; expected time_s,{','.join(FACE_COLUMNS)} (weights 0-100)")
    brows_split = "brows" not in header and "brows_down" in header and "brows_up" in header
    needed = FACE_COLUMNS[:3] + (("brows_down", "brows_up") if brows_split else ("brows",))
    missing = [c for c in needed if c not in header]
    if missing:
        raise InputError(f"{path}:1: missing column(s) {', '.join(missing)}; expected time_s,{','.join(FACE_COLUMNS)} "
                         "(or brows_down,brows_up instead of brows)")
    idx = {c: header.index(c) for c in ("time_s",) + needed}
    times, weights = [], []
    for ln, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        vals = {}
        for c, i in idx.items():
            if i >= len(row) or not row[i].strip():
                raise InputError(f"{path}:{ln}: column {c} is empty; expected a number")
            try:
                vals[c] = float(row[i])
            except ValueError:
                raise InputError(f"{path}:{ln}: column {c} = {row[i]!r} is not a number") from None
            if not np.isfinite(vals[c]):
                raise InputError(f"{path}:{ln}: column {c} = {row[i]!r} is not finite")
        for c in needed:
            lo = -100.0 if c == "brows" else 0.0
            if not lo <= vals[c] <= 100.0:
                raise InputError(f"{path}:{ln}: {c} = {vals[c]:g} is outside {lo:g}..100; weights are keyed 0-100"
                                 + (" (brows -100..100: + lowered, - raised)" if c == "brows" else ""))
        brows = vals["brows_down"] - vals["brows_up"] if brows_split else vals["brows"]
        times.append(vals["time_s"] + offset_s)
        weights.append([vals["mouth_stretch"], vals["mouth_open"], vals["eye_squint"], brows])
    if len(times) < 2:
        raise InputError(f"{path}: fewer than 2 keyed rows; expected the weights over the session")
    t = np.asarray(times)
    if np.any(np.diff(t) <= 0):
        i = int(np.flatnonzero(np.diff(t) <= 0)[0])
        raise InputError(f"{path}:{i + 3}: time_s {t[i + 1]:g} does not increase (previous {t[i]:g}); keys must be in time order")
    return t, np.asarray(weights) / 100.0


def load_session(path) -> CaptureSession:
    """Read and validate one capture-session folder (see module doc)."""
    from winded.character import Character
    from winded.pipeline import ClipSpec, ReadOptions

    path = Path(path)
    if not path.is_dir():
        raise InputError(f"{path}: not a folder; a capture session is a folder with participant.toml, motion.bvh, face.csv")
    pfile = next((path / n for n in PARTICIPANT_FILES if (path / n).is_file()), None)
    if pfile is None:
        raise InputError(f"{path}: no participant.toml or participant.json")
    data = _read_table(pfile)
    unknown = sorted(set(data) - set(TOP_KEYS))
    if unknown:
        raise InputError(f"{pfile}: unknown field(s) {', '.join(unknown)}; expected some of {', '.join(TOP_KEYS)}")
    for k in ("id", "age", "sex", "height", "mass", "training_level"):
        if k not in data:
            raise InputError(f"{pfile}: missing field {k!r} (participant: id, age, sex, height, mass, training_level)")
    try:
        character = Character.from_flat({k: data[k] for k in PERSON_KEYS if k in data}, source=str(pfile))
    except ParameterError as e:
        raise InputError(str(e)) from None
    motion = data.get("motion", {}) or {}
    timing = data.get("timing", {}) or {}
    if not isinstance(motion, dict) or not isinstance(timing, dict):
        raise InputError(f"{pfile}: [motion] and [timing] must be tables")
    bad = sorted(set(motion) - {"unit", "fps", "clips", "file"}) + sorted(set(timing) - {"heart_offset_s", "face_offset_s"})
    if bad:
        raise InputError(f"{pfile}: unknown field(s) {', '.join(bad)} in [motion]/[timing]; expected motion.unit, "
                         "motion.fps, motion.file, motion.clips, timing.heart_offset_s, timing.face_offset_s")
    read = ReadOptions(unit=motion.get("unit"), fps=motion.get("fps"))
    clips = []
    for i, c in enumerate(motion.get("clips", []) or []):
        if not isinstance(c, dict) or "path" not in c:
            raise InputError(f"{pfile}: motion.clips[{i}] needs a 'path' (and optional loop, rest_after_s)")
        extra = sorted(set(c) - {"path", "loop", "rest_after_s"})
        if extra:
            raise InputError(f"{pfile}: unknown field(s) {', '.join(extra)} in motion.clips[{i}]; expected path, loop, rest_after_s")
        p = Path(c["path"])
        p = p if p.is_absolute() else path / p
        if not p.is_file():
            raise InputError(f"{pfile}: motion.clips[{i}].path {c['path']!r} not found")
        try:
            clips.append(ClipSpec(path=p, loop=int(c.get("loop", 1)), rest_after_s=float(c.get("rest_after_s", 0.0))))
        except (ParameterError, TypeError, ValueError) as e:
            raise InputError(f"{pfile}: motion.clips[{i}]: {e}") from None
    if not clips:
        f = path / motion.get("file", "motion.bvh")
        if not f.is_file():
            bvhs = sorted(path.glob("*.bvh"))
            if len(bvhs) != 1:
                raise InputError(f"{path}: no motion: expected motion.bvh (or one .bvh file, or [[motion.clips]] in {pfile.name})")
            f = bvhs[0]
        clips.append(ClipSpec(path=f))
    heart = next((path / n for n in HEART_FILES if (path / n).is_file()), None)
    face = path / FACE_FILE
    if not face.is_file():
        raise InputError(f"{path}: no {FACE_FILE} (blend-shape weights as keyed, 0-100)")
    try:
        face_off = float(timing.get("face_offset_s", 0.0))
        heart_off = float(timing.get("heart_offset_s", 0.0))
    except (TypeError, ValueError):
        raise InputError(f"{pfile}: timing offsets must be numbers of seconds") from None
    ft, fw = read_face_csv(face, offset_s=face_off)
    return CaptureSession(path=path, participant=str(data["id"]), exercise=str(data.get("exercise", "")),
                          character=character, clips=tuple(clips), read=read, heart_path=heart,
                          heart_offset_s=heart_off, face_time_s=ft, face_weights=fw,
                          info={"participant_file": str(pfile)})


def session_state(session: CaptureSession, *, fps: float = 30.0):
    """(mechanics, physiology) of a session through the real stages: the motion's mechanics on
    one timeline (`pipeline.session_mechanics`), then physiology driven by it, with the
    measured heart rate replacing the model where the recording covers the session."""
    from winded.physiology import load_hr_recording, simulate
    from winded.pipeline import prepare, session_mechanics

    prepared = prepare(list(session.clips), read=session.read)
    mech, _ = session_mechanics(prepared, session.character, fps=fps)
    recording = load_hr_recording(session.heart_path) if session.heart_path is not None else None
    phys = simulate(mech.power_w_per_kg, mech.time_s, session.character.person,
                    model=session.character.heart_model, recording=recording,
                    recording_offset_s=session.heart_offset_s)
    return mech, phys


def build_dataset(sessions, *, sample_hz: float = 4.0, fps: float = 30.0):
    """Training rows from sessions (paths or CaptureSession): features sampled at `sample_hz`
    within the keyed span, targets interpolated linearly between keys (as an animation curve
    plays them) and divided by the participant's expressiveness."""
    from winded.expression import features_from
    from winded.expression.learned import FaceDataset

    if not 0.1 <= sample_hz <= 120:
        raise ParameterError(f"sample_hz must be between 0.1 and 120, got {sample_hz!r}")
    loaded = [s if isinstance(s, CaptureSession) else load_session(s) for s in sessions]
    if not loaded:
        raise ParameterError("no capture sessions given")
    rows = []
    for s in loaded:
        mech, phys = session_state(s, fps=fps)
        t = np.asarray(mech.time_s)
        lo, hi = max(t[0], s.face_time_s[0]), min(t[-1], s.face_time_s[-1])
        if hi - lo < 1.0:
            raise InputError(f"{s.path / FACE_FILE}: keys span {s.face_time_s[0]:g}-{s.face_time_s[-1]:g} s but the motion "
                             f"lasts {t[0]:g}-{t[-1]:g} s; expected them to overlap (check timing.face_offset_s)")
        ts = np.arange(lo, hi, 1.0 / sample_hz)
        X = features_from(mech, phys)
        Xs = np.stack([np.interp(ts, t, X[:, k]) for k in range(4)], axis=1)
        Ys = np.stack([np.interp(ts, s.face_time_s, s.face_weights[:, k]) for k in range(4)], axis=1)
        rows.append((s, Xs, Ys))
    # expressiveness: per participant, the maximum weight per component over all their sessions
    expressiveness = {}
    for s, _, Y in rows:
        e = np.max(np.abs(Y), axis=0)
        expressiveness[s.participant] = np.maximum(expressiveness.get(s.participant, 0.0), e)
    X_all, Y_all, g_all, s_all = [], [], [], []
    for s, X, Y in rows:
        e = expressiveness[s.participant]
        Y_all.append(np.divide(Y, e, out=np.zeros_like(Y), where=e > 1e-6))
        X_all.append(X)
        g_all.append(np.full(len(X), s.participant, dtype=object))
        s_all.append(np.full(len(X), s.path.name, dtype=object))
    info = {"sample_hz": sample_hz,
            "expressiveness": {p: [float(v) for v in e] for p, e in sorted(expressiveness.items())}}
    return FaceDataset(np.concatenate(X_all), np.concatenate(Y_all), np.concatenate(g_all),
                       np.concatenate(s_all), info=info)


def write_face_csv(path, time_s, weights) -> None:
    """Write keyed weights (K, 4; 0..1, brows -1..1) as a session face.csv (0-100), atomically."""
    from winded.export.atomic import atomic_write_text

    w = np.asarray(weights, dtype=float) * 100.0
    lines = ["time_s," + ",".join(FACE_COLUMNS)]
    lines += [f"{t:.4f}," + ",".join(f"{v:.3f}" for v in row) for t, row in zip(np.asarray(time_s, float), w)]
    atomic_write_text(path, "\n".join(lines) + "\n")
