"""`trex calibrate`'s calls: check a calibration file, make one on the servos, and the
torque report (a full-size genome's peak joint torques scaled to the rig)."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from calibration.procedure import check_against_servos, run_procedure, store_in_eeprom
from calibration.prompts import Prompts, TerminalPrompts
from calibration.record import DEFAULT_RIG_SCALE, RIG_SCALES, Calibration
from calibration.scaling import scale_torque
from controller.atomic import check_writable
from controller.errors import ConfigError
from hw.bus import DynamixelBus
from hw.ids import parse_ids
from trex.genomes import MAX_RECORDED_STEPS, read_genome

DEFAULT_JOINTS = ("left_hip", "left_knee", "left_ankle", "right_hip", "right_knee",
                  "right_ankle")
MIN_RIG_SCALE, MAX_RIG_SCALE = RIG_SCALES


def check_rig_scale(scale: float | None) -> float:
    s = DEFAULT_RIG_SCALE if scale is None else scale
    if not (math.isfinite(s) and MIN_RIG_SCALE <= s <= MAX_RIG_SCALE):
        raise ConfigError(f"rig_scale must be in [{MIN_RIG_SCALE:g}, {MAX_RIG_SCALE:g}], "
                          f"got {s}")
    return s


@dataclass(frozen=True)
class CalibrationCheck:
    calibration: Calibration
    problems: list[str]  # against the servos; empty when they match (or none were asked)


def check_calibration(path: str | os.PathLike[str], port: str | None = None,
                      baud: int = 1_000_000) -> CalibrationCheck:
    """Load and validate a calibration file, and with `port`, compare it with the servos."""
    calib = Calibration.load(path)
    problems: list[str] = []
    if port:
        bus = DynamixelBus(port, baud)
        bus.open()
        try:
            problems = check_against_servos(calib, bus, str(path))
        finally:
            bus.close()
    return CalibrationCheck(calib, problems)


def calibrate(port: str, out: str | os.PathLike[str], joints: tuple[str, ...] = DEFAULT_JOINTS,
              ids: list[int] | str | None = None, write_eeprom: bool = False,
              rig_scale: float | None = None, baud: int = 1_000_000,
              prompts: Prompts | None = None) -> Calibration:
    """The guided procedure on the servos at `port`, saved to `out`.

    `out` is checked writable before any servo is touched; with `write_eeprom` the servos'
    EEPROM is written only after the file is saved, so their offsets are always on record.
    """
    if os.path.splitext(str(out))[1].lower() != ".json":
        raise ConfigError(f"out {str(out)!r}: a calibration file name ends in .json")
    check_writable(out, "out")
    names = [j.strip() for j in joints if j.strip()]
    if not names or len(set(names)) != len(names):
        raise ConfigError(f"joints must be distinct names, got {list(joints)}")
    id_list = (parse_ids(ids) if isinstance(ids, str) else list(ids) if ids is not None
               else list(range(1, len(names) + 1)))
    if len(id_list) != len(names):
        raise ConfigError(f"{len(names)} joints but {len(id_list)} IDs; give one ID per joint")
    scale = check_rig_scale(rig_scale)
    bus = DynamixelBus(port, baud)
    bus.open()
    try:
        calib = run_procedure(bus, names, id_list, prompts or TerminalPrompts(), write_eeprom,
                              scale)
        calib.save(out)
        if write_eeprom:
            store_in_eeprom(calib, bus)
    finally:
        bus.close()
    return calib


def torque_report(genome: str | os.PathLike[str], rig_scale: float | None = None
                  ) -> dict[str, Any]:
    """Replay a full-size genome, scale its peak joint torques by s⁴, compare to stall."""
    from hw.control_table import XL430_W250
    from sim.readout import SensorLayout
    from sim.replay import replay

    s = check_rig_scale(rig_scale)
    g = read_genome(genome)
    g.require_no_hip_yaw("the torque report")
    if g.steps > MAX_RECORDED_STEPS:
        raise ConfigError(f"{genome}: {g.steps} steps are more than the torque report "
                          f"records ({MAX_RECORDED_STEPS}, one hour)")
    built = g.build()
    g.require_joints(built.joint_names)
    _result, rec = replay(built, g.vector, g.brain, g.steps, record=True)
    assert rec is not None
    layout = SensorLayout.of(built.model, built.joint_names, built.destination)
    forces = np.abs(rec.sensordata[:, 0, layout.slices["force"]])
    # Torques scale as s⁴: a genome evolved at scale g.scale, to the rig at s.
    peak = np.nanmax(forces, axis=0) / g.scale**4
    rows = [{"joint": n, "full_size_peak_nm": float(f), "rig_peak_nm": scale_torque(f, s),
             "stall_nm": XL430_W250.stall_torque_nm,
             "fraction_of_stall": scale_torque(f, s) / XL430_W250.stall_torque_nm}
            for n, f in zip(built.joint_names, peak, strict=True)]
    return {"scale": s, "joints": rows}


def calibrate_camera(source: str, out: str | os.PathLike[str], square_m: float = 0.04):
    """Intrinsics of the camera at `source` from views of the ChArUco board
    (calibration/charuco.py), written to `out` (.json); returns them."""
    from calibration.charuco import calibrate, capture
    from controller.atomic import check_writable

    if isinstance(square_m, bool) or not isinstance(square_m, int | float) or not (
            math.isfinite(square_m) and 0 < square_m <= 1):
        raise ConfigError(f"square_m must be in (0, 1] m, got {square_m!r}")
    check_writable(out, "out", (".json",))
    cam = calibrate(capture(source), square_m)
    cam.save(out)
    return cam
