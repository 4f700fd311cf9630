"""Idle signal shapes: a blink, a breath and band-limited gradient noise (seeded).

The random event times of blinks and saccades are drawn by the tracks (``puppet.motion.guided``) from a
``numpy.random.Generator`` seeded by the track's ``seed``: the same seed gives the same motion.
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
