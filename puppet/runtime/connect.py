"""``connect(rig, port)``: open a rig's buses (the simulator by default) and return a ``LiveRig``."""
from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import TYPE_CHECKING

from puppet.bus import Bus, open_bus
from puppet.bus.port import latency_warning
from puppet.errors import ConfigError, UnknownNameError
from puppet.runtime.live import LiveRig

if TYPE_CHECKING:
    from puppet.rig.model import Rig

RIG_PORTS = "rig"
#: ``port`` prefix of a rig served by ``puppet serve`` (``zenoh:NAME`` or ``zenoh:NAME@ENDPOINT``)
REMOTE_PREFIX = "zenoh:"


def connect(rig: "Rig", port: str | Mapping[str, str] | None = None, *, timing: str = "instant",
            virtual_time: bool = False, log: str | None = None, start: bool = False,
            accept_servo_state: bool = False) -> LiveRig:  # a RemoteLiveRig for ``zenoh:NAME``
    """Connect to a rig's buses and return a ``LiveRig`` (a context manager).

    Args:
        rig: a loaded ``Rig``.
        port: ``None`` -> the in-process simulator with the rig's servos on every bus (the embedded default:
            nothing touches hardware unless asked); ``"rig"`` -> each bus's ``port`` from the rig file (the
            simulator for a bus that has none); a device path or pyserial URL (one-bus rig); or a mapping bus
            name -> port (buses not in it: the simulator).
        timing: simulator timing, ``instant`` or ``realistic`` (simulator only).
        virtual_time: simulator only: the simulators run on a virtual clock the runtime advances
            (``sleep_until`` returns at once), so scripts run faster than real time. Needs ``instant`` timing.
        log: simulator traffic log (JSON lines) path.
        start: run the start-up sequence now (otherwise on ``with`` or on the first frame).
        accept_servo_state: adopt servos whose stored state (offset, direction bit, position limits)
            differs from what the rig and its calibration expect, instead of raising ``ServoStateError``.

    ``port="zenoh:NAME"`` (or ``zenoh:NAME@tcp/HOST:PORT``) returns a ``RemoteLiveRig`` driving the rig served by
    ``puppet serve --name NAME`` (same API and errors; docs/remote.md); ``timing``, ``log`` and
    ``accept_servo_state`` are then the daemon's options, and ``virtual_time`` is refused.

    Raises ``BusInitError`` (port missing or held by another process, servo missing, wrong model),
    ``ServoStateError`` (stored servo state), ``ConfigError`` (bad arguments).
    """
    if isinstance(port, str) and port.startswith(REMOTE_PREFIX):
        if virtual_time:
            raise ConfigError("<connect>", "virtual_time", "virtual time runs on the in-process simulator only, "
                              f"not on a served rig ({port})")
        from puppet.remote.client import connect_remote
        return connect_remote(rig, port)  # type: ignore[return-value]
    if isinstance(port, Mapping):
        for b in port:
            if b not in rig.buses:
                raise UnknownNameError("bus", b, rig.buses)
        ports = {b: port.get(b) for b in rig.buses}
    elif port == RIG_PORTS:
        ports = {b: spec.port for b, spec in rig.buses.items()}
    elif port is not None:
        if len(rig.buses) != 1:
            raise ConfigError(str(rig.path), "buses", f"the rig has {len(rig.buses)} buses: give a mapping "
                              "bus name -> port", list(rig.buses))
        ports = {next(iter(rig.buses)): str(port)}
    else:
        ports = {b: None for b in rig.buses}
    sim_names = [b for b, p in ports.items() if p is None]
    if virtual_time and (len(sim_names) != len(ports)):
        raise ConfigError("<connect>", "virtual_time", "virtual time needs every bus on the simulator")
    if virtual_time and timing != "instant":
        raise ConfigError("<connect>", "virtual_time", f"virtual time needs timing 'instant', got {timing!r}",
                          ["instant"])
    clock = None
    if virtual_time:
        from puppet.simulator import VirtualClock
        clock = VirtualClock()
    simulator = None
    diagnostics: list[str] = []
    buses: dict[str, Bus] = {}
    try:
        if sim_names:
            from puppet.simulator import start_buses
            simulator = start_buses(rig, sim_names, timing=timing, log=log, clock=clock)
            for b in sim_names:
                ports[b] = simulator[b].url
        for b, spec in rig.buses.items():
            p = ports[b]
            assert p is not None            # every simulated bus got its URL above
            warning = latency_warning(p)
            if warning:
                diagnostics.append(warning)
                warnings.warn(warning, stacklevel=2)
            models = {s.id: s.model for s in rig.servos_on(b)}
            buses[b] = open_bus(spec.driver, spec.protocol, p, spec.baud, models, timeout=spec.timeout,
                                retries=spec.retries, name=b)
    except BaseException:
        for bus in buses.values():
            bus.close()
        for sim in (simulator or {}).values():
            sim.close()
        raise
    live = LiveRig(rig, buses, simulator, clock=clock, virtual=virtual_time, diagnostics=diagnostics,
                   accept_servo_state=accept_servo_state)
    if start:
        try:
            live.start()
        except BaseException:
            live.close()
            raise
    return live
