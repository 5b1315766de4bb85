"""Effort layered over a live face stream, causally: `LiveLayer.step` per output frame.

The rules are the offline ones (`winded.layer`, docs/expression.md "Layering over speech"),
made causal, since a live frame cannot see the future:

* speech activity: the mouth articulates where its opening is above ACTIVE_OPENING or moves
  faster than ACTIVE_SPEED (as offline); a closure inside a word is bridged by holding speech
  active for BRIDGE_S after the last articulating frame (offline bridges gaps shorter than
  BRIDGE_S on both sides; live, the same gaps are bridged at the cost of the mouth's hand-over to
  effort starting BRIDGE_S late);
* the speech weight is 1 the moment speech is active (speech onsets are never delayed) and falls
  to 0 over CROSSFADE_S once it stops (offline: a centred Hann cross-fade of that width);
* a breath: when speech stops and a breath is due (half a breath period since the last
  inhalation, as `place_breaths`), an inhalation gasp starts at once, Ti long (the effort's
  inspiratory fraction of the period, at most 0.8 s) and as strong as the tidal volume; a
  silence that goes on keeps breathing at the effort's rate; speech resuming cuts the gasp
  (it is weighted by 1 - speech weight, as offline).  Pauses cannot be lengthened live.
* the frame is then combined by `winded.layer.combine`, the offline code.

State is a few floats; one `step` costs a few microseconds of numpy on 52 values.
"""
from __future__ import annotations

import numpy as np

from winded.layer import (ACTIVE_OPENING, ACTIVE_SPEED, BRIDGE_S, CROSSFADE_S, OPENING_SHAPES, LayerWeights,
                          _arkit_idx, combine, gasp_jaw)


class LiveLayer:
    """Causal layering of one performer's face stream and one character's effort."""

    def __init__(self, weights: LayerWeights = LayerWeights()):
        self.weights = weights
        self._opening_idx = _arkit_idx(OPENING_SHAPES)
        self._t_prev = None
        self._opening_prev = 0.0
        self._t_articulated = -np.inf
        self._a = 0.0
        self._speaking = False
        self._last_inhale = -np.inf
        self._gasp = None  # (start_s, duration_s, intensity) of the inhalation under way
        self.inhalations = 0
        self.speech_frames = 0

    def step(self, t_s: float, speech, effort, *, rr_bpm: float, nhr: float, tidal_l: float) -> np.ndarray:
        """The layered ARKit frame (52,) at `t_s` from the performer's latest face `speech` (52,)
        and the effort's face `effort` (52,) with its breathing rate, NHR and tidal volume."""
        from winded.breath import TIDAL_FULL_L, _inspiratory_fraction

        speech = np.asarray(speech, float)
        opening = float(speech[self._opening_idx].max())
        dt = 0.0 if self._t_prev is None else max(t_s - self._t_prev, 0.0)
        speed = abs(opening - self._opening_prev) / dt if dt > 0 else 0.0
        if opening > ACTIVE_OPENING or speed > ACTIVE_SPEED:
            self._t_articulated = t_s
        speaking = t_s - self._t_articulated < BRIDGE_S
        if speaking:
            self._a = 1.0
            self.speech_frames += 1
        else:
            self._a = max(0.0, self._a - dt / CROSSFADE_S)
        period = 60.0 / max(float(rr_bpm), 1.0)
        if not speaking and t_s - self._last_inhale >= (0.5 * period if self._speaking else period):
            ti = min(float(_inspiratory_fraction(nhr)) * period, 0.8)
            self._gasp = (t_s, ti, float(np.clip(tidal_l / TIDAL_FULL_L, 0.0, 1.0)))
            self._last_inhale = t_s
            self.inhalations += 1
        gasp = 0.0
        if self._gasp is not None:
            start, ti, intensity = self._gasp
            x = (t_s - start) / ti
            if 0.0 <= x < 1.0:
                gasp = float(gasp_jaw(intensity, x))
            else:
                self._gasp = None
        self._speaking = speaking
        self._t_prev, self._opening_prev = t_s, opening
        return combine(speech[None], np.asarray(effort, float)[None], np.array([self._a]), np.array([gasp]),
                       self.weights)[0]
