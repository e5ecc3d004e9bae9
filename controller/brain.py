"""The controller: ANN → 4 CPG parameters → Matsuoka–Taga CPG → joint targets.

One `Controller` ticks P genomes at once (P = 1 for a single body). Per tick:

1. the ANN's 6 inputs from the body state (controller/observation.py);
2. the ANN's 4 outputs F ∈ (0, 1), each mapped linearly onto one CPG parameter's range
   (`BrainConfig.outputs`, configurable; the defaults and the reasons are in
   docs/controller.md);
3. one CPG tick (controller/cpg.py), four neurons: an extensor/flexor pair per leg, the
   legs coupled in anti-phase;
4. joint targets, linear in the CPG outputs: hip = stance + offset + g_h·(y_ext − y_flex),
   knee = stance + g_k·y_flex (the knee folds while the leg swings forward), and the ankle
   cancels both so the foot stays parallel to the torso;
5. the reflexes, off by default: arrival (the tonic drive fades near the destination),
   steering (each hip's swing skewed by the destination's bearing) and balance (both hips
   offset by the torso's pitch), docs/controller.md;
6. for the first `ramp_s` seconds, a smooth blend from the pose the body had at reset, so
   the CPG never jolts the body; then a clamp to the joint limits.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from controller.ann import FoldedAnn
from controller.cpg import CpgInputs, MatsuokaCpg, two_leg_network
from controller.errors import ConfigError
from controller.genome import decode
from controller.interfaces import BodyState, JointLimits
from controller.observation import (
    DISTANCE_NORM_M,
    N_INPUTS,
    EyeGeometry,
    InputScale,
    eye_geometry,
    ground_distances,
    raw_inputs,
    squared_ground_distances,
)

CONTROL_DT = 1.0 / 60.0

# name -> (default value when the ANN does not set it, (low, high) when it does)
PARAMETERS: dict[str, tuple[float, tuple[float, float]]] = {
    "u_left": (0.8, (0.25, 1.5)),  # tonic input of the left pair: left stride amplitude
    "u_right": (0.8, (0.25, 1.5)),  # tonic input of the right pair
    "rate_scale": (1.0, (0.5, 2.0)),  # k: T_r and T_a both × k, cadence × k
    "hip_offset": (0.0, (-0.3, 0.3)),  # rad added to both hips: lean of the legs
    "fatigue": (2.5, (1.5, 3.5)),  # b; the range keeps a < 1 + b
    "output_gain": (1.0, (0.5, 2.0)),  # × on the oscillating part of every target
}
DEFAULT_OUTPUTS: tuple[str, ...] = ("u_left", "u_right", "rate_scale", "hip_offset")
# The range every BrainConfig number must lie in: wide enough for any sane experiment, and
# closed, so a file cannot hand the servos a gain of 1e300 (POSITIVE ones exclude 0).
BOUNDS: dict[str, tuple[float, float]] = {
    "t_r": (0, 1e3), "t_a": (0, 1e3), "a": (0, 100), "c": (0, 100),
    "feedback_gain": (-100, 100), "hip_gain": (0, 10), "knee_gain": (0, 10),
    "temperature": (0, 100), "ramp_s": (0, 60), "dt": (0, 1), "distance_scale_m": (0, 1e4),
    "stop_radius_m": (0, 100), "stop_ramp_m": (0, 100), "stop_hold_m": (0, 100),
    "stop_filter_s": (0, 10), "stand_pitch_gain": (-10, 10), "steer_gain": (-10, 10),
    "steer_max": (0, 2.0),
    "knee_lead": (0, 1), "knee_lead_s": (0, 10), "knee_unfold_s": (0, 10),
    "pitch_gain": (-10, 10), "pitch_ref": (-1, 1), "pitch_rate_gain": (-10, 10),
    "pitch_rate_s": (0, 10), "yaw_gain": (-10, 10), "yaw_max": (0, 10),
    "yaw_deadband": (0, 1.0), "push_off": (0, 5), "eye_distance_filter_s": (0, 10)}
POSITIVE = ("t_r", "t_a", "temperature", "dt", "distance_scale_m", "stop_ramp_m",
            "knee_lead_s", "pitch_rate_s")
FLAGS = ("mirror_right_turns",)
RANGE_LIMIT = 100.0  # |low|, |high| of any CPG parameter's range (ranges are closed too)
# The oscillator's state at an episode's start: rest plus this on x, the left extensor and
# right flexor first, so the legs start in anti-phase.
START_KICK = np.array([0.1, 0.0, 0.0, 0.1])


def _finite(v: float) -> bool:
    """math.isfinite, and False for a whole number too large for a float (TOML and JSON
    allow them; math.isfinite would raise OverflowError)."""
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def _short(v: object) -> str:
    """A value for a message: a 400-digit number is cut, so the message stays one line."""
    text = repr(v)
    return text if len(text) <= 40 else f"{text[:20]}…({len(text)} characters)"


@dataclass(frozen=True)
class BrainConfig:
    """Everything but the genome. Rates are the paper's T (1/s)."""

    t_r: float = 5.0
    t_a: float = 2.5
    a: float = 2.0  # within-leg mutual inhibition
    c: float = 1.0  # between-leg inhibition (anti-phase lock)
    feedback_gain: float = 0.0  # s_i = ±gain · (hip angle − stance); 0 = open loop
    outputs: tuple[str, ...] = DEFAULT_OUTPUTS
    ranges: dict[str, tuple[float, float]] = field(default_factory=dict)  # overrides
    hip_gain: float = 0.6  # rad per unit of (y_ext − y_flex)
    knee_gain: float = 0.8  # rad per unit of y_flex
    temperature: float = 1.0  # T of eq. (4)
    ramp_s: float = 1.0
    dt: float = CONTROL_DT
    distance_scale_m: float = DISTANCE_NORM_M  # the start distance; 15·scale on the rig
    # The arrival reflex (docs/controller.md, "Stopping"): the tonic drive of every neuron
    # × clip((d − stop_radius) / stop_ramp, 0, 1), d the nearer eye's ground distance to
    # the destination, full-size metres (× distance_scale_m / 15 on the rig). 0 = off: the
    # paper's brain, and every genome evolved before it.
    stop_radius_m: float = 0.0
    stop_ramp_m: float = 1.0
    # … held (docs/controller.md, "Stopping"): once the nearer eye has reached the stop
    # radius (gate 0), the legs stay stopped until that eye is more than stop_hold_m
    # beyond the ramp's outer edge. A body standing at the radius sways across it; without
    # the hold each sway restarts its legs, and a walk that restarts with the goal beside
    # or behind it walks away (measured). 0 = off: it walks on as soon as it is outside the
    # radius again, as for every genome before it.
    stop_hold_m: float = 0.0
    # … judged on a steadier reading (docs/controller.md, "Stopping"): each eye's squared
    # ground distance low-passed with this time constant (s) before the gate takes the
    # nearer. From ~5 m up, a ground distance is the small leg of a long triangle: at
    # 1.5 m, a 5 % range error moves it by ~0.9 m, so one noisy tick could close (and,
    # with the hold, latch) the gate 0.5 m short of the goal. The square is filtered
    # because it is linear in the squared range, so the noise averages out unbiased.
    # 0 = the gate reads the sight as the network does, as for every genome before it.
    stop_filter_s: float = 0.0
    # Standing balance (docs/controller.md, "Stopping"): as the arrival reflex stills the
    # legs, both ankles + stand_pitch_gain · (1 − gate) · pitch (rad, nose-down positive,
    # the sensed torso pitch), not taken back by the hips: the whole body leans about its
    # feet, an ankle strategy for a body that stands on a pose its walk never held still.
    # 0 = off: it stands on the stance pose alone, as for every genome before it.
    stand_pitch_gain: float = 0.0
    # The steering reflex (docs/controller.md, "Steering"): the right hip's swing about its
    # centre × (1 + s), the left's × (1 − s), the ankles compensating, with
    # s = clip(steer_gain · θ̄, ±steer_max), θ̄ the circular mean of the eyes' bearings of
    # the destination (rad, positive to the left). 0 = off, as for every genome before it.
    # A skew past 1 reverses the inner hip's swing: that leg steps back, a tighter turn.
    steer_gain: float = 0.0
    steer_max: float = 0.9
    # Bilateral symmetry (docs/controller.md, "Mirrored turns"): an individual whose
    # destination lies to the right when first seen runs mirrored for the episode, left
    # and right swapped in all it senses and drives, so that every right turn is the
    # gait's own left turn. False: one side for all, as for every genome before it.
    mirror_right_turns: bool = False
    # The knee's timing (docs/controller.md, "Knee timing"): the knee's fold is
    # (1 − knee_lead)·y_flex + knee_lead·max(0, protraction), protraction the hip swing's
    # forward rate × knee_lead_s / rate_scale. A knee that folds while the hip protracts
    # is straight again when the leg is forward, so the foot lands as the hip turns back
    # instead of mid-swing. 0 = the paper's map.
    knee_lead: float = 0.0
    # A gain: 1/ω of a single pair at 0.66 Hz (the coupled network runs slower, and its
    # swing switches faster than a sine, so the fold comes out larger than the swing).
    knee_lead_s: float = 0.24
    # With knee_lead: the lead's fold rises at once and unfolds with this time constant
    # (s), so the knee stays folded as the hip turns back and the foot comes down while
    # the leg already retracts, instead of being thrown forward by the knee's extension
    # (the biped's landing skid, docs/evolution.md). 0 = it unfolds as the protraction
    # stops, as for every genome before it.
    knee_unfold_s: float = 0.0
    # The push-off (docs/controller.md, "Push-off"): while a hip retracts behind its
    # centre, its ankle extends (toes down) by push_off × that hip's swing behind the
    # centre, not taken back by the knee or hip: the trailing leg lengthens late in its
    # stance and lifts the body before the leading foot lands, instead of the body falling
    # onto it (the anatomical walk's landing peaks, docs/evolution.md). 0 = off, as for
    # every genome before it.
    push_off: float = 0.0
    # The balance reflex (docs/controller.md, "Balance"): both hips (the ankles taking it
    # back) + pitch_gain · (pitch − pitch_ref), pitch the sensed torso pitch (rad,
    # nose-down positive). The signs belong to the gait and were measured: the committed
    # biped damps its rock with a negative rate gain alone (foot placement), where a hip
    # torque argument would predict positive gains. 0 = off, as for every genome before it.
    pitch_gain: float = 0.0
    pitch_ref: float = 0.0
    # … + pitch_rate_gain · the pitch's rate (rad/s), low-passed over pitch_rate_s: the
    # damping a torso rocking at the step rate needs. The sensed pitch is noisy (a
    # difference of two readings 1/60 s apart multiplies the noise by 85), hence the filter.
    pitch_rate_gain: float = 0.0
    pitch_rate_s: float = 0.1
    # The hip yaw reflex (docs/controller.md, "The hip yaw"), for a body with a yaw
    # hinge at each hip (a run's `hip_yaw`): each leg's yaw target is its hip's commanded
    # swing about its centre (rad) × clip(yaw_gain · θ̄, ±yaw_max), so the leg turns as it
    # sweeps through the stance and the swing brings it back. 0 = off, and no yaw targets:
    # every genome before it, and every body without the joints.
    yaw_gain: float = 0.0
    yaw_max: float = 2.0
    # … with θ̄ shrunk towards 0 by this much (rad): a goal within it of dead ahead turns no
    # leg, so a straight walk's own heading wobble does not twist its planted feet. 0 = the
    # reflex acts on every bearing, as for every genome before it.
    yaw_deadband: float = 0.0
    # Sight (docs/controller.md, "A stronger yaw, and filtered sight"): each eye's distance
    # reading low-passed with this time constant (s) before the network, the mirror and the
    # arrival reflex see it. A camera's range jitters from frame to frame; unfiltered, the
    # network passes that jitter straight to its CPG parameters. 0 = the raw reading, as
    # for every genome before it.
    eye_distance_filter_s: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("outputs", "ranges"):
                continue
            if f.name in FLAGS:
                if not isinstance(v, bool):
                    raise ConfigError(f"brain.{f.name} must be true or false, got {v!r}")
                continue
            if isinstance(v, bool) or not isinstance(v, int | float) or not _finite(v):
                raise ConfigError(f"brain.{f.name} must be a finite number, got {_short(v)}")
        for name, (lo, hi) in BOUNDS.items():
            v = getattr(self, name)
            above = name in POSITIVE
            if not (lo < v <= hi if above else lo <= v <= hi):
                rule = f"above {lo:g} and at most {hi:g}" if above else f"in [{lo:g}, {hi:g}]"
                raise ConfigError(f"brain.{name} must be {rule}, got {v}")
        for name, r in self.ranges.items():
            lo, hi = r
            if not (_finite(lo) and _finite(hi) and -RANGE_LIMIT <= lo < hi <= RANGE_LIMIT):
                raise ConfigError(f"brain.ranges.{name} must be two numbers in "
                                  f"[{-RANGE_LIMIT:g}, {RANGE_LIMIT:g}], low < high, got "
                                  f"{[_short(x) for x in r]}")
        if self.knee_unfold_s and not self.knee_lead:
            # it shapes the lead's fold; alone it would be a setting that silently does nothing
            raise ConfigError(f"brain.knee_unfold_s = {self.knee_unfold_s} needs the knee "
                              "lead: set brain.knee_lead above 0, or knee_unfold_s to 0")
        needs_stop = next((n for n in ("stop_hold_m", "stand_pitch_gain", "stop_filter_s")
                           if getattr(self, n)), None)
        if needs_stop and not self.stop_radius_m:
            raise ConfigError(f"brain.{needs_stop} = {getattr(self, needs_stop)} acts on the "
                              f"arrival reflex: set brain.stop_radius_m, or {needs_stop} to 0")
        if self.yaw_deadband and not self.yaw_gain:
            raise ConfigError(f"brain.yaw_deadband = {self.yaw_deadband} shapes the hip yaw "
                              "reflex: set brain.yaw_gain, or yaw_deadband to 0")
        if len(self.outputs) != 4 or len(set(self.outputs)) != 4:
            raise ConfigError(f"outputs must name 4 distinct parameters, got {self.outputs}")
        for name in (*self.outputs, *self.ranges):
            if name not in PARAMETERS:
                raise ConfigError(f"unknown CPG parameter {name!r}; choose from "
                                  f"{', '.join(PARAMETERS)}")
        lo_b = self.range("fatigue")[0] if "fatigue" in self.outputs else self.value("fatigue")
        if not 1.0 + self.t_a / self.t_r < self.a < 1.0 + lo_b:
            raise ConfigError(
                f"a = {self.a} must satisfy 1 + τ_r/τ_a = {1 + self.t_a / self.t_r:.3g} < a < "
                f"1 + b = {1 + lo_b:.3g} for the oscillator to oscillate"
            )

    def range(self, name: str) -> tuple[float, float]:
        return self.ranges.get(name, PARAMETERS[name][1])

    def value(self, name: str) -> float:
        return PARAMETERS[name][0]

    def max_rate_scale(self) -> float:
        return self.range("rate_scale")[1] if "rate_scale" in self.outputs else 1.0


def brain_to_dict(b: BrainConfig) -> dict:
    """The brain as plain JSON/TOML data (what genome files and run configs hold)."""
    d = asdict(b)
    d["outputs"] = list(d["outputs"])
    d["ranges"] = {k: list(v) for k, v in d["ranges"].items()}
    return d


def brain_from_dict(d: object, where: str = "brain") -> BrainConfig:
    """A BrainConfig from data a file held; every field checked, one message on failure."""
    if not isinstance(d, dict):
        raise ConfigError(f"{where} must be a table of brain settings, got {type(d).__name__}")
    known = {f.name for f in fields(BrainConfig)}
    unknown = sorted(set(d) - known)
    if unknown:
        raise ConfigError(f"{where}: unknown field {unknown[0]!r}; known: "
                          f"{', '.join(sorted(known))}")
    d = dict(d)
    outputs = d.get("outputs", BrainConfig().outputs)
    if not isinstance(outputs, list | tuple) or not all(isinstance(o, str) for o in outputs):
        raise ConfigError(f"{where}.outputs must be a list of 4 parameter names, got {outputs!r}")
    d["outputs"] = tuple(outputs)
    ranges = d.get("ranges", {})
    if not isinstance(ranges, dict):
        raise ConfigError(f"{where}.ranges must be a table name = [low, high], got {ranges!r}")
    parsed: dict[str, tuple[float, float]] = {}
    for k, v in ranges.items():
        if not (isinstance(v, list | tuple) and len(v) == 2 and all(
                isinstance(x, int | float) and not isinstance(x, bool) for x in v)):
            raise ConfigError(f"{where}.ranges.{k} must be [low, high], got {v!r}")
        try:
            parsed[str(k)] = (float(v[0]), float(v[1]))
        except OverflowError:  # a whole number too large for a float
            raise ConfigError(f"{where}.ranges.{k} must be two finite numbers, got "
                              f"{[_short(x) for x in v]}") from None
    d["ranges"] = parsed
    try:
        return BrainConfig(**d)
    except ConfigError as e:
        raise ConfigError(str(e).replace("brain.", f"{where}.", 1)) from None


def _low_pass(state: np.ndarray, reading: np.ndarray, alpha: float
              ) -> tuple[np.ndarray, np.ndarray]:
    """One step of a one-pole filter per element: (its new state, what it passes on). A
    reading's first finite value starts its filter, so there is no lag from zero; a lost
    reading (NaN, inf) passes through as it is and leaves the filter where it was."""
    step = np.where(np.isfinite(state), state + alpha * (reading - state), reading)
    seen = np.isfinite(reading)
    return np.where(seen, step, state), np.where(seen, step, reading)


def joint_roles(joint_names: tuple[str, ...]) -> dict[str, int]:
    """Index of each of left/right hip/knee/ankle in the body's joint order."""
    roles = {f"{s}_{j}": i for i, name in enumerate(joint_names)
             for s in ("left", "right") for j in ("hip", "knee", "ankle") if name == f"{s}_{j}"}
    if len(roles) != 6 or len(joint_names) != 6:
        raise ConfigError(f"the controller drives left/right hip, knee, ankle; the body has "
                          f"{list(joint_names)}")
    return roles


# Columns of the per-tick parameter array: tonic input of each of the four neurons,
# then the rest, so the CPG and target map read contiguous slices.
_COLUMNS = ("u_left", "u_left", "u_right", "u_right", "rate_scale", "fatigue", "hip_offset",
            "output_gain")
_RATE, _FATIGUE, _OFFSET, _GAIN = 4, 5, 6, 7
_SIDES_SWAPPED = [2, 3, 0, 1]  # the four tonic columns, the right pair's first
SIDE_WINDOW = 0.2  # of the start ramp: when a mirrored individual's side may still be chosen
PAD_COLUMNS = 16
MIN_LEAD_RATE = 1e-3  # the knee lead's rate_scale floor (only a range reaching 0 gets there)
_LEFT_RIGHT = np.array([[-1.0], [1.0]])  # a skew's sign per leg, neuron-major


class Controller:
    """P controllers ticking in lockstep; all arrays have the population axis first."""

    def __init__(self, genomes: np.ndarray, config: BrainConfig, joint_names: tuple[str, ...],
                 limits: JointLimits, stance: np.ndarray):
        self.config = config
        scale = InputScale(distance_m=config.distance_scale_m).vector()
        self.ann = FoldedAnn(decode(genomes), config.temperature, input_scale=scale)
        self.population = self.ann.population
        # Neuron-major work arrays get PAD_COLUMNS-aligned widths: BLAS then treats
        # every individual's column alike, so a genome ticks bit-identically alone or
        # anywhere in a population (replay reproduces evolution exactly).
        self.width = -(-self.population // PAD_COLUMNS) * PAD_COLUMNS
        self.cpg = MatsuokaCpg(two_leg_network(config.a, config.c), config.t_r, config.t_a,
                               config.value("fatigue"), config.dt, self.width,
                               config.max_rate_scale())
        self._ann_out = np.zeros((5, self.width))  # tanh outputs and a constant 1
        self._ann_out[4] = 1.0
        self.joint_names = tuple(joint_names)
        roles = joint_roles(self.joint_names)
        lh, rh = roles["left_hip"], roles["right_hip"]
        self._hips = slice(lh, rh + 1, rh - lh) if rh > lh else [lh, rh]
        # (left, right) hip and ankle columns, for the steering reflex's per-leg swing
        self._steer_hips = [lh, rh]
        self._steer_ankles = [roles["left_ankle"], roles["right_ankle"]]
        self._lead_knee_cols = [roles["left_knee"], roles["right_knee"]]
        # Joint order with left and right swapped: the mirror's permutation.
        self._swap_sides = [roles[f"{'right' if n.startswith('left') else 'left'}"
                                  f"{n[n.index('_'):]}"] for n in self.joint_names]
        self.lower = np.asarray(limits.lower, dtype=float)
        self.upper = np.asarray(limits.upper, dtype=float)
        self.stance = np.clip(np.asarray(stance, dtype=float), self.lower, self.upper)
        derive, derive0 = self._parameter_map()
        self._derive0_col = derive0[:, None].copy()
        # [tanh outputs; 1] -> [parameters (8); 1]: ranges, defaults and the constant row.
        self._derive_t = np.zeros((len(_COLUMNS) + 1, 5))
        self._derive_t[: len(_COLUMNS), :4] = derive.T
        self._derive_t[: len(_COLUMNS), 4] = derive0
        self._derive_t[-1, 4] = 1.0
        self._per_row_fatigue = "fatigue" in config.outputs
        self._per_row_gain = "output_gain" in config.outputs
        self._targets_of_t = self._target_map(roles).T.copy()
        sight = config.eye_distance_filter_s
        self._sight_alpha = -math.expm1(-config.dt / sight) if sight else 1.0
        gate_s = config.stop_filter_s
        self._gate_alpha = -math.expm1(-config.dt / gate_s) if gate_s else 1.0
        # Neuron-major features: y (4 rows), then the parameters (8) and a constant 1.
        self._features = np.zeros((4 + len(_COLUMNS) + 1, self.width))
        self._feedback = np.zeros((self.width, 4))
        self.reset(self.stance)

    def _parameter_map(self) -> tuple[np.ndarray, np.ndarray]:
        """params = tanh-outputs @ S + s0: folds F = ½ + ½ tanh and each range."""
        S = np.zeros((4, len(_COLUMNS)))
        s0 = np.array([self.config.value(n) for n in _COLUMNS])
        for k, name in enumerate(self.config.outputs):
            lo, hi = self.config.range(name)
            for j, col in enumerate(_COLUMNS):
                if col == name:
                    S[k, j], s0[j] = 0.5 * (hi - lo), 0.5 * (hi + lo)
        return S, s0

    def _target_map(self, roles: dict[str, int]) -> np.ndarray:
        """targets = features.T @ T, features = [y (4), parameters (8), 1] (see tick)."""
        gain = 1.0 if self._per_row_gain else self.config.value("output_gain")
        gh, gk = self.config.hip_gain * gain, self.config.knee_gain * gain
        self._hip_swing_gain = gh  # y × this is a hip's swing (y carries a per-row gain)
        self._knee_fold_gain = gk
        tau = self.config.knee_unfold_s
        self._unfold_decay = math.exp(-self.config.dt / tau) if tau else 0.0
        T = np.zeros((4 + len(_COLUMNS) + 1, 6))
        T[-1] = self.stance
        offset = 4 + _OFFSET
        for side, (ext, flex) in (("left", (0, 1)), ("right", (2, 3))):
            hip, knee, ankle = (roles[f"{side}_{j}"] for j in ("hip", "knee", "ankle"))
            T[ext, hip], T[flex, hip] = gh, -gh
            T[flex, knee] = gk
            T[ext, ankle], T[flex, ankle] = -gh, gh - gk  # ankle = −Δhip − Δknee
            T[offset, hip], T[offset, ankle] = 1.0, -1.0
        return T

    def reset(self, start_pose: np.ndarray) -> None:
        """Start a new episode from the body's present pose (P, 6) or (6,)."""
        pose = np.broadcast_to(np.asarray(start_pose, dtype=float), (self.population, 6))
        pose = np.where(np.isfinite(pose), pose, self.stance)
        self.start_pose = np.clip(pose, self.lower, self.upper)
        self.cpg.reset(START_KICK)
        # Both kept: time is the running sum the committed genomes were evolved with
        # (ticks · dt differs in the last bits, and replays must be bit-exact).
        self.time = 0.0
        self.ticks = 0
        self.parameters = np.tile(self._derive0_col.T, (self.population, 1))
        self._features[:] = 0.0
        self._feedback[:] = 0.0
        self.mirrored = np.zeros(self.population, dtype=bool)  # decided at the first sight
        self._sided = np.zeros(self.population, dtype=bool)
        self._sides_fixed = False
        self._any_mirrored = False
        self._last_swing: np.ndarray | None = None  # (2, P), for the knee's lead
        self._held_fold = np.zeros((2, self.population))  # the lead's fold, knee_unfold_s
        self._push_last: np.ndarray | None = None  # (2, P), the swing a tick ago (push_off)
        # The hip yaw reflex's targets, (P, 2) left, right, rad: set by every tick when
        # yaw_gain is on, None otherwise (the body then has no yaw to drive).
        self.yaw: np.ndarray | None = None
        # The arrival gate of the last tick, (P,), 1 walking … 0 stopped: None without the
        # reflex. For telemetry and tests; the tick has applied it already.
        self.arrival_gate: np.ndarray | None = None
        # The balance reflex's rate filter: the last new reading (NaN: none yet), its
        # tick, and the filtered rate, (P,) each.
        self._last_pitch = np.full(self.population, np.nan)
        self._last_pitch_tick = np.zeros(self.population, dtype=np.int64)
        self._pitch_rate = np.zeros(self.population)
        self._arrived = np.zeros(self.population, dtype=bool)  # held stopped, stop_hold_m
        # The sight filter's state, (P, 2): each eye's filtered distance (NaN: no reading yet).
        self._sight = np.full((self.population, 2), np.nan)
        # The gate's filter, (P, 2): each eye's filtered squared ground distance (NaN: none yet).
        self._gate_sq = np.full((self.population, 2), np.nan)

    def _filtered_sight(self, geometry: EyeGeometry) -> EyeGeometry:
        """The eyes' distances low-passed over eye_distance_filter_s (`_low_pass`)."""
        d = np.reshape(geometry.distance, (self.population, 2))
        self._sight, out = _low_pass(self._sight, d, self._sight_alpha)
        return EyeGeometry(out.reshape(np.shape(geometry.distance)), geometry.angle)

    def _gate_distances(self, body: BodyState, geometry: EyeGeometry) -> np.ndarray:
        """(P, 2): each eye's ground distance as the arrival gate judges it; with
        stop_filter_s, the root of its low-passed square (unclipped, so that readings
        below the eye's height average in too), through `_low_pass` as the sight is."""
        if not self.config.stop_filter_s:
            return np.reshape(ground_distances(geometry, body), (self.population, 2))
        sq = np.reshape(squared_ground_distances(geometry, body), (self.population, 2))
        self._gate_sq, out = _low_pass(self._gate_sq, sq, self._gate_alpha)
        return np.sqrt(np.maximum(out, 0.0))

    def parameter(self, name: str) -> np.ndarray:
        """This tick's value of one CPG parameter for every individual, shape (P,)."""
        return self.parameters[:, _COLUMNS.index(name)]

    def tick_to(self, period: int, body: BodyState, joint_positions: np.ndarray) -> np.ndarray:
        """The targets for a real-time loop's period `period` (0, 1, …).

        When the loop skipped periods (an overrun), the controller first ticks through
        them on the same readings, so the oscillator stays on the wall clock with the
        body, which kept moving meanwhile; only the last tick's targets are sent.
        """
        while self.ticks < period:
            self.tick(body, joint_positions)
        return self.tick(body, joint_positions)

    def _arrival_gate(self, body: BodyState, geometry: EyeGeometry) -> np.ndarray:
        """(P,): 1 far from the destination, falling to 0 inside the stop radius."""
        k = self.config.distance_scale_m / DISTANCE_NORM_M
        # one eye lost: the other still stops the legs. A lost eye may read NaN or ±inf
        # (a camera's dropout); both count as no reading, so that +inf cannot release
        # a held stop as if the goal were infinitely far.
        eyes = self._gate_distances(body, geometry)
        d = np.fmin.reduce(np.where(np.isfinite(eyes), eyes, np.nan), axis=1)
        c = self.config
        gate = (d - c.stop_radius_m * k) / (c.stop_ramp_m * k)
        gate = np.clip(np.nan_to_num(gate, nan=1.0), 0.0, 1.0)  # both lost: walk on
        if not c.stop_hold_m:
            return gate
        # NaN (both eyes lost) compares False: the hold stays as it was
        released = d > (c.stop_radius_m + c.stop_ramp_m + c.stop_hold_m) * k
        walks_again = self._arrived & released
        if walks_again.any():
            self.cpg.restart(walks_again, START_KICK)
        self._arrived = (self._arrived | (gate == 0.0)) & ~released
        return np.where(self._arrived, 0.0, gate)

    def steering_bearing(self, geometry: EyeGeometry) -> np.ndarray:
        """(P,): the eyes' mean bearing of the destination, rad, positive to the left."""
        # The circular mean: with the goal behind, the eyes read +π and −π, which an
        # arithmetic mean would take for dead ahead.
        # One eye lost: the other still steers; both lost: straight on.
        a = np.reshape(geometry.angle, (self.population, 2))
        return np.arctan2(np.nansum(np.sin(a), axis=1), np.nansum(np.cos(a), axis=1))

    def steering(self, geometry: EyeGeometry) -> np.ndarray:
        """(P,): the reflex's swing skew s, from the eyes' mean bearing of the destination."""
        return np.clip(self.config.steer_gain * self.steering_bearing(geometry),
                       -self.config.steer_max, self.config.steer_max)

    def _choose_sides(self, geometry: EyeGeometry) -> None:
        """Fix each individual's side at the first tick its eyes see the goal, inside the
        first SIDE_WINDOW of the start ramp (on the rig the camera may not have the tag
        at once): while the blend is near the start pose a swap costs the legs almost no
        jump; later it would hand each walking leg the other's phase."""
        if self.ticks and self.time >= SIDE_WINDOW * self.config.ramp_s:
            self._sides_fixed = True  # still unseen: the body's own sides
            return
        seen = np.isfinite(np.reshape(geometry.angle, (self.population, 2))).any(axis=1)
        new = seen & ~self._sided
        self.mirrored[new] = self.steering_bearing(geometry)[new] < 0.0
        self._sided |= seen
        self._sides_fixed = bool(self._sided.all())
        self._any_mirrored = bool(self.mirrored.any())

    def _mirror_in(self, geometry: EyeGeometry, hips: np.ndarray) -> tuple[EyeGeometry,
                                                                             np.ndarray]:
        """What the mirrored individuals' controllers see: the eyes swapped and their
        bearings negated, each hip's deviation from stance read as its twin's (the hips
        are the only joints the controller reads)."""
        if not self._sides_fixed:
            self._choose_sides(geometry)
        if not self._any_mirrored:
            return geometry, hips
        # np.where over all rows: cheaper than boolean indexing at population sizes
        m = self.mirrored[:, None]
        d = np.reshape(geometry.distance, (self.population, 2))
        a = np.reshape(geometry.angle, (self.population, 2))
        centre = self.stance[self._hips]
        return (EyeGeometry(np.where(m, d[:, ::-1], d), np.where(m, -a[:, ::-1], a)),
                np.where(m, hips[:, ::-1] - centre[::-1] + centre, hips))

    def _mirror_out(self, targets: np.ndarray) -> np.ndarray:
        """The mirrored individuals' targets back in the body's own left and right."""
        if not self._any_mirrored:
            return targets
        m = self.mirrored[:, None]
        p = self.parameters
        self.parameters = np.concatenate([np.where(m, p[:, _SIDES_SWAPPED], p[:, :4]),
                                          p[:, 4:]], axis=1)
        return np.where(m, (targets - self.stance)[:, self._swap_sides] + self.stance, targets)

    def _steer(self, targets: np.ndarray, skew: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Each hip's oscillating part × (1 ∓ s), left/right (s = `skew`, (P,)); the ankle
        takes the change back, so the foot stays parallel to the torso as in the plain
        target map (unless the final clamp then stops the hip at its limit: the ankle keeps
        the whole change)."""
        swing = self._hip_swing_gain * (y[0::2] - y[1::2]).T  # (P, 2): left, right
        change = swing * (skew[:, None] * [-1.0, 1.0])
        targets[:, self._steer_hips] += change
        targets[:, self._steer_ankles] -= change
        return targets

    def _commanded_swing(self, y: np.ndarray, skew: np.ndarray | None) -> np.ndarray:
        """(2, P), left, right: each hip's commanded swing about its centre (rad), the
        steering reflex's skew applied when it is on."""
        swing = self._hip_swing_gain * (y[0::2] - y[1::2])
        return swing if skew is None else swing * (1.0 + _LEFT_RIGHT * skew)

    def _yaw(self, geometry: EyeGeometry, y: np.ndarray, skew: np.ndarray | None
             ) -> np.ndarray:
        """(P, 2): each leg's yaw, its hip's commanded swing (the skew reflex's, when it is
        on) × clip(yaw_gain · θ̄, ±yaw_max)."""
        swing = self._commanded_swing(y, skew).T  # (P, 2): left, right
        c = self.config
        bearing = self.steering_bearing(geometry)
        if c.yaw_deadband:
            bearing = np.sign(bearing) * np.maximum(0.0, np.abs(bearing) - c.yaw_deadband)
        turn = np.clip(c.yaw_gain * bearing, -c.yaw_max, c.yaw_max)
        return swing * turn[:, None]

    def _lead_knees(self, targets: np.ndarray, y: np.ndarray,
                    skew: np.ndarray | None) -> np.ndarray:
        """The knee folds on the hip's protraction rate (knee_lead, docs/controller.md,
        "Knee timing"); the ankle takes the change back, so the foot stays parallel to the
        torso as in the plain target map. With the steering reflex on (`skew`, (P,)), the
        rate is the steered hip's: past a skew of 1 the inner hip swings in the opposite
        phase, and its knee must fold as that hip protracts, not as its flexor fires."""
        swing = y[0::2] - y[1::2]  # (2, P): left, right, in units of y
        if skew is not None:
            swing = swing * (1.0 + _LEFT_RIGHT * skew)
        last = swing if self._last_swing is None else self._last_swing
        self._last_swing = swing
        fold = last - swing  # the protraction over this tick
        # A rate_scale range may reach 0 (a frozen oscillator, no protraction): the floor
        # keeps 0 · ∞ from turning the knee's target into NaN. (knee_lead_s / rate) / dt
        # in this order: the committed gaits were evolved with it, bit for bit.
        rate = np.maximum(self.parameters[:, _RATE], MIN_LEAD_RATE)
        fold *= (self.config.knee_lead_s / rate) / self.config.dt
        np.maximum(fold, 0.0, out=fold)
        if self.config.knee_unfold_s:
            np.maximum(fold, self._held_fold * self._unfold_decay, out=fold)
            self._held_fold[:] = fold
        fold -= y[1::2]  # less the flexor's fold, which the plain map already gave
        fold *= self.config.knee_lead * self._knee_fold_gain
        change = fold.T
        targets[:, self._lead_knee_cols] += change
        targets[:, self._steer_ankles] -= change
        return targets

    def _push_off(self, targets: np.ndarray, y: np.ndarray,
                  skew: np.ndarray | None) -> np.ndarray:
        """Each ankle + push_off × its hip's commanded swing behind the centre (rad), while
        that hip retracts (the swing growing; with the skew reflex, the skewed swing)."""
        swing = self._commanded_swing(y, skew)  # + behind the centre
        last = swing if self._push_last is None else self._push_last
        self._push_last = swing
        push = np.where(swing > last, np.maximum(swing, 0.0), 0.0) * self.config.push_off
        targets[:, self._steer_ankles] += push.T
        return targets

    def _balance(self, targets: np.ndarray, body: BodyState) -> np.ndarray:
        """Both hips + pitch_gain · (pitch − pitch_ref) + pitch_rate_gain · its filtered
        rate, the ankles taking it back (as a hip offset does); side-free, so it needs no
        mirroring. A missing reading (NaN or ±inf: an IMU dropout on the rig) adds no P
        term and leaves the filter as it was; the next reading's rate spans the gap. So the
        rate does not jump when a reading goes or comes back, and no non-finite number
        can stay in the filter."""
        c = self.config
        pitch = self._pitch(body)
        seen = np.isfinite(pitch)
        error = np.where(seen, pitch - c.pitch_ref, 0.0)
        change = c.pitch_gain * error
        if c.pitch_rate_gain:
            # A reading equal to the last is a held sample (a camera slower than the tick,
            # skipped periods re-using one reading), not a body at rest: no new rate.
            new = seen & (pitch != self._last_pitch)
            fresh = new & np.isfinite(self._last_pitch)  # the first reading: no rate yet
            # over the ticks since the last reading: after a gap, the rate, not the sum,
            # and the filter's step as long as the gap, so its time constant holds
            since = np.maximum(self.ticks - self._last_pitch_tick, 1) * c.dt
            alpha = since / (c.pitch_rate_s + since)
            raw = (pitch - self._last_pitch) / since
            self._pitch_rate += np.where(fresh, alpha * (raw - self._pitch_rate), 0.0)
            self._last_pitch = np.where(new, pitch, self._last_pitch)
            self._last_pitch_tick = np.where(new, self.ticks, self._last_pitch_tick)
            change = change + c.pitch_rate_gain * self._pitch_rate
        targets[:, self._steer_hips] += change[:, None]
        targets[:, self._steer_ankles] -= change[:, None]
        return targets

    def _pitch(self, body: BodyState) -> np.ndarray:
        """(P,): the sensed torso pitch, rad, nose-down positive (NaN or ±inf: no reading)."""
        return np.reshape(np.asarray(body.pitch, dtype=float), (self.population,))

    def _stand(self, targets: np.ndarray, body: BodyState, gate: np.ndarray) -> np.ndarray:
        """Both ankles + stand_pitch_gain · (1 − gate) · pitch; a missing reading adds
        nothing."""
        pitch = self._pitch(body)
        lean = self.config.stand_pitch_gain * (1.0 - gate) * np.where(
            np.isfinite(pitch), pitch, 0.0)
        targets[:, self._steer_ankles] += lean[:, None]
        return targets

    def tick(self, body: BodyState, joint_positions: np.ndarray,
             geometry: EyeGeometry | None = None) -> np.ndarray:
        """One 1/60 s control tick: body state and joint angles in, joint targets out.

        `geometry` is `eye_geometry(body)` when the caller has it already (the population
        evaluator needs it for eq. (5) too), so it is computed once per tick.
        """
        q = joint_positions if np.ndim(joint_positions) == 2 else np.reshape(
            joint_positions, (self.population, -1))
        if geometry is None:
            geometry = eye_geometry(body)
        if self.config.eye_distance_filter_s:
            geometry = self._filtered_sight(geometry)
        body_geometry = geometry  # arrival is judged by the nearer eye: side-free
        hips = q[:, self._hips]
        if self.config.mirror_right_turns:
            geometry, hips = self._mirror_in(geometry, hips)
        x = raw_inputs(geometry, hips, out=self.ann.inputs[:, :N_INPUTS])
        # Everything below is neuron-major, (rows, width): contiguous rows (see cpg.py).
        P, f = self.population, self._features
        self.ann.forward_tanh(out=self._ann_out[:4, :P].T)
        pt = np.matmul(self._derive_t, self._ann_out, out=f[4:])  # parameters and the 1
        p = pt.T
        self.parameters = p[:P, : len(_COLUMNS)]
        if self.config.stop_radius_m:
            gate = self._arrival_gate(body, body_geometry)
            pt[:4, :P] *= gate
            self.arrival_gate = gate
        fb: float | np.ndarray = 0.0
        if self.config.feedback_gain:
            # The sanitised inputs carry the hip angles, so NaN sensors cannot leak in.
            hips = x[:, 4:6] - self.stance[self._hips]
            fb = self._feedback
            self._feedback[:P] = (self.config.feedback_gain * np.repeat(hips, 2, axis=1)
                                  * [1, -1, 1, -1])
        self.cpg.step(CpgInputs(
            tonic=p[:, :4], feedback=fb, rate_scale=p[:, _RATE:_RATE + 1],
            fatigue=p[:, _FATIGUE:_FATIGUE + 1] if self._per_row_fatigue else None))
        y = np.maximum(self.cpg.x_block, 0.0, out=f[:4])
        if self._per_row_gain:
            y *= pt[_GAIN]
        targets = (self._targets_of_t @ f)[:, :P].T
        skew = self.steering(geometry) if self.config.steer_gain else None
        if self.config.knee_lead:
            targets = self._lead_knees(targets, y[:, :P], skew)
        if skew is not None:
            targets = self._steer(targets, skew, y[:, :P])
        if self.config.push_off:
            targets = self._push_off(targets, y[:, :P], skew)
        yaw = self._yaw(geometry, y[:, :P], skew) if self.config.yaw_gain else None
        if self.config.mirror_right_turns:
            targets = self._mirror_out(targets)
            if yaw is not None and self._any_mirrored:
                # a left leg turning left is, in the mirror, the right leg turning right
                yaw = np.where(self.mirrored[:, None], -yaw[:, ::-1], yaw)
        if self.config.pitch_gain or self.config.pitch_rate_gain:
            targets = self._balance(targets, body)
        if self.config.stand_pitch_gain:
            targets = self._stand(targets, body, gate)
        self.time += self.config.dt
        self.ticks += 1
        if self.time < self.config.ramp_s:
            w = self.time / self.config.ramp_s
            w = w * w * (3.0 - 2.0 * w)  # smoothstep: zero slope at both ends
            targets = self.start_pose + w * (targets - self.start_pose)
            if yaw is not None:
                yaw = w * yaw  # from the start pose's straight legs
        self.yaw = yaw
        np.maximum(targets, self.lower, out=targets)
        return np.minimum(targets, self.upper, out=targets)
