"""What an evolution run is: its settings, checked, from a dict, a TOML file or a preset.

A run folder's `config.toml` holds a `RunConfig`; `trex evolve --config FILE` (and
`trex.evolve(FILE)`) reruns it, flags overriding it. `IDENTITY` names the settings that
define a run: a resume must match them (the others — workers, backend, generations — may
change).
"""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass, field

from controller.brain import BrainConfig, brain_from_dict, brain_to_dict
from controller.errors import ConfigError, FileFormatError, TrexError
from controller.evolution.ga import GaConfig
from sim.objective import OBJECTIVES, check_weights

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

IDENTITY = ("model", "scale", "optimizer", "population", "steps", "seed", "early_stop",
            "fall_rule", "objective", "objective_weights", "step_check", "servo_params",
            "scenarios", "scenarios_per_genome", "scenario_aggregate",
            "scenarios_include_paper", "figures_on", "init_genome", "init_spread", "ga", "brain",
            "physics")


@dataclass
class RunConfig:
    model: str = "tail"
    scale: float = 1.0
    optimizer: str = "rex"
    population: int = 200
    generations: int = 600
    steps: int = 3000
    seed: int = 0
    workers: int = 2
    early_stop: bool = False
    fall_rule: str = "contact"  # or "height" (sim/evaluator.py EpisodeSpec)
    objective: str = "paper"  # or "gait", "walk" (sim/objective.py)
    # gait/walk: some shortfalls' weights instead of sim/objective.py WEIGHTS, by name
    objective_weights: dict = field(default_factory=dict)
    step_check: bool = False  # the best 20 % scored again at half the timestep, min kept
    servo_params: str | None = None  # model rig: its servos from this parameter file
    # Evolution over scenarios (issue 15): every genome of a generation faces the same
    # K scenarios of this set or TOML file, drawn afresh each generation from the seed;
    # its score is their aggregate (sim/objective.py AGGREGATES).
    scenarios: str = "paper"
    scenarios_per_genome: int = 1
    scenario_aggregate: str = "mean"
    # The first of the K is the paper's own scenario every generation (the other K − 1
    # drawn): the figures a result is held to are then among the selected, not only goals
    # whose turns decide most of the score.
    scenarios_include_paper: bool = False
    # gait/walk with scenarios_include_paper: "paper" holds the paper's scenario alone to the
    # slip, peak and speed figures (sim/objective.py FIGURES_ON).
    figures_on: str = "every"
    # Start the population around this genome (±init_spread × the gene bound) instead of
    # at random: a robust gait grown from a paper one (optimizer rex).
    init_genome: str | None = None
    init_spread: float = 0.1
    backend: str = "local"
    ga: dict = field(default_factory=lambda: asdict(GaConfig()))
    brain: dict = field(default_factory=lambda: brain_to_dict(BrainConfig()))
    # The model's physics, some fields set apart from its own (sim/physics.py): recorded
    # in every genome the run writes, so a replay rebuilds the physics the gait grew on.
    physics: dict = field(default_factory=dict)

    @property
    def over_scenarios(self) -> bool:
        """Whether each generation draws its own scenarios (not the paper's one)."""
        return self.scenarios != "paper" or self.scenarios_per_genome > 1

    def identity(self) -> dict:
        d = asdict(self)
        # Every brain field, defaults filled in: a config.toml written before a field
        # existed names the same brain as one that spells its default out.
        d["brain"] = brain_to_dict(self.brain_config())
        return {k: d[k] for k in IDENTITY}

    def brain_config(self) -> BrainConfig:
        return brain_from_dict(self.brain)


def differences(a: dict, b: dict, prefix: str = "") -> list[str]:
    out = []
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += differences(va, vb, f"{prefix}{k}.")
        elif va != vb:
            out.append(f"{prefix}{k}: run has {va!r}, now {vb!r}")
    return out


def toml_safe(d: dict) -> dict:
    """TOML has no null: drop None values (their defaults are restored on load)."""
    return {k: toml_safe(v) if isinstance(v, dict) else v for k, v in d.items() if v is not None}


def environment_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
               else os.cpu_count() or 1)


# -- configurations -----------------------------------------------------------------------
# A bare `trex evolve` is a quick demonstration that finishes in about a minute on 2 cores.
QUICK = {"model": "tail", "population": 60, "generations": 25, "steps": 1200}
# Table 1 of the paper, exactly (docs/evolution.md explains the reading of its rates).
PRESETS: dict[str, dict] = {
    "quick": dict(QUICK),
    "paper": {"model": "tail", "population": 200, "generations": 600, "steps": 3000,
              "ga": {"mutation_rate": 0.1, "selection_rate": 0.1}},
}
# (parameter, low, high) for the whole numbers of a configuration.
LIMITS = (("population", 4, 100_000), ("generations", 1, 1_000_000),
          ("steps", 1, 10_000_000), ("seed", 0, 2**63 - 1), ("workers", 1, 1024),
          ("scenarios_per_genome", 1, 1000))


def _field_types() -> dict[str, type]:
    return {"model": str, "scale": float, "optimizer": str, "population": int,
            "generations": int, "steps": int, "seed": int, "workers": int,
            "early_stop": bool, "fall_rule": str, "objective": str,
            "objective_weights": dict, "step_check": bool,
            "servo_params": str, "scenarios": str, "scenarios_per_genome": int,
            "scenario_aggregate": str, "scenarios_include_paper": bool, "figures_on": str,
            "init_genome": str, "init_spread": float, "backend": str, "ga": dict,
            "brain": dict, "physics": dict}


def config_from_dict(raw: object, where: str | None = None) -> RunConfig:
    """A RunConfig from plain data (a config.toml, a preset, a notebook's dict), checked
    key by key: an unknown key or a bad value is refused with the key's name."""
    from sim.objective import AGGREGATES, FIGURES_ON
    from sim.variants import morphology
    from trex.scenarios import check_spec

    at = f"{where}: " if where else ""
    if not isinstance(raw, dict):
        raise ConfigError(f"{at}expected a table of settings")
    types = _field_types()
    for key, value in raw.items():
        if key not in types:
            raise ConfigError(f"{at}unknown key {key!r}; known: {', '.join(types)}")
        want = types[key]
        ok = (isinstance(value, bool) if want is bool else
              isinstance(value, int | float) and not isinstance(value, bool) if want is float
              else isinstance(value, int) and not isinstance(value, bool) if want is int
              else isinstance(value, want))
        if not ok:
            raise ConfigError(f"{at}{key} must be a {want.__name__}, got {value!r}")
    d = {**asdict(RunConfig()), **raw}
    if "scale" not in raw:
        d["scale"] = morphology(d["model"]).default_scale  # the rig evolves at its own 1:20
    morphology(d["model"])
    for key, lo, hi in LIMITS:
        if not lo <= d[key] <= hi:
            raise ConfigError(f"{at}{key} must be between {lo} and {hi}, got {d[key]}")
    own = morphology(d["model"]).default_scale
    if not (isinstance(d["scale"], int | float) and math.isclose(d["scale"], own)):
        # The builder's physics timestep is set for each variant's own size: a tail-support
        # model at 1:20 on 4 substeps diverges (measured), the rig variant is the 1:20 one.
        raise ConfigError(f"{at}scale must be model {d['model']}'s own, {own:g}, got "
                          f"{d['scale']} (the 1:20 rig is model rig)")
    if d["optimizer"] not in ("rex", "cmaes"):
        raise ConfigError(f"{at}optimizer must be rex or cmaes, got {d['optimizer']!r}")
    if d["fall_rule"] not in ("height", "contact"):
        raise ConfigError(f"{at}fall_rule must be height or contact, got {d['fall_rule']!r}")
    if d["objective"] not in OBJECTIVES:
        raise ConfigError(f"{at}objective must be one of {', '.join(OBJECTIVES)}, got "
                          f"{d['objective']!r}")
    try:
        check_weights(d["objective_weights"])
    except ValueError as e:
        raise ConfigError(f"{at}objective_weights: {e}") from None
    if d["objective_weights"] and d["objective"] == "paper":
        raise ConfigError(f"{at}objective_weights weigh the gait's shortfalls; objective "
                          f"paper has none (use gait or walk)")
    from sim.physics import apart_from_own, apply_physics, check_physics

    body = morphology(d["model"])
    # A field at the model's own value changes nothing: left out, the run and its genomes
    # read as the model's own physics (and resume as such).
    d["physics"] = apart_from_own(body, check_physics(d["physics"], f"{at}physics"))
    apply_physics(body, d["physics"], f"{at}physics")  # the pair as a whole (solref ≥ 2 steps)
    if d["servo_params"] is not None and d["model"] != "rig":
        raise ConfigError(f"{at}servo_params sets the rig's servos; model is {d['model']!r}")
    if d["servo_params"] is not None and d["physics"]:
        raise ConfigError(f"{at}physics with servo_params: a parameter file's rig is built "
                          f"on the rig's own physics; drop one of them")
    if d["servo_params"] is not None and d["backend"] == "ray":
        raise ConfigError(f"{at}servo_params needs the local backend (the file is not sent "
                          f"to Ray workers)")
    if d["scenario_aggregate"] not in AGGREGATES:
        raise ConfigError(f"{at}scenario_aggregate must be one of {', '.join(AGGREGATES)}, "
                          f"got {d['scenario_aggregate']!r}")
    try:
        check_spec(d["scenarios"])
    except TrexError as e:
        raise ConfigError(f"{at}{e}") from None
    if d["scenarios_include_paper"] and (d["scenarios_per_genome"] < 2
                                         or d["scenarios"] == "paper"):
        raise ConfigError(f"{at}scenarios_include_paper puts the paper's scenario beside "
                          f"drawn ones: it needs scenarios goals, robust or a file and "
                          f"scenarios_per_genome ≥ 2, got {d['scenarios']!r} and "
                          f"{d['scenarios_per_genome']}")
    if d["figures_on"] not in FIGURES_ON:
        raise ConfigError(f"{at}figures_on must be one of {', '.join(FIGURES_ON)}, got "
                          f"{d['figures_on']!r}")
    if d["figures_on"] == "paper" and (d["objective"] == "paper"
                                       or not d["scenarios_include_paper"]):
        raise ConfigError(f"{at}figures_on = \"paper\" holds the paper's scenario alone to "
                          f"the slip, peak and speed figures: it needs objective gait or walk and "
                          f"scenarios_include_paper, got objective {d['objective']!r} and "
                          f"scenarios_include_paper {d['scenarios_include_paper']}")
    if d["init_genome"] is not None and d["optimizer"] != "rex":
        raise ConfigError(f"{at}init_genome seeds the rex population; optimizer is "
                          f"{d['optimizer']!r}")
    if d["init_genome"] is not None:
        from trex.genomes import read_genome

        try:
            g = read_genome(d["init_genome"])
        except TrexError as e:
            raise ConfigError(f"{at}init_genome: {e}") from None
        from sim.builder import joint_names

        # Another model with the same joints may seed a run (the tail gait seeds the rig,
        # its 1:20 copy); the genome is only a starting point, the run's brain rules.
        if g.model != d["model"] and list(g.meta.joint_names) != list(
                joint_names(morphology(d["model"]))):
            raise ConfigError(f"{at}init_genome {d['init_genome']}: evolved for model "
                              f"{g.model!r}, whose joints are not model {d['model']!r}'s")
    if not (isinstance(d["init_spread"], int | float) and 0 < d["init_spread"] <= 1):
        raise ConfigError(f"{at}init_spread must be in (0, 1] (a fraction of the gene bound), "
                          f"got {d['init_spread']!r}")
    if d["backend"] not in ("local", "ray"):
        raise ConfigError(f"{at}backend must be local or ray, got {d['backend']!r}")
    if "population" in raw.get("ga", {}):
        raise ConfigError(f"{at}ga.population: the population is a top-level key "
                          f"(population = N)")
    ga = {**asdict(GaConfig()), **raw.get("ga", {})}
    known_ga = set(asdict(GaConfig()))
    for key in ga:
        if key not in known_ga:
            raise ConfigError(f"{at}unknown key ga.{key}; known: {', '.join(known_ga)}")
    ga.pop("population")
    try:
        GaConfig(**ga, population=d["population"])
        brain = brain_from_dict(d["brain"], "brain")
    except TypeError as e:
        raise ConfigError(f"{at}ga: {e}") from None
    except TrexError as e:
        raise ConfigError(f"{at}{e}") from None
    if brain.yaw_gain and not d["physics"].get("hip_yaw"):
        raise ConfigError(f"{at}brain.yaw_gain turns hip yaw joints; the run's body has none "
                          f"(add physics hip_yaw = true, or set yaw_gain = 0)")
    d["ga"] = ga
    return RunConfig(**d)


def load_config(path: str | os.PathLike[str]) -> dict:
    """The settings a TOML file holds (a run folder's config.toml, or a user's own)."""
    if not str(path):
        raise FileFormatError("config '': give a TOML file name")
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise FileFormatError(f"{path}: no such configuration file") from None
    except IsADirectoryError:
        raise FileFormatError(f"{path}: is a folder; give its config.toml") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise FileFormatError(f"{path}: not a TOML configuration ({e})") from None


def merge_settings(*layers: dict) -> dict:
    """Later layers override earlier ones; the `ga`, `brain`, `objective_weights` and
    `physics` tables merge key by key."""
    out: dict = {}
    for layer in layers:
        for k, v in layer.items():
            if k in ("ga", "brain", "objective_weights", "physics") and isinstance(v, dict) \
                    and isinstance(out.get(k), dict):
                out[k] = {**out[k], **v}
            else:
                out[k] = v
    return out


