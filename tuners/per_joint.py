"""Per-block search: small coupled searches in shared batches, then a short joint polish.

For objectives that are sums of block scores f(x) = Σ_j f_j(x) where block j
mostly depends on its own few coordinates (one ITSE per joint, each joint
with its own PID), a generic method pays for an 18-D search. This method
runs one small search per block in the same evaluations:

* **Stage 1.** The start (x0, or the box centre) is evaluated once; the
  objective's block scores (n, b) tell the number of blocks b. Block j owns
  the coordinates j, j + b, j + 2b, ... (the PID layout [kp1..kp6, ki1..ki6,
  kd1..kd6]: joint j's kp, ki and kd), unless `groups` names them. Each
  block gets its own CMA-ES (the `cma` package, ask/tell, bounds [0, 1]) on
  its coordinates. Candidate k of a batch carries every block's k-th
  proposal; the batch is one objective call, and each block's search is
  told its own block score of each candidate. So a batch of p episodes
  advances b searches by one generation each.
* **How the coupling enters.** Block j's score of candidate k also depends
  on the other blocks' k-th proposals (the joints are coupled through the
  arm's dynamics): to block j's search that is noise, which shrinks as the
  other searches converge. A candidate that fails (inf: diverged, or a
  constraint such as the hardware preset's Ms bound violated) is the worst
  for every block that scores it inf, and among failures the one nearer the
  search's mean is the better: a search whose proposals all fail then
  shrinks its step towards its mean (where it last succeeded) instead of
  stopping on a flat fitness.
* **When the decomposition is exact.** If every f_j depends only on block
  j's coordinates (a block-separable objective), each search sees its own
  f_j exactly, and stage 1 is b independent searches of the block's
  dimension paid for once: it needs about the evaluations of the hardest
  block's search, not those of a search in the full dimension.
* **Stage 1 ends** when every block search has stopped (its step below
  `tolx`), when the run's best improved by less than `stall_tolerance` over
  the last `stall_iterations` batches (the searches have settled where the
  coupling lets them), after `stage1_share` of the evaluation budget, or
  after `stage1_iterations` batches, whichever comes first.
* **Stage 2.** From the best point evaluated so far, CMA-ES on the full
  objective (the values, the blocks' sum) with initial step `polish_sigma`
  and cma's default population (12 for 18 coordinates), for what remains of
  the budget or until its own stopping rule: this accounts for the coupling
  that stage 1 treated as noise. Its failures are graded as stage 1's.

Randomness: each block's CMA-ES and the polish take seeds drawn from the
run's generator, so a run is deterministic given its seed and resumes by
replay like every method (checkpoints keep the block scores).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from tuners.external import PENALTY, child_seed, cma_options
from tuners.validation import check_integer, check_positive, check_probability

if TYPE_CHECKING:
    from tuners.problem import Problem


def _graded(scores: np.ndarray, proposals: np.ndarray, mean: np.ndarray) -> np.ndarray:
    """Block scores for CMA-ES: failures (inf) rank last, ordered by their distance to the search's mean.

    The mean is cma's internal one, which may lie past a bound; only the order of the failures matters.
    """
    distance = np.linalg.norm(proposals - mean, axis=1)
    return np.where(np.isfinite(scores), scores, PENALTY * (1.0 + distance))


@dataclass(frozen=True)
class PerJoint:
    """Per-block CMA-ES in shared batches (stage 1), then a CMA-ES polish of the whole point (stage 2)."""

    sigma0: float = 0.25
    """Initial step of each block's search, in unit-cube coordinates."""
    popsize: int | None = None
    """Proposals per block per batch, hence the batch size (default: cma's 4 + 3·ln(block size), 7 for 3)."""
    tolx: float = 1e-6
    """A block's search stops when its step falls below this (unit cube)."""
    stage1_share: float = 0.5
    """Share of the evaluation budget (max_evals) stage 1 may use at most."""
    stage1_iterations: int = 150
    """Batches stage 1 may use at most (the limit when the run has no evaluation budget)."""
    stall_iterations: int = 10
    """Stage 1 ends once this many batches improved the run's best by less than `stall_tolerance`."""
    stall_tolerance: float = 1e-3
    """Relative improvement of the best value that counts as progress in stage 1."""
    polish_sigma: float = 0.1
    """Initial step of stage 2's CMA-ES, unit cube: wide enough to move the gains the coupling calls for."""
    groups: tuple[tuple[int, ...], ...] | None = None
    """Coordinates of each block; default: block j holds j, j + b, j + 2b, ..."""

    name = "per-joint"
    deterministic = False
    block_scores = True
    residuals = False
    """The objective must return block scores (n, b) (`tuners.problem.BatchObjective`)."""
    ends_itself = True
    """Stage 1 has at most `stage1_iterations` batches, and the polish's CMA-ES its stopping rules."""

    def __post_init__(self) -> None:
        check_positive("sigma0", self.sigma0, "step in unit-cube coordinates")
        check_integer("popsize", self.popsize, minimum=2, optional=True)
        check_positive("tolx", self.tolx, "step in unit-cube coordinates")
        check_probability("stage1_share", self.stage1_share)
        check_integer("stage1_iterations", self.stage1_iterations)
        check_integer("stall_iterations", self.stall_iterations)
        check_positive("stall_tolerance", self.stall_tolerance, "relative improvement")
        check_positive("polish_sigma", self.polish_sigma, "step in unit-cube coordinates")
        if self.groups is not None:
            flat = [i for group in self.groups for i in group]
            if not self.groups or any(not group for group in self.groups) or len(set(flat)) != len(flat):
                raise ValueError(f"groups must be non-empty, disjoint lists of coordinates, got {self.groups!r}")

    def block_groups(self, dim: int, blocks: int) -> list[np.ndarray]:
        """The coordinates of each of the `blocks` blocks of a `dim`-dimensional point."""
        if self.groups is not None:
            groups = [np.asarray(g, dtype=int) for g in self.groups]
            flat = np.sort(np.concatenate(groups))
            if len(groups) != blocks or not np.array_equal(flat, np.arange(dim)):
                raise ValueError(f"groups must cover the {dim} coordinates once in {blocks} blocks (the "
                                 f"objective's block scores), got {self.groups!r}")
            return groups
        if dim % blocks:
            raise ValueError(f"{dim} coordinates do not split into {blocks} interleaved blocks; give groups")
        return [np.arange(j, dim, blocks) for j in range(blocks)]

    def run(self, problem: Problem, rng: np.random.Generator, x0: np.ndarray | None = None) -> None:
        d = problem.box.dim
        start = np.full(d, 0.5) if x0 is None else np.asarray(x0, dtype=float)
        _, start_blocks = problem.evaluate_blocks(start[None])
        problem.end_iteration()
        groups = self.block_groups(d, start_blocks.shape[1])
        popsize = self.popsize or _default_popsize(max(len(g) for g in groups))
        seeds = [child_seed(rng) for _ in groups]
        polish_seed = child_seed(rng)
        # The block searches draw from one stream, started by the last of their seeds, as they did when cma
        # re-seeded numpy's global generator at each search it built: runs stay those of earlier versions.
        stage1 = np.random.RandomState(seeds[-1]).randn
        searches = [_search(start[g], self.sigma0, popsize, self.tolx, stage1) for g in groups]
        stage1_evals = (None if problem.budget.max_evals is None
                        else int(self.stage1_share * problem.budget.max_evals))
        for _ in range(self.stage1_iterations):
            room = stage1_evals is None or problem.nfev + popsize <= stage1_evals
            if all(s.stop() for s in searches) or not room or self._stalled(problem):
                break
            _generation(problem, searches, groups, popsize, blockwise=True)
        problem.switch_iteration = problem.nit
        best = start if problem.best_u is None else problem.best_u  # None: nothing finite found yet
        polish = _search(best, self.polish_sigma, _default_popsize(d), 1e-11, np.random.RandomState(polish_seed).randn)
        while not polish.stop():
            _generation(problem, [polish], [np.arange(d)], polish.popsize, blockwise=False)
        problem.finish(f"CMA-ES polish stopped: {', '.join(polish.stop())}")

    def _stalled(self, problem: Problem) -> bool:
        """The last `stall_iterations` batches improved the best by less than `stall_tolerance` (relative)."""
        if len(problem.history) <= self.stall_iterations:
            return False
        then, now = problem.history[-1 - self.stall_iterations].best, problem.history[-1].best
        return bool(np.isfinite(now) and then - now <= self.stall_tolerance * abs(now))


def _default_popsize(dim: int) -> int:
    """cma's default population for `dim` coordinates, 4 + floor(3·ln(dim))."""
    return 4 + int(3 * np.log(dim))


def _search(mean: np.ndarray, sigma: float, popsize: int, tolx: float, randn: Callable) -> Any:
    """A `cma` CMA-ES on the unit cube's coordinates it is given, drawing its normal deviates from `randn`."""
    import cma

    return cma.CMAEvolutionStrategy(mean, sigma, cma_options(randn, popsize=popsize, tolx=tolx))


def _generation(problem: Problem, searches: list[Any], groups: list[np.ndarray], popsize: int,
                blockwise: bool) -> None:
    """One batch: candidate k carries every running search's k-th proposal (a stopped search its mean,
    `xfavorite`, inside the bounds).

    Each search is told its block's scores (`blockwise`) or, for a single search over every coordinate,
    the values.
    """
    proposals = [None if s.stop() else np.asarray(s.ask()) for s in searches]
    U = np.empty((popsize, problem.box.dim))
    for g, s, P in zip(groups, searches, proposals, strict=True):
        U[:, g] = s.result.xfavorite if P is None else P
    values, blocks = problem.evaluate_blocks(U)
    if len(values) < popsize:
        problem.exhausted()
    scores = blocks if blockwise else values[:, None]
    for j, (s, P) in enumerate(zip(searches, proposals, strict=True)):
        if P is not None:
            s.tell(list(P), list(_graded(scores[:, j], P, s.mean)))
    problem.end_iteration()
