"""What evolution selects on: the paper's E, or E with the gait held to physical honesty.

`paper` is eq. (5) as the episode computed it (falls by the episode's fall rule). `gait`
keeps E and subtracts, in units of the episode's largest posture reward
K = (β + γ) × steps, how far the gait misses the figures a biomechanist asks of a walk
(issue 14): loaded feet slipping more than 10 % of the distance travelled, ground force
above 2.5 body weights, speed until arrival under 0.8 m/s, weight carried by the legs'
upper segments, and — for the tail-support model, which may rest on its tail — the tail
carrying more than 25 % of the weight or pushing the body forward. `walk` is `gait` and
also holds the gait to the definition of a walk while it walks (sim/gait.py,
walking_window): each foot's duty factor at least 0.55 (a walk's > 0.5 with a margin) and
always a foot on the ground. Each shortfall is normalised so that missing a figure by its
own size costs about K: a gait that falls short everywhere loses several times what any
posture could earn, so the constraints come first and E ranks the gaits that meet them.
Under early stop a fallen body's figures end at its fall; its speed until arrival is then
counted over the whole episode, so that a dive cannot read as a fast walk.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from controller.brain import CONTROL_DT
from sim.builder import BuiltModel, build_spec
from sim.contacts import GROUPS
from sim.evaluator import EpisodeResult, PopulationEvaluator
from sim.scenario import Scenario, World

OBJECTIVES = ("paper", "gait", "walk")
SLIP_PER_DISTANCE = 0.10
PEAK_BW = 2.5
SPEED_M_S = 0.8  # speed until arrival, full size (× √scale by Froude)
TAIL_SHARE = 0.25
DUTY_FACTOR = 0.55  # each foot, while walking (`walk`)
FEET_OFF_FRACTION = 0.1  # the unit: 10 % of the walking time on neither foot costs K
FEET, TAIL, LEGS = GROUPS.index("feet"), GROUPS.index("tail"), GROUPS.index("legs")
WEIGHTS = {"slip": 1.0, "peak": 0.5, "speed": 2.0, "legs": 1.0, "tail_share": 1.0,
           "tail_push": 1.0, "duty": 1.0, "feet_off": 1.0}


def shortfalls(r: EpisodeResult, scale: float, tail_may_touch: bool, walk: bool = False,
               episode_s: float | None = None) -> dict[str, np.ndarray]:
    """Each figure's shortfall per individual (0 where met), before weighting; `walk`
    adds the duty factor and the time on neither foot. With `episode_s` (the episode's
    length), a body that fell before it arrived has its speed counted over the whole
    episode, as if it lay where it fell: an early-stopped episode ends at the fall, and
    a dive forward would otherwise read as a fast walk (a heavily weighted speed figure
    then paid more for falling at once than for walking slowly)."""
    g = r.gait
    slip = np.nan_to_num(g.foot_slip_per_distance, nan=1.0)  # no travel: no walk
    share = np.nan_to_num(g.vertical_impulse_share, nan=0.0)
    speed = np.nan_to_num(g.speed_until_arrival_m_s, nan=0.0)
    if episode_s:
        # only episodes cut short: a full-length one keeps its figure bit for bit (x·s/s
        # may differ from x in the last place)
        short = r.fell & np.isnan(g.arrival_time_s) & (g.seconds < episode_s)
        speed = np.where(short, speed * g.seconds / episode_s, speed)
    out = {
        "slip": np.maximum(0.0, slip - SLIP_PER_DISTANCE),
        "peak": np.maximum(0.0, g.peak_ground_force_bw - PEAK_BW) / PEAK_BW,
        "speed": np.maximum(0.0, SPEED_M_S * np.sqrt(scale) - speed) / (SPEED_M_S
                                                                          * np.sqrt(scale)),
        "legs": share[:, LEGS] / 0.01,  # every 1 % of the weight on a thigh or shin
    }
    if tail_may_touch:
        # The tail's forward impulse over the whole vertical impulse (≈ weight × time).
        weight_time = np.maximum(r.contacts.vertical_impulse_n_s.sum(axis=1), 1e-9)
        push = g.net_horizontal_impulse_n_s[:, TAIL] / weight_time
        out["tail_share"] = np.maximum(0.0, share[:, TAIL] - TAIL_SHARE) / TAIL_SHARE
        out["tail_push"] = np.maximum(0.0, push) / 0.01  # every 1 % of weight × time
    if walk:
        # No walking time at all (it stood, fell at once, or started there): no walk to
        # credit, the worst of both.
        duty = np.nan_to_num(g.duty_factor_walking, nan=0.0).min(axis=1)
        out["duty"] = np.maximum(0.0, DUTY_FACTOR - duty) / DUTY_FACTOR
        out["feet_off"] = np.nan_to_num(g.feet_off_fraction, nan=1.0) / FEET_OFF_FRACTION
    return out


def check_weights(overrides: Mapping[str, float]) -> None:
    """Refuse an unknown shortfall or a weight that is not a number ≥ 0 (ValueError)."""
    for name, w in overrides.items():
        if name not in WEIGHTS:
            raise ValueError(f"unknown shortfall {name!r}; known: {', '.join(WEIGHTS)}")
        if isinstance(w, bool) or not isinstance(w, int | float) or not 0 <= w < 1e6:
            raise ValueError(f"{name} must be a number in [0, 1e6), got {w!r}")


def selection_score(r: EpisodeResult, objective: str, weights: tuple[float, float, float],
                    steps: int, scale: float, tail_may_touch: bool,
                    shortfall_weights: Mapping[str, float] | None = None) -> np.ndarray:
    """The number the optimiser maximises, (P,). `shortfall_weights` replaces some of
    WEIGHTS (a run's `objective_weights`: e.g. slip = 10 makes missing the slip figure by
    its own 0.1 cost K, as the peak and speed figures do)."""
    if objective == "paper":
        return r.fitness
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    k = (weights[1] + weights[2]) * steps
    missed = shortfalls(r, scale, tail_may_touch, walk=objective == "walk",
                        episode_s=steps * CONTROL_DT)
    w = {**WEIGHTS, **(shortfall_weights or {})}
    cost = sum(w[name] * v for name, v in missed.items())
    return r.fitness - k * cost


def half_step(built: BuiltModel) -> BuiltModel:
    """The same model with its physics timestep halved (twice the substeps per tick)."""
    m = built.morphology
    return build_spec(m.with_changes(physics_substeps=2 * m.physics_substeps),
                      scale=built.scale, name=built.spec.modelname)


AGGREGATES = ("mean", "mean-std", "worst")
# Where a gait/walk objective holds a gait to issue 14's figures over scenarios: in every
# episode, or only in the paper's own scenario (a run with scenarios_include_paper). The
# figures a result is held to are the paper scenario's; a turn towards a goal 40° off may
# slip, land harder and slow as a turning animal does, and holding every turn to a straight
# walk's figures made evolution trade the straight walk's for the turns' (docs/evolution.md,
# "Figures on the straight walk"). What makes it a walk on its feet (the duty factor, a
# foot always down, no weight on the thighs, the tail's share and push) counts everywhere.
FIGURES_ON = ("every", "paper")
FIGURES = ("slip", "peak", "speed")  # the shortfalls figures_on = "paper" keeps to it


def aggregate(per_episode: np.ndarray, k: int, how: str = "mean") -> np.ndarray:
    """Rows p·k … p·k + k − 1 (one genome's k scenarios) → that genome's score, (P,).
    `mean` (the default), `mean-std` (mean − one standard deviation: a gait that fails
    one scenario in four loses more than its average says), or `worst` (the minimum)."""
    s = np.asarray(per_episode, dtype=float).reshape(-1, k)
    if how == "mean":
        return s.mean(axis=1)
    if how == "mean-std":
        return s.mean(axis=1) - s.std(axis=1)
    if how == "worst":
        return s.min(axis=1)
    raise ValueError(f"aggregate must be one of {AGGREGATES}, got {how!r}")


def scores(ev: PopulationEvaluator, genomes: np.ndarray, objective: str,
           worlds: Sequence[World] | None = None, how: str = "mean",
           shortfall_weights: Mapping[str, float] | None = None, figures_on: str = "every"
           ) -> tuple[np.ndarray, int]:
    """(selection scores, physics steps) of `genomes` on one evaluator; with `worlds`,
    each genome's score aggregated over them (`aggregate`), the FIGURES' shortfalls
    counted where `figures_on` says (FIGURES_ON)."""
    if figures_on not in FIGURES_ON:
        raise ValueError(f"figures_on must be one of {FIGURES_ON}, got {figures_on!r}")
    r = ev.evaluate(genomes, worlds)
    m = ev.built.morphology
    args = (r, objective, m.fitness_weights, ev.episode.steps, ev.built.scale,
            m.tail_may_touch)
    per = selection_score(*args, shortfall_weights)
    if not worlds:
        return per, r.physics_steps
    if figures_on == "paper":
        paper = np.array([w.scenario == Scenario() for w in worlds])
        drawn = selection_score(*args, {**(shortfall_weights or {}),
                                        **dict.fromkeys(FIGURES, 0.0)})
        per = np.where(np.tile(paper, len(per) // len(worlds)), per, drawn)
    return aggregate(per, len(worlds), how), r.physics_steps


STEP_CHECK_FRACTION = 0.2


def step_checked(score: np.ndarray, genomes: np.ndarray, rescore) -> tuple[np.ndarray, int]:
    """The best STEP_CHECK_FRACTION of a generation scored again at half the timestep
    (`rescore(genomes) → (scores, steps)`), each keeping the lower of its two scores: a
    gait whose outcome belongs to the step, not to the gait, loses its place. The others
    keep their score, already below every checked one's."""
    n = max(1, int(np.ceil(STEP_CHECK_FRACTION * len(score))))
    top = np.argsort(-np.nan_to_num(score, nan=-np.inf), kind="stable")[:n]
    again, steps = rescore(genomes[top])
    out = score.copy()
    out[top] = np.minimum(score[top], again)
    return out, steps
