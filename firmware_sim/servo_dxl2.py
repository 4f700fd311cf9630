"""Dynamixel X / MX(2.0) firmware rules (Protocol 2.0 control table)."""
from __future__ import annotations

import math
import struct

from firmware_sim import motion
from firmware_sim.memory import decode
from firmware_sim.servo import ACCESS, LENGTH, LIMIT, RANGE, SimServo, _clip

GOALS = ("goal_pwm", "goal_current", "goal_velocity", "goal_position")
#: realtime_tick(120) moving moving_status present_pwm present_load|current present_velocity present_position
#: velocity_trajectory position_trajectory present_input_voltage present_temperature(146)
_LIVE_BLOCK = struct.Struct("<HBBhhiiiiHB")
_TIME_BASED = object()
_I32 = struct.Struct("<i")
_GOAL_ADDR = 116
POSITION_MODES = (3, 4, 5)
_PROFILE_BITS = {"trapezoid": 0x30, "triangle": 0x20, "rectangle": 0x10, "step": 0x00, "velocity": 0x30}


class DxlServo(SimServo):
    """Dynamixel Protocol 2.0 servo (XL330-M288, XL430-W250, XM430-W350, MX-28)."""

    LIVE = ("present_position", "position_trajectory", "present_velocity", "velocity_trajectory", "moving",
            "moving_status", "present_pwm", "present_load", "present_current", "realtime_tick",
            "present_input_voltage", "present_temperature", "registered_instruction")

    def __init__(self, *args, **kwargs) -> None:
        self._indirect: dict[int, int] = {}
        self._indirect_lo = 1 << 30
        spec = args[0]
        self._reg_instr_addr = spec.table.by_name["registered_instruction"].addr
        self._load_scale = 1000.0 if "present_load" in spec.table.by_name else \
            spec["stall_current_ma"] / spec["current_unit_ma"]
        self.fast_read = bool(spec["fast_read"])         # answers Fast Sync/Bulk Read
        super().__init__(*args, **kwargs)
        self._index_indirect()

    # ---------------------------------------------------------------- indirect addressing
    def _index_indirect(self) -> None:
        """Map Indirect Data byte address -> its Indirect Address register."""
        self._indirect = {}
        self._indirect_lo = 1 << 30
        for reg in self.table.registers:
            if reg.name.startswith("indirect_data_"):
                k = reg.name.rsplit("_", 1)[1]
                self._indirect[reg.addr] = self.table.by_name[f"indirect_address_{k}"].addr
                self._indirect_lo = min(self._indirect_lo, reg.addr)

    def _target(self, data_addr: int) -> int:
        a = self._indirect[data_addr]
        return int.from_bytes(self.mem[a:a + 2], "little")

    def mem_read(self, addr: int, length: int) -> bytes:
        if self._stale and (addr < self._live_hi and addr + length > self._live_lo
                            or addr + length > self._indirect_lo):
            if addr == 132 and length == 4:              # Present Position alone: the frame loop's read
                t = self._t                              # (_present_position(t), inlined)
                d, offset, _, _ = self._cache.get("@frame") or self._frame()
                prof = self._profile
                if prof is None:
                    p = self._p
                else:
                    memo = self._memo
                    p = memo[2][0] if memo[0] == t and memo[1] is prof else self._state(t)[0]
                return _I32.pack(int(round(d * p + offset + (self._ext_deflect if t < self._ext_until else 0.0))))
            self._fresh()
        out = bytearray(self.mem[addr:addr + length])
        if self._indirect:
            for i in range(length):
                a = addr + i
                if a in self._indirect:
                    tgt = self._target(a)
                    out[i] = self.mem[tgt] if 0 <= tgt < len(self.mem) else 0
        return bytes(out)

    def protocol_write(self, addr: int, data: bytes, t: float) -> str | None:
        if addr == _GOAL_ADDR and len(data) == 4 and self._profile is not None \
                and self._indirect_lo >= _GOAL_ADDR + 4:
            # the frame loop's Goal Position write on a torqued servo: the checks and effects of the general
            # path (check_write, _apply, _on_write), without its generality; the new profile starts from the
            # analytic state at t, the rest of the physics catches up at the next sync (an armed Bus Watchdog
            # was already synced on reception)
            cache = self._cache
            value = _I32.unpack(data)[0]
            wd, mode, lo, hi, _, _ = cache.get("@hot") or self._hot()
            if not -1048575 <= value <= 1048575 or wd == -1:
                return RANGE
            if mode == 3 and not lo <= value <= hi:
                return LIMIT
            self.mem[_GOAL_ADDR:_GOAL_ADDR + 4] = data
            cache["goal_position"] = value
            plan = cache.get("@plan")
            if plan is None:
                plan = self._plan_limits()
            if plan and mode in POSITION_MODES:            # _move, for a velocity-based position profile
                d, offset, vmax, amax = plan
                prof = self._profile
                memo = self._memo
                p, v, _ = memo[2] if memo[0] == t and memo[1] is prof else prof.state(t)
                self._profile = motion.plan_position(t, p, v, d * (value - offset), vmax, amax)
            else:
                self._move(t, mode, value)
            self._stale = True
            return None
        return super().protocol_write(addr, data, t)

    # ---------------------------------------------------------------- write rules
    def check_write(self, addr: int, data: bytes) -> str | None:
        end = addr + len(data)
        if addr < 0 or end > self.table.end:
            return ACCESS
        regs = self.table.overlapping(addr, len(data))
        for reg in regs:
            if reg.addr < addr or reg.addr + reg.size > end:
                return LENGTH
        if sum(reg.size for reg in regs) != len(data):
            return ACCESS                                # a reserved (undefined) address is touched
        torque = self._get("torque_enable")
        for reg in regs:
            if not reg.writable:
                return ACCESS
            if reg.eeprom and torque:
                return ACCESS
        for reg in regs:
            if reg.name.startswith("indirect_data_"):
                tgt = self.table.owner(self._target(reg.addr))
                if tgt is None or not tgt.writable or (tgt.eeprom and torque):
                    return ACCESS
                continue
            value = decode(reg, data[reg.addr - addr:reg.addr - addr + reg.size])
            if not reg.in_range(value):
                return RANGE
            if reg.name in GOALS and self._get("bus_watchdog") == -1:
                return RANGE
            err = self._check_limit(reg.name, value)
            if err:
                return err
        return None

    def _check_limit(self, name: str, value: int) -> str | None:
        mode = self._get("operating_mode")
        if name == "goal_position" and mode == 3:
            if not self._get("min_position_limit") <= value <= self._get("max_position_limit"):
                return LIMIT
        elif (name == "goal_velocity" and abs(value) > self._get("velocity_limit")
              or name == "goal_pwm" and abs(value) > self._get("pwm_limit")
              or name == "goal_current" and abs(value) > self._get("current_limit")
              or name == "profile_acceleration" and self.has("acceleration_limit")
              and value > self._get("acceleration_limit")):
            return LIMIT
        return None

    def _apply(self, addr: int, data: bytes, t: float) -> None:
        touched: list[str] = []
        if addr + len(data) <= self._indirect_lo:          # no indirect data: one slice
            self.mem[addr:addr + len(data)] = data
            touched = [r.name for r in self.table.overlapping(addr, len(data))]
            data = b""
        for i, b in enumerate(data):
            a = addr + i
            if a in self._indirect:
                tgt = self._target(a)
                if 0 <= tgt < len(self.mem):
                    self.mem[tgt] = b
                    reg = self.table.owner(tgt)
                else:
                    reg = None
            else:
                self.mem[a] = b
                reg = self.table.owner(a)
            if reg is not None and reg.name not in touched:
                touched.append(reg.name)
        self._written(touched)
        # torque changes first, then goals (a packet may carry both through indirect data)
        for name in sorted(touched, key=lambda n: n != "torque_enable"):
            self._on_write(name, t)

    def _on_write(self, name: str, t: float) -> None:
        if name == "torque_enable":
            on = self._get("torque_enable") == 1
            if on and self._profile is None:
                if self._get("hardware_error_status"):
                    self._set("torque_enable", 0)       # a latched error keeps the motor off
                    return
                if self._get("operating_mode") == 3:
                    self._p = self._p % 4096 if self._direction() > 0 else self._p
                self._hold(t)
                self._refresh(t)
                self._set("goal_position", self._get("present_position"))
            elif not on and self._profile is not None:
                self._limp(t)
        elif name in ("goal_position", "goal_velocity", "goal_pwm", "goal_current"):
            if self._profile is None and self._get("drive_mode") & 8 and self.spec["torque_on_goal_update"] \
                    and not self._get("hardware_error_status"):
                self._set("torque_enable", 1)           # Drive Mode bit 3: torque on by goal update
                self._hold(t)
            self._move(t)
        elif name == "operating_mode":
            self._set("profile_velocity", 0)
            self._set("profile_acceleration", 0)
            self._set("goal_pwm", self._get("pwm_limit"))
            if self.has("current_limit"):
                self._set("goal_current", self._get("current_limit"))
        elif name == "bus_watchdog":
            self._last_rx = t
        elif name.startswith("indirect_address_"):
            self._index_indirect()

    # ---------------------------------------------------------------- motion
    def _direction(self) -> int:
        return -1 if self._get("drive_mode") & 1 else 1

    def _homing_offset(self) -> int:
        """Homing Offset in effect: in Position mode (3) only offsets within +-1024 apply, others are
        ignored (e-Manual, Homing Offset)."""
        offset = self._get("homing_offset")
        if self._get("operating_mode") == 3 and abs(offset) > 1024:
            return 0
        return offset

    def _vel_unit(self) -> float:
        return self.spec["velocity_unit"]

    def _hot(self) -> tuple[int, int, int, int, int, int]:
        """(Bus Watchdog, Operating Mode, Min/Max Position Limit, Hardware Error Status, Status Return Level):
        the registers the frame loop's packets consult for every servo, cached until one of them is written."""
        g = self._get
        hot = (g("bus_watchdog"), g("operating_mode"), g("min_position_limit"), g("max_position_limit"),
               g("hardware_error_status"), g("status_return_level"))
        self._cache["@hot"] = hot
        return hot

    def _plan_limits(self):
        """(direction, Homing Offset in effect, vmax, amax) of a velocity-based position profile, as ``_move``
        computes them; False for a time-based one. Cached until a register they come from is written."""
        limits = self._cache.get("@motion")
        if limits is None:
            limits = self._cache["@motion"] = self._position_limits()
        if limits is _TIME_BASED:
            plan = False
        else:
            d, offset, _, _ = self._frame()
            vmax, amax = limits
            plan = (d, offset, vmax if vmax > 0 else self._vmax_motor, amax)
        self._cache["@plan"] = plan
        return plan

    def note_rx(self, t: float) -> None:
        if (self._cache.get("@hot") or self._hot())[0] > 0:     # an armed Bus Watchdog: physics up to now
            self.sync(t)
        self._last_rx = t

    def _move(self, t: float, mode: int | None = None, goal_value: int | None = None) -> None:
        """Plan the motion from the state at ``t`` to the goals (``mode``/``goal_value``: the Operating Mode
        and Goal Position, if the caller has them at hand)."""
        if self._profile is None:
            return
        if mode is None:
            mode = self._get("operating_mode")
        p, v, _ = self._state(t)
        vmax_motor = self._vmax_motor
        if mode in POSITION_MODES:
            d, offset, _, _ = self._frame()
            goal = d * ((self._get("goal_position") if goal_value is None else goal_value) - offset)
            limits = self._cache.get("@motion")
            if limits is None:
                limits = self._position_limits()
                self._cache["@motion"] = limits
            if limits is _TIME_BASED:
                vmax, amax = motion.time_based_limits(goal - p, self._get("profile_velocity"),
                                                      self._get("profile_acceleration"))
                vlim = self._get("velocity_limit") * self._vel_unit()
                vmax = min(vmax, vmax_motor, vlim if vlim > 0 else math.inf)
            else:
                vmax, amax = limits
            if vmax <= 0:
                vmax = vmax_motor
            self._profile = motion.plan_position(t, p, v, goal, vmax, amax)
        else:
            if mode == 1:
                target = self._get("goal_velocity") * self._vel_unit()
            elif mode == 16:
                target = self._get("goal_pwm") / 885.0 * vmax_motor
            else:                                    # current mode: speed follows commanded torque
                target = self._get("goal_current") / max(1, self._opt("current_limit", 1)) * vmax_motor
            target = self._direction() * _clip(target, -vmax_motor, vmax_motor)
            pa = self._get("profile_acceleration")
            amax = pa * self.spec["accel_unit"] if pa else math.inf
            self._profile = motion.plan_velocity(t, p, v, target, amax)

    def _position_limits(self):
        """(vmax [ticks/s], amax [ticks/s^2]) of a velocity-based position profile, or _TIME_BASED."""
        if self._get("drive_mode") & 4:
            return _TIME_BASED
        pv, pa = self._get("profile_velocity"), self._get("profile_acceleration")
        vmax = pv * self._vel_unit() if pv else math.inf
        amax = pa * self.spec["accel_unit"] if pa else math.inf
        if self.has("acceleration_limit") and math.isinf(amax):
            amax = self._get("acceleration_limit") * self.spec["accel_unit"] or math.inf
        vlim = self._get("velocity_limit") * self._vel_unit()
        return min(vmax, self._vmax_motor, vlim if vlim > 0 else math.inf), amax

    def _stop(self, t: float) -> None:
        """Decelerate to rest (bus watchdog)."""
        if self._profile is None:
            return
        p, v, _ = self._state(t)
        pa = self._get("profile_acceleration")
        amax = pa * self.spec["accel_unit"] if pa else math.inf
        self._profile = motion.plan_velocity(t, p, v, 0.0, amax)

    def _watchdog_armed(self) -> bool:
        return (self._cache.get("@hot") or self._hot())[0] > 0

    def _before_sync(self, t: float) -> None:
        wd = (self._cache.get("@hot") or self._hot())[0]
        if wd > 0 and self._profile is not None:
            deadline = self._last_rx + wd * 0.020
            if deadline <= t:
                self._stop(max(deadline, self._t))
                self._set("bus_watchdog", -1)

    # ---------------------------------------------------------------- conditions
    def _voltage_limits(self) -> tuple[float, float]:
        lim = self._cache.get("@volts")
        if lim is None:
            lim = self._get("min_voltage_limit") / 10.0, self._get("max_voltage_limit") / 10.0
            self._cache["@volts"] = lim
        return lim

    def _temp_limit(self) -> float:
        return float(self._get("temperature_limit"))

    def _check_conditions(self, t: float) -> None:
        bits = self.conditions(t) & self._get("shutdown")
        if bits:
            self._set("hardware_error_status", self._get("hardware_error_status") | bits)
            if self._profile is not None:
                self._limp(t)
            self._set("torque_enable", 0)
        self._overload_pending = False if bits & 0x20 else self._overload_pending

    def _alarm_bits(self) -> int:
        return self._get("hardware_error_status")

    def status_error(self) -> int:
        return 0x80 if (self._cache.get("@hot") or self._hot())[4] else 0

    # ---------------------------------------------------------------- present values
    def _refresh(self, t: float) -> None:
        self._stale = False
        prof = self._profile
        p, v, a = self._state(t)
        d, offset, vu, moving_threshold = self._frame()
        deflect = self._ext_deflect if t < self._ext_until else 0.0
        present = int(round(d * p + offset + deflect))
        pv = int(round(d * v / vu))
        running = prof is not None and prof.running(t)
        moving = 1 if running or abs(pv) > moving_threshold else 0
        status = 0
        if prof is not None:
            if running:
                status = 0x02 | _PROFILE_BITS.get(prof.kind, 0)
            elif abs(self._get("goal_position") - present) <= 1:
                status = 0x01
        load = self._load(t) * d
        vmax = self._vmax_motor
        pwm = int(round(_clip(load * 885 + 0.6 * 885 * d * v / vmax, -885, 885))) if prof is not None else 0
        load_raw = int(round(load * self._load_scale))
        # 120 realtime_tick .. 146 present_temperature: one contiguous block, same layout on every model
        _LIVE_BLOCK.pack_into(self.mem, 120, int(t * 1000) % 32768, moving, status, pwm, load_raw, pv, present,
                              pv, present, int(round(self._present_volts() * 10)), int(round(self._temp)) & 0xFF)
        self.mem[self._reg_instr_addr] = 1 if self.pending_write else 0

    def _present_position(self, t: float) -> int:
        """Present Position [ticks] at ``t`` as ``_refresh`` writes it."""
        d, offset, _, _ = self._cache.get("@frame") or self._frame()
        deflect = self._ext_deflect if t < self._ext_until else 0.0
        prof = self._profile
        if prof is None:
            p = self._p
        else:
            memo = self._memo
            p = memo[2][0] if memo[0] == t and memo[1] is prof else self._state(t)[0]
        return int(round(d * p + offset + deflect))

    def _frame(self) -> tuple[int, int, float, int]:
        """(direction, Homing Offset in effect, velocity unit, Moving Threshold), cached until a write."""
        frame = self._cache.get("@frame")
        if frame is None:
            frame = (self._direction(), self._homing_offset(), self._vel_unit(), self._get("moving_threshold"))
            self._cache["@frame"] = frame
        return frame

    def _after_reboot(self, t: float) -> None:
        self._p = self._p % 4096 if self._get("operating_mode") == 3 else self._p
        self._last_rx = t
        self._refresh(t)
        self._set("goal_position", self._get("present_position"))
        if self._opt("startup_configuration") & 1:     # bit 0: torque on at boot
            self._set("torque_enable", 1)
            self._hold(t)

    def restore_backup(self, t: float) -> None:
        """Control Table Backup restore: EEPROM from the backup image, then reboot."""
        if self.backup is not None:
            eeprom_end = self.spec["eeprom_end"]
            self.mem[:eeprom_end] = self.backup[:eeprom_end]
            self._forget()
        self.reboot(t)
