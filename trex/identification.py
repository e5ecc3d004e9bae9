"""`trex identify`: fit the physical servo model to a servo with a known arm on a bench.

The protocol (BAM-style, Duclusaud et al. 2024): the arm hangs from the servo; with the
factory D gain and several P gains the servo is sent step goals around the hanging
position, then a slow sweep, and finally lifted and let go with torque off (a free swing).
Every sample reads PWM, Present Load/Current, velocity, position, input voltage and
temperature in one read of addresses 124–146, as fast as the bus allows.

The fit, in two stages (docs/servo-model.md):
1. the motor's electrics by linear least squares on the torque-on samples: duty·V =
   R·I + kt·N·ω gives R and kt (the gear ratio N is the datasheet's);
2. the mechanics — armature, Coulomb, Stribeck and viscous friction and the gearbox
   efficiency — by matching the recorded positions with the model replayed on the recorded
   goals (scipy least squares in log space), the electrics held.
The report: position RMS on held-out segments (the sweep and the last P gain's steps)
with the default parameters and with the fitted ones.

Safety: goals stay inside the given position limits (±limit around the hanging position),
are reached through the firmware's own loop, and torque goes off at the end, on any error
and on Ctrl-C.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from controller.errors import ConfigError
from hw.bus import BusError, DynamixelBus
from hw.control_table import CENTER_TICK, POSITION_MODE, VELOCITY_UNIT_RPM, ServoModel
from hw.servo_physics import (
    PWM_FULL,
    TICKS_PER_RAD,
    Firmware,
    Load,
    ServoParameters,
    defaults,
    write_parameters,
)

# realtime_tick … present_temperature, one read per sample. Each sample is timed by the
# servo's own Realtime Tick (ms since boot), not by when the host got the answer: a busy
# host receives an answer milliseconds late, and a step response fitted on the host's
# clock then fits the host's delays.
BLOCK = (120, 27)
TICK_WRAP = 32768  # Realtime Tick counts 0 … 32 767 ms, then starts again
P_GAINS = (400, 800, 1600)  # the step segments' P gains; the last is held out
STEP_RAD = 0.5
# Every move is slew-limited by the servo's own velocity profile: 4 rad/s (Profile Velocity
# in 0.229 rpm units), below the XL430's 6.4 rad/s no-load speed.
PROFILE_UNITS = round(4.0 * 60 / (2 * math.pi) / VELOCITY_UNIT_RPM)
STEP_S = 1.5
SWEEP_S = 6.0
SWING_LIFT_RAD = 1.0
SWING_S = 4.0
VELOCITY_WEIGHT_S = 0.05
# The fit's restarts: how far each moves the first fit's friction back to the datasheet's.
RESTARTS: tuple[float, ...] = (0.5, 0.25)
FIT_RANGE = 4.0  # the mechanics are fitted within ÷ 4 … × 4 of the datasheet defaults
MECHANICS = ("armature_kgm2", "friction_coulomb_nm", "friction_stribeck_nm",
             "friction_viscous_nms", "gearbox_efficiency")


class Recording(NamedTuple):
    """One bench run, per sample (arrays of the same length)."""

    t: np.ndarray  # s from the start
    goal: np.ndarray  # rad from hanging, NaN: torque off
    position: np.ndarray  # rad from hanging
    velocity: np.ndarray  # rad/s
    current: np.ndarray  # A
    duty: np.ndarray  # −1..1
    voltage: np.ndarray  # V
    p_gain: np.ndarray  # the P gain in force
    segment: np.ndarray  # int: which excitation (see SEGMENTS)


SEGMENTS = ("steps", "steps", "steps", "sweep", "swing")  # index → kind (steps per P gain)


@dataclass
class IdentifyReport:
    servo_model: str
    parameters: dict[str, float]
    held_out_rms_deg_defaults: float
    held_out_rms_deg_fitted: float
    samples: int
    sample_rate_hz: float
    fit_s: float
    out: str
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"servo_model": self.servo_model, "parameters": self.parameters,
                "held_out_rms_deg_defaults": self.held_out_rms_deg_defaults,
                "held_out_rms_deg_fitted": self.held_out_rms_deg_fitted,
                "samples": self.samples, "sample_rate_hz": self.sample_rate_hz,
                "fit_s": self.fit_s, "out": self.out, **self.extra}


# -- the bench --------------------------------------------------------------------------
# Every item run_bench writes but Torque Enable and Goal Position (Operating Mode first: a
# mode change resets the gains and profiles, which are then restored after it).
RESTORED = ("operating_mode", "profile_velocity", "profile_acceleration",
            "min_position_limit", "max_position_limit", "return_delay_time",
            "position_p_gain")


class _Bench:
    def __init__(self, bus: DynamixelBus, dxl_id: int, model: ServoModel):
        self.bus, self.id, self.model = bus, dxl_id, model
        self.rows: list[tuple] = []
        self.first_tick: int | None = None
        self.last_tick = 0
        self.wrapped_ms = 0
        self.host_first = self.host_last = 0.0  # the host's clock, to check the servo's by
        self.goal: float | None = None
        self.p_gain = model.items["position_p_gain"].default
        self.segment = 0
        load = "present_current" if "present_current" in model.items else "present_load"
        self.load_item = model.items[load]

    def write(self, item: str, value: int) -> None:
        self.bus.write(self.id, self.model, item, value)

    def sample(self) -> None:
        raw = self.bus.read_block(self.id, *BLOCK)

        def at(address: int, size: int, signed: bool = True) -> int:
            i = address - BLOCK[0]
            return int.from_bytes(raw[i:i + size], "little", signed=signed)

        tick = at(120, 2, signed=False)
        self.host_last = time.monotonic()
        if self.first_tick is None:
            self.first_tick = self.last_tick = tick
            self.host_first = self.host_last
        elif tick < self.last_tick:
            # past 32 767 ms, back to 0: samples come far less than 32.8 s apart, so one
            # step back is one wrap (a servo rebooted mid-bench would read as one too)
            self.wrapped_ms += TICK_WRAP
        self.last_tick = tick
        load = at(126, 2)
        if self.model.current_unit_a:
            amps = load * self.model.current_unit_a
        else:
            amps = load / self.load_item.high * self.model.rated_stall_current_a
        self.rows.append((
            (tick + self.wrapped_ms - self.first_tick) / 1000.0,
            math.nan if self.goal is None else self.goal,
            (at(132, 4) - CENTER_TICK) / TICKS_PER_RAD,
            at(128, 4) * 0.229 * 2 * math.pi / 60, amps, at(124, 2) / PWM_FULL,
            at(144, 2, signed=False) / 10.0, self.p_gain, self.segment))

    def hold_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.sample()

    def goal_to(self, rad: float) -> None:
        self.goal = rad
        self.write("goal_position", round(CENTER_TICK + rad * TICKS_PER_RAD))

    def torque(self, on: bool) -> None:
        self.write("torque_enable", 1 if on else 0)
        if not on:
            self.goal = None

    def recording(self) -> Recording:
        host = self.host_last - self.host_first
        servo = self.rows[-1][0] if self.rows else 0.0
        if host > 1.0 and not 0.5 * host <= servo <= 2.0 * host:
            # a fit on a clock that stood still (or raced) would be nonsense, said politely
            raise BusError(f"servo {self.id}: its Realtime Tick(120) counted {servo:.2f} s "
                           f"while {host:.2f} s passed; its clock cannot time the bench "
                           f"(is it an X-series servo, and was it rebooted?)")
        cols = [np.asarray(c, dtype=float) for c in zip(*self.rows, strict=True)]
        t, goal, position, velocity, current, duty, voltage, p_gain, segment = cols
        return Recording(t, goal, position, velocity, current, duty, voltage, p_gain,
                         segment.astype(int))


def run_bench(bus: DynamixelBus, dxl_id: int, model: ServoModel, limit_rad: float,
              speed: float = 1.0) -> Recording:
    """The excitation protocol on one servo (torque off at the end and on any error).
    `speed` < 1 shortens every segment (tests)."""
    b = _Bench(bus, dxl_id, model)
    step = min(STEP_RAD, limit_rad)
    # What the bench changes, read first and put back at the end: a servo lent to the bench
    # goes back to its rig with its own limits, gains and timing (EEPROM ones included).
    saved = {item: bus.read(dxl_id, model, item) for item in RESTORED}
    try:
        b.torque(False)
        b.write("operating_mode", POSITION_MODE)
        b.write("profile_velocity", PROFILE_UNITS)
        b.write("profile_acceleration", 0)
        b.write("min_position_limit", round(CENTER_TICK - limit_rad * TICKS_PER_RAD))
        b.write("max_position_limit", round(CENTER_TICK + limit_rad * TICKS_PER_RAD))
        b.write("return_delay_time", 0)
        b.hold_for(0.3 * speed)
        for k, p in enumerate(P_GAINS):
            b.segment, b.p_gain = k, p
            b.write("position_p_gain", p)
            b.torque(True)
            for target in (step, -step, 0.5 * step, 0.0):
                b.goal_to(target)
                b.hold_for(STEP_S * speed)
        b.segment, b.p_gain = 3, model.items["position_p_gain"].default
        b.write("position_p_gain", b.p_gain)
        end = time.monotonic() + SWEEP_S * speed
        while time.monotonic() < end:  # a slow sweep: 0.4 → 1.2 Hz
            s = SWEEP_S * speed - (end - time.monotonic())
            f = 0.4 + 0.8 * s / (SWEEP_S * speed)
            b.goal_to(0.8 * step * math.sin(2 * math.pi * f * s))
            b.sample()
        b.goal_to(0.0)  # come to rest first: each segment starts from a still shaft
        b.hold_for(STEP_S * speed)
        b.segment = 4
        b.goal_to(min(SWING_LIFT_RAD, limit_rad))
        b.hold_for(STEP_S * speed)
        b.torque(False)  # let go: the free swing
        b.hold_for(SWING_S * speed)
    finally:
        with contextlib.suppress(Exception):
            bus.write(dxl_id, model, "torque_enable", 0)
        for item, value in saved.items():  # torque is off: EEPROM items are writable
            with contextlib.suppress(Exception):
                bus.write(dxl_id, model, item, value)
    return b.recording()


# -- the model on a recording ---------------------------------------------------------------
def simulate(rec: Recording, params: ServoParameters, arm: Load, model: ServoModel,
             rows: np.ndarray | None = None, profile_units: int = 0,
             velocities: bool = False) -> np.ndarray:
    """The model's position at each sample, replayed on the recorded goals through the same
    firmware loop and profile the virtual servos run (hw/virtual/physical_plant.py); each
    segment of `rows` (an excitation) starts from the recorded state, then runs on its own.
    `velocities`: (positions, velocities), shape (2, samples)."""
    from hw.virtual.physical_plant import PhysicalServoPlant

    rows = np.arange(len(rec.t)) if rows is None else rows
    out = np.full(len(rec.t), np.nan)
    vel = np.full(len(rec.t), np.nan)
    d_gain = model.items["position_d_gain"].default
    vmax = profile_units * VELOCITY_UNIT_RPM / 60.0 * 4096 if profile_units else 1e9
    seg = rec.segment[rows]
    starts = np.flatnonzero(np.r_[True, seg[1:] != seg[:-1]])
    for a, b in zip(starts, np.r_[starts[1:], len(rows)], strict=True):
        idx = rows[a:b]
        plant = PhysicalServoPlant(float(rec.t[idx[0]]), {0: params}, arm)
        plant.add(0, CENTER_TICK + float(rec.position[idx[0]]) * TICKS_PER_RAD)
        axis = plant.axes[0]
        axis.servo.velocity = float(rec.velocity[idx[0]])
        gain, goal = None, None
        for i in idx:
            if rec.p_gain[i] != gain:
                gain = int(rec.p_gain[i])
                plant.configure(0, 20.0, vmax, None,
                                Firmware(p_gain=gain, d_gain=d_gain,
                                         profiled=bool(profile_units)))
            g = None if math.isnan(rec.goal[i]) else CENTER_TICK + rec.goal[i] * TICKS_PER_RAD
            if g != goal:
                plant.command(0, g)
                goal = g
            plant.advance(float(rec.t[i]))
            out[i], vel[i] = axis.servo.angle, axis.servo.velocity
    return np.stack([out, vel]) if velocities else out


def _electrics(rec: Recording, gear_ratio: float) -> tuple[float, float]:
    """(R, kt) from duty·V = R·I + kt·N·ω over the torque-on samples."""
    on = ~np.isnan(rec.goal)
    a = np.column_stack([rec.current[on], gear_ratio * rec.velocity[on]])
    (r, kt), *_ = np.linalg.lstsq(a, rec.duty[on] * rec.voltage[on], rcond=None)
    return float(r), float(kt)


def _rms_deg(rec: Recording, params: ServoParameters, arm: Load, model: ServoModel,
             rows: np.ndarray) -> float:
    sim = simulate(rec, params, arm, model, rows, PROFILE_UNITS)
    return float(np.degrees(np.sqrt(np.nanmean((sim[rows] - rec.position[rows]) ** 2))))


def fit(rec: Recording, servo_model: str, model: ServoModel, arm: Load
        ) -> tuple[ServoParameters, dict[str, Any]]:
    from scipy.optimize import least_squares

    base = defaults(servo_model)
    r, kt = _electrics(rec, base.gear_ratio)
    if not (r > 0 and kt > 0):
        raise ConfigError("the recording does not determine the motor (no torque-on "
                          "motion?); check the arm and the position limits")
    start = base.to_dict() | {"resistance_ohm": r - base.supply_resistance_ohm,
                              "kt_nm_per_a": kt}
    train = np.flatnonzero(~np.isin(rec.segment, (2, 3)))
    # Every 4th sample keeps the fit's cost down; the model still steps at 1 kHz.
    train = train[::4]

    def params_of(x: np.ndarray) -> ServoParameters:
        values = dict(start)
        for name, v in zip(MECHANICS, np.exp(x), strict=True):
            values[name] = min(float(v), 1.0) if name == "gearbox_efficiency" else float(v)
        return ServoParameters(**values)

    def residual(x: np.ndarray) -> np.ndarray:
        pos, vel = simulate(rec, params_of(x), arm, model, train, PROFILE_UNITS, True)
        # Velocity errors count too (1 rad/s as 0.05 rad): viscous friction shows in speed.
        r = np.concatenate([pos[train] - rec.position[train],
                            VELOCITY_WEIGHT_S * (vel[train] - rec.velocity[train])])
        return np.nan_to_num(r, nan=1.0)

    x0 = np.log([start[n] for n in MECHANICS])
    # Within FIT_RANGE × the datasheet either way (a servo of this model, not another).
    # Bounded, the solver also scales its steps to the box: on 16 bench recordings every
    # checked parameter came back within 7.2 %, where unbounded fits stopped 17-45 % off on
    # 4 of them (docs/servo-model.md).
    box = (x0 - np.log(FIT_RANGE), x0 + np.log(FIT_RANGE))
    # A 1 % difference step: at 2 % the Jacobian straddles the stick-slip and firmware-tick
    # kinks and the fit stopped early, viscous traded against Coulomb friction.
    options = {"diff_step": 0.01, "max_nfev": 80, "xtol": 1e-6, "ftol": 1e-8, "bounds": box}
    sol = least_squares(residual, x0, **options)
    evaluations = int(sol.nfev)
    # More starts from the first fit, its friction moved back towards the datasheet's by
    # each fraction: the cost has separate basins where one friction term runs away
    # (Stribeck 6.5 x, 2.9 x and 0.71 x seen, the last at 30 x the minimum's cost, the
    # rest within 2 %) and a difference step cannot cross the cliff between them (the
    # static friction decides whether the shaft breaks free on each step). Lowest kept.
    friction = [MECHANICS.index(n) for n in MECHANICS if n.startswith("friction")]
    first = sol.x
    for back in RESTARTS:
        x1 = first.copy()
        x1[friction] = (1 - back) * x1[friction] + back * x0[friction]
        again = least_squares(residual, x1, **options)
        evaluations += int(again.nfev)
        if again.cost < sol.cost:
            sol = again
    fitted = params_of(sol.x)
    return fitted, {"electrics": {"resistance_ohm": r, "kt_nm_per_a": kt},
                    "fit_evaluations": evaluations}


def identify(port: str, dxl_id: int, arm_mass_kg: float, arm_length_m: float,
             out: str | os.PathLike[str], baud: int = 1_000_000, limit_rad: float = 1.2,
             speed: float = 1.0) -> IdentifyReport:
    """Record the bench protocol on servo `dxl_id` at `port`, fit, write `out` (.json)."""
    from controller.atomic import check_writable

    for name, v, top in (("arm_mass_kg", arm_mass_kg, 100.0), ("arm_length_m", arm_length_m,
                                                                10.0),
                         ("limit_rad", limit_rad, math.pi)):
        if isinstance(v, bool) or not isinstance(v, int | float) or not (
                math.isfinite(v) and 0 < v <= top):
            raise ConfigError(f"{name} must be a positive number up to {top:g}, got {v!r}")
    check_writable(out, "out", (".json",))
    if isinstance(dxl_id, bool) or not isinstance(dxl_id, int) or not 0 <= dxl_id <= 252:
        raise ConfigError(f"dxl_id must be a servo ID from 0 to 252, got {dxl_id!r}")
    bus = DynamixelBus(port, baud)
    bus.open()
    try:
        model = bus.ping_all([dxl_id])[dxl_id]
        rec = run_bench(bus, dxl_id, model, limit_rad, speed)
    finally:
        bus.close()
    arm = Load(arm_mass_kg, arm_length_m)
    t0 = time.perf_counter()
    params, extra = fit(rec, model.name, model, arm)
    held = np.flatnonzero(np.isin(rec.segment, (2, 3)))
    before = _rms_deg(rec, defaults(model.name), arm, model, held)
    after = _rms_deg(rec, params, arm, model, held)
    write_parameters(out, model.name, params)
    span = float(rec.t[-1] - rec.t[0])
    return IdentifyReport(model.name, params.to_dict(), before, after, len(rec.t),
                          len(rec.t) / span if span > 0 else 0.0,
                          time.perf_counter() - t0, str(out), extra)
