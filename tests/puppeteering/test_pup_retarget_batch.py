"""IK retargeting with ``solve_ik_batch`` (the whole clip in one call) against the per-frame ``solve_ik`` path:
the same targets met; on the compiled path the same joint values (it solves each frame as ``solve_ik`` does)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from puppet.kinematics import backend, solve_ik, solve_ik_batch
from puppet.puppeteering.clipgen import wave_clip
from puppet.puppeteering.mapping import load_mocap_map
from puppet.puppeteering.retarget import IK_DEFAULTS, retarget_clip, retarget_ik
from puppet.rig.loader import load_rig

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def rig():
    return load_rig(ROOT / "configs/rigs/marionette.yaml")


@pytest.mark.parametrize("path", ["numpy", "numba"])
def test_batch_retargeting_equals_the_per_frame_path(rig, path: str) -> None:
    if path == "numba" and not backend.available():
        pytest.skip("numba not installed (the fast extra)")
    sk = rig.skeleton
    clip = wave_clip(120, frame_time=1 / 30)
    mmap = load_mocap_map(ROOT / "configs/mocap/wave.ik.yaml")
    options = {"restarts": 0, "max_iterations": 30, "backend": path}
    a, err_a, targets = retarget_ik(clip, mmap, sk, solve_ik, q0=rig.rest(), **options)
    b, err_b, _ = retarget_ik(clip, mmap, sk, solve_ik_batch, q0=rig.rest(), **options)
    assert b.q.shape == a.q.shape
    assert np.all(err_a < 0.005) and np.all(err_b < 0.005)      # within 5 mm of every target, every frame
    met = err_a <= 1e-4                                          # where the per-frame path converges,
    assert met.any() and np.all(err_b[met] <= 1e-4)              # so does the batch (the rest is out of reach)
    for i in range(0, 120, 7):                                     # FK of the batch result meets the targets
        frames = sk.fk(b.q[i])
        for name, pos in targets.positions.items():
            assert np.linalg.norm(frames[name][:3, 3] - pos[i]) <= err_b[i] + 1e-12
    assert np.all(b.q >= sk.lower - 1e-12) and np.all(b.q <= sk.upper + 1e-12)
    if path == "numba":      # frame after frame, each an attempt of solve_ik from the previous solution
        np.testing.assert_allclose(b.q, a.q, atol=1e-6)
    else:                    # the numpy batch seeds frames from both neighbours: the same effector positions
        for i in np.flatnonzero(met):                             # (the marionette is redundant: q may differ)
            fa, fb = sk.fk(a.q[i]), sk.fk(b.q[i])
            for name in targets.positions:
                assert np.linalg.norm(fa[name][:3, 3] - fb[name][:3, 3]) <= 2e-4
        assert np.all(err_b <= err_a + 1e-3)


def test_retarget_clip_with_the_batch_solver(rig) -> None:
    clip = wave_clip(60, frame_time=1 / 30)
    mmap = load_mocap_map(ROOT / "configs/mocap/wave.ik.yaml")
    a = retarget_clip(clip, mmap, rig, 50.0, solve=solve_ik)
    b = retarget_clip(clip, mmap, rig, 50.0, solve=solve_ik_batch)
    tol = IK_DEFAULTS["position_tolerance"]
    assert b.ik_error is not None and a.ik_error is not None
    met = a.ik_error <= tol
    assert met.any() and np.all(b.ik_error[met] <= tol)
    assert np.all(b.ik_error < 0.005)
    assert b.trajectory.q.shape == a.trajectory.q.shape
