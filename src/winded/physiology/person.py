"""The person whose body responds: age, sex, height, mass, training level (Firstbeat
activity class 0-10) and optional overrides.  Chart-derived defaults live here too.

Chart defaults (each names its source; see docs/physiology.md):

- `hr_max()`: Tanaka, Monahan & Seals 2001 (meta-analysis of 351 studies, 18,712 subjects):
  HRmax = 208 - 0.7 age.
- `hr_rest()`: the NetFit resting-HR chart (men and women 18-25, seven classes from
  "athlete" to "poor"); the Firstbeat activity class is mapped onto the chart's classes
  (table `_REST_HR_CHART`), linearly interpolated between class midpoints; older age bands
  of the chart sit 1-2 bpm higher, taken as +1 bpm for ages 36-65.
- `vo2max()`: Jackson et al. 1990 non-exercise model (N = 2,009, R = 0.78, SE 5.6 ml/kg/min):
  VO2max = 56.363 + 1.921 PA-R - 0.381 age - 0.754 BMI + 10.987 sex (male 1, female 0).
  PA-R is the NASA 0-7 scale, which Firstbeat classes 0-7 follow; classes above 7 are
  extrapolated on the same slope (documented choice: the 7.5-10 classes are 5->15+ h of
  training a week, for which a VO2max above the PA-R 7 value is expected).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from winded.errors import ParameterError, check_range

SEXES = ("female", "male", "unspecified")
# Hard limits of a character (validation only: values outside are refused as absurd).  One place,
# shared by Person, build_body and the crowd sampler's ranges.
AGE_YEARS_RANGE = (10, 100)
HEIGHT_M_RANGE = (1.0, 2.5)
MASS_KG_RANGE = (20, 300)
TRAINING_LEVEL_RANGE = (0, 10)  # Firstbeat activity class
HR_REST_BPM_RANGE = (25, 120)
HR_MAX_BPM_RANGE = (100, 240)
VO2MAX_ML_KG_MIN_RANGE = (10, 95)

# NetFit resting-HR chart, ages 18-25 (DESIGN.md section 4): class -> (men range, women range), bpm.
# "poor" is open-ended (82+ / 85+): its representative value is taken 2 bpm above the bound.
# Training level (Firstbeat class) at which each chart class is placed: documented mapping
# from weekly training volume (class 10 > 15 h/week = athlete, 8 = 7-9 h excellent, 7 = 3-5 h
# good, 6 = 1-3 h above average, 4 = 2-3 x 45 min average, 2 = < 30 min below average, 0 poor).
_REST_HR_CHART = (
    # training level, men (low, high), women (low, high)
    (0.0, (82, 86), (85, 89)),   # poor
    (2.0, (74, 81), (79, 84)),   # below average
    (4.0, (70, 73), (74, 78)),   # average
    (6.0, (66, 69), (70, 73)),   # above average
    (7.0, (62, 65), (66, 69)),   # good
    (8.5, (56, 61), (61, 65)),   # excellent
    (10.0, (49, 55), (54, 60)),  # athlete
)
_CHART_TL = np.array([row[0] for row in _REST_HR_CHART])
_CHART_MEN = np.array([(row[1][0] + row[1][1]) / 2 for row in _REST_HR_CHART])
_CHART_WOMEN = np.array([(row[2][0] + row[2][1]) / 2 for row in _REST_HR_CHART])

VO2_REST_ML_KG_MIN = 3.5
"""Resting oxygen uptake, 1 MET (ACSM; Swain & Leutholtz 1997 use the same value)."""


def tanaka_hr_max(age_years) -> float:
    """HRmax, bpm = 208 - 0.7 age (Tanaka 2001)."""
    return 208.0 - 0.7 * float(age_years)


def chart_hr_rest(training_level, sex: str = "unspecified", age_years: float = 25.0) -> float:
    """Resting HR, bpm, from the NetFit chart for a Firstbeat class 0-10 and sex."""
    men = float(np.interp(training_level, _CHART_TL, _CHART_MEN))
    women = float(np.interp(training_level, _CHART_TL, _CHART_WOMEN))
    hr = {"male": men, "female": women}.get(sex, 0.5 * (men + women))
    if 36 <= age_years <= 65:  # older chart bands are 1-2 bpm higher (DESIGN.md section 4)
        hr += 1.0
    return hr


def jackson_vo2max(age_years, sex: str, height_m, mass_kg, training_level) -> float:
    """VO2max, ml/kg/min, Jackson et al. 1990 non-exercise equation (sex 'unspecified' = 0.5)."""
    bmi = float(mass_kg) / float(height_m) ** 2
    sex_code = {"male": 1.0, "female": 0.0}.get(sex, 0.5)
    v = 56.363 + 1.921 * float(training_level) - 0.381 * float(age_years) - 0.754 * bmi + 10.987 * sex_code
    # the regression is unbounded; below 15 ml/kg/min a person cannot walk briskly, so floor there
    return max(v, 15.0)


@dataclass(frozen=True)
class Person:
    age_years: float = 30.0
    sex: str = "unspecified"
    height_m: float = 1.75
    mass_kg: float = 70.0
    training_level: float = 5.0
    hr_rest_bpm: float | None = None
    hr_max_bpm: float | None = None
    vo2max_ml_kg_min: float | None = None

    def __post_init__(self):
        check_range("age", self.age_years, *AGE_YEARS_RANGE, unit="years")
        if self.sex not in SEXES:
            raise ParameterError(f"sex must be one of {', '.join(SEXES)}, got {self.sex!r}")
        check_range("height", self.height_m, *HEIGHT_M_RANGE, unit="m")
        check_range("mass", self.mass_kg, *MASS_KG_RANGE, unit="kg")
        check_range("training level", self.training_level, *TRAINING_LEVEL_RANGE)
        if self.hr_rest_bpm is not None:
            check_range("resting HR", self.hr_rest_bpm, *HR_REST_BPM_RANGE, unit="bpm")
        if self.hr_max_bpm is not None:
            check_range("maximal HR", self.hr_max_bpm, *HR_MAX_BPM_RANGE, unit="bpm")
        if self.hr_rest_bpm is not None and self.hr_max_bpm is not None and self.hr_max_bpm <= self.hr_rest_bpm + 20:
            raise ParameterError(f"maximal HR ({self.hr_max_bpm}) must exceed resting HR ({self.hr_rest_bpm}) by more than 20 bpm")
        if self.vo2max_ml_kg_min is not None:
            check_range("VO2max", self.vo2max_ml_kg_min, *VO2MAX_ML_KG_MIN_RANGE, unit="ml/kg/min")
        if self.hr_max() <= self.hr_rest() + 20:
            raise ParameterError(f"maximal HR ({self.hr_max():.0f} bpm) must exceed resting HR "
                                 f"({self.hr_rest():.0f} bpm) by more than 20 bpm; set --hr-rest/--hr-max")

    def hr_max(self) -> float:
        """Maximal HR, bpm: the override, else Tanaka 2001."""
        return float(self.hr_max_bpm) if self.hr_max_bpm is not None else tanaka_hr_max(self.age_years)

    def hr_rest(self) -> float:
        """Resting HR, bpm: the override, else the NetFit chart for training level and sex."""
        if self.hr_rest_bpm is not None:
            return float(self.hr_rest_bpm)
        return chart_hr_rest(self.training_level, self.sex, self.age_years)

    def vo2max(self) -> float:
        """VO2max, ml/kg/min: the override, else Jackson 1990 (non-exercise)."""
        if self.vo2max_ml_kg_min is not None:
            return float(self.vo2max_ml_kg_min)
        return jackson_vo2max(self.age_years, self.sex, self.height_m, self.mass_kg, self.training_level)

    @property
    def bmi(self) -> float:
        return self.mass_kg / self.height_m ** 2


def recorded_extremes(hr_bpm) -> tuple[float, float] | None:
    """(lowest, highest) HR of a recording, bpm, after a 5-sample running median (a single spike
    of a strap is not a maximum); None with fewer than 5 samples."""
    hr = np.asarray(hr_bpm, dtype=float)
    hr = hr[np.isfinite(hr) & (hr > 0)]
    if hr.size < 5:
        return None
    from numpy.lib.stride_tricks import sliding_window_view

    med = np.sort(sliding_window_view(hr, 5), axis=1)[:, 2]
    return float(med.min()), float(med.max())


def with_recorded_extremes(person: Person, hr_bpm) -> Person:
    """The one rule for HRmax and HRrest wherever a recording is known (simulate, steering,
    fit-heart, calibrate, the benches): the person's values (override or chart), raised to the
    recording's highest HR and lowered to its lowest when the recording exceeds them.  A heart
    cannot beat above its maximum, nor sit below its resting rate while awake, so a recording
    outside the chart proves the chart wrong for this person."""
    from dataclasses import replace

    ext = recorded_extremes(hr_bpm)
    if ext is None:
        return person
    lo, hi = ext
    hr_max, hr_rest = max(person.hr_max(), hi), min(person.hr_rest(), max(lo, 25.0))
    if hr_max == person.hr_max() and hr_rest == person.hr_rest():
        return person
    return replace(person, hr_max_bpm=hr_max, hr_rest_bpm=hr_rest)
