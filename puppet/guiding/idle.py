"""Seeded idle signals: blink envelopes, saccade schedules, breathing and band-limited gradient noise.

Every signal is a pure function of time built from a ``numpy.random.Generator`` seeded by the track's
``seed``: the same seed gives the same motion, run after run.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def _min_jerk(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


@dataclass(frozen=True)
class BlinkShape:
    """One blink: close in ``close`` [s] (fast), stay shut ``hold`` [s], open in ``open`` [s] (slower);
    both moves min-jerk (zero speed and acceleration at their ends)."""

    close: float
    hold: float
    open: float

    @property
    def length(self) -> float:
        """Duration of one blink [s]."""
        return self.close + self.hold + self.open

    def __call__(self, t: float) -> float:
        """How shut the lids are at ``t`` [s] after the blink starts: 0 open .. 1 shut."""
        if t <= 0 or t >= self.length:
            return 0.0
        if t < self.close:
            return _min_jerk(t / self.close)
        if t < self.close + self.hold:
            return 1.0
        u = (t - self.close - self.hold) / self.open
        return 1.0 - _min_jerk(u)                          # opening eased, slower


def schedule(rng: np.random.Generator, interval: tuple[float, float], duration: float,
             first: float | None = None) -> np.ndarray:
    """Event start times [s] in [0, duration): gaps drawn uniformly from ``interval`` [s] (the first
    event after a gap too, unless ``first`` [s] is given)."""
    lo, hi = interval
    out = []
    t = float(rng.uniform(lo, hi)) if first is None else float(first)
    while t < duration:
        out.append(t)
        t += float(rng.uniform(lo, hi))
    return np.array(out)


class BlinkSignal:
    """Blinks at random intervals: ``closed(t)`` in [0, 1] (1 = lids shut)."""

    def __init__(self, seed: int, interval: tuple[float, float], shape: BlinkShape, duration: float) -> None:
        self.shape = shape
        rng = np.random.default_rng(seed)
        self.starts = schedule(rng, (max(interval[0], shape.length), max(interval[1], shape.length)), duration)

    def __call__(self, t: float) -> float:
        k = int(np.searchsorted(self.starts, t, side="right")) - 1
        return self.shape(t - self.starts[k]) if k >= 0 else 0.0


class SaccadeSignal:
    """Small random gaze shifts: at random times the offset jumps (a fast min-jerk move of ``move`` [s])
    to a new random point within ``amplitude`` (a disc: yaw, pitch [rad]) and holds there."""

    def __init__(self, seed: int, interval: tuple[float, float], amplitude: float, move: float,
                 duration: float) -> None:
        rng = np.random.default_rng(seed)
        self.starts = schedule(rng, interval, duration)
        r = amplitude * np.sqrt(rng.uniform(0.0, 1.0, len(self.starts)))
        a = rng.uniform(0.0, 2 * math.pi, len(self.starts))
        self.points = np.column_stack([r * np.cos(a), r * np.sin(a)])
        self.move = move

    def __call__(self, t: float) -> tuple[float, float]:
        """(pan, tilt) offset [rad] at ``t`` [s]."""
        k = int(np.searchsorted(self.starts, t, side="right")) - 1
        if k < 0:
            return 0.0, 0.0
        prev = self.points[k - 1] if k > 0 else np.zeros(2)
        u = _min_jerk((t - self.starts[k]) / self.move) if self.move > 0 else 1.0
        p = prev + (self.points[k] - prev) * u
        return float(p[0]), float(p[1])


def breath(phase: float, inhale: float = 0.4) -> float:
    """Breathing shape at ``phase`` in [0, 1): 0 empty .. 1 full; inhale the first ``inhale`` of the
    cycle (eased up), exhale the rest (eased down): smooth (C1) around the whole cycle."""
    phase = phase % 1.0
    if phase < inhale:
        return 0.5 - 0.5 * math.cos(math.pi * phase / inhale)
    return 0.5 + 0.5 * math.cos(math.pi * (phase - inhale) / (1.0 - inhale))


class GradientNoise:
    """Band-limited 1-D gradient (Perlin) noise, seeded: ``noise(t)`` in [-1, 1].

    ``frequency`` [Hz] is the lattice rate of the first octave; ``octaves`` add layers at twice the
    frequency and ``persistence`` times the amplitude each. The raw value of one octave lies in
    [-0.5, 0.5] (gradients in [-1, 1], quintic fade), so the sum is scaled by 2 / (sum of amplitudes):
    the result never leaves [-1, 1].
    """

    def __init__(self, seed: int, frequency: float, octaves: int = 1, persistence: float = 0.5,
                 period: int = 4096) -> None:
        rng = np.random.default_rng(seed)
        self.grads = rng.uniform(-1.0, 1.0, (octaves, period))
        self.shift = rng.uniform(0.0, period / 2, octaves)
        self.frequency, self.octaves, self.persistence = frequency, octaves, persistence
        self.period = period
        self.scale = 2.0 / sum(persistence ** k for k in range(octaves))

    def __call__(self, t: float) -> float:
        total = 0.0
        f, amp = self.frequency, 1.0
        for k in range(self.octaves):
            x = t * f + self.shift[k]
            i = math.floor(x)
            u = x - i
            g0 = self.grads[k, i % self.period]
            g1 = self.grads[k, (i + 1) % self.period]
            fade = u * u * u * (u * (u * 6 - 15) + 10)
            total += amp * (g0 * u + (g1 * (u - 1) - g0 * u) * fade)
            f *= 2.0
            amp *= self.persistence
        return max(-1.0, min(1.0, total * self.scale))
