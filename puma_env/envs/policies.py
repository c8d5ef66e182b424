"""Stable-Baselines3 policies built and scored one way, for training (`puma_env.envs.train`) and for a saved
policy (`puma_env.envs.saved_policy`): the model of an algorithm on an environment, the zero-residual start,
the reward scaling, and the deterministic episode every score comes from.

SB3 (and sb3-contrib, for recurrent-ppo) is the optional `rl` extra: it is imported inside the functions that need
it, so this module imports without it.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np

ALGOS = ("ppo", "sac", "td3", "recurrent-ppo")
RECURRENT = ("recurrent-ppo",)
"""The algorithms whose policy has memory (sb3-contrib's RecurrentPPO: an LSTM before the actor and the critic)."""
POLICY_FORMAT = 2
"""Version of the policy directory's layout (policy.json "format"). Format 2 adds the env steps of the save
inside `policy.npz` and `obs_rms.npz` (`policy_files.STEP_ARRAY`); format 1 directories still load."""
READABLE_FORMATS = (1, 2)
"""The policy directory formats `puma_env.envs.saved_policy` reads."""


def sb3() -> Any:
    """The stable_baselines3 module, or a RuntimeError that says how to install the 'rl' extra."""
    try:
        import stable_baselines3
    except ImportError as err:
        raise RuntimeError("training needs the 'rl' extra: pip install torch==2.13.0, then "
                           "pip install -e '.[rl]'") from err
    return stable_baselines3


def sb3_contrib() -> Any:
    """The sb3_contrib module (RecurrentPPO), or a RuntimeError that says how to install the 'rl' extra."""
    try:
        import sb3_contrib
    except ImportError as err:
        raise RuntimeError("recurrent-ppo needs sb3-contrib, in the 'rl' extra: pip install torch==2.13.0, then "
                           "pip install -e '.[rl]'") from err
    return sb3_contrib


def zero_residual(model: Any) -> None:
    """Zero the weights and bias of the layer that outputs the action's mean (Silver et al. 2018, residual RL).

    PPO's deterministic action is that mean, SAC's tanh of it and TD3's
    actor ends in tanh of it: all are 0 however the observation looks, so the
    untrained policy adds no residual and the controller is the base PID.
    The layers before still get gradients once the zeroed layer moves.
    """
    import torch

    algo = type(model).__name__
    if algo in ("PPO", "RecurrentPPO"):
        layer = model.policy.action_net
    elif algo == "SAC":
        layer = model.actor.mu
    elif algo == "TD3":
        layer = [m for m in model.actor.mu if isinstance(m, torch.nn.Linear)][-1]
    else:
        raise ValueError(f"zero_residual knows PPO, RecurrentPPO, SAC and TD3, got {algo}")
    with torch.no_grad():
        layer.weight.zero_()
        layer.bias.zero_()
    if algo == "TD3":
        model.actor_target.load_state_dict(model.actor.state_dict())


def build_model(algo: str, venv: Any, seed: int, hp: dict[str, Any], residual: bool) -> Any:
    """The SB3 model of `algo` on `venv` with the settings `hp` (`hyperparameters`); zero residual if `residual`."""
    sb3_module = sb3()
    from stable_baselines3.common.noise import NormalActionNoise

    kwargs = dict(hp["hyperparameters"])
    if algo == "td3":
        size = venv.action_space.shape[0]
        kwargs["action_noise"] = NormalActionNoise(np.zeros(size), np.full(size, hp["action_noise_std"]))
    if algo == "recurrent-ppo":
        algo_class, policy = sb3_contrib().RecurrentPPO, "MlpLstmPolicy"
    else:
        algo_class, policy = {"ppo": sb3_module.PPO, "sac": sb3_module.SAC, "td3": sb3_module.TD3}[algo], "MlpPolicy"
    model = algo_class(policy, venv, seed=seed, verbose=0, policy_kwargs=copy.deepcopy(hp["policy_kwargs"]),
                       device="cpu", **kwargs)
    if algo == "td3" and not (model.gradient_steps > 0 and model.gradient_steps % model.policy_delay == 0):
        raise ValueError(f"td3: gradient_steps must be a positive multiple of policy_delay ({model.policy_delay}), "
                         f"got {model.gradient_steps}: then every update round ends on a delayed policy update, and "
                         f"a resumed run's count of updates, from 0, keeps the same phase")
    if residual:
        zero_residual(model)
    return model


def scaled_reward(venv: Any, scale: float) -> Any:
    """`venv` with its reward multiplied by a fixed factor (a VecEnvWrapper, defined here: SB3 is optional)."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class ScaledReward(VecEnvWrapper):
        def reset(self) -> np.ndarray:
            return self.venv.reset()

        def step_wait(self) -> Any:
            obs, reward, done, infos = self.venv.step_wait()
            return obs, (reward * scale).astype(np.float32), done, infos

    return ScaledReward(venv)


def rollout(model: Any, venv: Any, normalize: Any = None, recurrent: bool = False) -> dict[str, Any]:
    """One deterministic episode of `model` on the one-arm `venv` (seeded 0): its ITSE, ISEX, ISEY and diverged.

    A diverged episode scores inf, as in the engine (`puma_env.episodes.metrics`), not the finite sums it had
    accrued when its state blew up. A `recurrent` model's state (`RECURRENT`) is carried from step to step, from
    zero at the episode's start, through SB3's `predict(obs, state, episode_start)`.
    """
    venv.seed(0)
    obs = venv.reset()
    memory = {"state": None, "episode_start": np.ones(1, bool)} if recurrent else {}
    while True:
        action, state = model.predict(obs if normalize is None else normalize(obs), deterministic=True, **memory)
        obs, _, done, infos = venv.step(action)
        if recurrent:
            memory = {"state": state, "episode_start": done}
        if done[0]:
            info = infos[0]
            diverged = bool(info["diverged"])
            return {**{key: math.inf if diverged else float(info[key]) for key in ("itse", "isex", "isey")},
                    "diverged": diverged}


class ZeroAction:
    """A policy that always acts 0: the base PID in "residual" mode, k0 in "gains", 0 V (no PID) in "voltage"."""

    def __init__(self, action_size: int):
        self.action_size = action_size

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        return np.zeros((len(obs), self.action_size), np.float32), None


def baseline_label(action_mode: str, gains_source: str, feedforward: str | None = None) -> str:
    """What action 0 is in `action_mode`, as the label of its score beside a policy's."""
    if action_mode == "residual":
        return f"base PID ({gains_source})" + (f" + {feedforward} feedforward" if feedforward else "")
    if action_mode == "gains":
        return "untuned PID (action 0)"
    return "feedforward alone, no PID (action 0)" if feedforward else "0 V, no PID (action 0)"
