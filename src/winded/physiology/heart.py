"""Heart models and the one step function of the physiology stage.

State and parameters are plain numpy arrays of shape (N,) (N characters), so one character,
a crowd and a live stream share the code.  `step` is exact for an input held constant over
the step, so results do not depend on the step length (checked in tests/test_heart.py):

paper model (Boukhalfi et al. 3.3.1), w in METs (see `winded.physiology.work`), one rule
step = `PAPER_STEP_S` = 1 s (the 1 Hz sampling of the heart-rate monitors the rule was
fitted on; chosen by measurement, docs/physiology.md):

    dn/dt = c_inc (w - t_root) (1 - n)^2 / 1 s    (w > t_root)
    dn/dt = c_dec (w - t_root) n^2 / 1 s          (w <= t_root)

integrated exactly over a step dt with constant w:
    1/(1 - n1) = 1/(1 - n0) + k dt      and      1/n1 = 1/n0 + k' dt
which keeps n in [0, 1] for any dt.

improved model: first-order relaxation toward an effort-dependent steady state

    n_ss = clip(%VO2R_demand + drift, 0, 1)    (Swain & Leutholtz 1997: %HRR = %VO2R)
    dn/dt = (n_ss - n) / tau,  tau = tau_on (rising) or tau_off (falling)
    d(drift)/dt = (g max(%VO2R - 0.5, 0) - drift) / 420 s     (slow component, DESIGN.md 4)

with tau_on shorter at low targets (vagal phase 8-27 s vs sympathetic 33-70 s), tau_off
growing with the EPOC accumulated so far (the paper's "recovery time grows with effort
intensity") and every constant scaled by the training level (VO2max through Jackson's
equation, +-4 %/class on the time constants, drift gain -8 %/class).  Integrated exactly:
n1 = n_ss + (n0 - n_ss) exp(-dt / tau).

The input (METs) first passes a causal first-order low-pass (tau 2 s, exact for held input)
so that within-stride oscillations of motion power do not act through the nonlinearity.

Oxygen uptake has its own kinetics (`winded.physiology.metabolic`): the state carries VO2 as a
fraction of the VO2 reserve (`vo2r`), relaxing with tau_vo2 toward the demand (from the work,
from the heart rate by inverting the heart's response, or both), a low-pass of NHR (`nhr_lp`)
for that inversion and the last work demand (`demand`, held through long gaps of a recording).
EPOC is driven by the demand's intensity (so it rises only with effort and is repaid whenever
the demand is below the Firstbeat threshold), energy by the VO2 taken up.
"""
from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from winded.errors import ParameterError
from winded.physiology import epoc as _epoc
from winded.physiology import metabolic as _met
from winded.physiology.person import VO2_REST_ML_KG_MIN, Person
from winded.physiology.work import DEFAULT_EFFICIENCY, MAX_METS, mets_from_mechanical

MODELS = ("improved", "paper")
PAPER_STEP_S = 1.0
"""Length of one application of the paper's rule, s (measured choice, docs/physiology.md)."""
INPUT_TAU_S = 2.0
"""Low-pass of the work input before the heart model, s."""
DRIFT_TAU_S = 420.0
"""Slow-component time constant (DESIGN.md section 4: slow component tau about 420 s)."""
DRIFT_ONSET = 0.5
"""%VO2R above which cardiovascular drift builds (drift is negligible in light exercise)."""

# Improved-model constants fitted on the shared FIT recordings: medians of the five
# leave-one-recording-out fits of bench/heart_accuracy.py (tau_on 45-57 s, tau_off 84-112 s;
# docs/physiology.md).  Onset/offset time constants lie in the
# published ranges (DESIGN.md 4: onset 8-27 s vagal, 33-70 s sympathetic, offset 96-120 s).
IMPROVED_TAU_ON_S = 48.8
IMPROVED_TAU_OFF_S = 102.1
IMPROVED_DRIFT_GAIN = 0.25
"""Drift of NHR per unit %VO2R above DRIFT_ONSET.  Physiology: HR drifts ~10 % between 10 and
60 min of moderate exercise (cardiovascular drift, Coyle & Gonzalez-Alonso 2001); 0.25 gives
+5-8 bpm over 30 min at 75 %.  Measured left-one-recording-out on the shared recordings
(bench/heart_accuracy.py inputs): pooled RMSE 7.32 % HRR at 0, 7.25 % at 0.25, 7.42 % at 0.5."""
TAU_ON_LOW_FRACTION = 0.4
"""tau_on at a near-zero target, as a fraction of tau_on at a maximal target (vagal vs sympathetic)."""
EPOC_REPAY_GAIN = 1.0
"""Share of the EPOC repayment rate k(I) E counted in the heart's steady-state demand."""


def paper_coefficients(training_level):
    """(t_root METs, c_inc, c_dec) from the paper's linear laws in the training level."""
    tl = np.asarray(training_level, dtype=float)
    return 7.13 + 0.42 * tl, 0.0056 - 0.00043 * tl, 0.0009 + 0.00025 * tl


@dataclass(frozen=True)
class HeartParams:
    """Per-character parameters, each an array (N,).  Build with `heart_params`."""
    model: str
    hr_rest_bpm: np.ndarray
    hr_max_bpm: np.ndarray
    vo2max_ml_kg_min: np.ndarray
    mass_kg: np.ndarray
    training_level: np.ndarray
    efficiency: np.ndarray
    """Apparent mechanical efficiency: W/kg of motion power -> METs."""
    t_root: np.ndarray
    """Paper: threshold, METs."""
    c_inc: np.ndarray
    c_dec: np.ndarray
    tau_on_s: np.ndarray
    """Improved: onset time constant at a maximal target, s."""
    tau_off_s: np.ndarray
    """Improved: recovery time constant after a negligible effort, s."""
    drift_gain: np.ndarray
    """Improved: steady drift of NHR per unit %VO2R above 0.5."""
    epoc_ref_ml_kg: np.ndarray
    """EPOC that scales recovery and fatigue for this training level, ml/kg."""
    tau_vo2_on_s: np.ndarray
    """VO2 fast compartment's on time constant, s (winded.physiology.metabolic)."""
    tau_vo2_off_s: np.ndarray
    """VO2 fast compartment's off time constant, s."""
    tau_vo2_slow_s: np.ndarray
    """VO2 slow compartment's time constant, s."""
    age_years: np.ndarray
    height_m: np.ndarray
    male: np.ndarray
    """Sex as 1 male, 0 female, 0.5 unspecified (the lung-function equations)."""
    lung: dict
    """Breathing constants of each character, {name: (N,)} (winded.physiology.metabolic.lung_params)."""

    @property
    def n(self) -> int:
        return int(self.hr_rest_bpm.shape[0])

    def with_values(self, **values) -> "HeartParams":
        """Copy with some fields replaced (scalars broadcast to (N,))."""
        out = {}
        for k, v in values.items():
            out[k] = v if k in ("model", "lung") else np.broadcast_to(np.asarray(v, dtype=float), (self.n,)).copy()
        if "vo2max_ml_kg_min" in out and "lung" not in out:  # the breathing anchors follow VO2max
            out["lung"] = _met.lung_params(self.age_years, self.male, self.height_m, self.mass_kg, self.training_level,
                                           out["vo2max_ml_kg_min"])
        return replace(self, **out)


def heart_params(persons, model: str = "improved", *, efficiency=None, t_root=None, c_inc=None,
                 c_dec=None, tau_on_s=None, tau_off_s=None, drift_gain=None) -> HeartParams:
    """Parameters for one `Person` or a list of them (N,).  Keyword overrides are fitted
    values (scalars or (N,)); by default the paper's laws and winded's fitted constants."""
    if model not in MODELS:
        raise ParameterError(f"heart model must be one of {', '.join(MODELS)}, got {model!r}")
    if isinstance(persons, Person):
        persons = [persons]
    persons = list(persons)
    if not persons:
        raise ParameterError("heart_params needs at least one person")
    tl = np.array([p.training_level for p in persons], dtype=float)
    vo2max = np.array([p.vo2max() for p in persons])
    mass = np.array([p.mass_kg for p in persons], dtype=float)
    age = np.array([p.age_years for p in persons], dtype=float)
    height = np.array([p.height_m for p in persons], dtype=float)
    male = np.array([_met.male_code(p.sex) for p in persons])
    tr, ci, cd = paper_coefficients(tl)
    train = 1.0 - 0.04 * (tl - 5.0)  # +-4 %/class on the time constants (faster when trained)

    def arr(v, default):
        return np.broadcast_to(np.asarray(default if v is None else v, dtype=float), tl.shape).copy()

    out = HeartParams(
        model=model,
        hr_rest_bpm=np.array([p.hr_rest() for p in persons]),
        hr_max_bpm=np.array([p.hr_max() for p in persons]),
        vo2max_ml_kg_min=vo2max,
        mass_kg=mass,
        training_level=tl,
        efficiency=arr(efficiency, DEFAULT_EFFICIENCY),
        t_root=arr(t_root, tr), c_inc=arr(c_inc, ci), c_dec=arr(c_dec, cd),
        tau_on_s=arr(tau_on_s, IMPROVED_TAU_ON_S * train),
        tau_off_s=arr(tau_off_s, IMPROVED_TAU_OFF_S * train),
        drift_gain=arr(drift_gain, IMPROVED_DRIFT_GAIN * np.clip(1.0 - 0.08 * (tl - 5.0), 0.2, 2.0)),
        epoc_ref_ml_kg=_epoc.epoc_reference(tl),
        tau_vo2_on_s=_met.TAU_FAST_ON_S * train, tau_vo2_off_s=_met.TAU_FAST_OFF_S * train,
        tau_vo2_slow_s=_met.TAU_SLOW_S * train,
        age_years=age, height_m=height, male=male,
        lung=_met.lung_params(age, male, height, mass, tl, vo2max),
    )
    return out


@dataclass
class HeartState:
    """The physiology state, plain arrays (N,).  `initial_state(n)` gives rest."""
    time_s: np.ndarray
    nhr: np.ndarray
    """Normalized heart rate, 0..1."""
    mets_filtered: np.ndarray
    """Low-passed work input, METs."""
    drift: np.ndarray
    """Improved model: slow component of NHR."""
    epoc_ml_kg: np.ndarray
    energy_kcal: np.ndarray
    """Energy expended since the start, kcal."""
    strain: np.ndarray
    """NHR low-passed over 60 s: the acute part of fatigue."""
    vo2r: np.ndarray
    """Oxygen uptake as a fraction of the VO2 reserve: VO2 = 3.5 + vo2r (VO2max - 3.5)."""
    vo2_fast: np.ndarray
    """Fast compartment of vo2r (winded.physiology.metabolic)."""
    vo2_slow: np.ndarray
    """Slow compartment of vo2r."""
    nhr_lp: np.ndarray
    """NHR low-passed over TAU_HR_LP_S: its difference from NHR estimates dn/dt."""
    demand: np.ndarray
    """Last work demand, %VO2R: inferred from the heart where NHR is observed (held through long
    gaps of a recording)."""

    def copy(self) -> "HeartState":
        return HeartState(**{f.name: getattr(self, f.name).copy() for f in fields(self)})

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name).tolist() for f in fields(self)}

    @classmethod
    def from_dict(cls, d: dict) -> "HeartState":
        return cls(**{f.name: np.asarray(d[f.name], dtype=float) for f in fields(cls)})


def initial_state(n: int = 1, *, nhr=0.0, epoc_ml_kg=0.0) -> HeartState:
    """Rest: NHR `nhr` (default 0), input 1 MET, no drift, EPOC `epoc_ml_kg`."""
    n = int(n)
    if n < 1:
        raise ParameterError(f"initial_state needs n >= 1 characters, got {n}")
    nh = np.clip(np.broadcast_to(np.asarray(nhr, dtype=float), (n,)), 0.0, 1.0).copy()
    z = np.zeros(n)
    return HeartState(time_s=z.copy(), nhr=nh, mets_filtered=np.ones(n), drift=z.copy(),
                      epoc_ml_kg=np.broadcast_to(np.asarray(epoc_ml_kg, dtype=float), (n,)).copy(),
                      energy_kcal=z.copy(), strain=nh.copy(), vo2r=nh.copy(), vo2_fast=nh.copy(), vo2_slow=nh.copy(),
                      nhr_lp=nh.copy(), demand=nh.copy())


def _paper_nhr(n0, w, dt, p: HeartParams):
    d = w - p.t_root
    up = d > 0
    k = np.abs(d) * np.where(up, p.c_inc, p.c_dec) * (dt / PAPER_STEP_S)
    m = np.where(up, 1.0 - n0, n0)  # distance to the fixed point the rule moves away from
    m1 = m / (1.0 + k * m)
    return np.where(up, 1.0 - m1, m1)


def steady_target(mets, drift, p: HeartParams):
    """Improved model: (%VO2R demand (N,), steady NHR target (N,))."""
    x = (mets - 1.0) * VO2_REST_ML_KG_MIN / (p.vo2max_ml_kg_min - VO2_REST_ML_KG_MIN)
    return x, _clip01(x + drift)


def _clip01(x):
    # np.clip's Python wrapper costs more than the arithmetic on (N,) arrays: this is the hot path
    return np.minimum(np.maximum(x, 0.0), 1.0)


def _improved(n0, drift0, w, epoc0, dt, p: HeartParams):
    x = (w - 1.0) * VO2_REST_ML_KG_MIN / (p.vo2max_ml_kg_min - VO2_REST_ML_KG_MIN)
    # EPOC is repaid as extra oxygen uptake, k(I) E ml/kg/min (the downslope of the EPOC model):
    # the heart keeps supplying it, so recovery HR stays raised after hard efforts
    i_now = (VO2_REST_ML_KG_MIN + n0 * (p.vo2max_ml_kg_min - VO2_REST_ML_KG_MIN)) / p.vo2max_ml_kg_min
    _, k_per_min = _epoc.epoc_rates(i_now)
    x = x + EPOC_REPAY_GAIN * k_per_min * epoc0 / (p.vo2max_ml_kg_min - VO2_REST_ML_KG_MIN)
    a = np.exp(-dt / DRIFT_TAU_S)
    drift_ss = p.drift_gain * np.maximum(x - DRIFT_ONSET, 0.0)
    drift1 = drift_ss + (drift0 - drift_ss) * a
    target = _clip01(x + 0.5 * (drift0 + drift1))
    rising = target > n0
    tau_on = p.tau_on_s * (TAU_ON_LOW_FRACTION + (1.0 - TAU_ON_LOW_FRACTION) * target)
    tau = np.where(rising, tau_on, p.tau_off_s)
    n1 = target + (n0 - target) * np.exp(-dt / tau)
    return n1, drift1


def step(state: HeartState, power_w_per_kg, dt_s, params: HeartParams, *, mets=None,
         nhr_observed=None, steer_gain=None, work_known=True, hold=None) -> HeartState:
    """Advance the state by dt_s (scalar or (N,), s, > 0) under mechanical power (N,) W/kg held
    over the step (or `mets` (N,) given directly).  Returns a new state.

    nhr_observed (N,) (NaN = none): a measured NHR replacing the model (recording mode);
    steer_gain (N,) in 0..1 with nhr_observed: the model is pulled that fraction toward it
    (steering mode, see `winded.physiology.simulate.Steer`).
    work_known (bool or (N,)): False where the work input is unknown (a heart-rate recording
    alone): VO2 then follows the HR-inferred demand only.
    hold (N,) bool: the work input is replaced by the state's last demand (a long gap in a
    recording: the model continues from the last measured state, not from the clip's motion)."""
    dt = dt_s if isinstance(dt_s, float) else np.asarray(dt_s, dtype=float)
    if not np.all(dt > 0):
        raise ParameterError(f"dt_s must be > 0 s, got {dt_s!r}")
    reserve = params.vo2max_ml_kg_min - VO2_REST_ML_KG_MIN
    w_in = (mets_from_mechanical(power_w_per_kg, params.efficiency) if mets is None
            else np.minimum(np.asarray(mets, dtype=float), MAX_METS))
    mf0 = state.mets_filtered
    if hold is not None:  # the held demand replaces the input and its filter's memory of the clip
        w_in = np.where(hold, 1.0 + state.demand * reserve / VO2_REST_ML_KG_MIN, w_in)
        mf0 = np.where(hold, w_in, mf0)
    a_in = np.exp(-dt / INPUT_TAU_S)
    w_f = w_in + (mf0 - w_in) * a_in
    w = 0.5 * (mf0 + w_f)  # mean filtered input over the step
    n0 = state.nhr
    if params.model == "paper":
        n1 = _paper_nhr(n0, w, dt, params)
        drift1 = state.drift
    else:
        n1, drift1 = _improved(n0, state.drift, w, state.epoc_ml_kg, dt, params)
    have = None
    if nhr_observed is not None:
        obs = np.asarray(nhr_observed, dtype=float)
        have = np.isfinite(obs)
        if steer_gain is None:
            n1 = np.where(have, _clip01(obs), n1)
        else:
            n1 = np.where(have, n1 + np.asarray(steer_gain) * (_clip01(obs) - n1), n1)
    n1 = _clip01(n1)
    nm = 0.5 * (n0 + n1)
    # demand (%VO2R): from the work, plus the EPOC repaid (k(I) E, the EPOC model's downslope)
    x_work = (w - 1.0) * VO2_REST_ML_KG_MIN / reserve
    i_now = (VO2_REST_ML_KG_MIN + n0 * reserve) / params.vo2max_ml_kg_min
    _, k_per_min = _epoc.epoc_rates(i_now)
    repay = k_per_min * state.epoc_ml_kg / reserve
    x = x_work + repay
    lp1 = n1 + (state.nhr_lp - n1) * np.exp(-dt / _met.TAU_HR_LP_S)
    if have is not None or not np.all(work_known):
        # the heart's response inverted: x_hr = n + tau dn/dt (metabolic module docstring)
        tau_hr = np.where(n1 > lp1, params.tau_on_s * (TAU_ON_LOW_FRACTION + (1.0 - TAU_ON_LOW_FRACTION) * n1),
                          params.tau_off_s)
        x_hr = n1 + tau_hr * (n1 - lp1) / _met.TAU_HR_LP_S
        x_both = np.where(work_known, _met.W_HR * x_hr + (1.0 - _met.W_HR) * x, x_hr)
        measured = True if have is None else have
        x = np.where(measured, x_both, x)
        # the demand held through a gap is the heart's alone (the last measured state, not the clip)
        demand1 = np.where(measured, x_hr - repay, x_work)
        x_work = x - repay
    else:
        demand1 = x_work
    v_target = _clip01(x)  # VO2 tops out at VO2max
    tau_f = np.where(v_target > state.vo2_fast, params.tau_vo2_on_s, params.tau_vo2_off_s)
    f1 = v_target + (state.vo2_fast - v_target) * np.exp(-dt / tau_f)
    s1 = v_target + (state.vo2_slow - v_target) * np.exp(-dt / params.tau_vo2_slow_s)
    v1 = (1.0 - _met.F_SLOW) * f1 + _met.F_SLOW * s1
    vm = 0.5 * (state.vo2r + v1)
    vo2 = VO2_REST_ML_KG_MIN + vm * reserve
    # EPOC from the demand's intensity (capped at VO2max: the Firstbeat curves end there)
    i_demand = (VO2_REST_ML_KG_MIN + _clip01(x_work) * reserve) / params.vo2max_ml_kg_min
    epoc1 = _epoc.epoc_step(state.epoc_ml_kg, i_demand, dt)
    energy1 = state.energy_kcal + vo2 * params.mass_kg * 1e-3 * _epoc.KCAL_PER_L_O2 * dt / 60.0
    a_s = np.exp(-dt / _epoc.STRAIN_TAU_S)
    strain1 = nm + (state.strain - nm) * a_s
    return HeartState(time_s=state.time_s + dt, nhr=n1, mets_filtered=w_f, drift=drift1,
                      epoc_ml_kg=epoc1, energy_kcal=energy1, strain=strain1, vo2r=v1, vo2_fast=f1, vo2_slow=s1, nhr_lp=lp1,
                      demand=np.maximum(demand1 if hold is None else np.where(hold, state.demand, demand1), 0.0))
