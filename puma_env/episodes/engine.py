"""The episode engine: many tracking episodes at once, at the speed of MuJoCo's C loop.

An episode is the paper's experiment: the arm starts at rest at `initial_q`
(q = 0 by default), six voltage PIDs track the joint reference of a path at
1 kHz, optionally under the disturbance torque, and the run is scored
(`puma_env.episodes.metrics`).

How it is fast. The PID runs inside the model as each `dcmotor`'s on-board
controller, with the exact mapping of `puma_env.episodes.pid`, so the setpoints and
the disturbance are an open-loop control sequence shared by every candidate.
Candidates differ only in their compiled model's controller gains: one model
per candidate, all run by `mujoco.rollout` on a thread pool, no Python per
step. Episodes are run in chunks of `CHUNK_STEPS` steps and scored chunk by
chunk, so memory holds at most n x CHUNK_STEPS states. The model disables the
solver's warm start, so a step depends on the physical state alone and the
chunked simulation equals an unchunked one bit for bit (the scores' sums
regroup, at the 1e-15 level). Every rollout is computed by one thread, so
results are bit-identical at any thread count.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from types import TracebackType
from typing import TYPE_CHECKING

import mujoco
import numpy as np
from mujoco import rollout

from puma_env.episodes.controllers import check_gains
from puma_env.episodes.disturbance import Disturbance
from puma_env.episodes.metrics import EpisodeResult, MetricsAccumulator
from puma_env.episodes.pid import controller_settings, onboard_voltages, set_model_gains
from puma_env.episodes.setup import CONTROL_SPEC, EpisodeOptions, EpisodeSetup, state_slices, uses_servo
from puma_env.episodes.trajectories import JointReference
from puma_env.model.checks import check_count, shown
from puma_env.model.kinematics import tool_position
from puma_env.model.motor import armature_currents, has_current_state

if TYPE_CHECKING:
    from puma_env.distributed import Cluster
    from puma_env.episodes.hardware import ServoEpisode

CHUNK_STEPS = 1000
"""Steps simulated per rollout call: bounds memory at n x 1000 states."""

__all__ = ["CHUNK_STEPS", "CONTROL_SPEC", "Episode", "EpisodeOptions", "EpisodeTrace", "evaluate", "trace"]


class Episode:
    """A tracking episode, set up once and run for any number of gain sets.

    The options are an `EpisodeOptions`, its fields as keywords, or both (the
    keywords replace the instance's fields; a `preset` among them is refused,
    since the instance's servo options are already its own preset's). The set-up (`EpisodeSetup`: the
    joint reference, the control sequence, the base model) and a compiled
    model per candidate are built once and reused, which is what a tuner
    wants. The episode owns a thread and MuJoCo's rollout pools: `close()`
    it, or use it as a context manager.

    Examples:
        ```python
        with Episode(trajectory="butterfly", disturbance=True) as episode:
            result = episode.run(gains)  # gains (18,) or (n, 18)
        ```
    """

    def __init__(self, options: EpisodeOptions | None = None, /, **overrides: object):
        if options is None:
            # Built from the keywords, so that a `preset` sets the options not given.
            self.options = EpisodeOptions(**overrides)
        elif not isinstance(options, EpisodeOptions):
            raise TypeError(f"options must be an EpisodeOptions (or give its fields as keywords), got {shown(options)}")
        else:
            self.options = replace(options, **overrides) if overrides else options
        self.setup = EpisodeSetup(self.options, inputs="pid")
        # Computed torque, and servo options the on-board PID cannot express, run the controller outside the model.
        # Both runners compile their loops with numba: imported for such episodes only.
        self.servo: ServoEpisode | None = None
        if self.options.controller == "computed_torque":
            from puma_env.episodes.computed_torque import ComputedTorqueEpisode

            self.servo = ComputedTorqueEpisode(self.options, self.setup.reference, self.setup.torques)
        elif uses_servo(self.options):
            from puma_env.episodes.hardware import ServoEpisode

            self.servo = ServoEpisode(self.options, self.setup.reference, self.setup.torques, self.setup.feedforward)
        # The open-loop controls (1, nsteps, 24) every candidate shares: setpoints, then torques (`CONTROL_SPEC`).
        self.controls = np.concatenate([self.setup.setpoints, self.setup.torques], axis=1)[None]
        self._models: list[mujoco.MjModel] = []
        self._datas: list[mujoco.MjData] = []
        self._pools: dict[int, rollout.Rollout] = {}
        self._executor: ThreadPoolExecutor | None = ThreadPoolExecutor(max_workers=1)

    @property
    def reference(self) -> JointReference:
        return self.setup.reference

    @property
    def disturbance_torque(self) -> np.ndarray:
        """(nsteps, 6), N·m."""
        return self.setup.torques

    @property
    def base_model(self) -> mujoco.MjModel:
        return self.setup.model

    @property
    def initial_state(self) -> np.ndarray:
        return self.setup.initial_state

    @property
    def nsteps(self) -> int:
        return self.setup.nsteps

    def candidate_models(self, gains: np.ndarray) -> list[mujoco.MjModel]:
        """One compiled model per gain set, its PID set to those gains (reused between calls)."""
        o = self.options
        settings = controller_settings(gains, o.voltage_limit, o.integral_limit)
        while len(self._models) < len(settings):
            self._models.append(copy.copy(self.base_model))
        for model, s in zip(self._models, settings, strict=False):
            set_model_gains(model, s)
        return self._models[: len(settings)]

    def _pool(self, nthread: int) -> rollout.Rollout:
        if nthread not in self._pools:
            self._pools[nthread] = rollout.Rollout(nthread=nthread if nthread > 1 else 0)
        while len(self._datas) < nthread:
            self._datas.append(mujoco.MjData(self.base_model))
        return self._pools[nthread]

    def _score(self, metrics: MetricsAccumulator, start: int, stop: int, out: np.ndarray,
               qpos: slice, qvel: slice) -> None:
        ref = self.reference
        metrics.add(out[..., 0], out[..., qpos], out[..., qvel], ref.t[start + 1 : stop + 1],
                    ref.q[start + 1 : stop + 1], ref.position[start + 1 : stop + 1])

    def run(self, gains: np.ndarray, *, nthread: int | None = None, cluster: Cluster | None = None,
            residuals: bool = False) -> EpisodeResult:
        """Run one episode per gain set and score it; never raises for unstable gains.

        With `cluster` (`puma_env.distributed.connect(...)`), the batch runs on its
        workers instead of `nthread` threads here, with the identical result.
        With `residuals`, the result also holds every sample's weighted errors
        t_k·e_j(k) (`EpisodeResult.residuals`, n x nsteps x 6 doubles).
        """
        if self._executor is None:
            raise RuntimeError("this Episode is closed; build a new one to run episodes")
        if cluster is not None:
            if residuals:
                raise ValueError("residuals=True runs here, not on a cluster (its workers return scores only)")
            return cluster.run(self.options, gains)
        o = self.options
        n = len(check_gains(gains, o.controller))
        # More threads than episodes would idle: at most one per episode.
        nthread = min(os.cpu_count() or 1 if nthread is None else check_count("nthread", nthread), n)
        if self.servo is not None:
            return self.servo.run(gains, nthread, residuals)
        models = self.candidate_models(gains)
        pool = self._pool(nthread)
        datas = self._datas[:nthread]
        ref = self.reference
        nstate = len(self.initial_state)
        qpos, qvel = state_slices(self.base_model)
        metrics = MetricsAccumulator(n, ref.timestep, o.settle_time, o.max_speed, ref.nsteps if residuals else 0)
        state = np.tile(self.initial_state, (n, 1))
        chunks = [(k, min(k + CHUNK_STEPS, ref.nsteps)) for k in range(0, ref.nsteps, CHUNK_STEPS)]
        buffers = [np.empty((n, stop - start, nstate)) for start, stop in chunks[:2]]
        scored: tuple[int, int, np.ndarray] | None = None
        # While the rollout threads simulate chunk k (MuJoCo releases the GIL),
        # this thread scores chunk k - 1: scoring costs no wall time of its own.
        for i, (start, stop) in enumerate(chunks):
            out = buffers[i % 2] if buffers[i % 2].shape[1] == stop - start else np.empty((n, stop - start, nstate))
            running = self._executor.submit(pool.rollout, models, datas, state, self.controls[:, start:stop],
                                            control_spec=CONTROL_SPEC, nstep=stop - start, state=out)
            if scored is not None:
                self._score(metrics, *scored, qpos, qvel)
            running.result()
            state = out[:, -1].copy()
            scored = (start, stop, out)
        self._score(metrics, *scored, qpos, qvel)
        return metrics.result()

    def close(self) -> None:
        """Stop the scoring thread and free the rollout pools and candidate models (idempotent)."""
        if self._executor is not None:
            self._executor.shutdown()
            self._executor = None
        if self.servo is not None:
            self.servo.close()
        for pool in self._pools.values():
            pool.close()
        self._pools.clear()
        self._models.clear()
        self._datas.clear()

    def __enter__(self) -> Episode:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


@dataclass(frozen=True)
class EpisodeTrace:
    """One episode sample by sample (for figures and analysis).

    Attributes:
        t: times of the samples (n,), s, t = 0 first.
        q, q_ref: joint angles and their reference at each sample (n, 6), rad.
        qd: joint velocities at each sample (n, 6), rad/s.
        tool, tool_ref: tool positions and their reference at each sample (n, 3), m.
        voltage: the armature voltage held over each step, from t_k to t_(k+1) (n - 1, 6), V: what the
            amplifier delivers (after its limits, the disturbance included where it enters as a voltage);
            None for a controller whose voltages are not traced (computed torque).
        current: the paper's armature current at each sample (n, 6), A; None for a model built without
            inductance, whose current is no state.
    """

    t: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray
    qd: np.ndarray
    tool: np.ndarray
    tool_ref: np.ndarray
    voltage: np.ndarray | None
    current: np.ndarray | None

    @property
    def error(self) -> np.ndarray:
        """The joint errors e = q_ref - q at each sample (n, 6), rad."""
        return self.q_ref - self.q


def trace(episode: Episode, gains: np.ndarray) -> EpisodeTrace:
    """Simulate one gain set and keep every sample, including t = 0 (not for batches: memory grows with n).

    The same simulation as `Episode.run` (the same runner, the same steps); the voltages are the
    controller's, computed from the kept states by the controller's own law, so tracing costs nothing on
    the path that scores.
    """
    ref = episode.reference
    if episode.servo is not None:
        servo = episode.servo
        states, voltage = servo.trace(servo.check(gains)[:1], voltages=episode.options.controller == "pid")
        model = servo.model
        path = slice(servo.approach_steps, None)
        states, voltage = states[path], None if voltage is None else voltage[path]
    else:
        g = check_gains(gains)[:1]
        model = episode.candidate_models(g)[0]
        kept, _ = rollout.rollout(model, mujoco.MjData(model), episode.initial_state[None], episode.controls,
                                  control_spec=CONTROL_SPEC)
        states = np.vstack([episode.initial_state, kept[0]])
        voltage = onboard_voltages(model, g[0], states[:-1], ref, episode.setup.feedforward,
                                   episode.options.voltage_limit)
    qpos, qvel = state_slices(model)
    q = states[:, qpos]
    current = armature_currents(model, states) if has_current_state(model) else None
    return EpisodeTrace(ref.t, q, ref.q, states[:, qvel], tool_position(q), ref.position, voltage, current)


def evaluate(
    gains: np.ndarray,
    trajectory: str | Callable[[np.ndarray], np.ndarray] | np.ndarray = "circle",
    disturbance: Disturbance = False,
    *,
    nthread: int | None = None,
    **options: object,
) -> EpisodeResult:
    """Score gain sets (18,) or (n, 18) on a tracking episode (computed torque: (12,) or (n, 12)).

    Args:
        gains: [kp1..kp6, ki1..ki6, kd1..kd6], positive and finite (`controller="computed_torque"`:
            [wn1..wn6, zeta1..zeta6], `puma_env.episodes.controllers`).
        trajectory: "circle", "butterfly", a callable of time or sampled poses
            (see `puma_env.episodes.trajectories.joint_reference`).
        disturbance: False, True (the paper's D(t)) or a callable of time.
        nthread: rollout threads (default: all cores, at most one per episode).
        options: any field of `EpisodeOptions` (model, trajectory and
            controller options: `payload=2.5`, `friction=False`, ...).

    For repeated calls with the same options, build an `Episode` once.
    """
    with Episode(trajectory=trajectory, disturbance=disturbance, **options) as episode:
        return episode.run(gains, nthread=nthread)
