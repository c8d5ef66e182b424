"""What the tracking environments observe: the servo's measurement under the hardware preset, the true state else.

The references here are written apart from the servo's code: the encoder grid from the counts per degree and the
wrist coupling as the hardware docs give them, the derivative filter as its difference equation, the integral as
its rectangle rule.
"""

import importlib.util
import json
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from puma_env.episodes.presets import DERIVATIVE_FILTER_TIME
from puma_env.episodes.servo import COUNTS_PER_DEGREE, WRIST_COUPLING
from puma_env.episodes.tracking import TrackingBatch

HARDWARE = {"preset": "hardware", "trajectory": "butterfly", "disturbance": True, "action_mode": "residual",
            "duration": 0.05}
H = 1e-3
"""The physics and servo sample, s."""
POLICY = Path(__file__).resolve().parents[1] / "docs" / "results" / "rl" / "policies" / "hardware-ppo-residual"
needs_sb3 = pytest.mark.skipif(importlib.util.find_spec("stable_baselines3") is None,
                               reason="the 'rl' extra is not installed")


def _encoder(q: np.ndarray) -> np.ndarray:
    """The angles a controller decodes from the encoders at true angles q (..., 6): encoder 6 counts q6 + κ·q5."""
    per_radian = COUNTS_PER_DEGREE * 180.0 / np.pi
    seen = q.copy()
    seen[..., 5] = q[..., 5] + WRIST_COUPLING * q[..., 4]
    decoded = np.round(seen * per_radian) / per_radian
    decoded[..., 5] -= WRIST_COUPLING * decoded[..., 4]
    return decoded


def _batch(**options) -> TrackingBatch:
    batch = TrackingBatch(2, nthread=1, **{**HARDWARE, **options})
    batch.restart(np.ones(2, bool), [np.random.default_rng(1), np.random.default_rng(2)])
    return batch


def _step(batch: TrackingBatch) -> np.ndarray:
    batch.step(np.full((2, 6), 0.3), np.ones(2, bool))
    return batch.observations()


def test_defaults_per_preset_and_bad_choices():
    assert TrackingBatch(1, preset="hardware", duration=0.05).observation == "measured"
    assert TrackingBatch(1, duration=0.05).observation == "true"
    assert TrackingBatch(1, preset="hardware", duration=0.05, observation="true").observation == "true"
    with pytest.raises(ValueError, match=r"observation 'measured' needs the servo's measurement.*preset 'paper'"):
        TrackingBatch(1, duration=0.05, observation="measured")
    with pytest.raises(ValueError, match="observation must be one of measured, true or None, got 'encoder'"):
        TrackingBatch(1, duration=0.05, observation="encoder")


def test_every_environment_takes_the_option():
    env = gym.make("Puma560Track-v0", observation="true", **HARDWARE)
    assert env.unwrapped.batch.observation == "true"
    vector = gym.make_vec("Puma560Track-v0", num_envs=2, vectorization_mode="vector_entry_point",
                          observation="true", **HARDWARE)
    assert vector.unwrapped.batch.observation == "true"
    if importlib.util.find_spec("stable_baselines3") is not None:
        from puma_env.envs.sb3 import Puma560SB3VecEnv

        assert Puma560SB3VecEnv(2, observation="true", **HARDWARE).batch.observation == "true"


def test_measured_q_is_the_encoder_reading_of_the_previous_sample():
    """With a 1 ms control step, each observation holds the decoded encoder angle of the state one sample back."""
    batch = _batch(control_dt=H)
    per_radian = COUNTS_PER_DEGREE * 180.0 / np.pi
    wrist_off_own_grid = False
    for _ in range(20):
        before = batch.state[:, batch._qpos].copy()
        q = _step(batch)[:, :6]
        np.testing.assert_array_equal(q, _encoder(before))
        counts = np.concatenate([q[:, :5] * per_radian[:5],
                                 ((q[:, 5] + WRIST_COUPLING * q[:, 4]) * per_radian[5])[:, None]], axis=1)
        np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-6)
        own = q[:, 5] * per_radian[5]
        wrist_off_own_grid |= bool(np.any(np.abs(own - np.round(own)) > 1e-3))
        assert not np.array_equal(q, batch.state[:, batch._qpos]), "not the true angle of this sample"
    assert wrist_off_own_grid, "joint 6's reading is on encoder 6's grid only through joint 5's coupling"


def test_measured_q_after_a_10ms_step_is_the_reading_of_its_last_sample():
    fine, coarse = _batch(control_dt=H), _batch()
    states = []
    for _ in range(10):
        _step(fine)
        states.append(fine.state[:, fine._qpos].copy())
    q = _step(coarse)[:, :6]
    np.testing.assert_array_equal(coarse.state[:, coarse._qpos], states[9])
    np.testing.assert_array_equal(q, _encoder(states[8]))


def test_measured_velocity_and_integral_follow_the_servo_samples():
    """q̇ is the filtered difference of the readings, v_k = (T_f·v_{k-1} + y_k - y_{k-1})/(T_f + h), started at the
    path's velocity; ∫e the servo's integrator: h·Σ(q_ref - y) while nothing saturates, and its state always."""
    batch = _batch(control_dt=H)
    ref = batch.setup.reference
    tf = DERIVATIVE_FILTER_TIME
    previous = _encoder(batch.state[:, batch._qpos])
    velocity = batch.state[:, batch._qvel].copy()
    integral = np.zeros((2, 6))
    obs = batch.observations()
    np.testing.assert_array_equal(obs[:, :6], previous)
    np.testing.assert_array_equal(obs[:, 30:36], 0.0)
    for k in range(30):
        y = _encoder(batch.state[:, batch._qpos])
        velocity = (tf * velocity + y - previous) / (tf + H)
        integral += H * (ref.q[k] - y)
        previous = y
        obs = _step(batch)
        np.testing.assert_allclose(obs[:, 6:12], velocity, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(obs[:, 30:36], integral, rtol=1e-9, atol=1e-15)
        np.testing.assert_array_equal(obs[:, 6:12], batch.servo_law.velocity)
        np.testing.assert_array_equal(obs[:, 30:36], batch.servo_law.integral)
        np.testing.assert_array_equal(obs[:, 12:18], np.tile(ref.q[k + 1], (2, 1)))
        np.testing.assert_array_equal(obs[:, 24:30], ref.q[k + 1] - obs[:, :6])
        assert not np.allclose(obs[:, 6:12], batch.state[:, batch._qvel], rtol=0, atol=1e-9)


@pytest.mark.parametrize("options", [{"preset": "paper", "action_mode": "gains", "trajectory": "circle"},
                                     {"observation": "true"}], ids=["paper-default", "hardware-true"])
def test_true_observations_are_the_state_and_the_rectangle_rule(options):
    """"true" is the observation as it has always been: the state, the reference and h·Σ(q_ref - q)."""
    batch = _batch(control_dt=H, **options)
    size = batch.action_size
    ref = batch.setup.reference
    integral = np.zeros((2, 6))
    for k in range(15):
        integral += H * (ref.q[k] - batch.state[:, batch._qpos])
        batch.step(np.full((2, size), 0.3), np.ones(2, bool))
        obs = batch.observations()
        q, qd = batch.state[:, batch._qpos], batch.state[:, batch._qvel]
        np.testing.assert_array_equal(obs[:, :6], q)
        np.testing.assert_array_equal(obs[:, 6:12], qd)
        np.testing.assert_array_equal(obs[:, 12:18], np.tile(ref.q[k + 1], (2, 1)))
        np.testing.assert_array_equal(obs[:, 18:24], np.tile(ref.qd[k + 1], (2, 1)))
        np.testing.assert_array_equal(obs[:, 24:30], ref.q[k + 1] - q)
        np.testing.assert_allclose(obs[:, 30:36], integral, rtol=1e-12, atol=1e-18)
        np.testing.assert_array_equal(obs[:, 36], (k + 1) / batch.nsteps)
    if "observation" not in options:
        explicit = _batch(control_dt=H, observation="true", **options)
        for _ in range(15):
            explicit.step(np.full((2, size), 0.3), np.ones(2, bool))
        np.testing.assert_array_equal(explicit.observations(), batch.observations())


@needs_sb3
def test_the_committed_hardware_policy_sees_measurements_and_one_saved_before_the_option_sees_the_state(tmp_path):
    from puma_env.envs.saved_policy import load_policy

    assert json.loads((POLICY / "policy.json").read_text())["env_options"]["observation"] == "measured"
    assert load_policy(POLICY).env_options["observation"] == "measured"
    older = tmp_path / "older"
    shutil.copytree(POLICY, older)
    settings = json.loads((older / "policy.json").read_text())
    del settings["env_options"]["observation"]
    (older / "policy.json").write_text(json.dumps(settings))
    assert load_policy(older).env_options["observation"] == "true", "policies saved before the option saw the state"


@needs_sb3
def test_a_new_run_records_its_observation_and_resumes_only_with_it(tmp_path):
    import torch

    from puma_env.envs.train import train

    threads = torch.get_num_threads()
    try:
        out = tmp_path / "run"
        options = {**HARDWARE, "duration": 0.3}
        options.pop("action_mode")
        train("ppo", "residual", 4096, out=out, eval_freq=4096, quiet=True, **options)
        assert json.loads((out / "policy.json").read_text())["env_options"]["observation"] == "measured"
        with pytest.raises(ValueError, match="--resume: the run in this directory has env_options"):
            train("ppo", "residual", 8192, out=out, eval_freq=4096, quiet=True, resume=True, observation="true",
                  **options)
    finally:
        torch.set_num_threads(threads)
