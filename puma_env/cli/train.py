"""`puma560 train`: train a Stable-Baselines3 policy on the batched simulation and score it beside its base."""

from __future__ import annotations

import argparse

from puma_env.cli import common
from puma_env.cli.options import (
    Command,
    Groups,
    positive_float,
    positive_int,
    randomize,
    ranges,
    seed_options,
)
from puma_env.envs.policies import ALGOS
from puma_env.episodes.randomization import MODEL_ERROR
from puma_env.episodes.randomization import PARAMETERS as RANDOMIZED
from puma_env.episodes.tracking import ACTION_MODES, OBSERVATIONS
from puma_env.scenario_args import scenario_options


def add(command: Command, groups: Groups) -> None:
    """The `train` command."""
    g = groups
    tr = command("train", run, "train a Stable-Baselines3 policy on the batched simulation (needs the 'rl' "
                 "extra; settings: puma_env/envs/hyperparams.json)", g.scenario, g.preset, g.feedforward,
                 seed_options(default=None), g.compute)
    tr.add_argument("--algo", default="ppo", choices=ALGOS,
                    help="the Stable-Baselines3 algorithm (default: ppo; sac and td3 are off-policy; recurrent-ppo is "
                         "sb3-contrib's RecurrentPPO, an LSTM policy with memory)")
    tr.add_argument("--action-mode", default="residual", choices=ACTION_MODES,
                    help="residual (default): voltages added to the PID at --base-gains; gains: gain scheduling; "
                         "voltage: no PID")
    tr.add_argument("--base-gains", default="tuned",
                    help="the residual's PID: 'tuned' (the preset's best committed gains, default), 'untuned', "
                         "'table1' or a gains.json")
    tr.add_argument("--timesteps", type=positive_int, default=100_000, help="env steps of the whole run")
    tr.add_argument("--eval-freq", type=positive_int, help="env steps between evaluations (default: hyperparams)")
    tr.add_argument("--voltage-scale", type=positive_float, help="volts per unit of action (default: hyperparams)")
    tr.add_argument("--observation", choices=OBSERVATIONS, help="what the policy sees: 'measured' (the servo's "
                    "encoder angle, filtered derivative and integrator; the hardware preset's default) or 'true' "
                    "(the simulated state; the paper preset's default and only choice)")
    tr.add_argument("--history", type=positive_int, default=1, metavar="K",
                    help="the policy sees the last K observations stacked, oldest first (default: 1, the current "
                         "one alone); recorded with the policy, which is scored with it")
    tr.add_argument("--torch-threads", type=positive_int, metavar="T",
                    help="torch's intra-op threads (default: hyperparams.json's torch_threads; a resumed run keeps "
                         "its own); recorded in policy.json and evaluation.json")
    tr.add_argument("--randomize", type=randomize, metavar="RANGES",
                    help="domain randomization, drawn at every reset of a training arm (never in scoring): "
                         f"'model-error' ({ranges(MODEL_ERROR)}) or NAME=LOW:HIGH[,...] with NAME one of "
                         f"{', '.join(RANDOMIZED)}")
    tr.add_argument("--out", default="runs/sb3", help="the run directory (a policy directory)")
    flags = tr.add_mutually_exclusive_group()
    flags.add_argument("--resume", action="store_true", help="continue the run that --out holds")
    flags.add_argument("--overwrite", action="store_true",
                       help="start over: the run that --out holds is first moved aside to <out>.<timestamp>")


def run(args: argparse.Namespace) -> None:
    """Train (or resume) a policy in --out and print its last evaluation beside its base."""
    from puma_env.envs.train import train

    common.check_run_directory(args.out, "train", args)
    options = {} if args.voltage_scale is None else {"voltage_scale": args.voltage_scale}
    if args.observation is not None:
        options["observation"] = args.observation
    if args.randomize is not None:
        options["randomize"] = args.randomize
    scenario = scenario_options(args)
    summary = train(args.algo, args.action_mode, args.timesteps, trajectory=scenario.pop("trajectory"),
                    disturbance=args.disturbance, seed=args.seed, out=args.out, base_gains=args.base_gains,
                    resume=args.resume, overwrite=args.overwrite, eval_freq=args.eval_freq, nthread=args.nthread,
                    torch_threads=args.torch_threads, history=args.history, quiet=args.quiet, preset=args.preset,
                    **options, **common.feedforward(args), **scenario)
    common.print_policy_scores(summary["scores"])
    print(f"wrote {args.out}/policy.npz, obs_rms.npz, policy.json, base_gains.json, progress.csv and "
          f"evaluation.json")
