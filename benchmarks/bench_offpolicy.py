"""Off-policy learning on the batched arm: Stable-Baselines3's SAC beside SBX's (JAX) SAC, TQC and CrossQ.

Each algorithm trains a residual over the preset's shipped tuned PID on butterfly+D (the RL study's task, its
16 arms, reward scale and observation normalization from puma_env/envs/hyperparams.json), one after another in
this one process, each on one core (one torch thread; XLA's CPU client on one thread). The SAC entry's
buffer, learning start, batch size, discount, update rhythm and gradient steps are given to every algorithm; SB3
SAC, SBX SAC and SBX TQC also get its learning rate, tau, entropy coefficient and network, CrossQ keeps its own
(its paper's: no target network, batch renormalization, policy delay 3, wider critics). Every residual starts at
zero (the action mean's last layer zeroed), so every run starts from the base PID.

Prints, per algorithm, the env steps per second of training (evaluations excluded), the ratio to SB3's SAC, and
the deterministic evaluation ITSE against env steps; `--csv` writes the curves. Needs the `rl` extra and SBX:
pip install torch==2.13.0; pip install -e ".[rl]" sbx-rl. Run:

    python benchmarks/bench_offpolicy.py                         # 60k env steps each, about 15 min
    python benchmarks/bench_offpolicy.py --timesteps 8192 --eval-freq 4096 --algos sb3-sac sbx-sac  # a check
"""

from __future__ import annotations

import os

# XLA reads its flags when jax is first imported: one CPU thread, as torch gets below.
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

from puma_env.envs.policies import build_model, rollout, scaled_reward
from puma_env.envs.train import control_steps, hyperparameters
from puma_env.episodes.engine import Episode
from puma_env.episodes.gains import load_gains
from puma_env.rundir import write_csv

ALGORITHMS = ("sb3-sac", "sbx-sac", "sbx-tqc", "sbx-crossq")
SHARED = ("buffer_size", "learning_starts", "batch_size", "gamma", "train_freq", "gradient_steps")
"""The SAC entry's settings every algorithm gets; the rest are SAC's and go to the SAC-like ones only."""
SCENARIO = {"preset": "hardware", "trajectory": "butterfly", "disturbance": True, "action_mode": "residual"}


def _environments(seed: int) -> tuple[Any, Any]:
    """(normalized training venv, one-arm evaluation env), as `puma_env.envs.train.PolicyRun` builds them."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from puma_env.envs.sb3 import Puma560SB3VecEnv

    hp = hyperparameters("sac")
    gains = load_gains("tuned", SCENARIO["preset"])
    options = {**SCENARIO, "gains": gains, "voltage_scale": hp["env"]["voltage_scale"]}
    with Episode(preset=SCENARIO["preset"], trajectory=SCENARIO["trajectory"],
                 disturbance=SCENARIO["disturbance"]) as episode:
        base_itse = float(episode.run(gains).itse[0])
    raw = Puma560SB3VecEnv(hp["env"]["num_envs"], nthread=1, **options)
    raw.seed(seed)
    scale = control_steps(options) / base_itse
    normalized = VecNormalize(scaled_reward(VecMonitor(raw), scale), norm_obs=True, norm_reward=False,
                              clip_obs=hp["env"]["clip_observations"])
    return normalized, Puma560SB3VecEnv(1, nthread=1, **options)


def _sbx_model(name: str, venv: Any, seed: int) -> Any:
    import sbx

    hp = hyperparameters("sac")
    settings = {key: hp["hyperparameters"][key] for key in SHARED}
    if name != "sbx-crossq":
        settings.update({key: hp["hyperparameters"][key] for key in ("learning_rate", "tau", "ent_coef")})
        settings["policy_kwargs"] = {"net_arch": hp["policy_kwargs"]["net_arch"]}
    algo = {"sbx-sac": sbx.SAC, "sbx-tqc": sbx.TQC, "sbx-crossq": sbx.CrossQ}[name]
    model = algo("MlpPolicy", venv, seed=seed, verbose=0, **settings)
    _zero_mean_layer(model, venv.action_space.shape[0])
    return model


def _zero_mean_layer(model: Any, action_size: int) -> None:
    """Zero the actor's mean layer (the first Dense with one output per action), as `train.zero_residual` does
    for SB3: the deterministic action tanh(0) = 0 adds no residual."""
    import jax

    state = model.policy.actor_state
    params = jax.tree_util.tree_map(lambda x: x, state.params)
    inner = params["params"] if "params" in params else params
    layers = sorted((name for name, layer in inner.items()
                     if name.startswith("Dense_") and layer["kernel"].shape[-1] == action_size),
                    key=lambda name: int(name.split("_")[1]))
    mean = inner[layers[0]]
    inner[layers[0]] = {key: np.zeros_like(value) for key, value in mean.items()}
    model.policy.actor_state = state.replace(params=params)


def _model(name: str, venv: Any, seed: int) -> Any:
    if name == "sb3-sac":
        return build_model("sac", venv, seed, hyperparameters("sac"), residual=True)
    return _sbx_model(name, venv, seed)


def _curve(name: str, timesteps: int, eval_freq: int, seed: int) -> dict[str, Any]:
    """Train one algorithm: its evaluation points (env steps, ITSE) and its training env steps per second."""
    from stable_baselines3.common.callbacks import BaseCallback

    venv, eval_env = _environments(seed)
    model = _model(name, venv, seed)
    points: list[tuple[int, float]] = [(0, rollout(model, eval_env, venv.normalize_obs)["itse"])]
    spent = {"eval": 0.0}

    class Evaluation(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps // eval_freq > points[-1][0] // eval_freq:
                start = time.perf_counter()
                points.append((self.num_timesteps, rollout(model, eval_env, venv.normalize_obs)["itse"]))
                spent["eval"] += time.perf_counter() - start
            return True

    start = time.perf_counter()
    model.learn(total_timesteps=timesteps, callback=Evaluation())
    wall = time.perf_counter() - start - spent["eval"]
    if points[-1][0] != model.num_timesteps:
        points.append((model.num_timesteps, rollout(model, eval_env, venv.normalize_obs)["itse"]))
    venv.close()
    eval_env.close()
    return {"points": points, "steps_per_second": model.num_timesteps / wall, "wall": wall}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", nargs="+", default=list(ALGORITHMS), choices=ALGORITHMS)
    parser.add_argument("--timesteps", type=int, default=60_000, help="env steps of each run")
    parser.add_argument("--eval-freq", type=int, default=10_000, help="env steps between evaluations")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--csv", type=Path, help="write every evaluation point here")
    args = parser.parse_args()
    import torch

    torch.set_num_threads(1)
    results = {}
    for name in args.algos:
        results[name] = _curve(name, args.timesteps, args.eval_freq, args.seed)
        print(f"{name}: {results[name]['steps_per_second']:.0f} env steps/s over {results[name]['wall']:.0f} s")
    reference = results.get("sb3-sac", {}).get("steps_per_second")
    steps = [s for s, _ in next(iter(results.values()))["points"]]
    print(f"\n{SCENARIO['preset']} preset, butterfly+D, residual over the tuned PID; seed {args.seed}; "
          f"eval ITSE at env steps")
    print("| algorithm | env steps/s | vs SB3 SAC | " + " | ".join(f"{s:,}" for s in steps) + " |")
    print("|---" * (len(steps) + 3) + "|")
    for name, result in results.items():
        ratio = f"{result['steps_per_second'] / reference:.2f}x" if reference else "-"
        print(f"| {name} | {result['steps_per_second']:.0f} | {ratio} | "
              + " | ".join(f"{itse:.4g}" for _, itse in result["points"]) + " |")
    if args.csv:
        write_csv(args.csv, ["algorithm", "env_steps", "eval_itse", "steps_per_second"],
                  [[name, s, itse, result["steps_per_second"]] for name, result in results.items()
                   for s, itse in result["points"]])
        print(f"wrote {args.csv}")


if __name__ == "__main__":
    main()
