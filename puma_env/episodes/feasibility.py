"""What tuning a controller's gains on an episode needs of the episode: the search box, the Ms bound as a
constraint on gain sets, the loops' model for model-based methods, and the score of a gain set that breaks
the bound.

The tuning runs (`puma_env.reproduction.tuning`) and the benchmark suite (`puma_env.benchmark`) both pose their
problems with these, so a gain set is feasible, and scored, the same way in both.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from puma_env.episodes.controllers import gain_bounds
from puma_env.episodes.engine import Episode
from puma_env.episodes.robustness import HeldLoops, bound_margins, loop_plant, max_sensitivity, sampled_plant
from puma_env.model import params
from tuners import Box, Loops


def search_box(preset: str = "paper", controller: str = "pid") -> Box:
    """The controller's box under the preset (the PID's in the paper's by default), log-scaled."""
    lower, upper = gain_bounds(controller, preset)
    return Box(lower, upper, log=True)


VIOLATION_SCORE = 1e6
"""Objective of a gain set that breaks the episode's robustness constraint, plus its violation: above the
ITSE of any episode that satisfies it, so that every feasible gain set ranks first and, among infeasible
ones, the nearer to feasible ranks first (Deb's feasibility rules)."""


def _loop_structure(episode: Episode) -> tuple:
    """The loop model's structure of a PID episode: (timestep, delay, derivative filter, sampled plant of the
    scenario's arm: its payload, masses and friction, disturbance observer or None)."""
    s, o = episode.servo.settings, episode.options
    plant = sampled_plant(s.timestep, loop_plant(o.payload, o.mass_scale, o.friction_scale))
    return s.timestep, s.delay, s.derivative_filter, plant, s.observer


def ms_constraint(episode: Episode | Sequence[Episode]) -> Callable[[np.ndarray], np.ndarray] | None:
    """The episode's Ms bound as a constraint on PID gain sets (n, 18) -> (n, 6), feasible where <= 0 (None
    without a bound): `robustness.bound_margins` with the servo's timestep, delay, derivative filter and
    observer, on the loops of the scenario's arm (its payload, masses and friction). For several episodes,
    every one's bound: per joint the largest margin.

    The bound is on the PID's linear loop, so an episode of another controller (computed torque) has none,
    as its own `violations` (all zero) says."""
    if not isinstance(episode, Episode):
        constraints = [c for c in map(ms_constraint, episode) if c is not None]
        return None if not constraints else lambda gains: np.max([c(gains) for c in constraints], axis=0)
    bound = episode.options.ms_bound
    if bound is None or episode.options.controller != "pid":
        return None
    structure = _loop_structure(episode)
    return lambda gains: bound_margins(gains, bound, *structure)


def loop_model(episode: Episode | Sequence[Episode]) -> Loops | None:
    """The PID's six joint loops as model-based methods (`tuners.migo`) see them: gain sets (n, 18) -> each joint
    loop's Ms (n, 6), the others closed (`robustness.max_sensitivity`, with the servo's timestep, delay and
    derivative filter, on the scenario's arm), the episode's Ms bound (None on the paper preset), and the
    loops one at a time about a point (`robustness.HeldLoops`: the loops are coupled); None for computed
    torque, whose loops the model does not describe. For several episodes (a scenario set), each loop's
    largest Ms over them under the tightest of their bounds, the one `ms_constraint` enforces."""
    if not isinstance(episode, Episode):
        models = [loop_model(e) for e in episode]
        if any(m is None for m in models):
            return None
        bounds = [m.bound for m in models if m.bound is not None]

        def around_all(point: np.ndarray, bound: float) -> Loops:
            held = [m.around(point, bound) for m in models]
            return Loops(lambda gains: np.max([h.sensitivity(gains) for h in held], axis=0), names=JOINT_LOOPS)

        return Loops(lambda gains: np.max([m.sensitivity(gains) for m in models], axis=0),
                     min(bounds) if bounds else None, around_all, JOINT_LOOPS)
    if episode.options.controller != "pid":
        return None
    structure = _loop_structure(episode)

    def around(point: np.ndarray, bound: float) -> Loops:
        held = HeldLoops(point, *structure)
        return Loops(lambda gains: held.max_sensitivity(gains, bound), names=JOINT_LOOPS)

    return Loops(lambda gains: max_sensitivity(gains, *structure), episode.options.ms_bound, around, JOINT_LOOPS)


JOINT_LOOPS = tuple(f"joint {j + 1}" for j in range(params.NJOINTS))
"""How the tuners' messages name the PID's six loops."""
