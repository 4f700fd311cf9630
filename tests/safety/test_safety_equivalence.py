"""The vectorised safety layer gives exactly what the scalar algorithm gave (``safety_reference.py``, the
previous ``puppet/safety.py`` verbatim): the same goal floats, ticks, clamped and slew-limited sets, the same
errors and the same state (last goals, ramping, outside), frame after frame, over hostile sequences —
irregular, repeated, backwards and stalled clocks, targets far beyond the limits or not numbers, send times
before and after the frame, e-stop and release, restarts and rejoins from outside the limits, DoFs with and
without rate limits, mirrored and geared mappings, limits narrower than one tick."""
from __future__ import annotations

import math
import random

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from safety_reference import ReferenceSafetyLayer

from puppet.errors import PuppetError
from puppet.rig.loader import load_rig
from puppet.safety import MAX_STEP, SafetyLayer, limits_from_rig, make_limit
from puppet.servos import JointMapping, get_model

pytestmark = pytest.mark.timeout(120)

XL, AX = get_model("XL430-W250"), get_model("AX-12A")
INF = math.inf


def hostile_limits():
    """DoFs covering every branch: both rate limits, one of them, none; mirrored, geared, 10-bit; limits wider
    than the servo range; a range narrower than one tick."""
    r = math.radians
    return {
        "a": make_limit("a", JointMapping(XL, 2048, 1, 1.0), r(-90), r(90), r(150), r(900)),
        "b": make_limit("b", JointMapping(XL, 1000, -1, 2.0), -0.3, INF, 2.0, 20.0),
        "c": make_limit("c", JointMapping(AX, 512, 1, 1.0), -INF, INF, r(300), INF),
        "d": make_limit("d", JointMapping(XL, 2048, 1, 1.0), -1.0, 1.0, INF, 40.0),
        "e": make_limit("e", JointMapping(XL, 2048, -1, 1.0), -0.5, 0.7, INF, INF),
        "f": make_limit("f", JointMapping(XL, 2048.3, 1, 1.0), 0.0001, 0.0002, 1.0, 5.0),   # < one tick
        "g": make_limit("g", JointMapping(AX, 100, -1, 0.5), -0.2, 2.0, 0.5, 1.0),
    }


def outcome(layer, op, *args):
    """What ``layer.op(*args)`` gives, as comparable data (an error as its type and message)."""
    try:
        res = getattr(layer, op)(*args)
    except PuppetError as exc:
        return ("error", type(exc).__name__, str(exc))
    if op == "step":
        return ("frame", res.goals, res.ticks, sorted(res.clamped), sorted(res.slew_limited))
    return ("ok", res)


def state(layer):
    return (layer.last_goals(), layer.ramping, layer.outside(), layer.engaged, layer.started)


def assert_same(new, ref, op, *args):
    a, b = outcome(new, op, *args), outcome(ref, op, *args)
    assert a == b, f"{op}{args}: vectorised {a} != reference {b}"
    if a[0] == "frame":   # == on floats is exact (only the sign of a zero could differ): check the bits too
        assert [math.copysign(1.0, v) for v in a[1].values()] == [math.copysign(1.0, v) for v in b[1].values()]
        for d, v in a[1].items():
            assert isinstance(v, float) and isinstance(a[2][d], int)
    assert state(new) == state(ref), f"state after {op}{args}"
    return a


def run_ops(limits, startup, ops):
    new, ref = SafetyLayer(limits, startup), ReferenceSafetyLayer(limits, startup)
    frames = 0
    for op, *args in ops:
        if assert_same(new, ref, op, *args)[0] == "frame":
            frames += 1
    return frames


# ------------------------------------------------------------------------------------------------ hypothesis
NAMES = list(hostile_limits())
values = st.one_of(st.floats(-8.0, 8.0), st.floats(-0.05, 0.05), st.sampled_from([0.0, -0.0, 1e-13, 3.0, -3.0]))
bad = st.sampled_from([math.nan, INF, -INF, True, "0.1", None])


@st.composite
def op_sequences(draw):
    t = draw(st.floats(-5.0, 5.0))
    ops = [("start", {d: draw(values) for d in NAMES})]
    for _ in range(draw(st.integers(5, 60))):
        kind = draw(st.sampled_from(["step"] * 8 + ["sent"] * 4 + ["rejoin", "start", "estop", "release",
                                                                     "bad", "unknown", "sent_early"]))
        if kind in ("step", "bad", "unknown"):
            t += draw(st.sampled_from([0.02, 0.02, 0.0, 0.003, 0.037, -0.01, 0.5, MAX_STEP, 1e-9]))
            tgt = {d: draw(values) for d in draw(st.lists(st.sampled_from(NAMES), max_size=len(NAMES),
                                                          unique=True))}
            if kind == "bad":
                tgt[draw(st.sampled_from(NAMES))] = draw(bad)
            elif kind == "unknown":
                tgt["nope"] = 0.0
            ops.append(("step", tgt, t))
        elif kind == "sent":
            ops.append(("sent", t + draw(st.sampled_from([0.0, 0.0005, 0.002, 0.015, 0.03, 0.2]))))
        elif kind == "sent_early":
            ops.append(("sent", t - 0.01))
        elif kind == "rejoin":
            ops.append(("rejoin", draw(st.sampled_from(NAMES + ["nope"])), draw(values)))
        elif kind in ("start", "release"):
            present = {d: draw(values) for d in NAMES}
            if draw(st.booleans()) and kind == "start":
                present.pop(draw(st.sampled_from(NAMES)))             # refused: a DoF missing
            ops.append((kind, present))
        else:
            ops.append(("estop",))
    return ops


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ops=op_sequences(), startup=st.sampled_from([0.0, 0.05, 1.0]))
def test_hostile_sequences_give_identical_goals_reports_and_errors(ops, startup):
    run_ops(hostile_limits(), startup, ops)


# ------------------------------------------------------------------------------------------------ scenarios
def test_targets_far_beyond_the_limits_with_frame_jitter_and_late_writes():
    """Every DoF chases a target far outside its limits, flipping sides, on a jittery 50 Hz clock whose
    writes return 0-15 ms late: the limiter, the walls and the send-time cap all bind."""
    rng = random.Random(3)
    lims = hostile_limits()
    ops = [("start", {d: 0.0 for d in lims})]
    t = 0.0
    for k in range(600):
        t += 0.02 + rng.uniform(-0.004, 0.004)
        side = 1.0 if (k // 40) % 2 == 0 else -1.0
        ops.append(("step", {d: side * 50.0 for d in lims}, t))
        ops.append(("sent", t + rng.uniform(0.0, 0.015)))
    assert run_ops(lims, 1.0, ops) == 600


def test_a_start_outside_the_limits_stop_and_release_and_rejoins():
    lims = hostile_limits()
    outside = {d: (lim.upper + 0.3 if d != "f" else lim.lower - 0.01) for d, lim in lims.items()}
    ops = [("step", {"a": 0.0}, 0.0), ("start", outside)]
    t = 0.0
    for k in range(400):
        t += 0.01
        ops.append(("step", {"a": math.sin(t), "d": 0.2 * k}, t))
        ops.append(("sent", t + 0.001))
        if k == 50:
            ops += [("estop",), ("step", {"a": 0.0}, t), ("release", outside)]
        if k in (120, 121, 250):
            ops.append(("rejoin", "b", -0.29))
        if k == 300:
            t += 3.0                                   # a stalled caller
    run_ops(lims, 0.5, ops)


def test_the_marionette_rig_replaying_a_smooth_script_with_irregular_time_steps():
    """The quickstart's rig (real limits and servos), smooth targets near the rate limits, dt from 0 to
    beyond MAX_STEP, the clock stepping back once."""
    from pathlib import Path
    rig = load_rig(Path(__file__).parents[2] / "configs" / "rigs" / "marionette.yaml")
    lims = limits_from_rig(rig)
    rng = np.random.default_rng(5)
    ops = [("start", {d: 0.05 * i for i, d in enumerate(lims)})]
    t = 0.0
    for k in range(500):
        t += float(rng.choice([0.02, 0.0199, 0.0213, 0.0, 0.004, 0.15]))
        if k == 200:
            t -= 0.05
        ops.append(("step", {d: 1.4 * math.sin(3.0 * t + i) for i, d in enumerate(lims)}, t))
        ops.append(("sent", t + float(rng.uniform(0.0, 0.003))))
    run_ops(lims, 1.0, ops)


def test_limits_replaced_before_start_are_used_like_the_reference():
    """The runtime narrows a DoF (``safety.limits[d] = ...``) before start-up: the arrays follow."""
    lims = hostile_limits()
    new, ref = SafetyLayer(lims, 0.0), ReferenceSafetyLayer(lims, 0.0)
    narrow = make_limit("a", lims["a"].mapping, -0.1, 0.1, lims["a"].max_velocity, lims["a"].max_acceleration)
    for layer in (new, ref):
        layer.limits["a"] = narrow
    assert_same(new, ref, "start", {d: 0.0 for d in lims})
    for k in range(1, 60):
        assert_same(new, ref, "step", {"a": 2.0, "b": -1.0}, 0.02 * k)
    assert new.last_goals()["a"] == pytest.approx(0.1, abs=1e-3)


def test_dofs_at_rest_among_moving_ones_and_arriving_on_their_targets():
    """Most DoFs of a rig hold still while a few move (the quickstart): held targets, targets reached exactly
    (on a limit, and inside), left out, then moved again; zeros of both signs."""
    lims = hostile_limits()
    ops = [("start", {d: (-0.0 if k % 2 else 0.0) for k, d in enumerate(lims)})]
    t = 0.0
    for k in range(500):
        t += 0.02 if k % 7 else 0.013
        tgt = {"a": 0.3 if k < 200 else math.sin(t), "b": -0.0, "c": 50.0, "d": 0.25 if k < 300 else -0.25}
        if k % 5 == 0:
            tgt.pop("c")
        ops.append(("step", tgt, t))
        ops.append(("sent", t + 0.001))
    assert run_ops(lims, 0.2, ops) == 500
