"""`puma560 tune`: tune the controller's gains with one method, print the result and, with --out, write the run."""

from __future__ import annotations

import argparse
import json

import numpy as np

from puma_env.cli import common
from puma_env.cli.options import Command, Groups
from puma_env.episodes.setup import ROBUST, describe_scenario
from puma_env.scenario_args import parse_scenario, scenario_options, scenario_set
from tuners import METHODS

WORST_FIGURES = {"ms": "Ms, max sensitivity |S|", "phase_margin_deg": "deg", "peak_voltage": "V, armature"}
"""The tuned loops' figures the summary prints, the worst joint's each (`Analysis.worst`), with what they are
and their units."""


def add(command: Command, groups: Groups) -> None:
    """The `tune` command."""
    g = groups
    tune = command("tune", run, "tune the controller's gains (the PID's 18 by default) with one method (budget "
                   "default: the paper's GA protocol)", g.scenario, g.preset, g.controller, g.feedforward, g.seed,
                   g.budget, g.run, g.compute, g.cluster)
    tune.add_argument("--method", required=True, choices=list(METHODS),
                      help="the tuning method (docs: the tuners); ga-gps is the paper's best")
    several = tune.add_argument_group("several scenarios at once (a real arm carries different tools)")
    several.add_argument("--scenario", action="append", default=[], type=parse_scenario, metavar='"KEY=VALUE ..."',
                         help="a scenario to tune over, laid over the flags above (repeat it: --scenario payload=0 "
                              "--scenario payload=2.5); keys: payload, mass_scale, friction_scale, duration, height, "
                              "trajectory, disturbance and those of --option")
    several.add_argument("--robust", choices=ROBUST, default="sum",
                         help="the objective over the scenarios: the sum of their ITSE (default) or the worst")


def run(args: argparse.Namespace) -> None:
    """Tune, print the result, its scores on the four scenarios and, with --out, write the run and its analysis."""
    from puma_env.distributed import cluster_for
    from puma_env.reproduction.tuning import tune

    common.check_controller(args)
    if args.out is None and (args.resume or args.overwrite):
        raise ValueError(f"{'--resume' if args.resume else '--overwrite'} needs the run directory --out")
    common.check_run_directory(args.out, "tune", args)
    scenario = scenario_options(args)
    trajectory = scenario.pop("trajectory")
    with cluster_for(args.scheduler) as cluster:
        run = tune(args.method, trajectory, args.disturbance, seed=args.seed, max_evals=args.max_evals,
                   generations=args.generations, out=args.out, resume=args.resume, overwrite=args.overwrite,
                   quiet=args.quiet, nthread=args.nthread, cluster=cluster, preset=args.preset,
                   **common.feedforward(args), **common.controller(args), scenarios=scenario_set(args),
                   robust=args.robust, **scenario)
    r = run.result
    print(f"{r.method}: best ITSE {r.fun:.6g} after {r.nfev} episodes, {r.nit} iterations, "
          f"{r.wall_time:.1f} s ({r.message})")
    order = "kp1..kp6, ki1..ki6, kd1..kd6" if args.controller == "pid" else "wn1..wn6, zeta1..zeta6"
    print(f"gains [{order}]:", np.array2string(r.x, precision=4, max_line_width=120))
    if "ms" in r.extra:
        print(f"Ms per joint loop (bound {r.extra['ms_bound']:g}):", np.array2string(np.array(r.extra["ms"]),
                                                                                     precision=4))
    with_ff = "" if args.feedforward is None else f", {args.feedforward} feedforward"
    with_ff += "" if args.observer is None else f", observer {args.observer}"
    with_ff += "" if args.controller == "pid" else f", {args.controller}"
    with_ff += f", {describe_scenario(scenario)}" if scenario else ""
    common.print_scores(f"tuned gains on the paper's four scenarios ({args.preset} preset{with_ff}):", run.scenarios)
    if args.out:
        _write_analysis(run.result.x, trajectory, args, scenario)
        print(f"wrote {args.out}/gains.json, history.csv, scenarios.csv, convergence.png, analysis.json")


def _write_analysis(gains: np.ndarray, trajectory: object, args: argparse.Namespace, scenario: dict) -> None:
    """analysis.json beside a tuned run's gains.json: the tuned gains in control terms on the tuning scenario."""
    from pathlib import Path

    from puma_env.episodes.analysis import analyze
    from puma_env.rundir import write_text

    result = analyze(gains, trajectory, args.disturbance, preset=args.preset, **common.controller(args),
                     **common.feedforward(args), **scenario)
    write_text(Path(args.out) / "analysis.json", json.dumps(result.to_json(), indent=2) + "\n")
    worst = ", ".join(f"{name} {value:.4g} ({what})" for name, what in WORST_FIGURES.items()
                      if (value := result.worst(name)) is not None)
    print(f"the tuned loops' worst joint: {worst}")
