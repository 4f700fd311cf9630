"""Voice audio -> a jaw envelope: WAV reading (standard library ``wave``), RMS or onset-aware envelope
follower with attack/release, and the follower's own delay (for the look-ahead).

The envelope is computed once, at load, on a fixed hop (``HOP`` s) and sampled by interpolation.
"""
from __future__ import annotations

import math
import wave
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HOP = 0.005          # [s] envelope resolution
WINDOW = 0.02        # [s] RMS window
FOLLOWERS = ("rms", "onset")


class AudioError(ValueError):
    """A WAV file that cannot be read (the caller turns it into a ScriptError naming the key)."""


@dataclass(frozen=True)
class Audio:
    """Mono samples in [-1, 1] at ``rate`` [Hz]."""

    samples: np.ndarray
    rate: int

    @property
    def duration(self) -> float:
        """Length [s]."""
        return len(self.samples) / self.rate


def read_wav(path: str | Path) -> Audio:
    """Read a PCM WAV (8/16/24/32-bit integer, any channel count; channels averaged to mono)."""
    try:
        with wave.open(str(path), "rb") as w:
            channels, width, rate, n = w.getnchannels(), w.getsampwidth(), w.getframerate(), w.getnframes()
            raw = w.readframes(n)
    except (wave.Error, EOFError) as exc:
        raise AudioError(f"not a PCM WAV file ({exc}); other formats: convert to WAV (e.g. ffmpeg -i in.mp3 "
                         "out.wav)") from None
    except OSError as exc:
        raise AudioError(f"cannot read it: {exc.strerror or exc}") from None
    if width == 1:
        data = (np.frombuffer(raw, dtype=np.uint8).astype(float) - 128.0) / 128.0
    elif width == 2:
        data = np.frombuffer(raw, dtype="<i2").astype(float) / 32768.0
    elif width == 3:
        b = np.frombuffer(raw, dtype=np.uint8).reshape(-1, 3).astype(np.int32)
        v = b[:, 0] | (b[:, 1] << 8) | (b[:, 2] << 16)
        data = np.where(v >= 1 << 23, v - (1 << 24), v).astype(float) / float(1 << 23)
    elif width == 4:
        data = np.frombuffer(raw, dtype="<i4").astype(float) / float(1 << 31)
    else:  # pragma: no cover - wave refuses other widths
        raise AudioError(f"unsupported sample width {width} bytes")
    if len(data) == 0:
        raise AudioError("the file has no samples")
    data = data[: len(data) - len(data) % channels].reshape(-1, channels).mean(axis=1)
    return Audio(data, rate)


def read_audio(path: str | Path) -> Audio:
    """A ``.wav`` through ``read_wav`` (standard library); any other format (FLAC, OGG, ...) through
    soundfile (libsndfile), the ``audio`` extra."""
    if Path(path).suffix.lower() == ".wav":
        return read_wav(path)
    try:
        import soundfile  # type: ignore[import-not-found,import-untyped,unused-ignore]
    except (ImportError, OSError):
        raise AudioError("only WAV is read without extras: pip install 'puppet[audio]' for other formats "
                         "(or convert it to WAV)") from None
    try:
        data, rate = soundfile.read(str(path), dtype="float64", always_2d=True)
    except Exception as exc:                                # soundfile raises its own LibsndfileError
        raise AudioError(f"cannot decode it: {exc}") from None
    if len(data) == 0:
        raise AudioError("the file has no samples")
    return Audio(np.asarray(data).mean(axis=1), int(rate))


def rms_envelope(audio: Audio, hop: float = HOP, window: float = WINDOW) -> np.ndarray:
    """Centred RMS over ``window`` [s] every ``hop`` [s] (value k at time k*hop): the loudness heard."""
    x2 = np.concatenate([[0.0], np.cumsum(audio.samples ** 2)])
    n = len(audio.samples)
    centres = (np.arange(int(math.ceil(audio.duration / hop)) + 1) * hop * audio.rate).astype(int)
    half = max(int(window * audio.rate / 2), 1)
    a = np.clip(centres - half, 0, n)
    b = np.clip(centres + half, 0, n)
    return np.sqrt((x2[b] - x2[a]) / np.maximum(b - a, 1))


def follow(env: np.ndarray, attack: float, release: float, hop: float = HOP) -> np.ndarray:
    """One-pole envelope follower: rises with time constant ``attack`` [s], falls with ``release`` [s]."""
    ka = 1.0 - math.exp(-hop / attack) if attack > 0 else 1.0
    kr = 1.0 - math.exp(-hop / release) if release > 0 else 1.0
    out = np.empty_like(env)
    y = 0.0
    for i, x in enumerate(env):
        y += (x - y) * (ka if x > y else kr)
        out[i] = y
    return out


def onset_boost(env: np.ndarray, hop: float = HOP, strength: float = 0.05) -> np.ndarray:
    """``env`` plus its rises (``strength`` [s] x the positive slope): syllable onsets open the jaw
    sooner and wider, steady vowels do not."""
    rise = np.maximum(np.diff(env, prepend=env[:1]), 0.0) / hop
    return env + strength * rise


def delay(reference: np.ndarray, signal: np.ndarray, hop: float = HOP, longest: float = 0.3) -> float:
    """How much ``signal`` lags ``reference`` [s]: the peak of their cross-correlation (means removed)
    within ``longest`` [s]."""
    a = reference - reference.mean()
    b = signal - signal.mean()
    n = min(int(longest / hop), len(a) - 1)
    best, lag = -math.inf, 0
    for k in range(-n, n + 1):
        c = float(np.dot(a[max(0, -k): len(a) - max(0, k)], b[max(0, k): len(b) - max(0, -k)]))
        if c > best:
            best, lag = c, k
    return lag * hop


@dataclass(frozen=True)
class JawEnvelope:
    """A voice's jaw envelope: ``level`` in [0, 1] every ``hop`` [s], from 0 s; ``lag`` [s] is the
    follower's own delay behind the loudness (``rms_envelope``), measured by cross-correlation."""

    level: np.ndarray
    loudness: np.ndarray
    hop: float
    lag: float

    def __call__(self, t: float) -> float:
        """Level at ``t`` [s] (0 outside the audio)."""
        x = t / self.hop
        if x <= 0 or x >= len(self.level) - 1:
            return 0.0
        i = int(x)
        u = x - i
        return float(self.level[i] * (1 - u) + self.level[i + 1] * u)


def jaw_envelope(audio: Audio, attack: float, release: float, follower: str = "rms", gain: float = 1.0,
                 threshold: float = 0.0) -> JawEnvelope:
    """The jaw level of ``audio``: RMS loudness, normalised by its 98th percentile (so one loud peak does
    not shrink everything), optionally onset-boosted, through the attack/release follower, times
    ``gain``, minus ``threshold`` (a noise gate, in normalised units), clipped to [0, 1]."""
    loud = rms_envelope(audio)
    ref = float(np.percentile(loud, 98))
    loud = loud / ref if ref > 0 else loud
    x = onset_boost(loud) if follower == "onset" else loud
    y = follow(x, attack, release)
    level = np.clip(gain * (y - threshold) / max(1.0 - threshold, 1e-6), 0.0, 1.0)
    return JawEnvelope(level, loud, HOP, max(delay(loud, level), 0.0))
