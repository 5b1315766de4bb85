"""Audio for layering: a WAV read with the standard library (`wave`, PCM 8/16/24/32-bit, any
channel count; channels averaged), so a performance's silences can come from its sound."""
from __future__ import annotations

import wave
from pathlib import Path

import numpy as np

from winded.errors import InputError

MAX_AUDIO_S = 3 * 3600


def read_wav(path) -> tuple[np.ndarray, int]:
    """(samples (N,) float -1..1, sample rate Hz); InputError names the file."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such audio file; expected a WAV")
    try:
        with wave.open(str(path), "rb") as w:
            ch, width, sr, n = w.getnchannels(), w.getsampwidth(), w.getframerate(), w.getnframes()
            if not 1000 <= sr <= 384000 or n > MAX_AUDIO_S * sr:
                raise InputError(f"{path}: {sr} Hz x {n} frames is not an audio track winded reads "
                                 f"(1-384 kHz, at most {MAX_AUDIO_S // 3600} h)")
            raw = w.readframes(n)
    except (wave.Error, EOFError) as e:
        raise InputError(f"{path}: not a PCM WAV file ({e})") from None
    if width == 3:
        b = np.frombuffer(raw, np.uint8).reshape(-1, 3)
        x = (b[:, 0].astype(np.int32) | (b[:, 1].astype(np.int32) << 8) | (b[:, 2].astype(np.int32) << 16))
        x = np.where(x >= 1 << 23, x - (1 << 24), x) / float(1 << 23)
    elif width in (1, 2, 4):
        dtype = {1: np.uint8, 2: "<i2", 4: "<i4"}[width]
        x = np.frombuffer(raw, dtype).astype(float)
        x = (x - 128.0) / 128.0 if width == 1 else x / float(1 << (8 * width - 1))
    else:
        raise InputError(f"{path}: {8 * width}-bit samples; expected 8, 16, 24 or 32-bit PCM")
    usable = (x.size // ch) * ch
    return x[:usable].reshape(-1, ch).mean(axis=1), sr
