"""Helpers of the motion tests (a plain module: ``from conftest import`` picks whichever conftest pytest
loaded last when several test directories run together)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
RIGS = ROOT / "configs" / "rigs"
SCRIPTS = ROOT / "configs" / "scripts"


#: [rad or m]: planned frames come out bit-identical to the per-frame player's; this leaves room for float
#: reordering
Q_TOL = 1e-8


def assert_same_frames(a, b, sk) -> None:
    """Frames ``b`` (planned ahead) are frames ``a`` (the per-frame ``Player``): same times, joint values within
    ``Q_TOL``, the same IK outcome and targets, the same effector positions reached."""
    assert len(a) == len(b)
    for fa, fb in zip(a, b):
        assert fa.t == fb.t
        assert np.abs(fa.q - fb.q).max() <= Q_TOL
        assert (fa.ik is None) == (fb.ik is None)
        assert fa.targets.keys() == fb.targets.keys()
        if fa.ik is not None:
            assert fa.ik.converged == fb.ik.converged
            assert fb.ik.position_error == pytest.approx(fa.ik.position_error, abs=1e-9)
        for name, tg in fa.targets.items():           # the same target, the same effector position reached
            assert np.array_equal(tg.position, fb.targets[name].position)
            pa, pb = sk.frame(fa.q, name)[:3, 3], sk.frame(fb.q, name)[:3, 3]
            assert np.linalg.norm(pa - pb) <= 1e-9
