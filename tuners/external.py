"""Optimizers from other libraries behind the same interface: CMA-ES, SciPy's DE and dual annealing.

All three search the unit cube (`tuners.space`), draw their randomness from
a seed taken from the run's generator, and resume through the problem's
replayed checkpoints. Non-finite objective values (diverged candidates)
reach them as `PENALTY`, since they need finite numbers; the run's record
keeps inf.

* `CMAES`: the `cma` package's CMA-ES with box bounds [0, 1]^d, initial step
  `sigma0` (a quarter of the box), its default population 4 + 3·ln(d) (12 for
  18 gains); one engine call per generation. Its normal deviates come
  from a `numpy.random.RandomState` of the run's own (`cma_options`), not
  from numpy's global generator, so runs can go on side by side.
* `DifferentialEvolution`: `scipy.optimize.differential_evolution`,
  vectorized (one engine call per generation of popsize·d candidates),
  deferred updating, Latin-hypercube start, no final polish.
* `DualAnnealing`: `scipy.optimize.dual_annealing`. It evaluates one point
  at a time, so it cannot use the cores; every `evals_per_iteration`
  evaluations count as one iteration for history and checkpoints.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from tuners.validation import check_integer, check_positive, check_probability

if TYPE_CHECKING:
    from tuners.problem import Problem

PENALTY = 1e30
"""Stand-in for inf given to optimizers that need finite values."""


def finite_scores(f: np.ndarray) -> np.ndarray:
    """The scores f with every non-finite one replaced by `PENALTY`, for optimizers that need finite values."""
    return np.where(np.isfinite(f), f, PENALTY)


def child_seed(rng: np.random.Generator) -> int:
    """A seed in [1, 2**31 - 1) drawn from rng, for a library's own generator (reproducible from rng's seed)."""
    return int(rng.integers(1, 2**31 - 1))


def cma_options(randn: Callable, **options: object) -> dict:
    """Options of a `cma` CMA-ES on the unit cube that draws its normal deviates from `randn`.

    Given only a seed, cma seeds numpy's global generator and draws from it, so two searches at once
    (runs on threads) would take each other's numbers. `np.random.RandomState(seed).randn` is the
    Mersenne Twister stream that `np.random.seed(seed)` starts, so a run given it draws what it drew
    from the global generator alone; with `seed` NaN cma touches no global state.
    """
    return {"bounds": [0.0, 1.0], "seed": np.nan, "randn": randn, "verbose": -9, "maxiter": np.inf,
            "maxfevals": np.inf, "CMA_stds": None, **options}


@dataclass(frozen=True)
class CMAES:
    """CMA-ES settings."""

    sigma0: float = 0.25
    popsize: int | None = None

    name = "cma"
    deterministic = False
    block_scores = False
    residuals = False
    ends_itself = True
    """cma's stopping rules (tolx, tolfun, ...) end a run."""

    def __post_init__(self) -> None:
        check_positive("sigma0", self.sigma0, "step in unit-cube coordinates")
        check_integer("popsize", self.popsize, minimum=2, optional=True)

    def run(self, problem: Problem, rng: np.random.Generator, x0: np.ndarray | None = None) -> None:
        import cma

        d = problem.box.dim
        opts = cma_options(np.random.RandomState(child_seed(rng)).randn,
                           **({} if self.popsize is None else {"popsize": self.popsize}))
        es = cma.CMAEvolutionStrategy(np.full(d, 0.5) if x0 is None else np.asarray(x0), self.sigma0, opts)
        while True:
            X = np.asarray(es.ask())
            f = problem.evaluate(X)
            if len(f) < len(X):
                problem.exhausted()
            es.tell(list(X), list(finite_scores(f)))
            problem.end_iteration()
            stop = es.stop()
            if stop:
                problem.finish(f"CMA-ES stopped: {', '.join(stop)}")


@dataclass(frozen=True)
class DifferentialEvolution:
    """SciPy differential evolution settings."""

    popsize: int = 15
    mutation: tuple[float, float] = (0.5, 1.0)
    recombination: float = 0.7
    strategy: str = "best1bin"

    name = "de"
    deterministic = False
    block_scores = False
    residuals = False

    def __post_init__(self) -> None:
        check_integer("popsize", self.popsize)
        check_probability("recombination", self.recombination)

    def run(self, problem: Problem, rng: np.random.Generator, x0: np.ndarray | None = None) -> None:
        from scipy import optimize  # here, not at import: `import puma_env` reaches the tuners, and it costs 0.3 s

        d = problem.box.dim

        def func(X: np.ndarray) -> np.ndarray:
            f = problem.evaluate(np.atleast_2d(X.T))
            if len(f) < X.shape[-1]:
                problem.exhausted()
            return finite_scores(f)

        def callback(intermediate_result: object) -> None:
            del intermediate_result
            problem.end_iteration()

        result = optimize.differential_evolution(
            func, [(0.0, 1.0)] * d, strategy=self.strategy, maxiter=10**9, popsize=self.popsize,
            mutation=self.mutation, recombination=self.recombination, rng=np.random.default_rng(child_seed(rng)),
            callback=callback, polish=False, init="latinhypercube", updating="deferred", vectorized=True,
            x0=x0)
        problem.finish(f"differential evolution: {result.message}")


@dataclass(frozen=True)
class DualAnnealing:
    """SciPy dual annealing settings."""

    initial_temp: float = 5230.0
    evals_per_iteration: int = 60

    name = "dual-annealing"
    deterministic = False
    block_scores = False
    residuals = False

    def __post_init__(self) -> None:
        check_positive("initial_temp", self.initial_temp, "temperature")
        check_integer("evals_per_iteration", self.evals_per_iteration)

    def run(self, problem: Problem, rng: np.random.Generator, x0: np.ndarray | None = None) -> None:
        from scipy import optimize  # here, not at import (see DifferentialEvolution.run)

        d = problem.box.dim
        count = [0]

        def func(x: np.ndarray) -> float:
            f = problem.evaluate(x[None])[0]
            count[0] += 1
            if count[0] % self.evals_per_iteration == 0:
                problem.end_iteration()
            return float(finite_scores(np.array([f]))[0])

        result = optimize.dual_annealing(func, [(0.0, 1.0)] * d, maxfun=10**12, maxiter=10**9,
                                         initial_temp=self.initial_temp,
                                         rng=np.random.default_rng(child_seed(rng)), x0=x0)
        problem.finish(f"dual annealing: {result.message}")
