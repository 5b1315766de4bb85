"""The work input of the heart models, and conversions to it.

The paper leaves the unit of its work `w` open.  winded uses **METs**: the metabolic demand
of the activity as a multiple of the resting oxygen uptake, 1 MET = 3.5 ml O2/kg/min.  Every
source of effort is converted to that one scale:

- motion (`winded.mechanics`, Winter's segment power in W/kg of body mass):
  METs = 1 + P / (efficiency * 1.2205 W/kg), where 1 MET = 3.5 ml/kg/min * 20.92 J/ml / 60 s
  = 1.2205 W/kg of metabolic power (5 kcal per litre O2, DESIGN.md section 4) and the
  *apparent mechanical efficiency* of whole-body segment work (positive and negative work
  counted, elastic return included) is calibrated on the shared mocap clips against the
  ACSM walking/running equations at the clip's measured speed (docs/physiology.md).
- cycling ergometer power: ACSM leg-cycling equation VO2 = 1.8 * WR / M + 3.5 + 3.5
  (WR in kg*m/min = 6.12 * W, M body mass in kg; ACSM Guidelines).
- rowing ergometer power: Concept2's published energy rule, kcal/h = 4 * W + 300 (Concept2
  PM monitor "calories" formula), i.e. 13.33 ml O2/min per watt at 5 kcal/L, used for the
  work-dependent part; the unloaded part is taken as in ACSM cycling (+3.5 rest +3.5 moving
  the body on the slide).  Concept2 pace to power: W = 2.80 / pace^3 (pace in s/m,
  Concept2 "pace calculator"), used when the monitor holds a stale power value during rest.
- running/walking speed: ACSM running VO2 = 0.2 v + 0.9 v G + 3.5, walking
  VO2 = 0.1 v + 1.8 v G + 3.5 (v in m/min, G grade as a fraction).  Below 1.9 m/s (ACSM's
  walking range ends at 100 m/min, running starts at 134 m/min) walking is assumed; between,
  the two are blended linearly.  Downhill to -10 % lowers the cost linearly (measured on the
  shared runs: grade on vs off changes r from 0.48 to 0.86 on the hilly 2013 run; allowing
  descents 0.855 -> 0.875).
- road cycling speed: the rider's power from speed by the standard road-load equation
  P = v (m g (Crr + G) + 0.5 rho CdA v^2) (Crr 0.005, CdA 0.35 m^2, rho 1.2 kg/m^3, bike 9 kg:
  typical touring values, e.g. Martin et al. 1998 measured CdA 0.27-0.4), then ACSM cycling;
  the grade from the barometric altitude taken `ALTIMETER_LAG_S` later (the sensor's delay,
  measured from the deceleration while coasting).

Why METs: t_root = 7.13 + 0.42 TL is then 7-11 METs, i.e. between brisk walking (3-5 METs)
and running (10+ METs at 3 m/s), which is where the paper puts the threshold ("walking below
t_root, running above"); measured on the recordings and clips in docs/physiology.md.
"""
from __future__ import annotations

import numpy as np

from winded import dsp  # np.median / np.percentile import numpy.ma (0.1-0.4 s)
VO2_PER_MET = 3.5
"""ml O2/kg/min per MET (ACSM)."""
J_PER_ML_O2 = 20.92
"""Energy per ml of O2 at 5 kcal/L (DESIGN.md section 4), J."""
W_PER_KG_PER_MET = VO2_PER_MET * J_PER_ML_O2 / 60.0  # = 1.2205 W/kg
DEFAULT_EFFICIENCY = 1.4
"""Ratio of Winter segment power (winded.mechanics 'segments': |dE| of every segment summed, so
internal work counted many times over) to net metabolic power.  Measured on the shared level
walk/run clips against ACSM at the clip's hip speed: 002_01 walk 1.29, 002_03 run 1.28,
007_04 slow walk 1.56, 007_12 brisk walk 1.77 (median over frames); median of the four 1.4
(bench/heart_accuracy.py --clips prints the table)."""
MAX_METS = 40.0
"""Ceiling of the work input: no human exceeds ~25 METs (6 m/s sprint = 21.6 by ACSM); frames
above 40 are capture glitches (single-frame teleports seen in 007_04/007_12) and are clipped."""


def mets_from_mechanical(power_w_per_kg, efficiency=DEFAULT_EFFICIENCY):
    """METs (>= 1) from mechanical power of the body, W/kg of body mass (any shape)."""
    p = np.maximum(np.asarray(power_w_per_kg, dtype=float), 0.0)
    return np.minimum(1.0 + p / (np.asarray(efficiency, dtype=float) * W_PER_KG_PER_MET), MAX_METS)


def mechanical_from_mets(mets, efficiency=DEFAULT_EFFICIENCY):
    """Inverse of `mets_from_mechanical`: W/kg of mechanical power for a MET level."""
    return np.maximum(np.asarray(mets, dtype=float) - 1.0, 0.0) * np.asarray(efficiency, dtype=float) * W_PER_KG_PER_MET


def mets_from_cycling_power(power_w, mass_kg):
    """ACSM leg cycling: VO2 = 1.8 (6.12 W) / M + 7 ml/kg/min -> METs."""
    p = np.maximum(np.asarray(power_w, dtype=float), 0.0)
    return (1.8 * 6.12 * p / float(mass_kg) + 7.0) / VO2_PER_MET


def mets_from_rowing_power(power_w, mass_kg):
    """Concept2 energy rule (4 kcal/h per W -> 13.33 ml O2/min per W) + 7 ml/kg/min -> METs."""
    p = np.maximum(np.asarray(power_w, dtype=float), 0.0)
    ml_per_min_per_w = 4.0 / 60.0 / 5.0 * 1000.0  # kcal/h per W -> L/min at 5 kcal/L -> ml/min
    return (ml_per_min_per_w * p / float(mass_kg) + 7.0) / VO2_PER_MET


def rowing_power_from_speed(speed_m_s):
    """Concept2: W = 2.80 / pace^3, pace in s/m, i.e. 2.80 v^3."""
    v = np.maximum(np.asarray(speed_m_s, dtype=float), 0.0)
    return 2.80 * v ** 3


def mets_from_running_speed(speed_m_s, grade=0.0):
    """ACSM walking/running equations (blended 1.9-2.25 m/s) -> METs.  Downhill grades down to
    -10 % lower the cost linearly (the ACSM grade term extended; Minetti et al. 2002 measured the
    cost of running falling to a minimum near -10 to -20 %); the result is floored at
    3.5 + 0.05 v ml/kg/min so that steep descents never cost less than a quarter of level."""
    v = np.maximum(np.asarray(speed_m_s, dtype=float), 0.0) * 60.0  # m/min
    g = np.clip(np.asarray(grade, dtype=float), -0.10, 0.30)
    walk = 0.1 * v + 1.8 * v * g + 3.5
    run = 0.2 * v + 0.9 * v * g + 3.5
    blend = np.clip((v - 114.0) / (135.0 - 114.0), 0.0, 1.0)
    vo2 = np.maximum((1 - blend) * walk + blend * run, 3.5 + 0.05 * v)
    return vo2 / VO2_PER_MET


def road_cycling_power(speed_m_s, grade, rider_mass_kg, *, time_s=None, cadence_rpm=None, bike_kg=9.0,
                       crr=0.005, cda_m2=0.35, rho=1.2):
    """Road-load power, W (>= 0: coasting is zero power).

    With time_s (K,) the kinetic-energy term m v dv/dt is added (speeding up costs work,
    slowing down is paid by the bike's momentum); with cadence_rpm (K,) the rider is coasting
    where the cadence is 0 and the power is 0 there whatever speed and grade say.  Both
    measured on the Edge 500 ride (in-sample improved-model r 0.636 -> 0.691 with coasting,
    -> 0.729 with both; docs/physiology.md)."""
    v = np.maximum(np.asarray(speed_m_s, dtype=float), 0.0)
    m = float(rider_mass_kg) + bike_kg
    p = v * (m * 9.81 * (crr + np.asarray(grade, dtype=float)) + 0.5 * rho * cda_m2 * v ** 2)
    if time_s is not None and v.size > 1:
        p = p + m * v * np.gradient(v, np.asarray(time_s, dtype=float))
    if cadence_rpm is not None:
        c = np.asarray(cadence_rpm, dtype=float)
        p = np.where(np.isfinite(c) & (c <= 0.0), 0.0, p)
    return np.maximum(p, 0.0)


ALTIMETER_LAG_S = 10.0
"""Delay of the road ride's barometric altitude behind the position, s.  Measured on the Edge 500
ride (`altimeter_lag_scan`, bench/heart_accuracy.py --altimeter-lag): while coasting the
deceleration gives the true grade, G = -dv/dt / g - Crr - 0.5 rho CdA v^2 / (m g); its
correlation with the altitude-derived grade is 0.28 at 0 s and peaks at 9-10 s (0.448).  Used for
road cycling, where it was measured; left-one-out Edge r 0.757 -> 0.789 (docs/physiology.md)."""


def _grade(rec, window_m=100.0, lag_s=0.0):
    """Grade (fraction) from altitude over distance, smoothed over `window_m` of distance;
    0 where either is missing.  GPS/barometric altitude is noisy: clipped to +-0.15.  lag_s: the
    altitude sample at t + lag_s is taken as the terrain at t (a lagging barometric sensor)."""
    if rec.altitude_m is None or rec.distance_m is None:
        return np.zeros_like(rec.time_s)
    d = np.asarray(rec.distance_m, dtype=float)
    a = np.asarray(rec.altitude_m, dtype=float)
    if lag_s:
        ok_a = np.isfinite(a)
        if ok_a.sum() >= 2:
            a = np.interp(rec.time_s + lag_s, rec.time_s[ok_a], a[ok_a])
    ok = np.isfinite(d) & np.isfinite(a)
    if ok.sum() < 3:
        return np.zeros_like(rec.time_s)
    d_ok = np.maximum.accumulate(d[ok])
    a_ok = a[ok]
    ahead = np.interp(d_ok + window_m / 2, d_ok, a_ok)
    behind = np.interp(d_ok - window_m / 2, d_ok, a_ok)
    span = np.interp(d_ok + window_m / 2, d_ok, d_ok) - np.interp(d_ok - window_m / 2, d_ok, d_ok)
    g = np.where(span > 10.0, (ahead - behind) / np.maximum(span, 1e-9), 0.0)
    out = np.interp(rec.time_s, rec.time_s[ok], g)
    return np.clip(out, -0.15, 0.15)


def altimeter_lag_scan(rec, lags_s=(0, 2, 4, 6, 8, 10, 12, 15, 20), rider_mass_kg=75.0, bike_kg=9.0,
                       crr=0.005, cda_m2=0.35, rho=1.2):
    """{lag s: Pearson r} between the grade from altitude (lagged by `lag_s`, `_grade`) and the
    grade implied by the deceleration while coasting (cadence 0, > 5 m/s, 1-s samples):
    m dv/dt = -m g (Crr + G) - 0.5 rho CdA v^2.  The lag with the highest r is the altimeter's delay."""
    if rec.speed_m_s is None or rec.cadence_rpm is None or rec.altitude_m is None or np.nanmax(rec.altitude_m) - np.nanmin(rec.altitude_m) < 5.0:
        return {}  # no sensors, or a stationary machine (the rower's altitude is constant)
    t, v = rec.time_s, np.nan_to_num(np.asarray(rec.speed_m_s, dtype=float))
    dv = np.gradient(np.convolve(v, np.ones(5) / 5, "same"), t)  # 5-s mean: GPS/wheel speed steps
    m = rider_mass_kg + bike_kg
    g_coast = -dv / 9.81 - crr - 0.5 * rho * cda_m2 * v ** 2 / (m * 9.81)
    coast = (rec.cadence_rpm == 0) & (v > 5.0) & np.r_[np.diff(t) <= 1.5, False]
    if coast.sum() < 100:
        return {}
    return {float(lag): float(np.corrcoef(_grade(rec, lag_s=lag)[coast], g_coast[coast])[0, 1]) for lag in lags_s}


def _speed_from_distance(rec, window_s=10.0):
    """Mean speed over a centred window from cumulative distance, m/s."""
    d = np.asarray(rec.distance_m, dtype=float)
    ok = np.isfinite(d)
    t, d = rec.time_s[ok], np.maximum.accumulate(d[ok])
    ahead = np.interp(rec.time_s + window_s / 2, t, d)
    behind = np.interp(rec.time_s - window_s / 2, t, d)
    span = np.interp(rec.time_s + window_s / 2, t, t) - np.interp(rec.time_s - window_s / 2, t, t)
    return np.where(span > 0, (ahead - behind) / np.maximum(span, 1e-9), 0.0)


def infer_sport(rec) -> str:
    """The recording's sport, else a documented guess: power -> cycling; speed with a
    sustained (90th percentile) speed above 6.5 m/s -> cycling (road), else running."""
    if rec.sport in ("cycling", "rowing", "running", "walking"):
        return rec.sport
    if rec.power_w is not None:
        return "cycling"
    if rec.speed_m_s is not None:
        v = rec.speed_m_s[np.isfinite(rec.speed_m_s)]
        return "cycling" if v.size and dsp.percentile(v, 90) > 6.5 else "running"
    return ""


def recording_mets(rec, mass_kg: float, sport: str | None = None, *, cda_m2: float = 0.35):
    """(mets (K,), how) the work input of a recording, METs, and a one-line description of the
    conversion used.  Missing samples are bridged by holding the last value (then 1 MET).
    cda_m2: drag area for road cycling from speed (default: the touring value documented in
    `road_cycling_power`)."""
    from winded.errors import InputError

    sport = sport or infer_sport(rec)
    if sport == "rowing" and rec.distance_m is not None and np.nanmax(rec.distance_m) > 100:
        # the Concept2 monitor holds the last interval's Power (and Speed) while the rower rests;
        # the distance stops: speed from distance over a 10-s window is the live signal
        m = mets_from_rowing_power(rowing_power_from_speed(_speed_from_distance(rec)), mass_kg)
        how = "rowing: speed from distance (10 s), Concept2 W = 2.80 v^3, kcal/h = 4 W + 300"
    elif sport == "rowing" and rec.speed_m_s is not None:
        # the Concept2 monitor holds the last interval's Power during rest; Speed stays live
        m = mets_from_rowing_power(rowing_power_from_speed(rec.speed_m_s), mass_kg)
        how = "rowing: Concept2 W = 2.80 v^3 from speed, kcal/h = 4 W + 300 energy rule"
    elif sport == "rowing" and rec.power_w is not None:
        m, how = mets_from_rowing_power(rec.power_w, mass_kg), "rowing: Concept2 energy rule from power"
    elif sport == "cycling" and rec.power_w is not None:
        m, how = mets_from_cycling_power(rec.power_w, mass_kg), "cycling: ACSM leg-cycling equation from power"
    elif sport == "cycling" and rec.speed_m_s is not None:
        p = road_cycling_power(rec.speed_m_s, _grade(rec, lag_s=ALTIMETER_LAG_S), mass_kg, time_s=rec.time_s,
                               cadence_rpm=rec.cadence_rpm, cda_m2=cda_m2)
        m, how = mets_from_cycling_power(p, mass_kg), (f"road cycling: road-load power from speed, grade (altitude {ALTIMETER_LAG_S:g} s lag) and acceleration"
                                                       + (", 0 W when coasting (cadence 0)" if rec.cadence_rpm is not None else "")
                                                       + ", then ACSM")
    elif sport in ("running", "walking") and rec.distance_m is not None and np.nanmax(rec.distance_m) > 100:
        # the watch's instantaneous speed is noisier than its distance (the integral): speed from
        # distance over 10 s (measured: in-sample r fenix 0.966 -> 0.973, 2013 run 0.875 -> 0.876;
        # 20 s smooths the 2013 run's stops away, 0.859)
        m = mets_from_running_speed(_speed_from_distance(rec), _grade(rec))
        how = "running: ACSM walking/running equations from speed (distance over 10 s) and grade"
    elif sport in ("running", "walking") and rec.speed_m_s is not None:
        m, how = mets_from_running_speed(rec.speed_m_s, _grade(rec)), "running: ACSM walking/running equations from speed and grade"
    else:
        raise InputError(f"{rec.source}: no power or speed to convert to work (sport {sport or 'unknown'})")
    m = np.asarray(m, dtype=float)
    ok = np.isfinite(m)
    if not ok.any():
        raise InputError(f"{rec.source}: power/speed column has no values")
    idx = np.maximum.accumulate(np.where(ok, np.arange(m.size), 0))
    m = np.where(ok[idx], m[idx], 1.0)
    return m, how
