"""The bulk number reader of the BVH motion block: float()'s values bit for bit, None for
anything that is not rows of numbers, bounded memory."""
from __future__ import annotations

import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from winded.motion import numtext
from winded.motion.numtext import read_rows

MOCAP = Path(__file__).resolve().parents[2] / "shared" / "data" / "mocap"
CLIPS = sorted(MOCAP.glob("*/*.bvh"))


def _reference(text: bytes) -> np.ndarray:
    """float() of every whitespace-separated token (the definition of the values)."""
    return np.array([float(t) for t in text.split()], dtype=np.float64)


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and np.array_equal(a.view(np.int64), b.view(np.int64))


def _random_tokens(rng, n: int) -> list[bytes]:
    """Numbers as exporters write them: fixed decimals, %g, exponents, signs, long digit strings."""
    x = rng.standard_normal(n) * 10.0 ** rng.integers(-8, 6, n)
    kinds = rng.integers(0, 9, n)
    out = []
    for v, k, d in zip(x, kinds, rng.integers(0, 17, n)):
        if k == 0:
            s = f"{v:.{d}f}"
        elif k == 1:
            s = f"{v:g}"
        elif k == 2:
            s = f"{v:.{d}e}"
        elif k == 3:
            s = repr(float(v))
        elif k == 4:
            s = f"{v:+.{min(d, 6)}f}"
        elif k == 5:
            s = f"{abs(v):.{d}f}".lstrip("0") or "0"  # '.5'
        elif k == 6:
            s = f"{round(v)}."  # '5.'
        elif k == 7:
            s = rng.choice(["0", "-0", "-0.000000", "+0", "00012.5000", "-.25", "123456789012345",
                            "1234567890123456", "0.1234567890123456789", "9007199254740993", "nan", "-inf"])
        else:
            s = f"{v:.{d}E}"
        out.append(s.encode())
    return out


@pytest.mark.parametrize("seed", range(4))
def test_random_numbers_equal_float_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    rows, cols = 700, 37
    toks = _random_tokens(rng, rows * cols)
    seps = [b" ", b"  ", b"\t", b" \t "]
    lines = []
    for r in range(rows):
        cells = toks[r * cols:(r + 1) * cols]
        sep = seps[r % len(seps)]
        lines.append(sep.join(cells) + (b" \r" if r % 3 == 0 else b""))
        if r % 50 == 7:
            lines.append(b"   ")  # blank lines are skipped
    text = b"\n".join(lines) + b"\n"
    got = read_rows(text, 0, rows, cols)
    want = _reference(text).reshape(rows, cols)
    assert got is not None
    assert _same_bits(got, want)


def test_pieces_split_at_line_ends(monkeypatch):
    """Pieces of a few hundred bytes: every row crosses or touches a piece boundary somewhere."""
    monkeypatch.setattr(numtext, "_CHUNK_BYTES", 300)
    rng = np.random.default_rng(9)
    toks = _random_tokens(rng, 400 * 13)
    text = b"\n".join(b" ".join(toks[r * 13:(r + 1) * 13]) for r in range(400))  # no final newline
    got = read_rows(text, 0, 400, 13)
    assert got is not None and _same_bits(got, _reference(text).reshape(400, 13))


def test_offset_into_the_data():
    text = b"HEADER 1 2 3\nFrames: 2\n1.5 -2\n3 4e2\n"
    start = text.index(b"1.5")
    assert _same_bits(read_rows(text, start, 2, 2), np.array([[1.5, -2.0], [3.0, 400.0]]))


@pytest.mark.parametrize("text", [
    b"1 2 3\n4 5\n",          # short row
    b"1 2 3\n4 5 6 7\n",      # long row
    b"1 2 3\n",               # too few rows
    b"1 2 3\n4 5 6\n7 8 9\n",  # too many rows
    b"1 2 3\n4 abc 6\n",      # not a number
    b"1 2 3\n4 1-2 6\n",      # sign inside a token
    b"1 2 3\n4 1.2.3 6\n",    # two dots
    b"1 2 3\n4 - 6\n",        # a sign alone
    b"1 2 3\n4 . 6\n",        # a dot alone
    b"1 2 3\n4 1_0 6\n",      # float() would take it; a BVH reader should not
    b"1 2 3\n4 5\x006\n",     # a control byte
    b"1 2 3\n4 5 0x10\n",     # hex
])
def test_not_rows_of_numbers_gives_none(text):
    assert read_rows(text, 0, 2, 3) is None


@pytest.mark.parametrize("clip", CLIPS, ids=lambda p: p.name)
def test_shared_clips_equal_float_bit_for_bit(clip):
    data = clip.read_bytes()
    start = data.index(b"\n", data.index(b"Frame Time")) + 1
    want = _reference(data[start:])
    n_rows = sum(1 for line in data[start:].splitlines() if line.strip())
    got = read_rows(data, start, n_rows, want.size // n_rows)
    assert got is not None and _same_bits(got.ravel(), want)


@pytest.mark.parametrize("name", ["cmu_iclone/001_01.bvh", "cmu_mb/13_29.bvh"])
def test_memory_at_most_twice_the_file(name):
    """Peak allocation while parsing (the result included) stays below twice the file's size."""
    clip = MOCAP / name
    data = clip.read_bytes()
    start = data.index(b"\n", data.index(b"Frame Time")) + 1
    n_rows = sum(1 for line in data[start:].splitlines() if line.strip())
    n_cols = len(data[start:data.index(b"\n", start)].split())
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        got = read_rows(data, start, n_rows, n_cols)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert got is not None
    assert peak <= 2 * len(data), f"peak {peak / 1e6:.2f} MB for a {len(data) / 1e6:.2f} MB file"
