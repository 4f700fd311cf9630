"""OSC input: message handling, and real UDP messages over loopback moving the simulated marionette."""
from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import puppet
from puppet.errors import ConfigError
from puppet.puppeteering.osc import OscCommands, OscServer, parse_address, run_live, send
from puppet.rig.loader import load_rig

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def rig():
    return load_rig(ROOT / "configs/rigs/marionette.yaml")


def test_parse_address():
    assert parse_address("127.0.0.1:9000") == ("127.0.0.1", 9000)
    assert parse_address("[::1]:0") == ("::1", 0)
    for bad in ("9000", "localhost:x", "h:70000"):
        with pytest.raises(ConfigError, match="--osc"):
            parse_address(bad)


def test_messages_set_targets(rig):
    cmd = OscCommands(rig)
    assert not cmd.handle("/puppet/joint/neck.yaw", 30.0).error
    assert cmd.targets()["neck.yaw"] == pytest.approx(math.radians(30))
    assert not cmd.handle("/puppet/joint/waist", -10).error          # ints are fine
    assert cmd.targets()["waist"] == pytest.approx(math.radians(-10))
    assert not cmd.handle("/puppet/pose", "t_pose").error
    t = cmd.targets()
    assert t["left_shoulder.roll"] == pytest.approx(math.radians(90)) and t["neck.yaw"] == 0.0
    # an effector target: reach a point the rig can reach (FK of a known pose), keep the other joints
    sk = rig.skeleton
    q = rig.pose("t_pose").copy()
    q[sk.index("right_elbow")] = math.radians(-60)
    goal = sk.fk(q)["right_hand"][:3, 3]
    assert not cmd.handle("/puppet/effector/right_hand", *map(float, goal)).error
    reached = np.asarray(rig.pose("t_pose"), float)
    for d, v in cmd.targets().items():
        reached[sk.index(d)] = v
    assert np.linalg.norm(sk.fk(reached)["right_hand"][:3, 3] - goal) < 1e-3
    assert cmd.targets()["left_shoulder.roll"] == pytest.approx(math.radians(90), abs=1e-6)


@pytest.mark.parametrize("address, args, problem", [
    ("/puppet/joint/nek.yaw", (3.0,), "unknown joint 'nek.yaw' (valid choices: waist, neck.yaw"),
    ("/puppet/joint/neck.yaw", ("abc",), "expected one value in degrees, got 'abc'"),
    ("/puppet/joint/neck.yaw", (), "got 0 argument(s)"),
    ("/puppet/joint/neck.yaw", (float("nan"),), "finite"),
    ("/puppet/pose", ("dance",), "unknown pose 'dance' (valid choices: rest, t_pose, bow)"),
    ("/puppet/effector/hed", (0.0, 0.0, 0.5), "unknown effector 'hed'"),
    ("/puppet/effector/head", (0.0, 0.5), "expected x y z in metres, got 2 argument(s)"),
    ("/puppet/stop", (1,), "takes no arguments"),
    ("/puppet/jump", (), "unknown address"),
    ("/other/thing", (1,), "unknown address"),
])
def test_bad_messages_are_reported_and_ignored(rig, address, args, problem):
    seen: list[str] = []
    cmd = OscCommands(rig, on_error=seen.append)
    before = cmd.targets()
    event = cmd.handle(address, *args)
    assert event.error is not None and problem in event.error
    assert len(seen) == 1 and address in seen[0]
    assert cmd.targets() == before


class _FakeLive:
    """Just enough of a LiveRig to drive run_live's source deterministically."""

    def __init__(self, goals):
        self.goals, self.frames = goals, []

        class _Safety:
            def last_goals(inner):
                return dict(self.goals)
        self.safety = _Safety()

    def stream(self, source, rate, read_back=True, on_frame=None):
        for k in range(10):
            q = source(k / rate)
            if q is None:
                break
            self.frames.append(q)
        return len(self.frames)


def test_stop_freezes_the_targets_and_quit_ends(rig):
    cmd = OscCommands(rig)
    cmd.handle("/puppet/joint/waist", 40.0)
    live = _FakeLive({d: 0.0 for d in rig.servos} | {"waist": 0.1})
    cmd.handle("/puppet/stop")
    n = run_live(live, cmd, rate=50.0, duration=0.05)
    assert n == 3
    assert all(f["waist"] == pytest.approx(0.1) for f in live.frames)      # held where the goal was
    cmd.handle("/puppet/quit")
    live2 = _FakeLive({})
    assert run_live(live2, cmd, rate=50.0) == 0


@pytest.mark.timeout(60)
def test_osc_over_loopback_moves_the_simulated_rig(rig, capfd):
    errors: list[str] = []
    positions: dict[str, float] = {}
    lock = threading.Lock()

    def on_frame(report, pos):
        with lock:
            positions.update(pos)

    def wait_for(check, timeout=10.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with lock:
                if positions and check(dict(positions)):
                    return True
            time.sleep(0.02)
        return False

    with puppet.connect(rig) as live:
        cmd = OscCommands(rig, start=live.read_positions(), on_error=errors.append)
        with OscServer(cmd, "127.0.0.1", 0) as server:
            host, port = server.address
            result: dict = {}
            runner = threading.Thread(target=lambda: result.update(stats=run_live(
                live, cmd, rate=50.0, duration=30.0, on_frame=on_frame)), daemon=True)
            runner.start()
            try:
                send(host, port, "/puppet/joint/neck.yaw", 30.0)
                assert wait_for(lambda p: abs(p["neck.yaw"] - math.radians(30)) < math.radians(1))
                send(host, port, "/puppet/joint/nope", 1.0)             # ignored
                send(host, port, "/puppet/pose", "t_pose")
                assert wait_for(lambda p: abs(p["left_shoulder.roll"] - math.radians(90)) < math.radians(1)
                                and abs(p["neck.yaw"]) < math.radians(1))
                goal = np.array([0.25, -0.3, 0.3])
                send(host, port, "/puppet/effector/right_hand", *map(float, goal))

                def hand_there(p):
                    q = rig.pose("t_pose")
                    for d, v in p.items():
                        q[rig.skeleton.index(d)] = v
                    return np.linalg.norm(rig.skeleton.fk(q)["right_hand"][:3, 3] - goal) < 0.01
                assert wait_for(hand_there)
            finally:
                send(host, port, "/puppet/quit")
                runner.join(timeout=10)
    assert not runner.is_alive()
    assert "Exception" not in capfd.readouterr().err          # the server thread handled every datagram
    assert result["stats"].frames > 20
    assert any("unknown joint 'nope'" in e for e in errors)
    assert [e.address for e in cmd.events][:3] == ["/puppet/joint/neck.yaw", "/puppet/joint/nope", "/puppet/pose"]
