"""Vectorized ``%.9g`` formatting of float arrays into delimited text (the CSV and JSON curves).

Written by hand because Python's %-formatting costs ~0.45 us per value (43.5 of the 49-62 s of
a 1000-member crowd written as CSV, issue 19) and numpy has no vectorized float-to-text; a
library CSV writer (pyarrow's) writes shortest round-trip digits, not the 9 significant digits
of the format (docs/formats.md).  Here, per value:

1. the decimal exponent e and the 9-digit mantissa M = rint(|v| 10**(8 - e)) in float64,
   corrected by one where log10 or the rounding crosses a power of ten;
2. M's digits as bytes by numpy's integer-to-string cast, and the characters of ``%.9g``
   (fixed notation for -4 <= e < 9, else d.dddddddde+XX; trailing zeros and a bare dot removed;
   nan, inf, -inf, -0) placed by index arithmetic in a fixed-width byte matrix, then the used
   bytes of every row and the separators kept in one boolean selection.

The product |v| 10**(8 - e) carries a rounding error of about 1e-16 relative; where it lands
within 1e-6 of a half (a possible tie of the 10th digit, about 2 in a million values) or the
exponent is outside 10**-300..10**300, the value is formatted by Python's ``%.9g`` itself, so
the text is byte for byte that of ``"%.9g" % v`` (tests/test_export_curves.py checks it on
millions of random values of every magnitude).
"""
from __future__ import annotations

import numpy as np

from winded import dsp

_W = 16  # widest value: '-' + 'd.dddddddde-XXX' (16) / '-0.000ddddddddd' (15)
_P10 = np.array([float(f"1e{k}") for k in range(-330, 331)])  # 10**k correctly rounded (0 and inf at the ends)
_CHUNK = 1 << 16  # values per block: temporaries of a few MB


def _pow10(k: np.ndarray) -> np.ndarray:
    return _P10[k + 330]


def _rows(mask: np.ndarray):
    """The rows where mask is set: a slice when they are contiguous (the caller sorts the values
    by their layout, so they are: slices copy much faster than fancy indexes), None if none."""
    r = np.flatnonzero(mask)
    if not r.size:
        return None
    return slice(int(r[0]), int(r[-1]) + 1) if r[-1] - r[0] + 1 == r.size else r


def _format_rows_bytes(v: np.ndarray, seps: np.ndarray, null: bool):
    """Values v (N,) float64 and the byte after each (N,) uint8 -> (out (N, _W + 2) bytes, keep
    mask of the bytes to write, slow: values to re-format by Python) (non-finite values as 'null'
    when `null`, else as %g writes them)."""
    n = v.size
    finite = np.isfinite(v)
    a = np.where(finite, np.abs(v), 1.0)
    zero = a == 0
    a[zero] = 1.0
    e = np.floor(np.log10(a)).astype(np.int64)
    slow = (e < -300) | (e > 300)
    np.clip(e, -300, 300, out=e)
    scaled = a * _pow10(8 - e)
    m = np.rint(scaled)
    hi, lo = m >= 1e9, m < 1e8  # log10 off by one near a power of ten, or rounding up to 10**9
    if hi.any() or lo.any():
        e += hi.astype(np.int64) - lo
        scaled = a * _pow10(8 - e)
        m = np.rint(scaled)
        slow |= (m >= 1e9) | (m < 1e8)
    with np.errstate(invalid="ignore"):
        slow |= np.abs(scaled - np.floor(scaled) - 0.5) < 1e-6  # a possible tie of the 10th digit
    special = ~finite | zero
    slow &= ~special
    q = np.where(slow | special, 1e8, m).astype(np.uint32)  # < 10**9 < 2**32
    digits = np.empty((n, 9), dtype=np.uint8)  # digit values, most significant first
    for k in range(8, -1, -1):  # scalar divisors: numpy divides by a constant without a division
        nxt = q // np.uint32(10)
        digits[:, k] = q - nxt * np.uint32(10)
        q = nxt
    last_nz = 8 - np.argmax(digits[:, ::-1] != 0, axis=1)  # index of the last non-zero digit
    np.add(digits, 48, out=digits)

    # untrimmed text at bytes 1.. of each row ('-' at byte 0 when negative), then the separator;
    # [cut0, cut1) are the trailing zeros (and a bare dot) to drop
    out = np.empty((n, _W + 2), dtype=np.uint8)
    out[:, 0] = ord("-")
    sep_at = np.empty(n, dtype=np.int8)  # int8: the byte masks below compare small integers
    cut0 = np.zeros(n, dtype=np.int8)
    cut1 = np.zeros(n, dtype=np.int8)
    fixed = (e >= -4) & (e < 9) & ~special
    for ee in range(-4, 9):
        r = _rows(fixed & (e == ee))
        if r is None:
            continue
        d, lz = digits[r], last_nz[r]
        if ee == 8:  # ddddddddd
            out[r, 1:10] = d
            sep_at[r] = 10
        elif ee >= 0:  # d..d.d..d
            out[r, 1:2 + ee] = d[:, :ee + 1]
            out[r, 2 + ee] = ord(".")
            out[r, 3 + ee:11] = d[:, ee + 1:]
            sep_at[r] = 11
            cut0[r] = np.where(lz > ee, lz + 3, 2 + ee)
            cut1[r] = 11
        else:  # 0.00ddddddddd
            z = -ee - 1
            out[r, 1] = ord("0")
            out[r, 2] = ord(".")
            out[r, 3:3 + z] = ord("0")
            out[r, 3 + z:12 + z] = d
            sep_at[r] = 12 + z
            cut0[r] = 4 + z + lz
            cut1[r] = 12 + z
    r = _rows(~fixed & ~special)
    if r is not None:  # d.dddddddde+XX
        d, lz, er = digits[r], last_nz[r], e[r]
        ae = np.abs(er)
        out[r, 1] = d[:, 0]
        out[r, 2] = ord(".")
        out[r, 3:11] = d[:, 1:]
        out[r, 11] = ord("e")
        out[r, 12] = np.where(er < 0, ord("-"), ord("+"))
        three = ae >= 100
        out[r, 13] = np.where(three, 48 + ae // 100, 48 + ae // 10 % 10)
        out[r, 14] = np.where(three, 48 + ae // 10 % 10, 48 + ae % 10)
        out[r, 15] = 48 + ae % 10
        sep_at[r] = np.where(three, 16, 15)
        cut0[r] = np.where(lz > 0, lz + 3, 2)
        cut1[r] = 11
    if special.any():
        texts = ((zero, b"0"), (~finite, b"null")) if null else \
            ((zero, b"0"), (np.isnan(v), b"nan"), (np.isinf(v), b"inf"))
        for mask, text in texts:
            r = _rows(mask)
            if r is not None:
                out[r, 1:1 + len(text)] = np.frombuffer(text, dtype=np.uint8)
                sep_at[r] = 1 + len(text)
    neg = np.signbit(v) & ~np.isnan(v)
    if null:
        neg &= finite
    start = (~neg).astype(np.int8)
    out[np.arange(n), sep_at] = seps
    cols = np.arange(_W + 2, dtype=np.int8)[None, :]
    keep = (cols >= start[:, None]) & (cols <= sep_at[:, None])
    keep &= (cols < cut0[:, None]) | (cols >= cut1[:, None])
    return out, keep, slow


def _format_block(v: np.ndarray, seps: np.ndarray, null: bool) -> bytes:
    """Text of values v (N,) each followed by its separator byte.  Zeros (often most of a face's
    curves) come from template rows; the other values are formatted in the order of their layout
    (decimal exponent), so that each layout's rows are one slice; then one gather of rows puts
    everything in order."""
    n = v.size
    is_zero = v == 0
    nz = np.flatnonzero(~is_zero)  # NaN != 0: formatted with the others
    with np.errstate(divide="ignore", invalid="ignore"):
        key = np.floor(np.log10(np.abs(v[nz])))
    key = np.where(np.isfinite(key), np.clip(key, -6, 9), 10).astype(np.int8)
    order = nz[np.argsort(key, kind="stable")]
    # templates: "0" and "-0" before each distinct separator byte
    sep_values = dsp.unique(seps)
    n_t = 2 * sep_values.size
    t_out = np.zeros((n_t, _W + 2), dtype=np.uint8)
    t_keep = np.zeros((n_t, _W + 2), dtype=bool)
    t_out[:, 0], t_out[:, 1] = ord("-"), ord("0")
    t_out[:, 2] = np.repeat(sep_values, 2)
    t_keep[:, 1:3] = True
    t_keep[1::2, 0] = True
    out_s, keep_s, slow_s = _format_rows_bytes(v[order], seps[order], null)
    idx = np.empty(n, dtype=np.int64)
    zi = np.flatnonzero(is_zero)
    idx[zi] = 2 * np.searchsorted(sep_values, seps[zi]) + np.signbit(v[zi])
    idx[order] = n_t + np.arange(order.size)
    row = np.dtype((np.void, _W + 2))
    all_out = np.concatenate([t_out, out_s]).view(row).ravel()
    all_keep = np.concatenate([t_keep, keep_s]).view(row).ravel()
    out = np.take(all_out, idx).view(np.uint8).reshape(n, _W + 2)
    keep = np.take(all_keep, idx).view(bool).reshape(n, _W + 2)
    slow = np.concatenate([np.zeros(n_t, dtype=bool), slow_s])[idx]
    text = out[keep].tobytes()
    if slow.any():
        text = _patch_slow(text, v, seps, slow, np.count_nonzero(keep, axis=1))
    return text


def _patch_slow(text: bytes, v, seps, slow, widths) -> bytes:
    """Re-format the flagged values with Python's %.9g (rare: possible ties, huge exponents);
    widths: bytes of each value in `text`, its separator included."""
    offsets = np.concatenate([[0], np.cumsum(widths)])
    pieces = []
    prev = 0
    for i in np.flatnonzero(slow).tolist():
        pieces.append(text[prev:offsets[i]])
        pieces.append(("%.9g" % float(v[i])).encode() + bytes([int(seps[i])]))
        prev = offsets[i + 1]
    pieces.append(text[prev:])
    return b"".join(pieces)


def format_g9(values: np.ndarray, sep: bytes = b",", row_end: bytes = b"\n", *, null: bool = False) -> bytes:
    """Rows of ``%.9g`` numbers: values (F, K) -> K numbers per line joined by `sep`, each line
    ending with `row_end` (one byte each); `null`: non-finite values as JSON's null."""
    m = np.ascontiguousarray(values, dtype=np.float64)
    if m.ndim == 1:
        m = m[None, :]
    F, K = m.shape
    flat = m.ravel()
    seps = np.full(K, sep[0], dtype=np.uint8)
    seps[-1] = row_end[0]
    seps = np.tile(seps, F) if F else seps[:0]
    parts = []
    step = max(K, _CHUNK // max(K, 1) * K)
    for s in range(0, flat.size, step):
        parts.append(_format_block(flat[s:s + step], seps[s:s + step], null))
    return b"".join(parts)
