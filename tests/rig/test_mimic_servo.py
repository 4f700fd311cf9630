"""A servo on a mimic (follower) joint: its goal is ``multiplier * leader + offset``, within its own limits and
slew limit. Ground truth: the simulator's traffic log (every goal tick that reached a servo).

Rigs: the shipped two-jaw gripper (``configs/rigs/gripper.yaml`` on the hand-written ``gripper.urdf``), variants
of it with another multiplier/offset or narrower follower limits, and the Panda's fingers from
example-robot-data (``panda_finger_joint2`` mimics ``panda_finger_joint1``) when that package is installed.
"""
from __future__ import annotations

import importlib.metadata as md
import math
from pathlib import Path

import numpy as np
import pytest

import puppet
from puppet.errors import RigError, SafetyError
from puppet.motion import compile_script, load_script
from puppet.motion.runner import run_timeline, start_q
from puppet.puppeteering.mapping import MapError
from puppet.puppeteering.osc import OscCommands
from puppet.safety import limits_from_rig
from puppet.simulator import neutral_ticks

ROOT = Path(__file__).parents[2]
GRIPPER = ROOT / "configs" / "rigs" / "gripper.yaml"
GRIPPER_URDF = (ROOT / "configs" / "rigs" / "gripper.urdf").read_text()


def _goal_writes(sim) -> list[tuple[float, int, int]]:
    """(t, id, tick) of every goal-position value the simulator received."""
    out = []
    for r in sim.log_records:
        if r.get("register") == "goal_position" and r.get("values"):
            out.extend((r["t"], int(sid), v) for sid, v in r["values"].items() if isinstance(v, int))
    return out


def _variant(tmp_path: Path, multiplier: float = -1.0, offset: float = 0.0) -> Path:
    """The gripper with another mimic relation and wide URDF limits on the follower."""
    urdf = GRIPPER_URDF.replace('multiplier="-1" offset="0"', f'multiplier="{multiplier}" offset="{offset}"')
    urdf = urdf.replace('lower="-0.9" upper="0"', 'lower="-3" upper="3"')   # the follower's URDF limits: wide
    assert f'multiplier="{multiplier}"' in urdf
    (tmp_path / "gripper.urdf").write_text(urdf)
    (tmp_path / "gripper.yaml").write_text(GRIPPER.read_text())
    return tmp_path / "gripper.yaml"


def _check_traffic(rig, sim) -> dict[int, list[tuple[float, int]]]:
    """Every goal in the traffic log within its servo's limits and slew limit; returns id -> [(t, tick)]."""
    lim = limits_from_rig(rig)
    by_id = {s.id: (d, s) for d, s in rig.servos.items()}
    seen: dict[int, list[tuple[float, int]]] = {}
    for tw, sid, v in _goal_writes(sim):
        d, s = by_id[sid]
        assert lim[d].tick_lo <= v <= lim[d].tick_hi, (d, v)
        if seen.get(sid):
            t_prev, v_prev = seen[sid][-1]
            dt = min(tw - t_prev, 0.1)
            assert abs(v - v_prev) <= lim[d].max_velocity * dt * abs(s.mapping.scale) + 1.0 + 1e-6, (d, v_prev, v)
        seen.setdefault(sid, []).append((tw, v))
    return seen


def test_the_shipped_gripper_puts_a_servo_on_its_mimic_jaw() -> None:
    rig = puppet.load_rig(GRIPPER)
    assert rig.skeleton.dof_names == ["wrist", "jaw_left"]            # the follower is not a DoF of q
    assert set(rig.servos) == {"wrist", "jaw_left", "jaw_right"}
    assert rig.followers == {"jaw_right": ("jaw_left", -1.0, 0.0)}
    assert rig.driven_dofs() == ["wrist", "jaw_left"]
    lim = limits_from_rig(rig)
    assert lim["jaw_right"].lower == pytest.approx(-0.9, abs=2e-3) and lim["jaw_right"].upper == 0.0
    assert lim["jaw_right"].max_velocity == pytest.approx(math.radians(90))        # its own slew limit
    # the simulated shafts start at the rest pose: the follower at the mimic value of the leader's rest
    s = rig.servos
    ticks = neutral_ticks(rig, "main")
    assert ticks[s["jaw_left"].id] == s["jaw_left"].mapping.to_ticks(math.radians(10))
    assert ticks[s["jaw_right"].id] == s["jaw_right"].mapping.to_ticks(math.radians(-10))
    # a follower's reading places nothing in q (its leader has a servo of its own)
    q = start_q(rig, {"wrist": 0.1, "jaw_left": 0.2, "jaw_right": -0.5})
    assert list(q) == pytest.approx([0.1, 0.2])


@pytest.mark.timeout(60)
def test_a_script_drives_the_follower_servo_at_exactly_the_mimic_value(tmp_path: Path) -> None:
    # multiplier and offset other than -1/0, so that a sign or an offset lost shows; the follower's
    # URDF limits wide, so nothing clamps it
    rig = puppet.load_rig(_variant(tmp_path, multiplier=-0.5, offset=0.1))
    m = rig.followers["jaw_right"]
    assert m == ("jaw_left", -0.5, 0.1)
    script = tmp_path / "s.yaml"
    script.write_text("rate: 50\nsteps:\n  - {joints: {jaw_left: 40, wrist: 30}, duration: 1.5}\n"
                      "  - hold: 0.2\n  - {joints: {jaw_left: 5}, duration: 1.5}\n")
    tl = compile_script(load_script(script), rig)
    with puppet.connect(rig, virtual_time=True) as live:
        sim = live.simulator["main"]
        log = run_timeline(tl, rig, live)
        seen = _check_traffic(rig, sim)
    assert "jaw_right" in log.dofs
    cmd, goals = log.array("commanded"), log.array("goals")
    jl, jr = log.dofs.index("jaw_left"), log.dofs.index("jaw_right")
    assert cmd[:, jr] == pytest.approx(-0.5 * cmd[:, jl] + 0.1)            # the script's mimic value
    assert not any("jaw_right" in c for c in log.slew_limited + log.clamped)
    assert goals[:, jr] == pytest.approx(-0.5 * cmd[:, jl] + 0.1, abs=1e-12)  # sent unchanged
    # the traffic log: the follower's servo got the tick of the mimic value on every frame of the script
    mapping = rig.servos["jaw_right"].mapping
    follower = [v for _, v in seen[rig.servos["jaw_right"].id]]
    want = [mapping.to_ticks(-0.5 * v + 0.1) for v in cmd[:, jl]]
    n = len(want)
    i0 = next(k for k in range(len(follower) - n + 1) if follower[k:k + n] == want)   # after the lead-in
    assert i0 > 0
    assert max(want) - min(want) > 150                 # it moved: 17.5 deg = 199 ticks


@pytest.mark.timeout(60)
def test_follower_limits_narrower_than_the_leader_clamp_the_follower_only(tmp_path: Path) -> None:
    # the follower's own limits stop it at -30 deg while the leader goes on to 45 deg: the follower holds
    # at its limit (reported as clamped, the mimic relation is broken there), the leader is not touched
    path = _variant(tmp_path)
    path.write_text(path.read_text().replace("limits:\n  wrist: [-120, 120]\n",
                                             "limits:\n  wrist: [-120, 120]\n  jaw_right: [-30, 0]\n"))
    rig = puppet.load_rig(path)
    lim = limits_from_rig(rig)
    assert math.degrees(lim["jaw_right"].lower) == pytest.approx(-30, abs=0.1)
    with puppet.connect(rig, virtual_time=True) as live:
        sim = live.simulator["main"]
        stats = live.move_to({"jaw_left": math.radians(45)}, 1.0)
        report = live.command({"jaw_left": math.radians(45)})
        seen = _check_traffic(rig, sim)
    assert report.goals["jaw_left"] == pytest.approx(math.radians(45), abs=1e-9)
    assert report.goals["jaw_right"] == lim["jaw_right"].lower
    assert "jaw_right" in report.clamped and "jaw_left" not in report.clamped
    assert stats.clamped.get("jaw_right", 0) > 0 and "jaw_left" not in stats.clamped
    right = seen[rig.servos["jaw_right"].id]
    assert min(v for _, v in right) == lim["jaw_right"].tick_lo or \
        max(v for _, v in right) == lim["jaw_right"].tick_hi
    assert right[-1][1] in (lim["jaw_right"].tick_lo, lim["jaw_right"].tick_hi)
    # in the mimic range the relation holds again: back to 20 deg, both exact
    with puppet.connect(rig, virtual_time=True) as live:
        live.move_to({"jaw_left": math.radians(20)}, 0.5)
        report = live.command({"jaw_left": math.radians(20)})
    assert report.goals["jaw_right"] == pytest.approx(math.radians(-20), abs=1e-9)
    assert not report.clamped


@pytest.mark.timeout(60)
def test_a_follower_faster_than_its_slew_limit_is_held_back_on_its_own(tmp_path: Path) -> None:
    # multiplier -2: the leader's smooth move (peak 60 deg/s, 267 deg/s^2) is within its 90 deg/s and
    # 600 deg/s^2, so it passes unchanged; the follower would need 120 deg/s and is held at 90 deg/s
    rig = puppet.load_rig(_variant(tmp_path, multiplier=-2.0))
    vmax = limits_from_rig(rig)["jaw_right"].max_velocity
    rate = 50.0

    def source(t: float) -> dict[str, float] | None:
        s = min(t / 0.9, 1.0)
        return None if t > 1.5 else {"jaw_left": math.radians(5 + 36 * s * s * (3 - 2 * s))}

    with puppet.connect(rig, virtual_time=True) as live:
        sim = live.simulator["main"]
        live.move_to({"jaw_left": math.radians(5)}, 0.5)
        n0 = len(_goal_writes(sim))
        stats = live.stream(source, rate)
        seen = _check_traffic(rig, sim)                 # never faster than the slew limit (all servos)
        writes = _goal_writes(sim)[n0:]
    assert stats.slew_limited.get("jaw_right", 0) > 10
    assert stats.slew_limited.get("jaw_left", 0) == 0
    scale = abs(rig.servos["jaw_right"].mapping.scale)
    right = [(t, v) for t, sid, v in writes if sid == rig.servos["jaw_right"].id]
    steps = [abs(b[1] - a[1]) / scale / (b[0] - a[0]) for a, b in zip(right, right[1:]) if b[0] > a[0]]
    assert max(steps) <= vmax * 1.05                   # at its slew limit, not at 120 deg/s
    assert max(steps) >= vmax * 0.9
    assert seen


def test_a_follower_is_commanded_through_its_leader_only() -> None:
    rig = puppet.load_rig(GRIPPER)
    with puppet.connect(rig, virtual_time=True) as live:
        with pytest.raises(SafetyError, match=r"'jaw_right' follows 'jaw_left' \(URDF mimic\)"):
            live.command({"jaw_right": -0.2})
        assert set(live.pose("open")) == {"wrist", "jaw_left"}
        positions = live.read_positions()
    assert set(positions) == {"wrist", "jaw_left", "jaw_right"}      # read under its own name
    assert positions["jaw_right"] == pytest.approx(-positions["jaw_left"], abs=2e-3)
    osc = OscCommands(rig, start=positions)
    assert "follows 'jaw_left'" in (osc.handle("/puppet/joint/jaw_right", 10.0).error or "")
    osc.handle("/puppet/joint/jaw_left", 30.0)
    assert osc.targets() == pytest.approx({"wrist": positions["wrist"], "jaw_left": math.radians(30)})


def test_a_follow_map_onto_a_mimic_joint_names_its_leader() -> None:
    from puppet.puppeteering.follow import Follower
    from puppet.puppeteering.mapping import FollowLink, FollowMap
    rig = puppet.load_rig(GRIPPER)
    fmap = FollowMap((FollowLink(follower="jaw_right", leader="jaw_left"),), rig.name, rig.name, "map.yaml")
    with puppet.connect(rig, virtual_time=True) as leader, puppet.connect(rig, virtual_time=True) as follower:
        with pytest.raises(MapError, match=r"follows 'jaw_left' \(URDF mimic\): map 'jaw_left'"):
            Follower(leader, follower, fmap)
        f = Follower(leader, follower, FollowMap((FollowLink("jaw_left", "jaw_left"),), rig.name, rig.name, "m"))
        assert set(f.hold) == {"wrist", "jaw_left"}


def test_a_servo_on_an_unknown_urdf_joint_still_lists_every_joint(tmp_path: Path) -> None:
    path = _variant(tmp_path)
    path.write_text(path.read_text().replace("  jaw_right: {bus", "  jaw_rihgt: {bus"))
    with pytest.raises(RigError, match=r"servos\.jaw_rihgt.*jaw_right"):
        puppet.load_rig(path)


def _panda_urdf() -> Path | None:
    try:
        d = Path(str(md.distribution("example-robot-data").locate_file(
            "cmeel.prefix/share/example-robot-data/robots")))
    except md.PackageNotFoundError:
        return None
    p = d / "panda_description" / "urdf" / "panda.urdf"
    return p if p.is_file() else None


PANDA = _panda_urdf()


@pytest.mark.skipif(PANDA is None, reason="example-robot-data not installed (pip install -e '.[test]')")
@pytest.mark.timeout(60)
def test_the_pandas_fingers_each_on_a_servo(tmp_path: Path) -> None:
    # the Panda's fingers are prismatic, 0..0.04 m; finger 2 mimics finger 1 (multiplier 1)
    (tmp_path / "panda.yaml").write_text(
        f"name: panda_fingers\nurdf: {PANDA}\nbuses: {{main: {{driver: dynamixel, protocol: 2, baud: 1000000}}}}\n"
        "servos:\n  panda_joint7: {bus: main, id: 1, model: XM430-W350}\n"
        "  panda_finger_joint1: {bus: main, id: 2, model: XL330-M288, ratio: 50}\n"
        "  panda_finger_joint2: {bus: main, id: 3, model: XL330-M288, ratio: 50, direction: -1}\n")
    rig = puppet.load_rig(tmp_path / "panda.yaml")
    assert rig.skeleton.n == 8 and "panda_finger_joint2" not in rig.skeleton.dof_names
    assert rig.followers == {"panda_finger_joint2": ("panda_finger_joint1", 1.0, 0.0)}
    lim = limits_from_rig(rig)
    assert lim["panda_finger_joint2"].max_velocity == pytest.approx(0.1)      # the translation default, m/s
    with puppet.connect(rig, virtual_time=True) as live:
        sim = live.simulator["main"]
        live.move_to({"panda_finger_joint1": 0.03}, 0.5)
        report = live.command({"panda_finger_joint1": 0.03})
        seen = _check_traffic(rig, sim)
    assert report.goals["panda_finger_joint2"] == pytest.approx(0.03, abs=1e-12)
    s2 = rig.servos["panda_finger_joint2"]
    assert seen[s2.id][-1][1] == s2.mapping.to_ticks(0.03)
    s1 = rig.servos["panda_finger_joint1"]
    assert s1.mapping.to_ticks(0.03) - 2048 == -(s2.mapping.to_ticks(0.03) - 2048)   # direction -1
    assert np.isfinite(list(report.goals.values())).all()


@pytest.mark.timeout(60)
def test_calibrate_records_the_mimic_jaws_servo_like_any_other(tmp_path: Path, make_sim, capsys) -> None:
    import json

    from puppet.cli import main
    for name in ("gripper.yaml", "gripper.urdf"):
        (tmp_path / name).write_text((ROOT / "configs" / "rigs" / name).read_text())
    sim = make_sim([("XL330-M288", i, {"present_position": 2048 + 40 * i}) for i in (1, 2, 3)], baud=1000000)
    assert main(["calibrate", str(tmp_path / "gripper.yaml"), "--port", sim.url, "--yes", "--no-picture",
                 "--json"]) == 0
    out = capsys.readouterr().out
    report = json.loads(out[out.index("{\n"):])
    assert report["calibration"]["jaw_right"]["zero"] == 2048 + 120
    rig = puppet.load_rig(tmp_path / "gripper.yaml")            # the calibration file applies to it too
    assert rig.servos["jaw_right"].mapping.zero == 2048 + 120
    assert limits_from_rig(rig)["jaw_right"].tick_lo < 2048 + 120


@pytest.mark.timeout(60)
def test_a_follower_servo_whose_leader_has_none(tmp_path: Path) -> None:
    # only the right jaw has a servo: commands still name the left jaw (its leader), readings place it
    path = _variant(tmp_path)
    path.write_text(path.read_text().replace("  jaw_left: {bus: main, id: 2, model: XL330-M288}\n", ""))
    rig = puppet.load_rig(path)
    assert set(rig.servos) == {"wrist", "jaw_right"} and rig.driven_dofs() == ["wrist", "jaw_left"]
    assert list(start_q(rig, {"wrist": 0.0, "jaw_right": -0.3})) == pytest.approx([0.0, 0.3])
    with puppet.connect(rig, virtual_time=True) as live:
        sim = live.simulator["main"]
        live.move_to({"jaw_left": math.radians(30)}, 0.5)
        report = live.command({"jaw_left": math.radians(30)})
        seen = _check_traffic(rig, sim)
    assert report.goals["jaw_right"] == pytest.approx(math.radians(-30), abs=1e-9)
    assert seen[rig.servos["jaw_right"].id][-1][1] == rig.servos["jaw_right"].mapping.to_ticks(math.radians(-30))
