"""The in-process simulated buses of a rig: the ONE module of puppet that imports ``firmware_sim``.

``puppet.connect(rig)`` without a port, ``puppet pose`` without ``--port`` and ``puppet sim`` come here.
"""
from __future__ import annotations

import threading
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TextIO

from puppet.errors import BusInitError, ConfigError, UnknownNameError

#: newest traffic records each simulated bus keeps in memory (``SimBus.log_records``, one per instruction
#: packet, two or three a frame): over a minute of streaming at 100 Hz; a ``log`` file keeps everything
KEEP_RECORDS = 20_000

if TYPE_CHECKING:
    from puppet.rig.model import Rig

#: puppet (driver, protocol) -> firmware_sim bus family
SIM_FAMILY = {("dynamixel", 2): "dynamixel2", ("dynamixel", 1): "dynamixel1", ("feetech", "sts"): "feetech",
              ("feetech", "scs"): "feetech"}
TIMINGS = ("instant", "realistic")


class VirtualClock:
    """A clock [s] that only moves when told to (``advance_to``); thread-safe, monotonic."""

    def __init__(self, start: float = 0.0) -> None:
        self._t = float(start)
        self._lock = threading.Lock()

    def __call__(self) -> float:
        return self._t

    def advance_to(self, t: float) -> None:
        """Move the clock forward to ``t`` [s] (never backwards)."""
        with self._lock:
            if t > self._t:
                self._t = float(t)


def _firmware_sim():
    try:
        import firmware_sim
    except ImportError as exc:  # pragma: no cover - firmware_sim ships with puppet
        raise BusInitError(f"the simulator (firmware_sim) is not available: {exc}") from None
    return firmware_sim


def sim_servos(rig: "Rig", bus: str) -> list[tuple[str, int]]:
    """The (model, id) list of one rig bus, for ``firmware_sim.SimBus``."""
    return [(s.model.name, s.id) for s in rig.servos_on(bus)]


def neutral_ticks(rig: "Rig", bus: str) -> dict[int, int]:
    """Servo ID -> the tick where a simulated servo's shaft starts: the rig's rest pose, clamped into the
    servo's range (so a simulated puppet starts where a real one would usually hang)."""
    rest = dict(zip(rig.skeleton.dof_names, map(float, rig.rest())))
    values = rig.servo_values(rest)             # a mimic (follower) DoF's servo: multiplier * leader + offset
    out = {}
    for s in rig.servos_on(bus):
        lo, hi = rig.dof_limits(s.dof)
        v = min(max(values[s.dof], lo), hi)
        out[s.id] = s.mapping.clamp_ticks(s.mapping.to_ticks(v))
    return out


def start_buses(rig: "Rig", buses: list[str] | None = None, *, timing: str = "instant",
                log: str | None = None, clock: Callable[[], float] | None = None,
                factory: bool = False, plugged: bool = True) -> dict[str, Any]:
    """Start one in-process ``firmware_sim.SimBus`` per rig bus with that bus's servos, shafts placed at
    the rest pose (torque off). Each servo's slot is its DoF name (``sim.plug("shoulder_pan")``).

    Args:
        log: a JSON-lines traffic log path (``{bus}`` in it is replaced by the bus name when the rig has
            several buses).
        clock: the simulators' clock [s] (e.g. a :class:`VirtualClock`); default real time.
        factory: every servo starts in factory state (ID 1 at the family's factory baud, factory EEPROM),
            as out of the box: the rig's IDs and bauds are what a setup wizard must write.
        plugged: False: no servo is plugged in at start (``sim.plug(dof)`` one at a time).

    Returns bus name -> SimBus."""
    if timing not in TIMINGS:
        raise ConfigError("<connect>", "timing", f"unknown timing {timing!r}", TIMINGS)
    fs = _firmware_sim()
    out: dict[str, Any] = {}
    names = list(rig.buses) if buses is None else buses
    try:
        for name in names:
            spec = rig.buses[name]
            path = None
            if log:
                path = log.replace("{bus}", name) if "{bus}" in log or len(names) == 1 else f"{log}.{name}"
            kwargs: dict[str, Any] = {"baud": spec.baud, "timing": timing, "log": path,
                                      "keep_records": KEEP_RECORDS, "factory": factory, "plugged": plugged,
                                      "slots": [s.dof for s in rig.servos_on(name)]}
            if clock is not None:
                kwargs["clock"] = clock
            sim = fs.SimBus(servos=sim_servos(rig, name), **kwargs)
            out[name] = sim
            by_id = {s.id: s.dof for s in rig.servos_on(name)}
            for sid, tick in neutral_ticks(rig, name).items():
                sim.servo_at(by_id[sid]).move_to(tick)
    except Exception as exc:
        for sim in out.values():
            sim.close()
        if isinstance(exc, fs.SimError):
            raise BusInitError(f"simulator: {exc}") from None
        raise
    return out


def serve_bus(rig: "Rig", bus: str, *, timing: str = "instant", log: str | None = None,
              factory: bool = False, plugged: bool = True, commands: TextIO | None = None) -> int:
    """``puppet sim``: serve one rig bus on a pty (first stdout line ``port: /dev/pts/N``) until SIGINT or
    SIGTERM; returns the exit status (0). ``commands`` (``puppet sim`` passes stdin): one command a line,
    the grammar of ``python -m firmware_sim`` (``unplug shoulder_pan``, ``plug 3``, ``move wrist 2048``,
    ``silent elbow``, ``clear``, ``drop 1``, ``slots``, ``help``, ...), each answered ``ok: ...`` /
    ``error: ...`` on stdout. ``factory``/``plugged``: as :func:`start_buses`."""
    if bus not in rig.buses:
        raise UnknownNameError("bus", bus, rig.buses)
    sims = start_buses(rig, [bus], timing=timing, log=log, factory=factory, plugged=plugged)
    from firmware_sim.cli import serve
    return int(serve(sims[bus], tcp=None, commands=commands) or 0)
