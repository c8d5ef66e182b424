"""The option groups the commands share (argparse parents) and the parsers of their values.

Each group is made by a function, so that each command gets its own actions (argparse parents share theirs:
one command's default set on a shared action would become another's). Add shared options here.
"""

from __future__ import annotations

import argparse
import re
from collections.abc import Callable
from dataclasses import dataclass

from puma_env.episodes.controllers import CONTROLLERS
from puma_env.episodes.feedforward import FEEDFORWARDS
from puma_env.episodes.presets import PRESETS
from puma_env.episodes.randomization import UNITS as RANDOMIZED_UNITS
from puma_env.scenario_args import ArgumentGroup, add_scenario_arguments, positive_number

SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")
"""The schemes of a `--scheduler` address: Dask distributed's network protocols."""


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


positive_int, non_negative_int = _integer(1), _integer(0)
positive_float = positive_number


def at_most(limit: int) -> Callable[[str], int]:
    """A positive integer up to `limit` (px of the off-screen buffer)."""
    def parse(text: str) -> int:
        value = positive_int(text)
        if value > limit:
            raise argparse.ArgumentTypeError(f"must lie in 1..{limit} (the model's off-screen buffer), got {value}")
        return value
    return parse


def scheduler(text: str) -> str:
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


def video(text: str) -> str:
    from puma_env.envs.video import check_video_path

    try:
        check_video_path(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return text


def ranges(spec: dict[str, tuple[float, float]]) -> str:
    return ", ".join(f"{name} {low:g}-{high:g} {RANDOMIZED_UNITS[name]}" for name, (low, high) in spec.items())


def randomize(text: str) -> dict[str, tuple[float, float]]:
    from puma_env.episodes.randomization import parse_randomize

    try:
        return parse_randomize(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def parent(title: str) -> tuple[argparse.ArgumentParser, ArgumentGroup]:
    parser = argparse.ArgumentParser(add_help=False)
    return parser, parser.add_argument_group(title)


def scenario_group(plane_height: bool = True) -> argparse.ArgumentParser:
    parser, group = parent("scenario")
    add_scenario_arguments(group, plane_height=plane_height)
    group.add_argument("--disturbance", action="store_true", help="with the paper's disturbance torque")
    return parser


def arm_options() -> argparse.ArgumentParser:
    """The scenario flags but the path and D: for `reproduce`, whose paths are the paper's four."""
    parser, group = parent("scenario (laid over every episode; the paths are the paper's, --tune-on picks one)")
    add_scenario_arguments(group, trajectory=False)
    return parser


def preset_options() -> argparse.ArgumentParser:
    parser, group = parent("preset")
    group.add_argument("--preset", default="paper", choices=PRESETS,
                       help="the episode: the paper's experiment (default) or the servo loop of the real arm, "
                            "with its search box and k0 (docs/hardware.md)")
    return parser


def feedforward_options() -> argparse.ArgumentParser:
    parser, group = parent("model-based control")
    group.add_argument("--feedforward", choices=FEEDFORWARDS,
                       help="add the nominal model's inverse-dynamics voltages along the path to the PID's "
                            "(docs/episodes.md; default: the PID alone)")
    group.add_argument("--observer", metavar="dob[:WQ]|oracle",
                       help="a disturbance observer beside the PID: 'dob' (the preset's bandwidths), 'dob:WQ' "
                            "(its bandwidth in rad/s, one or six comma-separated), or 'oracle' (the true "
                            "disturbance cancelled, the bound of any estimate); docs/episodes.md")
    return parser


def controller_options() -> argparse.ArgumentParser:
    parser, group = parent("controller")
    group.add_argument("--controller", choices=CONTROLLERS, default="pid",
                       help="the paper's PID (default; gains [kp1..6, ki1..6, kd1..6]) or computed torque on the "
                            "nominal model (gains [wn1..6, zeta1..6]; docs/episodes.md)")
    return parser








def seed_options(default: int | None = 0) -> argparse.ArgumentParser:
    """`--seed`; each call makes its own action, so one command's default does not become another's."""
    parser, group = parent("randomness")
    group.add_argument("--seed", type=non_negative_int, default=default,
                       help="same seed, same result at any thread count"
                            + (" (default: 0, or a resumed run's own)" if default is None else ""))
    return parser


def budget_options() -> argparse.ArgumentParser:
    parser, group = parent("budget (a run stops at the first one reached)")
    group.add_argument("--max-evals", type=positive_int, help="episode budget of a method")
    group.add_argument("--generations", type=positive_int, help="iteration budget (generations of a GA)")
    return parser


def run_options() -> argparse.ArgumentParser:
    parser, group = parent("run directory (one run per directory)")
    group.add_argument("--out", help="the run directory")
    flags = group.add_mutually_exclusive_group()
    flags.add_argument("--resume", action="store_true", help="continue the run that --out holds")
    flags.add_argument("--overwrite", action="store_true",
                       help="start over: the run that --out holds is first moved aside to <out>.<timestamp>")
    return parser


def compute_options() -> argparse.ArgumentParser:
    parser, group = parent("compute")
    group.add_argument("--nthread", type=positive_int, help="simulation threads (default: all cores)")
    return parser


def cluster_options() -> argparse.ArgumentParser:
    parser, group = parent("cluster")
    group.add_argument("--scheduler", metavar="ADDRESS", type=scheduler,
                       help="run the episodes on the Dask scheduler at ADDRESS (tcp://host:8786, tls://...), "
                            "or local:N for N worker processes on this machine (default: Dask's "
                            "scheduler-address setting, e.g. DASK_SCHEDULER_ADDRESS; without one, here)")
    return parser


def log_options() -> argparse.ArgumentParser:
    parser, group = parent("messages")
    group.add_argument("--quiet", action="store_true", help="no progress lines, only warnings and errors")
    return parser


Command = Callable[..., argparse.ArgumentParser]
"""`command(name, func, help, *parents)`: a command's parser, with its function and the messages group
(`puma_env.cli.build_parser` makes it)."""


@dataclass(frozen=True)
class Groups:
    """The option groups of one parser, each made once and given to the commands that take it."""

    scenario: argparse.ArgumentParser
    framed_scenario: argparse.ArgumentParser
    """The scenario flags with the plane's height as --plane-height only: render's --height is the frame's."""
    arm: argparse.ArgumentParser
    preset: argparse.ArgumentParser
    feedforward: argparse.ArgumentParser
    controller: argparse.ArgumentParser
    seed: argparse.ArgumentParser
    budget: argparse.ArgumentParser
    run: argparse.ArgumentParser
    compute: argparse.ArgumentParser
    cluster: argparse.ArgumentParser
    messages: argparse.ArgumentParser

    @classmethod
    def make(cls) -> Groups:
        """A new set of the groups (a parser's own actions)."""
        return cls(scenario_group(), scenario_group(plane_height=False), arm_options(), preset_options(),
                   feedforward_options(), controller_options(), seed_options(), budget_options(), run_options(),
                   compute_options(), cluster_options(), log_options())
