"""What a method is: the protocol `minimize` runs, written once for every optimizer.

A method is a small settings object (a frozen dataclass, for ours) with a
`name`, a `deterministic` flag and a `run` loop. `run` asks its `Problem`
for evaluations (`evaluate`, `evaluate_blocks`) and closes each iteration
(`end_iteration`); the problem counts, records, checkpoints and stops it by
raising, so a method holds no budget logic. Everything random comes from
the generator `run` is given, so a method is deterministic given its seed,
which is what makes checkpoint replay exact.

Two attributes are optional, read with a default, so a method written
before they existed still runs:

* `residuals` (default False): True if the method asks for residuals
  (`Problem.evaluate_residuals`): its objective must return them;
* `ends_itself` (default False): True if the method's own stopping rule
  always ends it (GPS's mesh tolerance), so `minimize` runs it without
  an evaluation or iteration budget.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

if TYPE_CHECKING:
    import numpy as np

    from tuners.problem import Problem


@runtime_checkable
class Method(Protocol):
    """A batched optimizer `minimize` can run."""

    @property
    def name(self) -> str:
        """The method's name in results, progress lines and checkpoints (e.g. "ga", "ga-gps")."""

    @property
    def deterministic(self) -> bool:
        """True if the method draws no random numbers, so every seed gives the same run (GPS)."""

    @property
    def block_scores(self) -> bool:
        """True if the method asks for block scores (`Problem.evaluate_blocks`): its objective must return them."""

    def run(self, problem: Problem, rng: np.random.Generator, x0: np.ndarray | None = None) -> None:
        """Optimize until `problem` stops the run by raising `tuners.problem.Stop`.

        Args:
            problem: the counted, checkpointed objective over the unit cube.
            rng: the run's only source of randomness.
            x0: a starting point in unit-cube coordinates, or None.
        """
