"""One entry point for every method: `minimize`, and the method registry."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from typing import Any

import numpy as np

from tuners.external import CMAES, DifferentialEvolution, DualAnnealing
from tuners.ga import GA
from tuners.gps import GPS
from tuners.hybrid import Hybrid
from tuners.least_squares import LeastSquares
from tuners.loops import Loops
from tuners.method import Method
from tuners.migo import MIGO
from tuners.peers import NGOpt, Optuna
from tuners.per_joint import PerJoint
from tuners.problem import BatchObjective, Budget, IterationRecord, Problem, Result, Stop
from tuners.sa import SA
from tuners.space import Box
from tuners.validation import check_integer, real_points

METHODS: dict[str, Callable[[], Method]] = {
    "ga": GA,
    "sa": SA,
    "gps": GPS,
    "ga-sa": lambda: Hybrid(GA(), SA()),
    "ga-gps": lambda: Hybrid(GA(), GPS()),
    "cma": CMAES,
    "de": DifferentialEvolution,
    "dual-annealing": DualAnnealing,
    "per-joint": PerJoint,
    "least-squares": LeastSquares,
    "migo": MIGO,
    "optuna-tpe": lambda: Optuna("tpe"),
    "optuna-cma": lambda: Optuna("cma"),
    "ngopt": NGOpt,
}
"""Every method by name, with its default settings (the paper's where it gives them)."""


def make_method(name: str) -> Method:
    """The method called `name` with default settings."""
    if not isinstance(name, str) or name not in METHODS:
        raise ValueError(f"unknown method {name!r}; valid methods: {', '.join(METHODS)}")
    return METHODS[name]()


def minimize(
    method: Method | str,
    objective: BatchObjective,
    box: Box,
    *,
    seed: int = 0,
    x0: np.ndarray | None = None,
    max_evals: int | None = None,
    max_iter: int | None = None,
    target: float | None = None,
    checkpoint: str | os.PathLike | None = None,
    resume: bool = False,
    overwrite: bool = False,
    callback: Callable[[IterationRecord], bool | None] | None = None,
    quiet: bool = True,
    identity: dict | None = None,
    constraint: Callable[[np.ndarray], np.ndarray] | None = None,
    loops: Loops | None = None,
) -> Result:
    """Minimize a batch objective over a box.

    Args:
        method: a method object (`GA()`, `SA(chains=4)`, `Hybrid(GA(), GPS())`, ...) or its name.
        objective: maps points (n, d) in the box's units to values (n,), or to block scores (n, b)
            whose row sums are the values (`tuners.problem.BatchObjective`); inf or NaN marks a failure.
        box: the search box (`tuners.space.Box`).
        seed: seeds the run's `numpy.random.Generator`; same seed, same result.
        x0: starting point (box units) for the methods that take one, and the
            first individual of a GA's population.
        max_evals, max_iter, target: budgets; at least one of the first two must be given, unless the
            method ends on its own (its `ends_itself` is True: GPS's mesh tolerance, CMA-ES's stopping
            rules, MIGO's one evaluation); a target alone may never be reached (ValueError).
        checkpoint: file written after every iteration; with `resume`, a run
            continues from it (see `tuners.problem`); with `overwrite`, an existing one
            is replaced; with neither, an existing checkpoint is refused (FileExistsError).
        callback: called with each iteration's record; returning True stops the run.
        quiet: no progress lines on stderr.
        identity: what else defines the objective (stored in the checkpoint, so
            a run never resumes from another problem's checkpoint).
        constraint: maps points (n, d) in the box's units to (n, c), feasible where every entry is <= 0;
            cheap (no evaluation). Methods that handle constraints (`least-squares`) never evaluate a point
            that breaks it; the others do not see it (the objective must then score such points itself).
        loops: a model of the loops the point's gains close (`tuners.migo.Loops`), for model-based methods
            (`migo`); the others do not see it.
    """
    if isinstance(method, str):
        method = make_method(method)
    elif not isinstance(method, Method):
        raise TypeError(f"method must be a name ({', '.join(METHODS)}) or an object with name, deterministic, "
                        f"block_scores and run (tuners.Method; residuals and ends_itself are optional), "
                        f"got {method!r}")
    if not callable(objective):
        raise TypeError(f"objective must be a callable of points (n, d), got {objective!r}")
    if not isinstance(box, Box):
        raise TypeError(f"box must be a tuners.Box, got {box!r}")
    check_integer("seed", seed, minimum=0)
    for name, function in (("callback", callback), ("constraint", constraint)):
        if function is not None and not callable(function):
            raise TypeError(f"{name} must be a callable or None, got {function!r}")
    budget = Budget(max_evals=max_evals, max_iter=max_iter, target=target)
    if max_evals is None and max_iter is None and not getattr(method, "ends_itself", False):
        raise ValueError(f"{method.name} runs until a budget stops it: give max_evals or max_iter "
                         f"(got neither{'' if target is None else ', and a target may never be reached'})")
    x0_unit = None
    if x0 is not None:
        x0 = real_points("x0", x0)
        if x0.shape != (box.dim,) or not np.all((x0 >= box.lower) & (x0 <= box.upper)):
            raise ValueError(f"x0 must be a point of shape ({box.dim},) inside the box, got {x0!r}")
        x0_unit = box.to_unit(x0)
    settings = {"config": method_settings(method), "budget": dataclasses.asdict(budget),
                "x0": None if x0 is None else x0.tolist()}
    problem = Problem(objective, box, budget, method=method.name, seed=seed, checkpoint=checkpoint,
                      resume=resume, overwrite=overwrite, callback=callback, quiet=quiet, settings=settings,
                      identity=identity, residuals=getattr(method, "residuals", False), constraint=constraint,
                      loops=loops)
    extra: dict[str, Any] = {}
    try:
        method.run(problem, np.random.default_rng(seed), x0_unit)
    except Stop:
        pass
    finally:
        problem.close()
    if problem.switch_iteration is not None:
        extra["switch_iteration"] = problem.switch_iteration
    extra |= problem.extra
    return problem.result(extra)


def method_settings(method: Method) -> dict | str:
    """What configures a method, as a checkpoint records it: the fields its repr shows, or its repr.

    Recorded field by field, so a checkpoint mismatch names the setting
    that differs (`settings.config.population: 60 in the checkpoint, 40 asked`).
    """
    if not dataclasses.is_dataclass(method):
        return repr(method)
    return {f.name: _setting(getattr(method, f.name)) for f in dataclasses.fields(method) if f.repr}


def _setting(value: Any) -> Any:
    return method_settings(value) if dataclasses.is_dataclass(value) else value
