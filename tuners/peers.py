"""The optimizers users would pick instead: Optuna's TPE and CMA-ES samplers, nevergrad's NGOpt.

They run through the same `Problem` as every method here (budgets, seeds,
history, resume by replay), so a comparison with them is measured on equal
terms. Each asks for a batch of `batch` points, the run evaluates the batch
in one objective call, and the values are told back: the batch size stands
for the engine's parallel episodes, as a CMA-ES generation or a GPS poll
does (12, CMA-ES's default population for 18 gains).

* `Optuna("tpe")`: `optuna.samplers.TPESampler(seed=...)` with its defaults (10
  random start-up trials, independent Parzen estimators per coordinate); the
  trials of a batch are asked before any is told.
* `Optuna("cma")`: `optuna.samplers.CmaEsSampler(x0=..., seed=...)`, population
  `batch`, Optuna's own initial step (a sixth of the box). Optuna 4.9
  deprecated `x0` and `sigma0` (removal announced for 6.0, hence `optuna<6`
  in the extra). Optuna runs it on the `cmaes` package.
* `NGOpt`: `nevergrad.optimizers.NGOpt` with `num_workers = batch` and the
  run's evaluation budget (NGOpt picks its algorithm from the dimension, the
  budget and the workers, so it needs `max_evals`). The parametrization's
  mutation scale is `sigma0` of the unit cube, which nevergrad wants at most
  a third of the bounds' width. For 18 coordinates and 12 workers it picks
  bounded CMA-ES from 1000 evaluations on, and its `MetaModel` below that.
  nevergrad 1.0.12's `MetaModel` fails under numpy >= 2.4 (it converts a
  one-element array with `float`, which numpy now refuses, inside a worker
  thread, and the run hangs), so a choice of `MetaModel` is refused with an
  error that asks for a larger budget.

All three start from x0 when the run has one (Optuna: the first trial is
x0; nevergrad: the parametrization's initial value). Each is deterministic
given its seed, since every random draw comes from a generator seeded from
the run's (`tests/test_peers.py` checks it bit for bit). Non-finite values
reach them as `tuners.external.PENALTY`. The packages are an optional extra
and are imported only when such a method runs.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np

from tuners.external import child_seed, finite_scores
from tuners.validation import check_choice, check_integer, check_positive

if TYPE_CHECKING:
    from tuners.problem import Problem

PEERS_EXTRA = "peers"
"""The optional dependency group that installs optuna and nevergrad."""


def _require(module: str, method: str) -> ModuleType:
    try:
        return importlib.import_module(module)
    except ImportError as error:
        raise ImportError(f"method {method!r} needs the optional package {module!r}; install it with "
                          f"pip install 'puma560-mujoco[{PEERS_EXTRA}]'") from error


def _ask_tell(problem: Problem, batch: int, ask: Callable[[], tuple[Any, np.ndarray]],
              tell: Callable[[Any, float], None]) -> None:
    """The shared loop: ask `batch` points, evaluate them as one batch, tell each its value, repeat."""
    while True:
        asked = [ask() for _ in range(batch)]
        U = np.array([u for _, u in asked])
        f = problem.evaluate(U)
        if len(f) < len(U):
            problem.exhausted()
        for (handle, _), value in zip(asked, finite_scores(f), strict=True):
            tell(handle, float(value))
        problem.end_iteration()


def _optuna_loop(problem: Problem, batch: int, sampler: Any, x0: np.ndarray | None, optuna: ModuleType) -> None:
    d = problem.box.dim
    names = [f"u{i}" for i in range(d)]
    space = {name: optuna.distributions.FloatDistribution(0.0, 1.0) for name in names}
    verbosity = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)  # no line per trial
    try:
        study = optuna.create_study(direction="minimize", sampler=sampler)
        if x0 is not None:
            study.enqueue_trial(dict(zip(names, map(float, x0), strict=True)))

        def ask() -> tuple[Any, np.ndarray]:
            trial = study.ask(space)
            return trial, np.array([trial.params[name] for name in names])

        _ask_tell(problem, batch, ask, lambda trial, value: study.tell(trial, value))
    finally:
        optuna.logging.set_verbosity(verbosity)


@dataclass(frozen=True)
class Optuna:
    """An Optuna sampler asked in batches: "tpe" (TPESampler) or "cma" (CmaEsSampler, population `batch`)."""

    sampler: str = "tpe"
    batch: int = 12

    deterministic = False
    block_scores = False
    residuals = False

    def __post_init__(self) -> None:
        check_choice("sampler", self.sampler, ("tpe", "cma"))
        check_integer("batch", self.batch)

    @property
    def name(self) -> str:
        return f"optuna-{self.sampler}"

    def run(self, problem: Problem, rng: np.random.Generator, x0: np.ndarray | None = None) -> None:
        optuna = _require("optuna", self.name)
        seed = child_seed(rng)
        if self.sampler == "tpe":
            _optuna_loop(problem, self.batch, optuna.samplers.TPESampler(seed=seed), x0, optuna)
            return
        _require("cmaes", self.name)
        start = np.full(problem.box.dim, 0.5) if x0 is None else np.asarray(x0, dtype=float)
        sampler = optuna.samplers.CmaEsSampler(
            x0={f"u{i}": float(v) for i, v in enumerate(start)}, seed=seed, popsize=self.batch,
            n_startup_trials=0, warn_independent_sampling=False)
        _optuna_loop(problem, self.batch, sampler, None, optuna)


def _innermost(optimizer: Any) -> Any:
    """The optimizer NGOpt delegates to, through its chain of meta-optimizers."""
    while getattr(optimizer, "optim", optimizer) is not optimizer:
        optimizer = optimizer.optim
    return optimizer


@dataclass(frozen=True)
class NGOpt:
    """nevergrad's NGOpt meta-optimizer with `batch` workers."""

    batch: int = 12
    sigma0: float = 0.25

    name = "ngopt"
    deterministic = False
    block_scores = False
    residuals = False

    def __post_init__(self) -> None:
        check_integer("batch", self.batch)
        check_positive("sigma0", self.sigma0, "step in unit-cube coordinates")
        if self.sigma0 > 1 / 3:
            raise ValueError(f"sigma0 must be at most 1/3 of the unit cube (nevergrad's advice), got {self.sigma0!r}")

    def run(self, problem: Problem, rng: np.random.Generator, x0: np.ndarray | None = None) -> None:
        ng = _require("nevergrad", self.name)
        if problem.budget.max_evals is None:
            raise ValueError("ngopt chooses its algorithm from the evaluation budget: give max_evals")
        start = np.full(problem.box.dim, 0.5) if x0 is None else np.asarray(x0, dtype=float)
        parametrization = ng.p.Array(init=start).set_mutation(sigma=self.sigma0).set_bounds(0.0, 1.0)
        parametrization.random_state = np.random.RandomState(child_seed(rng))
        optimizer = ng.optimizers.NGOpt(parametrization=parametrization, budget=problem.budget.max_evals,
                                        num_workers=self.batch)
        chosen = _innermost(optimizer)
        if "MetaModel" in type(chosen).__name__:
            raise ValueError(f"NGOpt chose nevergrad's MetaModel for {problem.box.dim} coordinates, "
                             f"{problem.budget.max_evals} evaluations and {self.batch} workers, which fails "
                             f"under numpy >= 2.4; give a larger max_evals (1000 or more for 18 coordinates)")

        def ask() -> tuple[Any, np.ndarray]:
            candidate = optimizer.ask()
            return candidate, np.clip(np.asarray(candidate.value, dtype=float), 0.0, 1.0)

        _ask_tell(problem, self.batch, ask, optimizer.tell)


PEERS = ("optuna-tpe", "optuna-cma", "ngopt")
"""The peer methods' names in `tuners.METHODS`."""
