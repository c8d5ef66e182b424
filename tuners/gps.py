"""Generalized pattern search for bound constraints (Lewis & Torczon), after MATLAB's `patternsearch`.

The search lives in the scaled space s = 100·u (`tuners.space`), where the
paper's settings read naturally: the initial mesh size 10 is a step of a
tenth of the box along a coordinate, the maximum mesh size 100 the whole box.

* poll set: "2N" = {±e_i}, the coordinate directions and their negatives
  (MATLAB's GPSPositiveBasis2N). For bound constraints Lewis & Torczon need
  the poll directions to include the tangent cone's generators, which the
  ±e_i are for any box, so the convergence theory holds. "N+1" = {e_i} ∪
  {-Σe_i} (GPSPositiveBasisNp1) is a positive basis with fewer points but
  not conforming to the bounds: offered for comparison, without that
  guarantee;
* poll points outside the box are infeasible and not evaluated (MATLAB's
  treatment of bound constraints);
* complete poll: all feasible poll points are evaluated and the best
  improving one is taken; opportunistic poll (default, as MATLAB): the first
  improving point in poll order is taken. Both evaluate the poll set as one
  batch (one engine call), so "opportunistic" saves iterations, not calls;
* mesh: x2 after a successful poll (capped at `max_mesh`), x0.5 after a
  failed one; the run ends when the mesh falls below `mesh_tolerance`
  (MATLAB's 1e-6).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from tuners.problem import finite_mean
from tuners.space import SCALE
from tuners.validation import check_choice, check_number, check_open_unit, check_positive

if TYPE_CHECKING:
    from tuners.problem import Problem

POLLS = ("2N", "N+1")


@dataclass(frozen=True)
class GPS:
    """Pattern search settings (defaults: the paper's mesh sizes, MATLAB's others)."""

    initial_mesh: float = 10.0
    max_mesh: float = 100.0
    expansion: float = 2.0
    contraction: float = 0.5
    mesh_tolerance: float = 1e-6
    poll: str = "2N"
    complete_poll: bool = False

    name = "gps"
    deterministic = True
    block_scores = False
    residuals = False
    """GPS draws no random numbers: every seed gives the same run."""
    ends_itself = True
    """The mesh tolerance ends a run."""

    def __post_init__(self) -> None:
        for field in ("initial_mesh", "max_mesh", "mesh_tolerance"):
            check_positive(field, getattr(self, field), "mesh size")
        if self.initial_mesh > self.max_mesh:
            raise ValueError(f"initial_mesh {self.initial_mesh} exceeds max_mesh {self.max_mesh}")
        check_number("expansion", self.expansion, minimum=1.0)
        check_open_unit("contraction", self.contraction)
        check_choice("poll", self.poll, POLLS)
        if not isinstance(self.complete_poll, bool):
            raise ValueError(f"complete_poll must be True or False, got {self.complete_poll!r}")

    def directions(self, d: int) -> np.ndarray:
        eye = np.eye(d)
        if self.poll == "2N":
            return np.vstack([eye, -eye])
        return np.vstack([eye, -np.ones((1, d))])

    def run(self, problem: Problem, rng: np.random.Generator, x0: np.ndarray | None = None) -> None:
        """Poll from x0 (unit cube; default the box centre) until the mesh or a budget stops it."""
        del rng  # deterministic: GPS draws no random numbers
        d = problem.box.dim
        s = (np.full(d, 0.5) if x0 is None else np.asarray(x0, dtype=float)) * SCALE
        f = problem.evaluate(s[None] / SCALE)[0]
        problem.end_iteration(mean=f)
        mesh = self.initial_mesh
        directions = self.directions(d)
        while True:
            if mesh < self.mesh_tolerance:
                problem.finish(f"mesh size {mesh:.3g} below tolerance {self.mesh_tolerance:g}")
            trial = s + mesh * directions
            feasible = np.all((trial >= 0.0) & (trial <= SCALE), axis=1)
            trial = trial[feasible]
            values = problem.evaluate(trial / SCALE) if len(trial) else np.array([])
            improving = np.flatnonzero(values < f)
            if improving.size:
                pick = improving[np.argmin(values[improving])] if self.complete_poll else improving[0]
                s, f = trial[pick], values[pick]
                mesh = min(mesh * self.expansion, self.max_mesh)
            else:
                mesh *= self.contraction
            problem.end_iteration(mean=finite_mean(values))
