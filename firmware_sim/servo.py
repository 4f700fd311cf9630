"""One simulated servo: its memory image (control table), firmware rules for writes, and physics.

The shaft state is kept in encoder ticks of the physical shaft (``_p``); registers show it through
the model's offset/direction rules. Motion follows closed-form profiles (:mod:`firmware_sim.motion`)
evaluated on the bus clock, so no integration loop runs while nothing talks to the bus.
"""
from __future__ import annotations

import math
import struct
import threading
from collections.abc import Callable
from typing import Any

from firmware_sim import motion
from firmware_sim.errors import SimConfigError, SimError
from firmware_sim.memory import decode, encode
from firmware_sim.tables import ModelSpec, Register

# Condition bits shared by the three families (Dynamixel P2 Hardware Error Status, P1 error byte,
# Feetech status): input voltage, overheating, overload.
VOLTAGE, OVERHEAT, OVERLOAD = 0x01, 0x04, 0x20

#: write-check results (mapped to status errors by each protocol engine)
OK, LENGTH, ACCESS, RANGE, LIMIT = None, "length", "access", "range", "limit"

AMBIENT_C = 25.0
THERMAL_TAU_S = 30.0
THERMAL_STEP_S = 0.05                   # temperature steps: its time constant is 30 s
PUSH_HOLD_S = 0.5

#: bumped whenever a servo's presence on a bus may change (plugged, silent, boot time, ID or baud register):
#: a bus rebuilds its cached rosters (who hears the host, servos by ID) when it differs from theirs
ROSTER_EPOCH = [0]
_ROSTER_REGS = frozenset({"id", "baud_rate"})


class SimServo:
    """A servo on a :class:`~firmware_sim.bus.SimBus` (use ``bus.servo(id)``).

    Public API: ``model``, ``id``, ``family``, ``registers``, ``read``, ``write``, ``read_bytes``,
    ``position``, ``velocity``, ``torque_enabled``, ``hardware_error``, ``push``, ``move_to``.
    """

    big_endian = False
    #: registers the physics writes (``_refresh``); refreshed lazily, when read
    LIVE: tuple[str, ...] = ()

    def __init__(self, spec: ModelSpec, servo_id: int, lock: threading.RLock, now: Callable[[], float],
                 overrides: dict[str, int] | None = None) -> None:
        self.spec = spec
        self._vmax_motor = spec["no_load_rpm"] / 60.0 * spec["ticks_per_rev"]
        self.model = spec.name
        self.family = spec.family
        self.table = spec.table
        self._lock = lock
        self._now = now
        self.mem = bytearray(self.table.end)
        self._order = "big" if self.big_endian else "little"
        self._codec = _codecs(self.table.registers, self.big_endian)
        live = [self.table.by_name[n] for n in self.LIVE if n in self.table.by_name]
        self._live = frozenset(r.name for r in live)
        self._live_lo = min((r.addr for r in live), default=0)
        self._live_hi = max((r.addr + r.size for r in live), default=0)
        self._stale = False              # present values not yet written into ``mem`` (see _fresh)
        self._cache: dict[str, Any] = {}  # decoded values of non-live registers, derived "@..." values
        self._memo: tuple = (None, None, None)   # (t, profile, state) of the last _state(t)
        self._id_addr = self.table.by_name["id"].addr
        for reg in self.table.registers:
            self.mem[reg.addr:reg.addr + reg.size] = encode(reg, reg.default, self.big_endian)
        self._set("id", servo_id)
        t = now()
        self._t = t
        self._t_thermal = t
        self._check_due = True           # conditions to be checked at the next sync (limits changed)
        self._p = float(self._initial_position())
        self._profile: motion.Profile | None = None
        self._temp = AMBIENT_C + 3.0
        self._volts = spec["nominal_voltage"] / 10.0
        self._forced_volts: float | None = None
        self._forced_overheat = False
        self._overload_pending = False
        self._ext_load = 0.0
        self._ext_until = -math.inf
        self._ext_deflect = 0.0
        self._last_rx = t
        self.pending_write: tuple[int, bytes] | None = None     # Reg Write buffer
        self.backup: bytes | None = None
        self.silent = False              # deaf and mute, state kept (``SimBus.silence``)
        self.plugged = True              # False: powered off, off the bus (``SimBus.unplug``)
        self.boot_until = -math.inf      # bus time [s] before which a rebooting servo is still booting
        self.slot = str(servo_id)        # label of the place on the bus (``SimBus(slots=...)``)
        self.configured_id = servo_id    # the ID it was configured with (also in factory state)
        if overrides:
            for name, value in overrides.items():
                if name not in self.table.by_name:
                    raise SimConfigError(f"{self.model} has no register {name!r}; "
                                         f"choose from: {', '.join(self.registers)}")
                try:
                    if name == "present_position":
                        self._p = float(value)
                    else:
                        self._set(name, int(value))
                except (TypeError, ValueError):
                    raise SimConfigError(f"{self.model} id {servo_id}: register {name!r} needs a number "
                                         f"(raw units), got {value!r}") from None
        self.persisted = bytes(self.mem)     # image that survives a power cycle (EEPROM part used)
        self._refresh(t)

    # ------------------------------------------------------------------ public API
    @property
    def silent(self) -> bool:
        """Deaf and mute, state kept (``SimBus.silence``)."""
        return self._silent

    @silent.setter
    def silent(self, on: bool) -> None:
        self._silent = on
        ROSTER_EPOCH[0] += 1

    @property
    def plugged(self) -> bool:
        """False: powered off, off the bus (``SimBus.unplug``)."""
        return self._plugged

    @plugged.setter
    def plugged(self, on: bool) -> None:
        self._plugged = on
        ROSTER_EPOCH[0] += 1

    @property
    def boot_until(self) -> float:
        """Bus time [s] before which a rebooting servo is still booting (deaf and mute)."""
        return self._boot_until

    @boot_until.setter
    def boot_until(self, t: float) -> None:
        self._boot_until = t
        ROSTER_EPOCH[0] += 1

    @property
    def id(self) -> int:
        """Present ID register value."""
        return self.mem[self._id_addr]

    @property
    def registers(self) -> list[str]:
        """Register names of this model in control-table order."""
        return [r.name for r in self.table.registers]

    def read(self, name: str) -> int:
        """Decoded raw value of register ``name`` (after advancing physics to bus time)."""
        with self._lock:
            self.sync(self._now())
            return self._get(self._reg(name).name)

    def write(self, name: str, value: int) -> None:
        """Write a raw value, bypassing protocol checks; firmware side effects (motion) still run."""
        with self._lock:
            t = self._now()
            self.sync(t)
            reg = self._reg(name)
            self._apply(reg.addr, encode(reg, value, self.big_endian), t)
            self._refresh(t)

    def read_bytes(self, addr: int, n: int) -> bytes:
        """Raw memory bytes ``[addr, addr+n)`` (no indirect mapping)."""
        with self._lock:
            self.sync(self._now())
            self._fresh()
            return bytes(self.mem[addr:addr + n])

    @property
    def position(self) -> int:
        """Present position [ticks] as the register shows it."""
        return self.read("present_position")

    @property
    def velocity(self) -> float:
        """Shaft velocity [ticks/s] (register frame)."""
        with self._lock:
            t = self._now()
            self.sync(t)
            return self._direction() * self._state(t)[1]

    @property
    def torque_enabled(self) -> bool:
        """True while the motor holds/moves the shaft."""
        return self.read("torque_enable") == 1

    @property
    def hardware_error(self) -> int:
        """Dynamixel P2: Hardware Error Status; P1 / Feetech: alarm bits (voltage 1, overheat 4, overload 32)."""
        with self._lock:
            self.sync(self._now())
            return self._alarm_bits()

    def push(self, ticks: float) -> None:
        """An external hand: torque off -> the shaft moves by ``ticks`` (register frame, signed);
        torque on -> an external load proportional to ``ticks`` for 0.5 s (100 ticks = 100 %)."""
        with self._lock:
            t = self._now()
            self.sync(t)
            if self._profile is None:
                self._p += self._direction() * float(ticks)
            else:
                self._ext_load = max(-1.5, min(1.5, ticks / 100.0))
                self._ext_deflect = 0.05 * ticks
                self._ext_until = t + PUSH_HOLD_S
                if abs(self._ext_load) >= 1.0:
                    self._overload_pending = True
                    self._check_conditions(t)
            self._refresh(t)

    def move_to(self, ticks: float) -> None:
        """Torque off only: put the shaft where the present position reads ``ticks``."""
        with self._lock:
            t = self._now()
            self.sync(t)
            if self._profile is not None:
                raise SimError(f"servo {self.id}: move_to needs torque off (use push for a force)")
            self._p += self._direction() * (float(ticks) - self._get("present_position"))
            self._refresh(t)

    def __repr__(self) -> str:
        return f"<SimServo {self.model} id={self.id}>"

    # ------------------------------------------------------------------ register helpers
    def _reg(self, name: str) -> Register:
        try:
            return self.table.by_name[name]
        except KeyError:
            raise SimError(f"{self.model} has no register {name!r}; choose from: "
                           f"{', '.join(self.registers)}") from None

    def value_reader(self, addr: int, size: int) -> struct.Struct | None:
        """The precompiled struct that decodes exactly the register at ``addr`` of ``size`` bytes (None: no such
        register, or a sign-magnitude one)."""
        reg = self.table.by_addr.get(addr)
        return self._codec[reg.name][0] if reg is not None and reg.size == size else None

    def value_decoder(self, addr: int, size: int) -> Callable[[bytes], int | str]:
        """bytes -> the decoded value when they are exactly the register at ``addr``, else their hex."""
        reg = self.table.by_addr.get(addr)
        if reg is None or reg.size != size:
            return lambda d: bytes(d).hex()
        reader = self._codec[reg.name][0]
        if reader is not None:
            return lambda d: reader.unpack(d)[0]
        big = self.big_endian
        return lambda d: decode(reg, bytes(d), big)

    def has(self, name: str) -> bool:
        return name in self.table.by_name

    def _get(self, name: str) -> int:
        value = self._cache.get(name)
        if value is not None:
            return value
        live = name in self._live
        if live and self._stale:
            self._fresh()
        reader, _, mask, reg = self._codec[name]
        if reader is not None:
            value = reader.unpack_from(self.mem, reg.addr)[0]
        else:
            value = decode(reg, bytes(self.mem[reg.addr:reg.addr + reg.size]), self.big_endian)
        if not live:
            self._cache[name] = value
        return value

    def _forget(self) -> None:
        """``mem`` was written directly: drop the decoded-value cache."""
        self._cache.clear()
        self._check_due = True
        ROSTER_EPOCH[0] += 1

    def _written(self, names) -> None:
        """Registers ``names`` were written in ``mem``: drop their cached values (and derived ones)."""
        cache = self._cache
        for name in names:
            cache.pop(name, None)
            for key in _DERIVED.get(name, ()):
                cache.pop(key, None)
            if name in _CONDITION_LIMITS:
                self._check_due = True
            if name in _ROSTER_REGS:
                ROSTER_EPOCH[0] += 1

    def _set(self, name: str, value: int) -> None:
        self._cache.pop(name, None)
        if name in _DERIVED:
            for key in _DERIVED[name]:
                self._cache.pop(key, None)
            if name in _ROSTER_REGS:
                ROSTER_EPOCH[0] += 1
        _, writer, mask, reg = self._codec[name]
        if writer is not None:
            writer.pack_into(self.mem, reg.addr, int(value) & mask)
        else:
            self.mem[reg.addr:reg.addr + reg.size] = encode(reg, value, self.big_endian)

    def _fresh(self) -> None:
        """Write the present values (position, velocity, load, ...) of bus time ``_t`` into ``mem`` if the
        physics moved on since they were last written (they are computed only when read)."""
        if self._stale:
            self._stale = False
            self._refresh(self._t)

    def _opt(self, name: str, default: int = 0) -> int:
        return self._get(name) if name in self.table.by_name else default

    # ------------------------------------------------------------------ protocol-facing
    def mem_read(self, addr: int, length: int) -> bytes:
        """Bytes the protocol returns for a read of ``[addr, addr+length)`` (gaps read 0)."""
        if self._stale and addr < self._live_hi and addr + length > self._live_lo:
            self._fresh()
        return bytes(self.mem[addr:addr + length])

    def check_write(self, addr: int, data: bytes) -> str | None:
        """Firmware acceptance of a protocol write: OK (None) or LENGTH/ACCESS/RANGE/LIMIT."""
        raise NotImplementedError

    def protocol_write(self, addr: int, data: bytes, t: float) -> str | None:
        """Check and apply a write received over the bus; returns the check result."""
        self.sync(t)
        err = self.check_write(addr, data)
        if err is None:
            self._apply(addr, data, t)
            self._stale = True
        return err

    def note_rx(self, t: float) -> None:
        """The servo heard a valid instruction packet (bus watchdog; physics otherwise advances lazily)."""
        if self._watchdog_armed():
            self.sync(t)
        self._last_rx = t

    def _watchdog_armed(self) -> bool:
        return False

    def host_baud(self) -> int:
        """The baud this servo listens at (from its baud_rate register)."""
        baud = self._cache.get("@baud")
        if baud is None:
            baud = self._baud_of_register()
            self._cache["@baud"] = baud
        return baud

    def _baud_of_register(self) -> int:
        return self.spec["baud_table"].get(self._get("baud_rate"), 0)

    def rdt(self) -> float:
        """Return Delay Time [s]."""
        return self._opt("return_delay_time") * 2e-6

    def status_error(self) -> int:
        """Error bits every status packet carries (family specific)."""
        raise NotImplementedError

    def boot_time(self) -> float:
        """Seconds from power-on/reboot until the firmware hears the bus again (model data)."""
        return float(self.spec.facts.get("boot_time_s", 0.0))

    def hears(self, t: float) -> bool:
        """True when the servo is on the bus, powered, booted and not silenced at bus time ``t`` [s]."""
        return self.plugged and not self.silent and t >= self.boot_until

    def reboot(self, t: float) -> None:
        """Power-cycle semantics: RAM back to defaults, torque off, errors cleared; the servo is deaf
        and mute for its boot time (``boot_time()``) from ``t``."""
        self.sync(t)
        self.boot_until = t + self.boot_time()
        eeprom_end = self.spec["eeprom_end"]
        keep = self._eeprom_after_reboot()
        self._forget()
        for reg in self.table.registers:
            if reg.addr >= eeprom_end:
                self.mem[reg.addr:reg.addr + reg.size] = encode(reg, reg.default, self.big_endian)
        self.mem[:eeprom_end] = keep[:eeprom_end]
        self._profile = None
        self._overload_pending = False
        self.pending_write = None
        self._ext_until = -math.inf
        self._after_reboot(t)
        self._refresh(t)

    def power_off(self, t: float) -> None:
        """Power removed: the motor goes limp, RAM is lost (restored to defaults at the next power-on)."""
        self.sync(t)
        if self._profile is not None:
            self._limp(t)
        self._set("torque_enable", 0)
        self.pending_write = None
        self._refresh(t)

    def factory_reset(self, t: float, keep: tuple[str, ...] = ()) -> None:
        """Every item back to its default except ``keep`` (e.g. ("id", "baud_rate")), then reboot."""
        saved = {name: self._get(name) for name in keep}
        for reg in self.table.registers:
            self.mem[reg.addr:reg.addr + reg.size] = encode(reg, reg.default, self.big_endian)
        self._forget()
        for name, value in saved.items():
            self._set(name, value)
        self.persisted = bytes(self.mem)
        self.reboot(t)

    def clear_multi_turn(self, t: float) -> None:
        """Dynamixel Clear (0x10) / Feetech Reset (0x0A): bring the shaft's multi-turn count back into
        one turn (0..4095 ticks); a torqued shaft holds there and Goal Position follows."""
        p = self._state(t)[0] % 4096
        self._p = p
        if self._profile is not None:
            self._profile = motion.Profile(t, p)
        self._refresh(t)
        self._set("goal_position", self._get("present_position"))

    def _eeprom_after_reboot(self) -> bytes:
        return bytes(self.mem)

    def _after_reboot(self, t: float) -> None:
        pass

    # ------------------------------------------------------------------ physics
    def _initial_position(self) -> float:
        lo, hi = self.spec.facts.get("position_range", (0, 4095))
        return (lo + hi + 1) // 2

    def _direction(self) -> int:
        return 1

    def _state(self, t: float) -> tuple[float, float, float]:
        prof = self._profile
        if prof is None:
            return self._p, 0.0, 0.0
        memo = self._memo
        if memo[0] == t and memo[1] is prof:
            return memo[2]
        state = prof.state(t)
        self._memo = (t, prof, state)
        return state

    def _max_speed(self) -> float:
        """No-load speed [ticks/s]."""
        return self._vmax_motor

    def _hold(self, t: float) -> None:
        p, _, _ = self._state(t)
        self._p = p
        self._profile = motion.Profile(t, p)

    def _limp(self, t: float) -> None:
        p, _, _ = self._state(t)
        self._p = p
        self._profile = None

    def sync(self, t: float) -> None:
        """Advance physics to bus time ``t`` [s] and refresh the present-value registers."""
        if t <= self._t:
            return
        if (self._cache.get("@hot") or self._hot())[0] > 0:    # an armed Bus Watchdog: its hook first
            self._before_sync(t)
        prof = self._profile
        if prof is not None:
            memo = self._memo                          # _state(t), inlined: once per servo and packet
            if memo[0] == t and memo[1] is prof:
                p = memo[2][0]
            else:
                state = prof.state(t)
                self._memo = (t, prof, state)
                p = state[0]
            self._p = p
            if prof.segments and t >= prof._end and prof.v_end == 0.0:    # the move is over: hold
                self._profile = motion.Profile(t, p, [], 0.0, prof.kind)
        self._t = t
        dt = t - self._t_thermal
        if dt >= THERMAL_STEP_S or self._check_due:
            self._check_due = False
            # temperature (tau 30 s) and the conditions it drives: integrated in steps of >= THERMAL_STEP_S; forced
            # conditions (faults, a hand's overload) are checked at once where they are set
            load = self._load(t)
            target = AMBIENT_C + 3.0 + 20.0 * load * load
            self._temp += (target - self._temp) * (1.0 - math.exp(-dt / THERMAL_TAU_S))
            self._t_thermal = t
            self._check_conditions(t)
        self._stale = True

    def _before_sync(self, t: float) -> None:
        pass

    def _hot(self) -> tuple[int, ...]:
        """Registers every frame-loop packet consults, cached in ``_cache["@hot"]``; the first is the Bus
        Watchdog (0: none on this family)."""
        hot = self._cache["@hot"] = (0,)
        return hot

    def _load(self, t: float) -> float:
        """Load as a fraction of stall torque (signed)."""
        _, v, a = self._state(t)
        vmax = self._max_speed()
        load = 0.3 * a / (vmax / 0.05) + (0.05 * (1 if v > 0 else -1) if v else 0.0)
        if t < self._ext_until:
            load += self._ext_load
        return max(-1.0, min(1.0, load))

    def conditions(self, t: float) -> int:
        """Live fault conditions (VOLTAGE | OVERHEAT | OVERLOAD bits)."""
        bits = 0
        volts = self._present_volts()
        lo, hi = self._voltage_limits()
        if not lo <= volts <= hi:
            bits |= VOLTAGE
        if self._forced_overheat:
            self._temp = max(self._temp, self._temp_limit() + 2.0)
        if self._temp > self._temp_limit():
            bits |= OVERHEAT
        if self._overload_pending:
            bits |= OVERLOAD
        return bits

    def _voltage_limits(self) -> tuple[float, float]:
        raise NotImplementedError

    def _temp_limit(self) -> float:
        raise NotImplementedError

    def _check_conditions(self, t: float) -> None:
        raise NotImplementedError

    def _alarm_bits(self) -> int:
        raise NotImplementedError

    def _refresh(self, t: float) -> None:
        raise NotImplementedError

    def _apply(self, addr: int, data: bytes, t: float) -> None:
        """Write ``data`` at ``addr`` (already accepted) and run the firmware side effects."""
        raise NotImplementedError

    # fault hooks used by the bus
    def force_overload(self, t: float) -> None:
        self.sync(t)
        self._overload_pending = True
        self._check_conditions(t)
        self._refresh(t)

    def force_overheat(self, on: bool, t: float) -> None:
        self.sync(t)
        self._forced_overheat = on
        if not on:
            self._temp = min(self._temp, AMBIENT_C + 3.0)
        self._check_conditions(t)
        self._refresh(t)

    def force_voltage(self, volts: float | None, t: float) -> None:
        self.sync(t)
        self._forced_volts = volts
        self._check_conditions(t)
        self._refresh(t)

    def _present_volts(self) -> float:
        return self._forced_volts if self._forced_volts is not None else self._volts


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


_FORMATS = {1: "B", 2: "H", 4: "I"}
#: registers whose change may start or end a fault condition (checked at the next sync)
_CONDITION_LIMITS = frozenset({"shutdown", "min_voltage_limit", "max_voltage_limit", "temperature_limit",
                               "max_input_voltage", "min_input_voltage", "max_temperature_limit",
                               "unloading_condition", "alarm_led"})
#: register -> the cached derived values ("@...") computed from it
_DERIVED: dict[str, tuple[str, ...]] = {
    "drive_mode": ("@frame", "@motion", "@plan"), "homing_offset": ("@frame", "@plan"),
    "operating_mode": ("@frame", "@hot", "@plan"), "moving_threshold": ("@frame", "@plan"),
    "profile_velocity": ("@motion", "@plan"), "profile_acceleration": ("@motion", "@plan"),
    "acceleration_limit": ("@motion", "@plan"), "velocity_limit": ("@motion", "@plan"),
    "status_return_level": ("@hot",),
    "min_voltage_limit": ("@volts",), "max_voltage_limit": ("@volts",), "baud_rate": ("@baud",), "id": (),
    "bus_watchdog": ("@hot",), "min_position_limit": ("@hot",), "max_position_limit": ("@hot",),
    "hardware_error_status": ("@hot",)}


def _codecs(registers, big_endian: bool) -> dict[str, tuple[struct.Struct | None, struct.Struct | None, int, Register]]:
    """name -> (reader, writer, mask, register): precompiled structs for the plain integer encodings
    (unsigned and two's complement); None for sign-magnitude (``memory.decode``/``encode``)."""
    order = ">" if big_endian else "<"
    out: dict[str, tuple[struct.Struct | None, struct.Struct | None, int, Register]] = {}
    for reg in registers:
        fmt = _FORMATS.get(reg.size)
        if fmt is None or reg.sign not in ("-", "2c"):
            out[reg.name] = (None, None, 0, reg)
            continue
        reader = struct.Struct(order + (fmt.lower() if reg.sign == "2c" else fmt))
        out[reg.name] = (reader, struct.Struct(order + fmt), (1 << (8 * reg.size)) - 1, reg)
    return out
