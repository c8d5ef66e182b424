"""Puma560Track-v0 speed: the single environment, and the batched vector env beside Gymnasium's wrappers.

Prints single-environment steps per second (one step = `control_dt` = 10
physics steps), then, at 16 environments on this machine's cores, the
environment steps per second of the batched vector env
(`vectorization_mode="vector_entry_point"`), `SyncVectorEnv` and
`AsyncVectorEnv` of the single env, and the ratios. Run:
python benchmarks/bench_env.py
"""

from __future__ import annotations

import os
import time

import gymnasium as gym
import numpy as np

import puma_env  # noqa: F401  (registers Puma560Track-v0)

NUM_ENVS = 16
STEPS = 300
REPEATS = 3


def _single_steps_per_second() -> float:
    env = gym.make("Puma560Track-v0")
    action = np.zeros(env.action_space.shape, np.float32)
    best = 0.0
    for _ in range(REPEATS):
        env.reset(seed=0)
        start = time.perf_counter()
        steps = 0
        done = False
        while not done:
            _, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
            steps += 1
        best = max(best, steps / (time.perf_counter() - start))
    env.close()
    return best


def _vector_steps_per_second(mode: str) -> float:
    env = gym.make_vec("Puma560Track-v0", num_envs=NUM_ENVS, vectorization_mode=mode)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.5, 0.5, size=(STEPS, NUM_ENVS, 18)).astype(np.float32)
    best = 0.0
    for _ in range(REPEATS):
        env.reset(seed=0)
        start = time.perf_counter()
        for a in actions:
            env.step(a)
        best = max(best, STEPS * NUM_ENVS / (time.perf_counter() - start))
    env.close()
    return best


def main() -> None:
    print(f"{os.cpu_count()} cores; one env step = 10 ms of simulated time (10 physics steps); best of {REPEATS}")
    print(f"single environment: {_single_steps_per_second():,.0f} steps/s")
    rates = {mode: _vector_steps_per_second(mode) for mode in ("vector_entry_point", "sync", "async")}
    print(f"{NUM_ENVS} environments, {STEPS} vector steps (environment steps per second):")
    for mode, rate in rates.items():
        print(f"  {mode:20s} {rate:10,.0f}   {rate / rates['sync']:5.2f}x SyncVectorEnv")


if __name__ == "__main__":
    main()
