"""EPOC, fatigue, breathing and energy: what the paper derives from the normalized heart rate.

EPOC (excess post-exercise oxygen consumption, ml O2 per kg) follows the shape of
Firstbeat's recursive estimate (white paper "Indirect EPOC prediction method based on heart
rate measurement", Firstbeat Technologies 2005/2007; patent US7192401B2: the previous value
plus an upslope and a downslope term, both functions of the intensity %VO2max):

    dE/dt = a(I) - k(I) E                             (E in ml/kg, t in min)
    a(I) = A (exp(B (I - 1)) - exp(B (0.15 - 1)))+    upslope, grows steeply with intensity
    k(I) = k0 / (1 + exp((I - I_half) / s))           downslope, fast at rest, ~0 near max

solved exactly over a step with constant I: E1 = a/k + (E0 - a/k) exp(-k dt).
A, B, k0, I_half, s were fitted (scipy least_squares, relative error) to the nine points of the
white paper's Figure 5 (EPOC after a steady effort at I for t minutes) as digitized in a public
implementation: (0.5, 30 min) 21, (0.6, 10) 20, (0.6, 60) 60, (0.7, 10) 33, (0.7, 30) 85,
(0.7, 60) 137, (0.8, 10) 55, (0.8, 30) 155, (0.9, 10) 88 ml/kg.  The fit reproduces them within
2 ml/kg (tests/test_epoc.py).  So a 30-min moderate run (70 % VO2max) gives ~85 ml/kg and hard
intervals near 90 % VO2max ~90 ml/kg per 10 min of work; at rest EPOC halves in ~8 min.

Fatigue (0..1) for the face stage, documented choice:
    fatigue = 1 - (1 - f_epoc) (1 - f_strain)
    f_epoc   = 1 - exp(-EPOC / (3 EPOC_ref(TL)))     long memory of the session (0.5 at ~2 x the
                                                     EPOC of Training Effect 3: a hard session)
    f_strain = 0.6 * clip((strain - 0.6) / 0.4, 0, 1)^2   acute: NHR low-passed over 60 s
EPOC_ref(TL) is the EPOC for Firstbeat Training Effect 3.0 ("improving"), 60.6 ml/kg at
activity class 7 (Firstbeat TE white paper, as read in the same implementation), scaled
+-12 %/class (the same session tires a trained person less: "an athlete needs to reach higher
EPOC than a beginner to achieve the same Training Effect", Firstbeat).

Breathing and VO2 live in `winded.physiology.metabolic` (own kinetics, thresholds, Hey's pattern).
Energy: 5 kcal per litre of O2 (DESIGN.md section 4).
"""
from __future__ import annotations

import numpy as np

KCAL_PER_L_O2 = 5.0
# EPOC model constants fitted to Firstbeat's Figure 5 (see module docstring)
EPOC_A_ML_KG_MIN = 14.06391
EPOC_B = 4.10281
EPOC_K0_PER_MIN = 0.08419
EPOC_I_HALF = 0.55077
EPOC_S = 0.11145
_A_FLOOR = np.exp(EPOC_B * (0.15 - 1.0))

STRAIN_TAU_S = 60.0
TE3_EPOC_ML_KG_AT_CLASS7 = 60.6


def epoc_rates(intensity):
    """(upslope a ml/kg/min, downslope k 1/min) at intensity %VO2max as a fraction (any shape)."""
    i = np.asarray(intensity, dtype=float)
    a = EPOC_A_ML_KG_MIN * np.maximum(np.exp(EPOC_B * (i - 1.0)) - _A_FLOOR, 0.0)
    k = EPOC_K0_PER_MIN / (1.0 + np.exp((i - EPOC_I_HALF) / EPOC_S))
    return a, k


def epoc_step(epoc_ml_kg, intensity, dt_s):
    """EPOC after dt_s seconds at a constant intensity (fraction of VO2max), exact."""
    a, k = epoc_rates(intensity)
    dt_min = np.asarray(dt_s, dtype=float) / 60.0
    kdt = k * dt_min
    decay = np.exp(-kdt)
    # a/k (1 - e^-kdt) written to stay finite as k -> 0: a dt (1 - e^-kdt)/kdt
    gain = np.where(kdt > 1e-9, -np.expm1(-kdt) / np.maximum(kdt, 1e-300), 1.0) * a * dt_min
    return np.asarray(epoc_ml_kg, dtype=float) * decay + gain


def steady_epoc(intensity, minutes):
    """EPOC (ml/kg) after `minutes` of steady effort at `intensity` from zero."""
    return epoc_step(0.0, intensity, np.asarray(minutes, dtype=float) * 60.0)


def epoc_reference(training_level):
    """EPOC giving Training Effect 3.0 for a training level, ml/kg (see module docstring)."""
    tl = np.asarray(training_level, dtype=float)
    return TE3_EPOC_ML_KG_AT_CLASS7 * np.clip(1.0 + 0.12 * (tl - 7.0), 0.3, 2.0)


def fatigue(epoc_ml_kg, strain, epoc_ref_ml_kg):
    """Fatigue index 0..1 from EPOC (ml/kg) and the 60-s low-passed NHR (see module docstring)."""
    f_epoc = 1.0 - np.exp(-np.asarray(epoc_ml_kg, dtype=float) / (3.0 * np.asarray(epoc_ref_ml_kg)))
    f_strain = 0.6 * np.clip((np.asarray(strain, dtype=float) - 0.6) / 0.4, 0.0, 1.0) ** 2
    return np.clip(1.0 - (1.0 - f_epoc) * (1.0 - f_strain), 0.0, 1.0)
