"""`puma560 reproduce`: the paper's tables and figures in this model, beside the paper's."""

from __future__ import annotations

import argparse
import dataclasses

from puma_env.cli import common
from puma_env.cli.errors import DEFAULT_REPRODUCE_OUT, PROG
from puma_env.cli.options import Command, Groups, positive_int
from puma_env.episodes.scenarios import SCENARIOS
from puma_env.scenario_args import scenario_options


def add(command: Command, groups: Groups) -> None:
    """The `reproduce` command."""
    g = groups
    rp = command("reproduce", run,
                 f"the paper's tables and figures in this model, beside the paper's (--out default: "
                 f"{DEFAULT_REPRODUCE_OUT}; --generations and --max-evals override the mode's GA generations "
                 f"and the other methods' episodes)", g.arm, g.preset, g.feedforward, g.budget, g.run, g.compute,
                 g.cluster)
    mode = rp.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_true", help="minutes: small budgets, 2 seeds (the default)")
    mode.add_argument("--full", action="store_true", help="the paper's protocol: 500 GA generations, 5 seeds")
    rp.add_argument("--seeds", type=positive_int, help="seeds per method (default: 2 quick, 5 full)")
    rp.add_argument("--tune-on", default="circle", choices=list(SCENARIOS),
                    help="the scenario the methods tune on (default: circle); every table scores all four")
    rp.add_argument("--videos", action=argparse.BooleanOptionalAction, default=True, help="render the MP4 videos")


def run(args: argparse.Namespace) -> None:
    """Run the paper's protocol into --out (resumable) and write its report."""
    from puma_env.distributed import cluster_for
    from puma_env.reproduction.reproduce import FULL, QUICK, reproduce

    protocol = FULL if args.full else QUICK
    if args.generations is not None:
        protocol = dataclasses.replace(protocol, ga_generations=args.generations)
    if args.max_evals is not None:
        protocol = dataclasses.replace(protocol, evals=args.max_evals)
    out = args.out or DEFAULT_REPRODUCE_OUT
    common.check_run_directory(out, "reproduce", args)
    with cluster_for(args.scheduler) as cluster:
        reproduce(out, protocol=protocol, seeds=args.seeds, tune_on=args.tune_on, resume=args.resume,
                  overwrite=args.overwrite, quiet=args.quiet, nthread=args.nthread, videos=args.videos,
                  command=" ".join([PROG, *args.argv]), cluster=cluster, preset=args.preset,
                  feedforward=args.feedforward, scenario=scenario_options(args),
                  **({} if args.observer is None else {"observer": args.observer}))
    print(f"wrote {out}/REPORT.md with its tables, figures{' and videos' if args.videos else ''}")
