"""OSC ``/puppet/look x y z``: the gaze chain aims at the point (weights, vergence) through the same
streamed targets and safety layer as every other OSC message."""
from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

import puppet
from puppet.guiding.gaze import GazeSolver
from puppet.puppeteering.osc import OscCommands, OscServer, run_live, send


def _q(rig, targets):
    q = rig.rest().copy()
    for d, v in targets.items():
        q[rig.skeleton.index(d)] = v
    return q


def test_look_sets_the_gaze_targets(head) -> None:
    errors: list[str] = []
    cmd = OscCommands(head, on_error=errors.append)
    assert cmd.handle("/puppet/look", 0.6, -0.2, 0.1).error is None
    solver = GazeSolver(head.skeleton, head.guiding.gaze)
    q = _q(head, cmd.targets())
    for frame in ("eyes", "left_eye", "right_eye"):
        assert math.degrees(solver.angle_error(q, np.array([0.6, -0.2, 0.1]), frame)) <= 1.0
    assert q[head.skeleton.index("jaw")] == head.rest()[head.skeleton.index("jaw")]   # others untouched
    assert cmd.handle("/puppet/look", 1.0, "x", 0.0).error is not None
    assert cmd.handle("/puppet/look", 1.0, 0.0).error is not None
    assert len(errors) == 2 and "x y z in metres" in errors[0]


def test_look_on_a_rig_without_a_gaze_section_is_ignored_with_a_reason() -> None:
    from guiding_helpers import RIGS

    rig = puppet.load_rig(RIGS / "so101_arm.yaml")
    ev = OscCommands(rig).handle("/puppet/look", 1.0, 0.0, 0.0)
    assert ev.error is not None and "no guiding.gaze section" in ev.error


@pytest.mark.timeout(60)
def test_look_over_loopback_turns_the_simulated_head(head) -> None:
    positions: dict[str, float] = {}
    lock = threading.Lock()
    point = np.array([0.7, 0.35, 0.3])
    solver = GazeSolver(head.skeleton, head.guiding.gaze)

    def on_frame(report, pos):
        with lock:
            positions.update(pos)

    def looking() -> bool:
        with lock:
            q = _q(head, positions)
        return bool(positions) and math.degrees(solver.angle_error(q, point, "left_eye")) <= 1.0

    with puppet.connect(head) as live:
        cmd = OscCommands(head, start=live.read_positions())
        with OscServer(cmd, "127.0.0.1", 0) as server:
            host, port = server.address
            runner = threading.Thread(target=lambda: run_live(live, cmd, rate=50.0, duration=30.0,
                                                              on_frame=on_frame), daemon=True)
            runner.start()
            try:
                send(host, port, "/puppet/look", *map(float, point))
                end = time.monotonic() + 20
                while time.monotonic() < end and not looking():
                    time.sleep(0.05)
                assert looking()
            finally:
                send(host, port, "/puppet/quit")
                runner.join(timeout=10)
    assert not runner.is_alive()
