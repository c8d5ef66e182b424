"""`Puma560SB3VecEnv`: Stable-Baselines3's `VecEnv` over the batched simulation.

    >>> from stable_baselines3 import PPO
    >>> from puma_env.envs.sb3 import Puma560SB3VecEnv
    >>> venv = Puma560SB3VecEnv(16, action_mode="residual", preset="hardware")
    >>> PPO("MlpPolicy", venv).learn(10_000)

SB3's `DummyVecEnv` steps N single environments one after the other, each
step a `mujoco.rollout` call of its own; this steps all N arms in one call
(`puma_env.episodes.tracking.TrackingBatch`), with SB3's conventions, so it
can stand wherever a `DummyVecEnv` of `Puma560Track-v0` stands (under
`VecMonitor`, `VecNormalize`, in `evaluate_policy`) and equals it step for
step:

* autoreset on the same step: when an episode ends, `step_wait` returns the
  first observation of the next one, the last observation in
  `infos[i]["terminal_observation"]` and the new episode's reset info in
  `reset_infos[i]`;
* `infos[i]["TimeLimit.truncated"]` is True when the path's end cuts the
  episode (a time limit, so PPO and SAC bootstrap there); a diverged state is
  a true termination (False);
* `seed(s)` seeds arm i with s + i at the next `reset()`, as in `DummyVecEnv`:
  arm i then draws exactly what `gym.make("Puma560Track-v0").reset(seed=s + i)`
  and its autoresets draw.

The N arms are not separate objects, but `get_attr`, `set_attr` and
`env_method` with `indices` act on those arms alone, as `DummyVecEnv`'s do on
its environments: `env_method("reset", indices=[i], seed=...)` restarts arm i
only and returns its `(observation, info)` as `Puma560Track-v0.reset` does,
and `np_random` is each arm's own generator. Every other attribute and method
is the adapter's, shared by all arms: reading one gives its value once per
index; setting one, or calling a method, acts on all arms at once, so it must
name every index (another set is a ValueError, not a silent change of arms it
did not name). `env_is_wrapped` is False for every arm (no Gymnasium wrapper
sits inside).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from puma_env.episodes.tracking import TrackingBatch

_FLOAT_INFOS = ("itse", "isex", "isey", "time")
_PER_ARM_ATTRIBUTES = ("np_random",)
"""Attributes `get_attr` and `set_attr` reach per arm; every other attribute is the adapter's, the same for every
arm."""
_PER_ARM_METHODS = ("reset",)
"""Methods of the single environment that `env_method` calls on each index's arm alone."""


class Puma560SB3VecEnv(VecEnv):
    """`num_envs` arms of `Puma560Track-v0` as one SB3 `VecEnv` (see the module docstring).

    Args:
        num_envs: number of arms.
        nthread: simulation threads (default: all cores, at most num_envs).
        env_options: the single environment's keyword arguments
            (`gym.make("Puma560Track-v0", **env_options)`), rendering aside.
    """

    def __init__(self, num_envs: int, *, nthread: int | None = None, **env_options: Any):
        self.batch = TrackingBatch(num_envs, nthread=nthread, **env_options)
        self.env_options = dict(env_options)
        self.render_mode = None
        super().__init__(self.batch.num, spaces.Box(-np.inf, np.inf, (self.batch.observation_size,), np.float64),
                         spaces.Box(-1.0, 1.0, (self.batch.action_size,), np.float32))
        self._rngs = [seeding.np_random()[0] for _ in range(self.num_envs)]
        self._actions: np.ndarray | None = None

    # -- the VecEnv protocol -------------------------------------------------------------------------

    def reset(self) -> np.ndarray:
        """Start every arm's episode; seeds given by `seed()` are used once, as in `DummyVecEnv`."""
        for i, s in enumerate(self._seeds):
            if s is not None:
                self._rngs[i] = seeding.np_random(s)[0]
        everyone = np.ones(self.num_envs, bool)
        self.batch.restart(everyone, self._rngs)
        self.reset_infos = self._infos(everyone)
        self._reset_seeds()
        self._reset_options()
        return self.batch.observations()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = self.batch.check_actions(actions)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        b = self.batch
        reward, diverged, finished = b.step(self._actions, np.ones(self.num_envs, bool))
        self._actions = None
        dones = diverged | finished
        obs = b.observations()
        infos = self._infos(np.ones(self.num_envs, bool))
        for info, cut in zip(infos, (finished & ~diverged).tolist(), strict=True):
            info["TimeLimit.truncated"] = cut
        for i in np.flatnonzero(dones):
            infos[i]["terminal_observation"] = obs[i]
        if dones.any():
            b.restart(dones, [self._rngs[i] for i in np.flatnonzero(dones)])
            restarted = self._infos(dones)
            for i, info in zip(np.flatnonzero(dones), restarted, strict=True):
                self.reset_infos[i] = info
            obs = b.observations()
        return obs, reward.astype(np.float32), dones, infos

    def _infos(self, which: np.ndarray) -> list[dict[str, Any]]:
        """One info dict per arm in `which`, as `Puma560Track-v0` reports it (floats, arrays, a bool).

        Built column by column (`tolist` gives the same Python floats and bools as `float` and `bool` of each
        element), not key by key per arm: it runs at every step.
        """
        infos = self.batch.infos()
        rows = np.flatnonzero(which)
        scalars = {*_FLOAT_INFOS, *self.batch.variation, "diverged"}
        columns = [infos[key][rows].tolist() if key in scalars else list(infos[key][rows]) for key in infos]
        return [dict(zip(infos, values, strict=True)) for values in zip(*columns, strict=True)]

    def close(self) -> None:
        self.batch.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None] * self.num_envs

    # -- attributes and methods on behalf of the arms -----------------------------------------------

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        return list(self._get_indices(indices))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        if attr_name in _PER_ARM_ATTRIBUTES:
            return [self._rngs[i] for i in self._indices(indices)]
        value = getattr(self, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        targets = self._indices(indices)
        if attr_name in _PER_ARM_ATTRIBUTES:
            for i in targets:
                self._rngs[i] = value
            return
        self._check_all(targets, f"{attr_name!r} is shared by all {self.num_envs} arms of the batch: set it")
        setattr(self, attr_name, value)

    def _check_all(self, targets: list[int], what: str) -> None:
        if sorted(targets) != list(range(self.num_envs)):
            raise ValueError(f"{what} for all indices, got {targets}")

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        targets = self._indices(indices)
        if method_name in _PER_ARM_METHODS:
            return [self._reset_arm(i, *method_args, **method_kwargs) for i in targets]
        method = getattr(self, method_name)
        self._check_all(targets, f"{method_name!r} acts on all {self.num_envs} arms of the batch at once: call it")
        result = method(*method_args, **method_kwargs)
        return [result for _ in targets]

    def _reset_arm(self, i: int, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """Restart arm i alone, as `Puma560Track-v0.reset(seed=seed)` would (a seed replaces its generator).

        As with `DummyVecEnv`, `reset_infos` keeps what the last `reset()` or autoreset put there.
        """
        if seed is not None:
            self._rngs[i] = seeding.np_random(seed)[0]
        which = np.zeros(self.num_envs, bool)
        which[i] = True
        self.batch.restart(which, [self._rngs[i]])
        return self.batch.observations()[i], self._infos(which)[0]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._indices(indices)]
