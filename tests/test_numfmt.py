"""The vectorized %.9g formatter of the curve writers: byte for byte Python's "%.9g"."""
from __future__ import annotations

import numpy as np
import pytest

from winded.export.numfmt import format_g9


def _python(m: np.ndarray, sep: str = ",", end: str = "\n") -> bytes:
    row = sep.join(["%.9g"] * m.shape[1])
    return "".join(row % tuple(r) + end for r in m.tolist()).encode()


@pytest.mark.parametrize("seed", range(3))
def test_every_magnitude_byte_for_byte(seed):
    rng = np.random.default_rng(seed)
    F, K = 4000, 50
    with np.errstate(over="ignore"):  # some overflow to inf: formatted too
        m = rng.standard_normal((F, K)) * 10.0 ** rng.integers(-320, 309, (F, K)).astype(float)
    m[:F // 2] = rng.standard_normal((F // 2, K)) * 10.0 ** rng.integers(-7, 11, (F // 2, K))
    m[::7, ::3] = np.round(rng.random((len(range(0, F, 7)), len(range(0, K, 3)))), rng.integers(0, 9))
    assert format_g9(m) == _python(m)


def test_edges_byte_for_byte():
    vals = [0.0, -0.0, np.nan, -np.nan, np.inf, -np.inf, 5e-324, -5e-324, 2.2250738585072014e-308, 1.7976931348623157e308,
            1, 10, 100, 1e8, 1e9, 99999999.95, 999999999.5, 999999999.4, 9.9999999995, 0.5, 0.25, 123456789.5,
            0.0001, 0.00001, 9.99999999e-5, 1.00000000e-4, 1e-5, 1e16, 1.5, -1.5, 2.5, 0.1, 0.3, 1 / 3]
    m = np.array(vals, dtype=float)[None, :]
    assert format_g9(m) == _python(m)
    # ties of the 10th digit exactly representable in binary
    ties = (np.arange(1, 20001) * 2 + 1) / 2 * 2.0 ** -np.arange(0, 20000) % 1e3 + 1e8
    t = ties[None, :]
    assert format_g9(t) == _python(t)


def test_json_null_and_separators():
    m = np.array([[1.5, np.nan, -np.inf, np.inf, -0.0, 3]])
    assert format_g9(m, b",", b"]", null=True) == b"1.5,null,null,null,-0,3]"
    assert format_g9(np.zeros((2, 3)), b"\t", b"\n") == b"0\t0\t0\n0\t0\t0\n"
    assert format_g9(np.zeros((0, 3))) == b""


def test_long_tables_cross_blocks():
    rng = np.random.default_rng(7)
    m = rng.random((3000, 97)) * 50  # 291,000 values: several blocks
    assert format_g9(m) == _python(m)


def test_reused_buffers_across_calls_prefixes_and_threads():
    """The block and text buffers are kept from call to call, one set per thread: a long call,
    then a short one, then a prefixed one, each in several threads at once, stay exact."""
    from concurrent.futures import ThreadPoolExecutor

    rng = np.random.default_rng(11)
    tables = [rng.standard_normal((n, k)) * 10.0 ** rng.integers(-6, 9, (n, k)) for n, k in
              ((3000, 97), (5, 3), (700, 40))]
    tables[2][::3] = 0.0
    want = [_python(m) for m in tables]

    def job(i):
        m = tables[i % 3]
        if i % 3 == 2:
            return format_g9(m, prefix=b"# head\n") == b"# head\n" + want[2]
        return format_g9(m) == want[i % 3]

    assert all(job(i) for i in range(6))
    with ThreadPoolExecutor(4) as pool:
        assert all(pool.map(job, range(24)))


def test_row_heads_prefix_and_suffix():
    """Bytes before each row, before and after the text: the same as joining them after."""
    rng = np.random.default_rng(5)
    m = rng.standard_normal((4, 30000)) * 10.0 ** rng.integers(-5, 7, (4, 30000))  # rows across blocks
    m[1, ::5] = np.nan
    heads = [b"<a>", b"", b",\n  \"key\": [", b"x" * 40]
    rows = [_python(m[i:i + 1], ",", "]").replace(b"nan", b"null") for i in range(4)]
    want = b"HEAD" + b"".join(h + r for h, r in zip(heads, rows)) + b"TAIL"
    assert format_g9(m, b",", b"]", null=True, prefix=b"HEAD", row_heads=heads, suffix=b"TAIL") == want
    assert format_g9(m[:1], b",", b"]", suffix=b"!") == rows[0] + b"!"
    with pytest.raises(ValueError):
        format_g9(m, row_heads=heads[:2])
