"""Mechanics stage: segment energies, mechanical power (W, W/kg) and work over a trailing window.

Per segment s and frame t (segment model: `winded.body`):

    PE  = m g y_com                 (reference height: world y = 0)
    KEt = 1/2 m |v_com|^2
    KEr = 1/2 sum_k I_k w_k^2       (w in the segment's principal frame)

Power is the sum of the absolute time derivatives of a set of energy terms, which depends on
the method (Winter 1979, "no transfer" and the two transfer variants; the paper compares
the whole-body centre of mass, upper/lower body and per-limb sums and keeps the latter):

    segments          sum_s |dPE_s/dt| + |dKEt_s/dt| + |dKEr_s/dt|     (default, the paper's)
    within_segment    sum_s |d(PE_s + KEt_s + KEr_s)/dt|               (transfer within segment)
    between_segments  |d sum_s (PE_s + KEt_s + KEr_s)/dt|              (within and between)
    com               |dPE/dt| + |dKE/dt| of the whole-body centre of mass
    upper_lower       the same for the upper-body (head, trunk, arms) and lower-body (legs)
                      centres of mass, summed

Frame-rate independence: energies come from positions low-pass filtered at `cutoff_hz`
(a fixed frequency in Hz, not in frames) and power is |dE/dt| evaluated on a grid of at least
ANALYSIS_RATE_HZ, so sum(power dt) is the total variation of the smooth energies whatever the
clip's frame rate (docs/mechanics.md measures 30/60/120 fps within 1 %).

Offline (`compute_mechanics`): glitch frames repaired, zero-phase Butterworth
(`winded.dsp.sosfiltfilt`, scipy's sosfiltfilt without its 0.6-1 s import), the filtered tracks
interpolated by not-a-knot cubic splines (`winded.dsp.cubic_spline_upsampled`, scipy's
CubicSpline) onto >= 120 Hz and differentiated exactly there, the power averaged back over each
frame's interval.  Live (`StreamingMechanics`): the same Butterworth run causally
(`winded.dsp.sosfilt` with state) on an internal 120 Hz clock (irregular frame
times are linearly resampled onto it), backward differences.  Both call `_energies`, `_power`
and the trailing-window work rule, so they differ only in filtering and differentiation.
Written on numpy/scipy by hand: no maintained library computes Winter's segmental energies
from an arbitrary skeleton (OpenSim needs its own models; kineticstoolkit has no segment
energetics).

Filter cut-off convention: `cutoff_hz` is the -3 dB point of the *whole* filter.  The causal
2nd-order Butterworth is designed at `cutoff_hz`; the zero-phase one runs that filter twice,
so it is designed at cutoff_hz / 0.802 (Robertson & Dowling 2003, J Electromyogr Kinesiol
13:569, correction for n passes of an order-N Butterworth: C = (2^(1/n) - 1)^(1/(2N)); n = 2,
N = 2 gives 0.802; also in Winter 2009, Biomechanics and Motor Control of Human Movement).

Size: one module because the offline `compute_mechanics` and the causal `StreamingMechanics`
must share the energy, power and work code line for line (the live result is compared with the
offline one on the same clip); splitting them would split that shared core from its two users.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np

from winded import dsp

from winded.body import G_M_S2, REGIONS, BodyModel, segment_state
from winded.errors import InputError, ParameterError, check_range
from winded.motion.fk import quat_multiply

METHODS = ("segments", "com", "upper_lower", "within_segment", "between_segments")
FILTER_ORDER = 2
TWO_PASS_CORRECTION = (2 ** 0.5 - 1) ** 0.25  # 0.802, Robertson & Dowling 2003 (module docstring)
UPPER_REGIONS = ("head", "trunk", "arms")
PREROLL_S = 0.5  # settling history of the live filter, s (3 time constants at 6 Hz)
ANALYSIS_RATE_HZ = 120.0  # offline energies and power are evaluated at >= this rate (see compute_mechanics)


# --------------------------------------------------------------------------- result type
@dataclass(frozen=True)
class Mechanics:
    """Per-frame mechanics of one clip (or of a chained session).

    time_s : np.ndarray [shape=(F,)]               s, increasing
    dt_s : float                                   nominal frame time, s
    segment_names : tuple[str] [shape=(S,)]
    potential_j, kinetic_translational_j, kinetic_rotational_j : np.ndarray [shape=(F, S)]  J
    power_w : np.ndarray [shape=(F,)]              mechanical power >= 0, W
    power_w_per_kg : np.ndarray [shape=(F,)]       power / body mass (without loads), W/kg
    work_j : np.ndarray [shape=(F,)]               work over the trailing `window_s`, J
    power_w_by_region : dict[str, (F,)]            head, trunk, arms, legs (same method applied
                                                   to each region's segments alone; for the
                                                   transfer and CoM methods they need not sum
                                                   to `power_w`)
    body_mass_kg, displaced_mass_kg : float        body; body + loads
    method : str                                   one of METHODS
    window_s : float                               trailing window of `work_j`, s
    info : dict                                    cut-off, filter, frame rate, ...
    """

    time_s: np.ndarray
    dt_s: float
    segment_names: tuple[str, ...]
    potential_j: np.ndarray
    kinetic_translational_j: np.ndarray
    kinetic_rotational_j: np.ndarray
    power_w: np.ndarray
    power_w_per_kg: np.ndarray
    work_j: np.ndarray
    power_w_by_region: dict
    body_mass_kg: float
    displaced_mass_kg: float
    method: str
    window_s: float = 1.0
    info: dict = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.time_s.shape[0])

    @property
    def duration_s(self) -> float:
        return self.n_frames * self.dt_s

    @property
    def potential_total_j(self) -> np.ndarray:
        """PE summed over segments, J [shape=(F,)]."""
        return self.potential_j.sum(axis=1)

    @property
    def kinetic_translational_total_j(self) -> np.ndarray:
        return self.kinetic_translational_j.sum(axis=1)

    @property
    def kinetic_rotational_total_j(self) -> np.ndarray:
        return self.kinetic_rotational_j.sum(axis=1)

    def _with_power(self, power_w, by_region, time_s=None, **kw) -> "Mechanics":
        t = self.time_s if time_s is None else np.asarray(time_s, dtype=float)
        return replace(self, time_s=t, power_w=power_w, power_w_per_kg=power_w / self.body_mass_kg,
                       power_w_by_region=by_region, work_j=trailing_work(t, power_w, self.window_s, self.dt_s), **kw)

    def resampled(self, time_s) -> "Mechanics":
        """Linear interpolation of every curve onto `time_s` (clamped at the ends).

        `time_s` may be any times inside the clip (also repeated or wrapped ones, as when
        looping); `work_j` is interpolated too, not recomputed.
        """
        t = np.asarray(time_s, dtype=float).ravel()
        if t.size == 0 or not np.all(np.isfinite(t)):
            raise ParameterError("resampled: time_s must be a non-empty array of finite times, s")
        src = self.time_s

        def interp(a):
            a = np.asarray(a)
            if a.ndim == 1:
                return np.interp(t, src, a)
            flat = a.reshape(a.shape[0], -1)
            return np.stack([np.interp(t, src, flat[:, k]) for k in range(flat.shape[1])], axis=1).reshape((t.size,) + a.shape[1:])

        d = np.diff(t)
        dt = float(dsp.median(d)) if d.size and dsp.median(d) > 0 else self.dt_s
        return replace(self, time_s=t, dt_s=dt, potential_j=interp(self.potential_j),
                       kinetic_translational_j=interp(self.kinetic_translational_j),
                       kinetic_rotational_j=interp(self.kinetic_rotational_j),
                       power_w=interp(self.power_w), power_w_per_kg=interp(self.power_w_per_kg),
                       work_j=interp(self.work_j),
                       power_w_by_region={k: interp(v) for k, v in self.power_w_by_region.items()})

    def retimed(self, time_s) -> "Mechanics":
        """The same frames stamped with new, strictly increasing times (work recomputed)."""
        t = np.asarray(time_s, dtype=float).ravel()
        if t.shape != self.time_s.shape:
            raise ParameterError(f"retimed: need {self.n_frames} times, got {t.size}")
        if t.size > 1 and not np.all(np.diff(t) > 0):
            raise ParameterError("retimed: time_s must be strictly increasing")
        d = np.diff(t)
        dt = float(dsp.median(d)) if d.size else self.dt_s
        return replace(self, dt_s=dt)._with_power(self.power_w, self.power_w_by_region, time_s=t)

    def at_rest(self) -> "Mechanics":
        """Standing still: power 0, kinetic energies 0, potential energy kept."""
        z = np.zeros_like(self.power_w)
        return replace(self, kinetic_translational_j=np.zeros_like(self.kinetic_translational_j),
                       kinetic_rotational_j=np.zeros_like(self.kinetic_rotational_j),
                       )._with_power(z, {k: np.zeros_like(v) for k, v in self.power_w_by_region.items()})

    def tiled(self, n: int) -> "Mechanics":
        """The clip looped `n` times (power is a per-frame rate, so the seams add nothing)."""
        if int(n) != n or n < 1:
            raise ParameterError(f"tiled: n must be a positive integer, got {n!r}")
        n = int(n)
        span = self.n_frames * self.dt_s
        t = (self.time_s[None, :] + span * np.arange(n)[:, None]).ravel()
        tile = lambda a: np.concatenate([a] * n, axis=0)  # noqa: E731
        out = replace(self, potential_j=tile(self.potential_j),
                      kinetic_translational_j=tile(self.kinetic_translational_j),
                      kinetic_rotational_j=tile(self.kinetic_rotational_j))
        return out._with_power(tile(self.power_w), {k: tile(v) for k, v in self.power_w_by_region.items()}, time_s=t)

    @staticmethod
    def concatenate(parts, *, restart_time: bool = False) -> "Mechanics":
        """Join clips on one timeline; work over the trailing window spans the joins.

        parts : sequence of Mechanics with the same segments and method
        restart_time : False: keep each part's times (they must increase across the joins,
                       as after `retimed`); True: each part starts one frame after the previous
        """
        parts = list(parts)
        if not parts:
            raise ParameterError("concatenate: need at least one Mechanics")
        first = parts[0]
        for p in parts[1:]:
            if p.segment_names != first.segment_names:
                raise ParameterError("concatenate: parts have different segments (build them with the same body settings)")
            if p.method != first.method:
                raise ParameterError(f"concatenate: parts use different methods ({first.method}, {p.method})")
        times = []
        offset = 0.0
        for p in parts:
            if restart_time:
                times.append(p.time_s - p.time_s[0] + offset)
                offset = times[-1][-1] + p.dt_s
            else:
                times.append(p.time_s)
        t = np.concatenate(times)
        if t.size > 1 and not np.all(np.diff(t) > 0):
            raise ParameterError("concatenate: times must increase across parts; place them with retimed() "
                                 "or pass restart_time=True")
        cat = lambda name: np.concatenate([getattr(p, name) for p in parts], axis=0)  # noqa: E731
        power = cat("power_w")
        by_region = {k: np.concatenate([p.power_w_by_region[k] for p in parts]) for k in first.power_w_by_region}
        d = np.diff(t)
        dt = float(dsp.median(d)) if d.size else first.dt_s
        out = replace(first, dt_s=dt, potential_j=cat("potential_j"),
                      kinetic_translational_j=cat("kinetic_translational_j"),
                      kinetic_rotational_j=cat("kinetic_rotational_j"),
                      displaced_mass_kg=max(p.displaced_mass_kg for p in parts),
                      info=dict(first.info, parts=len(parts)))
        return out._with_power(power, by_region, time_s=t)


@dataclass(frozen=True)
class MechanicsFrame:
    """One live frame: power_w (W), power_w_per_kg (W/kg), work_j (J over the trailing window),
    power_w_by_region {head, trunk, arms, legs: W}, t_s (time of the internal clock tick, s)."""

    power_w: float
    power_w_per_kg: float
    work_j: float
    power_w_by_region: dict
    t_s: float


# --------------------------------------------------------------------------- shared code
def _energies(body: BodyModel, vel_m_s: np.ndarray, omega_rad_s: np.ndarray, com_m: np.ndarray):
    """PE, KEt, KEr per segment, J [shape=(F, S)] each.

    com_m, vel_m_s : (F, S, 3) world; omega_rad_s : (F, S, 3) in the segment principal frame.
    """
    m = body.mass_kg
    pe = m * G_M_S2 * com_m[..., 1]
    ket = 0.5 * m * np.einsum("fsc,fsc->fs", vel_m_s, vel_m_s)
    ker = 0.5 * np.einsum("fsc,sc->fs", omega_rad_s ** 2, body.inertia_kg_m2)
    return pe, ket, ker


def _com_terms(m, com, vel):
    """[PE, KE] of the centre of mass of masses m (S,) -> (F, 2)."""
    mt = m.sum()
    if mt <= 0:
        return np.zeros(com.shape[:1] + (2,))
    c = np.einsum("fsc,s->fc", com, m) / mt
    v = np.einsum("fsc,s->fc", vel, m) / mt
    return np.stack([mt * G_M_S2 * c[:, 1], 0.5 * mt * np.einsum("fc,fc->f", v, v)], axis=1)


def _terms(method: str, body: BodyModel, pe, ket, ker, com, vel, mask: np.ndarray) -> np.ndarray:
    """Energy terms (F, K) whose absolute time derivatives sum to the power of `method`,
    restricted to the segments in `mask` (S,)."""
    if method == "segments":
        return np.concatenate([pe[:, mask], ket[:, mask], ker[:, mask]], axis=1)
    if method == "within_segment":
        return (pe + ket + ker)[:, mask]
    if method == "between_segments":
        return (pe + ket + ker)[:, mask].sum(axis=1, keepdims=True)
    m = np.where(mask, body.mass_kg, 0.0)
    if method == "com":
        return _com_terms(m, com, vel)
    if method == "upper_lower":
        upper = np.isin(body.region, UPPER_REGIONS)
        return np.concatenate([_com_terms(np.where(upper, m, 0.0), com, vel),
                               _com_terms(np.where(~upper, m, 0.0), com, vel)], axis=1)
    raise ParameterError(f"method must be one of {', '.join(METHODS)}, got {method!r}")


def _power(method: str, body: BodyModel, pe, ket, ker, com, vel, rate) -> tuple[np.ndarray, dict]:
    """Total power (F,) and power by region, W.  `rate(terms (F,K)) -> dterms/dt (F,K)` is the
    differentiation of the caller (central offline, backward live)."""
    if method in ("segments", "within_segment"):  # additive: one pass, regions are column sums
        if method == "segments":
            per_seg = np.abs(rate(pe)) + np.abs(rate(ket)) + np.abs(rate(ker))
        else:
            per_seg = np.abs(rate(pe + ket + ker))
        return per_seg.sum(axis=1), {r: per_seg[:, body.region == r].sum(axis=1) for r in REGIONS}
    all_mask = np.ones(body.n_segments, dtype=bool)
    total = np.abs(rate(_terms(method, body, pe, ket, ker, com, vel, all_mask))).sum(axis=1)
    by_region = {}
    for r in REGIONS:
        mask = body.region == r
        by_region[r] = np.abs(rate(_terms(method, body, pe, ket, ker, com, vel, mask))).sum(axis=1) if mask.any() \
            else np.zeros_like(total)
    return total, by_region


def trailing_work(time_s: np.ndarray, power_w: np.ndarray, window_s: float, dt_s: float) -> np.ndarray:
    """Work over the trailing window (t - window_s, t], J [shape=(F,)].

    Rectangle rule with each frame's own interval (the first frame uses dt_s); shorter at the
    start of a clip, where less than a window of history exists.  The live path applies the
    same rule with a running sum.
    """
    t = np.asarray(time_s, dtype=float)
    if t.size == 0:
        return np.zeros(0)
    step = np.diff(t, prepend=t[0] - dt_s)
    cum = np.concatenate([[0.0], np.cumsum(power_w * step)])
    # frames with t_i > t - window_s; a frame exactly one window back (up to rounding) is out
    start = np.searchsorted(t, t - window_s + 1e-6 * dt_s, side="right")
    return cum[1:] - cum[start]


def _frame_average(tf: np.ndarray, p_fine: np.ndarray, time_s: np.ndarray, dt: float) -> np.ndarray:
    """Mean of a fine-grid power over each frame's interval [t - dt/2, t + dt/2] (clipped to
    the clip), so that sum(power dt) equals the integral of the fine power."""
    c = np.concatenate([[0.0], np.cumsum(0.5 * (p_fine[1:] + p_fine[:-1]) * np.diff(tf))])
    lo = np.clip(time_s - 0.5 * dt, tf[0], tf[-1])
    hi = np.clip(time_s + 0.5 * dt, tf[0], tf[-1])
    return (np.interp(hi, tf, c) - np.interp(lo, tf, c)) / np.maximum(hi - lo, 1e-12)


def _quat_conj(q):
    return q * np.array([-1.0, -1.0, -1.0, 1.0])


def _rotvec(q):
    """Rotation vectors (..., 3), rad, of unit quaternions (..., 4)."""
    q = np.where(q[..., 3:4] < 0, -q, q)
    v = q[..., :3]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., 3:4])
    scale = np.where(s > 1e-12, angle / np.maximum(s, 1e-300), 2.0 / np.maximum(q[..., 3:4], 1e-12))
    return v * scale


def _body_omega(q_from, q_to, dt):
    """Angular velocity in the body frame, rad/s, that turns q_from into q_to over dt."""
    return _rotvec(quat_multiply(_quat_conj(q_from), q_to)) / dt


def _continuous_quats(q):
    """Flip signs along axis 0 so that consecutive quaternions have dot >= 0 (for filtering)."""
    q = np.array(q, dtype=float)
    if q.shape[0] < 2:
        return q
    dots = np.einsum("f...c,f...c->f...", q[1:], q[:-1])
    sign = np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=0)
    q[1:] *= sign[..., None]
    return q


GLITCH_M = 0.25  # a segment CoM this far from its 5-frame running median is a glitch, m
# live: faster than this a segment jump is a glitch (fastest human segments: a pitcher's hand
# ~40 m/s is the extreme; sprinting feet and punching hands stay below ~15 m/s)
MAX_SEGMENT_SPEED_M_S = 40.0
# live: a pose cut (a loop seam: the clip starting over; a take change) moves the whole body
# at once.  Its mark is the mass-weighted RMS deviation of the segment centres of mass from
# their constant-velocity prediction (the second difference, `pose_step_rms`).  Measured on the
# 14 shared clips at 30, 60 and 120 fps: real motion stays below 0.035 m (one 0.11 m frame: a
# capture glitch in 001_14, best dropped anyway) and below 21 times its running mean over the
# last second, 17 or less where it exceeds 0.01 m; the loop seams of the same clips are 0.058 m
# and more and 13 times the running mean and more.  A cut needs both; below it, a seam adds
# less than the clip's own peak power (tests/test_seams.py).
LIVE_CUT_M = 0.04
LIVE_CUT_RATIO = 10.0
LIVE_CUT_MEAN_S = 1.0  # time constant of the running mean of the deviation, s


# Clip ends: a pose jump in the first or last frames (a converter's lead-in pose, a take cut a
# frame late) is not motion.  The zero-phase filter's odd extension at the clip's edge doubles
# such a step and turns it into power: in the calm clip 002_05 a whole-body step of 2 cm in
# frame 0 gave 5.4 W/kg, 4 cm 20 W/kg, 8 cm 78 W/kg, 15 cm 270 W/kg (the clip's own peak:
# 5.4 W/kg), repeated at every loop seam.  Measured on the 14 shared clips at their rates and
# at half of them: the mass-weighted RMS second difference of the segment centres of mass in
# the first and last 0.05 s is at most 1.63 times the clip's 99th percentile, except at the
# last frame of 006_10 (2.38 times): a repeat of the frame before it, the body stopping dead
# in 1/60 s, 18.6 W/kg at every seam against 14.6 W/kg inside the clip, which this repair is
# for.  A false alarm would only replace a few end frames by their extrapolation.
END_CUT_RATIO = 2.0
END_CUT_MIN_M = 0.01   # below this the step is noise whatever the clip (1 cm: < 0.5 W/kg)
END_CUT_S = 0.05       # how far into each end a cut is looked for (at least 3 frames)


def pose_step_rms(com: np.ndarray, mass_kg: np.ndarray) -> np.ndarray:
    """Mass-weighted RMS over segments of the second difference of the segment centres of mass,
    m [shape=(F-2,)]; entry i is centred on frame i + 1.  A pose jump of d metres (every
    segment moved) shows as d on both frames beside it; smooth motion as a dt^2."""
    d2 = com[2:] - 2.0 * com[1:-1] + com[:-2]
    w = mass_kg / mass_kg.sum()
    return np.sqrt(np.einsum("fsc,fsc,s->f", d2, d2, w))


def _repair_ends(com: np.ndarray, q: np.ndarray, mass_kg: np.ndarray, fps: float):
    """Leading (trailing) frames before (after) a pose jump near a clip end are replaced by the
    linear extrapolation of the first (last) two frames of the motion itself.  Returns
    (com, q, replaced frame indices)."""
    F = com.shape[0]
    n = max(3, int(round(END_CUT_S * fps)))
    if F < 4 * n:
        return com, q, []
    r = pose_step_rms(com, mass_kg)
    thr = max(END_CUT_MIN_M, END_CUT_RATIO * float(dsp.percentile(r, 99)))
    lit = np.flatnonzero(r[:n] > thr)
    head = int(lit[-1]) + 1 if lit.size else 0            # frames [0, head) go
    lit = np.flatnonzero(r[-n:] > thr)
    tail = F - (r.size - n + int(lit[0]) + 2) if lit.size else 0  # frames [F - tail, F) go
    if not head and not tail:
        return com, q, []
    com, q = com.copy(), q.copy()
    for arr in (com, q):
        if head:
            arr[:head] = arr[head] + (np.arange(head) - head)[:, None, None] * (arr[head + 1] - arr[head])
        if tail:
            last = F - tail - 1
            arr[last + 1:] = arr[last] + np.arange(1, tail + 1)[:, None, None] * (arr[last] - arr[last - 1])
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return com, q, list(range(head)) + list(range(F - tail, F))


def _repair_glitches(com: np.ndarray, q: np.ndarray):
    """Frames where a segment's centre of mass leaves its 5-frame running median (the end
    frames: the extrapolation of their two neighbours) by more than GLITCH_M (a converter's
    T-pose frame, a marker swap) are replaced by interpolation between the neighbouring good
    frames, for every segment.  Smooth motion never trips it: the median of a monotone stretch
    is the sample itself, so even a 15 m/s hand at 30 fps (0.5 m per frame) stays within the
    threshold away from its turning points, where it is slow.  Returns (com, q, repaired
    frame indices)."""
    F = com.shape[0]
    if F < 5:
        return com, q, []
    med = dsp.running_median(com, 5)
    # the two end frames are judged against the straight-line extrapolation of their neighbours
    med[0] = 2 * com[1] - com[2]
    med[-1] = 2 * com[-2] - com[-3]
    bad = np.any(np.linalg.norm(com - med, axis=-1) > GLITCH_M, axis=1)
    if not bad.any() or bad.all():
        return com, q, []
    good = np.flatnonzero(~bad)
    idx = np.flatnonzero(bad)
    com, q = com.copy(), q.copy()
    for arr in (com, q):
        flat = arr.reshape(F, -1)
        for c in range(flat.shape[1]):  # S*3 or S*4 channels, once per clip with glitches
            flat[idx, c] = np.interp(idx, good, flat[good, c])
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return com, q, [int(i) for i in idx]


def _design(cutoff_hz: float, fs_hz: float, two_pass: bool):
    fc = cutoff_hz / TWO_PASS_CORRECTION if two_pass else cutoff_hz
    if fc >= 0.45 * fs_hz:
        raise ParameterError(f"cut-off {cutoff_hz} Hz is too high for {fs_hz:.4g} frames/s; it must stay below "
                             f"{0.45 * fs_hz * (TWO_PASS_CORRECTION if two_pass else 1):.3g} Hz (use --cutoff-hz)")
    return dsp.butter_lowpass_sos(FILTER_ORDER, fc, fs_hz)


def _check_params(method, cutoff_hz, window_s):
    if method not in METHODS:
        raise ParameterError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    check_range("cut-off frequency", cutoff_hz, 0.5, 50, unit="Hz")
    check_range("work window", window_s, 0.05, 600, unit="s")


# --------------------------------------------------------------------------- offline
def compute_mechanics(motion, body: BodyModel, *, method: str = "segments", cutoff_hz: float = 6.0,
                      window_s: float = 1.0) -> Mechanics:
    """Energies, power and work of a whole clip (glitch repair, zero-phase filtering, exact
    cubic-spline derivatives on a >= 120 Hz grid, power averaged back per frame).

    motion : winded.motion.Motion          with the skeleton `body` was built on
    method : one of METHODS                 (see the module docstring)
    cutoff_hz : float in [0.5, 50]          -3 dB point of the zero-phase low-pass, Hz
    window_s : float in [0.05, 600]         trailing window of `work_j`, s
    """
    _check_params(method, cutoff_hz, window_s)
    if motion.positions_m.shape[1] != body.n_joints:
        raise ParameterError(f"the body was built on a skeleton of {body.n_joints} joints, the motion has {motion.positions_m.shape[1]}")
    F = motion.n_frames
    if F < 3:
        raise InputError(f"{motion.source}: mechanics need at least 3 frames, the clip has {F}")
    dt = float(motion.dt_s)
    fs = 1.0 / dt
    sos = _design(cutoff_hz, fs, two_pass=True)
    com, rot = segment_state(body, motion.positions_m, motion.rotations_xyzw)
    com, rot, ends = _repair_ends(com, _continuous_quats(rot), body.mass_kg, fs)
    com, rot, repaired = _repair_glitches(com, rot)
    repaired = sorted(set(ends) | set(repaired))
    # odd (point-symmetric) extension over 3 cut-off periods, so the filter has settled on the
    # clip's own trend by its first frame (scipy's default of 9 samples leaves a ~1 % transient)
    padlen = min(max(3 * (2 * len(sos) + 1), int(np.ceil(3.0 * fs / cutoff_hz))), F - 1)
    com_f = dsp.sosfiltfilt(sos, com, padlen)
    q_f = dsp.sosfiltfilt(sos, rot, padlen)
    time_s = np.arange(F) * dt
    # Analysis grid: the filtered tracks are interpolated by cubic splines onto >= ANALYSIS_RATE_HZ
    # (an integer multiple of the frame rate), differentiated exactly there, and the power is
    # averaged back over each frame's interval.  This keeps the result independent of the
    # clip's frame rate (docs/mechanics.md: 30/60/120 fps).
    up = max(1, int(np.ceil(ANALYSIS_RATE_HZ / fs - 1e-9)))
    tf = np.arange((F - 1) * up + 1) * (dt / up)
    com_u, vel_u = dsp.cubic_spline_upsampled(com_f, dt, up)
    q_u, qd_u = dsp.cubic_spline_upsampled(q_f, dt, up)
    n2 = np.einsum("...c,...c->...", q_u, q_u)[..., None]
    # body-frame angular velocity of a (not exactly unit) quaternion track: 2 conj(q) qdot / |q|^2
    omega_u = 2.0 * quat_multiply(_quat_conj(q_u), qd_u)[..., :3] / n2
    pe_u, ket_u, ker_u = _energies(body, vel_u, omega_u, com_u)
    dtf = dt / up
    p_u, reg_u = _power(method, body, pe_u, ket_u, ker_u, com_u, vel_u, lambda e: np.gradient(e, dtf, axis=0))
    power = _frame_average(tf, p_u, time_s, dt)
    by_region = {r: _frame_average(tf, v, time_s, dt) for r, v in reg_u.items()}
    pe, ket, ker = pe_u[::up], ket_u[::up], ker_u[::up]
    info = {"cutoff_hz": float(cutoff_hz), "filter": f"Butterworth order {FILTER_ORDER}, zero-phase (forward-backward)",
            "differentiation": f"cubic spline, analysed at {fs * up:.4g} Hz", "analysis_upsampling": up,
            "repaired_frames": repaired, "end_frames_replaced": ends, "fps": fs, "source": motion.source, "trunk": body.trunk,
            "sex_table": body.info.get("de_leva_table")}
    return Mechanics(time_s=time_s, dt_s=dt, segment_names=body.segment_names, potential_j=pe,
                     kinetic_translational_j=ket, kinetic_rotational_j=ker, power_w=power,
                     power_w_per_kg=power / body.body_mass_kg,
                     work_j=trailing_work(time_s, power, window_s, dt), power_w_by_region=by_region,
                     body_mass_kg=body.body_mass_kg, displaced_mass_kg=body.total_mass_kg, method=method,
                     window_s=float(window_s), info=info)


# --------------------------------------------------------------------------- live
class StreamingMechanics:
    """Causal mechanics, one frame at a time (for `winded live` and `winded replay`).

    Frames may arrive at irregular times: each push is linearly resampled onto an internal
    clock of `rate_hz` ticks per second, where the causal Butterworth (`sosfilt` with state)
    and backward differences run; the result is that of the latest tick.  A gap longer than
    `max_gap_s` (a paused stream) restarts the filter at the new frame.  Frames whose time does
    not increase are dropped (the previous result is returned), and so are glitch frames in
    which a segment jumps faster than MAX_SEGMENT_SPEED_M_S (counted in `rejected_frames`;
    three in a row restart the filter: the character really moved).
    """

    def __init__(self, body: BodyModel, *, method: str = "segments", cutoff_hz: float = 6.0,
                 window_s: float = 1.0, rate_hz: float = ANALYSIS_RATE_HZ, max_gap_s: float = 0.5):
        _check_params(method, cutoff_hz, window_s)
        check_range("internal rate", rate_hz, 10, 1000, unit="Hz")
        self.body, self.method, self.window_s = body, method, float(window_s)
        self.dt = 1.0 / float(rate_hz)
        self.max_gap_s = float(max_gap_s)
        self.sos = _design(cutoff_hz, float(rate_hz), two_pass=False)
        self.rejected_frames = 0  # glitch frames dropped since construction
        self._mass_w = body.mass_kg / body.mass_kg.sum()
        self._zi0 = dsp.sosfilt_zi(self.sos)  # (sections, 2)
        self.reset()

    def reset(self) -> None:
        self._last_t = None      # time of the last pushed frame
        self._last_x = None      # its packed com+quat vector (S*7,)
        self._tick = None        # time of the last internal tick
        self._zi = None
        self._hist = deque()     # up to 3 filtered samples (com, q) for the differences
        self._prev = None        # energies, com and velocity of the previous tick
        self._work = deque()     # (tick time, power * dt)
        self._work_sum = 0.0
        self._frame = MechanicsFrame(0.0, 0.0, 0.0, {r: 0.0 for r in REGIONS}, 0.0)
        self._glitches = 0       # consecutive dropped glitch frames
        self._last_v = None      # segment CoM velocities between the last two accepted frames (S*3,)
        self._dev_mean = None    # running mean of the deviation from the predicted pose, m

    def _pack(self, positions_m, rotations_xyzw):
        pos = np.asarray(positions_m, dtype=float)
        rot = np.asarray(rotations_xyzw, dtype=float)
        J = self.body.n_joints
        if pos.shape != (J, 3) or rot.shape != (J, 4):
            raise InputError(f"live frame: expected positions ({J}, 3) and rotations ({J}, 4), got {pos.shape} and {rot.shape}")
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(rot))):
            raise InputError("live frame: positions or rotations contain NaN or infinite values")
        com, q = segment_state(self.body, pos[None], rot[None])
        q = q[0]
        if self._last_x is not None:  # keep the quaternion sign continuous with the previous frame
            prev = self._last_x[self.body.n_segments * 3:].reshape(-1, 4)
            q = np.where(np.einsum("sc,sc->s", q, prev)[:, None] < 0, -q, q)
        return np.concatenate([com[0].ravel(), q.ravel()])

    def push(self, positions_m, rotations_xyzw, t_s: float) -> MechanicsFrame:
        """positions_m (J,3) world m, rotations_xyzw (J,4) world, t_s frame time s -> MechanicsFrame."""
        t = float(t_s)
        if not np.isfinite(t):
            raise InputError(f"live frame: time {t_s!r} is not a finite number of seconds")
        if self._last_t is not None and t <= self._last_t:
            return self._frame
        x = self._pack(positions_m, rotations_xyzw)
        if self._last_t is None or t - self._last_t > self.max_gap_s:
            self.reset()
            self._last_t, self._last_x, self._tick = t, x, t
            return self._frame
        # a segment jumping faster than any human limb (a glitch frame) is dropped; three in a
        # row are taken as a real jump (a teleported character) and restart the filter
        S3 = self.body.n_segments * 3
        step = x[:S3] - self._last_x[:S3]
        jump = np.max(np.linalg.norm(step.reshape(-1, 3), axis=1))
        cut = False
        if self._last_v is not None:  # a pose cut (LIVE_CUT_M): the whole body off its course
            dev = (step - self._last_v * (t - self._last_t)).reshape(-1, 3)
            dev_m = float(np.sqrt(np.einsum("sc,sc,s->", dev, dev, self._mass_w)))
            # no running mean yet (the third frame after a reset): the absolute test alone
            cut = dev_m > LIVE_CUT_M and (self._dev_mean is None or dev_m > LIVE_CUT_RATIO * self._dev_mean)
        if cut or jump > GLITCH_M + MAX_SEGMENT_SPEED_M_S * (t - self._last_t):
            self._glitches += 1
            self.rejected_frames += 1
            if self._glitches < 3:
                return self._frame
            self.reset()
            self._last_t, self._last_x, self._tick = t, x, t
            return self._frame
        self._glitches = 0
        if self._last_v is not None:
            a = min(1.0, (t - self._last_t) / LIVE_CUT_MEAN_S)
            self._dev_mean = dev_m if self._dev_mean is None else (1 - a) * self._dev_mean + a * dev_m
        self._last_v = step / (t - self._last_t)
        if self._zi is None:
            self._preroll(x, t)
        # ticks of the internal clock in (last tick, t]
        n = int(np.floor((t - self._tick) / self.dt + 1e-9))
        if n <= 0:
            self._last_t, self._last_x = t, x
            return self._frame
        ticks = self._tick + self.dt * np.arange(1, n + 1)
        a = ((ticks - self._last_t) / (t - self._last_t))[:, None]
        xs = (1 - a) * self._last_x[None] + a * x[None]
        ys, self._zi = dsp.sosfilt(self.sos, xs, self._zi)
        for k in range(n):  # n is 1-2 per frame at usual rates
            self._hist.append(self._unpack(ys[k]))
            if len(self._hist) > 3:
                self._hist.popleft()
            self._step(float(ticks[k]))
        self._tick = float(ticks[-1])
        self._last_t, self._last_x = t, x
        return self._frame

    def _preroll(self, x1, t1) -> None:
        """Settle the filter on the first two frames: run it over PREROLL_S of history
        extrapolated back from them at constant velocity (a filter started at rest on a moving
        body would report a spurious burst of kinetic energy)."""
        x0, t0 = self._last_x, self._last_t
        slope = (x1 - x0) / (t1 - t0)
        n = int(round(PREROLL_S / self.dt))
        ticks = t0 - self.dt * np.arange(n, -1, -1)               # ..., t0
        xs = x0[None] + (ticks - t0)[:, None] * slope[None]
        zi = self._zi0[:, :, None] * xs[0][None, None, :]
        ys, self._zi = dsp.sosfilt(self.sos, xs, zi)
        for y in ys[-3:]:
            self._hist.append(self._unpack(y))
            self._step(float(t0), record=False)  # the previous-tick energies; no power or work
        self._tick = float(t0)

    def _unpack(self, y):
        S = self.body.n_segments
        com = y[:S * 3].reshape(S, 3)
        q = y[S * 3:].reshape(S, 4)
        return com, q / np.linalg.norm(q, axis=-1, keepdims=True)

    def _step(self, tick: float, record: bool = True) -> None:
        if len(self._hist) < 2:
            return
        (c1, q1), (c2, q2) = list(self._hist)[-2:]
        dt = self.dt
        # backward differences: the newest tick's velocities and energies; dE/dt against the
        # previous tick's energies (kept, so each tick differentiates once)
        vel = ((c2 - c1) / dt)[None]
        omega = _body_omega(q1, q2, dt)[None]
        com = c2[None]
        pe, ket, ker = _energies(self.body, vel, omega, com)
        prev, self._prev = self._prev, (pe, ket, ker, com, vel)
        if prev is None or not record:
            return
        pe, ket, ker, com, vel = (np.concatenate([a, b]) for a, b in zip(prev, self._prev))
        power, by_region = _power(self.method, self.body, pe, ket, ker, com, vel,
                                  lambda e: (e[1:] - e[:-1]) / dt)
        p = float(power[0])
        # the trailing-window rule of `trailing_work`, as a running sum
        self._work.append((tick, p * dt))
        self._work_sum += p * dt
        while self._work and self._work[0][0] <= tick - self.window_s + 1e-6 * dt:
            self._work_sum -= self._work.popleft()[1]
        self._frame = MechanicsFrame(p, p / self.body.body_mass_kg, max(self._work_sum, 0.0),
                                     {r: float(v[0]) for r, v in by_region.items()}, tick)
