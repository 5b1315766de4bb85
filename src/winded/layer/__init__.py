"""Effort layered over a facial performance (speech): `winded layer`.

`layer(performance, effort, weights=LayerWeights()) -> LayeredTake`, where `performance` is a
`Performance` (`winded.layer.performance.read_performance`) and `effort` the curves of a winded
session (`CurveTable` of `winded animate`, read back or computed).  The effort is resampled onto
the performance's frames (its t = 0 at the performance's start plus `offset_s`).

Combination rules, per ARKit channel group (docs/expression.md, "Layering over speech"):

* **mouth** (jaw, lips, tongue, cheek puff: `MOUTH_SHAPES`): speech owns them while it is active.
  With speech activity a in 0..1 (`speech_activity`), out = a speech + (1 - a) w_breath effort:
  the effort's open-mouth breathing shows in the pauses, cross-faded over `CROSSFADE_S`.
  Inhalations are placed in the performance's own silences (`place_breaths`): when breathless
  (the respiration rate high), every pause takes a breath and the gasp grows with the tidal
  volume; a pause longer than a breath cycle keeps breathing at the effort's rate.
* **upper face** (brows, squint, cheek squint, nose sneer): additive, out = clip(speech + w effort,
  0, 1), so the strained brows and narrowed eyes of effort stay on throughout the speech.
* **eyes** (blinks, gaze, wide): the performance's own.

* **pauses** grow with the breathlessness (`lengthen_pauses`; `layer(grow_pauses=True)`, the default): a speaker out of breath
  needs longer inhalations between phrases, so each pause in which a breath is due is lengthened
  by up to `MAX_PAUSE_GROWTH_S` as the tidal volume rises from rest to its maximum.  The
  performance is held at the pause's middle frame (its mouth at rest) for the added time and its
  audio gets the pause's own room tone for it; `performance_time_s` in the output maps every
  output frame to the performance's time, so any other track can be warped the same way.

Speech activity comes from the performance's mouth movement (the opening of jaw and lips, and
its speed), or, when an audio file is given, from the audio's energy (`audio_activity`): frames
within `SILENCE_DB` of the loudest 20 ms are speech.  Gaps shorter than `BRIDGE_S` (closures
inside words: /p/ /b/ /m/) are bridged; a silence is a gap of at least `MIN_SILENCE_S`.
Thresholds are winded's choices, measured on the tests' performances (tests/test_layer.py).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from winded.errors import ParameterError

MOUTH_SHAPES = ("jawForward", "jawLeft", "jawRight", "jawOpen", "mouthClose", "mouthFunnel", "mouthPucker",
                "mouthLeft", "mouthRight", "mouthSmileLeft", "mouthSmileRight", "mouthFrownLeft", "mouthFrownRight",
                "mouthDimpleLeft", "mouthDimpleRight", "mouthStretchLeft", "mouthStretchRight", "mouthRollLower",
                "mouthRollUpper", "mouthShrugLower", "mouthShrugUpper", "mouthPressLeft", "mouthPressRight",
                "mouthLowerDownLeft", "mouthLowerDownRight", "mouthUpperUpLeft", "mouthUpperUpRight", "cheekPuff",
                "tongueOut")
UPPER_SHAPES = ("browDownLeft", "browDownRight", "browInnerUp", "browOuterUpLeft", "browOuterUpRight",
                "eyeSquintLeft", "eyeSquintRight", "cheekSquintLeft", "cheekSquintRight", "noseSneerLeft",
                "noseSneerRight")
OPENING_SHAPES = ("jawOpen", "mouthFunnel", "mouthPucker", "mouthLowerDownLeft", "mouthLowerDownRight",
                  "mouthUpperUpLeft", "mouthUpperUpRight", "mouthClose", "mouthRollLower", "mouthStretchLeft",
                  "mouthStretchRight", "mouthSmileLeft", "mouthSmileRight")
ACTIVE_OPENING = 0.06    # mouth opening (max over OPENING_SHAPES) above which the mouth is articulating
ACTIVE_SPEED = 0.6       # or opening speed, 1/s (a syllable moves the jaw ~0.3 in ~0.1 s: 3/s)
BRIDGE_S = 0.18
MIN_SILENCE_S = 0.2
CROSSFADE_S = 0.08
SILENCE_DB = 35.0
MIN_GASP_S = 0.15        # the shortest inhalation placed (a quick gasp between phrases)
GASP_JAW = (0.12, 0.45)  # jawOpen of an inhalation gasp at intensity 0 and 1
# Pause growth, winded's choice: speech inspirations are quick (a few tenths of a second between
# long phonated expirations: Hixon, Goldman & Mead 1973, J Speech Hear Res 16:78); out of breath, a
# speaker needs a larger breath in each pause.  A pause grows by up to MAX_PAUSE_GROWTH_S, in
# proportion to the tidal volume above rest (0.5 l, the textbook resting tidal volume) up to
# breath.TIDAL_FULL_L; at rest the performance keeps its own timing.
MAX_PAUSE_GROWTH_S = 0.6
MIN_PAUSE_GROWTH_S = 0.05  # smaller changes are not worth warping the voice for (tens of ms: within speech's own pause jitter)
TIDAL_REST_L = 0.5


@dataclass(frozen=True)
class LayerWeights:
    """Per-group weights of the effort layer (1 = as winded computes it)."""

    breath: float = 1.0   # effort's mouth in the pauses, and the gasps
    brows: float = 1.0
    squint: float = 1.0   # eye squint and cheek squint
    nose: float = 1.0

    def __post_init__(self):
        for k, v in self.__dict__.items():
            if not (isinstance(v, (int, float)) and 0.0 <= v <= 3.0):
                raise ParameterError(f"layer weight {k} must be a number from 0 to 3, got {v!r}")


def parse_weights(text: str | None, what: str = "--weights") -> dict:
    """'breath=1,brows=1.5' -> {'breath': 1.0, 'brows': 1.5}; ParameterError names the option."""
    w = {}
    for part in (text or "").split(","):
        if part.strip():
            k, sep, v = part.partition("=")
            try:
                w[k.strip()] = float(v)
            except ValueError:
                raise ParameterError(f"{what} must look like breath=1,brows=1.5, got {part!r}") from None
            if not sep or k.strip() not in LayerWeights.__dataclass_fields__:
                raise ParameterError(f"{what}: unknown group {k.strip()!r}; expected breath, brows, squint, nose")
    LayerWeights(**w)
    return w


def _bridge(active: np.ndarray, dt: float, gap_s: float) -> np.ndarray:
    """Fill runs of False shorter than gap_s between True runs."""
    a = active.copy()
    idx = np.flatnonzero(np.diff(np.concatenate([[0], a.astype(np.int8), [0]])))
    starts, ends = idx[::2], idx[1::2]
    for e, s in zip(ends[:-1], starts[1:]):
        if (s - e) * dt < gap_s:
            a[e:s] = True
    return a


def mouth_activity(perf) -> np.ndarray:
    """(F,) bool: frames where the performance's mouth articulates (opening or moving)."""
    from winded.retarget import ARKIT_INDEX

    w = perf.weights[:, [ARKIT_INDEX[n] for n in OPENING_SHAPES]]
    opening = w.max(axis=1)
    dt = float(np.median(np.diff(perf.time_s)))
    speed = np.abs(np.gradient(opening, perf.time_s))
    return (opening > ACTIVE_OPENING) | (speed > ACTIVE_SPEED), dt


def audio_activity(samples: np.ndarray, sample_rate: int, time_s: np.ndarray) -> np.ndarray:
    """(F,) bool on the performance's frames: 20-ms RMS within SILENCE_DB of the loudest."""
    hop = max(1, int(0.02 * sample_rate))
    n = samples.size // hop
    if n < 1:
        raise ParameterError("the audio is shorter than 20 ms")
    rms = np.sqrt(np.mean(samples[: n * hop].reshape(n, hop).astype(float) ** 2, axis=1))
    loud = rms > rms.max() * 10 ** (-SILENCE_DB / 20.0) if rms.max() > 0 else np.zeros(n, bool)
    tc = (np.arange(n) + 0.5) * hop / sample_rate
    return np.interp(time_s, tc, loud.astype(float)) > 0.5


def speech_activity(perf, audio=None) -> tuple[np.ndarray, np.ndarray]:
    """(active (F,) bool after bridging, a (F,) 0..1 cross-faded weight of speech)."""
    active, dt = mouth_activity(perf)
    if audio is not None:
        active = audio_activity(audio[0], audio[1], perf.time_s)
    active = _bridge(active, dt, BRIDGE_S)
    n = max(1, int(round(CROSSFADE_S / dt)))
    kernel = np.hanning(2 * n + 1)
    kernel /= kernel.sum()
    a = np.convolve(np.pad(active.astype(float), n, mode="edge"), kernel, mode="valid")
    return active, np.clip(np.maximum(a, active * 1.0), 0.0, 1.0)  # full weight wherever speech is


def silences(active: np.ndarray, time_s: np.ndarray) -> list[tuple[float, float]]:
    """Intervals (start_s, end_s) without speech, at least MIN_SILENCE_S long."""
    idx = np.flatnonzero(np.diff(np.concatenate([[1], active.astype(np.int8), [1]])))
    out = []
    t = time_s
    dt = float(np.median(np.diff(t)))
    for s, e in zip(idx[::2], idx[1::2]):
        a, b = t[s], t[e - 1] + dt
        if b - a >= MIN_SILENCE_S:
            out.append((float(a), float(b)))
    return out


def place_breaths(gaps, time_s, rr_bpm, nhr, tidal_l):
    """Inhalation and exhalation cues in the silences: a silence after at least half a breath
    period since the last inhalation takes one at its start (when breathless, that is every
    pause); a long silence keeps breathing at the effort's rate.  Returns a list of breath.Cue."""
    from winded.breath import TIDAL_FULL_L, Cue, _inspiratory_fraction

    cues = []
    last_inhale = -np.inf
    for a, b in gaps:
        t = a + 0.03
        while True:
            j = int(np.clip(np.searchsorted(time_s, t), 0, time_s.size - 1))
            period = 60.0 / max(float(rr_bpm[j]), 1.0)
            if t - last_inhale < 0.5 * period:
                t = last_inhale + 0.5 * period
            ti = min(_inspiratory_fraction(nhr[j]) * period, 0.8)
            if b - t < MIN_GASP_S:  # no room for a breath in what is left of the pause
                break
            ti = min(ti, b - t)  # a short pause takes a quicker gasp
            intensity = float(np.clip(tidal_l[j] / TIDAL_FULL_L, 0.0, 1.0))
            cues.append(Cue("inhale", float(t), float(ti), intensity))
            te = min(period - ti, b - (t + ti))
            if te > 0.05:
                cues.append(Cue("exhale", float(t + ti), float(te), intensity))
            last_inhale = t
            t = t + period
            if t >= b:
                break
    return cues


def _room_tone(samples, sr: int, gap, extra_s: float) -> np.ndarray:
    """extra_s of the pause's own sound (its middle half, repeated with 10-ms raised-cosine joins),
    so inserted time sounds like the room and not like digital silence."""
    n = int(round(extra_s * sr))
    a, b = gap
    q = 0.25 * (b - a)
    src = samples[int((a + q) * sr): max(int((b - q) * sr), int((a + q) * sr) + 1)]
    if src.size < 2:
        return np.zeros(n)
    reps = int(np.ceil(n / src.size)) + 1
    tone = np.tile(src, reps)[:n].copy()
    fade = min(int(0.01 * sr), src.size // 2, n // 2)
    if fade > 0:  # fade the inserted piece in and out so its joins do not click
        ramp = 0.5 * (1 - np.cos(np.pi * np.arange(fade) / fade))
        tone[:fade] *= ramp
        tone[n - fade:] *= ramp[::-1]
    return tone


def lengthen_pauses(perf, rr_at, tidal_at, audio=None):
    """The performance with its pauses lengthened where a breath is due (module docstring).

    `rr_at(t)` and `tidal_at(t)` give the effort's breathing rate (/min) and tidal volume (l) at
    output times.  Returns (performance, audio or None, performance_time_s (F',) of every output
    frame, [(output time s, added s), ...])."""
    from winded.breath import TIDAL_FULL_L
    from winded.layer.performance import Performance

    active, _ = speech_activity(perf, audio)
    t = perf.time_s
    dt = float(np.median(np.diff(t)))
    inserts, shift, last_inhale = [], 0.0, -np.inf
    for a, b in silences(active, t):
        start = a + shift
        period = 60.0 / max(float(rr_at(start)), 1.0)
        if start - last_inhale < 0.5 * period:
            continue  # no breath due in this pause (place_breaths skips it too)
        last_inhale = start
        x = (float(tidal_at(start)) - TIDAL_REST_L) / (TIDAL_FULL_L - TIDAL_REST_L)
        extra = round(MAX_PAUSE_GROWTH_S * float(np.clip(x, 0.0, 1.0)) / dt) * dt  # whole frames
        if extra >= MIN_PAUSE_GROWTH_S:
            inserts.append((0.5 * (a + b), extra, (a, b)))
            shift += extra
    if not inserts:
        return perf, audio, t.copy(), []
    # output frames on the performance's own frame clock; each insert holds the middle frame
    n_out = t.size + int(round(shift / dt))
    t_out = t[0] + dt * np.arange(n_out)
    knots_out, knots_perf, s = [t[0]], [t[0]], 0.0
    for m, extra, _ in inserts:
        knots_out += [m + s, m + s + extra]
        knots_perf += [m, m]
        s += extra
    knots_out.append(t[-1] + s)
    knots_perf.append(t[-1])
    t_perf = np.interp(t_out, knots_out, knots_perf)
    # resample every channel at once: fractional frame index into the performance
    idx = np.interp(t_perf, t, np.arange(t.size))
    i0 = np.floor(idx).astype(int).clip(0, t.size - 1)
    i1 = np.minimum(i0 + 1, t.size - 1)
    f = (idx - i0)[:, None]
    w = perf.weights[i0] * (1 - f) + perf.weights[i1] * f
    warped = Performance(t_out, w, perf.source, perf.kind, dict(perf.info))
    if audio is not None:
        samples, sr = audio
        pieces, prev = [], 0
        for m, extra, gap in inserts:
            cut = int(round(m * sr))
            pieces += [samples[prev:cut], _room_tone(samples, sr, gap, extra)]
            prev = cut
        pieces.append(samples[prev:])
        audio = (np.concatenate(pieces), sr)
    out_times, s = [], 0.0
    for m, extra, _ in inserts:
        out_times.append((float(m + s), float(extra)))
        s += extra
    return warped, audio, t_perf, out_times


def gasp_jaw(intensity, x):
    """jawOpen of an inhalation gasp of `intensity` (0..1) at x (0..1) of its duration."""
    return (GASP_JAW[0] + (GASP_JAW[1] - GASP_JAW[0]) * intensity) * np.sin(np.pi * np.asarray(x, float))


def combine(speech, effort, a, gasp, weights: LayerWeights) -> np.ndarray:
    """The rules of the module docstring on frames (F, 52) of speech and effort (ARKIT_NAMES
    order), speech weight a (F,) and gasp jaw (F,); one code path offline and live."""
    from winded.retarget import ARKIT_INDEX

    a = np.asarray(a, float)[:, None]
    out = np.array(speech, dtype=float)
    mouth = _arkit_idx(MOUTH_SHAPES)
    out[:, mouth] = a * speech[:, mouth] + (1 - a) * weights.breath * effort[:, mouth]
    group_w = {n: weights.brows for n in UPPER_SHAPES if n.startswith("brow")}
    group_w.update({n: weights.squint for n in UPPER_SHAPES if "Squint" in n})
    group_w.update({n: weights.nose for n in UPPER_SHAPES if n.startswith("nose")})
    for n, w in group_w.items():
        j = ARKIT_INDEX[n]
        out[:, j] = speech[:, j] + w * effort[:, j]
    g = np.asarray(gasp, float) * weights.breath * (1 - a[:, 0])
    j = ARKIT_INDEX["jawOpen"]
    out[:, j] = np.maximum(out[:, j], g)
    for n in ("mouthLowerDownLeft", "mouthLowerDownRight"):
        out[:, ARKIT_INDEX[n]] = np.maximum(out[:, ARKIT_INDEX[n]], 0.4 * g)
    jc = ARKIT_INDEX["mouthClose"]
    out[:, jc] = np.minimum(out[:, jc], out[:, j])  # ARKit: mouthClose <= jawOpen
    return np.clip(out, 0.0, 1.0)


def _arkit_idx(names):
    from winded.retarget import ARKIT_INDEX
    return [ARKIT_INDEX[n] for n in names]


@dataclass
class LayeredTake:
    """The layered result, in the shape winded's exporters take (`table()`, `time_s`,
    `arkit_names`, `arkit_weights`) plus its breath cues."""

    time_s: np.ndarray
    arkit_weights: np.ndarray
    speech_weight: np.ndarray
    effort: dict
    cues: list
    meta: dict = field(default_factory=dict)
    performance_time_s: np.ndarray | None = None
    audio: tuple | None = None
    """The performance's audio on the output's timeline (warped when pauses grew), or None."""
    skeleton: object = None
    """The effort clip's skeleton when the effort was computed here (glb breathing bones)."""

    @property
    def arkit_names(self):
        from winded.retarget import ARKIT_NAMES
        return ARKIT_NAMES

    def table(self):
        from winded.export.curves import CurveTable

        cols, units = {"speech_weight": self.speech_weight}, {"speech_weight": "1"}
        if self.performance_time_s is not None:
            cols["performance_time_s"], units["performance_time_s"] = self.performance_time_s, "s"
        for k, (v, u) in self.effort.items():
            cols[k], units[k] = v, u
        for j, n in enumerate(self.arkit_names):
            cols[f"arkit_{n}"], units[f"arkit_{n}"] = self.arkit_weights[:, j], "1"
        return CurveTable(time_s=self.time_s, columns=cols, units=units, meta=self.meta)


EFFORT_COLUMNS = ("hr_bpm", "nhr", "respiration_rate_bpm", "ventilation_l_min", "fatigue", "mouth_stretch",
                  "mouth_open", "eye_squint", "brows")


def layer(perf, effort, *, weights: LayerWeights = LayerWeights(), offset_s: float = 0.0, audio=None,
          grow_pauses: bool = True) -> LayeredTake:
    """Layer the effort session's face over the performance (rules in the module docstring)."""
    from winded.retarget import ARKIT_NAMES

    te = np.asarray(effort.time_s, float) - float(offset_s)
    missing = [c for c in EFFORT_COLUMNS + tuple(f"arkit_{n}" for n in ARKIT_NAMES) if c not in effort.columns]
    if missing:
        raise ParameterError(f"the effort session lacks {', '.join(missing[:4])}...; expected `winded animate` curves")
    col = lambda name: np.asarray(effort.columns[name], float)  # noqa: E731
    t_perf, grown = perf.time_s.copy(), []
    if grow_pauses:
        rr_all, ve_all = col("respiration_rate_bpm"), col("ventilation_l_min")
        tidal_all = ve_all / np.maximum(rr_all, 1e-6)
        perf, audio, t_perf, grown = lengthen_pauses(
            perf, lambda x: np.interp(x, te, rr_all), lambda x: np.interp(x, te, tidal_all), audio)
    t = perf.time_s
    if te[-1] < t[-1] - 1e-6 or te[0] > t[0] + 1e-6:
        raise ParameterError(f"the effort session covers {te[0]:.2f}-{te[-1]:.2f} s of the performance's "
                             f"0-{t[-1]:.2f} s; give a longer session or another --offset")
    res = lambda name: np.interp(t, te, col(name))  # noqa: E731
    eff = np.stack([res(f"arkit_{n}") for n in ARKIT_NAMES], axis=1)
    speech = perf.weights
    active, a = speech_activity(perf, audio)
    rr, nhr, ve = res("respiration_rate_bpm"), res("nhr"), res("ventilation_l_min")
    gaps = silences(active, t)
    cues = place_breaths(gaps, t, rr, nhr, ve / np.maximum(rr, 1e-6))
    gasp = np.zeros(t.size)
    for c in cues:
        if c.kind == "inhale":
            m = (t >= c.start_s) & (t < c.start_s + c.duration_s)
            gasp[m] = np.maximum(gasp[m], gasp_jaw(c.intensity, (t[m] - c.start_s) / c.duration_s))
    out = combine(speech, eff, a, gasp, weights)
    effort_cols = {c: (res(c), u) for c, u in (("hr_bpm", "1/min"), ("nhr", "1"), ("respiration_rate_bpm", "breaths/min"),
                                               ("fatigue", "1"), ("brows", "1 (-1 raised .. 1 lowered)"),
                                               ("eye_squint", "1"))}
    from winded.breath import BODY_CURVE_UNITS, breath_body_curves
    from winded.export.curves import CurveTable

    body = breath_body_curves(CurveTable(time_s=t, columns={"nhr": nhr}, units={"nhr": "1"}), cues)
    effort_cols.update({k: (v, BODY_CURVE_UNITS[k]) for k, v in body.items()})
    meta = {"layer": {"performance": perf.source, "kind": perf.kind, "offset_s": float(offset_s),
                      "weights": weights.__dict__, "silences_s": gaps,
                      "speech_fraction": float(active.mean()),
                      "pauses_grown": [{"at_s": m, "added_s": e} for m, e in grown],
                      "added_s": float(sum(e for _, e in grown))},
            "effort": dict(effort.meta or {})}
    return LayeredTake(time_s=t.copy(), arkit_weights=out, speech_weight=a, effort=effort_cols, cues=cues, meta=meta,
                       performance_time_s=t_perf, audio=audio)
