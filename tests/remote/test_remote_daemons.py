"""Daemons on loopback, each ``puppet serve`` its own process on its own simulated bus, driven from clients:
two daemons from one client, a show across three, a missing daemon, a client killed mid-stream and a network
cut mid-stream (the deadman holds), and every servo's traffic log checked for the safety invariants (goals
inside the tick limits, no step beyond the slew limit)."""
from __future__ import annotations

import math
import re
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest

import puppet
from puppet.errors import RemoteError
from puppet.safety import limits_from_rig

from remote_helpers import REPO, RIGS, check_invariants, free_port, held_in_last

pytestmark = pytest.mark.timeout(180)
ARM3 = REPO / "tests" / "bus" / "rigs" / "arm3.yaml"
HEAD = RIGS / "animatronic_head.yaml"


def test_two_daemons_driven_from_one_client(daemon_proc):
    rig = puppet.load_rig(ARM3)
    a = daemon_proc(ARM3, "left")
    b = daemon_proc(ARM3, "right")
    with puppet.connect(rig, f"zenoh:left@{a.endpoint}") as left, \
            puppet.connect(rig, f"zenoh:right@{b.endpoint}") as right:
        left.move_to(left.pose("up"), 0.5)
        right.move_to({"shoulder": -0.4}, 0.5)
        time.sleep(0.5)
        pl, pr = left.read_positions(), right.read_positions()
    assert pl["shoulder"] == pytest.approx(math.radians(45), abs=0.01)
    assert pr["shoulder"] == pytest.approx(-0.4, abs=0.01)
    assert pl["elbow"] != pytest.approx(pr["elbow"], abs=0.01)     # each daemon drove its own bus only
    for d in (a, b):
        check_invariants(d.goals(), rig)


def _show_file(tmp_path, cues, endpoints):
    lines = ["name: t", f"connect: [{', '.join(endpoints)}]", "rigs:"]
    for name, script, at in cues:
        lines.append(f"  {name}: {{script: {REPO / 'configs' / 'scripts' / script}, at: {at}}}")
    p = tmp_path / "show.yaml"
    p.write_text("\n".join(lines) + "\n")
    return p


def test_a_show_across_three_daemons_starts_in_sync(daemon_proc, tmp_path):
    procs = [daemon_proc(HEAD, n) for n in ("ann", "ben", "cy")]
    show = _show_file(tmp_path, [("ann", "nod.yaml", 0), ("ben", "look_around.yaml", 0.2), ("cy", "nod.yaml", 0)],
                      [p.endpoint for p in procs])
    res = subprocess.run([sys.executable, "-m", "puppet", "show", str(show)], capture_output=True, text=True,
                         timeout=120, cwd=REPO)
    assert res.returncode == 0, res.stdout + res.stderr
    skews = {m[0]: float(m[1]) for m in re.findall(r"(\w+): \S+ at \+\S+ s: \d+ frames, start skew ([-+\d.]+) ms",
                                                  res.stdout)}
    assert set(skews) == {"ann", "ben", "cy"}, res.stdout
    assert all(abs(s) < 1000 for s in skews.values()), skews   # patient (a loaded host); figures: benchmarks/show.py
    assert "puppet show: OK (3 rigs" in res.stdout
    rig = puppet.load_rig(HEAD)
    for p in procs:
        goals = p.goals()
        check_invariants(goals, rig)
        assert len({v for _, _, v in goals}) > 20              # each puppet really played its script


def test_a_missing_daemon_is_reported_before_anything_moves(daemon_proc, tmp_path):
    a = daemon_proc(HEAD, "here")
    time.sleep(0.5)
    before = a.goals()
    ghost = f"tcp/127.0.0.1:{free_port()}"
    show = _show_file(tmp_path, [("here", "nod.yaml", 0), ("ghost", "nod.yaml", 0)], [a.endpoint, ghost])
    res = subprocess.run([sys.executable, "-m", "puppet", "show", str(show), "--find-timeout", "1"],
                         capture_output=True, text=True, timeout=60, cwd=REPO)
    assert res.returncode == 1
    assert "daemon not found: ghost (found: here); nothing was moved" in res.stderr
    held = {}
    for _, sid, v in before:
        held[sid] = v
    after = [(sid, v) for t, sid, v in a.goals() if t > before[-1][0]]
    assert after and all(v == held[sid] for sid, v in after)   # still holding where it was


CLIENT = """
import math, sys, puppet
rig = puppet.load_rig(sys.argv[1])
live = puppet.connect(rig, sys.argv[2])
print("streaming", flush=True)
live.stream(lambda t: {"shoulder": 0.5 * math.sin(2 * t), "elbow": -0.3}, rate=50)
"""


def test_a_client_killed_mid_stream_leaves_the_daemon_holding(daemon_proc):
    rig = puppet.load_rig(ARM3)
    d = daemon_proc(ARM3, "solo")
    client = subprocess.Popen([sys.executable, "-c", CLIENT, str(ARM3), f"zenoh:solo@{d.endpoint}"],
                              stdout=subprocess.PIPE, text=True, cwd=REPO)
    try:
        assert client.stdout.readline().strip() == "streaming"
        time.sleep(1.5)
        moving, _ = held_in_last(d.goals(), 0.5)
        assert len(moving[1]) > 5                      # it was following the stream
    finally:
        client.send_signal(signal.SIGKILL)
        client.wait()
    time.sleep(rig.network.timeout + 1.5)
    goals = d.goals()
    values, writes = held_in_last(goals, 1.0)
    assert all(len(v) == 1 for v in values.values()), values      # holding: one goal per servo
    assert writes >= 3 * 30                             # still sending frames (held), not gone silent
    check_invariants(goals, rig)
    assert "deadman" in d.output()
    with puppet.connect(rig, f"zenoh:solo@{d.endpoint}") as live:    # and it still serves
        assert live.problems() == []


class Proxy:
    """A TCP forwarder 127.0.0.1:port -> target port; ``cut()`` drops every connection and stops listening
    (the client's network goes away)."""

    def __init__(self, target):
        self.target = target
        self.sock = socket.socket()
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen()
        self.port = self.sock.getsockname()[1]
        self.conns = []
        self.alive = True
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        while self.alive:
            try:
                c, _ = self.sock.accept()
            except OSError:
                return
            if not self.alive:
                c.close()
                return
            u = socket.create_connection(("127.0.0.1", self.target))
            self.conns += [c, u]
            for x, y in ((c, u), (u, c)):
                threading.Thread(target=self._pump, args=(x, y), daemon=True).start()

    def _pump(self, x, y):
        try:
            while data := x.recv(65536):
                y.sendall(data)
        except OSError:
            pass

    def cut(self):
        self.alive = False
        try:
            self.sock.shutdown(socket.SHUT_RDWR)      # wakes the blocked accept (a close alone does not)
        except OSError:
            pass
        self.sock.close()
        for c in self.conns:
            try:
                c.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            c.close()


def test_a_network_cut_mid_stream_trips_the_deadman_and_the_rig_holds(fs, served):
    rig = puppet.load_rig(ARM3)
    daemon, ep = served(rig)
    proxy = Proxy(int(ep.rsplit(":", 1)[1]))
    import zenoh
    from puppet.remote.client import connect_remote
    from puppet.remote.wire import zenoh_config
    conf = zenoh_config([], [f"tcp/127.0.0.1:{proxy.port}"])
    conf.insert_json5("scouting/gossip/enabled", "false")   # the proxy is the client's only way to the daemon
    session = zenoh.open(conf)
    live = connect_remote(rig, f"zenoh:{daemon.name}", session=session)
    sim = daemon.live.simulator["main"]
    errors = []

    def stream():
        try:
            live.stream(lambda t: None if t > 4.0 else {"shoulder": 0.5 * math.sin(2 * t)}, rate=50)
        except RemoteError as exc:
            errors.append(exc)
    th = threading.Thread(target=stream)
    th.start()
    time.sleep(1.5)
    n0 = len(sim.log_records)
    proxy.cut()
    time.sleep(rig.network.timeout + 1.2)
    th.join(timeout=30)
    live.close()
    session.close()
    goals = [(r["t"], int(s), v) for r in sim.log_records[n0:] if r.get("register") == "goal_position"
             and r.get("values") for s, v in r["values"].items()]
    values, writes = held_in_last(goals, 0.8)
    assert all(len(v) == 1 for v in values.values()), values
    assert writes > 3 * 20
    assert daemon.deadman_trips >= 1
    assert errors and "not reachable" in str(errors[0])     # the client is told, not left believing
    check_invariants([(r["t"], int(s), v) for r in sim.log_records if r.get("register") == "goal_position"
                      and r.get("values") for s, v in r["values"].items()], rig)



def test_the_deadman_ramps_to_the_configured_safe_pose_never_extrapolating(fs, served, tmp_path):
    p = tmp_path / "arm3.yaml"
    p.write_text(ARM3.read_text() + "network: {timeout_ms: 300, on_timeout: rest}\n")
    # (300 ms: the test publishes every 20 ms; a loaded machine once left a 100 ms gap, an early trip)
    rig = puppet.load_rig(p)
    daemon, ep = served(rig)
    sim = daemon.live.simulator["main"]
    with puppet.connect(rig, f"zenoh:{daemon.name}@{ep}") as live:
        for _ in range(40):                       # targets outside any client stream: the idle hold follows them
            live.publish_target({"shoulder": 0.6, "elbow": -0.2, "wrist": 0.2})
            time.sleep(0.02)
        assert sim.servo(1).read("goal_position") == limits_from_rig(rig)["shoulder"].to_ticks(0.6)
        time.sleep(2.5)                           # targets stopped: deadman, then the ramp to `rest`
    rest = live.pose("rest")
    limits = limits_from_rig(rig)
    for d, s in rig.servos.items():
        assert sim.servo(s.id).read("goal_position") == limits[d].to_ticks(rest[d]), d
    assert daemon.deadman_trips == 1
    check_invariants([(r["t"], int(s), v) for r in sim.log_records if r.get("register") == "goal_position"
                      and r.get("values") for s, v in r["values"].items()], rig)


@pytest.mark.parametrize("how", ["--stop", "ctrl-c"])
def test_one_stop_halts_every_daemon_of_a_show(daemon_proc, tmp_path, how):
    procs = [daemon_proc(HEAD, n) for n in ("sa", "sb")]
    long = tmp_path / "long.yaml"                 # 20 s: far longer than the test lets it play
    long.write_text("name: long\nrate: 50\ntracks:\n  - name: a\n    steps:\n"
                    "      - {joints: {neck.pan: 20}, duration: 1.0}\n"
                    "      - {joints: {neck.pan: -20}, duration: 19.0}\n")
    show = _show_file(tmp_path, [("sa", long, 0), ("sb", long, 0)], [p.endpoint for p in procs])
    player = subprocess.Popen([sys.executable, "-m", "puppet", "show", str(show)], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, cwd=REPO)
    try:
        while "starts at" not in player.stdout.readline():
            assert player.poll() is None, player.stderr.read()
        time.sleep(1.0)
        if how == "--stop":
            res = subprocess.run([sys.executable, "-m", "puppet", "show", str(show), "--stop"], capture_output=True,
                                 text=True, timeout=60, cwd=REPO)
            assert res.returncode == 0 and "stop sent to sa, sb" in res.stdout, res.stdout + res.stderr
        else:
            player.send_signal(signal.SIGINT)
        out, err = player.communicate(timeout=60)
    finally:
        if player.poll() is None:
            player.kill()
    if how == "--stop":
        assert player.returncode == 1
        assert "sa: stopped" in err and "sb: stopped" in err
        played = [int(n) for n in re.findall(r"s[ab]: long\.yaml at \+0 s: (\d+) frames", out)]
        assert len(played) == 2 and all(n < 600 for n in played), out   # the whole script is 1000 frames
    else:
        assert player.returncode == 130 and "stop sent to every daemon" in err, err
    time.sleep(0.5)
    rig = puppet.load_rig(HEAD)
    for p in procs:
        goals = p.goals()
        values, writes = held_in_last(goals, 0.3)
        assert all(len(v) == 1 for v in values.values()), values    # holding where the stop found it
        assert values[1] != {limits_from_rig(rig)["neck.pan"].to_ticks(math.radians(-20))}   # not at the end
        check_invariants(goals, rig)


def test_a_daemon_runs_a_script_it_is_sent_and_reports_it(fs, served):
    from puppet.errors import ScriptError
    from puppet.remote.client import Remote
    rig = puppet.load_rig(HEAD)
    daemon, ep = served(rig)
    script = REPO / "configs" / "scripts" / "nod.yaml"
    with puppet.connect(rig, f"zenoh:{daemon.name}@{ep}") as live:
        remote = Remote(live.session, daemon.name)
        started = remote.ask("run", timeout=60, script=script.read_text(), file=str(script), run="r1")
        assert started["run"] == "r1" and started["duration"] > 4
        result = remote.ask("result", timeout=60, run="r1", wait=50)
        assert result["played"] and not result["stopped"] and result["problems"] == []
        expected = round(started["duration"] * started["rate"]) + 1
        # every frame, unless the loaded machine made some late (the schedule then rebases: no catch-up burst)
        assert result["frames"] == expected or 0 < result["frames"] < expected and result["deadline_misses"] > 0
        with pytest.raises(ScriptError, match=r"bad\.yaml:2: tracks: expected a list"):
            remote.ask("run", timeout=60, script="name: x\ntracks: 3\n", file="bad.yaml")
    sim = daemon.live.simulator["head"]
    check_invariants([(r["t"], int(s), v) for r in sim.log_records if r.get("register") == "goal_position"
                      and r.get("values") for s, v in r["values"].items()], rig)


def test_effector_targets_are_solved_on_the_daemon_and_the_liveliness_token_announces_it(fs, served):
    import numpy as np
    rig = puppet.load_rig(RIGS / "so101_arm.yaml")
    daemon, ep = served(rig, name="arm")
    sk = rig.skeleton
    goal_q = rig.pose("ready")
    target = sk.frame(goal_q, "tool")[:3, 3]
    with puppet.connect(rig, f"zenoh:arm@{ep}") as live:
        alive = [str(r.ok.key_expr) for r in live.session.liveliness().get("puppet/*/alive", timeout=2.0) if r.ok]
        assert alive == ["puppet/arm/alive"]
        for _ in range(150):                       # 3 s of an effector target, joints solved by the daemon's IK
            live.publish_target(effectors={"tool": target})
            time.sleep(0.02)
        goals = daemon.live.safety.last_goals()
    q = rig.rest().copy()
    for d, v in goals.items():
        q[sk.index(d)] = v
    assert np.linalg.norm(sk.frame(q, "tool")[:3, 3] - target) < 2e-3      # the tool is where it was asked
