"""`puma560 analyze`: a gain set in control terms, per joint, and the figures of its episode."""

from __future__ import annotations

import argparse
import json

from puma_env.cli import common
from puma_env.cli.options import Command, Groups
from puma_env.episodes.controllers import load_gains
from puma_env.episodes.setup import describe_scenario
from puma_env.scenario_args import scenario_options


def add(command: Command, groups: Groups) -> None:
    """The `analyze` command."""
    g = groups
    an = command("analyze", run, "a gain set in control terms: per joint Ms, Mt, gain and phase margins, "
                 "bandwidth, step response and noise gain of the linear loop, and the episode's voltage, current, "
                 "saturation and energy (docs: analysing a controller)", g.scenario, g.preset, g.controller,
                 g.feedforward)
    an.add_argument("--gains", default="tuned", help="'untuned', 'tuned' (default), 'table1' or a gains.json")
    an.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    an.add_argument("--plots", metavar="DIR", help="write per joint Bode plots of L, |S| and |T| and the step "
                    "response as PNG (for the PID), and the episode's voltage, current and saturation (effort.png)")


def run(args: argparse.Namespace) -> None:
    """Print a gain set's figures in control terms; with --json and --plots, write them."""
    from puma_env.episodes.analysis import analyze
    from puma_env.reproduction.figures import effort_plot, loop_plots
    from puma_env.rundir import write_text

    common.check_controller(args)
    gains = load_gains(args.gains, args.preset, args.controller, args.observer)
    scenario = scenario_options(args)
    result = analyze(gains, scenario.pop("trajectory"), args.disturbance, preset=args.preset, **common.controller(args),
                     **common.feedforward(args), **scenario)
    additions = "".join(f", {name} {value}" for name, value in common.feedforward(args).items())
    print(f"gains {args.gains} on {result.scenario['trajectory']}{'+D' if args.disturbance else ''}, "
          f"{args.preset} preset{additions}{', ' + describe_scenario(scenario) if scenario else ''}: "
          f"ITSE {result.itse:.6g}")
    print(result.table())
    if args.json:
        write_text(args.json, json.dumps(result.to_json(), indent=2) + "\n")
        print(f"wrote {args.json}")
    if args.plots:
        if not result.curves:
            print(f"no loop plots: the {args.controller} controller's loops are not the PID's linear loops")
        for path in [*loop_plots(result, args.plots), effort_plot(result, args.plots)]:
            print(f"wrote {path}")
