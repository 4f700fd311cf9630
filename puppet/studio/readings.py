"""What the studio's control loop reads about the rig each frame (e-stop, ramp, alarms) and every second
(status, torque), from a local ``LiveRig`` or from a remote rig's published state.

* ``LocalReadings``: reads the rig directly — the safety layer's flags, ``faults.alarms``, ``status()`` and
  one group read of Torque Enable per bus.
* ``PublishedReadings``: a remote rig (``zenoh:NAME``): everything comes from the daemon's newest state
  message (``RemoteLiveRig.published``), so the frame path makes no Zenoh query. With no state within
  ``STATE_MAX_AGE`` every reading is unknown (``None``), and ``link`` says so. A field an older daemon does
  not publish (``ramping``, ``alarms``) is asked for by query instead.

Units: joint values [rad or m].
"""
from __future__ import annotations

from typing import Any

from puppet.errors import PuppetError


class LocalReadings:
    """Direct reads of ``live`` (a ``LiveRig`` in this process)."""

    def __init__(self, live: Any, rig: Any) -> None:
        self.live, self.rig = live, rig

    def known(self) -> bool:
        """Whether the rig's state is known now (a local rig: always; nothing is read)."""
        return True

    def engaged(self) -> bool | None:
        """The e-stop is latched (None: unknown)."""
        return bool(self.live.safety.engaged)

    def ramping(self) -> bool | None:
        """The start-up / re-arm ramp is running (None: unknown)."""
        return bool(self.live.safety.ramping)

    def alarms(self) -> dict[str, str]:
        """DoF -> the rig's last alarm text."""
        return dict(self.live.faults.alarms)

    def idle_positions(self) -> dict[str, float]:
        """Present positions while no frame goes out (e-stop, limp) [rad or m]; a DoF that does not answer
        is left out."""
        return dict(self.live.read_positions(strict=False))

    def status(self, dofs: list[str]) -> dict[str, dict[str, Any]]:
        """DoF -> status fields (``LiveRig.status``) plus ``torque`` (bool, None: not read)."""
        try:
            status = self.live.status()
        except PuppetError as exc:
            status = {d: {"error": str(exc)} for d in dofs}
        torque = self._torque()
        for d, v in status.items():
            v["torque"] = torque.get(d)
        return status

    def _torque(self) -> dict[str, bool]:
        """DoF -> torque on, one group read of Torque Enable per bus (a read: no goal, no state change)."""
        out: dict[str, bool] = {}
        for name, bus in self.live.buses.items():
            ids = {s.id: s.dof for s in self.rig.servos_on(name)}
            try:
                res = bus.sync_read("torque_enable", list(ids))
            except PuppetError:
                continue
            out.update({ids[sid]: bool(v) for sid, v in res.values.items()})
        return out

    def link(self) -> str:
        """How fresh these readings are ("" for a local rig: read now)."""
        return ""


class PublishedReadings:
    """The readings of a remote rig, from its daemon's published state (no query)."""

    def __init__(self, live: Any) -> None:
        self.live = live

    def known(self) -> bool:
        """Whether a state message arrived within ``STATE_MAX_AGE``."""
        return self.live.published() is not None

    def engaged(self) -> bool | None:
        st = self.live.published()
        return None if st is None else st.engaged

    def ramping(self) -> bool | None:
        st = self.live.published()
        if st is not None and st.ramping is None:     # a daemon that does not publish it: ask (one query)
            return bool(self.live.safety.ramping)
        return None if st is None else st.ramping

    def alarms(self) -> dict[str, str]:
        st = self.live.published()
        if st is not None and st.alarms is None:      # a daemon that does not publish them: ask (one query)
            return dict(self.live.faults.alarms)
        return {} if st is None else dict(st.alarms or {})

    def idle_positions(self) -> dict[str, float]:
        st = self.live.published()
        return {} if st is None else dict(st.positions)

    def status(self, dofs: list[str]) -> dict[str, dict[str, Any]]:
        """DoF -> the daemon's status fields and ``torque``; all unknown (None) when the state is stale."""
        st = self.live.published()
        if st is None:
            return {d: {"torque": None} for d in dofs}
        return {d: {"torque": None, **st.status.get(d, {})} for d in dofs}

    def link(self) -> str:
        age = self.live.state.age()
        name = self.live.name
        if self.live.published() is None:
            return (f"daemon {name!r}: no state received" if age == float("inf") else
                    f"daemon {name!r}: no state for {age:.1f} s (e-stop, alarms, torque unknown)")
        return f"daemon {name!r}: state {age * 1e3:.0f} ms old"


def readings_for(live: Any, rig: Any) -> LocalReadings | PublishedReadings:
    """``PublishedReadings`` for a remote rig (one with ``published``), else ``LocalReadings``."""
    return PublishedReadings(live) if callable(getattr(live, "published", None)) else LocalReadings(live, rig)
