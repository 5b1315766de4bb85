"""Keyframe reduction for the animation outputs (glb, Blender script): drop the keys that linear
interpolation between the kept ones reproduces within a tolerance of a weight.

The kept keys are a subset of the frames, chosen by Ramer-Douglas-Peucker with the distance
measured along the value axis (|interpolated - full| at each frame): a segment between two kept
keys is split at its worst frame while that frame is off by more than the tolerance.  The full
curve and the reduced one are both piecewise linear with corners at frames only, so the largest
difference at the frames is the largest difference at any time: the reported `max_error` is
exact, and never above the tolerance.  Several columns reduced together (the glTF weights
channel has one time input for every morph target) keep a frame when any column needs it.

Written here rather than taken from a library: the PyPI simplifiers (rdp, simplification) use the
perpendicular distance of 2-D polylines, which mixes seconds and weights; this needs the value
distance, for many columns at once.  Vectorized: each pass handles every open segment of every
column with numpy (no per-frame Python loop); passes are about log2(frames) for curves that
need keys all along.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from winded.errors import ParameterError


@dataclass(frozen=True)
class KeyReduction:
    """What a reduction gave: `full_keys` and `keys` are summed over the curves (glb: frames x
    columns of its shared channel), `max_error` the largest |reduced - full| of any curve."""
    tolerance: float
    full_keys: int
    keys: int
    max_error: float

    def describe(self) -> str:
        if self.tolerance == 0:
            return f"{self.keys} keys (every frame)"
        return (f"{self.keys} of {self.full_keys} keys ({100 * self.keys / max(self.full_keys, 1):.0f} %), "
                f"max error {self.max_error:.4f} (tolerance {self.tolerance:g})")


def check_tolerance(tolerance: float) -> float:
    tolerance = float(tolerance)
    if not (0.0 <= tolerance <= 0.1):
        raise ParameterError(f"--key-tolerance must be a weight between 0 (every frame) and 0.1, got {tolerance:g}")
    return tolerance


def keep_mask(time_s, values, tolerance: float) -> np.ndarray:
    """(F,) bool: the frames kept so that linear interpolation between them stays within
    `tolerance` of every column of `values` (F,) or (F, K) at every frame.  First and last kept."""
    t = np.asarray(time_s, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    return _rdp(t, v.reshape(t.size, -1), tolerance, np.array([0]), np.array([t.size - 1]))


def keep_masks(time_s, values, tolerance: float) -> np.ndarray:
    """(F, K) bool: keep_mask of each column of `values` (F, K) on its own (every column in the
    same passes: the columns laid end to end, one initial segment each)."""
    t = np.asarray(time_s, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    n, k = v.shape
    starts = np.arange(k) * n
    flat = _rdp(np.tile(t, k), v.T.reshape(-1, 1), tolerance, starts, starts + n - 1)
    return flat.reshape(k, n).T


def _rdp(t, v, tolerance, a, b) -> np.ndarray:
    """Kept frames of t (N,), v (N, C) (the error is the largest over C) from the initial
    segments [a, b] (their ends kept), split at the worst frame while it is off by > tolerance."""
    keep = np.zeros(t.size, dtype=bool)
    if t.size == 0:
        return keep
    keep[a] = keep[b] = True
    if tolerance <= 0:
        keep[:] = True
        return keep
    while a.size:
        inner = b - a - 1
        a, b, inner = a[inner > 0], b[inner > 0], inner[inner > 0]
        if not a.size:
            break
        seg = np.repeat(np.arange(a.size), inner)
        starts = np.cumsum(inner) - inner
        idx = np.arange(inner.sum()) - starts[seg] + a[seg] + 1  # every frame inside a segment
        frac = (t[idx] - t[a[seg]]) / (t[b[seg]] - t[a[seg]])
        va, vb = v[a[seg]], v[b[seg]]
        err = np.abs(va + frac[:, None] * (vb - va) - v[idx]).max(axis=1)
        worst = np.maximum.reduceat(err, starts)
        # the first frame of each segment where its worst error occurs
        at_worst = np.flatnonzero(err == worst[seg])
        first = at_worst[np.unique(seg[at_worst], return_index=True)[1]]
        split = worst > tolerance
        k = idx[first][split]
        keep[k] = True
        a, b = np.concatenate([a[split], k]), np.concatenate([k, b[split]])
    return keep


def max_error(time_s, values, kept_time_s, kept_values) -> float:
    """The largest |linear interpolation of the kept keys - values| over every frame and column."""
    t = np.asarray(time_s, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64).reshape(t.size, -1)
    kv = np.asarray(kept_values, dtype=np.float64).reshape(len(kept_time_s), -1)
    kt = np.asarray(kept_time_s, dtype=np.float64)
    # the segment of each frame, then one vectorized interpolation for every column
    j = np.clip(np.searchsorted(kt, t, side="right") - 1, 0, max(kt.size - 2, 0))
    if kt.size == 1:
        return float(np.abs(v - kv[0]).max(initial=0.0))
    frac = ((t - kt[j]) / (kt[j + 1] - kt[j]))[:, None]
    return float(np.abs(kv[j] + frac * (kv[j + 1] - kv[j]) - v).max(initial=0.0))
