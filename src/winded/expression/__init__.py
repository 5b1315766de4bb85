"""Expression stage: the face of effort from mechanics and physiology.

Public surface:
- `COMPONENTS`: ("mouth_stretch", "mouth_open", "eye_squint", "brows")
- `express(mechanics, physiology, character, *, engine=None, seed=None) -> Expression`
- `express_many(mechanics_list, physiology_list, characters, *, engine=None) -> [Expression]`
  for N characters on the same frames (a crowd): one pass of the same code with a character
  axis; member i equals `express(mechanics_list[i], physiology_list[i], characters[i])`.
  `express` is its one-character case.
- `StreamingExpression(character, *, engine=None, body_mass_kg, displaced_mass_kg)` with
  `.push(mechanics_frame, physiology_frame, dt_s) -> ExpressionFrame`, for live input;
  it runs the same rules, events and filters code as `express`, one frame per block.
- Engines: "rules" (the default, `rules.RulesParams`) or the path of a face model trained by
  `winded fit-face` (`learned.FaceModel`, `load_face_model`, `fit_face`).

Order of operations per block of frames: engine -> raw components -> outlier filter and
rate limit (`filters`) -> expressiveness (per component scale) -> clip to range.  Events
(`events`) come from the fatigue and respiration terms of the rules, whichever engine draws
the components, since the paper's event observations are rules.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from winded import dsp  # np.median / np.percentile import numpy.ma (0.1-0.4 s)
from winded.errors import InputError, ParameterError, check_range
from winded.expression.events import EVENTS, EventGenerator, EventParams, event_rates_per_s
from winded.expression.filters import StreamingHampel, hampel, rate_limit
from winded.expression.rules import REGIONS, RulesParams, RulesState, rules_block

COMPONENTS = ("mouth_stretch", "mouth_open", "eye_squint", "brows")
COMPONENT_RANGES = ((0.0, 1.0), (0.0, 1.0), (0.0, 1.0), (-1.0, 1.0))

__all__ = ["COMPONENTS", "COMPONENT_RANGES", "EVENTS", "Expression", "ExpressionFrame", "FilterParams",
           "RulesParams", "EventParams", "StreamingExpression", "express", "express_many", "FaceModel", "fit_face",
           "load_face_model"]


@dataclass(frozen=True)
class FilterParams:
    """Clean-output settings (see `filters`)."""

    hampel_half_window_s: float = 0.04
    """Half width of the outlier window: 5 frames at 120 fps, 2 at 60, 1 at 30 (at least 1).
    Removes spikes of one or two frames, the 'jumps' the paper saw."""
    hampel_n_sigma: float = 3.0
    """Outlier threshold in robust standard deviations (the usual Hampel choice)."""
    hampel_min_jump: float = 0.1
    """A sample within 0.1 of its window median is never an outlier (10 % of a component's
    range): smooth rule output has a MAD near 0."""
    max_rate_per_s: float = 5.0
    """Fastest change of a component, full range per second: 0 -> 1 in 0.2 s.  Blinks, the
    fastest facial action, close in about 0.1 s (VanderWerf et al. 2003, J Neurophysiol
    89:2784); spontaneous expression onsets take about 0.5 s (Schmidt, Ambadar, Cohn & Reed
    2006, J Nonverbal Behav 30:37).  Effort expressions are never faster than a blink."""

    def __post_init__(self):
        check_range("FilterParams.hampel_half_window_s", self.hampel_half_window_s, 0, 2, unit="s")
        check_range("FilterParams.hampel_n_sigma", self.hampel_n_sigma, 0.5, 100)
        check_range("FilterParams.hampel_min_jump", self.hampel_min_jump, 0, 2)
        check_range("FilterParams.max_rate_per_s", self.max_rate_per_s, 0.01, 1e4, unit="/s")

    def half_window(self, dt_s: float) -> int:
        return max(1, int(round(self.hampel_half_window_s / dt_s)))


@dataclass(frozen=True)
class Expression:
    """The face of effort over F frames.

    time_s : (F,) s
    components : (F, 4) in COMPONENTS order; mouth_stretch, mouth_open, eye_squint 0..1,
                 brows -1..1 (+ lowered by effort, - raised by fatigue); expressiveness applied
    events : {"breath_puff": (F,), "gulp": (F,)} pulses 0..1
    breath_cycle : (F,) extra jaw opening of each mouth breath, 0..1 (0 while nose-breathing);
                   not included in components' mouth_open, `retarget.to_arkit` adds it to jawOpen
    event_times : {name: [s, ...]} start of each event
    terms : {name: (F,)} the rules' internal terms (exertion, strain, fatigue, respiration,
            mouth_breathing, ...), for plots and checks
    engine : "rules" or the model path
    """

    time_s: np.ndarray
    components: np.ndarray
    events: dict
    breath_cycle: np.ndarray
    event_times: dict
    terms: dict = field(default_factory=dict)
    engine: str = "rules"

    def component(self, name: str) -> np.ndarray:
        return self.components[:, COMPONENTS.index(name)]


@dataclass(frozen=True)
class ExpressionFrame:
    """One live frame: components (4,), events {name: float}, breath_cycle float,
    fired: names of events that started this frame."""

    components: np.ndarray
    events: dict
    breath_cycle: float
    fired: tuple


_MODEL_CACHE: dict = {}


def _resolve_engine(engine):
    """'rules' -> None; a path -> its FaceModel (cached by path and modification time)."""
    if engine is None or engine == "rules":
        return None
    from winded.expression.learned import FaceModel, load_face_model

    if isinstance(engine, FaceModel):
        return engine
    path = Path(engine)
    if not path.exists():
        raise ParameterError(f"expression engine must be 'rules' or a face-model JSON file; {engine!r} does not exist")
    key = (str(path.resolve()), path.stat().st_mtime_ns)
    if key not in _MODEL_CACHE:
        _MODEL_CACHE.clear()
        _MODEL_CACHE[key] = load_face_model(path)
    return _MODEL_CACHE[key]


def _region_matrix(power_w_by_region, n: int, source: str) -> np.ndarray:
    try:
        cols = [np.broadcast_to(np.asarray(power_w_by_region[r], dtype=float), (n,)) for r in REGIONS]
    except KeyError as e:
        raise InputError(f"{source}: power_w_by_region lacks region {e.args[0]!r}; expected {', '.join(REGIONS)}") from None
    return np.stack(cols, axis=1)


def _check_finite(name, values):
    v = np.asarray(values, dtype=float)
    bad = ~np.isfinite(v)
    if bad.any():
        i = int(np.flatnonzero(bad.reshape(len(v), -1).any(axis=1))[0]) if v.ndim else 0
        raise InputError(f"{name} is not finite at frame {i} ({v.reshape(len(v), -1)[i].tolist() if v.ndim else v}); "
                         "expected finite numbers")


def _check_finite_members(name, values, label):
    """values : (F, N, ...) for N members; the error names the first bad member and frame."""
    bad = ~np.isfinite(values)
    if bad.any():
        j = int(np.flatnonzero(bad.reshape(bad.shape[0], bad.shape[1], -1).any(axis=(0, 2)))[0])
        _check_finite(label(j) + name, values[:, j])


def _check_members(name, values, low, high, unit, label):
    """check_range over N members' values (a list); the error names the first member out of
    range and shows its value as given."""
    try:
        v = np.asarray(values, dtype=float)
        bad = np.flatnonzero(~((v >= low) & (v <= high)))  # also NaN
    except (TypeError, ValueError):  # not numbers: check_range says which
        bad = range(len(values))
    for j in bad:
        check_range(label(j) + name, values[j], low, high, unit=unit)


def _get(obj, name):
    return obj[name] if isinstance(obj, dict) else getattr(obj, name)


def _single(j):
    return ""


class _Core:
    """Engine + events + filters with all their state for N characters on the same frames
    (N = 1 for `express` and `StreamingExpression`); `block` runs n frames of all of them.
    Arrays are frames first: inputs (n, N), regions (n, N, 4); outputs (n, N, 4) and (n, N).
    A learned engine predicts one character's features, so it runs with N = 1 only."""

    def __init__(self, characters, *, engine, seeds, body_mass_kg, displaced_mass_kg, params, event_params,
                 filter_params, causal: bool, dt_nominal_s: float, label=_single):
        self.characters = list(characters)
        self.params = params or RulesParams()
        self.event_params = event_params or EventParams()
        self.filter_params = filter_params or FilterParams()
        first = self.characters[0]
        self.model = _resolve_engine(first.engine if engine is None else engine)
        if self.model is not None and len(self.characters) > 1:
            raise ParameterError("a learned face model runs one character at a time")  # express_many splits them off
        self.engine_name = "rules" if self.model is None else str(first.engine if engine is None else engine)
        self.seeds = [c.seed if s is None else int(s) for c, s in zip(self.characters, seeds)]
        _check_members("body mass", body_mass_kg, 1, 1000, "kg", label)
        # displaced = body + loads; allow rounding of a segment-mass sum just below the body mass
        _check_members("displaced mass", displaced_mass_kg, 1, 2000, "kg", label)
        body = np.asarray(body_mass_kg, dtype=float)
        displaced = np.asarray(displaced_mass_kg, dtype=float)
        light = displaced < body * (1 - 1e-6)
        if light.any():
            j = int(np.flatnonzero(light)[0])
            raise ParameterError(f"{label(j)}displaced mass ({displaced_mass_kg[j]} kg) must be at least the body "
                                 f"mass ({body_mass_kg[j]} kg): it is the body plus its loads")
        self.body_mass_kg = body
        self.displaced_mass_kg = np.maximum(displaced, body)
        self.training_level = np.array([c.person.training_level for c in self.characters], dtype=float)
        self.state = RulesState()
        self.events = EventGenerator(self.event_params, self.seeds)
        self.expr = np.array([c.expressiveness for c in self.characters], dtype=float)  # (N, 4)
        self.causal = causal
        self.h = self.filter_params.half_window(dt_nominal_s)
        self.hampel_live = StreamingHampel(4 * len(self.characters), half_window=self.h,
                                           n_sigma=self.filter_params.hampel_n_sigma,
                                           min_jump=self.filter_params.hampel_min_jump) if causal else None
        self.last_out = None

    def block(self, time_s, dt_s, power_w, regions, nhr, rr, epoc, *, features=None):
        raw, terms = rules_block(power_w, regions, nhr, rr, epoc, dt_s,
                                 body_mass_kg=self.body_mass_kg, displaced_mass_kg=self.displaced_mass_kg,
                                 training_level=self.training_level, params=self.params, state=self.state)
        mouth_breathing = terms["mouth_breathing"]
        if self.model is not None:
            raw = self.model.predict(features)
            lo = np.array([r[0] for r in COMPONENT_RANGES])
            hi = np.array([r[1] for r in COMPONENT_RANGES])
            raw = np.clip(raw, lo, hi)[:, None, :]
            mouth_breathing = np.clip(raw[:, :, 1] / max(self.params.open_max, 1e-9), 0.0, 1.0)
        n, N = raw.shape[:2]
        raw = raw.reshape(n, N * 4)  # the filters see 4 N independent channels
        fp = self.filter_params
        if self.hampel_live is not None and n == 1:  # live: one frame per push
            clean = self.hampel_live.push(raw[0])[0][None, :]
        else:  # offline: centred window, or trailing (causal) to reproduce the live filter
            clean, _ = hampel(raw, half_window=self.h, n_sigma=fp.hampel_n_sigma, min_jump=fp.hampel_min_jump,
                              lookahead=0 if self.causal else None)
        clean = rate_limit(clean, fp.max_rate_per_s * np.asarray(dt_s, dtype=float), y0=self.last_out)
        if len(clean):
            self.last_out = clean[-1].copy()
        comps = clean.reshape(n, N, 4) * self.expr
        comps[..., :3] = np.clip(comps[..., :3], 0.0, 1.0)
        comps[..., 3] = np.clip(comps[..., 3], -1.0, 1.0)
        puff, gulp = event_rates_per_s(terms["fatigue"], terms["respiration"], self.event_params)
        pulses, times, cycle = self.events.run(time_s, dt_s, {"breath_puff": puff, "gulp": gulp}, rr)
        breath = np.clip(self.params.breath_depth * mouth_breathing * cycle * self.expr[:, 1], 0.0, 1.0)
        terms = dict(terms, mouth_breathing=mouth_breathing)
        return comps, pulses, times, breath, terms


def _dt_array(time_s: np.ndarray, nominal: float | None) -> np.ndarray:
    F = len(time_s)
    if F == 0:
        return np.zeros(0)
    d = np.diff(time_s)
    if np.any(d <= 0):
        i = int(np.flatnonzero(d <= 0)[0])
        raise InputError(f"time_s must increase; frame {i + 1} is at {time_s[i + 1]} s after {time_s[i]} s")
    first = nominal if nominal else (float(dsp.median(d)) if F > 1 else 1 / 60)
    return np.concatenate(([first], d))


def features_from(mechanics, physiology) -> np.ndarray:
    """Inputs of the learned engine, (F, 4): mechanical work over the trailing window (J),
    mechanical power (W), NHR (0..1), EPOC (ml/kg) -- the paper's best feature set (3.3.2)."""
    return np.stack([np.asarray(mechanics.work_j, float), np.asarray(mechanics.power_w, float),
                     np.asarray(physiology.nhr, float), np.asarray(physiology.epoc_ml_kg, float)], axis=1)


def express(mechanics, physiology, character, *, engine=None, seed=None, params: RulesParams | None = None,
            event_params: EventParams | None = None, filter_params: FilterParams | None = None,
            causal: bool = False) -> Expression:
    """Expression components and events for a whole clip.

    mechanics : winded.mechanics.Mechanics (power_w, power_w_by_region, work_j, body_mass_kg,
                displaced_mass_kg, time_s)
    physiology : winded.physiology.Physiology on the same frames (nhr, respiration_rate_bpm,
                 epoc_ml_kg)
    character : winded.character.Character (expressiveness, training level, engine, seed)
    engine : None = character.engine; "rules"; or a face-model JSON path
    seed : None = character.seed
    causal : True = the live filter (trailing outlier window), to compare with
             `StreamingExpression`; default False uses a centred window (no lag offline)
    """
    return _express_members([mechanics], [physiology], [character], engine=engine, seeds=[seed], params=params,
                            event_params=event_params, filter_params=filter_params, causal=causal)[0]


def express_many(mechanics_list, physiology_list, characters, *, engine=None, params: RulesParams | None = None,
                 event_params: EventParams | None = None, filter_params: FilterParams | None = None,
                 causal: bool = False) -> list:
    """`express` for N characters on the same frames (a crowd), in one vectorized pass.

    mechanics_list, physiology_list, characters : N of each, member i = (mechanics_list[i],
        physiology_list[i], characters[i]); every member on the same time_s
    engine, params, event_params, filter_params, causal : as `express`, for every member
    Returns N Expressions; Expression i equals `express(mechanics_list[i], physiology_list[i],
    characters[i], ...)` (the same numbers in tests/test_expression_many.py and bench/crowd.py;
    at most rounding).  Each member keeps its own seeded event stream.
    Members whose engine is a learned face model run one by one (the model predicts per
    character); the rules members run together.  Errors name the member index.
    """
    mechs, physs, chars = list(mechanics_list), list(physiology_list), list(characters)
    n = len(chars)
    if n == 0:
        raise InputError("express_many: no characters; expected at least one member")
    if len(mechs) != n or len(physs) != n:
        raise InputError(f"express_many: {len(mechs)} mechanics, {len(physs)} physiology and {n} characters; "
                         "expected one of each per member")
    t0 = np.asarray(mechs[0].time_s, dtype=float)
    for i, m in enumerate(mechs[1:], start=1):  # one timeline for all: check before any work
        if m.time_s is mechs[0].time_s:  # a crowd's members share one array
            continue
        t = np.asarray(m.time_s, dtype=float)
        if not np.array_equal(t, t0):
            span = lambda a: f"{a[0]:.3f}-{a[-1]:.3f} s" if len(a) else "empty"  # noqa: E731
            raise InputError(f"member {i}: mechanics has {len(t)} frames ({span(t)}) but member 0 has {len(t0)} "
                             f"({span(t0)}); express_many expects every member on the same frames")
    kw = dict(engine=engine, params=params, event_params=event_params, filter_params=filter_params, causal=causal)
    learned = [i for i, c in enumerate(chars) if _resolve_engine(c.engine if engine is None else engine) is not None]
    rules = sorted(set(range(n)) - set(learned))
    out = [None] * n
    # members in groups of about _GROUP_VALUES values per array: the dozens of passes over each
    # array then run in cache (measured: 0.65 ms a member in groups of 16-64 at 1806 frames,
    # 1.0 ms in one group of 512), and the (F, n, 4) arrays stay under numpy's 4 MiB
    # huge-page size, whose first touch is slow on the shared machine (winded.crowd)
    group = max(1, min(len(rules), _GROUP_VALUES // max(len(t0), 1)))
    for a in range(0, len(rules), group):
        part = rules[a:a + group]
        done = _express_members([mechs[i] for i in part], [physs[i] for i in part], [chars[i] for i in part],
                                seeds=[None] * len(part), label=lambda j, part=part: f"member {part[j]}: ", **kw)
        for i, e in zip(part, done):
            out[i] = e
    for i in learned:
        out[i] = _express_members([mechs[i]], [physs[i]], [chars[i]], seeds=[None],
                                  label=lambda j, i=i: f"member {i}: ", **kw)[0]
    return out


_GROUP_VALUES = 65_536


def _express_members(mechs, physs, chars, *, engine, seeds, params, event_params, filter_params, causal,
                     label=_single) -> list:
    """The offline path for N members on the same frames (their time_s already checked equal
    by express_many); `label(j)` prefixes member j's error messages."""
    t = np.asarray(mechs[0].time_s, dtype=float)
    F = len(t)
    for j, ph in enumerate(physs):
        pt = np.asarray(ph.time_s, dtype=float)
        if len(pt) != F or (F and abs(pt[0] - t[0]) > 1e-6 or F and abs(pt[-1] - t[-1]) > 1e-6):
            raise InputError(f"{label(j)}physiology has {len(pt)} frames ({pt[0] if len(pt) else 0:.3f}-{pt[-1] if len(pt) else 0:.3f} s) "
                             f"but mechanics has {F} ({t[0] if F else 0:.3f}-{t[-1] if F else 0:.3f} s); expected the same frames")
    if F == 0:
        raise InputError(f"{label(0)}mechanics has no frames; expected at least one")
    nominal = [getattr(m, "dt_s", None) for m in mechs]
    for j, d in enumerate(nominal):
        if d != nominal[0]:
            raise InputError(f"{label(j)}mechanics.dt_s is {d} s but {nominal[0]} s for the first member; "
                             "expected the same frames")
    dt = _dt_array(t, nominal[0])
    core = _Core(chars, engine=engine, seeds=seeds, body_mass_kg=[m.body_mass_kg for m in mechs],
                 displaced_mass_kg=[m.displaced_mass_kg for m in mechs], params=params, event_params=event_params,
                 filter_params=filter_params, causal=causal, dt_nominal_s=float(dsp.median(dt)), label=label)
    N = len(chars)
    cols = []
    for j, m in enumerate(mechs):
        try:
            cols.extend(np.broadcast_to(np.asarray(m.power_w_by_region[r], dtype=float), (F,)) for r in REGIONS)
        except KeyError as e:
            raise InputError(f"{label(j)}mechanics: power_w_by_region lacks region {e.args[0]!r}; "
                             f"expected {', '.join(REGIONS)}") from None
    # (members, F) rows then one blocked transpose: 6x faster than stacking along axis 1
    regions = np.array(cols).T.copy().reshape(F, N, 4)
    frames = lambda objs, name: np.array([np.asarray(getattr(o, name), dtype=float) for o in objs]).T.copy()  # noqa: E731
    power = frames(mechs, "power_w")
    _check_finite_members("mechanics.power_w", power, label)
    _check_finite_members("mechanics.power_w_by_region", regions, label)
    phys = {name: frames(physs, name) for name in ("nhr", "respiration_rate_bpm", "epoc_ml_kg")}
    for name, v in phys.items():
        _check_finite_members(f"physiology.{name}", v, label)
    feats = features_from(mechs[0], physs[0]) if core.model is not None else None
    if feats is not None:
        _check_finite("mechanics.work_j", feats[:, 0])
    comps, pulses, times, breath, terms = core.block(t, dt, power, regions, phys["nhr"], phys["respiration_rate_bpm"],
                                                     phys["epoc_ml_kg"], features=feats)
    return [Expression(time_s=t, components=comps[:, j], events={k: v[:, j] for k, v in pulses.items()},
                       breath_cycle=breath[:, j], event_times={k: v[j] for k, v in times.items()},
                       terms={k: v[:, j] for k, v in terms.items()}, engine=core.engine_name)
            for j in range(N)]


class StreamingExpression:
    """Live expression, one frame per `push`, same code as `express(..., causal=True)`.

    character : Character;  engine : None = character.engine
    body_mass_kg, displaced_mass_kg : of the body model (displaced includes the loads)
    dt_nominal_s : expected frame time, sets the outlier window length (default 1/60 s)
    """

    def __init__(self, character, *, engine=None, body_mass_kg: float, displaced_mass_kg: float,
                 seed=None, params: RulesParams | None = None, event_params: EventParams | None = None,
                 filter_params: FilterParams | None = None, dt_nominal_s: float = 1 / 60):
        check_range("dt_nominal_s", dt_nominal_s, 1e-4, 10, unit="s")
        self._core = _Core([character], engine=engine, seeds=[seed], body_mass_kg=[body_mass_kg],
                           displaced_mass_kg=[displaced_mass_kg], params=params, event_params=event_params,
                           filter_params=filter_params, causal=True, dt_nominal_s=dt_nominal_s)
        self.time_s = None

    def push(self, mechanics_frame, physiology_frame, dt_s: float) -> ExpressionFrame:
        """mechanics_frame: power_w, power_w_by_region {region: W}, work_j;
        physiology_frame: nhr, respiration_rate_bpm, epoc_ml_kg (attributes or dict keys);
        dt_s: time since the previous frame, s (0 = a repeated timestamp: nothing advances)."""
        dt_s = check_range("dt_s", dt_s, 0, 60, unit="s")
        self.time_s = 0.0 if self.time_s is None else self.time_s + dt_s
        power = np.array([[float(_get(mechanics_frame, "power_w"))]])  # (1 frame, 1 character)
        regions = _region_matrix(_get(mechanics_frame, "power_w_by_region"), 1, "mechanics frame")[:, None, :]
        nhr = np.array([[float(_get(physiology_frame, "nhr"))]])
        rr = np.array([[float(_get(physiology_frame, "respiration_rate_bpm"))]])
        epoc = np.array([[float(_get(physiology_frame, "epoc_ml_kg"))]])
        for name, v in (("power_w", power), ("power_w_by_region", regions), ("nhr", nhr),
                        ("respiration_rate_bpm", rr), ("epoc_ml_kg", epoc)):
            _check_finite(f"live frame {name}", v)
        feats = None
        if self._core.model is not None:
            feats = np.array([[float(_get(mechanics_frame, "work_j")), power[0, 0], nhr[0, 0], epoc[0, 0]]])
        comps, pulses, times, breath, _ = self._core.block(np.array([self.time_s]), np.array([dt_s]), power,
                                                           regions, nhr, rr, epoc, features=feats)
        return ExpressionFrame(components=comps[0, 0], events={k: float(v[0, 0]) for k, v in pulses.items()},
                               breath_cycle=float(breath[0, 0]), fired=tuple(k for k, v in times.items() if v[0]))


def __getattr__(name):  # the learned engine imports scikit-learn only when used
    if name in ("FaceModel", "fit_face", "load_face_model"):
        from winded.expression import learned

        return getattr(learned, name)
    raise AttributeError(name)
