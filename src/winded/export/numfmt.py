"""Vectorized ``%.9g`` formatting of float arrays into delimited text (the CSV and JSON curves).

Written by hand because Python's %-formatting costs ~0.45 us per value (43.5 of the 49-62 s of
a 1000-member crowd written as CSV, issue 19) and numpy has no vectorized float-to-text; a
library CSV writer (pyarrow's) writes shortest round-trip digits, not the 9 significant digits
of the format (docs/formats.md).  Here, per value:

1. the decimal exponent e and the 9-digit mantissa M = rint(|v| 10**(8 - e)) in float64,
   corrected by one where log10 or the rounding crosses a power of ten;
2. M's digits (nine divisions by ten), and the characters of ``%.9g`` (fixed notation for
   -4 <= e < 9, else d.dddddddde+XX; nan, inf, -inf, -0) placed by index arithmetic in a
   fixed-width byte row per value; trailing zeros (and a bare dot) are cut by writing the
   separator (or the exponent) where they begin, so each row's text is the bytes start..end
   (start: after the sign byte unless negative); the mask of those bytes is one row of a
   2 x 18 table per value, and one boolean selection of the whole block makes the text.
   Zeros (59 % of a face's values) are three byte stores each.  bench/writers.py: about 2x
   Python's %-formatting and numpy.savetxt on a session's curves.

The product |v| 10**(8 - e) carries a rounding error of about 1e-16 relative; where it lands
within 1e-6 of a half (a possible tie of the 10th digit, about 2 in a million values) or the
exponent is outside 10**-300..10**300, the value is formatted by Python's ``%.9g`` itself, so
the text is byte for byte that of ``"%.9g" % v`` (tests/test_export_curves.py checks it on
millions of random values of every magnitude).
"""
from __future__ import annotations

import threading

import numpy as np


_W = 16  # widest value: '-' + 'd.dddddddde-XXX' (16) / '-0.000ddddddddd' (15)
_P10 = np.array([float(f"1e{k}") for k in range(-330, 331)])  # 10**k correctly rounded (0 and inf at the ends)
_CHUNK = 1 << 16  # values per block: temporaries of a few MB
# _KEEP[start * (_W + 2) + end]: bytes start..end of a row (start 0 with a '-', else 1)
_KEEP = np.array([[start <= c <= end for c in range(_W + 2)] for start in (0, 1) for end in range(_W + 2)])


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
    """Values v (N,) float64 and the byte after each (N,) uint8 -> (out (N, _W + 2) bytes, code
    of the bytes to write (start * (_W + 2) + end: bytes start..end of the row, _KEEP), slow:
    values to re-format by Python) (non-finite values as 'null' when `null`, else as %g writes
    them)."""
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

    # text at bytes 1.. of each row ('-' at byte 0 when negative), trailing zeros (and a bare
    # dot) cut by ending the row early: `end` is the byte of the separator
    out = np.empty((n, _W + 2), dtype=np.uint8)
    out[:, 0] = ord("-")
    end = np.empty(n, dtype=np.intp)
    fixed = (e >= -4) & (e < 9) & ~special
    for ee in range(-4, 9):
        r = _rows(fixed & (e == ee))
        if r is None:
            continue
        d, lz = digits[r], last_nz[r]
        if ee == 8:  # ddddddddd
            out[r, 1:10] = d
            end[r] = 10
        elif ee >= 0:  # d..d.d..d
            out[r, 1:2 + ee] = d[:, :ee + 1]
            out[r, 2 + ee] = ord(".")
            out[r, 3 + ee:11] = d[:, ee + 1:]
            end[r] = np.where(lz > ee, lz + 3, 2 + ee)
        else:  # 0.00ddddddddd
            z = -ee - 1
            out[r, 1] = ord("0")
            out[r, 2] = ord(".")
            out[r, 3:3 + z] = ord("0")
            out[r, 3 + z:12 + z] = d
            end[r] = 4 + z + lz
    r = np.flatnonzero(~fixed & ~special)
    if r.size:  # d.dddddddde+XX: the exponent follows the trimmed mantissa
        d, lz, er = digits[r], last_nz[r], e[r]
        ae = np.abs(er)
        out[r, 1] = d[:, 0]
        out[r, 2] = ord(".")
        out[r, 3:11] = d[:, 1:]
        at = np.where(lz > 0, lz + 3, 2)
        three = ae >= 100
        out[r, at] = ord("e")
        out[r, at + 1] = np.where(er < 0, ord("-"), ord("+"))
        out[r, at + 2] = np.where(three, 48 + ae // 100, 48 + ae // 10 % 10)
        out[r, at + 3] = np.where(three, 48 + ae // 10 % 10, 48 + ae % 10)
        out[r, at + 4] = 48 + ae % 10  # overwritten by the separator when two digits
        end[r] = at + 4 + three
    if special.any():
        texts = ((zero, b"0"), (~finite, b"null")) if null else \
            ((zero, b"0"), (np.isnan(v), b"nan"), (np.isinf(v), b"inf"))
        for mask, text in texts:
            r = _rows(mask)
            if r is not None:
                out[r, 1:1 + len(text)] = np.frombuffer(text, dtype=np.uint8)
                end[r] = 1 + len(text)
    neg = np.signbit(v) & ~np.isnan(v)
    if null:
        neg &= finite
    out[np.arange(n), end] = seps
    return out, np.where(neg, 0, _W + 2) + end, slow


class _Scratch(threading.local):
    """Buffers reused from call to call (one set per thread): a block's fixed-width rows and
    their byte mask, and the text of a whole call.  Fresh buffers of this size are fresh pages
    (numpy's large arrays come from mmap, or from a heap that glibc trims at free): 1,400
    page faults, a quarter of the time of a 1 MB CSV (bench/writers.py, short table)."""

    rows = None
    keep = None
    text = None


_SCRATCH = _Scratch()
_TEXT_CACHED_MAX = 32 << 20  # the text buffer kept for the next call: up to 32 MB


def _block_buffers(n: int):
    s = _SCRATCH
    if s.rows is None or s.rows.shape[0] < n:
        s.rows = np.empty((max(n, _CHUNK), _W + 2), dtype=np.uint8)
        s.keep = np.empty((max(n, _CHUNK), _W + 2), dtype=bool)
    return s.rows[:n], s.keep[:n]


def _text_buffer(size: int) -> np.ndarray:
    s = _SCRATCH
    if s.text is not None and s.text.size >= size:
        return s.text
    buf = np.empty(size, dtype=np.uint8)
    if size <= _TEXT_CACHED_MAX:
        s.text = buf
    return buf


def _format_block(v: np.ndarray, seps: np.ndarray, null: bool, dest: np.ndarray) -> int:
    """Text of values v (N,) each followed by its separator byte.  The other values than zeros
    are formatted in the order of their layout (decimal exponent), so that each layout's rows
    are one slice, then put back in place as whole rows (one row scatter); zeros (often most
    of a face's curves) are three byte stores each ('-', '0', the separator) into the same
    fixed-width rows; one boolean selection of the used bytes makes the text, written at the
    start of `dest` (uint8, large enough); returns its length."""
    n = v.size
    is_zero = v == 0
    nz = np.flatnonzero(~is_zero)  # NaN != 0: formatted with the others
    with np.errstate(divide="ignore", invalid="ignore"):
        key = np.floor(np.log10(np.abs(v[nz])))
    key = np.where(np.isfinite(key), np.clip(key, -6, 9), 10).astype(np.int8)
    order = nz[np.argsort(key, kind="stable")]
    out_s, code_s, slow_s = _format_rows_bytes(v[order], seps[order], null)
    row = np.dtype((np.void, _W + 2))
    out, keep = _block_buffers(n)
    code = np.empty(n, dtype=np.intp)
    out.view(row).ravel()[order] = out_s.view(row).ravel()
    code[order] = code_s
    zi = np.flatnonzero(is_zero)
    out[zi, 0] = ord("-")
    out[zi, 1] = ord("0")
    out[zi, 2] = seps[zi]
    code[zi] = np.where(np.signbit(v[zi]), 0, _W + 2) + 2
    # the used bytes of a row depend only on (start, end): rows of a small table
    np.take(_KEEP.view(row).ravel(), code, out=keep.view(row).ravel())  # whole rows: fast copies
    start, end = np.divmod(code, _W + 2)  # start: byte 0 with a '-', else 1
    widths = end - start + 1
    size = int(widths.sum())
    np.compress(keep.ravel(), out.ravel(), out=dest[:size])
    if slow_s.any():
        slow = np.zeros(n, dtype=bool)
        slow[order[slow_s]] = True
        text = _patch_slow(dest[:size].tobytes(), v, seps, slow, widths)
        size = len(text)
        dest[:size] = np.frombuffer(text, dtype=np.uint8)
    return size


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


def format_g9(values: np.ndarray, sep: bytes = b",", row_end: bytes = b"\n", *, null: bool = False,
              prefix: bytes = b"", row_heads=None, suffix: bytes = b"") -> bytes:
    """Rows of ``%.9g`` numbers: values (F, K) -> K numbers per line joined by `sep`, each line
    ending with `row_end` (one byte each); `null`: non-finite values as JSON's null; `prefix`,
    `suffix`: bytes before and after the text, `row_heads`: F byte strings, one before each row
    (a file's header, a JSON object's keys: written with the numbers in one copy, not joined
    after)."""
    m = np.ascontiguousarray(values, dtype=np.float64)
    if m.ndim == 1:
        m = m[None, :]
    F, K = m.shape
    flat = m.ravel()
    seps = np.full(K, sep[0], dtype=np.uint8)
    seps[-1] = row_end[0]
    seps = np.tile(seps, F) if F else seps[:0]
    step = max(K, _CHUNK // max(K, 1) * K)
    # at most _W + 2 bytes a value (a re-formatted value is never longer than its row)
    text = _text_buffer(len(prefix) + flat.size * (_W + 2) + len(suffix))
    text[:len(prefix)] = np.frombuffer(prefix, dtype=np.uint8)
    at = len(prefix)
    for s in range(0, flat.size, step):
        at += _format_block(flat[s:s + step], seps[s:s + step], null, text[at:])
    if row_heads is None:
        text[at:at + len(suffix)] = np.frombuffer(suffix, dtype=np.uint8)
        return text[:at + len(suffix)].tobytes()
    if len(row_heads) != F:
        raise ValueError(f"{len(row_heads)} row heads for {F} rows")
    # rows end at their row_end byte (never in a number's text): heads go between them
    ends = (np.flatnonzero(text[len(prefix):at] == row_end[0]) + len(prefix) + 1).tolist()
    view = memoryview(text)
    parts = [view[:len(prefix)]]
    for head, start, end in zip(row_heads, [len(prefix)] + ends[:-1], ends):
        parts += (head, view[start:end])
    parts.append(suffix)
    return b"".join(parts)
