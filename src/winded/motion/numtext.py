"""Bulk reader of whitespace-separated decimal numbers (the BVH motion block).

Written by hand because the library readers cost more than the work or do not give `float()`'s
values: `np.loadtxt` (numpy's C reader, the previous choice) spent 109 of the 127 ms of parsing
001_01 tokenizing and calling strtod per value (issue 22); `np.fromstring(sep=" ")` and
`float()` over `bytes.split()` are no faster; pyarrow's CSV reader needs a single delimiter byte
(BVH rows may be separated by runs of spaces and tabs) and costs about 0.1 s to import.

The block is read in pieces of about `_CHUNK_BYTES` (whole lines), each in a few numpy passes:

1. per byte: token bytes (> 32), digit values ('0'..'9' -> 0..9, every other byte -> 0), dots;
2. token starts and ends where token and separator bytes meet; tokens per line;
3. for each token the 8 or 16 bytes that end where it ends, as one or two little-endian uint64
   words (one gather per word), the bytes before the token masked off.  Eight digit bytes
   become their 8-digit integer in three multiply-shift steps (SWAR, as in simdjson); the dot's
   position comes from the word of dot bytes.  The token's digits form an integer M and k digits
   follow the dot; the value is M / 10**k.  For M < 2**53 and k <= 15 both operands are exact
   doubles and IEEE division rounds correctly, so the quotient is the correctly rounded value
   of the decimal, which is what `float()` returns (Clinger's fast path); the sign is applied
   after, as `float("-0")` is -0.0;
4. every other token (exponents, more than 15 digits, nan, inf, a sign inside a token) through
   numpy's string-to-float cast, the same correctly rounded conversion as `float()`.

Anything else (a byte that cannot be part of a number, a row with the wrong number of values,
too few or too many rows) returns None: the caller re-reads the block with its line-by-line
diagnosis, so error messages and line numbers are the diagnosis code's.

Memory: the result, plus temporaries of about 40 bytes per byte of one piece (about 2.6 MB for
64 KiB pieces) whatever the file's size (tests/test_numtext.py measures the peak).
"""
from __future__ import annotations

import numpy as np

_CHUNK_BYTES = 1 << 16  # 64 KiB pieces: temporaries stay small (and in cache); fewer, larger
                        # pieces save little (bench/mechanics.py: 64 vs 128 KiB within noise)

_P10 = 10.0 ** np.arange(17)
_EXACT = np.uint64(1 << 53)  # mantissas below this are exact doubles
# _KEEP[k]: a uint64 with its k lowest bytes cleared (bytes before the token)
_KEEP = np.array([(~((1 << (8 * k)) - 1)) & 0xFFFFFFFFFFFFFFFF for k in range(9)], dtype=np.uint64)
_U = np.uint64
_M8, _M16, _M32 = _U(0x00FF00FF00FF00FF), _U(0x0000FFFF0000FFFF), _U(0x00000000FFFFFFFF)
# bytes that may appear in a number read by the slow path (exponent, nan, inf, infinity)
_SLOW_OK = np.zeros(256, dtype=bool)
for _c in b"0123456789.+-eEnNaAiIfFtTyY":
    _SLOW_OK[_c] = True
del _c


def _eight_digits(w: np.ndarray) -> np.ndarray:
    """uint64 words of 8 digit bytes (values 0-9, first digit in the lowest byte) -> their 8-digit
    integers."""
    w = (w * _U(10) + (w >> _U(8))) & _M8
    w = (w * _U(100) + (w >> _U(16))) & _M16
    return (w * _U(10000) + (w >> _U(32))) & _M32


def _window_words(buf: np.ndarray, ends: np.ndarray, n_words: int, skip: np.ndarray) -> list[np.ndarray]:
    """For each token, the n_words x 8 bytes of `buf` ending at its end, as uint64 words (word 0
    the most significant, i.e. the lowest address), with the `skip` bytes before the token zeroed.
    `buf` holds 8 * n_words zero bytes before the chunk, so indexes into it are `ends` as is."""
    words = np.ndarray(shape=(buf.size - 7,), dtype="<u8", buffer=buf, strides=(1,))  # unaligned, little-endian on any host
    out = []
    for i in range(n_words):
        w = words[ends + 8 * i]
        k = np.clip(skip - 8 * i, 0, 8)
        out.append(w & np.take(_KEEP, k))  # take: cheaper than an index for a small table
    return out


# _LOW[i][c]: the bytes of word i at window positions <= c (c = the dot's column; 16: no dot)
_LOW = np.zeros((2, 17), dtype=np.uint64)
for _c in range(16):
    for _i in range(2):
        _n = min(max(_c + 1 - 8 * _i, 0), 8)  # bytes of word _i at positions <= _c
        _LOW[_i, _c] = (1 << (8 * _n)) - 1 if _n < 8 else 0xFFFFFFFFFFFFFFFF
del _c, _i, _n
_LOW_NIBBLES, _DOT_BITS = _U(0x0F0F0F0F0F0F0F0F), _U(0x1010101010101010)


def _chunk_values(b: np.ndarray):
    """Values and per-line token counts of one piece of whole lines (`b`, uint8).

    returns (values [shape=(T,)], counts [shape=(L,)]) for T tokens on L lines (a last line
    without a newline counts too), or None when a token is not a number.
    """
    n = b.size
    tok = np.empty(n + 2, dtype=bool)
    tok[0] = tok[-1] = False
    np.greater(b, 32, out=tok[1:-1])
    edges = np.flatnonzero(tok[1:] != tok[:-1])
    starts, ends = edges[0::2], edges[1::2]
    n_tok = starts.size
    newline = b == 10
    counts = np.diff(np.searchsorted(starts, np.flatnonzero(newline)), prepend=0, append=n_tok)
    if n_tok == 0:
        return np.zeros(0), counts
    # separators: only space, tab, CR, LF (one pass when there are no control bytes but LF)
    control = np.count_nonzero(b < 32)
    if control != counts.size - 1 and control != np.count_nonzero(newline) + np.count_nonzero(b == 9) \
            + np.count_nonzero(b == 13):
        return None  # a control byte other than tab, CR, LF
    lens = ends - starts
    n_words = 1 if lens.max() <= 8 else 2
    width = 8 * n_words
    skip = width - lens  # bytes before the token in its window (< 0: longer than the window)

    # one byte per byte of the piece: the digit's value in the low nibble, 16 for a dot
    digit = b - np.uint8(48)
    isdigit = digit < 10
    isdot = b == 46
    pad = np.empty(n + width, dtype=np.uint8)  # `width` zero bytes, then the piece
    pad[:width] = 0
    np.multiply(digit, isdigit, out=pad[width:])
    pad[width:] += isdot.view(np.uint8) * np.uint8(16)
    words = _window_words(pad, ends, n_words, skip)
    dots = [(w & _DOT_BITS) >> _U(4) for w in words]  # 1 in the dot's byte
    digits = [w & _LOW_NIBBLES for w in words]

    # dots: count, and the column of the dot (0 = first byte of the window) when there is one:
    # a word 1 << 8c has 8c one bits below its bit
    ndot = np.bitwise_count(dots[0]).astype(np.int64)
    col = np.bitwise_count(dots[0] - _U(1)).astype(np.int64) >> 3  # 8 when the word has none
    if n_words == 2:
        n1 = np.bitwise_count(dots[1]).astype(np.int64)
        col = np.where(n1 > 0, 8 + (np.bitwise_count(dots[1] - _U(1)).astype(np.int64) >> 3), col)
        ndot += n1
    one_dot = ndot == 1
    col = np.where(one_dot, col, 16)
    after = np.where(one_dot, width - 1 - col, 0)  # digits after the dot
    # drop the dot's byte: the bytes before it move one place on (towards the token's end)
    d0 = digits[0]
    low = np.take(_LOW[0], col)
    if n_words == 2:
        d1 = digits[1]
        low1 = np.take(_LOW[1], col)
        digits[1] = ((d1 << _U(8)) | (d0 >> _U(56))) & low1 | d1 & ~low1
    digits[0] = (d0 << _U(8)) & low | d0 & ~low
    mant = _eight_digits(digits[0])
    if n_words == 2:
        mant = mant * _U(100_000_000) + _eight_digits(digits[1])
    values = mant.astype(np.float64) / np.take(_P10, after)

    first = np.take(b, starts)
    minus = first == 45
    signed = minus | (first == 43)
    values *= np.where(minus, -1.0, 1.0)  # 0 * -1 is -0.0, as float("-0"); a where= loop costs 10x more
    fast = (skip >= 0) & (ndot <= 1) & (lens - ndot - signed >= 1) & (mant < _EXACT)

    other = ~(isdigit | isdot | ~tok[1:-1])  # signs, letters, anything else in a token
    n_other = np.count_nonzero(other)
    if n_other != np.count_nonzero(signed):  # not only leading signs: read those tokens slowly
        per_tok = np.add.reduceat(other.astype(np.int64), starts) - signed
        fast &= per_tok == 0
    slow = np.flatnonzero(~fast)
    if slow.size:
        data = b.tobytes()
        texts = [data[i:j] for i, j in zip(starts[slow].tolist(), ends[slow].tolist())]
        if not _SLOW_OK[np.frombuffer(b"".join(texts), dtype=np.uint8)].all():
            return None
        try:
            values[slow] = np.array(texts).astype(np.float64)
        except ValueError:
            return None
    return values, counts


def read_rows(data: bytes, start: int, n_rows: int, n_cols: int):
    """The numbers of `data[start:]` as an (n_rows, n_cols) float64 array, or None unless they are
    exactly n_rows non-blank lines of n_cols numbers each (blank lines are skipped).  `data` is
    not copied: pieces are views of it."""
    out = np.empty(n_rows * n_cols, dtype=np.float64)
    buf = np.frombuffer(data, dtype=np.uint8)
    size = buf.size
    filled = rows = 0
    pos = start
    while pos < size:
        stop = min(pos + _CHUNK_BYTES, size)
        if stop < size:
            nl = data.find(b"\n", stop - 1)
            stop = size if nl < 0 else nl + 1
        got = _chunk_values(buf[pos:stop])
        pos = stop
        if got is None:
            return None
        values, counts = got
        nonempty = counts[counts != 0]
        rows += nonempty.size
        if rows > n_rows or np.any(nonempty != n_cols):
            return None
        out[filled:filled + values.size] = values
        filled += values.size
    if rows != n_rows:
        return None
    return out.reshape(n_rows, n_cols)
