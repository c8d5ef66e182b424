"""The batched vector form of `Puma560Track-v0`: N arms in one `mujoco.rollout` per step."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv

from puma_env.episodes.tracking import TrackingBatch


class Puma560TrackVectorEnv(VectorEnv):
    """`num_envs` copies of `Puma560Track-v0` simulated as one batch.

    Created by `gym.make_vec("Puma560Track-v0", num_envs=N,
    vectorization_mode="vector_entry_point", **kwargs)` with the single
    environment's keyword arguments. Each step advances all arms through one
    `mujoco.rollout` call on a thread pool (`nthread`, default all cores);
    results equal N single environments fed the same actions. Autoreset is
    next-step (Gymnasium's default): the step after an episode ends resets
    that arm, ignores its action and returns reward 0. `infos` holds arrays
    "itse", "isex", "isey", "time", "tool_position", "reference_position"
    and "diverged", each with its "_key" mask. It deep-copies and pickles
    like the single environment, episodes in progress included.
    """

    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, *, nthread: int | None = None, render_mode: str | None = None,
                 **options: Any):
        if render_mode is not None:
            raise ValueError("the vector environment does not render; use the single environment for video")
        self.batch = TrackingBatch(num_envs, nthread=nthread, **options)
        self.num_envs = self.batch.num
        self.render_mode = None
        self.single_action_space = spaces.Box(-1.0, 1.0, (self.batch.action_size,), np.float32)
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (self.batch.observation_size,), np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, (self.num_envs, self.batch.action_size), np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.num_envs, self.batch.observation_size), np.float64)
        self._rngs = [seeding.np_random()[0] for _ in range(self.num_envs)]
        self._autoreset = np.zeros(self.num_envs, bool)

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        if seed is not None:
            seeds = [seed + i for i in range(self.num_envs)] if isinstance(seed, int) else list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or {self.num_envs} seeds, got {len(seeds)}")
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        everyone = np.ones(self.num_envs, bool)
        self._restart(everyone)
        self._autoreset[:] = False
        return self.batch.observations(), self._infos()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        b = self.batch
        actions = b.check_actions(actions)
        restarting = self._autoreset.copy()
        if restarting.any():
            self._restart(restarting)
        reward, diverged, finished = b.step(actions, ~restarting)
        terminated = diverged
        truncated = finished & ~diverged
        self._autoreset = terminated | truncated
        return b.observations(), reward, terminated, truncated, self._infos()

    def _restart(self, which: np.ndarray) -> None:
        self.batch.restart(which, [self._rngs[i] for i in np.flatnonzero(which)])

    def _infos(self) -> dict:
        infos = self.batch.infos()
        mask = np.ones(self.num_envs, bool)
        return {**infos, **{f"_{key}": mask for key in infos}}

    def close_extras(self, **kwargs: Any) -> None:
        self.batch.close()
