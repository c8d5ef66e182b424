"""`puma560 evaluate`: the scores of a gain set on the paper's scenarios (beside the PID alone with
--feedforward, beside the PID without the observer with --observer), or of a trained policy beside its base PID."""

from __future__ import annotations

import argparse
import logging
from typing import TYPE_CHECKING

from puma_env.cli import common
from puma_env.cli.options import Command, Groups
from puma_env.episodes.controllers import load_gains
from puma_env.episodes.presets import PRESETS
from puma_env.episodes.scenarios import SCENARIOS
from puma_env.episodes.setup import describe_scenario, options_record
from puma_env.episodes.trajectories import NAMED as TRAJECTORIES
from puma_env.scenario_args import add_scenario_arguments, scenario_options

if TYPE_CHECKING:
    import numpy as np

log = logging.getLogger("puma560")


def add(command: Command, groups: Groups) -> None:
    """The `evaluate` command."""
    g = groups
    ev = command("evaluate", run, "print ITSE, ISEX, ISEY of a gain set (with --feedforward: beside the PID "
                 "alone), or of a policy beside its base PID", g.controller, g.feedforward, g.cluster)
    ev.add_argument("--preset", choices=PRESETS,
                    help="the episode's preset (default: paper for --gains, the policy's own for --policy)")
    what = ev.add_mutually_exclusive_group(required=True)
    what.add_argument("--gains", help="'untuned', 'tuned', 'table1' or a gains.json from `tune`")
    what.add_argument("--policy", metavar="DIR",
                      help="a policy directory of `train` (policy.npz, obs_rms.npz, base_gains.json): scored "
                           "beside its base PID, on its own scenario unless --trajectory/--disturbance/--preset")
    ev_scenario = ev.add_argument_group("scenario (default: the paper's four for --gains, the policy's own for "
                                        "--policy)")
    add_scenario_arguments(ev_scenario, trajectory_default=None, extra_trajectories=("all",))
    ev_scenario.add_argument("--disturbance", action=argparse.BooleanOptionalAction, default=None,
                             help="only with (--disturbance) or without (--no-disturbance); default both")


def run(args: argparse.Namespace) -> None:
    """Score a gain set on the paper's scenarios (or the path given), or a policy beside its base."""
    from puma_env.distributed import cluster_for
    from puma_env.episodes.engine import Episode

    if args.policy is not None:
        return _policy(args)
    if args.gains is None:
        raise ValueError("evaluate needs --gains (a gain set) or --policy (a policy directory of `train`)")
    common.check_controller(args)
    args.preset = args.preset or "paper"
    gains = load_gains(args.gains, args.preset, args.controller)
    scenario = scenario_options(args)
    _warn_if_tuned_otherwise(args, scenario)
    trajectory = scenario.pop("trajectory", None) or "all"
    if isinstance(trajectory, str):
        scenarios = {name: (t, d) for name, (t, d) in SCENARIOS.items()
                     if trajectory in (t, "all") and args.disturbance in (None, d)}
    else:
        scenarios = {f"{trajectory.name}{'+D' if d else ''}": (trajectory, d) for d in (False, True)
                     if args.disturbance in (None, d)}
    additions = common.feedforward(args)
    observed = args.observer is not None
    with cluster_for(args.scheduler) as cluster:
        def scores(gain_set: np.ndarray, **options: object) -> dict:
            return {name: Episode(trajectory=t, disturbance=d, preset=args.preset, **common.controller(args),
                                  **scenario, **options).run(gain_set, cluster=cluster)
                    for name, (t, d) in scenarios.items()}

        # With the observer, its own side runs with the gains tuned with it ('tuned': the observer's set).
        base = scores(gains, **({k: v for k, v in additions.items() if k != "observer"} if observed else {}))
        added = scores(load_gains(args.gains, args.preset, args.controller, args.observer) if observed else gains,
                       **additions) if additions else None
    where = f", {describe_scenario(scenario)}" if scenario else ""
    if added is None:
        controller = "" if args.controller == "pid" else f", {args.controller}"
        common.print_scores(f"gains {args.gains}, {args.preset} preset{controller}{where}:", base)
    elif observed:
        with_ff = f" with the {args.feedforward} feedforward" if args.feedforward else ""
        _print_beside(f"gains {args.gains}, {args.preset} preset{where}: the PID{with_ff}, without and with the "
                      f"observer {args.observer} (ratio: ITSE with / ITSE without):", base, added,
                      ("", "+DOB" if args.observer.startswith("dob") else "+orc"), "the observer")
    else:
        _print_beside(f"gains {args.gains}, {args.preset} preset{where}: the PID alone and with the {args.feedforward} "
                      "feedforward (ratio: ITSE with / ITSE alone):", base, added, ("PID", "+FF"), "FF")


def _warn_if_tuned_otherwise(args: argparse.Namespace, scenario: dict) -> None:
    """A warning for each way in which a run's gains.json says its gains were tuned otherwise than they are
    scored here: another preset, controller, feedforward or scenario (payload, path, ...)."""
    from puma_env.episodes.gains import recorded_tuning

    recorded = recorded_tuning(args.gains)
    if recorded is None:
        return
    asked = {"preset": args.preset, "controller": args.controller, "feedforward": args.feedforward}
    for name, value in asked.items():
        if name in recorded and recorded[name] != value:
            log.warning("%s was tuned with %s %s, scored here with %s %s", args.gains, name, recorded[name], name,
                        value)
    tuned_on = recorded.get("scenario", {})
    here = options_record(scenario)
    for name in sorted(set(tuned_on) | set(here)):
        if name != "trajectory" and tuned_on.get(name) != here.get(name):
            log.warning("%s was tuned with %s %s, scored here with %s %s", args.gains, name,
                        tuned_on.get(name, "(default)"), name, here.get(name, "(default)"))


def _print_beside(label: str, plain: dict, added: dict, columns: tuple[str, str], named: str) -> None:
    """Scores without and with an addition by scenario: `columns` name the two sides ("PID", "+FF"), `named`
    the addition in the flags ("FF": "diverged with FF")."""
    left, right = columns
    print(label)
    print(f"{'scenario':14s} {'ITSE ' + left:>12s} {'ITSE ' + right:>12s} {'ratio':>8s} {'ISEX ' + left:>10s} "
          f"{'ISEX ' + right:>10s} {'ISEY ' + left:>10s} {'ISEY ' + right:>10s}")
    for name, a in plain.items():
        b = added[name]
        flag = "".join(f"  {kind}{where}" for where, s in (("", a), (f" with {named}", b))
                       for kind, hit in (("diverged", s.diverged[0]), ("violated", s.violated[0])) if hit)
        print(f"{name:14s} {a.itse[0]:12.6g} {b.itse[0]:12.6g} {b.itse[0] / a.itse[0]:8.3g} {a.isex[0]:10.5g} "
              f"{b.isex[0]:10.5g} {a.isey[0]:10.5g} {b.isey[0]:10.5g}{flag}")


def _policy(args: argparse.Namespace) -> None:
    from puma_env.envs.saved_policy import load_policy

    policy = load_policy(args.policy)
    if args.trajectory == "all":
        raise ValueError(f"--trajectory with --policy must be one of {', '.join(TRAJECTORIES)} or the path file the "
                         f"policy was trained on (a policy is scored on one path), got {args.trajectory!r}")
    if args.feedforward is not None:
        raise ValueError(f"--feedforward {args.feedforward} goes with --gains: a policy runs with the feedforward "
                         f"it was trained with (policy.json's env_options)")
    scenario = scenario_options(args, defaults=policy.env_options)
    given = {"preset": args.preset, "disturbance": args.disturbance}
    overrides = {**scenario, **{name: value for name, value in given.items() if value is not None}}
    scores = policy.compare(**overrides)
    changed = {k: v for k, v in scenario.items() if k != "trajectory"}
    print(f"policy {args.policy} on {policy.scenario(**overrides)}"
          f"{', ' + describe_scenario(changed) if changed else ''}:")
    common.print_policy_scores(scores)
