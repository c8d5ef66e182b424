"""The `puma560` command: info, tune, evaluate, analyze, render, train, reproduce, bench.

Exit codes: 0 done; 1 a runtime error, printed as one line `puma560: error: <what> (<where>)`; 2 an
argument error, with the usage (argparse's); 130 interrupted by SIGINT (Ctrl-C) and 143 by SIGTERM, after
which `tune` and `reproduce` print the command that resumes the run.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import logging
import re
import signal
import sys
import threading
from collections.abc import Callable, Iterator

import mujoco
import numpy as np

from puma_env.envs.policies import ALGOS
from puma_env.envs.render import MAX_HEIGHT, MAX_WIDTH
from puma_env.episodes.controllers import CONTROLLERS, load_gains
from puma_env.episodes.feedforward import FEEDFORWARDS
from puma_env.episodes.presets import PRESETS
from puma_env.episodes.randomization import MODEL_ERROR
from puma_env.episodes.randomization import PARAMETERS as RANDOMIZED
from puma_env.episodes.randomization import UNITS as RANDOMIZED_UNITS
from puma_env.episodes.scenarios import SCENARIOS
from puma_env.episodes.setup import ROBUST, describe_scenario, options_record
from puma_env.episodes.tracking import ACTION_MODES, OBSERVATIONS
from puma_env.episodes.trajectories import NAMED as TRAJECTORIES
from puma_env.model import kinematics, params
from puma_env.model.load import load_model
from puma_env.rundir import run_kind
from puma_env.scenario_args import (
    ArgumentGroup,
    add_scenario_arguments,
    parse_scenario,
    positive_number,
    scenario_options,
    scenario_set,
)
from tuners import METHODS

PROG = "puma560"
log = logging.getLogger(PROG)
RUNTIME_ERRORS = (ValueError, RuntimeError, OSError)
"""What a command may raise for a person to act on: printed as one line, exit code 1."""
DEFAULT_REPRODUCE_OUT = "results"
SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")
"""The schemes of a `--scheduler` address: Dask distributed's network protocols."""


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived while a command ran."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


# -- option groups shared by the commands (argparse parents); add shared options here -------------------

def _integer(minimum: int) -> Callable[[str], int]:
    """A parser of whole numbers >= minimum, 1 (positive) or 0 (non-negative)."""
    what = "a positive integer" if minimum > 0 else "a non-negative integer"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be {what}, got {value}")
        return value
    return parse


_positive_int, _non_negative_int = _integer(1), _integer(0)
_positive_float = positive_number


def _at_most(limit: int) -> Callable[[str], int]:
    """A positive integer up to `limit` (px of the off-screen buffer)."""
    def parse(text: str) -> int:
        value = _positive_int(text)
        if value > limit:
            raise argparse.ArgumentTypeError(f"must lie in 1..{limit} (the model's off-screen buffer), got {value}")
        return value
    return parse


def _scheduler(text: str) -> str:
    """`--scheduler`'s form, checked before any work starts (a malformed address would otherwise wait for a
    connection timeout): SCHEME://HOST:PORT with a scheme Dask speaks, or local:N."""
    from puma_env.distributed.cluster import LOCAL_PREFIX

    local = re.fullmatch(rf"{LOCAL_PREFIX}(\d+)", text)
    if local and int(local.group(1)) >= 1:
        return text
    address = re.fullmatch(r"([a-z]+)://(\[[0-9a-fA-F:.]+\]|[A-Za-z0-9._-]+):(\d{1,5})", text)
    if address and address.group(1) in SCHEDULER_SCHEMES and 1 <= int(address.group(3)) <= 65535:
        return text
    raise argparse.ArgumentTypeError(f"must be SCHEME://HOST:PORT with SCHEME one of {', '.join(SCHEDULER_SCHEMES)} "
                                     f"(e.g. tcp://127.0.0.1:8786) or {LOCAL_PREFIX}N with N >= 1 worker processes, "
                                     f"got {text!r}")


def _video(text: str) -> str:
    from puma_env.envs.video import check_video_path

    try:
        check_video_path(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return text


def _ranges(spec: dict[str, tuple[float, float]]) -> str:
    return ", ".join(f"{name} {low:g}-{high:g} {RANDOMIZED_UNITS[name]}" for name, (low, high) in spec.items())


def _randomize(text: str) -> dict[str, tuple[float, float]]:
    from puma_env.episodes.randomization import parse_randomize

    try:
        return parse_randomize(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _parent(title: str) -> tuple[argparse.ArgumentParser, ArgumentGroup]:
    parser = argparse.ArgumentParser(add_help=False)
    return parser, parser.add_argument_group(title)


def _scenario_options(plane_height: bool = True) -> argparse.ArgumentParser:
    parser, group = _parent("scenario")
    add_scenario_arguments(group, plane_height=plane_height)
    group.add_argument("--disturbance", action="store_true", help="with the paper's disturbance torque")
    return parser


def _arm_options() -> argparse.ArgumentParser:
    """The scenario flags but the path and D: for `reproduce`, whose paths are the paper's four."""
    parser, group = _parent("scenario (laid over every episode; the paths are the paper's, --tune-on picks one)")
    add_scenario_arguments(group, trajectory=False)
    return parser


def _preset_options() -> argparse.ArgumentParser:
    parser, group = _parent("preset")
    group.add_argument("--preset", default="paper", choices=PRESETS,
                       help="the episode: the paper's experiment (default) or the servo loop of the real arm, "
                            "with its search box and k0 (docs/hardware.md)")
    return parser


def _feedforward_options() -> argparse.ArgumentParser:
    parser, group = _parent("model-based control")
    group.add_argument("--feedforward", choices=FEEDFORWARDS,
                       help="add the nominal model's inverse-dynamics voltages along the path to the PID's "
                            "(docs/episodes.md; default: the PID alone)")
    return parser


def _controller_options() -> argparse.ArgumentParser:
    parser, group = _parent("controller")
    group.add_argument("--controller", choices=CONTROLLERS, default="pid",
                       help="the paper's PID (default; gains [kp1..6, ki1..6, kd1..6]) or computed torque on the "
                            "nominal model (gains [wn1..6, zeta1..6]; docs/episodes.md)")
    return parser


def _controller(args: argparse.Namespace) -> dict:
    """The episode option of `--controller`, only when not the PID (so that runs without it keep their identity)."""
    return {} if args.controller == "pid" else {"controller": args.controller}


def _check_controller(args: argparse.Namespace) -> None:
    """`--feedforward` with `--controller`, refused before any episode runs."""
    if args.feedforward is not None and args.controller != "pid":
        raise ValueError(f"--feedforward {args.feedforward} adds to the PID's voltages: it does not go with "
                         f"--controller {args.controller}, which computes its own model torques")


def _feedforward(args: argparse.Namespace) -> dict:
    """The episode option of `--feedforward`, only when given (so that runs without it keep their identity)."""
    return {} if args.feedforward is None else {"feedforward": args.feedforward}


def _seed_options(default: int | None = 0) -> argparse.ArgumentParser:
    """`--seed`; each call makes its own action, so one command's default does not become another's."""
    parser, group = _parent("randomness")
    group.add_argument("--seed", type=_non_negative_int, default=default,
                       help="same seed, same result at any thread count"
                            + (" (default: 0, or a resumed run's own)" if default is None else ""))
    return parser


def _budget_options() -> argparse.ArgumentParser:
    parser, group = _parent("budget (a run stops at the first one reached)")
    group.add_argument("--max-evals", type=_positive_int, help="episode budget of a method")
    group.add_argument("--generations", type=_positive_int, help="iteration budget (generations of a GA)")
    return parser


def _run_options() -> argparse.ArgumentParser:
    parser, group = _parent("run directory (one run per directory)")
    group.add_argument("--out", help="the run directory")
    flags = group.add_mutually_exclusive_group()
    flags.add_argument("--resume", action="store_true", help="continue the run that --out holds")
    flags.add_argument("--overwrite", action="store_true",
                       help="start over: the run that --out holds is first moved aside to <out>.<timestamp>")
    return parser


def _compute_options() -> argparse.ArgumentParser:
    parser, group = _parent("compute")
    group.add_argument("--nthread", type=_positive_int, help="simulation threads (default: all cores)")
    return parser


def _cluster_options() -> argparse.ArgumentParser:
    parser, group = _parent("cluster")
    group.add_argument("--scheduler", metavar="ADDRESS", type=_scheduler,
                       help="run the episodes on the Dask scheduler at ADDRESS (tcp://host:8786, tls://...), "
                            "or local:N for N worker processes on this machine (default: Dask's "
                            "scheduler-address setting, e.g. DASK_SCHEDULER_ADDRESS; without one, here)")
    return parser


def _log_options() -> argparse.ArgumentParser:
    parser, group = _parent("messages")
    group.add_argument("--quiet", action="store_true", help="no progress lines, only warnings and errors")
    return parser


# -- the commands ---------------------------------------------------------------------------------------

def _info(_: argparse.Namespace) -> None:
    """Load the model and print the figures a user checks first."""
    model = load_model()
    data = mujoco.MjData(model)
    print(f"PUMA 560, MuJoCo {mujoco.__version__}: nq={model.nq} nu={model.nu} na={model.na} "
          f"timestep={model.opt.timestep * 1e3:g} ms, integrator Euler")
    print(f"total mass {model.body_subtreemass[0]:.3f} kg (links 2-6 as published)")
    print("joint  limits (deg)        armature (kg m2)  damping (N m s)  gear")
    for j in range(params.NJOINTS):
        lo, hi = np.rad2deg(model.jnt_range[j])
        print(f"{j + 1:>5}  {lo:7.1f} .. {hi:6.1f}   {model.dof_armature[j]:14.4f}  "
              f"{model.dof_damping[j]:15.4f}  {model.actuator_gear[j, 0]:6.2f}")
    print("motor  R (ohm)  L/R (ms)  stall torque (N m/V)  no-load speed (rad/s/V)")
    for j, m in enumerate(params.MOTORS):
        print(f"{j + 1:>5}  {m.R:7.2f}  {m.L / m.R * 1e3:8.2f}  {m.N * m.Km / m.R:20.3f}  {1 / (m.Ke * m.N):23.4f}")
    for name, q in params.NAMED_POSES.items():
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        tool = kinematics.fkine(q)[:3, 3]
        print(f"{name}: tool at {np.array2string(tool, precision=4)} m, gravity torque "
              f"{np.array2string(data.qfrc_bias, precision=2)} N m")


def _print_scores(label: str, scores: dict) -> None:
    print(f"{label}")
    print(f"{'scenario':14s} {'ITSE':>12s} {'ISEX':>10s} {'ISEY':>10s}")
    for name, s in scores.items():
        flag = "  diverged" if s.diverged[0] else ""
        print(f"{name:14s} {s.itse[0]:12.6g} {s.isex[0]:10.5g} {s.isey[0]:10.5g}{flag}")


def _check_run_directory(out: str | None, kind: str, args: argparse.Namespace) -> None:
    """Refuse, before any work, an --out that holds another command's run, and a --resume with no run to
    continue (the run directory's own rules, `puma_env.rundir`, come after)."""
    if out is None:
        return
    held = run_kind(out)
    if held not in (None, kind) and not args.overwrite:
        raise ValueError(f"--out holds a {held} run, not a {kind} run: choose another --out, or --overwrite to move "
                         f"that run aside ({out})")
    if args.resume and held is None:
        raise ValueError(f"--resume: there is no {kind} run here to continue; start one without --resume ({out})")


def _tune(args: argparse.Namespace) -> None:
    from puma_env.distributed import cluster_for
    from puma_env.reproduction.tuning import tune

    _check_controller(args)
    if args.out is None and (args.resume or args.overwrite):
        raise ValueError(f"{'--resume' if args.resume else '--overwrite'} needs the run directory --out")
    _check_run_directory(args.out, "tune", args)
    scenario = scenario_options(args)
    trajectory = scenario.pop("trajectory")
    with cluster_for(args.scheduler) as cluster:
        run = tune(args.method, trajectory, args.disturbance, seed=args.seed, max_evals=args.max_evals,
                   generations=args.generations, out=args.out, resume=args.resume, overwrite=args.overwrite,
                   quiet=args.quiet, nthread=args.nthread, cluster=cluster, preset=args.preset, **_feedforward(args),
                   **_controller(args), scenarios=scenario_set(args), robust=args.robust, **scenario)
    r = run.result
    print(f"{r.method}: best ITSE {r.fun:.6g} after {r.nfev} episodes, {r.nit} iterations, "
          f"{r.wall_time:.1f} s ({r.message})")
    order = "kp1..kp6, ki1..ki6, kd1..kd6" if args.controller == "pid" else "wn1..wn6, zeta1..zeta6"
    print(f"gains [{order}]:", np.array2string(r.x, precision=4, max_line_width=120))
    if "ms" in r.extra:
        print(f"Ms per joint loop (bound {r.extra['ms_bound']:g}):", np.array2string(np.array(r.extra["ms"]),
                                                                                     precision=4))
    with_ff = "" if args.feedforward is None else f", {args.feedforward} feedforward"
    with_ff += "" if args.controller == "pid" else f", {args.controller}"
    with_ff += f", {describe_scenario(scenario)}" if scenario else ""
    _print_scores(f"tuned gains on the paper's four scenarios ({args.preset} preset{with_ff}):", run.scenarios)
    if args.out:
        _write_analysis(run.result.x, trajectory, args, scenario)
        print(f"wrote {args.out}/gains.json, history.csv, scenarios.csv, convergence.png, analysis.json")


def _write_analysis(gains: np.ndarray, trajectory: object, args: argparse.Namespace, scenario: dict) -> None:
    """analysis.json beside a tuned run's gains.json: the tuned gains in control terms on the tuning scenario."""
    from pathlib import Path

    from puma_env.episodes.analysis import analyze
    from puma_env.rundir import write_text

    result = analyze(gains, trajectory, args.disturbance, preset=args.preset, **_controller(args),
                     **_feedforward(args), **scenario)
    write_text(Path(args.out) / "analysis.json", json.dumps(result.to_json(), indent=2) + "\n")
    worst = ", ".join(f"{name} {value:.4g}" for name in ("ms", "phase_margin_deg", "peak_voltage")
                      if (value := result.worst(name)) is not None)
    print(f"the tuned loops' worst joint: {worst}")


def _evaluate(args: argparse.Namespace) -> None:
    from puma_env.distributed import cluster_for
    from puma_env.episodes.engine import Episode

    if args.policy is not None:
        return _evaluate_policy(args)
    if args.gains is None:
        raise ValueError("evaluate needs --gains (a gain set) or --policy (a policy directory of `train`)")
    _check_controller(args)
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
    with cluster_for(args.scheduler) as cluster:
        def scores(**options: object) -> dict:
            return {name: Episode(trajectory=t, disturbance=d, preset=args.preset, **_controller(args), **scenario,
                                  **options).run(gains, cluster=cluster) for name, (t, d) in scenarios.items()}

        plain = scores()
        with_ff = scores(**_feedforward(args)) if args.feedforward else None
    where = f", {describe_scenario(scenario)}" if scenario else ""
    if with_ff is None:
        controller = "" if args.controller == "pid" else f", {args.controller}"
        _print_scores(f"gains {args.gains}, {args.preset} preset{controller}{where}:", plain)
    else:
        _print_beside(f"gains {args.gains}, {args.preset} preset{where}: the PID alone and with the {args.feedforward} "
                      "feedforward (ratio: ITSE with / ITSE alone):", plain, with_ff)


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


def _print_beside(label: str, plain: dict, with_ff: dict) -> None:
    print(label)
    print(f"{'scenario':14s} {'ITSE PID':>12s} {'ITSE +FF':>12s} {'ratio':>8s} {'ISEX PID':>10s} {'ISEX +FF':>10s} "
          f"{'ISEY PID':>10s} {'ISEY +FF':>10s}")
    for name, a in plain.items():
        b = with_ff[name]
        flag = "".join(f"  diverged{tag}" for tag, s in (("", a), (" with FF", b)) if s.diverged[0])
        print(f"{name:14s} {a.itse[0]:12.6g} {b.itse[0]:12.6g} {b.itse[0] / a.itse[0]:8.3g} {a.isex[0]:10.5g} "
              f"{b.isex[0]:10.5g} {a.isey[0]:10.5g} {b.isey[0]:10.5g}{flag}")


def _render(args: argparse.Namespace) -> None:
    from puma_env.envs.video import controller_label, render_episodes

    specs = ["untuned" if args.gains is None else args.gains] if args.compare is None else args.compare.split(",")
    if args.compare is not None and (len(specs) < 2 or "" in specs):
        raise ValueError(f"--compare needs two or more gain sets separated by commas, got {args.compare!r}")
    gains = [load_gains(spec, args.preset) for spec in specs]
    controllers = dict(zip([controller_label(spec, args.preset) for spec in specs], gains, strict=True))
    if len(controllers) < len(specs):
        raise ValueError(f"--compare names a gain set twice: {args.compare}")
    scenario = scenario_options(args)
    if "height" in scenario:
        scenario["plane_height"] = scenario.pop("height")
    infos = render_episodes(args.out, controllers, scenario.pop("trajectory"), args.disturbance, width=args.width,
                            height=args.height, fps=args.fps, camera=args.camera, preset=args.preset,
                            **_feedforward(args), **scenario)
    for label, info in infos.items():
        print(f"{label}: ITSE {info['itse']:.6g}, ISEX {info['isex']:.5g}, ISEY {info['isey']:.5g}")
    print(f"wrote {args.out}: {next(iter(infos.values()))['frames']} frames")


def _print_policy_scores(scores: dict) -> None:
    width = max(34, *map(len, scores))
    print(f"{'controller':{width}s} {'ITSE':>12s} {'ISEX':>10s} {'ISEY':>10s}")
    for label, s in scores.items():
        flag = "  diverged" if s["diverged"] else ""
        print(f"{label:{width}s} {s['itse']:12.6g} {s['isex']:10.5g} {s['isey']:10.5g}{flag}")


def _train(args: argparse.Namespace) -> None:
    from puma_env.envs.train import train

    _check_run_directory(args.out, "train", args)
    options = {} if args.voltage_scale is None else {"voltage_scale": args.voltage_scale}
    if args.observation is not None:
        options["observation"] = args.observation
    if args.randomize is not None:
        options["randomize"] = args.randomize
    scenario = scenario_options(args)
    summary = train(args.algo, args.action_mode, args.timesteps, trajectory=scenario.pop("trajectory"),
                    disturbance=args.disturbance, seed=args.seed, out=args.out, base_gains=args.base_gains,
                    resume=args.resume, overwrite=args.overwrite, eval_freq=args.eval_freq, nthread=args.nthread,
                    quiet=args.quiet, preset=args.preset, **options, **_feedforward(args), **scenario)
    _print_policy_scores(summary["scores"])
    print(f"wrote {args.out}/policy.npz, obs_rms.npz, policy.json, base_gains.json, progress.csv and "
          f"evaluation.json")


def _evaluate_policy(args: argparse.Namespace) -> None:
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
    _print_policy_scores(scores)


def _analyze(args: argparse.Namespace) -> None:
    from puma_env.episodes.analysis import analyze
    from puma_env.reproduction.figures import effort_plot, loop_plots
    from puma_env.rundir import write_text

    _check_controller(args)
    gains = load_gains(args.gains, args.preset, args.controller)
    scenario = scenario_options(args)
    result = analyze(gains, scenario.pop("trajectory"), args.disturbance, preset=args.preset, **_controller(args),
                     **_feedforward(args), **scenario)
    print(f"gains {args.gains} on {result.scenario['trajectory']}{'+D' if args.disturbance else ''}, "
          f"{args.preset} preset{', ' + describe_scenario(scenario) if scenario else ''}: ITSE {result.itse:.6g}")
    print(result.table())
    if args.json:
        write_text(args.json, json.dumps(result.to_json(), indent=2) + "\n")
        print(f"wrote {args.json}")
    if args.plots:
        if not result.curves:
            print(f"no loop plots: the {args.controller} controller's loops are not the PID's linear loops")
        for path in [*loop_plots(result, args.plots), effort_plot(result, args.plots)]:
            print(f"wrote {path}")


def _reproduce(args: argparse.Namespace) -> None:
    from puma_env.distributed import cluster_for
    from puma_env.reproduction.reproduce import FULL, QUICK, reproduce

    protocol = FULL if args.full else QUICK
    if args.generations is not None:
        protocol = dataclasses.replace(protocol, ga_generations=args.generations)
    if args.max_evals is not None:
        protocol = dataclasses.replace(protocol, evals=args.max_evals)
    out = args.out or DEFAULT_REPRODUCE_OUT
    _check_run_directory(out, "reproduce", args)
    with cluster_for(args.scheduler) as cluster:
        reproduce(out, protocol=protocol, seeds=args.seeds, tune_on=args.tune_on, resume=args.resume,
                  overwrite=args.overwrite, quiet=args.quiet, nthread=args.nthread, videos=args.videos,
                  command=" ".join([PROG, *args.argv]), cluster=cluster, preset=args.preset,
                  feedforward=args.feedforward, scenario=scenario_options(args))
    print(f"wrote {out}/REPORT.md with its tables, figures{' and videos' if args.videos else ''}")


def _bench_problems(_: argparse.Namespace) -> None:
    from puma_env.benchmark import problem, problems
    from tuners.runtime_report import markdown_table

    rows = []
    for name in problems():
        with problem(name) as p:
            bound = "none" if p.ms_bound is None else f"Ms <= {p.ms_bound:g} per joint"
            rows.append([name, p.dimension, bound, p.f_best, p.f_best_source])
    print("\n".join(markdown_table(["problem", "dimension", "constraint", "f_best", "f_best source"], rows)))


def _bench_compare(args: argparse.Namespace) -> None:
    from puma_env.benchmark import compare

    comparison = compare(args.runs, args.problem, args.out, *([args.archive] if args.archive else []))
    print(f"{comparison.problem}: ERT in evaluations (episodes) to f_best·(1 + ε)")
    print(comparison.table)
    if comparison.beaten:
        print(f"a compared run beat the problem's f_best: the targets are relative to its value "
              f"{comparison.rows[0][3]}")
    print(f"wrote {comparison.csv} and {comparison.ecdf}")


def build_parser() -> argparse.ArgumentParser:
    """The `puma560` argument parser: commands built from the shared option groups."""
    scenario, seed, budget, preset = _scenario_options(), _seed_options(), _budget_options(), _preset_options()
    framed_scenario = _scenario_options(plane_height=False)  # render: its --height is the frame's
    arm = _arm_options()
    run, compute, cluster, messages = _run_options(), _compute_options(), _cluster_options(), _log_options()
    feedforward, controller = _feedforward_options(), _controller_options()
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)

    def command(name: str, func: object, help: str, *parents: argparse.ArgumentParser) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help, description=help, parents=[*parents, messages])
        p.set_defaults(func=func)
        return p

    command("info", _info, "load the model and print its key figures")

    tune = command("tune", _tune, "tune the controller's gains (the PID's 18 by default) with one method (budget "
                   "default: the paper's GA protocol)", scenario, preset, controller, feedforward, seed, budget, run,
                   compute, cluster)
    tune.add_argument("--method", required=True, choices=list(METHODS))
    several = tune.add_argument_group("several scenarios at once (a real arm carries different tools)")
    several.add_argument("--scenario", action="append", default=[], type=parse_scenario, metavar='"KEY=VALUE ..."',
                         help="a scenario to tune over, laid over the flags above (repeat it: --scenario payload=0 "
                              "--scenario payload=2.5); keys: payload, mass_scale, friction_scale, duration, height, "
                              "trajectory, disturbance and those of --option")
    several.add_argument("--robust", choices=ROBUST, default="sum",
                         help="the objective over the scenarios: the sum of their ITSE (default) or the worst")

    ev = command("evaluate", _evaluate, "print ITSE, ISEX, ISEY of a gain set (with --feedforward: beside the PID "
                 "alone), or of a policy beside its base PID", controller, feedforward, cluster)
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

    render = command("render", _render, "write an MP4 of an episode: the arm on the desired path, the path's plane "
                     "in mm, time and running ITSE", framed_scenario, preset, feedforward)
    gain_sets = render.add_mutually_exclusive_group()
    gain_sets.add_argument("--gains", help="'untuned' (default), 'table1' or a gains.json from `tune`")
    gain_sets.add_argument("--compare", metavar="GAINS,GAINS[,...]",
                           help="two or more gain sets (as --gains), side by side on one time base")
    render.add_argument("--out", default="episode.mp4", type=_video, help="the MP4 to write (.mp4)")
    render.add_argument("--width", type=_at_most(MAX_WIDTH), default=640,
                        help=f"of each controller's picture, px (up to {MAX_WIDTH})")
    render.add_argument("--height", type=_at_most(MAX_HEIGHT), default=480, help=f"px (up to {MAX_HEIGHT})")
    render.add_argument("--fps", type=_positive_int, default=30)
    render.add_argument("--camera", default="path", help="'path' (the path and the arm's end), 'workspace' (the "
                        "whole arm) or 'free'")

    tr = command("train", _train, "train a Stable-Baselines3 policy on the batched simulation (needs the 'rl' "
                 "extra; settings: puma_env/envs/hyperparams.json)", scenario, preset, feedforward,
                 _seed_options(default=None), compute)
    tr.add_argument("--algo", default="ppo", choices=ALGOS)
    tr.add_argument("--action-mode", default="residual", choices=ACTION_MODES,
                    help="residual (default): voltages added to the PID at --base-gains; gains: gain scheduling; "
                         "voltage: no PID")
    tr.add_argument("--base-gains", default="tuned",
                    help="the residual's PID: 'tuned' (the preset's best committed gains, default), 'untuned', "
                         "'table1' or a gains.json")
    tr.add_argument("--timesteps", type=_positive_int, default=100_000, help="env steps of the whole run")
    tr.add_argument("--eval-freq", type=_positive_int, help="env steps between evaluations (default: hyperparams)")
    tr.add_argument("--voltage-scale", type=_positive_float, help="volts per unit of action (default: hyperparams)")
    tr.add_argument("--observation", choices=OBSERVATIONS, help="what the policy sees: 'measured' (the servo's "
                    "encoder angle, filtered derivative and integrator; the hardware preset's default) or 'true' "
                    "(the simulated state; the paper preset's default and only choice)")
    tr.add_argument("--randomize", type=_randomize, metavar="RANGES",
                    help="domain randomization, drawn at every reset of a training arm (never in scoring): "
                         f"'model-error' ({_ranges(MODEL_ERROR)}) or NAME=LOW:HIGH[,...] with NAME one of "
                         f"{', '.join(RANDOMIZED)}")
    tr.add_argument("--out", default="runs/sb3", help="the run directory (a policy directory)")
    flags = tr.add_mutually_exclusive_group()
    flags.add_argument("--resume", action="store_true", help="continue the run that --out holds")
    flags.add_argument("--overwrite", action="store_true",
                       help="start over: the run that --out holds is first moved aside to <out>.<timestamp>")

    an = command("analyze", _analyze, "a gain set in control terms: per joint Ms, Mt, gain and phase margins, "
                 "bandwidth, step response and noise gain of the linear loop, and the episode's voltage, current, "
                 "saturation and energy (docs: analysing a controller)", scenario, preset, controller, feedforward)
    an.add_argument("--gains", default="tuned", help="'untuned', 'tuned' (default), 'table1' or a gains.json")
    an.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    an.add_argument("--plots", metavar="DIR", help="write per joint Bode plots of L, |S| and |T| and the step "
                    "response as PNG (for the PID), and the episode's voltage, current and saturation (effort.png)")

    rp = command("reproduce", _reproduce,
                 f"the paper's tables and figures in this model, beside the paper's (--out default: "
                 f"{DEFAULT_REPRODUCE_OUT}; --generations and --max-evals override the mode's GA generations "
                 f"and the other methods' episodes)", arm, preset, feedforward, budget, run, compute, cluster)
    mode = rp.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_true", help="minutes: small budgets, 2 seeds (the default)")
    mode.add_argument("--full", action="store_true", help="the paper's protocol: 500 GA generations, 5 seeds")
    rp.add_argument("--seeds", type=_positive_int, help="seeds per method (default: 2 quick, 5 full)")
    rp.add_argument("--tune-on", default="circle", choices=list(SCENARIOS))
    rp.add_argument("--videos", action=argparse.BooleanOptionalAction, default=True, help="render the MP4 videos")

    bench = sub.add_parser("bench", help="the tuning problems as a benchmark suite for any optimizer (docs: "
                           "benchmark your optimizer)", description="the tuning problems as a benchmark suite")
    bench_sub = bench.add_subparsers(dest="bench_command", required=True, metavar="{problems,compare}")
    listing = bench_sub.add_parser("problems", help="the suite's problems, their constraint and f_best",
                                   parents=[messages])
    listing.set_defaults(func=_bench_problems)
    compared = bench_sub.add_parser("compare", help="ERT table and ECDF of observed runs beside the archive's "
                                    "reference runs", parents=[messages])
    compared.set_defaults(func=_bench_compare)
    compared.add_argument("runs", nargs="+", metavar="RUN_DIR", help="run directories written by "
                          "puma_env.benchmark.observe")
    compared.add_argument("--problem", help="compare the runs of this problem (needed when the runs are of several; "
                          "`puma560 bench problems` lists them)")
    compared.add_argument("--out", default="benchmark-compare",
                          help="directory for ert.csv and the ECDF figure (default: benchmark-compare)")
    compared.add_argument("--archive", help="the reference runs' CSV, as "
                          "benchmarks/archive_runs.py writes it (default: the package's archive)")
    return parser


# -- running a command: messages, errors, signals -------------------------------------------------------

class _Formatter(logging.Formatter):
    """Progress as it is; warnings and errors prefixed with the program's name."""

    def format(self, record: logging.LogRecord) -> str:
        message = super().format(record)
        return message if record.levelno < logging.WARNING else f"{PROG}: {record.levelname.lower()}: {message}"


@contextlib.contextmanager
def _logging(quiet: bool) -> Iterator[None]:
    """The one handler of a command: stderr, INFO and up (WARNING and up with --quiet)."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_Formatter("%(message)s"))
    root = logging.getLogger()
    level = root.level
    root.addHandler(handler)
    root.setLevel(logging.WARNING if quiet else logging.INFO)
    try:
        yield
    finally:
        root.removeHandler(handler)
        root.setLevel(level)


@contextlib.contextmanager
def _interruptible() -> Iterator[None]:
    """SIGINT and SIGTERM raise `Interrupted` (whatever handlers the parent process left us)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum: int, _frame: object) -> None:
        raise Interrupted(signum)

    previous = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def _one_line(err: BaseException) -> str:
    if isinstance(err, OSError) and err.filename is not None:
        return f"{err.strerror} ({err.filename})"
    return " ".join(str(err).split())


def _resume_hint(args: argparse.Namespace) -> str:
    if args.command not in ("tune", "reproduce", "train"):
        return ""
    if args.command == "tune" and not args.out:
        return "; nothing was kept (no --out)"
    if run_kind(args.out or DEFAULT_REPRODUCE_OUT) is None:
        return "; nothing was kept yet: start the command again without --resume"
    argv = [a for a in args.argv if a != "--overwrite"]
    resume = " ".join([PROG, *argv, *([] if "--resume" in argv else ["--resume"])])
    kept = "the last evaluation is" if args.command == "train" else "every finished iteration is"
    return f"; {kept} checkpointed, resume with: {resume}"


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `puma560` console script: 0 when the command is done; otherwise `SystemExit` with the
    exit code of the module docstring, as argparse does for an argument error."""
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    args.argv = argv
    with _logging(args.quiet):
        try:
            with _interruptible():
                args.func(args)
        except KeyboardInterrupt as stop:
            signum = stop.signum if isinstance(stop, Interrupted) else signal.SIGINT
            print(f"{PROG}: interrupted by {signal.Signals(signum).name}{_resume_hint(args)}", file=sys.stderr)
            raise SystemExit(128 + signum) from None
        except RUNTIME_ERRORS as err:
            print(f"{PROG}: error: {_one_line(err)}", file=sys.stderr)
            raise SystemExit(1) from None
    return 0


if __name__ == "__main__":
    sys.exit(main())
