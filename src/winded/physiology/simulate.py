"""Per-frame physiology of a clip: `simulate(power_w_per_kg, time_s, person, ...)`.

The clip is integrated with `winded.physiology.heart.step` on blocks of at most
`BLOCK_S` = 0.5 s: each frame's power is held until the next frame, a block's input is the
work-preserving mean over its frames, and the state at every frame is interpolated linearly
between block ends.  Because `step` is exact for held input and the physiology time constants
are >= 2 s, the result is the same at 30, 60 or 120 fps (tests/test_heart.py) while one minute
at 60 fps costs 120 steps instead of 3600 (bench: `python bench/heart_accuracy.py --timing`).

Steering (`Steer`): sparse observed HR samples or artist NHR keyframes pull the model toward
them with a nudging correction n <- n + (1 - exp(-dt / tau)) (n_obs - n), tau = `tau_s`
(default 20 s: faster than the heart's own 40-70 s kinetics, slow enough that the model's
response to the motion still shows between samples).  Observations are interpolated between
samples closer than `max_gap_s` and held `hold_s` past the ends; elsewhere the model runs free.

Recording mode (`recording=`): a measured HR replaces the model's NHR wherever the recording
covers the timeline (recording time = clip time + `recording_offset_s`; dropouts are bridged
by interpolation up to 10 s), and VO2, breathing, energy, EPOC and fatigue follow from it.
"""
from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from winded import dsp
from winded.errors import InputError, ParameterError
from winded.physiology import epoc as _epoc
from winded.physiology import metabolic as _met
from winded.physiology.heart import HeartParams, HeartState, heart_params, initial_state, step
from winded.physiology.person import VO2_REST_ML_KG_MIN, Person, with_recorded_extremes

BLOCK_S = 0.5


@dataclass(frozen=True)
class Steer:
    """Sparse targets for the heart model: times (K,) s on the clip timeline and NHR (K,) 0..1."""
    time_s: np.ndarray
    nhr: np.ndarray
    tau_s: float = 20.0
    max_gap_s: float = 120.0
    hold_s: float = 30.0

    @classmethod
    def keyframes(cls, time_s, nhr, **kw) -> "Steer":
        """Artist keyframes of NHR (0..1).  Default tau 5 s: the curve meets the keys (within
        ~5 % of NHR against a model pulling the other way with its 40-70 s kinetics)."""
        kw.setdefault("tau_s", 5.0)
        t = np.asarray(time_s, dtype=float).ravel()
        v = np.asarray(nhr, dtype=float).ravel()
        if t.shape != v.shape or t.size == 0:
            raise ParameterError(f"steer keyframes need equal, non-empty times and values, got {t.size} and {v.size}")
        if np.any(~np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ParameterError("steer keyframe times must be finite and strictly increasing")
        if np.any(~((v >= 0) & (v <= 1))):
            raise ParameterError("steer NHR keyframes must be between 0 and 1")
        if kw.get("tau_s", 20.0) <= 0:
            raise ParameterError(f"steer tau_s must be > 0 s, got {kw['tau_s']}")
        return cls(t, v, **kw)

    @classmethod
    def from_hr(cls, time_s, hr_bpm, person: Person, **kw) -> "Steer":
        """Observed heart-rate samples (bpm); NaN samples are dropped."""
        t = np.asarray(time_s, dtype=float).ravel()
        hr = np.asarray(hr_bpm, dtype=float).ravel()
        if t.shape != hr.shape:
            raise ParameterError(f"steer HR samples need as many times as values, got {t.size} and {hr.size}")
        ok = np.isfinite(hr)
        nhr = np.clip((hr[ok] - person.hr_rest()) / (person.hr_max() - person.hr_rest()), 0.0, 1.0)
        kw.setdefault("tau_s", 20.0)  # observations are noisy: pull gently
        return cls.keyframes(t[ok], nhr, **kw)

    def observed(self, t):
        """Target NHR at times t (NaN where the model runs free)."""
        t = np.asarray(t, dtype=float)
        v = np.interp(t, self.time_s, self.nhr)
        j = np.clip(np.searchsorted(self.time_s, t), 1, max(len(self.time_s) - 1, 1))
        if len(self.time_s) > 1:
            gap = self.time_s[j] - self.time_s[j - 1]
            inside = (t >= self.time_s[0]) & (t <= self.time_s[-1]) & (gap <= self.max_gap_s)
        else:
            inside = np.zeros(t.shape, bool)
        near = np.min(np.abs(t[..., None] - self.time_s[None, :]), axis=-1) <= self.hold_s if t.size * self.time_s.size < 4_000_000 else inside
        return np.where(inside | near, v, np.nan)


@dataclass(frozen=True)
class PhysiologyFrame:
    """Derived quantities of one state, arrays (N,) (live mode; `frame(state, params)`)."""
    nhr: np.ndarray
    hr_bpm: np.ndarray
    vo2_ml_kg_min: np.ndarray
    vo2_pct_max: np.ndarray
    respiration_rate_bpm: np.ndarray
    ventilation_l_min: np.ndarray
    energy_kcal_min: np.ndarray
    energy_kcal: np.ndarray
    epoc_ml_kg: np.ndarray
    fatigue: np.ndarray


def frame(state: HeartState, params: HeartParams) -> PhysiologyFrame:
    """Everything the paper derives from NHR, for a state (N,)."""
    n = state.nhr
    vo2 = VO2_REST_ML_KG_MIN + state.vo2r * (params.vo2max_ml_kg_min - VO2_REST_ML_KG_MIN)  # own kinetics
    ve = _met.ventilation(vo2, params.mass_kg, params.lung)
    rr, _ = _met.breathing(ve, params.lung)
    return PhysiologyFrame(
        nhr=n, hr_bpm=params.hr_rest_bpm + n * (params.hr_max_bpm - params.hr_rest_bpm),
        vo2_ml_kg_min=vo2, vo2_pct_max=100.0 * vo2 / params.vo2max_ml_kg_min,
        respiration_rate_bpm=rr, ventilation_l_min=ve,
        energy_kcal_min=vo2 * params.mass_kg * 1e-3 * _epoc.KCAL_PER_L_O2, energy_kcal=state.energy_kcal,
        epoc_ml_kg=state.epoc_ml_kg, fatigue=_epoc.fatigue(state.epoc_ml_kg, state.strain, params.epoc_ref_ml_kg))


@dataclass(frozen=True)
class Physiology(PhysiologyFrame):
    """Per-frame physiology: the quantities of `PhysiologyFrame`, every array (F,) over the
    frames `time_s`, plus the state at the end.  Units in the names; NHR and fatigue 0..1."""
    time_s: np.ndarray
    final_state: HeartState
    model: str = "improved"
    source: str = "model"
    """'model', 'steered' or 'recording'."""
    hr_measured: np.ndarray | None = None
    """With a recording: 1 where HR was measured (short dropouts interpolated), 0 where modelled."""

    COLUMNS = (("nhr", ""), ("hr_bpm", "bpm"), ("vo2_ml_kg_min", "ml/kg/min"), ("vo2_pct_max", "%"),
               ("respiration_rate_bpm", "breaths/min"), ("ventilation_l_min", "L/min"),
               ("energy_kcal_min", "kcal/min"), ("energy_kcal", "kcal"), ("epoc_ml_kg", "ml/kg"),
               ("fatigue", ""))

    def columns(self) -> dict[str, np.ndarray]:
        return {name: getattr(self, name) for name, _ in self.COLUMNS}


def _as_time(time_s, f):
    t = np.asarray(time_s, dtype=float).ravel()
    if t.size != f:
        raise ParameterError(f"time_s must have one value per frame ({f}), got {t.size}")
    if f and (np.any(~np.isfinite(t)) or np.any(np.diff(t) <= 0)):
        raise ParameterError("time_s must be finite and strictly increasing")
    return t


def _recording_nhr(recording, offset_s, person: Person):
    """(times on the recording's clock, NHR) with dropouts removed."""
    t, hr = (recording.time_s, recording.hr_bpm) if hasattr(recording, "hr_bpm") else recording
    t = np.asarray(t, dtype=float)
    hr = np.asarray(hr, dtype=float)
    ok = np.isfinite(hr) & np.isfinite(t)
    if ok.sum() < 2:
        raise InputError(f"{getattr(recording, 'source', 'recording')}: fewer than 2 heart-rate samples")
    return t[ok] - float(offset_s), (hr[ok] - person.hr_rest()) / (person.hr_max() - person.hr_rest())


def simulate(power_w_per_kg, time_s, person: Person, *, model: str = "improved", steer: Steer | None = None,
             recording=None, recording_offset_s: float = 0.0, initial: HeartState | None = None,
             mets=None, params: HeartParams | None = None, work_known: bool = True,
             work_in_gaps: bool = False) -> Physiology:
    """Physiology of one character over a clip.

    power_w_per_kg : (F,) mechanical power per kg of body mass (winded.mechanics), W/kg >= 0,
        held from each frame to the next.  Or `mets` (F,): the work input directly in METs
        (ergometer or speed recordings, see winded.physiology.work).
    time_s : (F,) strictly increasing frame times, s (may be jittery).
    model : 'improved' (default, measures better: bench/heart_accuracy.py) or 'paper'.
    steer : `Steer` or (times, NHR keyframes): pulls the model toward sparse targets.
    recording : `HRRecording` or (time_s, hr_bpm): measured HR replaces the model where it covers
        the clip; recording time = clip time + recording_offset_s.
    initial : a `HeartState` (N=1) to continue from (default rest).
    params : fitted `HeartParams` (N=1) overriding the person's defaults.
    work_known : False when the input is not known work (a heart-rate recording alone: VO2 then
        follows the HR-inferred demand).
    work_in_gaps : with a recording, inside a gap longer than `MAX_BRIDGE_S` the model continues
        from the last measured state with the heart's last demand held (default), or from the
        work input (True: the work is itself recorded, e.g. a workout file).  Before the recording
        starts and after it ends the work input drives the model (the clip is then all there is).
    The result's `hr_measured` (F,) says, with a recording, where HR was measured (1, short
    dropouts interpolated) and where it was modelled (0).
    """
    source = "model"
    if recording is not None:  # one rule for HRmax/HRrest: the recording's extremes widen the chart
        person = with_recorded_extremes(person, recording.hr_bpm if hasattr(recording, "hr_bpm") else recording[1])
    if mets is not None:
        w = np.asarray(mets, dtype=float).ravel()
        kind = "mets"
    else:
        w = np.asarray(power_w_per_kg, dtype=float).ravel()
        kind = "power"
    f = w.size
    t = _as_time(time_s, f)
    if f == 0:
        raise ParameterError("simulate needs at least one frame")
    if np.any(~np.isfinite(w)) or np.any(w < 0):
        bad = int(np.flatnonzero(~(np.isfinite(w) & (w >= 0)))[0])
        raise ParameterError(f"{'mets' if kind == 'mets' else 'power_w_per_kg'}[{bad}] must be finite and >= 0, got {w[bad]!r}")
    p = params if params is not None else heart_params(person, model)
    if params is not None and recording is not None:
        p = p.with_values(hr_rest_bpm=person.hr_rest(), hr_max_bpm=person.hr_max())
    state = initial_state(1) if initial is None else initial.copy()
    t0_state = state.time_s.copy()
    if steer is not None and not isinstance(steer, Steer):
        steer = Steer.keyframes(*steer)

    bounds, block_dt = _blocks(t)
    obs = gain = hold = measured = None
    t_end = t[bounds[1:]]
    if recording is not None:
        rt, rn = _recording_nhr(recording, recording_offset_s, person)
        covered = _covered(rt, t_end)
        obs = np.where(covered, np.interp(t_end, rt, rn), np.nan)
        if not work_in_gaps:  # a long gap: from the last measured state, not the clip
            hold = ~covered & (t_end > rt[0]) & (t_end < rt[-1])
        measured = _covered(rt, t).astype(float)
        source = "recording"
    elif steer is not None:
        obs = steer.observed(t[bounds[:-1]] + 0.5 * block_dt)
        gain = -np.expm1(-block_dt / steer.tau_s)
        source = "steered"
    per, state = _integrate(w[None, :], t, bounds, block_dt, p, state, kind,
                            obs=None if obs is None else obs[None, :],
                            gain=None if gain is None else gain[None, :],
                            hold=None if hold is None else hold[None, :], work_known=work_known)
    out = _physiology(t, {k: v[0] for k, v in per.items()}, _ScalarParams(p), state, p.model, source,
                      t0_state[0])
    return out if measured is None else replace(out, hr_measured=measured)


MAX_BRIDGE_S = 10.0
"""Dropouts of a measured HR up to this long are interpolated (chest straps drop a few samples);
longer ones are gaps where the model runs."""


def _covered(rt, t):
    """Where times t lie inside the recording rt with no gap longer than MAX_BRIDGE_S around them."""
    j = np.clip(np.searchsorted(rt, t), 1, rt.size - 1)
    return (t >= rt[0]) & (t <= rt[-1]) & (rt[j] - rt[j - 1] <= MAX_BRIDGE_S)


def _blocks(t: np.ndarray):
    """Block boundaries (frame indices, (B+1,)) of at most BLOCK_S and block lengths (B,) s."""
    f = t.size
    cum = t - t[0]
    block_id = np.floor(cum / BLOCK_S + 1e-9).astype(np.int64)
    starts = np.flatnonzero(np.r_[True, block_id[1:] != block_id[:-1]])
    bounds = np.r_[starts, f - 1] if starts[-1] != f - 1 else starts
    bounds = dsp.unique(bounds)  # np.unique imports numpy.ma (0.1-0.4 s)
    return bounds, t[bounds[1:]] - t[bounds[:-1]]


_KEYS = ("nhr", "epoc_ml_kg", "energy_kcal", "strain", "drift", "mets_filtered", "vo2r", "vo2_fast", "vo2_slow", "nhr_lp", "demand")


def _interp_rows(t: np.ndarray, tb: np.ndarray, values: np.ndarray) -> np.ndarray:
    """np.interp(t, tb, row) for every row of values (N, B+1) at once, with np.interp's own
    arithmetic (slope (f1 - f0)/(x1 - x0) times (x - x0) plus f0; exact at the knots), so one
    character of a crowd gets the same numbers as `simulate` on its own."""
    if tb.size == 1:
        return np.repeat(values[:, :1], t.size, axis=1)
    j = np.clip(np.searchsorted(tb, t, side="right") - 1, 0, tb.size - 2)
    x0, x1 = tb[j], tb[j + 1]
    f0, f1 = values[:, j], values[:, j + 1]
    y = (f1 - f0) / (x1 - x0) * (t - x0) + f0
    y = np.where(t == x0, f0, y)
    y = np.where(t >= tb[-1], values[:, -1:], y)
    return np.where(t <= tb[0], values[:, :1], y)


def _integrate(w: np.ndarray, t: np.ndarray, bounds: np.ndarray, block_dt: np.ndarray, p: HeartParams,
               state: HeartState, kind: str, *, obs=None, gain=None, hold=None, work_known=True):
    """The one integration of `simulate` and crowds: N characters on one timeline.

    w : (N, F) power W/kg (kind 'power') or METs (kind 'mets') held from each frame to the next
    t : (F,) s; bounds, block_dt from `_blocks(t)`; p, state : (N,) parameters and start state
    obs, gain : (N, B) observed NHR per block (NaN = none) and steering gain, or None
    Returns ({key: (N, F)} state fields at every frame, final state)."""
    f = t.size
    nb = bounds.size - 1
    dts = np.diff(t)
    t0_state = state.time_s.copy()
    # work-preserving mean input per block (frame i's input held over [t_i, t_i+1))
    wdt = np.concatenate([np.zeros((w.shape[0], 1)), np.cumsum(w[:, :-1] * dts, axis=1)], axis=1)
    block_w = ((wdt[:, bounds[1:]] - wdt[:, bounds[:-1]]) / np.maximum(block_dt, 1e-12) if nb
               else np.zeros((w.shape[0], 0)))
    out = {k: np.empty((w.shape[0], nb + 1)) for k in _KEYS}
    for k in _KEYS:
        out[k][:, 0] = getattr(state, k)
    if kind == "power":  # convert once, vectorized (the conversion is per value, not stateful)
        from winded.physiology.work import mets_from_mechanical

        block_w = mets_from_mechanical(block_w, p.efficiency[:, None])
    block_dt = block_dt.tolist()
    for b in range(nb):
        kw = {"work_known": work_known}
        if hold is not None:
            kw["hold"] = hold[:, b]
        if obs is not None:
            kw["nhr_observed"] = obs[:, b]
            if gain is not None:
                kw["steer_gain"] = gain[:, b]
        state = step(state, None, block_dt[b], p, mets=block_w[:, b], **kw)
        for k in _KEYS:
            out[k][:, b + 1] = getattr(state, k)
    state.time_s = t0_state + (t[-1] - t[0]) if f else t0_state
    tb = t[bounds]
    return {k: _interp_rows(t, tb, out[k]) for k in _KEYS}, state


def _physiology(t, per: dict, params, final_state: HeartState, model: str, source: str,
                t0_s: float) -> Physiology:
    st = HeartState(time_s=t - t[0] + t0_s, **per)
    fr = frame(st, params)
    return Physiology(time_s=t, **_frame_values(fr), final_state=final_state, model=model, source=source)


def simulate_many(power_w_per_kg, time_s, persons, *, model: str = "improved",
                  params: HeartParams | None = None) -> list[Physiology]:
    """Physiology of N characters over one timeline in one vectorized step loop (crowds).

    power_w_per_kg : (N, F) W/kg >= 0, each row one character's input on the shared frames
    time_s : (F,) strictly increasing, s;  persons : N `Person`s (or `params` (N,) given)
    Each result equals `simulate(power_w_per_kg[i], time_s, persons[i], model=model)`
    (same blocks, same `step`, same interpolation; tests/test_crowd.py)."""
    w = np.asarray(power_w_per_kg, dtype=float)
    if w.ndim != 2 or w.shape[0] < 1:
        raise ParameterError(f"power_w_per_kg must be (N characters, F frames), got shape {w.shape}")
    t = _as_time(time_s, w.shape[1])
    if t.size == 0:
        raise ParameterError("simulate_many needs at least one frame")
    if np.any(~np.isfinite(w)) or np.any(w < 0):
        i, j = (int(x[0]) for x in np.nonzero(~(np.isfinite(w) & (w >= 0))))
        raise ParameterError(f"power_w_per_kg[{i}, {j}] must be finite and >= 0, got {w[i, j]!r}")
    p = params if params is not None else heart_params(list(persons), model)
    if p.n != w.shape[0]:
        raise ParameterError(f"{w.shape[0]} power rows for {p.n} characters; expected one row per character")
    bounds, block_dt = _blocks(t)
    per, final = _integrate(w, t, bounds, block_dt, p, initial_state(p.n), "power")
    st = HeartState(time_s=np.broadcast_to(t - t[0], w.shape), **per)
    fr = frame(st, _ColumnParams(p))  # (N, F) at once
    out = []
    for i in range(p.n):  # split into per-character results (slicing only)
        one = HeartState(**{f.name: getattr(final, f.name)[i:i + 1].copy() for f in fields(HeartState)})
        out.append(Physiology(time_s=t, **{k: v[i] for k, v in _frame_values(fr).items()}, final_state=one,
                              model=p.model, source="model"))
    return out


def _frame_values(fr: PhysiologyFrame) -> dict:
    return {f.name: getattr(fr, f.name) for f in fields(PhysiologyFrame)}


class _ScalarParams:
    """The few parameter fields `frame` reads, as scalars (broadcast over frames)."""

    def __init__(self, p: HeartParams, i: int = 0):
        for k in ("hr_rest_bpm", "hr_max_bpm", "vo2max_ml_kg_min", "mass_kg", "epoc_ref_ml_kg"):
            setattr(self, k, float(getattr(p, k)[i]))
        self.lung = {k: float(v[i]) for k, v in p.lung.items()}



class _ColumnParams:
    """The fields `frame` reads, as (N, 1) columns (broadcast over the frames of each row)."""

    def __init__(self, p: HeartParams):
        for k in ("hr_rest_bpm", "hr_max_bpm", "vo2max_ml_kg_min", "mass_kg", "epoc_ref_ml_kg"):
            setattr(self, k, np.asarray(getattr(p, k), dtype=float)[:, None])
        self.lung = {k: np.asarray(v, dtype=float)[:, None] for k, v in p.lung.items()}
