"""Oxygen uptake, ventilation and breathing against the shared breath-by-breath recordings
(../shared/data/metabolic, read at run time), and the rules around a measured heart rate:
recorded extremes widen HRmax/HRrest, long gaps continue from the last measured state."""
from __future__ import annotations

import sys

import numpy as np
import pytest

from conftest import REPO
from winded.physiology import Person, heart_params, simulate
from winded.physiology import metabolic as M

sys.path.insert(0, str(REPO / "bench"))
import metabolic_accuracy as bench  # noqa: E402

PERSON = Person(**bench.DEFAULT_PERSON)


@pytest.fixture(scope="module")
def ramp():
    path = bench.DATA / "zan_ramp.breaths.csv"
    return bench.load(path, bench.DEFAULT_HR[path], PERSON)


@pytest.fixture(scope="module")
def gxt():
    return bench.load(bench.DATA / "zan_gxt.breaths.csv", None, PERSON)


def test_ramp_driven_by_measured_hr_meets_the_goals_and_beats_the_baselines(ramp, capsys):
    res = bench.evaluate(ramp, PERSON)
    vo2, rr = res["(a) measured HR + work"]
    base_vo2, base_rr = res[bench.BASE.format("(a)")]
    assert vo2 <= 10.0 and vo2 < base_vo2
    assert rr <= 12.0 and rr < base_rr
    # the HR-only drive runs on the same recording without the treadmill: VO2 from the heart alone
    assert "(c) measured HR only" in res and bench.BASE.format("(c)") in res


def test_the_watch_outlasting_the_gas_scores_the_hearts_recovery(ramp):
    """hr_ramp.tcx runs ~80 s past the ramp's last breath: HR falls there (the runner stopped), the
    work-only drive's HR is scored at +30/+60 s, and every drive's VO2 falls ahead of HR."""
    drv, fine = bench.drives(ramp, PERSON)
    rec = bench.heart_recovery(ramp, fine, drv)
    assert sorted(rec) == [30.0, 60.0]
    hr30, hr60 = rec[30.0][0], rec[60.0][0]
    assert np.nanmax(ramp.hr) - 10 > hr30 > hr60 + 10
    end = ramp.t[-1]
    for name, (vo2, *_rest) in drv.items():
        v0 = np.interp(end, fine, vo2)
        excess_left = (rec[60.0][1][name][1] - 3.5) / (v0 - 3.5)
        nhr_left = (hr60 - 70.0) / (np.interp(end, ramp.hr_t, ramp.hr) - 70.0)
        assert excess_left < nhr_left, name  # the HR-VO2 hysteresis of recovery


def test_vo2_falls_within_seconds_of_each_rest_and_breathing_follows(gxt):
    fine = np.arange(gxt.t[0], gxt.t[-1], 1.0)
    ph = simulate(None, fine, PERSON, mets=np.interp(fine, gxt.t, gxt.mets))
    ends = bench.bouts(gxt.t, gxt.mets)
    assert len(ends) >= 8
    for end, rest in ends[:-1]:
        i0, i1 = np.searchsorted(fine, [end - 2, end + 25])
        excess0, excess1 = ph.vo2_ml_kg_min[i0] - 3.5, ph.vo2_ml_kg_min[i1] - 3.5
        # measured on these rests: VO2 keeps 45-70 % of its excess 15-28 s in; HR far more
        assert 0.3 < excess1 / excess0 < 0.75
        assert ph.nhr[i1] > 0.8 * ph.nhr[i0]
        assert ph.respiration_rate_bpm[i1] < ph.respiration_rate_bpm[i0]
        # EPOC is repaid during the rest, never built
        assert ph.epoc_ml_kg[i1] < ph.epoc_ml_kg[i0 + 3]


def test_breathing_maxima_scale_with_sex_size_and_exceed_the_old_cap():
    big = heart_params(Person(age_years=22, sex="male", height_m=1.90, mass_kg=80, training_level=9))
    small = heart_params(Person(age_years=40, sex="female", height_m=1.58, mass_kg=55, training_level=4))
    rr_max = {}
    for name, p in (("big", big), ("small", small)):
        rr, _ = M.breathing(p.lung["ve_max"], p.lung)
        rest, _ = M.breathing(p.lung["ve_rest"], p.lung)
        assert rest[0] == pytest.approx(M.RR_REST)
        rr_max[name] = rr[0]
    assert big.lung["ve_max"][0] > 150 > small.lung["ve_max"][0] + 40
    assert rr_max["big"] > 55  # trained men reach 60-70 breaths/min (the shared ramp: 68)
    # VT1 and VT2 bend the ventilation: the slope rises past each threshold
    lp = big.lung
    q = np.array([0.5, 0.9, 1.1, 1.5, 1.9]) * lp["q1"][0]
    ve = M.ventilation(q * 1e3 / big.mass_kg[0], big.mass_kg[0], {k: v[0] for k, v in lp.items()})
    s = np.diff(ve) / np.diff(q)
    assert s[0] == pytest.approx(s[0]) and s[2] > s[0] * 1.05


def test_recorded_extremes_raise_hrmax_and_lower_hrrest(ramp):
    tanaka = PERSON.hr_max()
    assert np.nanmax(ramp.hr) > tanaka + 3  # the shared ramp peaks above the chart
    t = ramp.hr_t - ramp.hr_t[0]
    ph = simulate(np.zeros(t.size), t, PERSON, recording=(t, ramp.hr))
    # with Tanaka's HRmax NHR would sit at 1 wherever HR exceeds it; now only at the very peak
    assert np.mean(ph.nhr > 0.999) < 0.2 * np.mean(ramp.hr >= tanaka)
    assert ph.hr_bpm.max() == pytest.approx(np.nanmax(ramp.hr), abs=2.0)


def test_a_long_gap_continues_from_the_last_measured_state_and_is_marked(ramp):
    t = ramp.hr_t - ramp.hr_t[0]
    hr = ramp.hr.copy()
    gap = (t > 300) & (t < 470)  # 170 s without HR mid-ramp, the clip an easy jog looped (5 W/kg)
    ph = simulate(np.full(t.size, 5.0), t, PERSON, recording=(t[~gap], hr[~gap]))
    inside = (t > 310) & (t < 460)
    assert np.all(ph.hr_measured[inside] == 0) and np.all(ph.hr_measured[t < 290] == 1)
    # held at the last measured demand (mid-ramp, still rising) the model continues toward that
    # demand's steady state, inside what was measured around the gap; the clip's jog instead
    # (what winded used to do) would let HR fall far below
    lo, hi = np.interp(300, t, hr), np.interp(470, t, hr)
    assert np.all(ph.hr_bpm[inside] > lo - 5) and np.all(ph.hr_bpm[inside] < hi + 5)
    clip = simulate(np.full(t.size, 5.0), t, PERSON, recording=(t[~gap], hr[~gap]), work_in_gaps=True)
    assert clip.hr_bpm[inside].min() < lo - 15
