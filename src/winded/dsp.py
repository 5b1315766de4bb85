"""Signal helpers on numpy alone: Butterworth low-pass design, second-order-section filtering
(causal with state, zero-phase forward-backward), the not-a-knot cubic spline on a uniform grid,
running min / max / median, and quaternion <-> rotation matrix.

Written by hand (issue 19) because importing the scipy modules that have them costs more than
the work on a typical clip: `scipy.signal` 0.6-1.0 s (it pulls in `scipy.stats`),
`scipy.interpolate` 0.4-0.6 s, `scipy.ndimage` and `scipy.spatial.transform` 0.2-0.3 s each on
this 2-core machine, against 0.15 s for the whole `winded animate` of a 9 s clip in a warm
process (bench/cli_startup.py prints `-X importtime`'s top entries).  Each function here is
tested against its scipy counterpart (tests/test_dsp.py): the same formulas, so the results
agree to rounding (filters and spline) or bit for bit (medians, min / max).

Filtering runs in blocks of `_BLOCK` samples: within a block the filter is a linear map of the
block's input and the state it starts from (a K x K lower-triangular matrix of the impulse
response and a K x 2 matrix of the state's response), so a block is two matrix products and
the Python loop runs N / K times, not N (no per-sample loop in the hot path).
"""
from __future__ import annotations

import math

import numpy as np

_BLOCK = 64  # samples per block: K x K matrix products stay cheap, N / K Python iterations


# --------------------------------------------------------------------------- Butterworth
def butter_lowpass_sos(order: int, cutoff_hz: float, fs_hz: float) -> np.ndarray:
    """Digital Butterworth low-pass as second-order sections (scipy.signal.butter(order,
    cutoff_hz, btype="low", fs=fs_hz, output="sos") for even orders): analog prototype poles,
    frequency pre-warping, bilinear transform, conjugate pole pairs as sections (ordered as
    scipy's zpk2sos orders them: the pair farthest from the unit circle first), the gain in the
    first section."""
    if order < 2 or order % 2:
        raise ValueError(f"order must be even and >= 2, got {order}")
    if not 0 < cutoff_hz < fs_hz / 2:
        raise ValueError(f"cut-off {cutoff_hz} Hz must be in (0, {fs_hz / 2}) Hz")
    fs = 2.0  # scipy normalises to half-cycles per sample, then designs at fs = 2
    wn = 2.0 * cutoff_hz / fs_hz
    warped = 2.0 * fs * math.tan(math.pi * wn / fs)
    m = np.arange(-order + 1, order, 2)
    p = -np.exp(1j * np.pi * m / (2 * order)) * warped  # buttap poles, scaled (lp2lp_zpk)
    k = warped ** order
    fs2 = 2.0 * fs
    pz = (fs2 + p) / (fs2 - p)
    kz = k * np.real(1.0 / np.prod(fs2 - p))
    upper = pz[pz.imag > 0]
    upper = upper[np.argsort(-np.abs(1 - np.abs(upper)))]  # farthest from the unit circle first
    sos = np.zeros((order // 2, 6))
    for s, q in enumerate(upper):
        sos[s, :3] = (1.0, 2.0, 1.0)  # both zeros at z = -1
        sos[s, 3:] = (1.0, -2.0 * q.real, abs(q) ** 2)
    sos[0, :3] *= kz
    return sos


# --------------------------------------------------------------------------- filtering
def _state_space(section: np.ndarray):
    """Direct form II transposed (scipy's lfilter / sosfilt) of one section as x -> y, state z:
    y = b0 x + z0;  z' = A z + B x."""
    b0, b1, b2, _, a1, a2 = section
    A = np.array([[-a1, 1.0], [-a2, 0.0]])
    B = np.array([b1 - a1 * b0, b2 - a2 * b0])
    return b0, A, B


def _block_matrices(section: np.ndarray, K: int):
    """For K samples starting from state z: y = T x + G z, z_end = AK z + Q x."""
    b0, A, B = _state_space(section)
    powers = np.empty((K + 1, 2, 2))
    powers[0] = np.eye(2)
    for i in range(1, K + 1):
        powers[i] = A @ powers[i - 1]
    G = powers[:K, 0, :]                      # C A^i with C = [1, 0]
    h = np.empty(K)
    h[0] = b0
    h[1:] = G[:K - 1] @ B                     # impulse response C A^(i-1) B
    idx = np.arange(K)
    lag = idx[:, None] - idx[None, :]
    T = np.where(lag >= 0, h[np.clip(lag, 0, K - 1)], 0.0)
    Q = (powers[K - 1 - idx] @ B).T           # (2, K): A^(K-1-j) B
    return T, G, powers[K], Q


def _section(section: np.ndarray, x: np.ndarray, z: np.ndarray):
    """One section over x (N, C) from state z (2, C) -> (y, z_end)."""
    N = x.shape[0]
    y = np.empty_like(x)
    if N < 2 * _BLOCK:  # short inputs (the live filter's 1-2 ticks): the recursion itself
        b0, A, B = _state_space(section)
        z = z.copy()
        for n in range(N):
            y[n] = b0 * x[n] + z[0]
            z = A @ z + B[:, None] * x[n][None]
        return y, z
    T, G, AK, Q = _block_matrices(section, _BLOCK)
    n_full = N // _BLOCK * _BLOCK
    for s in range(0, n_full, _BLOCK):
        xb = x[s:s + _BLOCK]
        y[s:s + _BLOCK] = T @ xb + G @ z
        z = AK @ z + Q @ xb
    if n_full < N:
        r = N - n_full
        T, G, AK, Q = _block_matrices(section, r)
        xb = x[n_full:]
        y[n_full:] = T @ xb + G @ z
        z = AK @ z + Q @ xb
    return y, z


def sosfilt(sos: np.ndarray, x: np.ndarray, zi: np.ndarray | None = None):
    """Causal filtering along axis 0 (scipy.signal.sosfilt(sos, x, axis=0, zi=zi)).

    x : (N, ...) ; zi : (sections, 2, ...) or None (rest)  ->  (y (N, ...), zf (sections, 2, ...))
    """
    x = np.asarray(x, dtype=np.float64)
    shape = x.shape
    y = x.reshape(shape[0], -1)
    n_sec = sos.shape[0]
    z_all = np.zeros((n_sec, 2, y.shape[1])) if zi is None else np.asarray(zi, float).reshape(n_sec, 2, -1).copy()
    zf = np.empty_like(z_all)
    for s in range(n_sec):
        y, zf[s] = _section(sos[s], y, z_all[s])
    return y.reshape(shape), zf.reshape((n_sec, 2) + shape[1:])


def sosfilt_zi(sos: np.ndarray) -> np.ndarray:
    """Initial state for a step response at steady state (scipy.signal.sosfilt_zi): per section
    zi = (I - A)^-1 B, scaled by the DC gain of the sections before it."""
    zi = np.empty((sos.shape[0], 2))
    scale = 1.0
    for s, section in enumerate(sos):
        _, A, B = _state_space(section)
        zi[s] = scale * np.linalg.solve(np.eye(2) - A, B)
        scale *= section[:3].sum() / section[3:].sum()
    return zi


def sosfiltfilt(sos: np.ndarray, x: np.ndarray, padlen: int) -> np.ndarray:
    """Zero-phase forward-backward filtering along axis 0 with odd extension of `padlen`
    samples (scipy.signal.sosfiltfilt(sos, x, axis=0, padlen=padlen))."""
    x = np.asarray(x, dtype=np.float64)
    if not 0 <= padlen < x.shape[0]:
        raise ValueError(f"padlen {padlen} must be in [0, {x.shape[0] - 1}] for {x.shape[0]} samples")
    if padlen:
        ext = np.concatenate([2 * x[:1] - x[padlen:0:-1], x, 2 * x[-1:] - x[-2:-padlen - 2:-1]])
    else:
        ext = x
    zi = sosfilt_zi(sos).reshape((sos.shape[0], 2) + (1,) * (x.ndim - 1))
    y, _ = sosfilt(sos, ext, zi * ext[:1])
    y, _ = sosfilt(sos, y[::-1], zi * y[-1:])
    y = y[::-1]
    return np.ascontiguousarray(y[padlen:len(y) - padlen] if padlen else y)


# --------------------------------------------------------------------------- cubic spline
def _spline_slopes(y: np.ndarray, h: float) -> np.ndarray:
    """First derivatives at the knots of the not-a-knot cubic spline through y (N, C), uniform
    spacing h (the system scipy.interpolate.CubicSpline solves, N >= 4)."""
    N = y.shape[0]
    m = np.diff(y, axis=0) / h                # (N-1, C) secant slopes
    # rows: [d_i, u_i] of a tridiagonal system, lower l_i; interior s_{i-1} + 4 s_i + s_{i+1} = 3(m_{i-1} + m_i)
    rhs = np.empty_like(y)
    rhs[1:-1] = 3.0 * (m[:-1] + m[1:])
    # not-a-knot ends (scipy: A[1,0] = dx1, A[0,1] = x2 - x0, b0 = ((dx0 + 2 d) dx1 m0 + dx0^2 m1) / d
    # with d = x2 - x0; uniform spacing divides out h)
    rhs[0] = (5.0 * m[0] + m[1]) / 2.0
    rhs[-1] = (m[-2] + 5.0 * m[-1]) / 2.0
    diag = np.full(N, 4.0)
    upper = np.ones(N - 1)
    lower = np.ones(N - 1)
    diag[0], upper[0] = 1.0, 2.0
    diag[-1], lower[-1] = 1.0, 2.0
    # Thomas algorithm; the scalar coefficients converge within ~30 rows, the right-hand sides
    # are vectors over the channels (one numpy operation per row)
    cp = np.empty(N - 1)
    dp = np.empty_like(y)
    cp[0] = upper[0] / diag[0]
    dp[0] = rhs[0] / diag[0]
    for i in range(1, N):
        den = diag[i] - lower[i - 1] * cp[i - 1]
        if i < N - 1:
            cp[i] = upper[i] / den
        dp[i] = (rhs[i] - lower[i - 1] * dp[i - 1]) / den
    s = np.empty_like(y)
    s[-1] = dp[-1]
    for i in range(N - 2, -1, -1):
        s[i] = dp[i] - cp[i] * s[i + 1]
    return s


def cubic_spline_upsampled(y: np.ndarray, dt_s: float, up: int):
    """Values and first time derivatives of the not-a-knot cubic spline through y (N, ...)
    sampled every dt_s (scipy.interpolate.CubicSpline(arange(N) * dt_s, y, axis=0)), on the grid
    arange((N - 1) * up + 1) * dt_s / up.  Returns (values, derivatives), each ((N-1) up + 1, ...)."""
    y = np.asarray(y, dtype=np.float64)
    shape = y.shape
    N = shape[0]
    if N < 3:
        raise ValueError(f"a cubic spline needs at least 3 samples, got {N}")
    Y = y.reshape(N, -1)
    h = float(dt_s)
    if N == 3:  # not-a-knot through 3 points: the parabola (as scipy)
        m = np.diff(Y, axis=0) / h
        c2 = (m[1] - m[0]) / (2 * h)
        s = np.stack([m[0] - c2 * h, m[0] + c2 * h, m[1] + c2 * h])
    else:
        s = _spline_slopes(Y, h)
    # cubic Hermite form on each interval, at t = j / up
    t = np.arange(up) / up
    h00, h10, h01, h11 = 2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t, -2 * t**3 + 3 * t**2, t**3 - t**2
    d00, d10, d01, d11 = 6 * t**2 - 6 * t, 3 * t**2 - 4 * t + 1, -6 * t**2 + 6 * t, 3 * t**2 - 2 * t
    y0, y1, s0, s1 = Y[:-1, None], Y[1:, None], s[:-1, None] * h, s[1:, None] * h
    v = h00[:, None] * y0 + h10[:, None] * s0 + h01[:, None] * y1 + h11[:, None] * s1
    d = (d00[:, None] * y0 + d10[:, None] * s0 + d01[:, None] * y1 + d11[:, None] * s1) / h
    n_out = (N - 1) * up + 1
    values = np.concatenate([v.reshape((N - 1) * up, -1), Y[-1:]])
    derivs = np.concatenate([d.reshape((N - 1) * up, -1), s[-1:]])
    return values.reshape((n_out,) + shape[1:]), derivs.reshape((n_out,) + shape[1:])


# --------------------------------------------------------------------------- running filters
def _windows(x: np.ndarray, size: int, origin: int = 0) -> np.ndarray:
    """(N, ..., size) windows along axis 0 with edge (scipy "nearest") padding; window of
    sample i covers i - size // 2 - origin ... (scipy.ndimage's convention for `origin`)."""
    left = size // 2 + origin
    right = size - 1 - left
    pad = np.concatenate([np.repeat(x[:1], max(left, 0), axis=0), x, np.repeat(x[-1:], max(right, 0), axis=0)])
    win = np.lib.stride_tricks.sliding_window_view(pad, size, axis=0)
    return win[:x.shape[0]]


def running_max(x: np.ndarray, size: int, origin: int = 0) -> np.ndarray:
    """scipy.ndimage.maximum_filter1d(x, size, axis=0, mode="nearest", origin=origin)."""
    return _windows(np.asarray(x), size, origin).max(axis=-1)


def running_min(x: np.ndarray, size: int, origin: int = 0) -> np.ndarray:
    """scipy.ndimage.minimum_filter1d(x, size, axis=0, mode="nearest", origin=origin)."""
    return _windows(np.asarray(x), size, origin).min(axis=-1)


def running_median(x: np.ndarray, size: int) -> np.ndarray:
    """scipy.ndimage.median_filter along axis 0 only (size=(size, 1, ...)), mode "nearest",
    odd size: the same sample of each window."""
    if size % 2 == 0:
        raise ValueError(f"size must be odd, got {size}")
    win = _windows(np.asarray(x), size)
    return np.partition(win, size // 2, axis=-1)[..., size // 2]


# --------------------------------------------------------------------------- rotations
def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of quaternions (..., 4), scalar-last, normalised first
    (scipy Rotation.from_quat(q).as_matrix())."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = np.moveaxis(q, -1, 0)
    xx, yy, zz, ww = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = xx - yy - zz + ww
    m[..., 1, 0] = 2 * (xy + zw)
    m[..., 2, 0] = 2 * (xz - yw)
    m[..., 0, 1] = 2 * (xy - zw)
    m[..., 1, 1] = -xx + yy - zz + ww
    m[..., 2, 1] = 2 * (yz + xw)
    m[..., 0, 2] = 2 * (xz + yw)
    m[..., 1, 2] = 2 * (yz - xw)
    m[..., 2, 2] = -xx - yy + zz + ww
    return m


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4), scalar-last, of rotation matrices (..., 3, 3): the largest of
    the trace and the diagonal picks the stable formula (Markley 2008, as scipy
    Rotation.from_matrix(m).as_quat() for orthonormal matrices)."""
    m = np.asarray(m, dtype=np.float64)
    shape = m.shape[:-2]
    M = m.reshape(-1, 3, 3)
    n = M.shape[0]
    diag = np.stack([M[:, 0, 0], M[:, 1, 1], M[:, 2, 2]], axis=1)
    decision = np.concatenate([diag, diag.sum(axis=1, keepdims=True)], axis=1)
    choice = decision.argmax(axis=1)
    q = np.empty((n, 4))
    r = np.arange(n)
    ii = choice != 3
    i = choice[ii]
    j = (i + 1) % 3
    k = (j + 1) % 3
    ri = r[ii]
    q[ri, i] = 1 - decision[ri, 3] + 2 * M[ri, i, i]
    q[ri, j] = M[ri, j, i] + M[ri, i, j]
    q[ri, k] = M[ri, k, i] + M[ri, i, k]
    q[ri, 3] = M[ri, k, j] - M[ri, j, k]
    rt = r[~ii]
    q[rt, 0] = M[rt, 2, 1] - M[rt, 1, 2]
    q[rt, 1] = M[rt, 0, 2] - M[rt, 2, 0]
    q[rt, 2] = M[rt, 1, 0] - M[rt, 0, 1]
    q[rt, 3] = 1 + decision[rt, 3]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q.reshape(shape + (4,))


# --------------------------------------------------------------------------- order statistics
# np.median and np.percentile import numpy.ma on their first call (0.1-0.4 s on this machine,
# more than reading a clip): these are the same computations without it.
def median(a, axis=None):
    """np.median(a, axis): the middle sample, or the mean of the two middle ones; NaN if any."""
    a = np.asarray(a, dtype=np.float64)
    if axis is None:
        a, axis = a.ravel(), 0
    a = np.moveaxis(a, axis, -1)
    n = a.shape[-1]
    if n == 0:
        raise ValueError("median of an empty array")
    k = n // 2
    part = np.partition(a, [k - 1, k] if n % 2 == 0 else [k], axis=-1)
    out = part[..., k] if n % 2 else (part[..., k - 1] + part[..., k]) / 2.0
    out = np.where(np.isnan(a).any(axis=-1), np.nan, out)
    return float(out) if out.ndim == 0 else out


def percentile(a, q: float) -> float:
    """np.percentile(a, q) of all samples, numpy's default "linear" method (same index and
    interpolation arithmetic)."""
    a = np.sort(np.asarray(a, dtype=np.float64).ravel())
    n = a.size
    if n == 0:
        raise ValueError("percentile of an empty array")
    if np.isnan(a[-1]):
        return float("nan")
    quantile = np.true_divide(q, 100)
    virtual = (n - 1) * quantile  # numpy's "linear" virtual index
    lo = int(np.clip(np.floor(virtual), 0, n - 1))
    hi = min(lo + 1, n - 1)
    t = virtual - np.floor(virtual)
    below, above = a[lo], a[hi]
    diff = above - below
    return float(above - diff * (1 - t) if t >= 0.5 else below + diff * t)


def unique(a) -> np.ndarray:
    """np.unique(a) of a 1-D array (sorted distinct values), without np.unique's check for
    masked arrays, which imports numpy.ma."""
    s = np.sort(np.asarray(a).ravel())
    if s.size == 0:
        return s
    return s[np.concatenate(([True], s[1:] != s[:-1]))]
