"""Person calibration from one recording of heart rate with power or speed (`winded calibrate`).

HRrest and HRmax: the one rule of `winded.physiology.person.with_recorded_extremes` (the
recording's extremes widen the chart values).  VO2max: the improved heart model's steady state
is %HRR = %VO2R of the work demand (Swain & Leutholtz 1997), so with HR and work known the
VO2max that makes the model's NHR follow the measured NHR is the person's: one constant fitted
by simulation least squares (`winded.physiology.fitting.fit_simulation`), the heart's time
constants kept at winded's values (fitted on other recordings, bench/heart_accuracy.py).  No gas
exchange is used, so the metabolic bench can score VO2 against this calibration honestly.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from winded.physiology.person import Person, jackson_vo2max, with_recorded_extremes

MIN_WORK_SPAN_METS = 3.0
"""Below this span of work (METs) the recording cannot separate VO2max from the kinetics: the
chart value is kept (documented choice)."""
MIN_EFFORT_S = 120.0
"""Nor with less effort (work above 1.5 METs) than this, s: the heart's time constants are
49/102 s (IMPROVED_TAU_ON_S/OFF_S), so a shorter effort shows the kinetics, not the steady state
that carries VO2max (the shared Cortex test: 8 s at 50 W fitted VO2max to its bound, 90)."""


def calibrate_person(person: Person, hr_time_s, hr_bpm, work_time_s=None, mets=None) -> Person:
    """The person with HRrest/HRmax from the recording and, when work is given (METs on
    `work_time_s`), VO2max fitted from HR against work.  Times on one clock, s."""
    from winded.physiology.fitting import fit_simulation, prepare

    p = with_recorded_extremes(person, hr_bpm)
    if mets is None or work_time_s is None:
        return p
    t = np.asarray(work_time_s, dtype=float)
    m = np.asarray(mets, dtype=float)
    if np.ptp(m) < MIN_WORK_SPAN_METS or np.sum(np.diff(t)[m[:-1] > 1.5]) < MIN_EFFORT_S:
        return p
    ht, hr = np.asarray(hr_time_s, dtype=float), np.asarray(hr_bpm, dtype=float)
    inside = (t >= ht[0]) & (t <= ht[-1])
    if inside.sum() < 60:
        return p
    s = prepare("calibration", t[inside], np.interp(t[inside], ht, hr), m[inside], p)
    fit = fit_simulation([s], "improved", shared=("vo2max_ml_kg_min",), start={"vo2max_ml_kg_min": p.vo2max()})
    vo2max = float(np.clip(fit["vo2max_ml_kg_min"], 15.0, 90.0))
    # the training level that Jackson's equation gives this VO2max (its slope: 1.921 ml/kg/min per
    # class): fitness sets the ventilatory thresholds and time constants.  HRrest is pinned to the
    # value the fit used, so the NHR scale does not move with the level.
    # Jackson's own value, not p.vo2max(): a VO2max override would shift the level by its own error
    chart = jackson_vo2max(p.age_years, p.sex, p.height_m, p.mass_kg, p.training_level)
    tl = float(np.clip(p.training_level + (vo2max - chart) / 1.921, 0.0, 10.0))
    return replace(p, vo2max_ml_kg_min=vo2max, hr_rest_bpm=p.hr_rest(), hr_max_bpm=p.hr_max(), training_level=tl)
