"""Run a whole population through its episode: batched controller, threaded MuJoCo.

The population is split into one contiguous *lane* per worker. Each lane is a Python
thread that runs its individuals through the whole episode on its own: per 1/60 s tick,
the lane's sensordata (one array) → body and joint state → one batched controller tick
and one batched eq. (5) step → one `mujoco.rollout` call stepping all the lane's bodies
by the tick's physics substeps, in C with the GIL released. Lanes never wait for each
other, so while one lane runs its few hundred microseconds of numpy, the others are
stepping physics; no Python runs per individual.

Each rollout starts from the state array, with the solver warm-started from that
individual's own last acceleration (a finite difference of its last two substeps'
velocities), and the controller's arithmetic does not depend on the batch (see
controller/brain.py, PAD_COLUMNS): fitness is bit-identical whatever the worker count
or an individual's place in the population (tests/test_evaluator.py).
"""

from __future__ import annotations

import dataclasses
import signal
import threading
from collections.abc import Sequence
from concurrent.futures import FIRST_EXCEPTION, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np
from mujoco import rollout

from controller.brain import CONTROL_DT, BrainConfig, Controller
from controller.fitness import FitnessAccumulator, FitnessSpec
from controller.interfaces import BodyState
from controller.observation import EyeGeometry, eye_geometry, nearest_ground_distance
from sim.builder import STAND_KEY, BuiltModel, joint_limits, require_yaw_joints, yaw_actuators
from sim.contacts import ContactAccumulator, ContactSummary, body_weight_n
from sim.gait import ARRIVAL_M, GaitFigures, walking_window
from sim.readout import SensorLayout
from sim.scenario import MAX_DELAY_TICKS, World

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS
FALL_RULES = ("height", "contact")
RING = MAX_DELAY_TICKS + 1  # the delayed targets kept
FALL_FRACTION = 0.6  # fallen: torso centre below this fraction of the band's lower edge


class EpisodeResult(NamedTuple):
    """Per-individual outcome of one episode; every array has shape (P,)."""

    fitness: np.ndarray
    terms: dict[str, np.ndarray]  # heading, pitch, roll, penalty (sums over the episode)
    in_band_fraction: np.ndarray
    forward_distance_m: np.ndarray  # torso-centre travel along the start facing (+x)
    min_eye_distance_m: np.ndarray  # closest horizontal eye-to-destination distance
    final_eye_distance_m: np.ndarray
    fell: np.ndarray  # bool
    fell_time_s: np.ndarray  # first time the torso fell, NaN if it never did
    max_abs_pitch_rad: np.ndarray  # the torso's largest |pitch| over the episode
    final_pitch_rad: np.ndarray  # the torso's pitch at the end (nose-down positive)
    physics_steps: int
    contacts: ContactSummary  # the ground's forces on each part (sim/contacts.py)
    gait: GaitFigures  # speed, steps, slip, loads … (sim/gait.py)


@dataclass(frozen=True)
class EpisodeSpec:
    """What one episode is: length, early stop, and which states to record."""

    steps: int = 3000
    early_stop: bool = False  # off by default; see docs/evolution.md for its effect on E
    record: bool = False  # keep every tick's physics state and sensordata (replay, video)
    # "contact": fallen when the head, neck or torso — or, for a model whose tail may not
    # touch, the tail — touches the ground, or the torso centre drops below 60 % of its
    # band; "height": the band rule alone (the paper's reading, the first results').
    fall_rule: str = "contact"

    def __post_init__(self) -> None:
        if self.fall_rule not in FALL_RULES:
            raise ValueError(f"fall_rule must be one of {FALL_RULES}, got {self.fall_rule!r}")


class Recording(NamedTuple):
    states: np.ndarray  # (ticks + 1, P, nstate), FULLPHYSICS
    sensordata: np.ndarray  # (ticks + 1, P, nsensordata)
    targets: np.ndarray  # (ticks, P, nu)


class PopulationEvaluator:
    """Episodes of a whole population at once: `evaluate(genomes)` → an EpisodeResult.

    Built once per model, brain and episode (the threads and their MuJoCo data live as
    long as it does; `close()` or a `with` block ends them), then called once per
    generation. Fitness depends on each genome alone, bit for bit (module docstring).
    """

    def __init__(self, built: BuiltModel, brain: BrainConfig, episode: EpisodeSpec,
                 workers: int = 1):
        self.built, self.brain, self.episode = built, brain, episode
        self.model = m = built.model
        self.workers = max(1, int(workers))
        self.layout = SensorLayout.of(m, built.joint_names, built.destination)
        self.substeps = round(CONTROL_DT / m.opt.timestep)
        legs = len(built.joint_names)
        self.yaw_ids = yaw_actuators(m)  # after the legs' (the builder's invariant)
        if ([m.actuator(n).id for n in built.joint_names] != list(range(legs))
                or list(self.yaw_ids) != list(range(legs, m.nu))):
            raise RuntimeError("actuators must be in joint order, then the hip yaws")
        require_yaw_joints(built, brain.yaw_gain)
        self.limits = joint_limits(m, built.joint_names)
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, m.key(STAND_KEY).id)
        mujoco.mj_forward(m, d)
        self.stance = d.ctrl[:legs].copy()  # the leg joints' (the controller's)
        self.ctrl0 = d.ctrl.copy()  # every actuator's, the yaws' 0 too
        self._state0 = np.empty(mujoco.mj_stateSize(m, STATE_SPEC))
        mujoco.mj_getState(m, d, self._state0, STATE_SPEC)
        self._sensor0 = d.sensordata.copy()
        self._qvel = slice(1 + m.nq, 1 + m.nq + m.nv)  # qvel inside a FULLPHYSICS state
        self.fitness_spec = FitnessSpec(built.morphology.fitness_weights, built.height_band_m)
        self.fall_height = FALL_FRACTION * built.height_band_m[0]
        self._lanes = [_Lane(self, i) for i in range(self.workers)]
        self._pool = _started_pool(self.workers) if self.workers > 1 else None
        # Set when the caller is interrupted while lanes run: each lane ends at its next
        # tick instead of finishing its episode (a generation's batch: minutes).
        self._cancel = threading.Event()
        self.last_recording: Recording | None = None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
        for lane in self._lanes:
            lane.close()

    def __enter__(self) -> PopulationEvaluator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def controller(self, genomes: np.ndarray) -> Controller:
        return Controller(genomes, self.brain, self.built.joint_names, self.limits, self.stance)

    def evaluate(self, genomes: np.ndarray, worlds: Sequence[World] | None = None
                 ) -> EpisodeResult:
        """Every genome's episode; with `worlds` (K scenarios, sim/scenario.py), every
        genome on every world: row p·K + k of the result is genome p in world k."""
        genomes = np.atleast_2d(np.asarray(genomes, dtype=float))
        rows = self._rows(len(genomes), worlds)
        if worlds:
            genomes = np.repeat(genomes, len(worlds), axis=0)
        n = len(genomes)
        bounds = [(int(b[0]), int(b[-1]) + 1) for b in
                  np.array_split(np.arange(n), min(self.workers, n)) if len(b)]
        jobs = [(genomes[a:b], rows.part(a, b)) for a, b in bounds]
        if self._pool is None or len(jobs) == 1:
            results = [self._lanes[0].run(*jobs[0])]
        else:
            futures = []
            try:
                for lane, job in zip(self._lanes, jobs, strict=False):
                    futures.append(self._pool.submit(lane.run, *job))
                # The first lane to fail ends the batch, not the last to finish.
                done, _ = wait(futures, return_when=FIRST_EXCEPTION)
                for f in done:
                    f.result()  # a failed lane raises here, while the others still run
                results = [f.result() for f in futures]
            except BaseException:
                # A Ctrl-C or SIGTERM lands in this thread, waiting, or a lane failed; the
                # other lanes go on unless told, and shutting the pool down would wait.
                self._stop_lanes(futures)
                raise
        if self.episode.record:
            self.last_recording = Recording(*(np.concatenate(r, axis=1) for r in
                                              zip(*(res[1] for res in results), strict=True)))
        return _merge([res[0] for res in results])

    def _stop_lanes(self, futures: list[Future[tuple[EpisodeResult, Recording | None]]]
                    ) -> None:
        """Tell the running lanes to end at their next tick and wait for them (a tick at
        most), so that no lane runs on past the call that started it."""
        self._cancel.set()
        while True:
            try:
                # Polled, not one blocking wait: a second signal's handler then runs within
                # a poll, where a blocked wait could leave it pending until the lanes end.
                if not wait(futures, timeout=0.05).not_done:
                    break
            except BaseException:  # a second signal: they are stopping already
                continue
        self._cancel.clear()

    def _rows(self, population: int, worlds: Sequence[World] | None) -> _Rows:
        """What each row of the batch runs in: the evaluator's own model, or the worlds."""
        m = self.model
        if not worlds:
            return _Rows([m] * population, np.tile(self._state0, (population, 1)),
                         np.tile(self._sensor0, (population, 1)),
                         np.tile(self.built.destination, (population, 1)),
                         np.full(population, body_weight_n(m)),
                         None, np.zeros(population, dtype=int), np.full(population, -1),
                         np.zeros((population, 2)))
        for w in worlds:
            wm = w.built.model
            if (wm.nq, wm.nv, wm.nu, wm.na, wm.nsensordata, wm.opt.timestep) != (
                    m.nq, m.nv, m.nu, m.na, m.nsensordata, m.opt.timestep):
                raise ValueError("every world must be the evaluator's body plan and step")
        k = np.tile(np.arange(len(worlds)), population)
        senses = None
        if any(w.senses is not None for w in worlds):
            zero = np.zeros((self.episode.steps, 12))
            table = np.stack([np.hstack(w.senses) if w.senses is not None else zero
                              for w in worlds])  # (K, T, 12): shared, gathered per tick
            senses = _Senses(table, k)
        pick = lambda f: np.stack([np.asarray(f(w)) for w in worlds])[k]  # noqa: E731
        return _Rows([worlds[i].built.model for i in k], pick(lambda w: w.state0),
                     pick(lambda w: w.sensor0), pick(lambda w: w.built.destination),
                     pick(lambda w: w.weight_n), senses, pick(lambda w: w.delay_ticks),
                     pick(lambda w: w.push_tick), pick(lambda w: w.push_velocity))


class _Rows(NamedTuple):
    """Per-row world of a batch (row = one episode)."""

    models: list[mujoco.MjModel]
    state0: np.ndarray  # (n, nstate)
    sensor0: np.ndarray  # (n, nsensordata)
    destination: np.ndarray  # (n, 3)
    weight_n: np.ndarray  # (n,)
    senses: _Senses | None  # eye distance ×, eye angle, attitude, joints
    delay: np.ndarray  # (n,) ticks
    push_tick: np.ndarray  # (n,), -1 for none
    push_velocity: np.ndarray  # (n, 2)

    def part(self, a: int, b: int) -> _Rows:
        return _Rows(*(None if v is None else v.part(a, b) if isinstance(v, _Senses)
                       else v[a:b] for v in self))


@dataclass(frozen=True)
class _Senses:
    """Each world's noise table, shared, and each row's world: (K, T, 12) and (n,)."""

    table: np.ndarray
    world: np.ndarray

    def part(self, a: int, b: int) -> _Senses:
        return _Senses(self.table, self.world[a:b])

    def at(self, tick: int) -> np.ndarray:
        return self.table[self.world, tick]  # (n, 12)


def _merge(parts: list[EpisodeResult]) -> EpisodeResult:
    if len(parts) == 1:
        return parts[0]
    cat = lambda name: np.concatenate([getattr(p, name) for p in parts])  # noqa: E731
    return EpisodeResult(
        fitness=cat("fitness"),
        terms={k: np.concatenate([p.terms[k] for p in parts]) for k in parts[0].terms},
        in_band_fraction=cat("in_band_fraction"),
        forward_distance_m=cat("forward_distance_m"),
        min_eye_distance_m=cat("min_eye_distance_m"),
        final_eye_distance_m=cat("final_eye_distance_m"),
        fell=cat("fell"),
        fell_time_s=cat("fell_time_s"),
        max_abs_pitch_rad=cat("max_abs_pitch_rad"),
        final_pitch_rad=cat("final_pitch_rad"),
        physics_steps=sum(p.physics_steps for p in parts),
        contacts=ContactSummary.concatenate([p.contacts for p in parts]),
        gait=GaitFigures.concatenate([p.gait for p in parts]),
    )


def _leave_signals_to_main() -> None:
    """A lane thread blocks Ctrl-C and SIGTERM, so the kernel delivers them to the main
    thread. Python runs every handler there, but only a signal delivered to it wakes it
    from waiting on the lanes; one delivered to a lane would be handled only once the
    wait had ended by itself, after the batch."""
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})


def _started_pool(workers: int) -> ThreadPoolExecutor:
    """A pool whose `workers` threads are all running (signals blocked) before the first
    batch. A pool otherwise starts a thread inside `submit`, where a signal could land
    after the job is queued but before its future is returned: that lane would miss the
    cancel and run on."""
    pool = ThreadPoolExecutor(workers, initializer=_leave_signals_to_main)
    # Each job holds its thread until all have one, so the pool must start `workers`.
    all_up = threading.Barrier(workers)
    wait([pool.submit(all_up.wait, 10.0) for _ in range(workers)])
    return pool


class LaneCancelled(Exception):
    """A lane stopped mid-episode because its caller was interrupted."""


class _Lane:
    """One worker's share of the population, run through a whole episode."""

    def __init__(self, ev: PopulationEvaluator, index: int):
        self.ev = ev
        self.data = [mujoco.MjData(ev.model)]
        self.rollout = rollout.Rollout(nthread=0)  # steps on the lane's own thread
        self.world_models: list[mujoco.MjModel] = []

    def close(self) -> None:
        self.rollout.close()

    def run(self, genomes: np.ndarray, world: _Rows) -> tuple[EpisodeResult, Recording | None]:
        ev, spec = self.ev, self.ev.episode
        P, m, nsub = genomes.shape[0], ev.model, ev.substeps
        layout = dataclasses.replace(ev.layout, destination=world.destination,
                                     _dest_cache={})
        self.world_models = world.models
        ctl = ev.controller(genomes)
        state = world.state0.copy()
        sd = world.sensor0.copy()
        qpos = layout.slices["qpos"]
        ctl.reset(sd[:, qpos])
        acc = FitnessAccumulator(ev.fitness_spec, P)
        ctrl = np.empty((P, nsub, m.nu))
        st_out = np.empty((P, nsub, state.shape[1]))
        sd_out = np.empty((P, nsub, m.nsensordata))
        warm = np.zeros((P, m.nv))
        start_x = layout.torso_position(sd)[:, 0].copy()
        min_eye = np.full(P, np.inf)
        max_pitch = np.zeros(P)
        fell_time = np.full(P, np.nan)
        active = np.ones(P, dtype=bool)
        early = spec.early_stop
        weight = world.weight_n
        senses = world.senses
        delayed = bool(world.delay.any())
        if delayed:  # the targets of the last MAX_DELAY + 1 ticks; before the first, stance
            past = np.tile(ev.ctrl0, (RING, P, 1))
            everyone = np.arange(P)
        pushes = np.flatnonzero(world.push_tick >= 0)
        # without the yaw reflex, the stand's yaw targets (as the single-body path leaves them)
        held_yaw = np.broadcast_to(ev.ctrl0[ev.yaw_ids], (P, ev.yaw_ids.size))
        contacts = ContactAccumulator(layout, P, m.opt.timestep, weight)
        arrival = np.full(P, np.nan)  # first time an eye is within ARRIVAL_M
        arrival_xy = np.full((P, 2), np.nan)
        start_xy = layout.torso_position(sd)[:, :2].copy()
        arrive_m = ARRIVAL_M * ev.built.scale
        window, walking_travel = walking_window(ev.built.scale)
        # track[k % window]: the torso's ground position at the start of tick k, for the
        # last `window` ticks (before that, the start)
        track = np.repeat(start_xy[None], window, axis=0)
        by_contact = spec.fall_rule == "contact"
        tail_falls = not ev.built.morphology.tail_may_touch
        touched = np.zeros(P, dtype=bool)  # a fall by contact in the last tick
        rec = self._start_recording(P, state, sd) if spec.record else None
        physics_steps = 0
        cancel = ev._cancel
        for t in range(spec.steps):
            if cancel.is_set():
                raise LaneCancelled
            body = layout.body_state(sd)
            geometry = eye_geometry(body)
            acc.add(geometry, body, active if early else None)
            eye_now = nearest_ground_distance(geometry, body)
            np.minimum(min_eye, eye_now, out=min_eye, where=active)
            arrived = (eye_now <= arrive_m) & np.isnan(arrival) & active
            if arrived.any():
                arrival[arrived] = t * CONTROL_DT
                arrival_xy[arrived] = layout.torso_position(sd)[arrived, :2]
            np.maximum(max_pitch, np.abs(body.pitch), out=max_pitch, where=active)
            fallen = ((body.torso_height < ev.fall_height) | touched) & np.isnan(fell_time)
            fell_time[fallen] = t * CONTROL_DT
            if early:
                active &= np.isnan(fell_time)
            if senses is None:
                targets = ctl.tick(body, sd[:, qpos], geometry)
            else:
                targets = ctl.tick(*_sensed(body, sd[:, qpos], geometry, senses.at(t)))
            if ev.yaw_ids.size:  # the hip yaws' targets beside the legs'
                targets = np.concatenate([targets, held_yaw if ctl.yaw is None else ctl.yaw],
                                         axis=1)
            if delayed:
                past[t % RING] = targets
                targets = past[(t - world.delay) % RING, everyone]
            ctrl[:] = targets[:, None, :]
            if pushes.size:
                now = pushes[world.push_tick[pushes] == t]
                state[now, ev._qvel.start:ev._qvel.start + 2] += world.push_velocity[now]
            rows = np.flatnonzero(active) if early else slice(None)
            n = rows.size if early else P
            if n == 0:
                break
            self._step(state, sd, ctrl, warm, st_out[:n], sd_out[:n], rows)
            now_xy = layout.torso_position(sd)[:, :2]
            ring = (t + 1) % window
            moved = np.hypot(*(now_xy[rows] - track[t % window, rows]).T)
            travel = np.hypot(*(now_xy[rows] - track[ring, rows]).T)
            track[ring] = now_xy
            # A body sliding or tumbling after a fall is not walking.
            walking = (np.isnan(arrival[rows]) & np.isnan(fell_time[rows])
                       & (travel > walking_travel))
            body_hit, tail_hit = contacts.add(sd_out[:n], rows, t, walking, moved)
            if by_contact:
                touched[rows] = body_hit | (tail_hit & tail_falls)
            physics_steps += n * nsub
            if rec is not None:
                rec.states[t + 1], rec.sensordata[t + 1] = state, sd
                rec.targets[t] = ctrl[:, 0, :]
        body = layout.body_state(sd)
        last = touched & np.isnan(fell_time)  # a touch in the very last tick
        fell_time[last] = spec.steps * CONTROL_DT
        final_eye = nearest_ground_distance(eye_geometry(body), body)
        terms = acc.terms()
        fitness = acc.total.copy()
        if early:
            # Steps after the fall were not simulated: they earn the height penalty and
            # nothing else (a fallen body is out of its band), which keeps E comparable.
            lost = (spec.steps - acc.active_steps).astype(float)
            terms["penalty"] = terms["penalty"] - ev.fitness_spec.penalty * lost
            fitness -= ev.fitness_spec.penalty * lost
        end_xy = layout.torso_position(sd)[:, :2]
        seconds = acc.active_steps * CONTROL_DT if early else np.full(P, spec.steps * CONTROL_DT)
        reach = np.where(np.isnan(arrival)[:, None], end_xy, arrival_xy)
        gait = GaitFigures.of(contacts.summary(), seconds,
                              np.hypot(*(end_xy - start_xy).T),
                              arrival, np.hypot(*(reach - start_xy).T), weight)
        result = EpisodeResult(
            fitness=fitness, terms=terms,
            in_band_fraction=acc.in_band_steps / spec.steps,
            forward_distance_m=layout.torso_position(sd)[:, 0] - start_x,
            min_eye_distance_m=np.minimum(min_eye, final_eye),
            final_eye_distance_m=final_eye,
            fell=~np.isnan(fell_time), fell_time_s=fell_time,
            max_abs_pitch_rad=max_pitch, final_pitch_rad=np.asarray(body.pitch).copy(),
            physics_steps=physics_steps, contacts=contacts.summary(), gait=gait)
        return result, rec

    def _step(self, state: np.ndarray, sensordata: np.ndarray, ctrl: np.ndarray,
              warm: np.ndarray, st: np.ndarray, sd: np.ndarray, rows) -> None:
        """One tick of physics for `rows`: state, sensordata and warm-start updated."""
        n = st.shape[0]
        models = self.world_models if n == len(self.world_models) else [
            self.world_models[i] for i in rows]
        self.rollout.rollout(models, self.data, state[rows], ctrl[rows],
                             nstep=self.ev.substeps, initial_warmstart=warm[rows], state=st,
                             sensordata=sd, skip_checks=True)
        qv, h = self.ev._qvel, self.ev.model.opt.timestep
        before = st[:, -2, qv] if self.ev.substeps > 1 else state[rows][:, qv]
        warm[rows] = (st[:, -1, qv] - before) / h
        state[rows] = st[:, -1]
        sensordata[rows] = sd[:, -1]

    def _start_recording(self, P: int, state: np.ndarray, sd: np.ndarray) -> Recording:
        T = self.ev.episode.steps
        rec = Recording(np.full((T + 1, P, state.shape[1]), np.nan),
                        np.full((T + 1, P, sd.shape[1]), np.nan),
                        np.full((T, P, self.ev.model.nu), np.nan))
        rec.states[0], rec.sensordata[0] = state, sd
        return rec


def _sensed(body: BodyState, q: np.ndarray, geometry: EyeGeometry, noise: np.ndarray
            ) -> tuple[BodyState, np.ndarray, EyeGeometry]:
    """What the controller reads through noisy senses (noise: (n, 12), sim/scenario.py's
    channels); eq. (5) and the fall rule keep the truth."""
    angle = geometry.angle + noise[:, 2:4]
    past = np.abs(angle) > np.pi  # pushed over ±π by the noise: wrapped back
    if past.any():
        angle = np.where(past, np.angle(np.exp(1j * angle)), angle)
    seen = EyeGeometry(np.maximum(geometry.distance * (1.0 + noise[:, 0:2]), 0.0), angle)
    return (body._replace(pitch=body.pitch + noise[:, 4], roll=body.roll + noise[:, 5]),
            q + noise[:, 6:12], seen)
