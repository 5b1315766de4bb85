"""Vectorized ``%.9g`` formatting of float arrays into delimited text (the CSV and JSON curves).

Written by hand because Python's %-formatting costs ~0.45 us per value (43.5 of the 49-62 s of
a 1000-member crowd written as CSV, issue 19) and numpy has no vectorized float-to-text; a
library CSV writer (pyarrow's) writes shortest round-trip digits, not the 9 significant digits
of the format (docs/formats.md).  Here, per value:

1. the decimal exponent e and the 9-digit mantissa M = rint(|v| 10**(8 - e)) in float64,
   corrected by one where log10 or the rounding crosses a power of ten;
2. a layout class per value (the fixed notation of each exponent -4 <= e < 9, the exponent
   notation d.dddddddde+XX, nan, inf, the values left to Python), one radix sort by class so
   that each class is one slice; M's digits as three 4-digit groups from a 10,000-entry table
   (and the trailing zeros from another); the characters of ``%.9g`` placed by index
   arithmetic in a 16-byte row per value; trailing zeros (and a bare dot) are cut by writing
   the separator (or the exponent) where they begin, so each row's text is the bytes
   start..end (start: after the sign byte unless negative); rows are moved as one 16-byte
   item (complex128: numpy moves a void row by a memcpy call), the mask of the used bytes is
   one row of a 2 x 16 table per value, and one boolean selection of the block makes the text.
   Zeros (55-59 % of a face's values) are one 8-byte store each.  Every buffer of a block is
   kept per thread from call to call (fresh pages cost a quarter of a 1 MB CSV's time).
   bench/writers.py: about 2x Python's %-formatting and numpy.savetxt on a session's curves
   (98 M instructions for the 164,000 values of 006_10 x 3, 145 M before these changes).

The product |v| 10**(8 - e) carries a rounding error of about 1e-16 relative; where it lands
within 1e-6 of a half (a possible tie of the 10th digit, about 2 in a million values) or the
exponent has three digits (outside 10**-99..10**100: the text would not fit the row; rare in
curves), the value is formatted by Python's ``%.9g`` itself, so the text is byte for byte
that of ``"%.9g" % v`` (tests/test_numfmt.py checks it on random values of every magnitude).
"""
from __future__ import annotations

import threading

import numpy as np


_R = 16  # bytes of a value's row: '-', up to 14 of text ('d.dddddddde-XX', '0.000ddddddddd'), the separator
_P10 = np.array([float(f"1e{k}") for k in range(-330, 331)])  # 10**k correctly rounded (0 and inf at the ends)
_CHUNK = 1 << 15  # values per block: temporaries of a few hundred kB
# _KEEP[start * _R + end]: bytes start..end of a row (start 0 with a '-', else 1)
_KEEP = np.array([[start <= c <= end for c in range(_R)] for start in (0, 1) for end in range(_R)])
_ROW = np.complex128  # a 16-byte type: rows moved as one item (numpy copies void rows by memcpy calls)
_KEEP_ROWS = _KEEP.view(_ROW).ravel()
# four ASCII digits of 0..9999 as one uint32 (bytes in memory order), and trailing zeros of 0..9999
_D4 = np.frombuffer(b"".join(b"%04d" % i for i in range(10000)), dtype=np.uint32)
_TZ4 = np.array([4] + [len(s) - len(s.rstrip("0")) for s in ("%04d" % i for i in range(1, 10000))], dtype=np.intp)
# layout classes: -4..8 fixed notation of that exponent; then these
_EXP, _NAN, _INF, _SLOW = 9, 10, 11, 12


class _Scratch(threading.local):
    """Buffers reused from call to call, one set per thread (fresh buffers of this size are fresh
    pages: numpy's large arrays come from mmap, or from a heap that glibc trims at free; 1,400
    page faults were a quarter of the time of a 1 MB CSV, bench/writers.py's short table)."""

    def __init__(self):
        self.bufs = {}

    def get(self, name: str, shape: tuple, dtype) -> np.ndarray:
        b = self.bufs.get(name)
        if b is None or b.shape[0] < shape[0]:
            b = self.bufs[name] = np.empty((max(shape[0], _CHUNK),) + shape[1:], dtype=dtype)
        return b[:shape[0]]


_SCRATCH = _Scratch()


def _exponents(a: np.ndarray):
    """Decimal exponents e and 9-digit mantissas m = rint(a 10**(8 - e)) of finite a > 0, and
    slow: where Python formats the value (m may be off: a possible tie of the 10th digit; or
    a three-digit exponent, rare in curves: 'd.dddddddde-XXX' is wider than the rows)."""
    e = np.floor(np.log10(a)).astype(np.int64)
    np.clip(e, -300, 300, out=e)
    scaled = a * _P10[338 - e]  # 10**(8 - e)
    m = np.rint(scaled)
    off = np.flatnonzero((m >= 1e9) | (m < 1e8))  # log10 off by one near a power of ten, or rounding up to 10**9
    if off.size:
        e[off] += np.where(m[off] >= 1e9, 1, -1)
        scaled[off] = a[off] * _P10[338 - e[off]]
        m[off] = np.rint(scaled[off])
    scaled -= m
    slow = (np.abs(e) >= 100) | ~(np.abs(np.abs(scaled) - 0.5) >= 1e-6)  # the 10th digit a possible tie (or nan)
    slow |= (m >= 1e9) | (m < 1e8)
    m[slow] = 1e8  # a placeholder: formatted by Python
    return e, m, slow


def _format_block(v: np.ndarray, seps: np.ndarray, null: bool) -> bytes:
    """Text of values v (N,) each followed by its separator byte (seps, (N,) uint8).

    Each value gets a fixed-width row: byte 0 '-', its text from byte 1, the separator where
    the text ends.  Zeros (often most of a face's curves) are rows of a template.  The others
    are laid out by class (the fixed notation of each exponent, the exponent notation, nan,
    inf, the rare values for Python's own %.9g), sorted so that each class is one slice, then
    put back in place as whole rows; the used bytes of a row depend only on where it starts
    and ends (_KEEP); one boolean selection of the block makes the text."""
    n = v.size
    is_zero = v == 0
    nz = np.flatnonzero(~is_zero)  # NaN != 0: formatted with the others
    vn = v[nz]
    finite = np.isfinite(vn)
    a = np.abs(vn)
    a[~finite] = 1.0
    with np.errstate(over="ignore", invalid="ignore"):
        e, m, slow = _exponents(a)
    slow &= finite
    cls = np.where((e >= -4) & (e < 9), e, _EXP).astype(np.int8)
    if not finite.all():
        cls[np.isnan(vn)] = _NAN
        cls[np.isinf(vn)] = _INF
    cls[slow] = _SLOW
    order = np.argsort(cls, kind="stable")
    bounds = np.concatenate([[0], np.cumsum(np.bincount(cls + 4, minlength=_SLOW + 5))]).tolist()
    cut = {c: slice(bounds[c + 4], bounds[c + 5]) for c in range(-4, _SLOW + 1) if bounds[c + 4] < bounds[c + 5]}

    k = order.size
    q = m.astype(np.uint32)[order]  # < 10**9 < 2**32
    d12 = _SCRATCH.get("digits", (k, 3), np.uint32)  # '000d', 'dddd', 'dddd': the 9 digits are bytes 3..11
    lo = q % np.uint32(10000)
    q //= np.uint32(10000)
    mid = q % np.uint32(10000)
    q //= np.uint32(10000)
    np.take(_D4, q, out=d12[:, 0])
    np.take(_D4, mid, out=d12[:, 1])
    np.take(_D4, lo, out=d12[:, 2])
    digits = d12.view(np.uint8)[:, 3:]
    tz = _TZ4[lo]  # trailing zeros of the 9 digits (the first is never 0)
    tz += np.where(tz == 4, _TZ4[mid], 0)
    last_nz = 8 - tz  # index of the last non-zero digit

    rows = _SCRATCH.get("rows_sorted", (k, _R), np.uint8)
    rows[:, 0] = ord("-")
    end = np.empty(k, dtype=np.intp)  # the byte of the separator
    for ee in range(-4, 9):
        r = cut.get(ee)
        if r is None:
            continue
        d, lz = digits[r], last_nz[r]
        if ee == 8:  # ddddddddd
            rows[r, 1:10] = d
            end[r] = 10
        elif ee >= 0:  # d..d.d..d
            rows[r, 1:2 + ee] = d[:, :ee + 1]
            rows[r, 2 + ee] = ord(".")
            rows[r, 3 + ee:11] = d[:, ee + 1:]
            end[r] = np.where(lz > ee, lz + 3, 2 + ee)
        else:  # 0.00ddddddddd
            z = -ee - 1
            rows[r, 1] = ord("0")
            rows[r, 2] = ord(".")
            rows[r, 3:3 + z] = ord("0")
            rows[r, 3 + z:12 + z] = d
            end[r] = 4 + z + lz
    r = cut.get(_EXP)
    if r is not None:  # d.dddddddde+XX: the exponent follows the trimmed mantissa
        d, lz, er = digits[r], last_nz[r], e[order[r]]
        ae = np.abs(er)
        w = rows[r]
        w[:, 1] = d[:, 0]
        w[:, 2] = ord(".")
        w[:, 3:11] = d[:, 1:]
        at = np.where(lz > 0, lz + 3, 2) + np.arange(0, w.size, _R)
        w = w.ravel()
        w[at] = ord("e")
        w[at + 1] = np.where(er < 0, ord("-"), ord("+"))
        w[at + 2] = 48 + ae // 10
        w[at + 3] = 48 + ae % 10
        end[r] = at % _R + 4
    for c, text in ((_NAN, b"null" if null else b"nan"), (_INF, b"null" if null else b"inf"), (_SLOW, b"0")):
        r = cut.get(c)
        if r is not None:
            rows[r, 1:1 + len(text)] = np.frombuffer(text, dtype=np.uint8)
            end[r] = 1 + len(text)
    at = nz[order]  # the rows' places in the block
    rows.ravel()[np.arange(0, k * _R, _R) + end] = seps[at]
    neg = np.signbit(vn) & (finite if null else ~np.isnan(vn))
    code = _SCRATCH.get("code", (n,), np.intp)  # start * _R + end
    code[at] = np.where(neg[order], 0, _R) + end

    out = _SCRATCH.get("rows", (n, _R), np.uint8)
    out.view(_ROW).ravel()[at] = rows.view(_ROW).ravel()
    zi = np.flatnonzero(is_zero)
    if zi.size:  # '-0' and the separator: the first 8 bytes of the row as one little-endian word
        out.view("<u8")[zi, 0] = np.uint64(ord("-") | ord("0") << 8) | seps[zi].astype("<u8") << np.uint64(16)
        code[zi] = np.where(np.signbit(v[zi]), 2, _R + 2)
    keep = _SCRATCH.get("keep", (n, _R), bool)
    np.take(_KEEP_ROWS, code, out=keep.view(_ROW).ravel())  # whole rows: fast copies
    text = out.ravel()[keep.ravel()]
    r = cut.get(_SLOW)
    if r is not None:
        start, stop = np.divmod(code, _R)
        text = _patch_slow(text, v, seps, at[r], stop - start + 1)
    return text


def _patch_slow(text: bytes, v, seps, where, widths) -> bytes:
    """Re-format the values at `where` (ascending) with Python's %.9g (rare: possible ties,
    three-digit exponents); widths: bytes of each value in `text`, its separator included."""
    offsets = np.concatenate([[0], np.cumsum(widths)])
    pieces = []
    prev = 0
    for i in where.tolist():
        pieces.append(text[prev:offsets[i]])
        pieces.append(b"%.9g%c" % (float(v[i]), int(seps[i])))
        prev = offsets[i + 1]
    pieces.append(text[prev:])
    return b"".join(pieces)


def format_g9(values: np.ndarray, sep: bytes = b",", row_end: bytes = b"\n", *, null: bool = False,
              prefix: bytes = b"", row_heads=None, suffix: bytes = b"") -> bytes:
    """Rows of ``%.9g`` numbers: values (F, K) -> K numbers per line joined by `sep`, each line
    ending with `row_end` (one byte each); `null`: non-finite values as JSON's null; `prefix`,
    `suffix`: bytes before and after the text, `row_heads`: F byte strings, one before each row
    (a file's header, a JSON object's keys: joined with the numbers in one copy)."""
    m = np.ascontiguousarray(values, dtype=np.float64)
    if m.ndim == 1:
        m = m[None, :]
    F, K = m.shape
    if row_heads is not None and len(row_heads) != F:
        raise ValueError(f"{len(row_heads)} row heads for {F} rows")
    flat = m.ravel()
    seps = np.full(K, sep[0], dtype=np.uint8)
    seps[-1] = row_end[0]
    seps = np.tile(seps, F) if F else seps[:0]
    step = max(K, _CHUNK // max(K, 1) * K)  # whole rows per block
    blocks = [_format_block(flat[s:s + step], seps[s:s + step], null) for s in range(0, flat.size, step)]
    if row_heads is None:
        return b"".join([prefix, *blocks, suffix])
    parts = [prefix]
    heads = iter(row_heads)
    for text in blocks:  # rows end at their row_end byte (never in a number's text): heads go between them
        ends = (np.flatnonzero(np.frombuffer(text, dtype=np.uint8) == row_end[0]) + 1).tolist()
        view = memoryview(text)
        for start, stop in zip([0] + ends[:-1], ends):
            parts += (next(heads), view[start:stop])
    parts.append(suffix)
    return b"".join(parts)
