"""winded.dsp against the scipy functions it stands in for (same formulas: equal to rounding,
or bit for bit where the result is a selection of samples)."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.interpolate as si
import scipy.ndimage as nd
import scipy.signal as ss
from scipy.spatial.transform import Rotation

from winded import dsp


@pytest.mark.parametrize("order", [2, 4, 6])
@pytest.mark.parametrize("cutoff_hz, fs_hz", [(6 / 0.802, 120), (6, 30), (7.48, 60), (20, 1000), (0.5, 10)])
def test_butterworth_design(order, cutoff_hz, fs_hz):
    want = ss.butter(order, cutoff_hz, btype="low", fs=fs_hz, output="sos")
    np.testing.assert_allclose(dsp.butter_lowpass_sos(order, cutoff_hz, fs_hz), want, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("n", [3, 50, 127, 128, 1000, 1377])
def test_causal_filter_with_state(n):
    rng = np.random.default_rng(n)
    sos = ss.butter(2, 7.48, fs=120, output="sos")
    x = rng.standard_normal((n, 5, 3)).cumsum(0)
    zi = ss.sosfilt_zi(sos)[:, :, None, None] * x[0]
    y_want, z_want = ss.sosfilt(sos, x, axis=0, zi=zi)
    y, z = dsp.sosfilt(sos, x, zi)
    np.testing.assert_allclose(y, y_want, rtol=1e-12, atol=1e-12 * np.abs(y_want).max())
    np.testing.assert_allclose(z, z_want, rtol=1e-12, atol=1e-12 * np.abs(z_want).max())
    # from rest, and continued from the returned state = one call over the whole input
    y1, z1 = dsp.sosfilt(sos, x[: n // 2])
    y2, _ = dsp.sosfilt(sos, x[n // 2:], z1)
    np.testing.assert_allclose(np.concatenate([y1, y2]), ss.sosfilt(sos, x, axis=0), rtol=1e-12,
                               atol=1e-12 * np.abs(y_want).max())


@pytest.mark.parametrize("order, n, padlen", [(2, 60, 31), (2, 1377, 61), (2, 500, 0), (4, 300, 50)])
def test_zero_phase_filter(order, n, padlen):
    rng = np.random.default_rng(order + n)
    sos = ss.butter(order, 10, fs=120, output="sos")
    x = rng.standard_normal((n, 7)).cumsum(0)
    np.testing.assert_allclose(dsp.sosfiltfilt(sos, x, padlen), ss.sosfiltfilt(sos, x, axis=0, padlen=padlen),
                               rtol=1e-12, atol=1e-12 * np.abs(x).max())
    np.testing.assert_allclose(dsp.sosfilt_zi(sos), ss.sosfilt_zi(sos), rtol=1e-13)


@pytest.mark.parametrize("n", [3, 4, 5, 50, 1000])
@pytest.mark.parametrize("up", [1, 2, 4])
def test_not_a_knot_spline_upsampled(n, up):
    rng = np.random.default_rng(n * up)
    y = rng.standard_normal((n, 4, 3)).cumsum(0)
    dt = 1 / 30
    cs = si.CubicSpline(np.arange(n) * dt, y, axis=0)
    tf = np.arange((n - 1) * up + 1) * (dt / up)
    v, d = dsp.cubic_spline_upsampled(y, dt, up)
    np.testing.assert_allclose(v, cs(tf), rtol=1e-11, atol=1e-12 * np.abs(y).max())
    np.testing.assert_allclose(d, cs(tf, 1), rtol=1e-11, atol=1e-11 * np.abs(cs(tf, 1)).max())


def test_running_median_min_max_bit_for_bit():
    rng = np.random.default_rng(3)
    x = rng.standard_normal((100, 4, 3))
    x[10:14] = 0.5  # ties
    assert np.array_equal(dsp.running_median(x, 5), nd.median_filter(x, size=(5, 1, 1), mode="nearest"))
    assert np.array_equal(dsp.running_median(x, 3), nd.median_filter(x, size=(3, 1, 1), mode="nearest"))
    y = x.reshape(100, -1)
    y[7, 2] = np.inf
    for size in (2, 3, 4, 5, 9, 46):
        for origin in range(-(size // 2), (size - 1) // 2 + 1):
            assert np.array_equal(dsp.running_max(y, size, origin),
                                  nd.maximum_filter1d(y, size, axis=0, mode="nearest", origin=origin)), (size, origin)
            assert np.array_equal(dsp.running_min(y, size, origin),
                                  nd.minimum_filter1d(y, size, axis=0, mode="nearest", origin=origin)), (size, origin)


def test_quaternions_and_matrices():
    rng = np.random.default_rng(4)
    q = rng.standard_normal((1000, 4))  # not normalised: both normalise
    np.testing.assert_allclose(dsp.quat_to_matrix(q), Rotation.from_quat(q).as_matrix(), atol=1e-15)
    m = Rotation.random(2000, random_state=1).as_matrix()
    m[:4] = [np.eye(3), np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1])]  # each branch
    np.testing.assert_allclose(dsp.matrix_to_quat(m), Rotation.from_matrix(m).as_quat(), atol=1e-15)
    np.testing.assert_allclose(dsp.matrix_to_quat(m.reshape(40, 50, 3, 3)).reshape(-1, 4),
                               Rotation.from_matrix(m).as_quat(), atol=1e-15)


def test_median_percentile_unique_equal_numpy():
    rng = np.random.default_rng(5)
    for n in range(1, 80):
        x = rng.standard_normal(n)
        assert dsp.median(x) == np.median(x)
        for q in (0, 5, 33.3, 50, 90, 95, 99, 100):
            assert dsp.percentile(x, q) == np.percentile(x, q), (n, q)
        X = rng.standard_normal((n, 3, 2))
        assert np.array_equal(dsp.median(X, axis=0), np.median(X, axis=0))
        assert np.array_equal(dsp.median(X, axis=1), np.median(X, axis=1))
        k = rng.integers(0, 5, n)
        assert np.array_equal(dsp.unique(k), np.unique(k))
    assert np.isnan(dsp.median([1.0, np.nan, 3.0])) and np.isnan(dsp.percentile([1.0, np.nan], 50))
