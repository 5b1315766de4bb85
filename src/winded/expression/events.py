"""Events on top of the four components: breath puffs, gulps, and the breathing cycle.

Observations (paper 4.1.1): "The frequency of occasional breathing movements related to loud
and quick expiration is induced by two factors: fatigue level and respiration rate.  The
frequency of the occasional gulping is proportional to the fatigue and to the regular
respiration rate."  The paper gives no rates; the defaults below are choices (stated in
docs/expression.md) that give about one puff every 10 s and one gulp every 15-20 s near
exhaustion, and almost none at rest.

Events are a non-homogeneous Poisson process with a refractory period, drawn by time
rescaling: an event fires when the integrated rate since the previous event reaches an
Exp(1) draw and the refractory time has passed.  Each character has its own seeded
generators, so the same seed gives the same face and different seeds give a crowd that does
not puff and gulp in unison.  The generator only looks backwards (causal): the batch path runs
it once over all frames, the live path frame by frame, with the same code and state.  One
generator serves one character or a crowd on the same frames: the search for the next event
and the pulse rendering are array operations over all characters; only the draws (two per
event, from each character's own stream) are made one by one, so a member of a crowd gets
exactly the events it gets alone.

Each event is a shaped pulse  g(tau) = (tau / t_peak)^k exp(k (1 - tau / t_peak)),  peak 1 at
t_peak: a fast rise and a slower release, like a gamma-function muscle twitch model.

Why hand-written: no library offers seeded, causal, refractory event trains that can be
resumed frame by frame with the same numbers as a batch run.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from winded.errors import check_range
from winded.expression.rules import accumulate_frames

EVENTS = ("breath_puff", "gulp")


@dataclass(frozen=True)
class EventParams:
    """Rates (per minute) and pulse shapes of the events.  Rates add up; f is the face
    fatigue 0..1 and r the normalized respiration rate 0..1 (see rules.RulesParams)."""

    puff_rate_rest_per_min: float = 0.1
    """Breath puffs at rest (f = r = 0): nearly none."""
    puff_rate_fatigue_per_min: float = 3.0
    """Added puffs per minute per unit fatigue (observation: puffs grow with fatigue)."""
    puff_rate_respiration_per_min: float = 3.0
    """Added puffs per minute per unit normalized respiration rate (observation)."""
    gulp_rate_rest_per_min: float = 0.5
    """Spontaneous swallowing while awake is roughly once a minute or less (Lear, Flanagan
    & Moorrees 1965, 'The frequency of deglutition in man', Arch Oral Biol 10:83-100:
    about 600 swallows per waking day)."""
    gulp_rate_per_min: float = 4.0
    """Added gulps per minute at f * r = 1 (observation: proportional to fatigue and to the
    respiration rate, hence their product)."""
    puff_refractory_s: float = 2.0
    """Shortest time between two puffs: a puff takes a full expiration."""
    gulp_refractory_s: float = 4.0
    """Shortest time between two gulps."""
    puff_peak_s: float = 0.12
    """Time to the peak of a puff pulse (a quick expiration)."""
    puff_shape: float = 2.0
    """Shape exponent k of the puff pulse (larger = more symmetric and narrower)."""
    gulp_peak_s: float = 0.3
    """Time to the peak of a gulp pulse (a swallow lasts about 0.5-1 s)."""
    gulp_shape: float = 3.0
    """Shape exponent k of the gulp pulse."""
    amplitude_min: float = 0.6
    """Each event's amplitude is drawn uniformly in [amplitude_min, 1] (seeded)."""

    def __post_init__(self):
        for name in ("puff_rate_rest_per_min", "puff_rate_fatigue_per_min", "puff_rate_respiration_per_min",
                     "gulp_rate_rest_per_min", "gulp_rate_per_min"):
            check_range(f"EventParams.{name}", getattr(self, name), 0, 600, unit="/min")
        for name in ("puff_refractory_s", "gulp_refractory_s"):
            check_range(f"EventParams.{name}", getattr(self, name), 0, 600, unit="s")
        for name in ("puff_peak_s", "gulp_peak_s"):
            check_range(f"EventParams.{name}", getattr(self, name), 0.01, 5, unit="s")
        for name in ("puff_shape", "gulp_shape"):
            check_range(f"EventParams.{name}", getattr(self, name), 0.5, 20)
        check_range("EventParams.amplitude_min", self.amplitude_min, 0, 1)


def event_rates_per_s(fatigue, respiration, params: EventParams):
    """Rates of (puffs, gulps) per second from face fatigue and normalized respiration, (n,) each."""
    f = np.asarray(fatigue, dtype=float)
    r = np.asarray(respiration, dtype=float)
    puff = params.puff_rate_rest_per_min + params.puff_rate_fatigue_per_min * f + params.puff_rate_respiration_per_min * r
    gulp = params.gulp_rate_rest_per_min + params.gulp_rate_per_min * f * r
    return puff / 60.0, gulp / 60.0


def pulse_shape(tau_s, peak_s: float, k: float):
    """Pulse g(tau), 0..1, peak 1 at tau = peak_s; 0 for tau < 0 and past the tail."""
    tau = np.asarray(tau_s, dtype=float)
    u = np.clip(tau / peak_s, 0.0, None)
    g = np.where(tau >= 0, u ** k * np.exp(k * (1.0 - u)), 0.0)
    return np.where(tau < pulse_length_s(peak_s, k), g, 0.0)


@lru_cache(maxsize=64)
def pulse_length_s(peak_s: float, k: float) -> float:
    """Where the tail of g falls below 1e-3 (the pulse is cut there)."""
    u = np.linspace(1.0, 60.0, 6000)
    g = u ** k * np.exp(k * (1.0 - u))
    return float(peak_s * u[np.argmax(g < 1e-3)])


_MASK64 = (1 << 64) - 1
_GOLDEN64 = 0x9E3779B97F4A7C15


def _mix64(z: int) -> int:
    """SplitMix64's output function (Steele, Lea & Flood 2014, "Fast splittable pseudorandom
    number generators", OOPSLA; the constants of Vigna's reference splitmix64.c)."""
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK64
    return z ^ (z >> 31)


class PortableRng:
    """The events' random stream: SplitMix64, the same numbers in winded's C runtime
    (runtime/src/wd_events.c; docs/runtime.md, "Random numbers").  numpy's generators are not
    portable to a small C library (PCG64 needs 128-bit arithmetic, its exponential a ziggurat
    table), so both sides use this one.

    key : integers (seed, stream, ...); state = mix(state + golden + k) for each k, from 0.
    uniform(lo, hi) = lo + (hi - lo) u with u = (next >> 11) 2^-53 in [0, 1);
    exponential() = -log1p(-u) (inversion: libm's log1p on both sides)."""

    __slots__ = ("state",)

    def __init__(self, *key):
        s = 0
        for k in key:
            s = _mix64((s + _GOLDEN64 + (int(k) & _MASK64)) & _MASK64)
        self.state = s

    def _unit(self) -> float:
        self.state = (self.state + _GOLDEN64) & _MASK64
        return (_mix64(self.state) >> 11) * (1.0 / 9007199254740992.0)

    def uniform(self, low: float = 0.0, high: float = 1.0) -> float:
        return low + (high - low) * self._unit()

    def exponential(self) -> float:
        return -math.log1p(-self._unit())


def _rng(*key) -> PortableRng:
    return PortableRng(*key)


def _first_at_least(lam, cols, target):
    """Per column c = cols[j]: the first row i with lam[i, c] >= target[j] (len(lam) if none);
    lam is nondecreasing down each column.  = np.searchsorted(lam[:, c], target[j], "left"),
    as one binary search over all the columns."""
    n = lam.shape[0]
    if lam.shape[1] == 1:  # one character (live, express): numpy's own search
        return np.searchsorted(lam[:, 0], target, side="left")
    lo = np.zeros(len(cols), dtype=np.int64)
    hi = np.full(len(cols), n, dtype=np.int64)
    while True:
        open_ = lo < hi
        if not open_.any():
            return lo
        mid = (lo + hi) // 2
        below = open_ & (lam[np.minimum(mid, n - 1), cols] < target)
        lo = np.where(below, mid + 1, lo)
        hi = np.where(open_ & ~below, mid, hi)


class EventGenerator:
    """Seeded, causal generator of puffs, gulps and the breathing phase.

    seed : an int (one character: `run` returns (n,) arrays and lists of times) or a sequence
    of N ints (N characters on the same frames: (n, N) arrays and, per event, a list of N
    lists of times).  Member j of a batch equals a generator with seed[j] alone.

    `run(...)` may be called once with all frames (batch) or once per frame (live); the
    results are the same apart from floating-point rounding of sums.
    """

    def __init__(self, params: EventParams, seed):
        self.params = params
        self.single = np.ndim(seed) == 0
        seeds = [int(x) for x in np.atleast_1d(np.asarray(seed, dtype=np.int64))]
        self.n_members = N = len(seeds)
        self.rngs, self.threshold = {}, {}
        for i, name in enumerate(EVENTS):
            self.rngs[name] = [_rng(s, 7919, i) for s in seeds]
            self.threshold[name] = np.array([r.exponential() for r in self.rngs[name]], dtype=float)
        self.since = {name: np.zeros(N) for name in EVENTS}             # integrated rate since the last event
        self.t_since_s = {name: np.full(N, np.inf) for name in EVENTS}  # time since the last event
        # pulses still visible: (time_s, uniform draw, member), each member's in time order
        self.active = {name: (np.zeros(0), np.zeros(0), np.zeros(0, dtype=np.int64)) for name in EVENTS}
        # breathing phase starts at a seeded point of the cycle: a crowd does not breathe in unison
        self.phase_rad = np.array([_rng(s, 7919, 99).uniform(0, 2 * np.pi) for s in seeds], dtype=float)
        self.shapes = {"breath_puff": (params.puff_peak_s, params.puff_shape),
                       "gulp": (params.gulp_peak_s, params.gulp_shape)}
        self.refractory = {"breath_puff": params.puff_refractory_s, "gulp": params.gulp_refractory_s}
        self.lengths = {n: pulse_length_s(*self.shapes[n]) for n in EVENTS}

    def run(self, time_s, dt_s, rates_per_s: dict, respiration_rate_bpm):
        """Advance over n frames.

        time_s : (n,) frame times, s; dt_s : (n,) time since the previous frame, s
        rates_per_s : {event name: (n,) rate per second, or (n, N) for N characters}
        respiration_rate_bpm : (n,) or (n, N) breaths per minute

        Returns (pulses {name: 0..1, (n,) or (n, N)}, event times {name: [s, ...]} or
        {name: [[s, ...] per member]}, breath 0..1 like the pulses, the breathing cycle: 0 at
        the end of expiration, 1 at full inspiration).
        """
        t = np.asarray(time_s, dtype=float)
        dt = np.asarray(dt_s, dtype=float)
        n, N = len(t), self.n_members
        pulses, times = {}, {}
        for name in EVENTS:
            rate = np.asarray(rates_per_s[name], dtype=float).reshape(n, N)
            member, frame = self._fire(name, rate, dt)
            tp, up, mp = self.active[name]
            self.active[name] = (np.concatenate((tp, t[frame])), np.concatenate((up, self._draws)),
                                 np.concatenate((mp, member)))
            if self.single:
                times[name] = [float(x) for x in t[frame]]
            elif N == 1:
                times[name] = [t[frame].tolist()]
            else:
                order = np.argsort(member, kind="stable")
                cut = np.searchsorted(member[order], np.arange(1, N))
                times[name] = [x.tolist() for x in np.split(t[frame][order], cut)]
            pulses[name] = self._render(name, t)
        # breathing cycle: phase advances by the respiration frequency
        rr = np.asarray(respiration_rate_bpm, dtype=float).reshape(n, N)
        phase = self.phase_rad + 2 * np.pi * accumulate_frames(np.add, rr / 60.0 * dt[:, None])
        if n:
            self.phase_rad = phase[-1] % (2 * np.pi)
        breath = 0.5 * (1.0 - np.cos(phase))
        if self.single:
            return {k: v[:, 0] for k, v in pulses.items()}, times, breath[:, 0]
        return pulses, times, breath

    def _fire(self, name, rate, dt):
        """Members and frames of the events of one train over this block (each member's in
        time order), their uniform draws in self._draws; updates the train's state."""
        refractory_s = self.refractory[name]
        rngs, thr = self.rngs[name], self.threshold[name]
        lam = accumulate_frames(np.add, rate * dt[:, None])
        tt = np.cumsum(dt)
        n, N = rate.shape
        last_lam, last_t = -self.since[name], -self.t_since_s[name]
        start = np.zeros(N, dtype=np.int64)
        cols = np.arange(N)
        members, frames, draws = [], [], []
        while cols.size:  # one pass per event of the busiest member (a few per minute), not per frame
            i1 = _first_at_least(lam, cols, last_lam[cols] + thr[cols])
            # 1e-9 s of slack: the refractory end often falls exactly on a frame, where block
            # and frame-by-frame sums of dt round differently
            i2 = np.searchsorted(tt, last_t[cols] + refractory_s - 1e-9, side="left")
            i = np.maximum(np.maximum(i1, i2), start[cols])
            fire = i < n
            cols, i = cols[fire], i[fire]
            if not cols.size:
                break
            last_lam[cols], last_t[cols] = lam[i, cols], tt[i]
            u = np.empty(cols.size)
            for j, c in enumerate(cols.tolist()):  # each member's own stream, in its order of events
                u[j] = rngs[c].uniform(0.0, 1.0)   # mapped to [amplitude_min, 1] when drawn
                thr[c] = rngs[c].exponential()
            members.append(cols)
            frames.append(i)
            draws.append(u)
            start[cols] = i + 1
        if n:
            self.since[name] = lam[-1] - last_lam
            self.t_since_s[name] = tt[-1] - last_t
        self._draws = np.concatenate(draws) if draws else np.zeros(0)
        return (np.concatenate(members) if members else np.zeros(0, dtype=np.int64),
                np.concatenate(frames) if frames else np.zeros(0, dtype=np.int64))

    def _render(self, name, t):
        """Sum of the visible pulses on the frames t, (n, N); drops the pulses that ended."""
        peak, k = self.shapes[name]
        length = self.lengths[name]
        amin = self.params.amplitude_min
        te, u, member = self.active[name]
        n, N = len(t), self.n_members
        if not len(te):  # nothing visible (most live frames)
            return np.zeros((n, N))
        a = amin + (1.0 - amin) * u
        lo = np.searchsorted(t, te, side="left")
        hi = np.searchsorted(t, te + length, side="left")
        cnt = np.maximum(hi - lo, 0)
        ev = np.repeat(np.arange(len(te)), cnt)
        frame = lo[ev] + (np.arange(ev.size) - np.repeat(np.cumsum(cnt) - cnt, cnt))
        # bincount adds in input order: each cell gets its pulses oldest first, as a running sum would
        out = np.bincount(frame * N + member[ev], weights=a[ev] * pulse_shape(t[frame] - te[ev], peak, k),
                          minlength=n * N).reshape(n, N)
        keep = np.ones(len(te), bool) if n == 0 else te + length > t[-1]
        self.active[name] = (te[keep], u[keep], member[keep])
        return np.minimum(out, 1.0)
