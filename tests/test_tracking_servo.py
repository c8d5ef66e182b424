"""The step-wise batch's digital servo: one compiled call per control step equals a physics step at a time.

`TrackingBatch._servo_steps` steps the n physics steps of a control step in
one compiled call (`puma_env.episodes.native.servo_steps`). The reference
here is the loop it replaced: per physics step, one `ServoLaw.command` for
all arms and one `mujoco.rollout` step of every arm on its own model. Both
must give the same states bit for bit, in every action mode, with and
without the feedforward, with randomized models and disturbances, and with
arms at different samples whose episodes end inside the control step. Both
step each sample with MuJoCo's Euler integrator, which rollout steps; the
default stepping (RK4-forward) is held to the plain-Python loop elsewhere
(tests/test_engine.py, and the environments' ITSE against the engine's).
"""

import mujoco
import numpy as np
import pytest
from mujoco import rollout

from puma_env.episodes.setup import CONTROL_SPEC
from puma_env.episodes.tracking import TrackingBatch
from puma_env.model import params

ARMS = 4
SHORT = {"preset": "hardware", "duration": 0.055, "disturbance": True, "ms_bound": None, "integrator": "Euler"}
"""55 physics steps: the sixth control step of an episode is cut to 5."""
RANGES = {"payload": (0.5, 2.5), "mass_scale": (0.8, 1.2), "friction_scale": (0.5, 1.5),
          "disturbance_scale": (0.5, 1.5), "disturbance_phase": (0.0, 2.0)}


def step_by_step(batch, idx, a, start, n):
    """States (k, n, nstate): per physics step, the law for all arms, then one rollout step of each arm."""
    servo = batch.servo
    law = batch.servo_law.select(idx)
    residual = 0.0 if batch.action_mode == "gains" else a[idx] * batch.voltage_scale
    states = np.empty((idx.size, n, batch.nstate))
    state = batch.state[idx]
    after = np.empty((idx.size, 1, batch.nstate))
    ctrl = np.empty((idx.size, 1, 2 * params.NJOINTS))
    entry = batch.options.disturbance_entry
    with rollout.Rollout(nthread=0) as pool:
        for j in range(n):
            steps = np.minimum(start + j, batch.nsteps - 1)
            qpos, qvel = state[:, 1: 1 + params.NJOINTS], state[:, 1 + params.NJOINTS: 1 + 2 * params.NJOINTS]
            ctrl[:, 0, :6] = law.command(qpos, qvel, servo.q_ref[steps], servo.qd_ref[steps],
                                         servo.feedforward[steps] + residual)
            d = batch._disturbance(idx, steps)
            ctrl[:, 0, :6] += d if entry == "armature_voltage" else 0.0
            ctrl[:, 0, 6:] = {"joint": d, "motor_shaft": params.GEAR * d}.get(entry, 0.0)
            pool.rollout([batch.models[i] for i in idx], [mujoco.MjData(batch.models[idx[0]])], state, ctrl,
                         control_spec=CONTROL_SPEC, nstep=1, state=after)
            state = after[:, 0].copy()
            states[:, j] = state
    batch.servo_law.store(idx, law)
    return states


def _trace(batch, actions):
    """Every arm's state after each control step; arm 0 restarts after the second, so the arms part ways."""
    rngs = [np.random.default_rng(i) for i in range(ARMS)]
    batch.restart(np.ones(ARMS, bool), rngs)
    trace = []
    for t, a in enumerate(actions):
        if t == 2:
            batch.restart(np.arange(ARMS) == 0, [np.random.default_rng(10)])
        active = batch.step_index < batch.nsteps
        reward, _, _ = batch.step(a, active)
        trace.append(np.concatenate([batch.state.ravel(), reward, batch.integral.ravel()]))
    return np.array(trace)


@pytest.mark.parametrize(("action_mode", "options"), [
    ("residual", {}),
    ("residual", {"feedforward": "inverse_dynamics"}),
    ("gains", {"feedforward": "inverse_dynamics"}),
    ("voltage", {}),
    ("voltage", {"feedforward": "inverse_dynamics", "disturbance_entry": "armature_voltage"}),
    ("residual", {"randomize": RANGES, "initial_noise": 0.01}),
    ("gains", {"randomize": {"mass_scale": (0.8, 1.2)}, "disturbance_entry": "motor_shaft"}),
])
def test_one_compiled_call_per_control_step_equals_the_physics_step_loop(monkeypatch, action_mode, options):
    size = 18 if action_mode == "gains" else 6
    actions = np.random.default_rng(1).uniform(-1, 1, (8, ARMS, size))
    compiled = TrackingBatch(ARMS, action_mode=action_mode, **SHORT, **options)
    assert compiled.servo is not None
    reference = TrackingBatch(ARMS, action_mode=action_mode, **SHORT, **options)
    monkeypatch.setattr(reference, "_servo_steps", lambda *args: step_by_step(reference, *args))
    ours, theirs = _trace(compiled, actions), _trace(reference, actions)
    assert np.all(np.isfinite(theirs))
    assert ours.tobytes() == theirs.tobytes()
