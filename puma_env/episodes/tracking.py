"""Step-wise tracking episodes for N arms at once: the core of the Gymnasium views.

The engine (`puma_env.episodes.engine`) runs whole episodes; this runs the same
episodes `control_dt` at a time so that an agent can act in between. N arms
advance together, each on its own model, with exactly the engine's physics,
servo law, reference, disturbance and scoring, so a constant "gains" action
scores the engine's ITSE.

Action modes (each action component in [-1, 1], clipped):

* "gains": 18 numbers a mapped log-linearly onto the preset's box from k0,
  gains = k0·above^a for a >= 0 and k0·below^a for a < 0 (the box
  [k0/below, above·k0], `gains.box_factors`: 3 and 3 for the paper, so
  k0·3^a; a = 0 is k0, ±1 the box's faces); the PID runs
  with them until the next action, so a constant action is a static tuning
  and a changing one gain scheduling;
* "voltage": six armature voltages a·`voltage_scale`, no PID;
* "residual": six voltages a·`voltage_scale` added to the output of the PID
  at fixed `gains` (default k0).

The PID is the servo law of `puma_env.episodes.servo` (the paper's, or the
hardware preset's digital servo), sampled at 1 kHz: the law and the physics
of a whole control step are one compiled call per group of arms
(`puma_env.episodes.native.servo_steps`; `nthread` groups, each on its own
thread); a voltage action is
the law's output with zero gains, so it goes through the same delay and
amplifier limits as the PID's, where the preset has them. With the episode
option `feedforward`, its voltages are added in every mode, to the PID's
output or to the voltage action (`puma_env.episodes.feedforward`). The Ms bound is
a property of a static gain set, for tuning: the step-wise batch does not
apply it, and it has no approach segment.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from puma_env.episodes.disturbance import joint_torques
from puma_env.episodes.gains import box_factors
from puma_env.episodes.metrics import MetricsAccumulator
from puma_env.episodes.randomization import MODEL_PARAMETERS, Randomization
from puma_env.episodes.setup import EpisodeOptions, EpisodeSetup, has_servo_effects, split_options, state_slices
from puma_env.model import params
from puma_env.model.checks import check_count, check_real, real_array
from puma_env.model.kinematics import tool_position
from puma_env.model.load import load_model

ACTION_MODES = ("gains", "voltage", "residual")
OBSERVATIONS = ("measured", "true")
"""Where an observation's q, q̇, e and ∫e come from: "measured", what the digital servo's law measured at
its last sample (the encoder angle, its filtered difference, the law's own integrator); "true", the
simulated state and a rectangle-rule integral of the true error (the paper's PID's view)."""
DEFAULT_CONTROL_DT = 0.01
"""The agent acts every 10 ms (10 physics steps): 100 Hz, the rate of a PUMA's
supervisory controller, and short enough for gain scheduling within the
paper's 0.3 m/s paths."""
DEFAULT_VOLTAGE_SCALE = 40.0
"""Volts per unit of a voltage action: ±40 V, twenty times what holding the arm
against gravity takes, well within what the untuned PID commands in transients."""
DIVERGENCE_PENALTY = 1e4
"""Reward of the step in which an arm's state blows up (the episode then
terminates); far below minus any ITSE of a stable episode in this benchmark."""
OBS_SIZE = 6 * params.NJOINTS + 1

_PROGRESS = ("state", "step_index", "integral", "_last_action", "metrics", "servo_law", "variation", "_stack")
"""What an episode in progress is, beyond what the constructor builds: kept by pickling and copying."""


@dataclass(frozen=True, kw_only=True)
class TrackingOptions:
    """How an agent drives the episodes: the environments' keyword arguments beyond `EpisodeOptions`.

    Attributes:
        action_mode: one of `ACTION_MODES` (see the module docstring).
        control_dt: time between actions, s, a multiple of the physics timestep.
        voltage_scale: volts per unit of a "voltage" or "residual" action.
        gains: the fixed PID gains (18,) of the "residual" mode (default k0).
        initial_noise: each joint starts offset uniformly within ±initial_noise, rad.
        randomize: domain randomization, {name: (low, high)} of the parameters drawn per
            reset (`puma_env.episodes.randomization`); None (default) draws nothing.
        observation: one of `OBSERVATIONS`, or None (default): "measured" where the servo law holds a
            measurement (`measures_arm`: the hardware preset), else "true". "measured" elsewhere is refused:
            the paper's PID has no sensor model, so there is nothing else to observe.
        history: how many of the last observations the environment returns, stacked oldest first (a policy's
            memory of the past K control steps); 1 (default) is the observation of the moment alone. At an
            episode's start every slot holds its first observation.
    """

    action_mode: str = "gains"
    control_dt: float = DEFAULT_CONTROL_DT
    voltage_scale: float = DEFAULT_VOLTAGE_SCALE
    gains: np.ndarray | None = None
    initial_noise: float = 0.0
    randomize: Mapping[str, tuple[float, float]] | None = None
    observation: str | None = None
    history: int = 1

    def __post_init__(self) -> None:
        check_history(self.history)
        check_real("control_dt", self.control_dt, "a positive multiple of the timestep, s")
        check_real("voltage_scale", self.voltage_scale, "a positive number of volts")
        check_real("initial_noise", self.initial_noise, "a non-negative angle in rad")
        if not isinstance(self.action_mode, str) or self.action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {', '.join(ACTION_MODES)}, got {self.action_mode!r}")
        if self.observation is not None and (not isinstance(self.observation, str)
                                             or self.observation not in OBSERVATIONS):
            raise ValueError(f"observation must be one of {', '.join(OBSERVATIONS)} or None, got "
                             f"{self.observation!r}")
        if not (np.isfinite(self.voltage_scale) and self.voltage_scale > 0):
            raise ValueError(f"voltage_scale must be a positive number of volts, got {self.voltage_scale!r}")
        if not (np.isfinite(self.initial_noise) and self.initial_noise >= 0):
            raise ValueError(f"initial_noise must be a non-negative angle in rad, got {self.initial_noise!r}")


def check_history(history: object) -> None:
    """Refuse a `TrackingOptions.history` that is not a positive integer, naming it."""
    if isinstance(history, bool) or not isinstance(history, int | np.integer) or history < 1:
        raise ValueError(f"history must be a positive integer (the observations stacked, 1: the current one "
                         f"alone), got {history!r}")


def measures_arm(options: EpisodeOptions) -> bool:
    """Whether the episode's servo law holds what it measured: the digital servo (`has_servo_effects`) with
    the derivative filter, whose state is the last decoded angle and the filtered velocity (as under the
    hardware preset). Without the filter the law keeps no measurement to observe."""
    return has_servo_effects(options) and options.derivative_filter is not None


def default_observation(options: EpisodeOptions) -> str:
    """The observation of `TrackingOptions.observation` None: "measured" where `measures_arm`, else "true"."""
    return "measured" if measures_arm(options) else "true"


def tracking_options(**options: Any) -> tuple[TrackingOptions, EpisodeOptions]:
    """Split the environments' keyword arguments into `TrackingOptions` and `EpisodeOptions`."""
    return split_options(options, TrackingOptions, EpisodeOptions)


class TrackingBatch:
    """N tracking episodes stepped together (see the module docstring).

    `options` are the fields of `TrackingOptions` and of `EpisodeOptions`.
    A batch pickles and copies the way Gymnasium's `EzPickle` does, by
    its constructor's arguments, rebuilding the MuJoCo objects on load; the
    episodes in progress (`_PROGRESS`) carry over, so a copy continues
    exactly as the original would.
    """

    def __init__(self, num: int, *, nthread: int | None = None, **options: Any):
        check_count("the number of environments (num_envs)", num)
        if nthread is not None:
            check_count("nthread", nthread)
        self._arguments = {"num": num, "nthread": nthread, **options}
        self.tracking, self.options = tracking_options(**options)
        o, t = self.options, self.tracking
        if o.controller != "pid":
            raise ValueError(f"the tracking environments act on the PID (controller 'pid'); controller "
                             f"{o.controller!r} runs in whole episodes (`puma_env.Episode`, `evaluate`)")
        self.num = int(num)
        self.action_mode = t.action_mode
        self.substeps = round(t.control_dt / o.timestep) if np.isfinite(t.control_dt) else 0
        if self.substeps < 1 or abs(self.substeps * o.timestep - t.control_dt) > 1e-12:
            raise ValueError(f"control_dt must be a positive multiple of the timestep {o.timestep} s, "
                             f"got {t.control_dt!r}")
        self.control_dt = self.substeps * o.timestep
        self.voltage_scale = float(t.voltage_scale)
        self.initial_noise = float(t.initial_noise)
        self.randomization = None if t.randomize is None else Randomization.of(t.randomize)
        self.observation = default_observation(o) if t.observation is None else t.observation
        self.history = int(t.history)
        if self.observation == "measured" and not measures_arm(o):
            raise ValueError(f"observation 'measured' needs the servo's measurement (the hardware preset, or a "
                             f"servo with derivative_filter set); preset {o.preset!r} with derivative_filter "
                             f"{o.derivative_filter!r} has none: use observation 'true'")
        if self.randomization is not None and self.randomization.changes_disturbance and o.disturbance in (None, False):
            raise ValueError("randomize: disturbance_scale and disturbance_phase need a disturbance (disturbance=True "
                             "or a callable)")
        # The servo runner and law compile with numba: imported with the first batch, not with the package.
        from puma_env.episodes.hardware import ServoEpisode
        from puma_env.episodes.servo import ServoLaw

        self.setup = EpisodeSetup(o, gains=t.gains)
        self.k0 = self.setup.untuned_gains
        self.box_below, self.box_above = box_factors(o.preset)
        self.servo = ServoEpisode(o, self.setup.reference, self.setup.torques, self.setup.feedforward)
        if self.servo.approach_steps:
            raise ValueError(f"the step-wise batch has no approach segment: approach_time must be 0, "
                             f"got {o.approach_time!r}")
        self.model = self.servo.model
        fixed = np.zeros(3 * params.NJOINTS) if t.action_mode == "voltage" else self.setup.gains
        law_gains = np.tile(fixed, (self.num, 1))
        self.servo_law = ServoLaw(self.servo.settings, law_gains[:, :6], law_gains[:, 6:12], law_gains[:, 12:])
        self._last_action = np.full((self.num, self.action_size), np.nan)
        # Until an arm's first reset draws its own, each randomized parameter sits at its range's low end.
        ranges = {} if self.randomization is None else self.randomization.ranges
        self.variation = {name: np.full(self.num, lo) for name, (lo, _) in ranges.items()}
        self.models = [copy.copy(self.model) for _ in range(self.num)]
        if self.randomization is not None and self.randomization.changes_model:
            self._apply_variation(np.arange(self.num))
        # More threads than arms would idle: at most one per arm.
        self.nthread = min(os.cpu_count() or 1 if nthread is None else int(nthread), self.num)
        self._datas = [mujoco.MjData(self.models[0]) for _ in range(self.nthread)]
        self._executor = ThreadPoolExecutor(self.nthread, "tracking") if self.nthread > 1 else None
        self.nstate = len(self._start_state())
        self.state = np.zeros((self.num, self.nstate))
        self.step_index = np.zeros(self.num, dtype=int)
        self.integral = np.zeros((self.num, params.NJOINTS))
        self.metrics = MetricsAccumulator(self.num, o.timestep, o.settle_time, o.max_speed)
        self._qpos, self._qvel = state_slices(self.model)
        self._stack = np.zeros((self.num, self.history, OBS_SIZE))
        """The last `history` observations of each arm, oldest first (`observations`)."""

    def __getstate__(self) -> dict[str, Any]:
        return {"arguments": self._arguments, **{name: getattr(self, name) for name in _PROGRESS}}

    def __setstate__(self, saved: dict[str, Any]) -> None:
        arguments = dict(saved["arguments"])
        self.__init__(arguments.pop("num"), **arguments)
        for name in _PROGRESS:
            setattr(self, name, saved[name])
        if self.randomization is not None and self.randomization.changes_model:
            self._apply_variation(np.arange(self.num))
        if self.action_mode == "gains":
            self._apply_gains(np.flatnonzero(np.isfinite(self._last_action).all(axis=1)))

    @property
    def action_size(self) -> int:
        return 3 * params.NJOINTS if self.action_mode == "gains" else params.NJOINTS

    @property
    def observation_size(self) -> int:
        """Entries of one observation as `observations` returns it: `OBS_SIZE` per stacked step."""
        return self.history * OBS_SIZE

    @property
    def nsteps(self) -> int:
        return self.setup.reference.nsteps

    def _start_state(self) -> np.ndarray:
        return self.servo.initial_state

    def initial_state(self, rng: np.random.Generator | None) -> np.ndarray:
        """A full physics state at the episode's start (plus noise on q drawn from rng, if any).

        At rest at `initial_q`, or with the servo's `start_on_path` at the path's first pose and velocity.
        """
        start = self._start_state()
        if self.initial_noise > 0 and rng is not None:
            q = start[self._qpos] + rng.uniform(-self.initial_noise, self.initial_noise, params.NJOINTS)
            state = start.copy()
            state[self._qpos] = np.clip(q, params.QMIN, params.QMAX)
            return state
        return start.copy()

    def restart(self, which: np.ndarray, rngs: Sequence[np.random.Generator | None]) -> None:
        """Restart the episodes `which` (bool mask (N,)), each from its own rng (one per True in `which`).

        Per arm: its initial state (`initial_state`), then its randomized parameters (if any), drawn in that order.
        """
        rows = np.flatnonzero(which)
        states = np.stack([self.initial_state(rng) for rng in rngs])
        if self.randomization is not None:
            for i, rng in zip(rows, rngs, strict=True):
                for name, value in self.randomization.draw(rng).items():
                    self.variation[name][i] = value
            if self.randomization.changes_model:
                self._apply_variation(rows)
        self.reset(which, states)

    def _apply_variation(self, rows: np.ndarray) -> None:
        """Rebuild the models of the arms `rows` with their drawn model parameters (`variation`)."""
        from puma_env.episodes.native import check_step_memory

        o = self.options
        for i in rows:
            overrides = {name: self.variation[name][i] for name in MODEL_PARAMETERS if name in self.variation}
            self.models[i] = load_model(o, inputs="voltage", payload_body="payload" in self.variation, **overrides)
            check_step_memory(self.models[i])

    def _disturbance(self, idx: np.ndarray, steps: np.ndarray) -> np.ndarray:
        """Disturbance torques (*steps.shape, 6), N·m, of the arms idx at the samples steps (first axis: arms)."""
        if self.randomization is None or not self.randomization.changes_disturbance:
            return self.setup.torques[steps]
        o = self.options
        shape = (idx.size,) + (1,) * (steps.ndim - 1)
        phase = self.variation.get("disturbance_phase", np.zeros(self.num))[idx].reshape(shape)
        t = self.setup.reference.t[steps] + phase
        torques = joint_torques(o.disturbance, t.ravel(), o.disturbance_joints).reshape(*steps.shape, params.NJOINTS)
        return torques * self.variation.get("disturbance_scale", np.ones(self.num))[idx].reshape(shape)[..., None]

    def reset(self, which: np.ndarray, states: np.ndarray) -> None:
        """Restart the episodes `which` (bool mask (N,)) from `states` (k, nstate)."""
        self.state[which] = states
        self.step_index[which] = 0
        self.integral[which] = 0.0
        self.metrics.restart(which)
        self.metrics.last_tool[which] = tool_position(states[:, self._qpos])
        self.servo_law.start(states[:, self._qpos], states[:, self._qvel], rows=which)
        self._stack[which] = self._observe(which)[:, None]

    def check_actions(self, actions: np.ndarray) -> np.ndarray:
        a = real_array("actions", actions)
        if a.shape != (self.num, self.action_size):
            raise ValueError(f"actions must have shape {(self.num, self.action_size)} for action_mode "
                             f"{self.action_mode!r}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"actions must be finite, got {a[~np.isfinite(a)][0]}")
        return np.clip(a, -1.0, 1.0)

    def gains_of(self, actions: np.ndarray) -> np.ndarray:
        """The PID gains a "gains" action stands for: k0·above^a where a >= 0, k0·below^a where a < 0."""
        a = np.clip(actions, -1.0, 1.0)
        return self.k0 * np.where(a >= 0.0, self.box_above ** a, self.box_below ** a)

    def _apply_gains(self, rows: np.ndarray) -> None:
        """Set the PIDs of the arms `rows` to the gains their last "gains" action stands for."""
        if rows.size:
            g = self.gains_of(self._last_action[rows])
            self.servo_law.kp[rows], self.servo_law.ki[rows], self.servo_law.kd[rows] = g[:, :6], g[:, 6:12], g[:, 12:]

    def step(self, actions: np.ndarray, active: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance the `active` episodes one control step.

        Returns (reward, diverged now, finished) per episode (zeros for inactive ones).
        """
        a = self.check_actions(actions)
        idx = np.flatnonzero(active)
        reward = np.zeros(self.num)
        if idx.size == 0:
            return reward, np.zeros(self.num, bool), np.zeros(self.num, bool)
        o = self.options
        start = self.step_index[idx]
        length = np.minimum(self.substeps, self.nsteps - start)
        n = int(length.max())
        if self.action_mode == "gains":
            changed = idx[np.any(a[idx] != self._last_action[idx], axis=1)]
            self._last_action[changed] = a[changed]
            self._apply_gains(changed)
        states = self._servo_steps(idx, a, start, n)
        before = self.metrics.itse[idx].sum(axis=1)
        ref = self.setup.reference
        # Episodes that are at the same sample share the reference slice (and the chunk length).
        for k0 in (start[:1] if np.all(start == start[0]) else np.unique(start)):
            group = start == k0
            g = idx[group]
            m = int(length[group][0])
            k0 = int(k0)
            chunk = states[group, :m]
            self.metrics.add(chunk[..., 0], chunk[..., self._qpos], chunk[..., self._qvel], ref.t[k0 + 1: k0 + m + 1],
                             ref.q[k0 + 1: k0 + m + 1], ref.position[k0 + 1: k0 + m + 1], rows=g)
            q_prev = np.concatenate([self.state[g][:, None, self._qpos], chunk[:, : m - 1, self._qpos]], axis=1)
            self.integral[g] += o.timestep * (ref.q[k0: k0 + m][None] - q_prev).sum(axis=1)
            self.state[g] = chunk[:, m - 1]
        self.step_index[idx] += length
        self._stack[idx, :-1] = self._stack[idx, 1:]
        self._stack[idx, -1] = self._observe(active)
        after = self.metrics.itse[idx].sum(axis=1)
        diverged = self.metrics.diverged[idx]
        reward[idx] = np.where(diverged, -DIVERGENCE_PENALTY, -(after - before))
        now_diverged = np.zeros(self.num, bool)
        now_diverged[idx] = diverged
        finished = np.zeros(self.num, bool)
        finished[idx] = self.step_index[idx] >= self.nsteps
        return reward, now_diverged, finished

    def _servo_steps(self, idx: np.ndarray, a: np.ndarray, start: np.ndarray, n: int) -> np.ndarray:
        """States (k, n, nstate) of n samples of the servo law; past an episode's end its last row repeats.

        One compiled call (`puma_env.episodes.native.servo_steps`) per group of arms (`nthread` groups, each on
        its own thread and `MjData`) steps them, each on its own model, with their per-step rows (n, k, 6): the
        reference, the disturbance, and the feedforward plus the residual action, which holds over the control
        step. Every operation is per arm, so the groups do not change the result.
        """
        from puma_env.episodes.native import servo_steps

        servo = self.servo
        steps = np.minimum(start[None] + np.arange(n)[:, None], self.nsteps - 1)
        residual = 0.0 if self.action_mode == "gains" else a[idx] * self.voltage_scale
        extra = servo.feedforward[steps] + residual
        if self.randomization is not None and self.randomization.changes_disturbance:
            d = self._disturbance(idx, steps.T).transpose(1, 0, 2)
            zero = np.zeros_like(d)
            entry = self.options.disturbance_entry
            voltage = d if entry == "armature_voltage" else zero
            torque = {"joint": d, "motor_shaft": params.GEAR * d}.get(entry, zero)
        else:
            voltage, torque = servo.disturbance_voltage[steps], servo.joint_torque[steps]
        states = np.empty((idx.size, n, self.nstate))
        rows = (servo.q_ref[steps], servo.qd_ref[steps], torque, voltage, extra, servo.known[steps])
        groups = np.array_split(np.arange(idx.size), min(self.nthread, idx.size))

        def step_group(g: int) -> None:
            part, arms = groups[g], idx[groups[g]]
            law = self.servo_law.select(arms)
            state = self.state[arms]
            # The disturbance voltage is added to the law's output in every entry (zero where it enters elsewhere).
            servo_steps([self.models[i] for i in arms], self._datas[g], law, state,
                        np.empty((part.size, 2 * params.NJOINTS)), 0, n, out := np.empty((part.size, n, self.nstate)),
                        (*(r[:, part] for r in rows[:4]), True, *(r[:, part] for r in rows[4:])),
                        self.options.integrator)
            states[part] = out
            self.servo_law.store(arms, law)

        if len(groups) == 1:
            step_group(0)
        else:
            list(self._executor.map(step_group, range(len(groups))))
        return states

    def observations(self) -> np.ndarray:
        """(N, `observation_size`): the last `history` observations of each arm (`_observe`), oldest first.

        Each is taken when its step ends (or its episode starts), so a stacked window is what the arm saw at
        those moments; with history 1 it is the observation of the moment.
        """
        return self._stack.reshape(self.num, self.observation_size).copy()

    def _observe(self, which: np.ndarray) -> np.ndarray:
        """(k, 37) of the arms `which` (bool mask (N,)) now: q, q̇, q_ref, q̇_ref, e = q_ref - q, ∫e dt
        (rad, rad/s, rad·s), then t/duration.

        q_ref and q̇_ref are the reference at the current sample k. With `observation` "true", q and q̇
        are the state at k and ∫e the rectangle rule of the true error over samples 0..k-1. With
        "measured", all three are the servo law's state, read, not recomputed: q the angle it decoded from
        the encoder counts at its last sample k-1 (at a reset, the reading of the start), q̇ its filtered
        difference, ∫e its integrator (with its anti-windup and clamp).
        """
        k = np.minimum(self.step_index[which], self.nsteps)
        if self.observation == "measured":
            law = self.servo_law
            q, qd, integral = law.last_measurement[which], law.velocity[which], law.integral[which]
        else:
            q, qd, integral = self.state[which][:, self._qpos], self.state[which][:, self._qvel], self.integral[which]
        q_ref, qd_ref = self.setup.reference.q[k], self.setup.reference.qd[k]
        phase = (k / self.nsteps)[:, None]
        return np.concatenate([q, qd, q_ref, qd_ref, q_ref - q, integral, phase], axis=1)

    def infos(self) -> dict[str, np.ndarray]:
        """Running scores and positions of every episode: arrays with leading dimension N."""
        m = self.metrics
        k = np.minimum(self.step_index, self.nsteps)
        return {
            "itse": m.itse.sum(axis=1),
            "isex": m.isex.copy(),
            "isey": m.isey.copy(),
            "time": k * self.options.timestep,
            "tool_position": m.last_tool.copy(),
            "reference_position": self.setup.reference.position[k],
            "diverged": m.diverged.copy(),
            **{name: values.copy() for name, values in self.variation.items()},
        }

    def close(self) -> None:
        self.servo.close()
        if self._executor is not None:
            self._executor.shutdown()
