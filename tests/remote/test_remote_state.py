"""The daemon's published state read by a client without a query (``RemoteLiveRig.published``): e-stop, ramp,
alarms, each servo's torque; stale state reads as unknown, never as the last value; the studio's control loop
on a remote rig makes no query per frame and shows torque; a client stream the daemon ends raises."""
from __future__ import annotations

import threading
import time
import types

import pytest

import puppet
from puppet.errors import EmergencyStop, RemoteError
from puppet.remote import wire
from puppet.remote.state import PublishedState
from puppet.rig.loader import load_rig
from puppet.studio.control import ControlLoop

from remote_helpers import REPO, free_port, wait_for

pytestmark = pytest.mark.timeout(120)
ARM3 = REPO / "tests" / "bus" / "rigs" / "arm3.yaml"


def _count_queries(live):
    """Record the op of every query ``live`` sends from now on."""
    ops = []
    send = live.remote.send

    def spy(op, *a, **kw):
        ops.append(op)
        return send(op, *a, **kw)
    live.remote.send = spy
    return ops


def test_published_state_is_unknown_until_it_arrives_then_stale_after_max_age():
    ep = f"tcp/127.0.0.1:{free_port()}"
    session = wire.open_session([ep], [])
    try:
        feed = PublishedState(session, "solo", max_age=0.2)
        assert feed.latest() is None and feed.age() == float("inf")
        key = wire.key("solo", "state")
        session.put(key, b'{"v": 99, "seq": 1}')                 # another schema version: no reading
        session.put(key, b"not json")
        time.sleep(0.05)
        assert feed.latest() is None
        session.put(key, wire.encode({"seq": 7, "mode": "idle", "estop": True, "torque": True, "ramping": False,
                                      "alarms": {"elbow": "overheating"}, "positions": {"elbow": 0.5},
                                      "report": None, "status": {"elbow": {"temperature": 80, "torque": True}}}))
        st = wait_for(feed.latest, "the state message", 2.0)
        assert (st.seq, st.engaged, st.ramping, st.alarms, st.positions) == (7, True, False, {"elbow": "overheating"},
                                                                            {"elbow": 0.5})
        assert st.status["elbow"]["torque"] is True and st.goals is None
        session.put(key, wire.encode({"seq": 8, "estop": False, "positions": {}}))   # an older daemon's fields
        st = wait_for(lambda: (s := feed.latest()) is not None and s.seq == 8 and s, "the second message", 2.0)
        assert st.ramping is None and st.alarms is None           # not published: unknown, not "no alarm"
        time.sleep(0.3)
        assert feed.latest() is None                              # stale: unknown, not the last value
        assert feed.latest(max_age=5.0).seq == 8
        feed.close()
    finally:
        session.close()


def test_the_published_state_shows_estop_torque_and_alarms_of_the_daemon(fs, served):
    rig = load_rig(ARM3)
    daemon, ep = served(rig)
    with puppet.connect(rig, f"zenoh:{daemon.name}@{ep}") as live, \
            puppet.connect(rig, f"zenoh:{daemon.name}@{ep}") as other:
        st = wait_for(lambda: (s := live.published()) and s.status and s, "a state with status", 5.0)
        assert not st.engaged and st.torque and st.alarms == {}
        assert {d: v["torque"] for d, v in st.status.items()} == {d: True for d in rig.servos}
        other.estop()                                             # another client latches the e-stop
        assert wait_for(lambda: (s := live.published()) and s.engaged, "the e-stop in the state", 2.0)
        other.release()
        wait_for(lambda: (s := live.published()) and not s.engaged, "the release in the state", 2.0)
        other.torque(False)
        st = wait_for(lambda: (s := live.published()) and s.mode == "limp" and
                   all(v.get("torque") is False for v in s.status.values()) and s, "torque off, read back", 5.0)
        assert set(st.status) == set(rig.servos) and not st.torque
        other.torque(True)
        daemon.live.simulator["main"].inject("overheat", id=2)
        st = wait_for(lambda: (s := live.published()) and s.alarms and s, "the alarm in the state", 10.0)
        assert set(st.alarms) == {"elbow"}
        st = wait_for(lambda: (s := live.published()) and s.status["elbow"].get("error") and s,
                      "the decoded error", 5.0)
        assert "overheat" in st.status["elbow"]["error"].lower()


def test_the_studio_on_a_remote_rig_makes_no_query_per_frame_and_shows_unknown_when_state_stops(fs, served,
                                                                                                tmp_path):
    rig = load_rig(ARM3)
    daemon, ep = served(rig)
    live = puppet.connect(rig, f"zenoh:{daemon.name}@{ep}")
    other = puppet.connect(rig, f"zenoh:{daemon.name}@{ep}")
    loop = ControlLoop(live, rig, rate=50.0, record_dir=tmp_path)
    try:
        loop.start()
        wait_for(lambda: loop.snapshot().state == "streaming" and loop.snapshot().frames > 3, "streaming")
        ops = _count_queries(live)
        f0 = loop.snapshot().frames
        time.sleep(1.3)                                           # > STATUS_PERIOD: one status refresh
        snap = loop.snapshot()
        assert snap.frames - f0 >= 20
        assert ops == []                                          # no query on the frame path, none for status
        assert {d: snap.status[d].get("torque") for d in rig.servos} == {d: True for d in rig.servos}
        assert "ms old" in snap.link

        other.estop()                                             # engaged elsewhere: the studio sees it
        wait_for(lambda: loop.snapshot().state == "estop", "the studio showing the foreign e-stop", 5.0)
        other.release()
        wait_for(lambda: loop.snapshot().state == "streaming", "streaming again after the release", 5.0)
        assert set(ops) <= {"stream", "stream_end"}               # per stream, not per frame

        real_pub = daemon._pub                                    # the daemon's state stops arriving
        daemon._pub = types.SimpleNamespace(put=lambda payload: None)
        try:
            wait_for(lambda: loop.snapshot().state == "unknown", "the studio showing the state unknown", 5.0)
            snap = loop.snapshot()
            assert "no state for" in snap.link
            wait_for(lambda: all(loop.snapshot().status[d].get("torque") is None for d in rig.servos),
                  "torque shown as unknown", 3.0)
            n = len(ops)
            time.sleep(0.3)
            assert len(ops) == n                                  # nothing sent while unknown
        finally:
            daemon._pub = real_pub
        wait_for(lambda: loop.snapshot().state == "streaming", "streaming again once the state is back", 5.0)
    finally:
        loop.stop_loop()
        other.close()
        live.close()


def test_a_client_stream_the_daemon_ends_raises_instead_of_streaming_into_the_void(fs, served):
    rig = load_rig(ARM3)
    daemon, ep = served(rig)
    with puppet.connect(rig, f"zenoh:{daemon.name}@{ep}") as live, \
            puppet.connect(rig, f"zenoh:{daemon.name}@{ep}") as other:
        outcome = []

        def stream():
            try:
                live.stream(lambda t: None if t > 20 else {"shoulder": 0.1}, rate=50)
                outcome.append("returned")
            except Exception as exc:  # noqa: BLE001
                outcome.append(exc)
        th = threading.Thread(target=stream)
        th.start()
        time.sleep(0.5)
        t0 = time.monotonic()
        other.move_to({"shoulder": -0.2}, 0.2)                    # another client's motion takes the rig
        th.join(timeout=5.0)
        assert not th.is_alive() and time.monotonic() - t0 < 5.0
        assert isinstance(outcome[0], RemoteError) and "another client's motion" in str(outcome[0])

        th = threading.Thread(target=stream)
        outcome.clear()
        th.start()
        time.sleep(0.5)
        other.estop()
        th.join(timeout=5.0)
        assert isinstance(outcome[0], EmergencyStop)
        other.release()


def test_a_query_to_a_limp_or_stopped_daemon_is_answered_at_once_not_at_its_next_tick(fs, served):
    rig = load_rig(ARM3)
    daemon, ep = served(rig, rate=4.0)                            # a 250 ms tick while paused
    with puppet.connect(rig, f"zenoh:{daemon.name}@{ep}") as live:
        for pause in (lambda: live.torque(False), lambda: (live.torque(True), live.estop())):
            pause()
            wait_for(lambda: (s := live.published(max_age=2.0)) and s.mode in ("limp", "estop"), "paused", 5.0)
            times = []
            for _ in range(8):
                time.sleep(0.037)                                 # at another phase of the tick each time
                t0 = time.perf_counter()
                live.read_positions()
                times.append(time.perf_counter() - t0)
            times.sort()
            assert times[len(times) // 2] < 0.06, times          # waiting for the tick: ~125 ms median
            assert (s := live.published(max_age=2.0)) and s.status, "state still published while paused"
        live.release()


def test_published_readings_ask_for_what_an_older_daemon_does_not_publish_and_say_unknown_when_stale():
    from puppet.remote.state import DaemonState
    from puppet.studio.readings import PublishedReadings

    asked = []

    class Safety:
        @property
        def ramping(self):
            asked.append("ramping")
            return True

    class Faults:
        @property
        def alarms(self):
            asked.append("alarms")
            return {"j1": "overload"}

    class Live:                                                   # a remote rig as the readings see it
        name, safety, faults = "old", Safety(), Faults()
        state = types.SimpleNamespace(age=lambda: 0.01)
        current = None

        def published(self):
            return self.current
    live = Live()
    readings = PublishedReadings(live)
    assert not readings.known() and readings.engaged() is None and readings.ramping() is None
    assert readings.alarms() == {} and readings.status(["j1"]) == {"j1": {"torque": None}} and asked == []
    live.current = DaemonState(3, time.monotonic(), "idle", False, None, True, None, {"j1": 0.1}, None,
                               {"j1": {"temperature": 30}}, False)
    assert readings.known() and readings.engaged() is False
    assert readings.ramping() is True and readings.alarms() == {"j1": "overload"}
    assert asked == ["ramping", "alarms"]                        # asked, not taken as "no alarm"
    assert readings.status(["j1"]) == {"j1": {"temperature": 30, "torque": None}}   # torque unknown
    assert readings.idle_positions() == {"j1": 0.1} and "ms old" in readings.link()
