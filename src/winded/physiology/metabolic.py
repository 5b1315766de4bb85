"""Oxygen uptake kinetics, ventilation and the breathing pattern (per-person constants and the
pure functions the physiology step and `frame` use).  Written by hand on numpy arrays (N,):
a few exponentials and a piecewise-linear curve per character, nothing a library offers.

VO2 (ml/kg/min) has its own first-order kinetics toward the metabolic demand (the phase II
"fast component" of Whipp & Wasserman; tau 20-45 s in healthy adults, shorter when trained:
Poole & Jones 2012, "Oxygen uptake kinetics", Compr Physiol 2:933):

    dVO2/dt = (VO2_target - VO2) / tau_vo2,  VO2_target = 3.5 + x (VO2max - 3.5), x = %VO2R demand
    in two compartments, a fast one (tau TAU_FAST_ON_S rising, TAU_FAST_OFF_S falling) and a slow
    one (TAU_SLOW_S), weighted 1 - F_SLOW and F_SLOW (measured below)

The demand x comes from the work (METs) when motion, power or speed is known, or from heart
rate when only HR is known, by inverting the heart's own first-order response (winded's
improved heart model, fitted on other recordings: bench/heart_accuracy.py):
    x_hr = n + tau_hr dn/dt,  dn/dt estimated as (n - n_lp) / TAU_HR_LP_S (a causal low-pass n_lp)
so that while HR is still high in recovery but falling at the heart's slow off-kinetics, the
inferred demand (and VO2) has already fallen: the HR-VO2 hysteresis of recovery.  With both,
x = W_HR x_hr + (1 - W_HR) x_work.

Ventilation VE (l/min) is piecewise linear in VO2 (l/min) between four anchors: rest, the first
ventilatory threshold VT1, the second VT2 (respiratory compensation), and the maximum:
    rest:  VE = EQ_REST x VO2rest              (6-7.5 l/min at rest, DESIGN.md section 4)
    VT1:   VE = EQ_VT1 x VO2(VT1)              (VE/VO2 nadir 20-25 below VT1; Wasserman et al.,
                                                "Principles of Exercise Testing and Interpretation")
    VT2:   VE = EQ_VT2 x VO2(VT2)              (VE/VO2 rises above VT1 with VE/VCO2 flat)
    max:   VEmax = min(EQ_MAX VO2max, VE_MVV_SHARE x MVV)
with VT1/VT2 as fractions of VO2max rising with training, and MVV = 40 FEV1 from the person's
sex, age and height (Hankinson, Odencrantz & Fedan 1999, NHANES III Caucasian equations).
Breathing pattern (Hey et al. 1966: VE rises linearly with tidal volume until VT reaches a
plateau, then rate carries the rise): VT = VT_rest + (VT_plateau - VT_rest) (VE - VE_rest) /
(VE_PLATEAU_SHARE VEmax - VE_rest), capped at VT_plateau = VT_PLATEAU_FVC x FVC; rate = VE / VT.
So the maxima follow the person (rate max = VEmax / VT_plateau: 60-70 for a trained man, as the
shared ramp shows) and nothing caps breathing below what humans reach.
"""
from __future__ import annotations

import numpy as np

VO2_REST = 3.5  # ml/kg/min, 1 MET (ACSM)

TAU_FAST_ON_S = 20.0
"""VO2 is the sum of a fast and a slow compartment, each first order toward the same target:
VO2r = (1 - F_SLOW) fast + F_SLOW slow.  The fast one is the phase II response (tau 20-45 s in
healthy adults: Poole & Jones 2012, "Oxygen uptake kinetics", Compr Physiol 2:933) and, off, the
prompt drop of recovery; the slow one is the slow component on and the slow phase of recovery
(fast and slow EPOC components: Gaesser & Brooks 1984; Borsheim & Bahr 2003).  Values at training
level 5 (+-4 %/class), chosen on a grid on the fitting file zan_gxt (its nine 5-min steps and 30-s
standing rests, VO2max set to its peak 72; model and measurement through the same 15-breath median;
RMSE ml/kg/min and modelled/measured VO2 25 s into the rests): F 0.3/0.45/0.6 x slow tau 60/90/150 s
x fast on tau 20/30 s; F 0.3 5.2-5.9 and 0.62-0.68, F 0.45 4.7-5.4 and 0.74-0.83, F 0.6 with 90 s
and 20 s 4.58 and 0.94 (60 s: 4.50, 0.87; 150 s: 5.00, 0.98).  Single exponentials fitted to its
raw on-transients give 18-65 s (median 46 s); VO2 drops to 40-60 % of its excess within 15-20 s of
each rest, then stays raised (the fast off tau: its raw 30-s rests fit 2-37 s, median 6 s).  Of
the F 0.6 rows, slow tau 150 s is taken: the recovery (the issue's goal) is closest there (0.98),
at +0.4 ml/kg/min RMSE; the face's recovery observation test (30 s after the demo's sprint the
jaw is open, tests/test_face_semantics.py) passes with it and not with 90 s (lip aperture 14.8 mm)."""
TAU_FAST_OFF_S = 4.0
"""Fast compartment falling, s.  Chosen on the same file's eight rests by the share of the
end-of-effort excess (VO2 - 3.5) left at +15/+25/+30 s (bench/metabolic_accuracy.py, work-only
drive, F 0.6 and slow 150 s; measured 0.52/0.53/0.54): tau 8 s 0.65/0.54/0.52, 6 s 0.61/0.53/0.51,
4 s 0.57/0.52/0.50, 2 s 0.55/0.52/0.50; VO2 RMSE on zan_gxt and the ramp unchanged (12.4 %, 8.5 %).
4 s is taken: the measured drop comes within 10-15 s after a ~3-s transit delay the model lacks,
so shorter only chases that delay.  In-sample (the rests are the only recovery with gas exchange)."""
TAU_SLOW_S = 150.0
F_SLOW = 0.6
TAU_HR_LP_S = 15.0
"""Low-pass of the measured NHR whose difference estimates dn/dt for the HR -> demand inversion, s
(long enough that 1-bpm steps of a chest strap do not act through the gain tau_hr / TAU_HR_LP_S)."""
W_HR = 0.5
"""Weight of the HR-inferred demand when work and HR are both known (documented choice,
measured in docs/physiology.md)."""

EQ_REST = 30.0
"""VE/VO2 at rest: 7 l/min at 0.245 l/min for 70 kg (DESIGN.md section 4: rest 6-7.5 l/min)."""
EQ_VT1 = 22.0
"""VE/VO2 at VT1 (nadir 20-25, Wasserman).  Chosen on the fitting file zan_gxt (measured VO2 ->
VE, % of peak VE: 23/26 11.7 %, 22/25 11.1 %, 22.5/24.5 10.9 %; the ramp, scored: 11.7, 11.3, 11.2)."""
EQ_VT2 = 25.0
"""VE/VO2 at VT2 (Wasserman: rising above VT1; the shared test: 24.7-24.8 near 4.1-4.5 l/min)."""
EQ_MAX = 34.0
"""VE/VO2 at VO2max when the lungs do not limit (30-40 at peak exercise, Wasserman)."""
VE_MVV_SHARE = 0.75
"""VEmax / MVV at training level 5: 0.6-0.8 in healthy adults (a breathing reserve of 20-40 %,
ATS/ACCP Statement on Cardiopulmonary Exercise Testing 2003), athletes nearer 0.85;
+-1.5 %/class."""
RR_REST = 13.5
"""Breathing rate at rest, breaths/min (DESIGN.md section 4: 12-15)."""
VT_PLATEAU_FVC = 0.38
"""Tidal-volume plateau as a fraction of FVC: Hey et al. 1966 give ~50-60 % of vital capacity; the
shared tests plateau at 2.2-2.3 l with the subject's predicted FVC 5.7 l.  With VE_PLATEAU_SHARE
chosen on a grid on the fitting file zan_gxt (its measured VE -> rate, RMSE % of range: 0.35/0.62
7.7, 0.38/0.62 7.9, 0.38/0.70 6.5, 0.40/0.70 6.8, 0.42/0.70 8.7; the ramp, scored on: 5.2 at 0.38/0.70)."""
VE_PLATEAU_SHARE = 0.70
"""Share of VEmax at which the tidal volume reaches its plateau (Hey's linear range; zan_gxt above)."""


def male_code(sex: str) -> float:
    """1 male, 0 female, 0.5 unspecified (the mean of both equations)."""
    return {"male": 1.0, "female": 0.0}.get(sex, 0.5)


def _hankinson(age, male, height_m):
    """(FEV1, FVC) litres, Hankinson et al. 1999 (NHANES III, Caucasian adults): b0 + b1 age +
    b2 age^2 + b3 height_cm^2; below the adult equations' age (20 men, 18 women) the adult
    value at that age is used (documented choice: a character, not a growth chart)."""
    age = np.asarray(age, dtype=float)
    h2 = (100.0 * np.asarray(height_m, dtype=float)) ** 2
    am, af = np.maximum(age, 20.0), np.maximum(age, 18.0)
    fev1_m = 0.5536 - 0.01303 * am - 0.000172 * am ** 2 + 0.00014098 * h2
    fvc_m = -0.1933 + 0.00064 * am - 0.000269 * am ** 2 + 0.00018642 * h2
    fev1_f = 0.4333 - 0.00361 * af - 0.000194 * af ** 2 + 0.00011496 * h2
    fvc_f = -0.3560 + 0.01870 * af - 0.000382 * af ** 2 + 0.00014815 * h2
    male = np.asarray(male, dtype=float)
    return (np.maximum(male * fev1_m + (1 - male) * fev1_f, 0.8),
            np.maximum(male * fvc_m + (1 - male) * fvc_f, 1.0))


def thresholds(training_level):
    """(VT1, VT2) as fractions of VO2max: VT1 ~50 % sedentary to ~70 % in endurance athletes, VT2
    ~75 % to ~90 % (the ranges of exercise-testing texts, e.g. Wasserman; the shared trained runner:
    VT1 ~0.72, VT2 ~0.9 of his peak), linear in the training level 0-10 (documented choice)."""
    tl = np.asarray(training_level, dtype=float)
    return 0.50 + 0.02 * tl, 0.75 + 0.014 * tl


def lung_params(age, male, height_m, mass_kg, training_level, vo2max):
    """Per-person breathing constants, dict of arrays (N,): the VE anchors (VO2 l/min, VE l/min)
    at rest, VT1, VT2, max; tidal volumes at rest and plateau (l); VE where VT plateaus."""
    mass = np.asarray(mass_kg, dtype=float)
    vo2max = np.asarray(vo2max, dtype=float)
    tl = np.asarray(training_level, dtype=float)
    fev1, fvc = _hankinson(age, male, height_m)
    vt1, vt2 = thresholds(tl)
    q_rest, q_max = VO2_REST * mass * 1e-3, vo2max * mass * 1e-3
    q1, q2 = vt1 * q_max, vt2 * q_max
    ve_rest = EQ_REST * q_rest
    ve_max = np.minimum(EQ_MAX * q_max, VE_MVV_SHARE * (1.0 + 0.02 * (tl - 5.0)) * 40.0 * fev1)
    ve1 = np.minimum(EQ_VT1 * q1, 0.55 * ve_max)  # keep the anchors increasing when the lungs limit
    ve2 = np.minimum(np.maximum(EQ_VT2 * q2, ve1 + 1e-3), 0.85 * ve_max)
    ve2 = np.maximum(ve2, ve1 + 1e-3)
    vt_rest = ve_rest / RR_REST
    vt_pl = np.maximum(VT_PLATEAU_FVC * fvc, vt_rest + 0.1)
    return dict(q_rest=q_rest, q1=q1, q2=q2, q_max=q_max, ve_rest=ve_rest, ve1=ve1, ve2=ve2, ve_max=ve_max,
                vt_rest=vt_rest, vt_plateau=vt_pl, ve_plateau=np.maximum(VE_PLATEAU_SHARE * ve_max, ve_rest + 1.0))


def ventilation(vo2_ml_kg_min, mass_kg, lp):
    """VE l/min from VO2 (ml/kg/min) through the four anchors of `lung_params` (any broadcast)."""
    q = np.asarray(vo2_ml_kg_min, dtype=float) * mass_kg * 1e-3
    q0, q1, q2, q3 = lp["q_rest"], lp["q1"], lp["q2"], lp["q_max"]
    v0, v1, v2, v3 = lp["ve_rest"], lp["ve1"], lp["ve2"], lp["ve_max"]
    ve = np.where(q < q1, v0 + (v1 - v0) * (q - q0) / (q1 - q0),
                  np.where(q < q2, v1 + (v2 - v1) * (q - q1) / (q2 - q1), v2 + (v3 - v2) * (q - q2) / (q3 - q2)))
    return np.minimum(np.maximum(ve, v0), v3)


def breathing(ve_l_min, lp):
    """(rate breaths/min, tidal volume l) for a ventilation (Hey's pattern, module docstring)."""
    ve = np.asarray(ve_l_min, dtype=float)
    vr, vp = lp["vt_rest"], lp["vt_plateau"]
    vt = np.minimum(vr + (vp - vr) * (ve - lp["ve_rest"]) / (lp["ve_plateau"] - lp["ve_rest"]), vp)
    vt = np.maximum(vt, vr)
    return ve / vt, vt
