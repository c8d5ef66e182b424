"""Hybrids: one method to find the region, another to finish from its best point.

`Hybrid(first, then, first_iterations)` runs `first` for `first_iterations`
iterations (or until its own stopping rule), then `then` from the best point
found so far, within the run's remaining budget. The paper's GA-SA and
GA-GPS are `Hybrid(GA(), SA())` and `Hybrid(GA(), GPS())` with 50 GA
generations of population 60.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from tuners.problem import Finished, StageEnd
from tuners.validation import check_integer

if TYPE_CHECKING:
    import numpy as np

    from tuners.method import Method
    from tuners.problem import Problem


@dataclass(frozen=True)
class Hybrid:
    """Run `first`, then `then` from first's best point."""

    first: Method
    then: Method
    first_iterations: int = 50

    def __post_init__(self) -> None:
        check_integer("first_iterations", self.first_iterations)

    @property
    def name(self) -> str:
        return f"{self.first.name}-{self.then.name}"

    @property
    def deterministic(self) -> bool:
        return self.first.deterministic and self.then.deterministic

    @property
    def ends_itself(self) -> bool:
        return bool(getattr(self.then, "ends_itself", False))

    block_scores = False

    residuals = False

    def run(self, problem: Problem, rng: np.random.Generator, x0: np.ndarray | None = None) -> None:
        problem.stage_end = problem.nit + self.first_iterations
        try:
            self.first.run(problem, rng, x0)
        except (StageEnd, Finished):
            pass
        finally:
            problem.stage_end = None
        problem.switch_iteration = problem.nit
        self.then.run(problem, rng, problem.best_u)
