"""Record by hand (the simulator's push API) and replay: the replay reproduces the recording to a tick."""
from __future__ import annotations

import numpy as np
import pytest

import puppet
from puppet.motion import load_timeline
from puppet.motion.record import record, save_recording
from puppet.motion.runner import run_timeline


@pytest.mark.timeout(60)
def test_replay_reproduces_the_recording_within_a_tick(tmp_path, marionette) -> None:
    rig = marionette
    moved = {"right_elbow": 150, "neck.yaw": -90, "left_shoulder.roll": 70}   # amplitudes [ticks]
    rate = 25.0
    with puppet.connect(rig, virtual_time=True) as live:
        sims = live.simulator
        done = {d: 0 for d in moved}

        def hand(t: float, positions: dict) -> None:          # a smooth hand moves three joints
            for dof, amplitude in moved.items():
                s = rig.servos[dof]
                want = round(amplitude * (1 - np.cos(np.pi * (t + 1 / rate))) / 2)   # starts at rest
                sims[s.bus].servo(s.id).push(want - done[dof])
                done[dof] = want

        rec = record(live, rig, duration=2.0, rate=rate, on_sample=hand)
        live.close(run_exit=False)
    assert len(rec.times) == 51
    recorded_ticks = {d: np.array([rig.servos[d].mapping.to_ticks(s[d]) for s in rec.samples]) for d in moved}
    assert all(np.ptp(v) > 60 for v in recorded_ticks.values())     # it really moved
    out = save_recording(rec, rig, tmp_path / "takes" / "take1.yaml")
    assert "rig: " in out.read_text()

    tl, rig2 = load_timeline(out)                                    # the rig path inside resolves
    assert rig2.name == rig.name and tl.duration == pytest.approx(rec.times[-1])
    with puppet.connect(rig, virtual_time=True) as live:
        log = run_timeline(tl, rig, live)
    assert log.t == pytest.approx(list(np.arange(len(log.t)) / rate))
    present = log.array("present")
    for dof, want in recorded_ticks.items():
        j = log.dofs.index(dof)
        got = np.array([rig.servos[dof].mapping.to_ticks(v) for v in present[:, j]])
        goals = np.array([rig.servos[dof].mapping.to_ticks(v) for v in log.array("goals")[:, j]])
        assert np.abs(goals - want).max() <= 1, dof                  # goals sent = the samples
        assert np.abs(got[1:] - want[:-1]).max() <= 1, dof            # and the servo got there


def test_record_rejects_a_bad_rate_before_touching_torque(marionette) -> None:
    from puppet.errors import ConfigError

    class NoLive:
        def torque(self, on: bool) -> None:  # pragma: no cover - must not be reached
            raise AssertionError("torque was switched")

    with pytest.raises(ConfigError, match="rate must be > 0 Hz"):
        record(NoLive(), marionette, duration=1.0, rate=0.0)
