"""Dynamixel joint driver: the controller's `JointInterface` on a chain of X-series servos.

Per tick exactly one Sync Read of one contiguous block (Present Load, Velocity,
Position: addresses 126–135) and one Sync Write of Goal Position. Units convert through
the calibration (any object with the `ServoCalibration` shape; `hw` does not import
`calibration`). Safety, in order: every goal is slew-limited from the last one sent,
then clamped to the calibrated limits (a clamp there is counted: it must stay 0 in a
normal run); a Hardware Error / Alert bit or K consecutive failed cycles raise
`SafeStop`; `close()` always ends with torque off (or hold, if asked) — and the Bus
Watchdog, set at start, stops the servos by themselves if the host dies.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass
from typing import Protocol

import dynamixel_sdk as sdk
import numpy as np

from controller.brain import CONTROL_DT
from controller.errors import TrexError
from controller.interfaces import JointLimits, JointState
from hw.bus import (
    BusError,
    DynamixelBus,
    ErrorKeepingSyncRead,
    PortLost,
    describe_hw_error,
    port_guard,
    result_kind,
)
from hw.control_table import POSITION_MODE, WATCHDOG_TRIPPED, ServoModel

BLOCK_START, BLOCK_LENGTH = 126, 10  # present load (2), velocity (4), position (4)


class ServoCalibration(Protocol):
    """What the driver needs from a calibration (calibration.convert.JointConverter)."""

    joint_names: tuple[str, ...]
    servo_ids: tuple[int, ...]
    min_ticks: np.ndarray
    max_ticks: np.ndarray
    homing_offsets: tuple[int, ...]
    position_gains: tuple[tuple[int, int, int] | None, ...]  # P, I, D; None: factory values
    lower_rad: np.ndarray
    upper_rad: np.ndarray

    def rad_to_ticks(self, rad: np.ndarray) -> np.ndarray: ...

    def ticks_to_rad(self, ticks: np.ndarray) -> np.ndarray: ...

    def velocity_units_to_rad_s(self, units: np.ndarray) -> np.ndarray: ...


class SafeStop(TrexError):
    """The driver stopped the servos; the message names the servo and the reason."""


WATCHDOG_CHECK_TICKS = 30  # read every Bus Watchdog back on the first tick, then twice a second


@dataclass(frozen=True)
class DriverOptions:
    max_speed_rad_s: float = 3.0  # slew limit on goals
    failed_cycles_to_stop: int = 5  # K
    read_retries: int = 1  # extra Sync Read attempts within one tick
    watchdog_ticks: int = 10  # Bus Watchdog, unit 20 ms: 200 ms without the host → stop
    hold_on_exit: bool = False  # default torque off
    dry_run: bool = False  # read and compute, never write a goal (torque stays off)


class DynamixelJoints:
    """The controller's JointInterface on a chain of X-series servos (module docstring).

    `configure()` (torque off, EEPROM and gains from the calibration), `enable()` (watchdog,
    then torque), then per tick `read()` and `command(targets)`; `close()` turns torque off
    and reads it back, `health()` reads temperature and voltage.
    """

    def __init__(self, bus: DynamixelBus, calibration: ServoCalibration, models: dict,
                 options: DriverOptions = DriverOptions(), clock=time.monotonic):
        self.bus, self.cal, self.options, self.clock = bus, calibration, options, clock
        self.ids = list(calibration.servo_ids)
        self.models: dict[int, ServoModel] = models
        self._limits = JointLimits(np.asarray(calibration.lower_rad, float),
                                   np.asarray(calibration.upper_rad, float))
        self.bus_errors: Counter[str] = Counter()
        self.goals_outside_limits = 0
        self.max_temperature_c = float("nan")
        self.min_voltage_v = float("nan")
        self.final_torque = "off"
        self._failed_cycles = 0
        self._last_goal: np.ndarray | None = None
        self._last_time: float | None = None
        self._last_state: JointState | None = None
        self._torque = False
        self.unreachable: list[int] = []
        self._reader = ErrorKeepingSyncRead(bus.port, bus.ph, BLOCK_START, BLOCK_LENGTH)
        self._writer = sdk.GroupSyncWrite(bus.port, bus.ph, 116, 4)
        # A tripped Bus Watchdog refuses goals, and a Sync Write gets no reply to say so:
        # without reading it back, a host stall of 200 ms freezes the rig unnoticed.
        self._watchdog_address = models[self.ids[0]].items["bus_watchdog"].address
        self._watchdogs = ErrorKeepingSyncRead(bus.port, bus.ph, self._watchdog_address, 1)
        self._reads_since_enable = 0
        for i in self.ids:
            self._reader.addParam(i)
            self._writer.addParam(i, [0, 0, 0, 0])
            self._watchdogs.addParam(i)

    # -- JointInterface -------------------------------------------------------------------
    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(self.cal.joint_names)

    @property
    def limits(self) -> JointLimits:
        return self._limits

    def configure(self) -> None:
        """Torque off, then the settings a control loop needs, from the calibration: EEPROM
        (Return Delay Time, mode, Homing Offset, limits), profiles off, position gains."""
        for dxl_id in self.ids:
            self.bus.write(dxl_id, self.models[dxl_id], "torque_enable", 0)
        for k, dxl_id in enumerate(self.ids):
            m = self.models[dxl_id]
            gains = self.cal.position_gains[k] or tuple(
                m.items[f"position_{g}_gain"].default for g in "pid")
            for item, value in (("return_delay_time", 0), ("operating_mode", POSITION_MODE),
                                ("homing_offset", self.cal.homing_offsets[k]),
                                ("max_position_limit", int(self.cal.max_ticks[k])),
                                ("min_position_limit", int(self.cal.min_ticks[k])),
                                ("profile_velocity", 0), ("profile_acceleration", 0),
                                *zip(("position_p_gain", "position_i_gain", "position_d_gain"),
                                     gains, strict=True),
                                ("status_return_level", 2)):
                self.bus.write(dxl_id, m, item, value)
        self.read()  # the present pose: the slew limit starts from here

    def enable(self) -> None:
        """The Bus Watchdog armed, then torque on (holding the present pose).

        In that order, so no servo is ever energised without a watchdog: if the host
        dies between two writes, every servo with torque on stops by itself.
        """
        if self.options.dry_run:
            return
        self.final_torque = "on"  # from the first torque write on, close() must check
        self._torque = True
        self._reads_since_enable = 0
        for dxl_id in self.ids:
            m = self.models[dxl_id]
            self.bus.write(dxl_id, m, "bus_watchdog", 0)  # clears a tripped watchdog
            self.bus.write(dxl_id, m, "bus_watchdog", self.options.watchdog_ticks)
            self.bus.write(dxl_id, m, "torque_enable", 1)

    def read(self) -> JointState:
        for _ in range(self.options.read_retries + 1):
            try:
                self.bus.reset_input()
                with port_guard(self.bus.port_name):
                    result = self._reader.txRxPacket()
            except PortLost as e:
                raise SafeStop(f"safe stop: {e}") from None
            if result == sdk.COMM_SUCCESS:
                self._failed_cycles = 0
                self._check_alerts()
                self._last_state = self._decode()
                self._check_watchdogs()
                return self._last_state
            self.bus_errors[self._reader.failure_kind or result_kind(result)] += 1
        self._failed_cycles += 1
        if self._failed_cycles >= self.options.failed_cycles_to_stop:
            who = self._reader.failed_id
            raise SafeStop(f"safe stop: {self._failed_cycles} consecutive failed bus cycles, "
                           f"last at servo {who} ({self._name(who)}): "
                           f"{self.bus.ph.getTxRxResult(result)}")
        if self._last_state is None:
            raise SafeStop(f"safe stop: no reading from the servos at start "
                           f"({self.bus.ph.getTxRxResult(result)})")
        return self._last_state  # hold the last good reading for this tick

    def command(self, targets_rad: np.ndarray) -> None:
        now = self.clock()
        target = np.asarray(targets_rad, dtype=float).reshape(-1)
        if not np.all(np.isfinite(target)):
            raise SafeStop("safe stop: the controller produced a non-finite joint target")
        last = self._last_goal if self._last_goal is not None else self._last_state.positions
        dt = CONTROL_DT if self._last_time is None else min(max(now - self._last_time, 1e-3), 0.1)
        step = self.options.max_speed_rad_s * dt
        goal = last + np.clip(target - last, -step, step)  # slew limit
        ticks = self.cal.rad_to_ticks(goal)
        clamped = np.clip(ticks, self.cal.min_ticks, self.cal.max_ticks)  # last line of defence
        self.goals_outside_limits += int(np.count_nonzero(clamped != ticks))
        self._last_goal = self.cal.ticks_to_rad(clamped)
        self._last_time = now
        if self.options.dry_run or not self._torque:
            return
        for k, dxl_id in enumerate(self.ids):
            self._writer.changeParam(dxl_id, list(int(clamped[k]).to_bytes(4, "little",
                                                                           signed=True)))
        try:
            with port_guard(self.bus.port_name):
                result = self._writer.txPacket()
        except PortLost as e:
            raise SafeStop(f"safe stop: {e}") from None
        if result != sdk.COMM_SUCCESS:
            self.bus_errors[result_kind(result)] += 1

    def close(self, hold: bool | None = None) -> None:
        """Torque off, or hold (`hold`, default the options'), then every servo's Torque
        Enable read back.

        `final_torque` is "off" only when every servo read back off ("hold" when asked to
        hold and all read back on); otherwise it names the servos that are on, off (when
        holding) or whose state is unknown. A servo that cannot be reached is left to its
        Bus Watchdog, which stops it within `watchdog_ticks` × 20 ms.
        """
        if hold is None:
            hold = self.options.hold_on_exit
        hold = hold and not self.options.dry_run
        on, unknown = [], []
        for dxl_id in self.ids:
            state = self._settle_torque(dxl_id, hold)
            if state is None:
                unknown.append(dxl_id)
            elif state:
                on.append(dxl_id)
        self.unreachable = unknown
        self._torque = False
        if hold and not unknown and len(on) == len(self.ids):
            self.final_torque = "hold"
        elif not on and not unknown:
            self.final_torque = "off"
        else:
            off = [i for i in self.ids if i not in on and i not in unknown]
            parts = ([f"on at servo {', '.join(map(str, on))}"] if on and not hold else []) + \
                    ([f"off at servo {', '.join(map(str, off))}"] if off and hold else []) + \
                    ([f"unknown at servo {', '.join(map(str, unknown))}"] if unknown else [])
            self.final_torque = "; ".join((["hold"] if hold else []) + parts)
        if unknown:
            raise SafeStop(f"torque off not confirmed by servo(s) {unknown}; their Bus "
                           f"Watchdog stops them within "
                           f"{self.options.watchdog_ticks * 20} ms")
        if on and not hold:
            raise SafeStop(f"servo(s) {on} still report torque on after torque off")
        if hold and len(on) != len(self.ids):
            raise SafeStop(f"asked to hold, but servo(s) "
                           f"{[i for i in self.ids if i not in on]} are not holding")

    def _settle_torque(self, dxl_id: int, hold: bool, attempts: int = 3) -> int | None:
        """Torque off (unless holding) and read it back, until the reading is what was
        asked; a late reply from an earlier packet can stand in for one reading, so one
        contrary reading is not yet a verdict. None: the servo never answered."""
        m, want = self.models[dxl_id], 1 if hold else 0
        state = None
        for _ in range(attempts):
            try:
                if not hold:
                    self.bus.write(dxl_id, m, "torque_enable", 0)
                state = self.bus.read(dxl_id, m, "torque_enable")
            except PortLost:
                return None  # nothing on this port answers any more
            except BusError:
                continue
            if state == want:
                return state
        return state

    # -- helpers --------------------------------------------------------------------------
    def _name(self, dxl_id: int | None) -> str:
        return self.cal.joint_names[self.ids.index(dxl_id)] if dxl_id in self.ids else "?"

    def _check_alerts(self) -> None:
        for dxl_id, error in self._reader.errors.items():
            if error & sdk.ERRBIT_ALERT:
                m = self.models[dxl_id]
                try:
                    bits = self.bus.read(dxl_id, m, "hardware_error_status")
                    what = describe_hw_error(bits)
                except BusError:
                    what = "unreadable hardware error status"
                raise SafeStop(f"safe stop: servo {dxl_id} ({self._name(dxl_id)}) reports a "
                               f"hardware error: {what}")

    def _check_watchdogs(self) -> None:
        """While torque is on: on the first reading, then every WATCHDOG_CHECK_TICKS, every
        servo's Bus Watchdog read back; one that tripped is a safe stop."""
        if not self._torque:
            return
        due = self._reads_since_enable % WATCHDOG_CHECK_TICKS == 0
        self._reads_since_enable += 1
        if not due:
            return
        try:
            with port_guard(self.bus.port_name):
                result = self._watchdogs.txRxPacket()
        except PortLost as e:
            raise SafeStop(f"safe stop: {e}") from None
        if result != sdk.COMM_SUCCESS:  # the next reading's own retries judge the bus
            self.bus_errors["watchdog_read"] += 1
            return
        tripped = [i for i in self.ids
                   if self._watchdogs.getData(i, self._watchdog_address, 1) == WATCHDOG_TRIPPED]
        if tripped:
            names = ", ".join(f"{i} ({self._name(i)})" for i in tripped)
            raise SafeStop(f"safe stop: the Bus Watchdog stopped servo(s) {names}: no packet "
                           f"from the host for more than {self.options.watchdog_ticks * 20} "
                           f"ms (a stalled host or bus), so they stand still and refuse goals")

    def _decode(self) -> JointState:
        r = self._reader
        pos = np.array([r.getData(i, 132, 4) for i in self.ids], dtype=np.int64)
        vel = np.array([r.getData(i, 128, 4) for i in self.ids], dtype=np.int64)
        load = np.array([r.getData(i, 126, 2) for i in self.ids], dtype=np.int64)
        pos = np.where(pos >= 2**31, pos - 2**32, pos)
        vel = np.where(vel >= 2**31, vel - 2**32, vel)
        load = np.where(load >= 2**15, load - 2**16, load)
        effort = np.array([self.models[i].load_unit * v for i, v in zip(self.ids, load,
                                                                          strict=True)])
        return JointState(self.cal.ticks_to_rad(pos), self.cal.velocity_units_to_rad_s(vel),
                          effort, self.clock())

    def health(self) -> None:
        """Temperature and voltage (read between runs; not in the 60 Hz path)."""
        temps, volts = [], []
        for dxl_id in self.ids:
            m = self.models[dxl_id]
            try:
                temps.append(self.bus.read(dxl_id, m, "present_temperature"))
                volts.append(self.bus.read(dxl_id, m, "present_input_voltage") / 10.0)
            except BusError:
                self.bus_errors["health_read"] += 1
        if temps:
            self.max_temperature_c = float(max(temps))
            self.min_voltage_v = float(min(volts))
