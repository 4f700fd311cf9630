"""The studio across hosts: its control loop on ``zenoh:NAME`` (a remote LiveRig) moves the daemon's
simulated servo through the daemon's safety layer (traffic log), and its e-stop latches the daemon's."""
from __future__ import annotations

import math

import pytest

import puppet
from puppet.rig.loader import load_rig
from puppet.studio.control import ControlLoop

from goal_spy import goal_writes
from remote_helpers import REPO, wait_for

pytestmark = pytest.mark.timeout(120)


def test_the_studio_drives_a_remote_rig_through_the_daemon(served, tmp_path):
    rig = load_rig(REPO / "configs" / "rigs" / "seed_planar.yaml")
    daemon, ep = served(rig)
    sim = daemon.live.simulator["main"]
    live = puppet.connect(rig, f"zenoh:{daemon.name}@{ep}")
    loop = ControlLoop(live, rig, rate=50.0, record_dir=tmp_path)
    try:
        loop.start()
        wait_for(lambda: loop.snapshot().state == "streaming" and loop.snapshot().frames > 3, "streaming")
        tick = daemon.live.limits["j2"].to_ticks(math.radians(20))
        since = len(sim.log_records)
        loop.set_targets({"j2": math.radians(20)}, from_slider=True)

        def goals():
            return [(t, v) for t, sid, v in goal_writes(sim, since) if sid == 2]
        wait_for(lambda: any(v == tick for _, v in goals()), "the 20 deg goal on the daemon's bus")
        writes = goals()
        assert writes[-1][0] - writes[0][0] >= 0.2           # slew-limited by the daemon (90 deg/s), no jump
        assert live.safety.last_goals()["j2"] == pytest.approx(math.radians(20), abs=0.01)
        loop.estop()
        wait_for(lambda: daemon.live.safety.engaged, "the daemon's e-stop")
        assert live.safety.engaged
        wait_for(lambda: loop.snapshot().state == "estop", "the studio showing the e-stop")
    finally:
        loop.stop_loop()
        live.close()
