"""A speech-like test signal: syllable-like bursts of a voiced tone (for the shipped greeting WAV, the
tests and ``benchmarks/guiding.py``). Deterministic for a seed."""
from __future__ import annotations

import math
import wave
from pathlib import Path

import numpy as np


def syllables(seed: int = 7, words: int = 4, start: float = 0.25) -> list[tuple[float, float]]:
    """(start, end) [s] of each syllable: words of 1-3 syllables of 120-260 ms, 50-120 ms apart within
    a word, 220-400 ms between words."""
    rng = np.random.default_rng(seed)
    out = []
    t = start
    for _ in range(words):
        for _s in range(int(rng.integers(1, 4))):
            length = float(rng.uniform(0.12, 0.26))
            out.append((t, t + length))
            t += length + float(rng.uniform(0.05, 0.12))
        t += float(rng.uniform(0.22, 0.40))
    return out


def voice(bursts: list[tuple[float, float]], rate: int = 8000, tail: float = 0.3, seed: int = 7) -> np.ndarray:
    """Samples in [-1, 1]: each burst a 110-170 Hz voiced tone with 4 harmonics and a little breath
    noise, its loudness rising in 25 ms and falling over its last third."""
    rng = np.random.default_rng(seed + 1)
    n = int((bursts[-1][1] + tail) * rate)
    t = np.arange(n) / rate
    out = np.zeros(n)
    for a, b in bursts:
        i, j = int(a * rate), min(int(b * rate), n)
        tt = t[i:j] - a
        f0 = float(rng.uniform(110, 170)) * (1 + 0.05 * np.sin(2 * math.pi * 3 * tt))
        phase = 2 * math.pi * np.cumsum(f0) / rate
        tone = sum(np.sin(k * phase) / k for k in range(1, 5))
        length = b - a
        env = np.minimum(tt / 0.025, 1.0) * np.clip((length - tt) / (length / 3), 0.0, 1.0)
        loud = float(rng.uniform(0.5, 0.9))
        out[i:j] += loud * env * (0.8 * tone / 2.1 + 0.05 * rng.standard_normal(j - i))
    return np.clip(out, -1.0, 1.0)


def write_wav(path: str | Path, samples: np.ndarray, rate: int = 8000) -> None:
    """Write 16-bit mono PCM."""
    with wave.open(str(path), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(np.round(np.clip(samples, -1, 1) * 32767).astype("<i2").tobytes())
