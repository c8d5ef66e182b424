"""Episodes whose controller runs outside the model: the digital servo, for many gain sets at once.

Delay, quantization and a filtered derivative of the measured angle cannot be
put into MuJoCo's on-board controller, so these episodes drive the
voltage-input model (`load_model(inputs="voltage")`) one 1 ms physics step
at a time: the servo law (`puma_env.episodes.servo`) for all arms, then one
`mj_step` per arm, in one compiled loop (`puma_env.episodes.native`). The
arms are split into `nthread` contiguous groups, each stepped by its own
thread (the compiled loop releases the GIL, so the groups run in parallel).
Every operation is per arm, so an arm's trajectory is the same whichever
group it is in: results are bit-identical at any thread count.

Beyond the servo itself these episodes add:

* `start_on_path`: the arm starts at the reference's first pose and velocity
  instead of at rest at `initial_q`, so there is no opening step;
* `approach_time`: an unscored segment before the path in which the
  reference holds the path's first pose (the arm starts there at rest), so
  the integrator has taken up gravity before scoring starts; the disturbance
  is held at D(0) over it;
* `disturbance_entry` (`puma_env.episodes.presets.DISTURBANCE_ENTRIES`);
* `ms_bound`: gain sets whose linear loop (`puma_env.episodes.robustness`)
  has Ms above the bound on some joint are not simulated: they score inf and
  are flagged `violated`.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from puma_env.episodes.feedforward import feedforward_voltage, reference_acceleration
from puma_env.episodes.metrics import EpisodeResult, MetricsAccumulator
from puma_env.episodes.native import check_step_memory, servo_steps
from puma_env.episodes.observer import nominal_voltage, observer_filter, oracle_voltage, parse_observer
from puma_env.episodes.pid import check_gains
from puma_env.episodes.presets import DISTURBANCE_ENTRIES
from puma_env.episodes.servo import ServoLaw, ServoSettings
from puma_env.episodes.setup import STATE_SPEC, state_slices
from puma_env.episodes.trajectories import MAX_STEPS, JointReference
from puma_env.model import params
from puma_env.model.load import load_model

if TYPE_CHECKING:
    from puma_env.episodes.setup import EpisodeOptions

SCORE_CHUNK = 1000
"""Samples scored at a time: bounds memory at n x 1000 states."""


def servo_settings(options: EpisodeOptions) -> ServoSettings:
    o = options
    spec = parse_observer(o.observer, o.preset)
    observer = observer_filter(spec.bandwidth, o.timestep) if spec is not None and spec.kind == "dob" else None
    return ServoSettings(timestep=o.timestep, delay=bool(o.control_delay), quantization=bool(o.encoder_quantization),
                         derivative_filter=o.derivative_filter, voltage_limit=o.voltage_limit,
                         current_limit=o.current_limit, integral_limit=o.integral_limit,
                         anti_windup=bool(o.anti_windup), observer=observer)


class ServoEpisode:
    """One episode definition run through the digital servo (see the module docstring)."""

    def __init__(self, options: EpisodeOptions, reference: JointReference, torques: np.ndarray,
                 feedforward: np.ndarray | None = None):
        o = options
        self.options = o
        self.settings = servo_settings(o)
        self.reference = reference
        if o.disturbance_entry not in DISTURBANCE_ENTRIES:
            raise ValueError(f"disturbance_entry must be one of {', '.join(DISTURBANCE_ENTRIES)}, "
                             f"got {o.disturbance_entry!r}")
        if o.ms_bound is not None and not (np.isfinite(o.ms_bound) and o.ms_bound > 1):
            raise ValueError(f"ms_bound must be None or a number above 1, got {o.ms_bound!r}")
        steps = o.approach_time / o.timestep if np.isfinite(o.approach_time) else -1.0
        if steps < 0 or steps > MAX_STEPS or abs(steps - round(steps)) > 1e-9:
            raise ValueError(f"approach_time must be a non-negative multiple of the timestep {o.timestep} s, "
                             f"at most {MAX_STEPS:.0e} of them, got {o.approach_time!r}")
        self.approach_steps = na = round(steps)
        self.q_ref = np.concatenate([np.tile(reference.q[0], (na, 1)), reference.q[:-1]])
        self.qd_ref = np.concatenate([np.zeros((na, params.NJOINTS)), reference.qd[:-1]])
        held = np.concatenate([np.tile(torques[0], (na, 1)), torques]) if len(torques) else torques
        zero = np.zeros_like(held)
        self.joint_torque = {"joint": held, "motor_shaft": params.GEAR * held}.get(o.disturbance_entry, zero)
        self.disturbance_voltage = held if o.disturbance_entry == "armature_voltage" else zero
        self.feedforward, self.known = self._feedforward_rows(feedforward)
        self.model = load_model(o, inputs="voltage")
        check_step_memory(self.model)
        if o.start_on_path:
            q0 = reference.q[0]
            qd0 = reference.qd[0] if na == 0 else np.zeros(params.NJOINTS)
        else:
            q0 = o.initial_q
            qd0 = np.zeros(params.NJOINTS)
        data = mujoco.MjData(self.model)
        data.qpos[:], data.qvel[:] = q0, qd0
        self.initial_state = np.empty(mujoco.mj_stateSize(self.model, STATE_SPEC))
        mujoco.mj_getState(self.model, data, self.initial_state, STATE_SPEC)
        # Where the joint angles and velocities sit in a state vector.
        self.qpos, self.qvel = state_slices(self.model)
        self._executor: ThreadPoolExecutor | None = None
        self._executor_threads = 0

    @property
    def nsteps(self) -> int:
        return self.reference.nsteps

    def _feedforward_rows(self, feedforward: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """The voltages (steps, 6) the servo law adds to its output at each sample, V, and the part of them the
        disturbance observer leaves alone (`puma_env.episodes.observer`).

        The feedforward's; over the approach segment, the nominal voltage that holds the path's first pose at
        rest. With the oracle, plus the voltage that cancels the true disturbance. The observer leaves alone
        what the feedforward compensates beyond the nominal joint plants (the feedforward minus Pn⁻¹ of the
        reference). The law's output goes through the same delay and limits as the PID's; with the one-sample
        delay, sample k adds the voltage of sample k + 1 (the path and the oracle's disturbance are known), so
        that it reaches the motor on time.
        """
        o, na = self.options, self.approach_steps
        rows = np.zeros((na + self.nsteps, params.NJOINTS))
        known = np.zeros_like(rows)
        if feedforward is not None:
            rows[na:] = feedforward
            if na:
                rows[:na] = feedforward_voltage(o, self.reference.q[:1], np.zeros((1, params.NJOINTS)), o.timestep)
            if self.settings.observer is not None:
                qd = np.concatenate([np.zeros((na, params.NJOINTS)), self.reference.qd])
                known = rows - nominal_voltage(reference_acceleration(qd, o.timestep), qd, o.timestep)[:-1]
        spec = parse_observer(o.observer, o.preset)
        if spec is not None and spec.kind == "oracle":
            rows = rows + oracle_voltage(self.joint_torque, self.disturbance_voltage, o.timestep)
        if self.settings.delay:
            rows, known = (np.concatenate([a[1:], a[-1:]]) for a in (rows, known))
        return rows, known

    def close(self) -> None:
        """Stop the stepping threads (idempotent)."""
        if self._executor is not None:
            self._executor.shutdown()
        self._executor, self._executor_threads = None, 0

    def _map(self, groups: int) -> Callable:
        """`map` over the groups: in this thread for one group, else on the episode's one pool of `groups`
        threads, made once per thread count (a pool of another count is closed first)."""
        if groups == 1:
            return lambda function, items: list(map(function, items))
        if self._executor_threads != groups:
            self.close()
            self._executor = ThreadPoolExecutor(max_workers=groups, thread_name_prefix="servo-episode")
            self._executor_threads = groups
        return lambda function, items: list(self._executor.map(function, items))

    def check(self, gains: np.ndarray) -> np.ndarray:
        """The controller's gain sets (n, 18), validated (a runner of another controller overrides this)."""
        return check_gains(gains)

    def group(self, gains: np.ndarray, states: np.ndarray) -> _Group:
        """The arms of `states` (k, nstate) under gain sets `gains` (k, 18), stepped together on one thread."""
        return _Group(self, gains, states)

    def violations(self, gains: np.ndarray) -> np.ndarray:
        """(n,) how far each gain set's loops, on the scenario's arm, are from the Ms bound: > 0 where it breaks
        it (0 without a bound)."""
        g = check_gains(gains)
        if self.options.ms_bound is None:
            return np.zeros(len(g))
        from puma_env.episodes.robustness import bound_violation, loop_plant  # scipy.linalg: only with a bound

        s, o = self.settings, self.options
        return bound_violation(g, o.ms_bound, s.timestep, s.delay, s.derivative_filter,
                               loop_plant(o.payload, o.mass_scale, o.friction_scale), s.observer)

    def run(self, gains: np.ndarray, nthread: int, residuals: bool = False) -> EpisodeResult:
        """Score every gain set; those breaking the Ms bound are flagged and not simulated.

        With `residuals`, also every sample's weighted errors (`EpisodeResult.residuals`)."""
        g = self.check(gains)
        o = self.options
        metrics = MetricsAccumulator(len(g), o.timestep, o.settle_time, o.max_speed, self.nsteps if residuals else 0)
        metrics.violation[:] = self.violations(g)
        metrics.violated[:] = metrics.violation > 0
        live = np.flatnonzero(~metrics.violated)
        if len(live):
            scored = self.simulate(g[live], nthread, residuals=residuals)[0]
            for name in ("itse", "ise", "isex", "isey", "isex_settled", "isey_settled", "max_joint", "max_cart",
                         "diverged") + (("residuals",) if residuals else ()):
                getattr(metrics, name)[live] = getattr(scored, name)
        metrics.nsteps = self.nsteps
        return metrics.result()

    def simulate(self, gains: np.ndarray, nthread: int = 1, keep: bool = False,
                 residuals: bool = False) -> tuple[MetricsAccumulator, np.ndarray | None]:
        """Simulate gain sets (k, 18); the scores (with `residuals`, the weighted errors too) and, with `keep`,
        the joints (k, nsteps + 1, 6).

        The arms are stepped in `nthread` groups, each on its own thread, and
        scored together here every `SCORE_CHUNK` samples, so that the scores'
        sums see the same arrays whatever the number of groups.
        """
        o = self.options
        k = len(gains)
        states = np.tile(self.initial_state, (k, 1))
        groups = [self.group(gains[rows], states[rows]) for rows in np.array_split(np.arange(k), min(nthread, k))]
        run = self._map(len(groups))
        metrics = MetricsAccumulator(k, o.timestep, o.settle_time, o.max_speed, self.nsteps if residuals else 0)
        kept = np.empty((k, self.nsteps + 1, params.NJOINTS)) if keep else None
        if keep:
            kept[:, 0] = states[:, self.qpos]
        na = self.approach_steps
        run(lambda group: group.advance(0, na, None), groups)
        ref = self.reference
        bounds = np.cumsum([0] + [len(group.state) for group in groups])
        for first in range(1, self.nsteps + 1, SCORE_CHUNK):
            last = min(first + SCORE_CHUNK, self.nsteps + 1)
            chunk = np.empty((k, last - first, len(self.initial_state)))
            jobs = [(group, na + first - 1, na + last - 1, chunk[bounds[i]: bounds[i + 1]])
                    for i, group in enumerate(groups)]
            run(lambda job: job[0].advance(*job[1:]), jobs)
            metrics.add(chunk[..., 0], chunk[..., self.qpos], chunk[..., self.qvel], ref.t[first:last],
                        ref.q[first:last], ref.position[first:last])
            if keep:
                kept[:, first:last] = chunk[..., self.qpos]
        return metrics, kept


    def trace(self, gains: np.ndarray, voltages: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """One gain set (1, 18) from the start, approach included: the full physics states (steps + 1, nstate)
        and, with `voltages`, the armature voltages (steps, 6), V, held over each step.

        The states are those of `simulate` (the same group, the same steps). The voltages come from the
        servo law run again on them, sample by sample: the same compiled law on the same inputs, so the
        same voltages the loop applied, without a trace in the loop itself.
        """
        steps = self.approach_steps + self.nsteps
        states = np.empty((1, steps + 1, len(self.initial_state)))
        states[0, 0] = self.initial_state
        self.group(gains, states[:, 0].copy()).advance(0, steps, states[:, 1:])
        states = states[0]
        if not voltages:
            return states, None
        law = ServoLaw(self.settings, gains[:, :6], gains[:, 6:12], gains[:, 12:])
        law.start(states[:1, self.qpos], states[:1, self.qvel])
        voltage = np.empty((steps, params.NJOINTS))
        for k in range(steps):
            law.command(states[k: k + 1, self.qpos], states[k: k + 1, self.qvel], self.q_ref[k], self.qd_ref[k],
                        self.feedforward[k: k + 1], out=voltage[k: k + 1], known=self.known[k: k + 1])
        return states, voltage + self.disturbance_voltage[:steps]


class _Group:
    """Arms stepped together on one thread: their servo law, state and `MjData` (see `native`)."""

    def __init__(self, episode: ServoEpisode, gains: np.ndarray, states: np.ndarray):
        self.episode = e = episode
        self.law = ServoLaw(e.settings, gains[:, :6], gains[:, 6:12], gains[:, 12:])
        self.state = np.ascontiguousarray(states)
        self.law.start(self.state[:, e.qpos], self.state[:, e.qvel])
        self.controls = np.empty((len(gains), 2 * params.NJOINTS))
        self.data = mujoco.MjData(e.model)

    def advance(self, start: int, stop: int, out: np.ndarray | None) -> None:
        """Steps start..stop-1 of the controls; the state after each into out (n, stop - start, nstate)."""
        e = self.episode
        servo_steps(e.model, self.data, self.law, self.state, self.controls, start, stop, out,
                    (e.q_ref, e.qd_ref, e.joint_torque, e.disturbance_voltage,
                     e.options.disturbance_entry == "armature_voltage", e.feedforward, e.known),
                    e.options.integrator)
