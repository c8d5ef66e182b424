"""The suite's named problems: each a frozen set of episode options, the scenario a tuner tunes on.

A problem is "<preset>/<scenario>": the preset (`puma_env.episodes.presets`: "paper", the paper's plant and
PID; "hardware", the servo with its Ms bound) and one of the paper's four scenarios (circle or butterfly,
"+D" with the load disturbance). Every episode is the whole path with that preset's default options: what
`benchmarks/bench_tuners.py --duration 0 [--trajectory butterfly] [--disturbance] --presets P` tunes on, so
the archive's reference runs (`puma_env.benchmark.archive`) ran the very same objective.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from puma_env.episodes.controllers import gain_names
from puma_env.episodes.presets import PRESETS
from puma_env.episodes.scenarios import SCENARIOS

PROBLEMS: Mapping[str, Mapping[str, object]] = MappingProxyType({
    f"{preset}/{scenario}": MappingProxyType(
        {"trajectory": trajectory, "disturbance": disturbance, "preset": preset, "duration": None})
    for preset in sorted(PRESETS, key=lambda p: p != "hardware")
    for scenario, (trajectory, disturbance) in SCENARIOS.items()
})
"""{problem name: its episode options (read-only)}: the hardware problems first, then the paper's."""


def problems() -> list[str]:
    """The names of the suite's problems, e.g. "hardware/circle", "paper/butterfly+D"."""
    return list(PROBLEMS)


def problem_options(name: str) -> Mapping[str, object]:
    """The episode options of a named problem; an unknown name is refused with the list of names."""
    if name not in PROBLEMS:
        raise ValueError(f"unknown benchmark problem {name!r}; the problems are {', '.join(PROBLEMS)}")
    return PROBLEMS[name]


def split_name(name: str) -> tuple[str, str]:
    """(preset, scenario) of a problem name: "hardware/circle+D" -> ("hardware", "circle+D")."""
    preset, scenario = problem_options(name)["preset"], name.split("/", 1)[1]
    return str(preset), scenario


def problem_dimension(name: str) -> int:
    """The number of gains a point of a named problem has (its controller's: the PID's 18)."""
    return len(gain_names(str(problem_options(name).get("controller", "pid"))))
