"""Idle tracks: blink, saccades, breathe and noise statistics over a long run match their configured
ranges; the same seed gives the same motion, another seed another; layered with mode add."""
from __future__ import annotations

import math

import numpy as np
import pytest

from puppet.guiding.idle import GradientNoise, breath
from puppet.motion import compile_script, load_script, Player


def _frames(write_script, head, tracks: str, duration: float, rate: int = 50):
    text = f"rig: {{rigs}}/animatronic_head.yaml\nrate: {rate}\nduration: {duration}\ntracks:\n{tracks}"
    tl = compile_script(load_script(write_script(text)), head)
    frames = Player(tl, head.skeleton, head.rest()).frames()
    return tl, np.array([f.t for f in frames]), np.array([f.q for f in frames])


def _events(mask: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Start times of the runs where ``mask`` is true."""
    rising = np.flatnonzero(mask[1:] & ~mask[:-1]) + 1
    return t[rising]


def test_blinks_come_at_intervals_within_the_range_and_close_faster_than_they_open(head, write_script) -> None:
    tl, t, q = _frames(write_script, head, "  - {name: b, blink: {interval: [2, 5], seed: 11}}\n", 600, rate=100)
    up = head.skeleton.index("upper_lid")
    rest, closed = head.rest()[up], math.radians(15)
    shut = (q[:, up] - rest) / (closed - rest)
    starts = _events(shut > 0.01, t)
    gaps = np.diff(starts)
    assert 600 / 5 * 0.85 < len(starts) < 600 / 2 * 1.1
    assert gaps.min() >= 2.0 - 0.02 and gaps.max() <= 5.0 + 0.02
    assert abs(gaps.mean() - 3.5) < 0.3                      # uniform in [2, 5]
    assert shut.max() == pytest.approx(1.0, abs=1e-6) and shut.min() >= -1e-9   # lids shut fully, never past
    # one blink: the closing part (first crossing of 0.5 -> shut) is shorter than the opening part
    k = int(np.searchsorted(t, starts[0]))
    b = shut[k:k + 100]
    close = np.argmax(b >= 1 - 1e-9)
    reopen = close + np.argmax(b[close:] < 0.01)
    assert 0 < close < reopen - close


def test_same_seed_same_motion_other_seed_other_motion(head, write_script) -> None:
    tracks = ("  - {name: b, blink: {interval: [1, 3], seed: SEED}}\n"
              "  - {name: s, saccades: {interval: [0.5, 1.5], amplitude: 3, seed: SEED}}\n"
              "  - {name: n, noise: {joints: {neck.pan: 3, neck.tilt: 2}, frequency: 0.5, seed: SEED}}\n")
    _, _, a = _frames(write_script, head, tracks.replace("SEED", "4"), 20)
    _, _, b = _frames(write_script, head, tracks.replace("SEED", "4"), 20)
    _, _, c = _frames(write_script, head, tracks.replace("SEED", "5"), 20)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def test_saccade_shifts_stay_within_their_amplitude_and_intervals(head, write_script) -> None:
    tl, t, q = _frames(write_script, head, "  - {name: s, saccades: {interval: [0.4, 1.2], amplitude: 3, "
                                           "seed: 2}}\n", 300)
    sk = head.skeleton
    off = np.degrees(q[:, [sk.index("eyes.pan"), sk.index("eyes.tilt")]])
    assert np.hypot(off[:, 0], off[:, 1]).max() <= 3.0 + 1e-9
    sig = tl.tracks[0].signal
    gaps = np.diff(sig.events.starts)
    assert gaps.min() >= 0.4 and gaps.max() <= 1.2
    assert len(sig.events.starts) > 300 / 1.2
    # the shift radius is uniform over the disc: its median is amplitude / sqrt(2)
    r = [np.hypot(*sig.point(k)) for k in range(len(sig.events.starts))]
    assert np.median(np.degrees(r)) == pytest.approx(3 / math.sqrt(2), rel=0.12)
    # each shift is fast but within the eye servo's speed
    v = np.abs(np.diff(off[:, 0])) * 50
    assert v.max() <= head.safety.max_velocity["eyes.pan"] * 180 / math.pi


def test_noise_stays_within_its_amplitude_and_band(head, write_script) -> None:
    tl, t, q = _frames(write_script, head, "  - {name: n, noise: {joints: {neck.pan: 4}, frequency: 0.5, "
                                           "octaves: 2, seed: 9, fade: 0}}\n", 400)
    x = np.degrees(q[:, head.skeleton.index("neck.pan")])
    assert np.abs(x).max() <= 4.0 + 1e-9
    assert 0.5 < x.std() < 2.0                        # it moves (gradient noise: std ~ a third of the peak)
    assert abs(x.mean()) < 0.4
    spec = np.abs(np.fft.rfft(x - x.mean())) ** 2
    f = np.fft.rfftfreq(len(x), 1 / 50)
    assert spec[f > 4 * 0.5 * 2].sum() < 0.02 * spec.sum()     # band-limited: little above 2 octaves up


def test_gradient_noise_is_bounded_and_continuous() -> None:
    n = GradientNoise(3, 1.0, octaves=3)
    t = np.linspace(0, 200, 200_001)
    v = np.array([n(x) for x in t[::10]])
    assert np.abs(v).max() <= 1.0 and v.std() > 0.1
    assert np.abs(np.diff(v)).max() < 0.1


def test_breathe_goes_from_empty_to_full_once_a_period(head, write_script) -> None:
    assert breath(0.0) == pytest.approx(0.0) and breath(0.4) == pytest.approx(1.0)
    _, t, q = _frames(write_script, head, "  - {name: b, breathe: {period: 4, joints: {neck.tilt: 2}}}\n", 40)
    x = np.degrees(q[:, head.skeleton.index("neck.tilt")])
    assert x.min() == pytest.approx(0.0, abs=1e-6) and x.max() == pytest.approx(2.0, abs=0.01)
    peaks = _events(x > 1.99, t)
    assert np.allclose(np.diff(peaks), 4.0, atol=0.03)


def test_idle_layers_add_on_top_of_a_set_track(head, write_script) -> None:
    tracks = ("  - {name: pose, keyframes: [{at: 0, joints: {neck.tilt: 10}}, {at: 10, joints: {neck.tilt: 10}}]}\n"
              "  - {name: b, breathe: {period: 4, joints: {neck.tilt: 2}}}\n")
    _, _, q = _frames(write_script, head, tracks, 10)
    x = np.degrees(q[:, head.skeleton.index("neck.tilt")])
    assert x.min() == pytest.approx(10.0, abs=1e-6) and x.max() == pytest.approx(12.0, abs=0.01)
