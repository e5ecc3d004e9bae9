"""X-series control tables (XL430-W250, XM430-W350) as pure data.

``name -> Item(address, size, …)`` plus each model's defaults, ranges and physical
constants. Used by the virtual servos (which enforce the rules) and by the driver and
calibration (which only need addresses, sizes and units).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from typing import NamedTuple

from controller.errors import ConfigError

TICKS_PER_TURN = 4096
CENTER_TICK = 2048  # Present Position 2048 is 0 rad
VELOCITY_UNIT_RPM = 0.229
BUS_WATCHDOG_UNIT_S = 0.020
WATCHDOG_TRIPPED = 0xFF  # Bus Watchdog reads this (−1) once it has stopped its servo
RETURN_DELAY_UNIT_S = 2e-6
BAUD_RATES = {0: 9600, 1: 57600, 2: 115200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000,
              6: 4_000_000, 7: 4_500_000}
POSITION_MODE, EXTENDED_POSITION_MODE = 3, 4
HOMING_VALID = 1024  # the Homing Offset Position Control Mode honours (e-Manual)


def check_baud(baud: object, parameter: str = "baud") -> int:
    """The bus speed as an X-series Baud Rate allows it, else a ConfigError naming it."""
    if isinstance(baud, bool) or not isinstance(baud, int) or baud not in BAUD_RATES.values():
        raise ConfigError(f"{parameter} {baud} is not an X-series rate; choose from "
                          f"{', '.join(str(b) for b in BAUD_RATES.values())}")
    return baud

# Hardware Error Status bits
HW_INPUT_VOLTAGE, HW_OVERHEATING, HW_ENCODER, HW_ELECTRICAL_SHOCK, HW_OVERLOAD = 0, 2, 3, 4, 5


class Item(NamedTuple):
    address: int
    size: int
    eeprom: bool
    writable: bool
    low: int
    high: int
    default: int = 0

    @property
    def signed(self) -> bool:
        return self.low < 0


INDIRECT_SLOTS = 56
INDIRECT_TARGETS = (64, 661)  # RAM only: EEPROM items cannot be mapped (e-Manual)


def indirect_addresses(n: int) -> tuple[int, int]:
    """(Indirect Address n's address, Indirect Data n's address), n = 1…56: slots 1–28 at
    168/224, slots 29–56 at 578/634 (e-Manual, X-series control table)."""
    if n <= 28:
        return 168 + 2 * (n - 1), 224 + (n - 1)
    return 578 + 2 * (n - 29), 634 + (n - 29)


def _indirect_items() -> dict[str, Item]:
    out: dict[str, Item] = {}
    for n in range(1, INDIRECT_SLOTS + 1):
        address, data = indirect_addresses(n)
        # Each slot's address starts out pointing at its own data byte.
        out[f"indirect_address_{n}"] = Item(address, 2, False, True, *INDIRECT_TARGETS, data)
        out[f"indirect_data_{n}"] = Item(data, 1, False, True, 0, 255, 0)
    return out


def _items(**over: tuple | None) -> dict[str, Item]:
    base: dict[str, Item] = {
        "model_number": Item(0, 2, True, False, 0, 65535),
        "model_information": Item(2, 4, True, False, 0, 2**31 - 1),
        "firmware_version": Item(6, 1, True, False, 0, 255, 46),
        "id": Item(7, 1, True, True, 0, 252, 1),
        "baud_rate": Item(8, 1, True, True, 0, 7, 1),
        "return_delay_time": Item(9, 1, True, True, 0, 254, 250),
        "drive_mode": Item(10, 1, True, True, 0, 13, 0),
        "operating_mode": Item(11, 1, True, True, 0, 16, 3),  # the model says which
        "secondary_id": Item(12, 1, True, True, 0, 255, 255),
        "protocol_type": Item(13, 1, True, True, 1, 2, 2),
        "homing_offset": Item(20, 4, True, True, -1_044_479, 1_044_479, 0),
        "moving_threshold": Item(24, 4, True, True, 0, 1023, 10),
        "temperature_limit": Item(31, 1, True, True, 0, 100, 72),
        "max_voltage_limit": Item(32, 2, True, True, 60, 140, 140),
        "min_voltage_limit": Item(34, 2, True, True, 60, 140, 60),
        "pwm_limit": Item(36, 2, True, True, 0, 885, 885),
        "velocity_limit": Item(44, 4, True, True, 0, 1023, 265),
        "max_position_limit": Item(48, 4, True, True, 0, 4095, 4095),
        "min_position_limit": Item(52, 4, True, True, 0, 4095, 0),
        "shutdown": Item(63, 1, True, True, 0, 255, 52),
        "torque_enable": Item(64, 1, False, True, 0, 1, 0),
        "led": Item(65, 1, False, True, 0, 1, 0),
        "status_return_level": Item(68, 1, False, True, 0, 2, 2),
        "registered_instruction": Item(69, 1, False, False, 0, 1, 0),
        "hardware_error_status": Item(70, 1, False, False, 0, 255, 0),
        "velocity_i_gain": Item(76, 2, False, True, 0, 16383, 1000),
        "velocity_p_gain": Item(78, 2, False, True, 0, 16383, 100),
        "position_d_gain": Item(80, 2, False, True, 0, 16383, 4000),
        "position_i_gain": Item(82, 2, False, True, 0, 16383, 0),
        "position_p_gain": Item(84, 2, False, True, 0, 16383, 640),
        "feedforward_2nd_gain": Item(88, 2, False, True, 0, 16383, 0),
        "feedforward_1st_gain": Item(90, 2, False, True, 0, 16383, 0),
        "bus_watchdog": Item(98, 1, False, True, 0, 127, 0),
        "goal_pwm": Item(100, 2, False, True, -885, 885, 0),
        "goal_velocity": Item(104, 4, False, True, -1023, 1023, 0),
        "profile_acceleration": Item(108, 4, False, True, 0, 32767, 0),
        "profile_velocity": Item(112, 4, False, True, 0, 32767, 0),
        "goal_position": Item(116, 4, False, True, -1_048_575, 1_048_575, 0),
        "realtime_tick": Item(120, 2, False, False, 0, 32767, 0),
        "moving": Item(122, 1, False, False, 0, 1, 0),
        "moving_status": Item(123, 1, False, False, 0, 255, 0),
        "present_pwm": Item(124, 2, False, False, -885, 885, 0),
        "present_load": Item(126, 2, False, False, -1000, 1000, 0),
        "present_velocity": Item(128, 4, False, False, -(2**31), 2**31 - 1, 0),
        "present_position": Item(132, 4, False, False, -(2**31), 2**31 - 1, 0),
        "velocity_trajectory": Item(136, 4, False, False, -(2**31), 2**31 - 1, 0),
        "position_trajectory": Item(140, 4, False, False, -(2**31), 2**31 - 1, 0),
        "present_input_voltage": Item(144, 2, False, False, 0, 1000, 120),
        "present_temperature": Item(146, 1, False, False, 0, 255, 30),
        # Stored only, so far (docs/hardware.md): the firmware's boot options and backup.
        "startup_configuration": Item(60, 1, True, True, 0, 3, 0),
        "backup_ready": Item(147, 1, False, False, 0, 1, 0),
        **_indirect_items(),
    }
    for name, fields in over.items():
        if fields is None:  # the model has no such item (its address holds another)
            del base[name]
        else:
            base[name] = Item(*fields)
    return base


@dataclass(frozen=True)
class ServoModel:
    """One X-series model: control table, allowed operating modes and physics."""

    name: str
    model_number: int
    items: dict[str, Item]
    operating_modes: frozenset[int]
    stall_torque_nm: float  # at 12 V
    no_load_rpm: float  # at 12 V
    load_item: str  # what address 126 reports
    load_unit: float  # N·m per unit of the load item at stall scale
    mass_kg: float
    current_unit_a: float | None = None  # what one unit of the load item is, if a current
    rated_stall_current_a: float = 1.4  # the firmware's scale for Present Load (e-Manual)
    by_address: dict[int, tuple[str, Item]] = field(init=False, repr=False, compare=False)
    # items in address order, and their start addresses, for a bisect to the ones a
    # write touches (the table has 160-odd items; a Sync Write touches one)
    ordered: tuple[tuple[str, Item], ...] = field(init=False, repr=False, compare=False)
    starts: tuple[int, ...] = field(init=False, repr=False, compare=False)
    # name -> (start, end, signed): what reading or writing an item's bytes needs, resolved
    # once (the virtual servos read items hundreds of times a packet)
    spans: dict[str, tuple[int, int, bool]] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "by_address",
                           {it.address: (n, it) for n, it in self.items.items()})
        ordered = tuple(sorted(self.items.items(), key=lambda kv: kv[1].address))
        object.__setattr__(self, "ordered", ordered)
        object.__setattr__(self, "starts", tuple(it.address for _, it in ordered))
        object.__setattr__(self, "spans", {n: (it.address, it.address + it.size, it.signed)
                                           for n, it in self.items.items()})

    def items_in(self, address: int, length: int) -> list[tuple[str, Item]]:
        """The items that overlap [address, address + length)."""
        first = max(0, bisect.bisect_right(self.starts, address) - 1)
        last = bisect.bisect_left(self.starts, address + length)
        return [(n, it) for n, it in self.ordered[first:last]
                if it.address + it.size > address]

    @property
    def table_size(self) -> int:
        return max(it.address + it.size for it in self.items.values())


XL430_W250 = ServoModel(
    name="xl430", model_number=1060, items=_items(),
    operating_modes=frozenset({1, 3, 4, 16}), stall_torque_nm=1.5, no_load_rpm=57.0,
    load_item="present_load", load_unit=1.5 / 1000.0, mass_kg=0.0573,
)

XM430_W350 = ServoModel(
    name="xm430", model_number=1020,
    items=_items(
        temperature_limit=(31, 1, True, True, 0, 100, 80),
        max_voltage_limit=(32, 2, True, True, 95, 160, 160),
        min_voltage_limit=(34, 2, True, True, 95, 160, 95),
        current_limit=(38, 2, True, True, 0, 1193, 1193),
        velocity_limit=(44, 4, True, True, 0, 1023, 200),
        velocity_i_gain=(76, 2, False, True, 0, 16383, 1920),
        position_d_gain=(80, 2, False, True, 0, 16383, 0),
        position_p_gain=(84, 2, False, True, 0, 16383, 800),
        goal_current=(102, 2, False, True, -1193, 1193, 0),
        present_load=None,  # address 126 is Present Current on the XM430 (e-Manual)
        present_current=(126, 2, False, False, -1193, 1193, 0),
    ),
    operating_modes=frozenset({0, 1, 3, 4, 5, 16}), stall_torque_nm=4.1, no_load_rpm=46.0,
    load_item="present_current", load_unit=4.1 / 1193.0, mass_kg=0.082,
    current_unit_a=0.00269,  # XM430's address 126 is Present Current, 2.69 mA a unit
    rated_stall_current_a=2.3,
)

MODELS: dict[str, ServoModel] = {"xl430": XL430_W250, "xm430": XM430_W350}
BY_NUMBER: dict[int, ServoModel] = {m.model_number: m for m in MODELS.values()}
