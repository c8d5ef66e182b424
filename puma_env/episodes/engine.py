"""The episode engine: many tracking episodes at once, at the speed of compiled code.

An episode is the paper's experiment: the arm starts at rest at `initial_q`
(q = 0 by default), six voltage PIDs track the joint reference of a path at
1 kHz, optionally under the disturbance torque, and the run is scored
(`puma_env.episodes.metrics`).

How it runs. Every controller is a sampled law computed outside the model, on
both presets: the PID's voltages come from the state at each 1 ms sample and
are held until the next (`puma_env.episodes.servo`, the paper's law when no
servo effect is on), and the physics integrates the continuous motor and arm
over the held period (`ModelOptions.integrator` and `substeps`). The law and
the physics of a whole group of candidates are one compiled loop that
releases the interpreter lock (`puma_env.episodes.hardware.ServoEpisode`,
`puma_env.episodes.native`), the candidates split over `nthread` threads.
Every operation is per arm, so results are bit-identical at any thread count.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, replace
from types import TracebackType
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from puma_env.episodes.controllers import check_gains
from puma_env.episodes.disturbance import Disturbance
from puma_env.episodes.metrics import EpisodeResult
from puma_env.episodes.setup import EpisodeOptions, EpisodeSetup, state_slices
from puma_env.episodes.trajectories import JointReference
from puma_env.model.checks import check_count, shown
from puma_env.model.kinematics import tool_position
from puma_env.model.motor import armature_currents, has_current_state

if TYPE_CHECKING:
    from puma_env.distributed import Cluster
    from puma_env.episodes.hardware import ServoEpisode

__all__ = ["Episode", "EpisodeOptions", "EpisodeTrace", "evaluate", "trace"]


class Episode:
    """A tracking episode, set up once and run for any number of gain sets.

    The options are an `EpisodeOptions`, its fields as keywords, or both (the
    keywords replace the instance's fields; a `preset` among them is refused,
    since the instance's servo options are already its own preset's). The set-up (`EpisodeSetup`: the
    joint reference and the disturbance) and the runner (`ServoEpisode`, or computed torque's) are built
    once and reused, which is what a tuner wants. The runner owns its threads: `close()` the episode, or
    use it as a context manager.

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
        self.setup = EpisodeSetup(self.options)
        # The runners compile their loops with numba: imported with the first episode, not with the package.
        self.servo: ServoEpisode
        if self.options.controller == "computed_torque":
            from puma_env.episodes.computed_torque import ComputedTorqueEpisode

            self.servo = ComputedTorqueEpisode(self.options, self.setup.reference, self.setup.torques)
        else:
            from puma_env.episodes.hardware import ServoEpisode

            self.servo = ServoEpisode(self.options, self.setup.reference, self.setup.torques, self.setup.feedforward)
        self._closed = False

    @property
    def reference(self) -> JointReference:
        return self.setup.reference

    @property
    def disturbance_torque(self) -> np.ndarray:
        """(nsteps, 6), N·m."""
        return self.setup.torques

    @property
    def base_model(self) -> mujoco.MjModel:
        """The compiled voltage-input model the episodes step."""
        return self.servo.model

    @property
    def initial_state(self) -> np.ndarray:
        """The full physics state every episode starts from (at rest at `initial_q`, or on the path)."""
        return self.servo.initial_state

    @property
    def nsteps(self) -> int:
        return self.setup.nsteps

    def run(self, gains: np.ndarray, *, nthread: int | None = None, cluster: Cluster | None = None,
            residuals: bool = False) -> EpisodeResult:
        """Run one episode per gain set and score it; never raises for unstable gains.

        With `cluster` (`puma_env.distributed.connect(...)`), the batch runs on its
        workers instead of `nthread` threads here, with the identical result.
        With `residuals`, the result also holds every sample's weighted errors
        t_k·e_j(k) (`EpisodeResult.residuals`, n x nsteps x 6 doubles).
        """
        if self._closed:
            raise RuntimeError("this Episode is closed; build a new one to run episodes")
        if cluster is not None:
            if residuals:
                raise ValueError("residuals=True runs here, not on a cluster (its workers return scores only)")
            return cluster.run(self.options, gains)
        n = len(check_gains(gains, self.options.controller))
        # More threads than episodes would idle: at most one per episode.
        nthread = min(os.cpu_count() or 1 if nthread is None else check_count("nthread", nthread), n)
        return self.servo.run(gains, nthread, residuals)

    def close(self) -> None:
        """Stop the runner's threads (idempotent)."""
        self._closed = True
        self.servo.close()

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
    servo = episode.servo
    states, voltage = servo.trace(servo.check(gains)[:1], voltages=episode.options.controller == "pid")
    model = servo.model
    path = slice(servo.approach_steps, None)
    states, voltage = states[path], None if voltage is None else voltage[path]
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
        nthread: stepping threads (default: all cores, at most one per episode).
        options: any field of `EpisodeOptions` (model, trajectory and
            controller options: `payload=2.5`, `friction=False`, ...).

    For repeated calls with the same options, build an `Episode` once.
    """
    with Episode(trajectory=trajectory, disturbance=disturbance, **options) as episode:
        return episode.run(gains, nthread=nthread)
