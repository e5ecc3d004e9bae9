"""The guided calibration procedure: zero pose, then each joint's two ends.

1. Torque off on every servo (the person moves the legs by hand).
2. Zero pose (legs straight down): Present Position of each servo → zero.
3. Per joint: move it to its positive end (hip: leg back, knee: shin folded back, ankle:
   toes up), Enter; then to its negative end, Enter. The sign of the positive end gives
   the direction; the extremes seen while moving (shown live) give the limits, less a
   small margin so a goal never presses the mechanical stop.
4. With `write_eeprom`, Homing Offset moves each zero to 2048 and the file records the
   shifted values; `store_in_eeprom` then writes the offsets and the limits (Min/Max
   Position Limit) into the servos, once the file is safely saved. Without it, the file
   records the offsets the servos hold. The procedure itself writes only Torque Enable.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Protocol

from calibration.prompts import Prompts
from calibration.record import DEFAULT_RIG_SCALE, Calibration, JointCalibration
from controller.errors import TrexError

MARGIN_TICKS = 10
# The Homing Offset Position Control Mode honours (e-Manual; `calibration` is a leaf and
# keeps its own copy of hw.control_table.HOMING_VALID, held equal by a test).
HOMING_VALID = 1024
MIN_TRAVEL_TICKS = 40  # a joint must move at least this far (~3.5°) at each end
POSITIVE = {"hip": "swing the leg back", "knee": "fold the shin back",
            "ankle": "raise the toes"}


class CalibrationError(TrexError):
    pass


class ServoModelName(Protocol):
    @property
    def name(self) -> str: ...


class ServoBus(Protocol):
    """What the procedure needs of a servo bus (hw.bus.DynamixelBus is one)."""

    def ping_all(self, ids: list[int]) -> Mapping[int, ServoModelName]: ...

    def read(self, dxl_id: int, model, item: str) -> int: ...

    def write(self, dxl_id: int, model, item: str, value: int) -> None: ...


def run_procedure(bus: ServoBus, joints: list[str], ids: list[int], prompts: Prompts,
                  write_eeprom: bool = False, rig_scale: float = DEFAULT_RIG_SCALE
                  ) -> Calibration:
    models = bus.ping_all(ids)
    for i in ids:
        bus.write(i, models[i], "torque_enable", 0)
    # Measure the motor's own position (Present Position less the Homing Offset the servo
    # holds now), so nothing is written to EEPROM before the file is saved and the file can
    # record whichever offset the servos will hold.
    held = {i: bus.read(i, models[i], "homing_offset") for i in ids}
    read = {i: (lambda i=i: bus.read(i, models[i], "present_position") - held[i])
            for i in ids}
    prompts.say("Torque is off on every servo: the legs move freely by hand.")
    prompts.wait("Hold the rig in the zero pose (both legs straight down) and press Enter.")
    zero = {i: read[i]() for i in ids}
    result = []
    for name, i in zip(joints, ids, strict=True):
        lo = hi = zero[i]

        def live(i: int = i, name: str = name) -> str:
            nonlocal lo, hi
            pos = read[i]()
            lo, hi = min(lo, pos), max(hi, pos)
            return f"{name}: min {lo}  position {pos}  max {hi}"

        kind = name.split("_")[-1]
        prompts.wait(f"Move {name} to its positive end ({POSITIVE.get(kind, 'positive')}), "
                     f"press Enter.", live)
        live()
        plus = read[i]()
        prompts.wait(f"Move {name} to its negative end, press Enter.", live)
        live()
        minus = read[i]()
        if abs(plus - zero[i]) < MIN_TRAVEL_TICKS or abs(minus - zero[i]) < MIN_TRAVEL_TICKS:
            raise CalibrationError(f"{name} (servo {i}) barely moved ({minus} … {zero[i]} … "
                                   f"{plus} ticks); nothing was written, run it again")
        if (plus - zero[i]) * (minus - zero[i]) > 0:
            raise CalibrationError(f"{name} (servo {i}): both ends lie on the same side of "
                                   f"zero; nothing was written, run it again")
        direction = 1 if plus > zero[i] else -1
        offset = 2048 - zero[i] if write_eeprom else held[i]
        if write_eeprom and abs(offset) > HOMING_VALID:
            raise CalibrationError(f"{name} (servo {i}): its zero pose reads {zero[i]}, more "
                                   f"than {HOMING_VALID} ticks from 2048; in Position Control "
                                   f"Mode the servo ignores such a Homing Offset. Turn its "
                                   f"horn nearer the middle, or calibrate without "
                                   f"--write-eeprom; nothing was written")
        result.append(JointCalibration(name, i, models[i].name, zero[i] + offset, direction,
                                       max(0, lo + MARGIN_TICKS + offset),
                                       min(4095, hi - MARGIN_TICKS + offset), offset))
    # Through the file format's own validation, so what is written is what loads.
    calib = Calibration.from_dict(json.loads(Calibration(tuple(result), rig_scale).to_json()),
                                  "the new calibration")
    prompts.say("Calibration complete.")
    return calib


def store_in_eeprom(calib: Calibration, bus: ServoBus) -> None:
    """Homing Offset and Min/Max Position Limit of every joint into its servo's EEPROM.

    Called only once the calibration file is saved, so offsets on the servos are always
    recorded somewhere (the procedure measured with Homing Offset 0).
    """
    models = bus.ping_all(list(calib.servo_ids))
    for j in calib.joints:
        m = models[j.servo_id]
        bus.write(j.servo_id, m, "homing_offset", j.homing_offset)
        bus.write(j.servo_id, m, "max_position_limit", j.max_ticks)
        bus.write(j.servo_id, m, "min_position_limit", j.min_ticks)


def check_against_servos(calib: Calibration, bus: ServoBus, where: str) -> list[str]:
    """Problems between a calibration and the servos on the bus (empty: all good)."""
    problems = []
    models = bus.ping_all(list(calib.servo_ids))
    for j in calib.joints:
        m = models[j.servo_id]
        if m.name != j.servo_model:
            problems.append(f"servo {j.servo_id} ({j.joint}) is an {m.name}, the file says "
                            f"{j.servo_model}")
            continue
        offset = bus.read(j.servo_id, m, "homing_offset")
        if offset != j.homing_offset:
            problems.append(f"servo {j.servo_id} ({j.joint}) has Homing Offset {offset}, the "
                            f"file says {j.homing_offset} (another drive mode or offset?)")
        if bus.read(j.servo_id, m, "drive_mode") & 1:
            problems.append(f"servo {j.servo_id} ({j.joint}) is in reverse drive mode; the "
                            f"calibration's direction already covers mirroring")
        pos = bus.read(j.servo_id, m, "present_position")
        if not j.min_ticks - 50 <= pos <= j.max_ticks + 50:
            problems.append(f"servo {j.servo_id} ({j.joint}) is at {pos} ticks, outside the "
                            f"calibrated {j.min_ticks}–{j.max_ticks}")
    return problems
