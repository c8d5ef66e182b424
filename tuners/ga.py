"""Genetic algorithm after MATLAB's `ga`, the implementation the paper used.

Where it follows MATLAB's defaults (R2010-era `gaoptimset`):

* encoding: real-valued genes, one per coordinate of the unit cube (`tuners.space`),
  so a gene is a log-scaled gain for the PID box;
* creation: uniform random in the box (`gacreationuniform`), optionally with
  given points in the first population;
* fitness scaling: rank (`fitscalingrank`), expectation ∝ 1/sqrt(rank), so
  only the order of objective values matters and inf (diverged) ranks last;
* selection: stochastic universal sampling (`selectionstochunif`);
* elitism: the ceil(5%) best individuals (3 of 60) pass unchanged with their
  known values (`EliteCount`); only the children are evaluated;
* crossover: scattered (`crossoverscattered`), each gene from either parent
  with probability 1/2; `crossover_fraction` (the paper's 0.8) of the
  non-elite children are made this way;
* mutation: uniform (`mutationuniform`), each gene of a mutation child
  replaced by a uniform random value with probability `mutation_rate` (the
  paper's 0.01).

Where it does not: MATLAB's default mutation for bounded problems
(`mutationadaptfeasible`) adapts step directions to the constraints; the
paper's "mutation probability 0.01" is the parameter of `mutationuniform`,
so that is the one used. MATLAB's stall test (50 generations without
improvement) is available as `stall_generations` but off by default: the
paper runs its 500 generations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from tuners.problem import finite_mean
from tuners.validation import check_integer, check_number, check_probability

if TYPE_CHECKING:
    from tuners.problem import Problem


@dataclass(frozen=True)
class GA:
    """Genetic algorithm settings (defaults: the paper's)."""

    population: int = 60
    crossover_fraction: float = 0.8
    mutation_rate: float = 0.01
    elite_fraction: float = 0.05
    stall_generations: int | None = None
    tolerance: float = 1e-6
    initial: tuple[tuple[float, ...], ...] = ()
    """Unit-cube points placed in the first population (e.g. the untuned gains)."""

    name = "ga"
    deterministic = False
    block_scores = False
    residuals = False

    @property
    def ends_itself(self) -> bool:
        """The stall rule, when set, ends a run."""
        return self.stall_generations is not None

    def __post_init__(self) -> None:
        check_integer("population", self.population, minimum=2)
        for field in ("crossover_fraction", "mutation_rate", "elite_fraction"):
            check_probability(field, getattr(self, field))
        check_integer("stall_generations", self.stall_generations, optional=True)
        check_number("tolerance", self.tolerance, minimum=0.0)
        if self.elite_count >= self.population:
            raise ValueError(f"the elite ({self.elite_count} of {self.population}, elite_fraction "
                             f"{self.elite_fraction}) must leave room for children")
        if len(self.initial) > self.population:
            raise ValueError(f"at most {self.population} initial points, got {len(self.initial)}")

    @property
    def elite_count(self) -> int:
        return int(np.ceil(self.elite_fraction * self.population))

    def run(self, problem: Problem, rng: np.random.Generator, x0: np.ndarray | None = None) -> None:
        """Evolve until a budget or the stall rule stops the problem."""
        d = problem.box.dim
        pop = rng.random((self.population, d))
        seeds = [np.asarray(p, dtype=float) for p in self.initial]
        if x0 is not None:
            seeds.insert(0, np.asarray(x0, dtype=float))
        for i, point in enumerate(seeds[: self.population]):
            pop[i] = point
        scores = problem.evaluate(pop)
        pop = pop[: len(scores)]
        problem.end_iteration(mean=finite_mean(scores))
        best_history = [float(scores.min())]
        n_elite = self.elite_count
        n_children = self.population - n_elite
        n_xover = round(self.crossover_fraction * n_children)
        n_mut = n_children - n_xover
        while True:
            order = np.argsort(scores, kind="stable")
            parents = _select(_rank_expectation(len(scores)), 2 * n_xover + n_mut, rng)
            ranked = pop[order]
            p = ranked[parents]
            xover = np.where(rng.random((n_xover, d)) < 0.5, p[:n_xover], p[n_xover: 2 * n_xover])
            mutants = p[2 * n_xover:].copy()
            mutate = rng.random(mutants.shape) < self.mutation_rate
            mutants[mutate] = rng.random(int(mutate.sum()))
            kids = np.vstack([xover, mutants])
            kid_scores = problem.evaluate(kids)
            elite = order[:n_elite]
            pop = np.vstack([pop[elite], kids[: len(kid_scores)]])
            scores = np.concatenate([scores[elite], kid_scores])
            problem.end_iteration(mean=finite_mean(scores))
            best_history.append(float(scores.min()))
            if self.stall_generations is not None and len(best_history) > self.stall_generations:
                old = best_history[-1 - self.stall_generations]
                if old - best_history[-1] <= self.tolerance * max(1.0, abs(old)):
                    problem.finish(f"no improvement in {self.stall_generations} generations")


def _rank_expectation(n: int) -> np.ndarray:
    """MATLAB's fitscalingrank: expectation 1/sqrt(rank), for individuals sorted best first."""
    e = 1.0 / np.sqrt(np.arange(1, n + 1))
    return e / e.sum()


def _select(expectation: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Stochastic universal sampling: n indices, one random offset, evenly spaced pointers."""
    edges = np.cumsum(expectation)
    edges[-1] = 1.0
    pointers = (rng.random() + np.arange(n)) / n
    picks = np.searchsorted(edges, pointers, side="right")
    return rng.permutation(picks)
