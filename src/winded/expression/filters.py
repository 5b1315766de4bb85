"""Clean component tracks: a robust outlier filter, then a rate limit.

The paper (section 4.1.3) notes predictions that "deviate significantly from the
observations" for a frame or two, while the following predictions agree with the data.
Two stages remove them without the lag a low-pass would add:

1. `hampel` -- a Hampel filter: a sample farther than `n_sigma` robust standard deviations
   (1.4826 x the median absolute deviation) *and* farther than `min_jump` from the median
   of its window is replaced by that median.  Samples that are not outliers pass through
   unchanged, so a genuine fast onset keeps its timing.  Offline the window is centred
   (`lookahead` = half window); live it trails (`lookahead` = 0), which can delay a genuine
   step larger than `min_jump` by at most half a window (documented in docs/expression.md).
2. `rate_limit` -- an exact slew-rate limiter, |y[n] - y[n-1]| <= max_rate * dt[n].
   Changes slower than the limit pass untouched (no lag at normal speeds); only the
   impossible ones are slowed.

Why hand-written: scipy has neither a Hampel rule nor a slew-rate limiter, and its median
filter is slow over a crowd's thousands of columns (the window medians here pick the same
samples with min/max networks or only where an outlier is possible; see `_window_median`).  The limiter is a nonlinear recursion; a per-frame Python loop would be
slow, so `rate_limit` follows the input with vectorized runs and only loops over
"limiting episodes" (stretches where the input moves faster than the limit), solving each
episode as a vectorized ramp.  Normal tracks have none or a few.  All channels (the four
components of one character, or of a whole crowd) advance together, one episode per pass,
so the passes are as many as the busiest channel's episodes, not their sum.
"""
from __future__ import annotations

import numpy as np
MAD_TO_SIGMA = 1.4826  # 1 / Phi^-1(3/4): MAD of a normal distribution -> its standard deviation


def hampel(x, *, half_window: int, n_sigma: float = 3.0, min_jump: float = 0.1,
           lookahead: int | None = None):
    """Hampel outlier filter along axis 0.

    x : np.ndarray [shape=(F,) or (F, C)]   tracks (any unit; min_jump in the same unit)
    half_window : int >= 1                 window is 2*half_window + 1 frames
    n_sigma : float > 0                    threshold in robust standard deviations
    min_jump : float >= 0                  a sample closer than this to the median is kept
                                           (smooth tracks have MAD ~ 0, where any change would
                                           otherwise count as an outlier)
    lookahead : int in [0, half_window]    future frames in the window; None = half_window
                                           (centred, offline).  0 = causal (live).

    Returns (filtered copy, outlier mask) with the shape of x.
    """
    x = np.asarray(x, dtype=float)
    squeeze = x.ndim == 1
    X = x[:, None] if squeeze else x
    h = int(half_window)
    la = h if lookahead is None else int(lookahead)
    if h <= 2:
        med = _window_median(X, h, la)
        mad = _window_median(np.abs(X - med), h, la)
        out_mask = outlier_mask(X, med, mad, n_sigma=n_sigma, min_jump=min_jump)
    else:
        med, out_mask = _sparse_outliers(X, h, la, n_sigma=n_sigma, min_jump=min_jump)
    if la == 0 and len(X) > 1:
        # causal: also a jump from the previous *output*; the previous output depends on the
        # previous mask, so iterate to the fixed point (one pass per consecutive outlier)
        base = out_mask
        mask = base.copy()
        for _ in range(len(X)):
            prev_out = np.vstack([X[:1], np.where(mask[:-1], med[:-1], X[:-1])])
            new = base & (np.abs(X - prev_out) > min_jump)
            if np.array_equal(new, mask):
                break
            mask = new
        out_mask = mask
    Y = np.where(out_mask, med, X)
    if squeeze:
        return Y[:, 0], out_mask[:, 0]
    return Y, out_mask


def _window_median(X, h: int, la: int):
    """Median over frames [n - 2h + la, n + la] of each column of X (F, C), for h = 1 or 2
    (3 or 5 frames: 30 and 60 fps), edges padded with the first / last frame: the same
    sample as scipy's median_filter(size=(2h + 1, 1), mode="nearest", origin=(h - la, 0)),
    from a min/max network on shifted copies (about 10x faster than the rank filter)."""
    F = len(X)
    if F < 2:
        return X.copy()
    size = 2 * h + 1
    pad = np.concatenate((np.repeat(X[:1], size - 1, axis=0), X, np.repeat(X[-1:], size - 1, axis=0)))
    first = size - 1 + la - 2 * h  # pad row of the window's first frame for output frame 0
    if h == 1:
        a, b, c = (pad[first + k: first + k + F] for k in range(3))
        return _median3(a, b, c)
    a, b, c, d, e = (pad[first + k: first + k + F] for k in range(5))
    return _median3(e, np.maximum(np.minimum(a, b), np.minimum(c, d)), np.minimum(np.maximum(a, b), np.maximum(c, d)))


def _sparse_outliers(X, h: int, la: int, *, n_sigma: float, min_jump: float):
    """The Hampel rule for long windows (h >= 3: 120 fps), computing medians only where an
    outlier is possible.  A sample is at most (window max - window min) from its window's
    median, so where that range is <= min_jump it is never an outlier; smooth effort tracks
    have such ranges on about 99.9 % of the frames.  Elsewhere the median and MAD are the same
    selections as `_window_median`.  Returns (median, valid where the mask is set; mask)."""
    from winded.dsp import running_max, running_min

    F = len(X)
    size = 2 * h + 1
    hi = running_max(X, size, origin=h - la)
    lo = running_min(X, size, origin=h - la)
    med = X.copy()
    mask = np.zeros(X.shape, dtype=bool)
    cf, cc = np.nonzero((hi - lo) > min_jump)
    if not cf.size:
        return med, mask
    offs = np.arange(la - 2 * h, la + 1)  # frames of the window of frame n: n + offs, clamped at the ends
    cwin = np.clip(cf[:, None] + offs, 0, F - 1)
    need = np.zeros(X.shape, dtype=bool)  # medians at the candidates and across their windows (for the MAD)
    need[cwin, cc[:, None]] = True
    qf, qc = np.nonzero(need)
    med[qf, qc] = np.partition(X[np.clip(qf[:, None] + offs, 0, F - 1), qc[:, None]], h, axis=1)[:, h]
    dev = np.zeros(X.shape)
    dev[qf, qc] = np.abs(X[qf, qc] - med[qf, qc])
    mad = np.partition(dev[cwin, cc[:, None]], h, axis=1)[:, h]
    mask[cf, cc] = outlier_mask(X[cf, cc], med[cf, cc], mad, n_sigma=n_sigma, min_jump=min_jump)
    return med, mask


def _median3(a, b, c):
    return np.maximum(np.minimum(a, b), np.minimum(np.maximum(a, b), c))


def outlier_mask(x, med, mad, *, n_sigma: float, min_jump: float):
    """The Hampel rule shared by the batch and the streaming filter (same shapes in, bool out)."""
    dev = np.abs(x - med)
    return (dev > n_sigma * MAD_TO_SIGMA * mad) & (dev > min_jump)


class StreamingHampel:
    """Causal Hampel filter, one frame at a time (trailing window of 2*half_window + 1 frames).

    Gives exactly `hampel(x, ..., lookahead=0)` on the same frames (the batch filter's
    'nearest' padding at the start is reproduced by seeding the buffer with the first frame).
    """

    def __init__(self, n_channels: int, *, half_window: int, n_sigma: float = 3.0, min_jump: float = 0.1):
        self.size = 2 * int(half_window) + 1
        self.n_sigma = float(n_sigma)
        self.min_jump = float(min_jump)
        self.buf = np.zeros((self.size, n_channels))
        self.dev_buf = np.zeros((self.size, n_channels))
        self.n = 0
        self.prev_out = None

    def push(self, x):
        """x : (C,) raw values of this frame -> (filtered (C,), outlier mask (C,))."""
        x = np.asarray(x, dtype=float)
        if self.n == 0:
            self.buf[:] = x
        else:
            self.buf = np.roll(self.buf, -1, axis=0)
            self.buf[-1] = x
        med = np.median(self.buf, axis=0)
        # the batch filter takes the MAD over |x_k - med_k| with each sample's own median;
        # keep the same definition: a trailing buffer of deviations
        dev = np.abs(x - med)
        if self.n == 0:
            self.dev_buf[:] = dev
        else:
            self.dev_buf = np.roll(self.dev_buf, -1, axis=0)
            self.dev_buf[-1] = dev
        self.n += 1
        mad = np.median(self.dev_buf, axis=0)
        mask = outlier_mask(x, med, mad, n_sigma=self.n_sigma, min_jump=self.min_jump)
        if self.prev_out is not None:
            mask &= np.abs(x - self.prev_out) > self.min_jump
        else:
            mask[:] = False
        out = np.where(mask, med, x)
        self.prev_out = out
        return out, mask


def rate_limit(x, max_step, *, y0=None):
    """Exact slew-rate limiter along axis 0.

    x : np.ndarray [shape=(F,) or (F, C)]       input tracks
    max_step : float or np.ndarray [shape=(F,)] largest allowed change into frame n
                                                (max_rate * dt[n]), same unit as x, >= 0
    y0 : None or array [shape=() or (C,)]       output of the frame before x[0] (streaming
                                                state); None = start at x[0]

    Returns y with the shape of x: y[n] = clip(x[n], y[n-1] - step[n], y[n-1] + step[n]).
    """
    x = np.asarray(x, dtype=float)
    squeeze = x.ndim == 1
    X = x[:, None] if squeeze else x
    F, C = X.shape
    if F == 1 and y0 is not None:  # live: one frame, all channels at once
        st = float(np.asarray(max_step, dtype=float).ravel()[0])
        prev = np.broadcast_to(np.asarray(y0, dtype=float), (C,))
        y = np.clip(X[0], prev - st, prev + st)[None, :]
        return y[:, 0] if squeeze else y
    step = np.broadcast_to(np.asarray(max_step, dtype=float), (F,)).copy()
    Y = _rate_limit_channels(X, step, None if y0 is None else np.broadcast_to(np.asarray(y0, dtype=float), (C,)))
    return Y[:, 0] if squeeze else Y


def _rate_limit_channels(X, step, prev0):
    """The limiter on (F, C) tracks, every channel at once.  Per channel it is the greedy
    recursion, run as alternating segments: *follow* (y = x up to the next frame where the
    input moves faster than the limit) and *chase* (a full-rate ramp from the last output
    until it meets the input).  Each pass of the loop advances every unfinished channel by
    one segment with array operations."""
    F, C = X.shape
    Y = X.copy()  # followed frames are the input itself; only chased frames are rewritten
    if F == 0 or C == 0:
        return Y
    cum = np.concatenate(([0.0], np.cumsum(step)))  # cum[k] = sum(step[:k])
    tol = 1e-12
    # frames where following the input would break the limit (given y[n-1] = x[n-1]), as
    # sorted keys channel * (F + 1) + frame, so one searchsorted finds each channel's next one
    bad_c, bad_f = np.nonzero((np.abs(np.diff(X, axis=0)) > step[1:, None] + tol).T)
    bad_key = bad_c * (F + 1) + bad_f + 1
    if prev0 is None:
        prev = X[0].copy()
        n = np.ones(C, dtype=np.int64)
    else:
        prev = np.array(prev0, dtype=float)
        n = np.zeros(C, dtype=np.int64)
    ch = np.flatnonzero(n < F)
    while ch.size:
        nn, pp = n[ch], prev[ch]
        xn = X[nn, ch]
        follow = np.abs(xn - pp) <= step[nn] + tol
        f = ch[follow]
        if f.size:  # follow the input until the next frame where it moves too fast
            q = np.searchsorted(bad_key, f * (F + 1) + n[f] + 1)
            hit = q < len(bad_key)
            m = np.full(f.size, F, dtype=np.int64)
            m[hit] = np.where(bad_c[q[hit]] == f[hit], bad_f[q[hit]] + 1, F)
            prev[f] = X[m - 1, f]
            n[f] = m
        g = ch[~follow]
        if g.size:  # chase: ramp from prev toward x at the full rate until caught up or overtaken
            _chase(X, Y, cum, step, tol, g, n, prev)
        ch = ch[n[ch] < F]
    return Y


def _chase(X, Y, cum, step, tol, g, n, prev):
    """One chase segment for each channel in g (updates Y, n, prev in place)."""
    F = X.shape[0]
    n0, p0 = n[g], prev[g]
    s = np.where(X[n0, g] > p0, 1.0, -1.0)
    k = np.full(g.size, -1, dtype=np.int64)  # first frame where the ramp meets or passes the input
    todo = np.arange(g.size)
    w = 8  # most chases last a frame or two; the window grows for the long ones
    while todo.size:  # widen the window only for channels still chasing at its end
        idx = n0[todo, None] + np.arange(w)
        valid = idx < F
        idx = np.minimum(idx, F - 1)
        ramp = p0[todo, None] + s[todo, None] * (cum[idx + 1] - cum[n0[todo], None])
        met = ~(s[todo, None] * (X[idx, g[todo, None]] - ramp) > 0) & valid
        found = met.any(axis=1)
        k[todo[found]] = n0[todo[found]] + np.argmax(met[found], axis=1)
        ends = ~found & (n0[todo] + w >= F)  # chasing to the last frame
        k[todo[ends]] = F
        todo = todo[~found & ~ends]
        w *= 4
    # write each ramp over [n0, k) (recomputed with the same arithmetic as above)
    length = k - n0
    rows = np.repeat(np.arange(g.size), length)
    frames = n0[rows] + (np.arange(rows.size) - np.repeat(np.cumsum(length) - length, length))
    Y[frames, g[rows]] = p0[rows] + s[rows] * (cum[frames + 1] - cum[n0[rows]])
    done = k >= F
    n[g[done]] = F
    live = ~done
    gl, kl = g[live], k[live]
    ramp_prev = np.where(kl > n0[live], Y[np.maximum(kl - 1, 0), gl], p0[live])
    caught = np.abs(X[kl, gl] - ramp_prev) <= step[kl] + tol
    # caught up: y[k] = x[k] (Y already holds it); overtaken: the input jumped past, chase the
    # other way from k
    prev[gl] = np.where(caught, X[kl, gl], ramp_prev)
    n[gl] = np.where(caught, kl + 1, kl)
