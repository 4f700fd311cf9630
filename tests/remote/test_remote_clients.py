"""``puppet follow`` and OSC ``puppet live`` on served rigs (``zenoh:NAME``), end to end on loopback: real
Zenoh sessions, daemons on the simulator; each servo's traffic log shows the limits and the slew limit
respected and the motion asked for."""
from __future__ import annotations

import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest

import puppet
from puppet.puppeteering.follow import Follower, demo_path
from puppet.puppeteering.mapping import FollowLink, FollowMap
from puppet.safety import limits_from_rig

from remote_helpers import REPO, RIGS, check_invariants, free_port, wait_for

pytestmark = pytest.mark.timeout(180)
ARM3 = REPO / "tests" / "bus" / "rigs" / "arm3.yaml"
MARIONETTE = RIGS / "marionette.yaml"
PLANAR = RIGS / "seed_planar.yaml"
#: a client process prints its first line within this time (a loaded 2-core machine: patient)
CLIENT_BUDGET = 60.0
#: the IK of a client process: the numpy reference (no kernel compile in a fresh process)
ENV = {**os.environ, "PYTHONUNBUFFERED": "1", "PUPPET_IK_BACKEND": "numpy", "OPENBLAS_NUM_THREADS": "1"}


def _moves(goals, sid):
    return len({v for t, s, v in goals if s == sid})


def test_puppet_follow_drives_a_served_follower(daemon_proc):
    rig = puppet.load_rig(MARIONETTE)
    d = daemon_proc(MARIONETTE, "mario")
    out = subprocess.run([sys.executable, "-m", "puppet", "follow", str(REPO / "configs/follow/armature.yaml"),
                          str(MARIONETTE), "--map", str(REPO / "configs/follow/armature-marionette.yaml"),
                          "--follower-port", f"zenoh:mario@{d.endpoint}", "--duration", "3"],
                         capture_output=True, text=True, cwd=REPO, env=ENV, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "puppet follow: OK" in out.stdout
    latency = re.search(r"leader-to-follower latency: (\d+) ms", out.stdout)
    assert latency and 0 < int(latency.group(1)) < 300, out.stdout
    rows = re.findall(r"^\s+\S+\s+([\d.]+) deg\s+[\d.]+ deg\s+([\d.]+) deg", out.stdout, re.M)
    assert len(rows) == 6, out.stdout
    assert max(float(lagged) for _, lagged in rows) < 3.0, out.stdout     # tracked, up to the lag
    assert max(float(rms) for rms, _ in rows) < 20.0, out.stdout          # (the hand sweeps tens of degrees)
    goals = d.goals()
    check_invariants(goals, rig)
    for dof in ("waist", "neck.yaw", "right_shoulder.pitch", "right_elbow"):
        assert _moves(goals, rig.servos[dof].id) > 20, dof   # every mapped servo followed the hand


def test_follow_reads_a_served_leader_moved_by_hand_and_drives_a_served_follower(fs, served):
    rig = puppet.load_rig(ARM3)
    lead_d, lead_ep = served(rig, "leader")
    foll_d, foll_ep = served(rig, "follower")
    sims = lead_d.live.simulator
    with puppet.connect(rig, f"zenoh:leader@{lead_ep}") as leader, \
            puppet.connect(rig, f"zenoh:follower@{foll_ep}") as follower:
        fmap = FollowMap(tuple(FollowLink(d, d) for d in rig.servos), rig.name, rig.name, "<identity>")
        path = demo_path(rig, list(rig.servos), leader.read_positions())

        def hand(t):                                  # the puppeteer's hand, on the daemon's servos
            for dof, v in path(t).items():
                s = rig.servos[dof]
                sims[s.bus].servo(s.id).move_to(s.mapping.to_ticks(v))
        report = Follower(leader, follower, fmap).run(duration=2.5, rate=50, hand=hand)
        assert wait_for(lambda: (s := leader.published()) and s.mode == "limp", "the leader limp")
        final = path(2.5)
    assert report.leader_misses == 0
    assert report.frames >= 0.4 * 2.5 * 50, report
    assert max(report.lagged_rms.values()) < math.radians(2), report.lagged_rms   # tracked, up to a lag
    assert max(report.error_rms.values()) < math.radians(15), report.error_rms
    sim = foll_d.live.simulator["main"]
    for dof, s in rig.servos.items():              # the follower's last goals: the hand's last pose
        goal = s.mapping.to_joint(sim.servo(s.id).read("goal_position"))
        assert goal == pytest.approx(final[dof], abs=math.radians(4)), dof
    check_invariants([(r["t"], int(k), v) for r in sim.log_records if r.get("register") == "goal_position"
                      and r.get("values") for k, v in r["values"].items()], rig)
    lead_goals = [r for r in sims["main"].log_records[len(sims["main"].log_records) // 2:]
                  if r.get("register") == "goal_position"]
    assert lead_goals == []                          # the leader, limp, was never sent a goal


def test_osc_live_drives_a_served_rig_within_its_limits(daemon_proc):
    pytest.importorskip("pythonosc")
    from puppet.puppeteering.osc import send
    rig = puppet.load_rig(PLANAR)
    d = daemon_proc(PLANAR, "planar")
    osc = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "puppet", "live", str(PLANAR), "--port",
                             f"zenoh:planar@{d.endpoint}", "--osc", f"127.0.0.1:{osc}", "--duration", "60"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO, env=ENV)
    limits = limits_from_rig(rig)
    try:
        assert "listening for OSC" in proc.stdout.readline()
        send("127.0.0.1", osc, "/puppet/joint/j1", 200.0)         # beyond the 170 deg limit: clamped
        send("127.0.0.1", osc, "/puppet/joint/nope", 1.0)         # reported and ignored
        hi = limits["j1"].to_ticks(math.radians(170))
        wait_for(lambda: any(s == 1 and v == hi for _, s, v in d.goals()), "j1 at its limit", 20.0)
        seed = rig.pose("seed")
        tip = rig.skeleton.frame(seed, "tip")[:3, 3]
        send("127.0.0.1", osc, "/puppet/effector/tip", *map(float, tip))   # IK on the client
        with puppet.connect(rig, f"zenoh:planar@{d.endpoint}") as watch:
            def tip_error():
                q = rig.rest().copy()
                for dof, v in watch.read_positions().items():
                    q[rig.skeleton.index(dof)] = v
                return float(np.linalg.norm(rig.skeleton.frame(q, "tip")[:3, 3] - tip))
            wait_for(lambda: tip_error() < 0.02, "the effector target reached", 20.0)
        send("127.0.0.1", osc, "/puppet/quit")
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert "puppet live: OK" in out and "4 OSC message(s), 1 ignored" in out, (out, err)
    goals = d.goals()
    check_invariants(goals, rig)                      # inside the limits, never faster than 90 deg/s
    j1 = [(t, v) for t, s, v in goals if s == 1]
    first = next(t for t, v in j1 if v != j1[0][1])
    reach = next(t for t, v in j1 if v == hi)
    assert reach - first >= 0.8 * math.radians(170) / limits["j1"].max_velocity   # slewed, not stepped
