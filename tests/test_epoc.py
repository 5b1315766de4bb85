"""EPOC model (Firstbeat shape), fatigue, breathing and energy."""
import numpy as np
import pytest

from winded.physiology import Person, simulate
from winded.physiology.epoc import epoc_reference, epoc_step, fatigue, steady_epoc
from winded.physiology.work import mechanical_from_mets

# Firstbeat EPOC white paper, Figure 5 (as digitized in a public implementation): (%VO2max, min, ml/kg)
FIGURE5 = [(0.5, 30, 21), (0.6, 10, 20), (0.6, 60, 60), (0.7, 10, 33), (0.7, 30, 85), (0.7, 60, 137),
           (0.8, 10, 55), (0.8, 30, 155), (0.9, 10, 88)]


@pytest.mark.parametrize("intensity, minutes, published", FIGURE5)
def test_reproduces_published_magnitudes(intensity, minutes, published):
    assert steady_epoc(intensity, minutes) == pytest.approx(published, abs=3.0)


def test_rises_with_intensity_and_duration_decays_at_rest():
    levels = [steady_epoc(i, 20) for i in (0.3, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)]
    assert all(a < b for a, b in zip(levels, levels[1:]))
    durations = [steady_epoc(0.75, m) for m in (5, 10, 20, 40, 80)]
    assert all(a < b for a, b in zip(durations, durations[1:]))
    after = epoc_step(100.0, 0.1, np.array([60.0, 480.0, 1800.0]))
    assert after[0] < 100 and after[1] == pytest.approx(50, abs=10)  # half-life ~8 min at rest
    assert after[2] < 10
    assert steady_epoc(0.1, 120) < 0.5  # rest builds none


def test_step_is_exact_for_any_step_length():
    e_one = epoc_step(10.0, 0.8, 600.0)
    e = 10.0
    for _ in range(600):
        e = epoc_step(e, 0.8, 1.0)
    assert e == pytest.approx(e_one, rel=1e-9)


def test_intervals_versus_steady_run_through_the_heart_model():
    person = Person(age_years=30, sex="male", training_level=5)
    vo2max = person.vo2max()

    def power_at(frac):  # %VO2max -> W/kg of motion giving that demand
        return mechanical_from_mets(frac * vo2max / 3.5)

    t = np.arange(0, 40 * 60, 2.0)
    run = simulate(np.where(t < 1800, power_at(0.7), 0.0), t, person)
    peak_run = run.epoc_ml_kg.max()
    # Firstbeat Fig. 5: 30 min at 70 % VO2max ~ 85 ml/kg; EPOC follows the demand's intensity
    assert 70 < peak_run < 130
    # VO2 follows the demand with its own kinetics, not the HR's drift (72-77 %): 5 min in, the
    # slow compartment (150 s) has 86 % of its rise, 20 min in all of it plus the EPOC being repaid
    assert 0.62 < run.vo2_pct_max[np.searchsorted(t, 300)] / 100 < 0.68
    assert 0.70 < run.vo2_pct_max[np.searchsorted(t, 1200)] / 100 < 0.72
    # EPOC is repaid at rest: it falls at every step after the run ends, and rises only with effort
    after = t >= 1800 + 10
    assert np.all(np.diff(run.epoc_ml_kg[after]) < 0)
    rest = simulate(np.zeros(t.size), t, person)
    assert np.all(rest.epoc_ml_kg == 0.0)
    # hard intervals: 5 x (3 min at 100 % VO2max + 2 min easy) = 25 min
    hard = np.where((t < 1500) & ((t % 300) < 180), power_at(1.0), power_at(0.3))
    inter = simulate(hard, t, person)
    assert inter.epoc_ml_kg.max() > peak_run  # intervals at VO2max outdo a moderate run
    # it decays after the session and fatigue follows it
    assert run.epoc_ml_kg[-1] < 0.6 * peak_run
    assert inter.fatigue.max() > run.fatigue.max() > 0.2
    assert np.all((inter.fatigue >= 0) & (inter.fatigue <= 1))


def test_fatigue_index_bounds_and_monotone():
    ref = epoc_reference(5.0)
    e = np.linspace(0, 500, 50)
    f = fatigue(e, np.zeros(50), ref)
    assert f[0] == 0 and np.all(np.diff(f) > 0) and f[-1] < 1
    assert fatigue(0.0, 1.0, ref) == pytest.approx(0.6)  # acute strain alone
    assert fatigue(1e6, 1.0, ref) == pytest.approx(1.0)
    assert epoc_reference(9) > epoc_reference(3)  # the same EPOC tires a trained person less


def test_breathing_and_energy_ranges():
    # DESIGN.md: rest 12-15 breaths/min and 6-7.5 L/min; max 40-60+ breaths/min, 120-180 L/min
    person = Person(mass_kg=80)
    t = np.arange(0, 600, 1.0)
    ph = simulate(np.zeros(t.size), t, person)
    assert 12 <= ph.respiration_rate_bpm[0] <= 15 and 6 <= ph.ventilation_l_min[0] <= 9
    hard = simulate(np.full(t.size, 80.0), t, person)  # far above VO2max: VO2 and breathing at their maxima
    # an untrained 80-kg person (VO2max 40, 3.2 l/min): VEmax = 34 x VO2max, ~110 l/min; trained
    # men reach 120-180 (tests/test_metabolic.py)
    assert 40 <= hard.respiration_rate_bpm[-1] <= 70 and 95 <= hard.ventilation_l_min[-1] <= 180
    # at rest: 3.5 ml/kg/min x 80 kg = 0.28 L/min x 5 kcal/L = 1.4 kcal/min
    assert ph.energy_kcal_min[0] == pytest.approx(1.4)
    assert ph.energy_kcal[-1] == pytest.approx(1.4 * (t[-1] / 60), rel=0.01)
    assert ph.vo2_pct_max[0] == pytest.approx(100 * 3.5 / person.vo2max())
