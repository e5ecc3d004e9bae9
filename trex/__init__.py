"""trex-gait as a library: every `trex` command is one of these calls.

    import trex
    r = trex.replay("results/tail/best.npz", steps=600)   # r.to_dict(): replay --json
    with trex.emulate(model="tail") as chain:              # virtual servos + calibration
        d = trex.deploy(port=chain.port, genome="results/tail/paper.npz",
                        calibration=chain.calibration_path, duration_s=2.0)

`trex` is the composition root: the one package that imports `controller`, `sim`, `hw`
and `calibration` together; `trex.cli` is a thin shell over these calls.
"""

from __future__ import annotations

import os as _os

# MuJoCo picks its OpenGL platform when it is first imported, which the imports below do:
# without a display, offscreen rendering (replay --video) needs EGL; with one, MuJoCo's
# default (GLFW) serves the viewer and rendering alike. A user's own MUJOCO_GL wins.
if not (_os.environ.get("DISPLAY") or _os.environ.get("WAYLAND_DISPLAY")):
    _os.environ.setdefault("MUJOCO_GL", "egl")

from trex.calibrating import calibrate, check_calibration, torque_report
from trex.deployment import DeployReport, DeploySession, deploy
from trex.emulation import Emulation, EmulationSpec, emulate
from trex.evaluating import EvaluationReport, evaluate
from trex.evolution import (
    PRESETS,
    EvolveSummary,
    RunConfig,
    config_from_dict,
    evolve,
    load_config,
)
from trex.genomes import GenomeFile, describe_genome, edit_genome, read_genome
from trex.identification import IdentifyReport, identify
from trex.models import calibration_for_model, describe_model
from trex.oscillator import CpgReport, cpg
from trex.parity import ParityReport, parity  # after the submodule: the name is the call
from trex.replaying import ReplayReport, replay
from trex.servos import rig_actuator, servo_defaults

__all__ = [
    "PRESETS",
    "CpgReport",
    "DeployReport",
    "DeploySession",
    "Emulation",
    "EmulationSpec",
    "EvaluationReport",
    "EvolveSummary",
    "GenomeFile",
    "IdentifyReport",
    "ParityReport",
    "ReplayReport",
    "RunConfig",
    "calibrate",
    "calibration_for_model",
    "check_calibration",
    "config_from_dict",
    "cpg",
    "deploy",
    "describe_genome",
    "describe_model",
    "edit_genome",
    "emulate",
    "evaluate",
    "evolve",
    "identify",
    "load_config",
    "parity",
    "read_genome",
    "replay",
    "rig_actuator",
    "servo_defaults",
    "torque_report",
]
