"""jaw_from_audio: WAV reading, the envelope follower, and on the simulator (traffic log) the jaw opens
on every syllable and its motion's cross-correlation peak with the loudness is within one frame of zero."""
from __future__ import annotations

import math
import wave

import numpy as np
import pytest

import puppet
from puppet.errors import ScriptError
from puppet.guiding.audio import Audio, delay, follow, jaw_envelope, read_wav, rms_envelope
from puppet.guiding.testsignal import syllables, voice, write_wav
from puppet.motion import compile_script, load_script
from puppet.motion.runner import run_timeline

from guiding_helpers import received, ticks_to_q

RATE = 50


def test_read_wav_16_bit_and_8_bit_stereo(tmp_path) -> None:
    x = np.sin(2 * np.pi * 200 * np.arange(800) / 8000) * 0.5
    write_wav(tmp_path / "a.wav", x, 8000)
    a = read_wav(tmp_path / "a.wav")
    assert a.rate == 8000 and np.allclose(a.samples, x, atol=2 / 32768)
    with wave.open(str(tmp_path / "b.wav"), "wb") as w:
        w.setnchannels(2)
        w.setsampwidth(1)
        w.setframerate(4000)
        left = (x * 127 + 128).astype(np.uint8)
        right = np.full_like(left, 128)
        w.writeframes(np.column_stack([left, right]).tobytes())
    b = read_wav(tmp_path / "b.wav")
    assert b.rate == 4000 and np.allclose(b.samples, x / 2, atol=2 / 128)     # channels averaged


def test_follower_attack_and_release_time_constants() -> None:
    step = np.r_[np.zeros(10), np.ones(400), np.zeros(400)]
    y = follow(step, attack=0.01, release=0.1, hop=0.001)
    # one time constant after each edge: 1 - 1/e up, 1/e down
    assert y[10 + 10 - 1] == pytest.approx(1 - math.exp(-1), abs=0.02)
    assert y[410 + 100 - 1] == pytest.approx(math.exp(-1), abs=0.02)


def test_delay_finds_a_known_shift() -> None:
    rng = np.random.default_rng(0)
    a = rng.standard_normal(500)
    assert delay(a, np.roll(a, 7), hop=0.01) == pytest.approx(0.07)


def _jaw_script(write_script, tmp_path, seed: int, extra: str = "") -> tuple:
    bursts = syllables(seed=seed, words=5)
    write_wav(tmp_path / "line.wav", voice(bursts, 8000, seed=seed), 8000)
    text = (f"rig: {{rigs}}/animatronic_head.yaml\nrate: {RATE}\ntracks:\n  - name: voice\n"
            f"    jaw_from_audio: {{file: line.wav, open: 22{extra}}}\n")
    return write_script(text), bursts


def _run(path, head):
    tl = compile_script(load_script(path), head)
    with puppet.connect(head, virtual_time=True) as live:
        log = run_timeline(tl, head, live)
        times, ticks, col = received(live, head)
        jaw = np.array([ticks_to_q(live, head, r, col)[head.skeleton.index("jaw")] for r in ticks])
    return tl, log, times - log.sent_at[0], jaw


@pytest.mark.timeout(120)
@pytest.mark.parametrize("seed", [3, 8])
def test_jaw_opens_on_every_syllable_in_sync(head, write_script, tmp_path, seed) -> None:
    path, bursts = _jaw_script(write_script, tmp_path, seed)
    tl, log, t, jaw = _run(path, head)
    track = tl.tracks[0]
    # every syllable: the goals the jaw servo received open it to at least a quarter of `open` during the
    # burst (the quietest syllables are about half as loud as the loudest), and it closes between words
    for a, b in bursts:
        inside = (t >= a) & (t <= b + 0.02)
        assert np.degrees(jaw[inside]).max() >= 0.25 * 22, (a, b)
    for (_, b1), (a2, _) in zip(bursts, bursts[1:]):
        if a2 - b1 > 0.2:
            gap = (t >= b1) & (t <= a2)
            assert np.degrees(jaw[gap]).min() < 0.25 * 22, (b1, a2)
    assert np.degrees(jaw).max() <= 22 + 1e-6 and jaw.min() >= -1e-9
    # cross-correlation of what the servo was told (one frame later: the servo is there) vs the loudness
    j = log.dofs.index("jaw")
    present = log.array("present")[:, j]
    frames = np.array(log.t)
    loud = np.interp(frames, np.arange(len(track.envelope.loudness)) * track.envelope.hop, track.envelope.loudness)
    lag = delay(loud, present, hop=1 / RATE)
    assert abs(lag) <= 1 / RATE + 1e-9
    assert track.look > 1 / RATE                           # the look-ahead is doing something here


@pytest.mark.timeout(120)
def test_without_look_ahead_the_jaw_lags(head, write_script, tmp_path) -> None:
    path, _ = _jaw_script(write_script, tmp_path, 3, ", lookahead_ms: 0")
    tl, log, _, _ = _run(path, head)
    j = log.dofs.index("jaw")
    env = tl.tracks[0].envelope
    loud = np.interp(np.array(log.t), np.arange(len(env.loudness)) * env.hop, env.loudness)
    assert delay(loud, log.array("present")[:, j], hop=1 / RATE) >= 3 / RATE


def test_envelope_is_silent_between_words() -> None:
    bursts = syllables(seed=4, words=3)
    audio = Audio(voice(bursts, 8000, seed=4), 8000)
    env = jaw_envelope(audio, 0.01, 0.06, "onset", threshold=0.05)
    loud = rms_envelope(audio)
    assert loud.max() > 0 and env.level.max() == pytest.approx(1.0)
    gaps = [(b1, a2) for (_, b1), (a2, _) in zip(bursts, bursts[1:]) if a2 - b1 > 0.2]
    for b1, _ in gaps:
        assert env(b1 + 0.15) < 0.2


def test_a_file_that_is_not_a_wav_is_a_script_error(head, write_script, tmp_path) -> None:
    (tmp_path / "line.wav").write_bytes(b"RIFF....not really")
    path = write_script("rig: {rigs}/animatronic_head.yaml\ntracks:\n  - jaw_from_audio: {file: line.wav}\n")
    with pytest.raises(ScriptError, match=r"tracks\[0\]\.jaw_from_audio\.file: .*not a PCM WAV"):
        compile_script(load_script(path), head)
    missing = write_script("rig: {rigs}/animatronic_head.yaml\ntracks:\n  - jaw_from_audio: {file: nope.wav}\n",
                           "m.yaml")
    with pytest.raises(ScriptError, match=r"jaw_from_audio\.file: audio file .*nope.wav.* does not exist"):
        load_script(missing)


@pytest.mark.timeout(60)
def test_audio_sync_starts_the_voice_at_its_script_time_and_reports_the_offset(head, write_script, tmp_path) -> None:
    from puppet.guiding.playback import AudioSync, audio_for_run, report

    path, _ = _jaw_script(write_script, tmp_path, 3)
    text = path.read_text().replace("  - name: voice\n", "  - name: voice\n    start: 0.5\n")
    tl = compile_script(load_script(write_script(text, "late.yaml")), head)
    started = []
    with puppet.connect(head, virtual_time=True) as live:
        driven, voices, notes = audio_for_run(tl, live, fast=True)
        assert driven is live and notes and "not played in virtual time" in notes[0]
        from puppet.guiding.playback import Voice
        track = tl.tracks[0]
        voice = Voice("line.wav", track.audio.samples, track.audio.rate, track.start)

        def play(v):
            started.append(live.now())
            return 0.030                               # the sound card's output latency

        sync = AudioSync(live, [voice], play=play, clock=live.now)
        log = run_timeline(tl, head, sync)
    assert len(started) == 1
    assert voice.offset == pytest.approx(0.030, abs=1 / RATE + 1e-9)
    assert started[0] - log.sent_at[0] == pytest.approx(0.5, abs=1 / RATE + 1e-9)
    assert "offset +" in report([voice])[0] and "ms" in report([voice])[0]
