"""Evaluate a population on a Ray cluster: the same evaluator, one chunk per task.

Every individual's episode depends on its genome alone (see sim/evaluator.py), so
splitting the population into chunks gives bit-identical fitness to the local backend.
Workers rebuild the model from its variant name (an MjModel is not sent over the wire).
"""

from __future__ import annotations

import signal
import threading

import numpy as np

from controller.errors import ConfigError


def _evaluate_chunk(model: str, scale: float, brain: dict, steps: int, early_stop: bool,
                    fall_rule: str, objective: str, aggregate: str, substeps_factor: int,
                    scenarios: list[dict] | None, shortfall_weights: dict | None,
                    physics: dict, figures_on: str, genomes: np.ndarray) -> tuple[np.ndarray, int]:
    from controller.brain import brain_from_dict
    from sim.evaluator import EpisodeSpec, PopulationEvaluator
    from sim.objective import half_step, scores
    from sim.scenario import Scenario, build_worlds
    from sim.variants import build_variant

    nominal = build_variant(model, scale=scale, physics=physics)
    built = half_step(nominal) if substeps_factor == 2 else nominal
    with PopulationEvaluator(built, brain_from_dict(brain),
                             EpisodeSpec(steps=steps, early_stop=early_stop,
                                         fall_rule=fall_rule), workers=1) as ev:
        worlds = None if scenarios is None else build_worlds(  # halved here, once
            nominal.morphology, [Scenario(**d) for d in scenarios], built.scale,
            built.spec.modelname, steps, substeps_factor)
        return scores(ev, genomes, objective, worlds, aggregate, shortfall_weights,
                      figures_on)


class RayEvaluation:
    """Callable genomes -> (fitness, physics steps), like the local evaluation."""

    def __init__(self, model: str, scale: float, brain: dict, steps: int, early_stop: bool,
                 fall_rule: str = "contact", objective: str = "paper",
                 address: str | None = None, num_cpus: int | None = None,
                 chunks: int | None = None, aggregate: str = "mean",
                 shortfall_weights: dict | None = None, physics: dict | None = None,
                 figures_on: str = "every"):
        try:
            import ray
        except ImportError:
            raise ConfigError("backend ray needs Ray: pip install 'trex-gait[cluster]'") from None
        self.ray = ray
        if not ray.is_initialized():
            # ray.init installs its own SIGTERM handler (sys.exit): the caller's, e.g.
            # `trex evolve`'s "interrupted after generation N ... --resume", is put back.
            main = threading.current_thread() is threading.main_thread()
            sigterm = signal.getsignal(signal.SIGTERM) if main else None
            try:
                if address:
                    ray.init(address=address, include_dashboard=False, log_to_driver=False)
                else:
                    ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
            except (ConnectionError, ValueError, RuntimeError) as e:
                raise ConfigError(f"cannot reach a Ray cluster at {address or 'local'}: {e}; "
                                  f"start one with 'ray start --head' or drop --address") from None
            finally:
                if sigterm is not None:
                    signal.signal(signal.SIGTERM, sigterm)
        self.remote = ray.remote(_evaluate_chunk)
        self.args = (model, scale, brain, steps, early_stop, fall_rule, objective, aggregate)
        self.weights = dict(shortfall_weights or {})
        self.physics = dict(physics or {})
        self.figures_on = figures_on
        self.chunks = chunks or max(1, int(ray.cluster_resources().get("CPU", 1)))

    def __call__(self, genomes: np.ndarray, substeps_factor: int = 1,
                 scenarios: list[dict] | None = None) -> tuple[np.ndarray, int]:
        """Scores of `genomes`; with `scenarios` (Scenario dicts), each genome's aggregate
        over all of them (every chunk runs its genomes on all the scenarios)."""
        parts = np.array_split(np.asarray(genomes, dtype=float), min(self.chunks, len(genomes)))
        refs = [self.remote.remote(*self.args, substeps_factor, scenarios, self.weights,
                                   self.physics, self.figures_on, part)
                for part in parts if len(part)]
        results = self.ray.get(refs)
        return (np.concatenate([f for f, _ in results]), int(sum(s for _, s in results)))

    def close(self) -> None:
        """The cluster outlives the run; a local instance ends with the process."""
