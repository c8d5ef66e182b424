"""Puma560Track-v0 speed: the single environment, the batched vector env beside Gymnasium's wrappers, and training.

Prints single-environment steps per second (one step = `control_dt` = 10
physics steps), then, at 16 environments on this machine's cores, the
environment steps per second of the batched vector env
(`vectorization_mode="vector_entry_point"`), `SyncVectorEnv` and
`AsyncVectorEnv` of the single env, and the ratios. With Stable-Baselines3
installed it then prints end-to-end training steps per second (env steps
over the wall time of `model.learn`, updates included) of PPO and SAC with
1, 8 and 16 envs on `Puma560SB3VecEnv` beside `DummyVecEnv` and
`SubprocVecEnv` of the single env (circle, residual mode, the settings of
puma_env/envs/hyperparams.json, one torch thread). Run:
python benchmarks/bench_env.py            (about 3 minutes)
python benchmarks/bench_env.py --no-train (the env figures only)
python benchmarks/bench_env.py --preset hardware --action-mode residual --adapter-only
                                          (the hardware preset's figures, training on the adapter only)
python benchmarks/bench_env.py --preset hardware --ppo-envs 16 64 256
                                          (PPO only, on the adapter beside DummyVecEnv at each count: where
                                          SB3's per-step work is shared by more arms)
python benchmarks/bench_env.py --preset hardware --ppo-envs 16 --torch-threads 1 2 all --rollout-threads 1 all
                                          (PPO at 16 arms per torch and rollout thread count: collect and train
                                          seconds, steps/s and the end-to-end ratio adapter / DummyVecEnv)
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium as gym
import numpy as np

import puma_env  # noqa: F401  (registers Puma560Track-v0)

NUM_ENVS = 16
STEPS = 300
REPEATS = 3


def _single_steps_per_second(preset: str) -> float:
    env = gym.make("Puma560Track-v0", preset=preset)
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


def _vector_steps_per_second(mode: str, preset: str, action_mode: str) -> float:
    env = gym.make_vec("Puma560Track-v0", num_envs=NUM_ENVS, vectorization_mode=mode, preset=preset,
                       action_mode=action_mode)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.5, 0.5, size=(STEPS, *env.action_space.shape)).astype(np.float32)
    best = 0.0
    for _ in range(REPEATS):
        env.reset(seed=0)
        start = time.perf_counter()
        for a in actions:
            env.step(a)
        best = max(best, STEPS * NUM_ENVS / (time.perf_counter() - start))
    env.close()
    return best


TRAIN_ENVS = (1, 8, 16)
PPO_ROLLOUT = 2048
"""Env steps per PPO rollout in the training benchmark (n_steps = 2048 / n_envs): two rollouts and updates are timed."""
PPO_ROLLOUTS = 2
"""Rollouts of `--ppo-envs` (hyperparams.json's n_steps per arm each): 8,192 env steps at 16 arms."""
SAC_STEPS = 1024
"""Env steps of SAC timed after its learning_starts (gradient steps as hyperparams.json)."""


def _venv(kind: str, n: int, preset: str):
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from puma_env.envs.sb3 import Puma560SB3VecEnv

    options = {"action_mode": "residual", "preset": preset}
    if kind == "Puma560SB3VecEnv":
        return Puma560SB3VecEnv(n, **options)
    fns = [lambda: gym.make("Puma560Track-v0", **options) for _ in range(n)]
    return DummyVecEnv(fns) if kind == "DummyVecEnv" else SubprocVecEnv(fns)


def _training_steps_per_second(algo: str, kind: str, n: int, preset: str, sb3_defaults: bool = False) -> float:
    """End-to-end env steps per second of `algo` on n envs of `kind`; `sb3_defaults`: PPO with SB3's own
    settings (64x64 networks) instead of hyperparams.json's 256x256, so that env stepping weighs more."""
    from puma_env.envs.policies import build_model
    from puma_env.envs.train import hyperparameters

    hp = hyperparameters(algo)
    if algo == "ppo":
        if sb3_defaults:
            hp["hyperparameters"], hp["policy_kwargs"] = {}, {}
        hp["hyperparameters"].update(n_steps=PPO_ROLLOUT // n, batch_size=min(256, PPO_ROLLOUT))
        warmup, timed = 0, 2 * PPO_ROLLOUT
    else:
        warmup = hp["hyperparameters"]["learning_starts"] = 256
        timed = SAC_STEPS
    venv = _venv(kind, n, preset)
    venv.seed(0)
    model = build_model(algo, venv, 0, hp, residual=True)
    if warmup:
        model.learn(warmup)
    start = time.perf_counter()
    model.learn(timed, reset_num_timesteps=False)
    elapsed = time.perf_counter() - start
    venv.close()
    return (model.num_timesteps - warmup) / elapsed


def _threads(value: str) -> int:
    """A torch or rollout thread count of the command line: a positive integer, or "all" (every core)."""
    if value == "all":
        return os.cpu_count() or 1
    if not value.isdigit() or int(value) < 1:
        raise argparse.ArgumentTypeError(f"a thread count must be a positive integer or 'all', got {value!r}")
    return int(value)


def _ppo_split(kind: str, n: int, preset: str, nthread: int | None) -> tuple[float, float, int]:
    """(collect s, train s, env steps) of PPO_ROLLOUTS rollouts of hyperparams.json's PPO on n envs of `kind` and
    their updates: `model.train`'s wall time is train, the rest of `model.learn`'s is collect."""
    from puma_env.envs.policies import build_model
    from puma_env.envs.sb3 import Puma560SB3VecEnv
    from puma_env.envs.train import hyperparameters

    hp = hyperparameters("ppo")
    steps = hp["hyperparameters"]["n_steps"] * n * PPO_ROLLOUTS
    venv = Puma560SB3VecEnv(n, nthread=nthread, action_mode="residual", preset=preset) \
        if kind == "Puma560SB3VecEnv" else _venv(kind, n, preset)
    venv.seed(0)
    model = build_model("ppo", venv, 0, hp, residual=True)
    trained = model.train
    spent = [0.0]

    def timed_train() -> None:
        start = time.perf_counter()
        trained()
        spent[0] += time.perf_counter() - start

    model.train = timed_train
    start = time.perf_counter()
    model.learn(steps)
    total = time.perf_counter() - start
    venv.close()
    return total - spent[0], spent[0], model.num_timesteps


def _ppo_table(preset: str, counts: list[int], torch_threads: list[int], rollout_threads: list[int],
               repeats: int) -> None:
    """PPO end to end on the adapter beside DummyVecEnv, per env count, torch threads and rollout threads.

    Each cell pair is measured side by side (adapter, then DummyVecEnv, `repeats` times in turn) and the best
    of the repeats of each kept: on a shared machine only the ratio of two runs taken together is meaningful.
    DummyVecEnv's single environments always step on one thread each: its figures do not depend on the rollout
    threads, and are measured again beside each adapter row.
    """
    import torch

    print(f"PPO end to end ({preset} preset, circle, residual; {PPO_ROLLOUTS} rollouts of hyperparams.json's "
          f"n_steps per arm and their updates; best of {repeats}, adapter and DummyVecEnv in turn):")
    torch.set_num_threads(1)
    _ppo_split("Puma560SB3VecEnv", counts[0], preset, 1)  # untimed: compiles the servo loop
    print("| envs | torch threads | rollout threads | adapter collect s | adapter train s | adapter steps/s "
          "| DummyVecEnv collect s | DummyVecEnv train s | DummyVecEnv steps/s | adapter / DummyVecEnv |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for n in counts:
        for t in dict.fromkeys(torch_threads):
            torch.set_num_threads(t)
            for r in dict.fromkeys(rollout_threads):
                best: dict[str, tuple[float, float, int]] = {}
                for _ in range(repeats):
                    for kind, nthread in (("Puma560SB3VecEnv", r), ("DummyVecEnv", None)):
                        split = _ppo_split(kind, n, preset, nthread)
                        if kind not in best or sum(split[:2]) < sum(best[kind][:2]):
                            best[kind] = split
                cells = []
                for kind in ("Puma560SB3VecEnv", "DummyVecEnv"):
                    collect, train, steps = best[kind]
                    cells += [f"{collect:.2f}", f"{train:.2f}", f"{steps / (collect + train):,.0f}"]
                adapter, dummy = (sum(best[k][:2]) for k in ("Puma560SB3VecEnv", "DummyVecEnv"))
                print(f"| {n} | {t} | {r} | {' | '.join(cells)} | {dummy / adapter:.2f}x |", flush=True)
    torch.set_num_threads(1)


def _training_table(preset: str, adapter_only: bool) -> None:
    import torch

    from puma_env.envs.train import hyperparameters

    torch.set_num_threads(1)
    kinds = ("Puma560SB3VecEnv",) if adapter_only else ("Puma560SB3VecEnv", "DummyVecEnv", "SubprocVecEnv")
    print(f"SB3 training, env steps per second end to end ({preset} preset, circle, residual; PPO: 2 rollouts of "
          f"{PPO_ROLLOUT} steps and their updates; SAC, TD3: {SAC_STEPS} steps after 256 random ones):")
    ratio = "" if adapter_only else " adapter / DummyVecEnv |"
    print(f"| algo | envs | {' | '.join(kinds)} |{ratio}")
    print(f"|---|---|{'---|' * len(kinds)}{'---|' if ratio else ''}")
    if adapter_only:
        rows = [(algo, hyperparameters(algo)["env"]["num_envs"], False) for algo in ("ppo", "sac", "td3")]
    else:
        rows = [(algo, n, False) for algo in ("ppo", "sac") for n in TRAIN_ENVS] + [("ppo", TRAIN_ENVS[-1], True)]
    for algo, n, sb3_defaults in rows:
        rates = {kind: _training_steps_per_second(algo, kind, n, preset, sb3_defaults) for kind in kinds}
        cells = " | ".join(f"{rates[k]:,.0f}" for k in kinds)
        label = f"{algo} (SB3's defaults, 64x64)" if sb3_defaults else algo
        ratio = "" if adapter_only else f" {rates['Puma560SB3VecEnv'] / rates['DummyVecEnv']:.2f}x |"
        print(f"| {label} | {n} | {cells} |{ratio}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--no-train", action="store_true", help="skip the SB3 training figures")
    parser.add_argument("--preset", choices=("paper", "hardware"), default="paper", help="the episodes' preset")
    parser.add_argument("--action-mode", choices=("gains", "voltage", "residual"), default="gains",
                        help="the action mode of the env figures (training is always residual)")
    parser.add_argument("--ppo-envs", type=int, nargs="+", metavar="N",
                        help="only PPO's end-to-end rate at these env counts, adapter beside DummyVecEnv")
    parser.add_argument("--torch-threads", type=_threads, nargs="+", default=[1, 2, os.cpu_count() or 1],
                        metavar="T", help="with --ppo-envs: torch's intra-op threads, integers or 'all' "
                        "(default: 1 2 all)")
    parser.add_argument("--rollout-threads", type=_threads, nargs="+", default=[1, os.cpu_count() or 1],
                        metavar="R", help="with --ppo-envs: the adapter's simulation threads (nthread), integers "
                        "or 'all' (default: 1 all)")
    parser.add_argument("--repeats", type=int, default=REPEATS, help="with --ppo-envs: runs of each cell pair")
    parser.add_argument("--adapter-only", action="store_true",
                        help="train on Puma560SB3VecEnv only, PPO, SAC and TD3 at hyperparams.json's num_envs")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error(f"--repeats must be a positive integer, got {args.repeats}")
    if args.ppo_envs:
        _ppo_table(args.preset, args.ppo_envs, args.torch_threads, args.rollout_threads, args.repeats)
        return
    print(f"{os.cpu_count()} cores; {args.preset} preset; one env step = 10 ms of simulated time (10 physics steps); "
          f"best of {REPEATS}")
    print(f"single environment: {_single_steps_per_second(args.preset):,.0f} steps/s")
    modes = ("vector_entry_point", "sync", "async")
    rates = {mode: _vector_steps_per_second(mode, args.preset, args.action_mode) for mode in modes}
    print(f"{NUM_ENVS} environments, {args.action_mode} actions, {STEPS} vector steps (environment steps per second):")
    for mode, rate in rates.items():
        print(f"  {mode:20s} {rate:10,.0f}   {rate / rates['sync']:5.2f}x SyncVectorEnv")
    if not args.no_train:
        _training_table(args.preset, args.adapter_only)


if __name__ == "__main__":
    main()
