"""`trex.emulate`: virtual Dynamixel servos on a pseudo-terminal, for a model or a count.

An `EmulationSpec` says which servos (a count, IDs, or one per joint of a model), what
moves their shafts (the physical servo model, bare or with a bench pendulum, or the MuJoCo
rig twin), the servos' physical parameters, injected faults and the bus speed.
`emulate()` starts them and is a context manager: inside it `port` is the pty a
dynamixel-sdk program opens, `calibration_path` a calibration file that matches the
servos (for a model), and with the twin, `body_path` the pty that streams its body state.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import tempfile
from dataclasses import dataclass

from calibration.record import Calibration
from controller.atomic import check_writable
from controller.errors import ConfigError
from hw.body_link import BodyStream
from hw.control_table import BAUD_RATES, MODELS, check_baud
from hw.ids import MAX_ID
from hw.servo_physics import Load, read_parameters
from hw.virtual.bus import VirtualBus
from hw.virtual.chain import VirtualChain
from hw.virtual.faults import FaultInjector, parse_faults
from trex.camera_stream import TwinCamera
from trex.models import calibration_for_model
from trex.twin import TwinPlant, attach_twin

SERVO_MODELS = tuple(MODELS)
FACTORY_BAUD = 57_600  # X-series as shipped: Baud Rate 1 (e-Manual)
RIG_BAUD = 1_000_000  # trex deploy's default: a 60 Hz loop needs it
PLANTS = ("servo", "pendulum", "twin")
MAX_ARM_KG, MAX_ARM_M = 100.0, 10.0  # a bench arm, not a typo of 1e6


@dataclass(frozen=True)
class EmulationSpec:
    """Which virtual servos to serve and how they behave."""

    servos: int | None = None  # IDs 1..servos, unless `ids` or `model`
    ids: tuple[int, ...] | None = None
    servo_model: str = "xl430"
    model: str | None = None  # one servo per actuated joint of this model
    # What moves the shafts: "servo" (the physical servo model, no load), "pendulum" (the
    # model with a bench arm of arm_mass_kg at arm_length_m, hanging down at Present
    # Position 2048), or the rig "twin".
    plant: str = "servo"
    arm_mass_kg: float | None = None
    arm_length_m: float | None = None
    servo_params: str | None = None  # a parameter file (JSON): the "true" servo's physics
    camera: str | None = None  # "WxH@FPS": the twin's overhead camera as an MJPEG stream
    faults: str = ""  # e.g. "drop:0.05@2,overload=100@3" (hw/virtual/faults.py)
    fault_seed: int = 0
    # The servos' Baud Rate; None: a rig for a model is configured for trex deploy's 1 Mbps,
    # loose servos (servos, ids) come at the e-Manual's factory 57600.
    baud: int | None = None
    wire_accurate: bool = False  # delay replies by the byte time plus Return Delay Time

    @property
    def bus_baud(self) -> int:
        if self.baud is not None:
            return self.baud
        return RIG_BAUD if self.model is not None else FACTORY_BAUD

    def check(self) -> None:
        if self.servo_model not in MODELS:
            raise ConfigError(f"servo_model {self.servo_model!r}: choose "
                              f"{' or '.join(SERVO_MODELS)}")
        if self.plant not in PLANTS:
            raise ConfigError(f"plant {self.plant!r}: choose servo, pendulum or twin")
        arm = (self.arm_mass_kg, self.arm_length_m)
        if self.plant == "pendulum":
            for name, value, top in (("arm_mass_kg", arm[0], MAX_ARM_KG),
                                     ("arm_length_m", arm[1], MAX_ARM_M)):
                if value is None or isinstance(value, bool) or not isinstance(
                        value, int | float) or not (math.isfinite(value) and 0 < value <= top):
                    raise ConfigError(f"{name} must be a positive number up to {top:g} with "
                                      f"plant pendulum, got {value!r}")
        elif arm != (None, None):
            raise ConfigError("arm_mass_kg and arm_length_m belong to plant pendulum (the "
                              "bench arm); drop them or add plant pendulum")
        if self.camera is not None:
            from trex.camera_stream import parse_camera

            parse_camera(self.camera)
            if self.plant != "twin":
                raise ConfigError("camera renders the rig twin: it needs plant twin")
        if self.plant == "twin" and self.model != "rig":
            raise ConfigError("plant twin needs model rig (the twin to run)")
        check_baud(self.bus_baud)
        chosen = sum(x is not None for x in (self.servos, self.ids, self.model))
        if chosen == 0:
            raise ConfigError("say which servos: servos N, ids 1,2,… or model NAME")
        if chosen > 1:
            raise ConfigError("give one of servos, ids and model, not several")
        if self.servos is not None and (isinstance(self.servos, bool) or not isinstance(
                self.servos, int) or not 1 <= self.servos <= MAX_ID):
            raise ConfigError(f"servos must be a whole number from 1 to {MAX_ID}, got "
                              f"{self.servos!r}")
        if self.ids is not None and (not self.ids or len(set(self.ids)) != len(self.ids) or any(
                isinstance(i, bool) or not isinstance(i, int) or not 0 <= i <= MAX_ID
                for i in self.ids)):
            raise ConfigError(f"ids must be distinct whole numbers from 0 to {MAX_ID}, got "
                              f"{list(self.ids)}")
        if isinstance(self.fault_seed, bool) or not isinstance(self.fault_seed, int):
            raise ConfigError(f"fault_seed must be a whole number, got {self.fault_seed!r}")
        if self.fault_seed < 0:
            raise ConfigError(f"fault_seed must be 0 or more, got {self.fault_seed}")


def control_table(servo_model: str = "xl430") -> list[dict]:
    """The control table the virtual servos implement, in address order (to set beside the
    e-Manual): name, address, size, access, area, default and range of every item."""
    if servo_model not in MODELS:
        raise ConfigError(f"servo_model {servo_model!r}: choose {' or '.join(SERVO_MODELS)}")
    items = sorted(MODELS[servo_model].items.items(), key=lambda kv: kv[1].address)
    return [{"name": name, "address": it.address, "size": it.size,
             "access": "RW" if it.writable else "R", "area": "EEPROM" if it.eeprom else "RAM",
             "default": it.default, "range": [it.low, it.high]} for name, it in items]


def build_chain(spec: EmulationSpec) -> tuple[VirtualChain, Calibration | None]:
    """The chain a spec describes, and for a model the calibration that matches it."""
    spec.check()
    faults = FaultInjector(parse_faults(spec.faults), seed=spec.fault_seed)
    baud_value = {v: k for k, v in BAUD_RATES.items()}[spec.bus_baud]
    calib = None
    if spec.model is not None:
        calib = calibration_for_model(spec.model, spec.servo_model)
        models = {j.servo_id: MODELS[j.servo_model] for j in calib.joints}
        start: dict[int, float] | None = {j.servo_id: j.zero_ticks + 0.0 for j in calib.joints}
    else:
        ids = list(spec.ids) if spec.ids is not None else list(range(1, (spec.servos or 0) + 1))
        models = {i: MODELS[spec.servo_model] for i in ids}
        start = None
    named = {i for f in faults.faults if f.ids is not None for i in f.ids}
    unknown = sorted(named - set(models))
    if unknown:
        raise ConfigError(f"faults name servo {unknown[0]}, which is not on the chain "
                          f"(IDs {', '.join(map(str, sorted(models)))})")
    params = None
    if spec.servo_params is not None:
        which, truth = read_parameters(spec.servo_params)
        wrong = sorted({m.name for m in models.values()} - {which})
        if wrong:
            raise ConfigError(f"servo_params {spec.servo_params} is for {which}, the servos "
                              f"are {wrong[0]} (servo_model)")
        # On the twin the twin's joints take the file (Emulation), not the chain's shafts.
        params = None if spec.plant == "twin" else {i: truth for i in models}
    load = Load(spec.arm_mass_kg or 0.0, spec.arm_length_m or 0.0) \
        if spec.plant == "pendulum" else None
    chain = VirtualChain(models, faults=faults, start_ticks=start, servo_params=params,
                         load=load)
    for s in chain.servos:
        s.set("baud_rate", baud_value)
    return chain, calib


class Emulation:
    """Running virtual servos; a context manager (use `emulate()` to make one)."""

    def __init__(self, spec: EmulationSpec, calibration_path: str | os.PathLike[str] | None):
        self.spec = spec
        self.chain, self.calibration = build_chain(spec)
        self.twin: TwinPlant | None = None
        if spec.plant == "twin":
            from sim.variants import build_variant

            assert self.calibration is not None  # check(): the twin needs model rig
            if spec.servo_params is None:
                # The rig model's linearised actuators: the servos evolution simulated.
                self.twin = attach_twin(self.chain, self.calibration, build_variant("rig"))
            else:
                # The "true" servos: the exact servo model drives every joint, every
                # physics step (what `trex parity --truth-params` runs).
                from trex.servos import read_parameters, rig_model

                truth = read_parameters(spec.servo_params)[1]
                self.twin = attach_twin(self.chain, self.calibration,
                                        rig_model(spec.servo_params), truth, exact=True)
        if calibration_path is not None:
            if self.calibration is None:
                raise ConfigError("calibration_path needs model (the joints to calibrate: "
                                  "--model)")
            check_writable(calibration_path, "calibration_path", (".json",))
        self._asked_path = calibration_path
        self._tmp: str | None = None
        self.calibration_path: str | None = None
        self.camera: TwinCamera | None = None  # with spec.camera
        self.tags_path: str | None = None
        self.camera_calibration_path: str | None = None
        # As on a real bus, a servo answers only at its own Baud Rate.
        self.bus = VirtualBus(self.chain, wire_accurate=spec.wire_accurate, check_baud=True)
        self.body: BodyStream | None = None

    @property
    def port(self) -> str:
        return self.bus.path

    @property
    def body_path(self) -> str | None:
        return self.body.path if self.body is not None else None

    @property
    def camera_url(self) -> str | None:
        return self.camera.url if self.camera is not None else None

    def _start_camera(self) -> None:
        """The twin's camera: its tags file and its intrinsics written beside the
        calibration, then the render thread and the MJPEG server."""
        from trex.camera_stream import RIG_TAGS_TOML, parse_camera, rig_tags, tagged_model

        assert self.twin is not None and self.spec.camera is not None
        folder = os.path.dirname(self.calibration_path or "") or self._scratch()
        self.tags_path = os.path.join(folder, "tags.toml")
        with open(self.tags_path, "w", encoding="utf-8") as f:
            f.write(RIG_TAGS_TOML)
        layout = rig_tags()
        width, height, fps = parse_camera(self.spec.camera)
        from sim.variants import build_variant

        model = tagged_model(build_variant("rig"), layout)
        camera = TwinCamera(self.twin, self.chain.lock, model, width, height, fps)
        self.camera_calibration_path = os.path.join(folder, "camera.json")
        camera.intrinsics().save(self.camera_calibration_path)
        camera.start()
        self.camera = camera

    def _scratch(self) -> str:
        if self._tmp is None:
            self._tmp = tempfile.mkdtemp(prefix="trex-emulate-")
        return self._tmp

    def _twin_sample(self):
        assert self.twin is not None
        with self.chain.lock:
            self.chain.plant.advance(self.chain.clock())
            return self.twin.body_state()

    def __enter__(self) -> Emulation:
        if self.calibration is not None:
            path = self._asked_path
            if path is None:
                path = os.path.join(self._scratch(), "calibration.json")
            self.calibration.save(path)
            self.calibration_path = str(path)
        self.bus.start()
        if self.twin is not None:
            self.body = BodyStream(self._twin_sample)
        if self.spec.camera is not None:
            self._start_camera()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self.camera is not None:
            self.camera.close()
            self.camera = None
        if self.body is not None:
            self.body.close()
        self.bus.stop()
        if self._tmp is not None:
            with contextlib.suppress(OSError):
                shutil.rmtree(self._tmp)
            self._tmp = None


def emulate(model: str | None = None, servos: int | None = None,
            ids: tuple[int, ...] | list[int] | None = None, servo_model: str = "xl430",
            plant: str = "servo", faults: str = "", fault_seed: int = 0,
            baud: int | None = None, wire_accurate: bool = False,
            calibration_path: str | os.PathLike[str] | None = None,
            arm_mass_kg: float | None = None, arm_length_m: float | None = None,
            servo_params: str | os.PathLike[str] | None = None,
            camera: str | None = None) -> Emulation:
    """Virtual servos for `model` (one per joint, and a matching calibration file at
    `calibration_path`, or in a temporary folder removed on exit) or for `servos` / `ids`.

        with trex.emulate(model="tail") as chain:
            trex.deploy(port=chain.port, calibration=chain.calibration_path, ...)
    """
    spec = EmulationSpec(servos=servos, ids=None if ids is None else tuple(ids),
                         servo_model=servo_model, model=model, plant=plant, faults=faults,
                         fault_seed=fault_seed, baud=baud, wire_accurate=wire_accurate,
                         arm_mass_kg=arm_mass_kg, arm_length_m=arm_length_m,
                         servo_params=None if servo_params is None else str(servo_params),
                         camera=camera)
    return Emulation(spec, calibration_path)
