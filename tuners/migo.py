"""MIGO: the classical model-based PID design, integral gain maximized under a bound on the maximum sensitivity.

Åström & Hägglund's MIGO ("Revisiting the Ziegler-Nichols step response
method for PID control", J. Process Control 14, 2004) picks, for each loop,
the PID gains with the largest integral gain ki whose loop keeps its maximum
sensitivity Ms = max_ω |1/(1 + L(jω))| at or below a bound; kp and kd are
free. It needs a model of each loop, not an evaluation: the caller hands
`minimize` a `Loops` (points (n, d) to each loop's Ms (n, b), and the bound),
and the method evaluates its design once, to score it.

The point's coordinates are grouped as `tuners.per_joint`'s blocks: loop j owns
the coordinates j, j + b, j + 2b (kp, ki, kd of the PID layout
[kp1..kp6, ki1..ki6, kd1..kd6]), and `integral` says which of a loop's
coordinates is ki. Loops are independent, so all of them are designed in
the same batches of model calls: candidate k carries every loop's k-th
(kp, ki, kd).

The search, in unit-cube coordinates (log-gains for a log box), per loop:

* for a grid of (kp, kd), the largest feasible ki by bisection on ki
  (feasible: Ms <= bound; u_ki = 1, the box's face, when that is feasible;
  no ki when even u_ki = 0 breaks the bound);
* the grid's best (kp, kd) (largest ki; among equal ki, the larger kp, then
  kd) is refined on finer grids about it, `refinements` times, each
  spanning two cells of the previous grid.

The bisection keeps its feasible end, so every loop of the design keeps the
bound; where ki is not stopped by the box's face, Ms is at the bound to the
bisection's resolution (2^-`bisections` of the unit cube in ki). A loop on
which no candidate keeps the bound is searched for its most robust point
instead (the lowest Ms at the box's smallest ki), and the design is refused
with a ValueError naming each such loop and the lowest Ms found for it: a
design that breaks its bound is never returned as one that keeps it. The design
costs about 4,500 model calls of a point (all loops in each), a few
seconds for the PUMA's six joint loops (`benchmarks/bench_tuners.py --migo`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from tuners.loops import Loops
from tuners.validation import check_integer, check_number

if TYPE_CHECKING:
    from tuners.problem import Problem

MIGO_DEFAULT_BOUND = 2.0
"""The bound used when the loops come without one: the upper end of MIGO's range Ms = 1.4-2.0, the
least conservative design, which is also the hardware preset's bound."""
CHUNK = 64
"""Points per call of the loops' model: its frequency sweep holds (points, loops, frequencies) complex numbers."""


@dataclass(frozen=True)
class MIGO:
    """Per loop, the largest integral gain whose loop keeps Ms <= bound (kp and kd free), on the loops' model."""

    bound: float = MIGO_DEFAULT_BOUND
    """Ms bound of the design when the loops give none (MIGO's range is 1.4-2.0)."""
    integral: int = 1
    """Which of a loop's coordinates is the integral gain (the PID layout's second: ki)."""
    grid: int = 9
    """Points per free coordinate of the first (kp, kd) grid, which spans the box."""
    refinements: int = 4
    """Finer grids about the best point, each spanning two cells of the previous one."""
    refine_grid: int = 7
    """Points per free coordinate of each finer grid."""
    bisections: int = 24
    """Halvings of the ki interval (the unit cube's [0, 1]) per (kp, kd) on the last grid; half as many on
    the coarser ones, which only rank their points."""
    sweeps: int = 3
    """Coupled loops: the most sweeps of designing each loop with the others held."""
    tolerance: float = 1e-3
    """Coupled loops: a sweep that moves no unit-cube coordinate by more than this ends the design."""

    name = "migo"
    deterministic = True
    block_scores = False
    residuals = False
    ends_itself = True
    """One evaluation, the design's score, and the run ends."""

    def __post_init__(self) -> None:
        check_number("bound", self.bound, minimum=1.0)
        check_integer("integral", self.integral, minimum=0)
        check_integer("grid", self.grid, minimum=2)
        check_integer("refinements", self.refinements, minimum=0)
        check_integer("refine_grid", self.refine_grid, minimum=2)
        check_integer("bisections", self.bisections)
        check_integer("sweeps", self.sweeps, minimum=1)
        check_number("tolerance", self.tolerance, minimum=0.0)

    def run(self, problem: Problem, rng: np.random.Generator, x0: np.ndarray | None = None) -> None:
        del rng, x0  # the design depends on the loops' model only
        u, ms = self.design(problem)
        problem.evaluate(u[None])
        problem.extra["ms"] = ms.tolist()
        problem.extra["ms_bound"] = self.bound_of(problem)
        problem.end_iteration()
        problem.finish(f"MIGO design, Ms <= {self.bound_of(problem):g} on every loop")

    def bound_of(self, problem: Problem) -> float:
        """The Ms bound of the design: the loops' own, else `bound`."""
        loops = _loops(problem)
        return self.bound if loops.bound is None else loops.bound

    def design(self, problem: Problem, bound: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The design (d,) in unit-cube coordinates and its loops' Ms (b,), from the loops' model alone;
        `bound`: another Ms bound than `bound_of(problem)` (a start inside the feasible set).

        Coupled loops (`Loops.around`) are designed one at a time, the others held: each sweep designs every
        loop with the others at the previous sweep's design (the first: at the box's centre), until a sweep
        moves no coordinate by more than `tolerance` or after `sweeps` sweeps."""
        loops = _loops(problem)
        bound = self.bound_of(problem) if bound is None else bound
        if loops.around is None:
            return self._design_independent(problem, loops, bound)
        u = np.full(problem.box.dim, 0.5)
        for sweep in range(self.sweeps):
            held = loops.around(problem.box.from_unit(u[None])[0], bound)
            moved, _ = self._design_independent(problem, held, bound)
            change = float(np.max(np.abs(moved - u)))
            u = moved
            problem.extra["migo_sweeps"] = sweep + 1
            if change <= self.tolerance:
                break
        return self._settle(problem, loops, bound, u)

    def _settle(self, problem: Problem, loops: Loops, bound: float, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The coupled design made to keep the bound on the full model: while some loop's Ms exceeds it, that
        loop's ki (unit coordinate) is bisected down towards 0, the rest held, to the largest value that keeps
        it; a smaller ki of one loop does not raise the others' Ms at the bound. Returns the design and its Ms."""
        def ms_of(points: np.ndarray) -> np.ndarray:
            return np.asarray(loops.sensitivity(problem.box.from_unit(points)), dtype=float)

        ms = ms_of(u[None])[0]
        b = len(ms)
        for _ in range(b):
            over = np.flatnonzero(ms > bound)
            if not over.size:
                break
            for j in over:
                column = self.integral * b + j
                lower, upper = 0.0, u[column]
                for _ in range(self.bisections):
                    middle = 0.5 * (lower + upper)
                    trial = u.copy()
                    trial[column] = middle
                    lower, upper = (middle, upper) if ms_of(trial[None])[0, j] <= bound else (lower, middle)
                u = u.copy()
                u[column] = lower
            ms = ms_of(u[None])[0]
        return u, ms

    def _design_independent(self, problem: Problem, loops: Loops, bound: float) -> tuple[np.ndarray, np.ndarray]:
        """The design of loops whose Ms each depend on their own coordinates alone: all of them in the same
        batches of model calls."""
        d = problem.box.dim
        b = np.asarray(loops.sensitivity(problem.box.from_unit(np.full((1, d), 0.5)))).shape[-1]
        if d % b:
            raise ValueError(f"{d} coordinates do not split into the {b} loops of the loops' model")
        per_loop = d // b
        if not self.integral < per_loop:
            raise ValueError(f"integral must be a coordinate of a loop's {per_loop}, got {self.integral}")
        free = [c for c in range(per_loop) if c != self.integral]

        def sensitivity(points: np.ndarray) -> np.ndarray:
            """(n, b) each loop's Ms at points (n, b, per_loop) in unit coordinates (loop j's gains in row j)."""
            U = points.transpose(0, 2, 1).reshape(len(points), d)
            return np.vstack([loops.sensitivity(problem.box.from_unit(U[i:i + CHUNK]))
                              for i in range(0, len(U), CHUNK)])

        centre = np.full((b, len(free)), 0.5)
        span = 1.0
        best_free, best_ki = centre, np.full(b, -1.0)
        lowest = np.full(b, np.inf)  # per loop, the lowest Ms found at u_ki = 0 while no candidate kept the bound
        for level in range(self.refinements + 1):
            n = self.grid if level == 0 else self.refine_grid
            axes = np.linspace(-0.5, 0.5, n) * span
            offsets = np.stack(np.meshgrid(*[axes] * len(free), indexing="ij"), axis=-1).reshape(-1, len(free))
            candidates = np.clip(centre[None] + offsets[:, None], 0.0, 1.0)  # (k, b, free)
            halvings = self.bisections if level == self.refinements else max(1, self.bisections // 2)
            ki, floor = self._largest_feasible(candidates, free, sensitivity, bound, halvings)
            order = [candidates[..., c] for c in reversed(range(len(free)))] + [np.round(ki, 9)]
            pick = np.array([np.lexsort([o[:, j] for o in order])[-1] if np.any(ki[:, j] >= 0)
                             else np.argmin(floor[:, j]) for j in range(b)])  # none keeps it: the most robust
            chosen_ki = ki[pick, np.arange(b)]
            chosen_floor = floor[pick, np.arange(b)]
            better = (chosen_ki >= np.maximum(best_ki, 0.0)) | ((best_ki < 0) & (chosen_floor < lowest))
            best_free = np.where(better[:, None], candidates[pick, np.arange(b)], best_free)
            best_ki = np.where(better, chosen_ki, best_ki)
            lowest = np.where(better & (chosen_ki < 0), chosen_floor, lowest)
            centre = best_free
            span = 2.0 * span / (n - 1)
        unmet = np.flatnonzero(best_ki < 0)
        if unmet.size:
            raise ValueError(f"migo: no gains in the box keep Ms <= {bound:g} on "
                             + ", ".join(f"{loops.name(j)} (lowest Ms found {lowest[j]:.4g})" for j in unmet)
                             + ": raise the bound to at least those, or widen the box")
        point = np.empty((b, per_loop))
        point[:, free] = best_free
        point[:, self.integral] = best_ki
        u = point.T.reshape(d)
        ms = np.asarray(loops.sensitivity(problem.box.from_unit(u[None])), dtype=float)[0]
        return u, ms

    def _largest_feasible(self, candidates: np.ndarray, free: list[int],
                          sensitivity: Callable[[np.ndarray], np.ndarray], bound: float,
                          halvings: int) -> tuple[np.ndarray, np.ndarray]:
        """(k, b) the largest feasible u_ki of each candidate's free coordinates (-1 where none is), and (k, b)
        the Ms at u_ki = 0, the candidate's most robust point."""
        k, b, _ = candidates.shape
        per_loop = len(free) + 1

        def ms_at(ki: np.ndarray) -> np.ndarray:
            points = np.empty((k, b, per_loop))
            points[..., free] = candidates
            points[..., self.integral] = ki
            return sensitivity(points)

        floor = ms_at(np.zeros((k, b)))
        top, bottom = ms_at(np.ones((k, b))) <= bound, floor <= bound
        low = np.zeros((k, b))
        rows = np.flatnonzero((bottom & ~top).any(axis=1))  # candidates with a loop whose ki the bound stops
        if rows.size:
            candidates = candidates[rows]
            k = len(rows)
            lower, upper = np.zeros((k, b)), np.ones((k, b))
            for _ in range(halvings):
                middle = 0.5 * (lower + upper)
                ok = ms_at(middle) <= bound
                lower, upper = np.where(ok, middle, lower), np.where(ok, upper, middle)
            low[rows] = lower
        return np.where(top, 1.0, np.where(bottom, low, -1.0)), floor


def _loops(problem: Problem) -> Loops:
    if problem.loops is None:
        raise ValueError("migo designs on a model of the loops: give minimize loops=tuners.Loops(sensitivity, "
                         "bound) (the PUMA's tuning gives them for the PID controller)")
    return problem.loops
