"""The SB3 adapter over the batched simulation: equal to a DummyVecEnv of single envs, SB3's conventions, wrappers."""

import importlib.util

import gymnasium as gym
import numpy as np
import pytest

pytestmark = pytest.mark.skipif(importlib.util.find_spec("stable_baselines3") is None,
                                reason="the 'rl' extra is not installed")

SHORT = {"duration": 0.12}
"""Episodes of 12 control steps: several autoresets within a few dozen steps."""


def _pair(num, **options):
    from stable_baselines3.common.vec_env import DummyVecEnv

    from puma_env.envs.sb3 import Puma560SB3VecEnv

    batched = Puma560SB3VecEnv(num, nthread=1, **options)
    dummy = DummyVecEnv([lambda: gym.make("Puma560Track-v0", **options) for _ in range(num)])
    return batched, dummy


def _assert_infos_equal(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert set(x) == set(y)
        for key in x:
            np.testing.assert_array_equal(x[key], y[key], err_msg=key)


@pytest.mark.parametrize(("options", "steps"), [
    ({"action_mode": "residual", "initial_noise": 0.05, **SHORT}, 30),
    ({"action_mode": "gains", **SHORT}, 30),
    ({"action_mode": "residual", "preset": "hardware", "disturbance": True, "duration": 0.05,
      "randomize": {"payload": (0.5, 2.5), "disturbance_scale": (0.5, 1.5)}}, 12),
])
def test_adapter_equals_a_dummy_vec_env_step_for_step_autoresets_included(options, steps):
    batched, dummy = _pair(3, **options)
    for venv in (batched, dummy):
        venv.seed(7)
    np.testing.assert_array_equal(batched.reset(), dummy.reset())
    _assert_infos_equal(batched.reset_infos, dummy.reset_infos)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(steps):
        actions = rng.uniform(-0.3, 0.3, (3, batched.action_space.shape[0])).astype(np.float32)
        out_b = batched.step(actions)
        out_d = dummy.step(actions)
        for x, y in zip(out_b[:3], out_d[:3], strict=True):
            np.testing.assert_array_equal(x, y)
        _assert_infos_equal(out_b[3], out_d[3])
        _assert_infos_equal(batched.reset_infos, dummy.reset_infos)
        ends += int(out_b[2].sum())
    assert ends >= 3, "the run crossed episode ends"
    batched.close()
    dummy.close()


def test_path_end_is_a_time_limit_and_divergence_a_termination():
    from puma_env.envs.sb3 import Puma560SB3VecEnv
    from puma_env.episodes.tracking import DIVERGENCE_PENALTY

    venv = Puma560SB3VecEnv(2, nthread=1, action_mode="voltage", voltage_scale=1e5, duration=0.05)
    venv.reset()
    calm = np.zeros((2, 6), np.float32)
    calm[1] = 1.0  # 100 kV on every motor of arm 1: its state blows up
    for _ in range(5):
        _, rewards, dones, infos = venv.step(calm)
        if dones[1]:
            break
    assert dones[1] and not infos[1]["TimeLimit.truncated"] and infos[1]["diverged"]
    assert rewards[1] == -DIVERGENCE_PENALTY
    assert "terminal_observation" in infos[1]
    while not dones[0]:
        obs, _, dones, infos = venv.step(np.zeros((2, 6), np.float32))
    assert infos[0]["TimeLimit.truncated"] and not infos[0]["diverged"]
    assert infos[0]["terminal_observation"][36] == 1.0, "the last observation is at the path's end (phase 1)"
    assert obs[0][36] == 0.0, "autoreset on the same step"


def test_adapter_works_under_vec_monitor_vec_normalize_and_evaluate_policy():
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from puma_env.envs.sb3 import Puma560SB3VecEnv

    venv = VecNormalize(VecMonitor(Puma560SB3VecEnv(2, nthread=1, action_mode="residual", **SHORT)), norm_reward=False)

    class Zero:
        def predict(self, obs, state=None, episode_start=None, deterministic=False):
            return np.zeros((len(obs), 6), np.float32), None

    rewards, lengths = evaluate_policy(Zero(), venv, n_eval_episodes=4, return_episode_rewards=True)
    assert lengths == [12, 12, 12, 12]
    single = gym.make("Puma560Track-v0", action_mode="residual", **SHORT)
    single.reset(seed=0)
    total, done = 0.0, False
    while not done:
        _, r, terminated, truncated, _ = single.step(np.zeros(6, np.float32))
        total += r
        done = terminated or truncated
    np.testing.assert_allclose(rewards, total, rtol=1e-6)
    assert venv.get_attr("render_mode") == [None, None]
    assert venv.env_is_wrapped(gym.Wrapper) == [False, False]
    assert venv.env_method("seed", 3)[0] == [3, 4]


def test_attributes_shared_by_the_batch_are_set_for_all_arms_only():
    from puma_env.envs.sb3 import Puma560SB3VecEnv

    venv = Puma560SB3VecEnv(2, nthread=1, **SHORT)
    venv.set_attr("note", "x")
    assert venv.get_attr("note") == ["x", "x"]
    with pytest.raises(ValueError, match=r"shared by all 2 arms of the batch: set it for all indices, got \[0\]"):
        venv.set_attr("note", "y", indices=[0])
    with pytest.raises(ValueError, match=r"'seed' acts on all 2 arms of the batch at once: call it for all indices"):
        venv.env_method("seed", 3, indices=[1])
    venv.seed(5)
    venv.reset()
    first = venv.get_attr("np_random", indices=[1])[0]
    assert first.uniform() == gym.utils.seeding.np_random(6)[0].uniform()


def test_env_method_reset_with_indices_restarts_those_arms_only_as_in_a_dummy_vec_env():
    """Against a DummyVecEnv of gym.make environments: `env_method("reset", indices=...)` restarts only the arms
    named (with or without a seed), returns each one's (observation, info), and every arm then steps alike."""
    batched, dummy = _pair(3, action_mode="residual", initial_noise=0.05, **SHORT)
    for venv in (batched, dummy):
        venv.seed(7)
        venv.reset()
    rng = np.random.default_rng(1)

    def step_both():
        actions = rng.uniform(-0.3, 0.3, (3, 6)).astype(np.float32)
        out_b, out_d = batched.step(actions), dummy.step(actions)
        for x, y in zip(out_b[:3], out_d[:3], strict=True):
            np.testing.assert_array_equal(x, y)
        _assert_infos_equal(out_b[3], out_d[3])
        return out_b[0]

    for _ in range(4):
        before = step_both()
    for call in ({"indices": [0]}, {"indices": [2], "seed": 11}, {"indices": [0, 1]}):
        got, want = batched.env_method("reset", **call), dummy.env_method("reset", **call)
        assert len(got) == len(want) == len(call["indices"])
        for (obs_b, info_b), (obs_d, info_d) in zip(got, want, strict=True):
            np.testing.assert_array_equal(obs_b, obs_d)
            _assert_infos_equal([info_b], [info_d])
        after = step_both()
        untouched = [i for i in range(3) if i not in call["indices"]]
        assert all(after[i][36] > before[i][36] for i in untouched), "the other arms went on with their episodes"
        assert [after[i][36] for i in call["indices"]] == pytest.approx([0.01 / 0.12] * len(call["indices"])), \
            "the arms named started over"
        before = after
    assert batched.get_attr("np_random", indices=[2])[0].bit_generator.state == \
        dummy.get_attr("np_random", indices=[2])[0].bit_generator.state
    batched.close()
    dummy.close()
