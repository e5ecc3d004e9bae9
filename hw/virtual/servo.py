"""One virtual X-series servo: its control table and the rules the real firmware applies.

- EEPROM items are writable only with Torque Enable = 0 (else Access Error); read-only
  items are refused (Access Error); values outside an item's range are refused (Data
  Range Error); a write that covers only part of an item is refused (Data Length Error).
  A refused write changes nothing.
- Present Position = Homing Offset + shaft (normal) or 4096 − shaft (Drive Mode bit 0,
  reverse), so 2048 stays 2048; Goal Position maps back the same way, clamped to the
  Min/Max Position Limit in position mode.
- Hardware errors set Hardware Error Status and the Alert bit of every status packet;
  those in Shutdown cut the torque, and only Reboot clears them.
- Bus Watchdog (unit 20 ms): when no packet for this servo arrives in time, the servo
  stops where it is, Bus Watchdog reads 0xFF and goal writes are refused (Data Range
  Error) until the host writes 0 to it.
"""

from __future__ import annotations

import math

from hw import protocol as p
from hw.control_table import (
    BUS_WATCHDOG_UNIT_S,
    CENTER_TICK,
    EXTENDED_POSITION_MODE,
    HOMING_VALID,
    INDIRECT_SLOTS,
    POSITION_MODE,
    TICKS_PER_TURN,
    VELOCITY_UNIT_RPM,
    WATCHDOG_TRIPPED,
    ServoModel,
    indirect_addresses,
)
from hw.servo_physics import Firmware
from hw.virtual.plant import ServoPlant

GOALS = ("goal_position", "goal_velocity", "goal_pwm", "goal_current")
CLEAR_MULTI_TURN = bytes([0x01, 0x44, 0x58, 0x4C, 0x22])  # option 1 and its fixed key
TIME_BASED = 0x04  # Drive Mode bit 2: time-based profile
STARTUP_TORQUE_ON = 0x01  # Startup Configuration(60) bit 0
ACCELERATION_UNIT_RPM2 = 214.577  # Profile Acceleration's unit, rev/min²
# Indirect Data address -> its slot number (hw/control_table.py indirect_addresses)
INDIRECT_DATA = {indirect_addresses(n)[1]: n for n in range(1, INDIRECT_SLOTS + 1)}
# In-Position: the e-Manual says "smaller than a predefined value" without the value; we
# take 10 pulses (0.9°), about the firmware's default Moving Threshold in position terms.
IN_POSITION_TICKS = 10


class VirtualServo:
    def __init__(self, key: int, dxl_id: int, model: ServoModel, plant: ServoPlant,
                 shaft_ticks: float = CENTER_TICK):
        self.key, self.model, self.plant = key, model, plant
        self.mem = bytearray(model.table_size)
        self.registered: tuple[int, bytes] | None = None
        self.last_contact: float | None = None
        self.booted: float | None = None  # on the chain's clock, set at its first tick
        self.turn_offset = 0  # whole turns a Clear took off the multi-turn count, in ticks
        self.asleep_until = -math.inf  # booting after a Reboot until then (chain's clock)
        self.temperature = 30.0
        self.voltage = 12.0
        plant.add(key, shaft_ticks)
        self._defaults(keep_id=None)
        self.set("id", dxl_id)

    # -- raw access -------------------------------------------------------------------
    def get(self, name: str) -> int:
        start, end, signed = self.model.spans[name]
        return int.from_bytes(self.mem[start:end], "little", signed=signed)

    def set(self, name: str, value: int) -> None:
        start, end, signed = self.model.spans[name]
        self.mem[start:end] = int(value).to_bytes(end - start, "little", signed=signed)

    @property
    def dxl_id(self) -> int:
        return self.get("id")

    @property
    def torque_on(self) -> bool:
        return self.get("torque_enable") == 1

    def _defaults(self, keep_id: int | None, keep_baud: int | None = None,
                  ram_only: bool = False) -> None:
        for name, it in self.model.items.items():
            if ram_only and it.eeprom:
                continue
            self.set(name, it.default)
        self.set("model_number", self.model.model_number)
        self.set("goal_pwm", self.get("pwm_limit"))  # the output limiter starts wide open
        if keep_id is not None:
            self.set("id", keep_id)
        if keep_baud is not None:
            self.set("baud_rate", keep_baud)
        self.plant.command(self.key, None)
        self._configure_plant()
        self.refresh()

    # -- status byte ------------------------------------------------------------------
    def status_error(self, error: int = 0) -> int:
        return error | (p.ALERT if self.get("hardware_error_status") else 0)

    # -- position mapping ---------------------------------------------------------------
    def _reverse(self) -> bool:
        return bool(self.get("drive_mode") & 1)

    def _offset(self) -> int:
        """Homing Offset as it applies: in Position Control Mode a value beyond ±1,024 is
        ignored (the e-Manual's note), in the other modes the whole range counts."""
        offset = self.get("homing_offset")
        if self.get("operating_mode") == POSITION_MODE and abs(offset) > HOMING_VALID:
            return 0
        return offset

    def logical_from_shaft(self, shaft: float) -> float:
        s = (TICKS_PER_TURN - shaft) if self._reverse() else shaft
        return s - self.turn_offset + self._offset()

    def shaft_from_logical(self, logical: float) -> float:
        s = logical - self._offset() + self.turn_offset
        return (TICKS_PER_TURN - s) if self._reverse() else s

    def _configure_plant(self, distance: float | None = None) -> None:
        """The Profile items as the plant's speed and acceleration limits.

        Velocity-based (Drive Mode bit 2 clear): Profile Velocity caps the speed (0.229 rpm),
        Profile Acceleration the acceleration (214.577 rev/min²). Time-based (bit 2 set):
        Profile Velocity is the move's time and Profile Acceleration its ramp time (ms), so
        each Goal Position write (`distance` ticks away) sets the limits that make the
        trapezoid last that long (a triangle when the ramp is half the time or more).
        """
        top = self.model.no_load_rpm / 60.0 * TICKS_PER_TURN
        vmax, amax = top, None
        velocity, acceleration = self.get("profile_velocity"), self.get("profile_acceleration")
        if self.get("drive_mode") & TIME_BASED:
            if velocity and distance is not None:
                ramp = min(acceleration, velocity / 2) / 1000.0
                vmax = min(top, abs(distance) / max(velocity / 1000.0 - ramp, 1e-3))
                amax = vmax / ramp if ramp > 0 else None
        else:
            if velocity:
                vmax = min(top, velocity * VELOCITY_UNIT_RPM / 60.0 * TICKS_PER_TURN)
            if acceleration:
                amax = acceleration * ACCELERATION_UNIT_RPM2 / 3600.0 * TICKS_PER_TURN
        gain = 4.0 * self.get("position_p_gain") / 128.0  # 640 → 20 /s, a 50 ms response
        self.plant.configure(self.key, max(gain, 1e-3), vmax, amax, self._firmware())

    def _firmware(self) -> Firmware:
        """The items a physical plant's firmware loop runs on (hw/servo_physics.py)."""
        return Firmware(
            p_gain=self.get("position_p_gain"), i_gain=self.get("position_i_gain"),
            d_gain=self.get("position_d_gain"), ff1_gain=self.get("feedforward_1st_gain"),
            ff2_gain=self.get("feedforward_2nd_gain"),
            pwm_limit=min(self.get("pwm_limit"), abs(self.get("goal_pwm"))),
            temperature_limit_c=self.get("temperature_limit"),
            min_voltage_v=self.get("min_voltage_limit") / 10.0,
            max_voltage_v=self.get("max_voltage_limit") / 10.0,
            profiled=bool(self.get("profile_velocity")
                          or (self.get("profile_acceleration")
                              and not self.get("drive_mode") & TIME_BASED)))

    # -- time ---------------------------------------------------------------------------
    def refresh(self) -> None:
        """Copy the plant's shaft into the Present items (the plant is advanced already)."""
        # Runs for every servo on every packet: each item read once.
        shaft = self.plant.read(self.key)
        logical = self.logical_from_shaft(shaft.position)
        if self.get("operating_mode") != EXTENDED_POSITION_MODE:
            offset = self._offset()
            logical = (logical - offset) % TICKS_PER_TURN + offset
        sign = -1.0 if self._reverse() else 1.0
        position = round(logical)
        velocity = round(sign * shaft.velocity * 60.0 / TICKS_PER_TURN / VELOCITY_UNIT_RPM)
        self.set("present_position", position)
        self.set("present_velocity", velocity)
        load_item = self.model.items[self.model.load_item]
        if shaft.current_a is not None and self.model.current_unit_a:
            load_value = shaft.current_a / self.model.current_unit_a  # Present Current
        elif shaft.current_a is not None:  # the firmware's estimate: current ÷ rated stall
            load_value = shaft.current_a / self.model.rated_stall_current_a * load_item.high
        else:
            load_value = shaft.load * load_item.high
        self.set(self.model.load_item, round(max(load_item.low, min(load_item.high,
                                                                    sign * load_value))))
        moving = abs(velocity) > self.get("moving_threshold")
        self.set("moving", 1 if moving else 0)
        self.set("moving_status", self._moving_status(moving))
        # The trajectory items: where the shaft is (the plants do not expose their profile).
        self.set("velocity_trajectory", velocity)
        self.set("position_trajectory", position)
        if shaft.pwm is not None:
            pwm = round(sign * shaft.pwm * 885) if self.torque_on else 0
        else:
            pwm = self._pwm(shaft.velocity, shaft.load) if self.torque_on else 0
        self.set("present_pwm", pwm)
        if shaft.temperature_c is not None:
            self.temperature = shaft.temperature_c
        if shaft.voltage_v is not None:
            self.voltage = shaft.voltage_v
        self.set("present_temperature", round(self.temperature))
        self.set("present_input_voltage", round(self.voltage * 10))
        raised = shaft.errors & ~self.get("hardware_error_status")
        for bit in range(8):
            if raised & (1 << bit):
                self.trip(bit)  # as the firmware does: Alert, and torque off if in Shutdown

    def _pwm(self, velocity: float, load: float) -> int:
        """Present PWM(124) for a plant that does not model the motor (the twin): the duty
        that turns it at this speed (back-EMF, as a fraction of the no-load speed) plus the
        effort (the plant's load, a fraction of stall), within ±PWM Limit."""
        no_load = self.model.no_load_rpm / 60.0 * TICKS_PER_TURN
        sign = -1.0 if self._reverse() else 1.0
        duty = sign * velocity / no_load + sign * load
        limit = self.get("pwm_limit")
        return round(max(-1.0, min(1.0, duty)) * limit)

    def _moving_status(self, moving: bool) -> int:
        """Moving Status(123), e-Manual: bit 0 In-Position and bit 3 Following Error in the
        position modes, bit 1 Profile Ongoing, bits 4–5 the velocity profile in use."""
        velocity, acceleration = self.get("profile_velocity"), self.get("profile_acceleration")
        profile = 0b00 if velocity == 0 else 0b01 if acceleration == 0 else 0b11
        bits = profile << 4
        if self.get("operating_mode") in (POSITION_MODE, EXTENDED_POSITION_MODE):
            error = abs(self.get("goal_position") - self.get("present_position"))
            if self.torque_on and error <= IN_POSITION_TICKS:
                bits |= 0x01
            if moving and self.torque_on:
                bits |= 0x02
        return bits

    def check_watchdog(self, now: float) -> None:
        """The e-Manual's Bus Watchdog(98): it watches only while Torque Enable is 1; when
        no instruction packet came for its interval, the servo stops where it is (torque
        stays on), Profile Acceleration and Velocity become 0, Bus Watchdog reads −1, and
        the goal items refuse writes until Bus Watchdog is set to 0."""
        limit = self.get("bus_watchdog")
        if limit in (0, WATCHDOG_TRIPPED) or self.last_contact is None or not self.torque_on:
            return
        if now - self.last_contact > limit * BUS_WATCHDOG_UNIT_S:
            self.set("bus_watchdog", WATCHDOG_TRIPPED)
            shaft = self.plant.read(self.key).position
            self.plant.command(self.key, shaft)
            self.set("goal_position", round(self.logical_from_shaft(shaft)))
            self.set("profile_acceleration", 0)
            self.set("profile_velocity", 0)
            self._configure_plant()

    def set_clock(self, now: float) -> None:
        """Realtime Tick(120): milliseconds since boot, back to 0 after 32,767."""
        if self.booted is None:
            self.booted = now
        self.set("realtime_tick", int((now - self.booted) * 1000.0) % 32768)

    def trip(self, bit: int) -> None:
        """Raise a hardware error; a shutdown error cuts the torque."""
        self.set("hardware_error_status", self.get("hardware_error_status") | (1 << bit))
        if self.get("shutdown") & (1 << bit):
            self.set("torque_enable", 0)
            self.plant.command(self.key, None)

    # -- instructions -------------------------------------------------------------------
    def _target(self, address: int) -> int | None:
        """The address an Indirect Data byte stands for (None: not indirect data)."""
        slot = INDIRECT_DATA.get(address)
        return None if slot is None else self.get(f"indirect_address_{slot}")

    def read(self, address: int, length: int) -> tuple[int, bytes]:
        if length < 1 or address < 0 or address + length > len(self.mem):
            return self.status_error(p.ERR_DATA_RANGE), b""
        out = bytearray(self.mem[address:address + length])
        for i in range(length):
            target = self._target(address + i)
            if target is not None:  # Indirect Data reads the byte it is mapped to
                out[i] = self.mem[target] if target not in INDIRECT_DATA else 0
        return self.status_error(), bytes(out)

    def write(self, address: int, data: bytes) -> int:
        """Apply a write atomically; returns the status error byte.

        Bytes written to Indirect Data go to the addresses they are mapped to, under the
        rules of the items there (the e-Manual: the data "inherits all the features and
        properties" of its item), one contiguous run of target addresses at a time.
        """
        if not data or address < 0 or address + len(data) > len(self.mem):
            return self.status_error(p.ERR_DATA_RANGE)
        if any(a in INDIRECT_DATA for a in range(address, address + len(data))):
            return self._write_indirect(address, data)
        touched = []
        covered = sum(min(it.address + it.size, address + len(data)) - max(it.address, address)
                      for _, it in self.model.items_in(address, len(data)))
        if covered != len(data):  # the e-Manual: writing an address not defined
            return self.status_error(p.ERR_ACCESS)
        for name, it in self.model.items_in(address, len(data)):
            lo, hi = it.address, it.address + it.size
            if lo < address or hi > address + len(data):
                return self.status_error(p.ERR_DATA_LENGTH)
            value = int.from_bytes(data[lo - address:hi - address], "little", signed=it.signed)
            touched.append((name, it, value))
        changes = {}
        for name, it, value in touched:
            error = self._check(name, it, value, touched)
            if error:
                return self.status_error(error)
            changes[name] = value
        for name, value in changes.items():
            self._apply(name, value)
        return self.status_error()

    def _write_indirect(self, address: int, data: bytes) -> int:
        runs: list[tuple[int, bytearray]] = []
        for i, byte in enumerate(data):
            target = self._target(address + i)
            real = address + i if target is None else target
            if target is not None and target in INDIRECT_DATA:
                return self.status_error(p.ERR_ACCESS)  # a slot mapped onto indirect data
            if runs and runs[-1][0] + len(runs[-1][1]) == real:
                runs[-1][1].append(byte)
            else:
                runs.append((real, bytearray([byte])))
        for start, chunk in runs:
            error = self.write(start, bytes(chunk))
            if error & 0x7F:
                return error
        return self.status_error()

    def _mode_changed(self) -> None:
        """The e-Manual: a new Operating Mode resets the velocity PI, position PID and
        feed-forward gains (to the model's defaults), Profile Velocity and Acceleration to
        0, and Goal PWM to PWM Limit."""
        for item in ("velocity_i_gain", "velocity_p_gain", "position_d_gain",
                     "position_i_gain", "position_p_gain", "feedforward_2nd_gain",
                     "feedforward_1st_gain"):
            self.set(item, self.model.items[item].default)
        self.set("profile_velocity", 0)
        self.set("profile_acceleration", 0)
        self.set("goal_pwm", self.get("pwm_limit"))
        self._configure_plant()

    def _check(self, name: str, it, value: int, touched) -> int:
        if not it.writable:
            return p.ERR_ACCESS
        if it.eeprom and self.torque_on:
            return p.ERR_ACCESS
        if not it.low <= value <= it.high:
            return p.ERR_DATA_RANGE
        if name == "operating_mode" and value not in self.model.operating_modes:
            return p.ERR_DATA_RANGE
        if name in GOALS and self.get("bus_watchdog") == WATCHDOG_TRIPPED:
            return p.ERR_DATA_RANGE
        if name == "goal_velocity" and abs(value) > self.get("velocity_limit"):
            return p.ERR_DATA_RANGE
        # The e-Manual gives these limits as the items' ranges: beyond them, Data Range.
        if name == "goal_pwm" and abs(value) > self.get("pwm_limit"):
            return p.ERR_DATA_RANGE
        if name == "goal_current" and abs(value) > self.get("current_limit"):
            return p.ERR_DATA_RANGE
        if name == "goal_position" and self.get("operating_mode") == POSITION_MODE and not (
                self.get("min_position_limit") <= value <= self.get("max_position_limit")):
            return p.ERR_DATA_RANGE
        if name == "torque_enable" and value == 1 and self.get("hardware_error_status"):
            return p.ERR_RESULT_FAIL
        if name == "min_position_limit":
            hi = dict((n, v) for n, _, v in touched).get("max_position_limit",
                                                          self.get("max_position_limit"))
            if value > hi:
                return p.ERR_DATA_RANGE
        return 0

    def _apply(self, name: str, value: int) -> None:
        if name == "operating_mode" and value != self.get("operating_mode"):
            self._mode_changed()
            if value == EXTENDED_POSITION_MODE:
                self._rebase_turns()
        if name == "goal_position":
            mode = self.get("operating_mode")
            if self.get("drive_mode") & TIME_BASED:  # the move's time sets its limits
                present = self.logical_from_shaft(self.plant.read(self.key).position)
                self._configure_plant(distance=value - present)
            self.set(name, value)
            if self.torque_on and mode in (POSITION_MODE, EXTENDED_POSITION_MODE):
                self.plant.command(self.key, self.shaft_from_logical(value))
            return
        self.set(name, value)
        if name == "torque_enable":
            if value:  # hold where it is: the goal becomes the present position
                shaft = self.plant.read(self.key).position
                self.set("goal_position", round(self.logical_from_shaft(shaft)))
                self.plant.command(self.key, shaft)
            else:
                self.plant.command(self.key, None)
        elif name in ("position_p_gain", "position_i_gain", "position_d_gain",
                      "feedforward_1st_gain", "feedforward_2nd_gain", "goal_pwm",
                      "profile_velocity", "profile_acceleration", "drive_mode"):
            self._configure_plant()

    def reboot(self) -> None:
        """RAM back to defaults (torque off, errors cleared); EEPROM kept."""
        self.plant.reset_faults(self.key)
        self._defaults(keep_id=self.dxl_id, ram_only=True)
        self._rebase_turns()
        self.registered = None
        self.last_contact = None
        if self.get("startup_configuration") & STARTUP_TORQUE_ON:
            self._apply("torque_enable", 1)  # holds where it woke up
        self.booted = None  # Realtime Tick starts again from 0

    def register(self, address: int, data: bytes) -> None:
        """Reg Write: keep the write for the next Action."""
        self.registered = (address, data)
        self.set("registered_instruction", 1)

    def action(self) -> bool:
        """Action: carry out the registered write; False when nothing was registered."""
        if self.registered is None:
            return False
        self.write(*self.registered)
        self.registered = None
        self.set("registered_instruction", 0)
        return True

    def clear(self, params: bytes) -> int:
        """Clear 0x01 (the e-Manual): Present Position back within one turn, only while
        the servo stands still (else Result Fail); other options are reserved."""
        if bytes(params) != CLEAR_MULTI_TURN:
            return self.status_error(p.ERR_DATA_RANGE)
        if self.get("moving"):
            return self.status_error(p.ERR_RESULT_FAIL)
        self._rebase_turns()
        return self.status_error()

    def _rebase_turns(self) -> None:
        """Present Position back to the absolute position within one turn (Clear, a
        reboot, entering Extended Position Control Mode: the e-Manual's Goal Position)."""
        raw = self.logical_from_shaft(self.plant.read(self.key).position) - self._offset()
        turns = math.floor(raw / TICKS_PER_TURN)
        self.turn_offset += turns * TICKS_PER_TURN
        self.set("goal_position", self.get("goal_position") - turns * TICKS_PER_TURN)
        self.refresh()

    def factory_reset(self, option: int) -> int:
        if self.torque_on:
            return self.status_error(p.ERR_ACCESS)
        if option == 0xFF:
            self._defaults(keep_id=None)
        elif option == 0x01:
            self._defaults(keep_id=self.dxl_id)
        elif option == 0x02:
            self._defaults(keep_id=self.dxl_id, keep_baud=self.get("baud_rate"))
        else:
            return self.status_error(p.ERR_DATA_RANGE)
        self.registered = None
        return 0
