"""Play the voices of ``jaw_from_audio`` tracks in sync with a run (optional extra: ``puppet[audio]``,
sounddevice) and measure the audio-to-motion offset.

``AudioSync(live, tracks)`` wraps a live rig for the runner: when the stream asks for the frame of script
time 0 it notes the wall clock, and when it reaches a voice's start it starts the audio. The offset is
(when the audio starts leaving the sound card: the ``play`` call's return plus the stream's output
latency) - (when the motion of that script time went out: the stream's t = 0 plus the voice's start)
[s]; positive: the audio is late. Without sounddevice (or an output device) the run is the same, silent.
"""
from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np


class AudioUnavailable(Exception):
    """No audio output (sounddevice missing, or PortAudio has no device)."""


def _sounddevice() -> Any:
    try:
        import sounddevice  # type: ignore[import-not-found,import-untyped,unused-ignore]
    except ImportError:
        raise AudioUnavailable("sounddevice is not installed: pip install 'puppet[audio]'") from None
    except OSError as exc:                         # the PortAudio library is missing
        raise AudioUnavailable(f"sounddevice cannot load PortAudio ({exc}): install it, e.g. "
                               "apt install libportaudio2") from None
    return sounddevice


@dataclass
class Voice:
    """One voice to play: samples in [-1, 1] at ``rate`` [Hz], starting at script time ``start`` [s]."""

    name: str
    samples: np.ndarray
    rate: int
    start: float
    offset: float | None = None                # measured audio-to-motion offset [s]
    error: str | None = None


@dataclass
class AudioSync:
    """A live rig whose ``stream`` starts the voices in sync (everything else passes through)."""

    live: Any
    voices: list[Voice]
    play: Callable[[Voice], float] | None = None        # starts a voice; returns its output latency [s]
    clock: Callable[[], float] = time.monotonic
    t0: float | None = field(default=None, init=False)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.live, name)

    def stream(self, source: Callable[[float], Mapping[str, float] | None], rate: float, read_back: bool = True,
               on_frame: Callable[[Any, dict[str, float]], None] | None = None) -> Any:
        """``live.stream`` with the voices started when the stream reaches their start times."""
        pending = sorted(self.voices, key=lambda v: v.start)
        play = self.play or _play_sounddevice

        def wrapped(t: float) -> Mapping[str, float] | None:
            if self.t0 is None:
                self.t0 = self.clock() - t
            while pending and t >= pending[0].start - 1e-9:
                voice = pending.pop(0)
                try:
                    latency = play(voice)
                    voice.offset = self.clock() + latency - (self.t0 + voice.start)
                except AudioUnavailable as exc:
                    voice.error = str(exc)
                except Exception as exc:                  # an audio failure must not stop the puppet
                    voice.error = f"audio output failed: {exc}"
            return source(t)

        return self.live.stream(wrapped, rate, read_back=read_back, on_frame=on_frame)


def _play_sounddevice(voice: Voice) -> float:
    sd = _sounddevice()
    try:
        sd.play(voice.samples.astype(np.float32), voice.rate, blocking=False)
        stream = sd.get_stream()
        latency = stream.latency
    except Exception as exc:                              # PortAudioError: no device
        raise AudioUnavailable(f"no audio output ({exc})") from None
    return float(latency if not isinstance(latency, (tuple, list)) else latency[-1])


def available() -> str | None:
    """None when audio can be played, else why not."""
    try:
        _sounddevice()
    except AudioUnavailable as exc:
        return str(exc)
    return None


def report(voices: list[Voice]) -> list[str]:
    """Summary lines: what was played and each voice's audio-to-motion offset."""
    out = []
    for v in voices:
        if v.offset is not None:
            out.append(f"audio: played {v.name} at {v.start:.2f} s; audio-to-motion offset {1000 * v.offset:+.1f} ms "
                       "(output latency included; + means the audio is late)")
        else:
            out.append(f"audio: {v.name} not played ({v.error or 'the run ended before it'}); the jaw moved "
                       "the same, silently")
    return out


def audio_for_run(timeline: Any, live: Any, fast: bool) -> tuple[Any, list[Voice], list[str]]:
    """(what the runner should drive, the voices to play, notes to print) for a run of ``timeline``: the
    rig itself (and a note why) when there is nothing to play or no way to play it, else an ``AudioSync``."""
    voices = [Voice(str(getattr(t, "file", t.name)).rsplit("/", 1)[-1], t.audio.samples, t.audio.rate, t.start)
              for t in timeline.tracks if getattr(t, "audio", None) is not None]
    if not voices:
        return live, [], []
    if fast:
        return live, [], ["audio: not played in virtual time (--fast); the jaw moves the same, silently"]
    why = available()
    if why is not None:
        return live, [], [f"audio: not played ({why}); the jaw moves the same, silently"]
    return AudioSync(live, voices), voices, []
