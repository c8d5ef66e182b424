"""The scenario options of every `puma560` command, parsed in one place into episode options.

A scenario is the arm and the path an episode runs: `--trajectory` (a named
path or a CSV file, `puma_env.episodes.path_files`), `--disturbance`,
`--payload`, `--mass-scale`, `--friction-scale`, `--duration`, `--height`
(`--plane-height`, its other name and the only one where `--height` is the video frame's),
and `--option KEY=VALUE` for any other field of `EpisodeOptions`, read by
the field's type. Only the options given become episode options, so that a
run started without them keeps its identity (its checkpoint still resumes).
"""

from __future__ import annotations

import argparse
import math
import types
import typing
from dataclasses import fields
from typing import Any, Protocol

import numpy as np

from puma_env.episodes.setup import EpisodeOptions
from puma_env.episodes.trajectories import NAMED as TRAJECTORIES

FLAGS = {"payload": "--payload", "mass_scale": "--mass-scale", "friction_scale": "--friction-scale",
         "duration": "--duration", "height": "--height"}
"""The EpisodeOptions fields with a flag of their own."""
PLANE_HEIGHT_DEST = "plane_height"
"""Where `--height` lands in the parsed arguments: apart from the `--height` of the video frame."""
NOT_OPTIONS = ("trajectory", "disturbance", "preset", "feedforward", "controller", "observer", "disturbance_joints")
"""Fields set by flags of their own elsewhere (or, for the joints D acts on, only from Python)."""
OPTION_KEYS = tuple(f.name for f in fields(EpisodeOptions)
                    if f.init and not f.name.startswith("_") and f.name not in (*FLAGS, *NOT_OPTIONS))
"""The keys `--option KEY=VALUE` takes."""
_TYPES = typing.get_type_hints(EpisodeOptions)
_TRUE, _FALSE = ("true", "yes", "on", "1"), ("false", "no", "off", "0")


def _number(low: float, strict: bool, what: str = "must be"):
    """A parser of a finite number >= low (> low if `strict`); `what` begins its messages."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what} a number, got {text!r}") from None
        if not math.isfinite(value) or value < low or (strict and value == low):
            bound = f"above {low:g}" if strict else f"at least {low:g}"
            raise argparse.ArgumentTypeError(f"{what} a finite number {bound}, got {text!r}")
        return value
    return parse


positive_number = _number(0.0, True)
"""A parser of finite numbers above 0 (for any command's flags)."""


def _trajectory(text: str) -> str:
    if text in TRAJECTORIES or text.lower().endswith(".csv"):
        return text
    raise argparse.ArgumentTypeError(f"must be one of {', '.join(TRAJECTORIES)} or a CSV file "
                                     f"(t,x,y,z or t,q1,...,q6), got {text!r}")


class ArgumentGroup(Protocol):
    """What the scenario flags are added to: an `argparse` parser or one of its argument groups."""

    def add_argument(self, *names: str, **settings: Any) -> argparse.Action: ...


def add_scenario_arguments(group: ArgumentGroup, *, trajectory_default: str | None = "circle",
                           extra_trajectories: tuple[str, ...] = (), plane_height: bool = True,
                           trajectory: bool = True) -> None:
    """The scenario flags, into an argument group (`trajectory_default` None: the command chooses;
    `plane_height` False: the plane's height as `--plane-height` only, for the commands whose `--height` is the
    video frame's; `trajectory` False: no `--trajectory`, for a command whose paths are fixed)."""
    names = ", ".join((*TRAJECTORIES, *extra_trajectories))
    if trajectory:
        group.add_argument("--trajectory", default=trajectory_default, metavar="PATH",
                           type=lambda text: text if text in extra_trajectories else _trajectory(text),
                           help=f"the reference path: {names} or a CSV file with a header t,x,y,z (tool positions, "
                                "m; the tool orientation of --option rotation) or t,q1,...,q6 (joint angles, rad), "
                                "times in s from 0 (default: %(default)s)")
    group.add_argument("--payload", type=_number(0.0, False), metavar="KG",
                       help="a point mass at the tool, kg (the PUMA's rated payload is 2.5; default 0)")
    group.add_argument("--mass-scale", type=_number(0.0, True), metavar="F",
                       help="factor on every link's mass and inertia (default 1)")
    group.add_argument("--friction-scale", type=_number(0.0, True), metavar="F",
                       help="factor on every friction term (default 1)")
    group.add_argument("--duration", type=_number(0.0, True), metavar="S",
                       help="episode length, s (default: the whole path; a CSV path's last time)")
    group.add_argument(*(("--height", "--plane-height") if plane_height else ("--plane-height",)),
                       type=_number(-math.inf, False), metavar="M", dest=PLANE_HEIGHT_DEST,
                       help="the named paths' plane above the floor, m (default 0.15)")
    group.add_argument("--option", action="append", default=[], metavar="KEY=VALUE", type=parse_option,
                       help=f"any other episode option: {', '.join(OPTION_KEYS)} (booleans true/false, "
                            "'none' where allowed, arrays as comma-separated numbers, rotation as its 9 numbers "
                            "row by row)")


def parse_option(text: str) -> tuple[str, object]:
    """`KEY=VALUE` as (key, value), the value read by the `EpisodeOptions` field's type."""
    key, sep, raw = text.partition("=")
    key = key.strip().replace("-", "_")
    if not sep:
        raise argparse.ArgumentTypeError(f"takes KEY=VALUE, got {text!r}")
    if key not in OPTION_KEYS:
        own = {**FLAGS, "trajectory": "--trajectory", "disturbance": "--disturbance", "preset": "--preset",
               "feedforward": "--feedforward", "controller": "--controller", "observer": "--observer"}.get(key)
        hint = f"use {own}" if own else f"allowed: {', '.join(OPTION_KEYS)}"
        raise argparse.ArgumentTypeError(f"unknown key {key!r}; {hint}")
    kind = _TYPES[key]
    choices = typing.get_args(kind) if isinstance(kind, types.UnionType) else (kind,)
    raw = raw.strip()
    if type(None) in choices and raw.lower() == "none":
        return key, None
    if key in MATRICES:
        return key, _matrix(key, raw)
    for choice in choices:
        value = _read(raw, choice)
        if value is not None:
            return key, value
    allowed = " or ".join(_describe(c) for c in choices)
    raise argparse.ArgumentTypeError(f"{key}={raw}: expected {allowed}")


MATRICES = {"rotation": (3, 3)}
"""The array options that are matrices: `--option KEY=...` takes their numbers row by row."""


def _matrix(key: str, raw: str) -> np.ndarray:
    """A matrix option from its numbers row by row, checked as the episode checks it."""
    rows, columns = MATRICES[key]
    example = ",".join("1" if i % (columns + 1) == 0 else "0" for i in range(rows * columns))
    try:
        numbers = [float(x) for x in raw.split(",")]
    except ValueError:
        numbers = []
    if len(numbers) != rows * columns:
        raise argparse.ArgumentTypeError(f"{key}={raw}: expected the {rows}x{columns} matrix's {rows * columns} "
                                         f"numbers row by row, comma-separated (e.g. {example})")
    matrix = np.array(numbers).reshape(rows, columns)
    try:
        EpisodeOptions(**{key: matrix})
    except (TypeError, ValueError) as err:
        raise argparse.ArgumentTypeError(f"{key}={raw}: {' '.join(str(err).split())}") from None
    return matrix


def _read(raw: str, kind: object) -> object:
    """raw as a value of `kind`, or None if it is not one."""
    try:
        if kind is bool:
            return True if raw.lower() in _TRUE else False if raw.lower() in _FALSE else None
        if kind is float:
            return float(raw)
        if kind is str:
            return raw
        if kind is np.ndarray:
            return np.array([float(x) for x in raw.split(",")])
        if typing.get_origin(kind) is tuple:
            return tuple(int(x) for x in raw.split(","))
    except ValueError:
        return None
    return None


def _describe(kind: object) -> str:
    return {bool: "true or false", float: "a number", str: "a name", np.ndarray: "comma-separated numbers",
            type(None): "none"}.get(kind, "comma-separated integers")


_NUMBERS = {"payload": (0.0, False), "mass_scale": (0.0, True), "friction_scale": (0.0, True),
            "duration": (0.0, True), "height": (-math.inf, False)}
"""The scenario flags' ranges: (low, whether low itself is excluded)."""


def parse_scenario(text: str) -> dict:
    """`tune --scenario "KEY=VALUE [KEY=VALUE ...]"` as episode options: the keys of the scenario flags
    (payload, mass_scale, friction_scale, duration, height), trajectory (a name or a CSV file), disturbance
    (true/false) and those of `--option`."""
    scenario = {}
    for item in text.split():
        key, sep, raw = item.partition("=")
        key = key.replace("-", "_")
        if not sep:
            raise argparse.ArgumentTypeError(f"takes KEY=VALUE pairs, got {item!r}")
        if key in _NUMBERS:
            scenario[key] = _number(*_NUMBERS[key], what=f"{key} must be")(raw)
        elif key == "trajectory":
            scenario[key] = _trajectory(raw)
        elif key == "disturbance":
            if raw.lower() not in (*_TRUE, *_FALSE):
                raise argparse.ArgumentTypeError(f"disturbance={raw}: expected true or false")
            scenario[key] = raw.lower() in _TRUE
        else:
            scenario.update([parse_option(item)])
    if not scenario:
        raise argparse.ArgumentTypeError("needs at least one KEY=VALUE")
    return scenario


def read_trajectory(trajectory: str, options: dict) -> object:
    """A `--trajectory` or `--scenario trajectory=` value as an episode's trajectory: a named path as it is, a
    CSV file read and resampled (`path_files.read_path_file`) with the timestep, tool orientation and arm
    configuration of the scenario's episode options `options` (the episode's defaults where they are absent),
    every error naming the file. The one reader of path files for every command's flags."""
    if not trajectory.lower().endswith(".csv"):
        return trajectory
    from puma_env.episodes.path_files import read_path_file

    probe = EpisodeOptions(**{k: v for k, v in options.items() if k in ("rotation", "config", "timestep")})
    return read_path_file(trajectory, probe.timestep, probe.rotation, probe.config)


def scenario_set(args: argparse.Namespace) -> list[dict]:
    """The `--scenario` sets of `tune`, each with its CSV path read under its own episode options laid over the
    run's flags (`read_trajectory`)."""
    run = {k: v for k, v in _given(args).items() if k != "trajectory"}
    return [{k: read_trajectory(v, run | scenario) if k == "trajectory" else v for k, v in scenario.items()}
            for scenario in getattr(args, "scenario", [])]


def _given(args: argparse.Namespace) -> dict:
    """The episode options of the scenario flags given, the trajectory as given (a name or a file's path)."""
    given = {name: getattr(args, PLANE_HEIGHT_DEST if name == "height" else name, None) for name in FLAGS}
    options = {name: value for name, value in given.items() if value is not None}
    options |= dict(getattr(args, "option", []))
    trajectory = getattr(args, "trajectory", None)
    return options | ({} if trajectory is None else {"trajectory": trajectory})


def scenario_options(args: argparse.Namespace, defaults: dict | None = None) -> dict:
    """The episode options of the scenario flags given (a CSV path read here, once, with every error naming
    the file: `read_trajectory`, under these options laid over `defaults`, the options of the episode they
    change); flags not given are left out."""
    options = _given(args)
    if "trajectory" in options:
        options["trajectory"] = read_trajectory(options["trajectory"], (defaults or {}) | options)
    return options
