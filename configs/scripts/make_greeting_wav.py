"""Make configs/scripts/greeting.wav, the line the greeting script says: not a recorded voice but a
synthetic one, syllable-like bursts of a voiced tone ("hel-lo there, wel-come in"), 8 kHz 16-bit mono.

    python configs/scripts/make_greeting_wav.py      # rewrites greeting.wav next to this file
"""
from pathlib import Path

from puppet.guiding.testsignal import syllables, voice, write_wav

if __name__ == "__main__":
    out = Path(__file__).with_name("greeting.wav")
    bursts = syllables(seed=7, words=4)
    write_wav(out, voice(bursts, 8000, seed=7), 8000)
    print(f"{out}: {len(bursts)} syllables, {bursts[-1][1] + 0.3:.2f} s")
