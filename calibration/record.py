"""The calibration record: which servo drives which joint, and how its ticks map to radians.

Per joint: servo ID and model, zero (the Present Position at the model's zero angle,
i.e. the straight leg), direction (+1: ticks grow with the joint angle, −1: mirrored),
and the allowed range in ticks; plus the rig's length scale. Saved as versioned JSON,
written atomically. Loading validates everything and returns nothing on failure, with a
message that names the file and the field.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass

from controller.atomic import write_text_atomic
from controller.errors import FileFormatError

VERSION = 1
DEFAULT_RIG_SCALE = 1.0 / 20.0  # 1:20 with XL430-W250 servos (docs/calibration.md)
POSITION_RANGE = (0, 4095)  # single-turn position mode
# A rig from 1:100 (a 12 cm animal) to full size; the CPG runs √(1/scale) times faster.
RIG_SCALES = (0.01, 1.0)
# The servo models a calibration may name (hw.control_table.MODELS; a test keeps them equal).
SERVO_MODELS = ("xl430", "xm430")


@dataclass(frozen=True)
class JointCalibration:
    joint: str
    servo_id: int
    servo_model: str
    zero_ticks: int
    direction: int
    min_ticks: int
    max_ticks: int
    homing_offset: int = 0  # written to the servo's EEPROM by the driver
    # Position P, I, D Gain (control-table units, 0–16383); None: the model's factory
    # values, so gains another program left behind never carry over into a run.
    position_gains: tuple[int, int, int] | None = None


@dataclass(frozen=True)
class Calibration:
    joints: tuple[JointCalibration, ...]
    rig_scale: float = DEFAULT_RIG_SCALE
    version: int = VERSION

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.joint for j in self.joints)

    @property
    def servo_ids(self) -> tuple[int, ...]:
        return tuple(j.servo_id for j in self.joints)

    def to_json(self) -> str:
        joints = []
        for j in self.joints:
            row = asdict(j)
            gains = row.pop("position_gains")
            if gains is not None:
                row["position_gains"] = dict(zip("pid", gains, strict=True))
            joints.append(row)
        d = {"version": self.version, "rig_scale": self.rig_scale, "joints": joints}
        return json.dumps(d, indent=2) + "\n"

    def save(self, path: str | os.PathLike[str]) -> None:
        write_text_atomic(path, self.to_json())

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Calibration:
        where = str(path)
        try:
            with open(path) as f:
                raw = json.load(f)
        except FileNotFoundError:
            raise FileFormatError(f"{where}: no such calibration file; make one with "
                                  f"'trex calibrate --port PORT --out {where}'") from None
        except IsADirectoryError:
            raise FileFormatError(f"{where}: is a folder, not a calibration file") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise FileFormatError(f"{where}: not a JSON calibration file ({e})") from None
        except RecursionError:
            raise FileFormatError(f"{where}: nested too deeply to be a calibration file"
                                  ) from None
        return cls.from_dict(raw, where)

    @classmethod
    def from_dict(cls, raw: object, where: str = "calibration") -> Calibration:
        def bad(field: str, why: str) -> FileFormatError:
            return FileFormatError(f"{where}: {field}: {why}")

        if not isinstance(raw, dict):
            raise bad("(top level)", "expected a JSON object")
        unknown = sorted(set(raw) - {"version", "rig_scale", "joints"})
        if unknown:
            raise bad(unknown[0], "unknown field (known: version, rig_scale, joints)")
        version = raw.get("version")
        if version != VERSION:
            raise bad("version", f"{version!r} is not a calibration version this trex-gait "
                                 f"reads (expected {VERSION})")
        scale = raw.get("rig_scale", DEFAULT_RIG_SCALE)
        if isinstance(scale, bool) or not isinstance(scale, int | float) or \
                not math.isfinite(scale) or not RIG_SCALES[0] <= scale <= RIG_SCALES[1]:
            raise bad("rig_scale", f"must be a number in [{RIG_SCALES[0]:g}, "
                                   f"{RIG_SCALES[1]:g}], got {scale!r}")
        joints_raw = raw.get("joints")
        if not isinstance(joints_raw, list) or not joints_raw:
            raise bad("joints", "missing or empty; expected a list of joints")
        joints, seen_ids, seen_names = [], set(), set()
        for i, j in enumerate(joints_raw):
            joints.append(_joint(j, f"joints[{i}]", bad))
            jc = joints[-1]
            if jc.servo_id in seen_ids:
                raise bad(f"joints[{i}].servo_id", f"duplicate servo ID {jc.servo_id}")
            if jc.joint in seen_names:
                raise bad(f"joints[{i}].joint", f"duplicate joint {jc.joint!r}")
            seen_ids.add(jc.servo_id)
            seen_names.add(jc.joint)
        return cls(tuple(joints), float(scale), VERSION)

    def require_joints(self, names: tuple[str, ...] | list[str], where: str) -> None:
        missing = [n for n in names if n not in self.joint_names]
        if missing:
            raise FileFormatError(f"{where}: missing joint(s) {missing}; the calibration has "
                                  f"{list(self.joint_names)}")


def _joint(j: object, field: str, bad) -> JointCalibration:
    if not isinstance(j, dict):
        raise bad(field, "expected an object")
    keys = ("joint", "servo_id", "servo_model", "zero_ticks", "direction", "min_ticks",
            "max_ticks")
    for k in keys:
        if k not in j:
            raise bad(f"{field}.{k}", "missing")
    unknown = sorted(set(j) - {*keys, "homing_offset", "position_gains"})
    if unknown:
        raise bad(f"{field}.{unknown[0]}", "unknown field")
    if not isinstance(j["joint"], str) or not j["joint"]:
        raise bad(f"{field}.joint", f"must be a joint name, got {j['joint']!r}")
    for k in ("servo_id", "zero_ticks", "direction", "min_ticks", "max_ticks"):
        v = j[k]
        if isinstance(v, bool) or not isinstance(v, int):
            raise bad(f"{field}.{k}", f"must be a whole number, got {v!r}")
    if not isinstance(j["servo_model"], str) or j["servo_model"] not in SERVO_MODELS:
        raise bad(f"{field}.servo_model", f"{j['servo_model']!r} is not one of "
                                          f"{', '.join(SERVO_MODELS)}")
    if not 0 <= j["servo_id"] <= 252:
        raise bad(f"{field}.servo_id", f"must be 0–252, got {j['servo_id']}")
    if j["direction"] not in (1, -1):
        raise bad(f"{field}.direction", f"must be 1 or -1, got {j['direction']}")
    lo, hi = POSITION_RANGE
    for k in ("zero_ticks", "min_ticks", "max_ticks"):
        if not lo <= j[k] <= hi:
            raise bad(f"{field}.{k}", f"{j[k]} is outside the servo's range {lo}–{hi}")
    if j["min_ticks"] >= j["max_ticks"]:
        raise bad(f"{field}.min_ticks", f"min {j['min_ticks']} must be below max "
                                        f"{j['max_ticks']}")
    if not j["min_ticks"] <= j["zero_ticks"] <= j["max_ticks"]:
        raise bad(f"{field}.zero_ticks", f"{j['zero_ticks']} lies outside the joint's own "
                                         f"limits {j['min_ticks']}–{j['max_ticks']}; the zero "
                                         f"pose must be reachable")
    offset = j.get("homing_offset", 0)
    if isinstance(offset, bool) or not isinstance(offset, int) or \
            not -1_044_479 <= offset <= 1_044_479:
        raise bad(f"{field}.homing_offset", f"must be a whole number within ±1044479, got "
                                            f"{offset!r}")
    gains = j.get("position_gains")
    if gains is not None:
        if not isinstance(gains, dict) or set(gains) != {"p", "i", "d"} or any(
                isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 16383
                for v in gains.values()):
            raise bad(f"{field}.position_gains", f"must be {{\"p\": P, \"i\": I, \"d\": D}} "
                                                 f"with whole numbers 0–16383, got {gains!r}")
        gains = (gains["p"], gains["i"], gains["d"])
    return JointCalibration(**{k: j[k] for k in keys}, homing_offset=offset,
                            position_gains=gains)


def calibration_for_joints(ranges: dict[str, tuple[float, float]], servo_model: str = "xl430",
                           rig_scale: float = DEFAULT_RIG_SCALE) -> Calibration:
    """One servo per joint (IDs 1..n in `ranges`' order), zero at 2048, right leg mirrored.

    Each joint's range (rad) becomes its range in ticks. `trex.calibration_for_model`
    feeds it a model's joints; `trex emulate --model` builds its virtual servos from the
    result, so the file it writes matches them exactly.
    """
    from calibration.convert import TICKS_PER_RAD

    joints = []
    for i, (name, (lo, hi)) in enumerate(ranges.items()):
        direction = -1 if name.startswith("right_") else 1
        a, b = sorted(2048 + direction * x * TICKS_PER_RAD for x in (lo, hi))
        joints.append(JointCalibration(name, i + 1, servo_model, 2048, direction,
                                       max(0, math.floor(a)), min(4095, math.ceil(b))))
    return Calibration(tuple(joints), rig_scale)
