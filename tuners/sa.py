"""Simulated annealing after MATLAB's `simulannealbnd`, batched as parallel chains.

Each chain is a classic annealer in the scaled space s = 100·u (`tuners.space`):

* neighbour: s' = s + T·d with d a uniformly random unit direction, so the
  step length is the temperature (MATLAB's default `annealingfast`); a
  coordinate that leaves the box is redrawn uniformly between the current
  value and the bound it crossed (as MATLAB's `sahonorbounds` does);
* acceptance: the paper's eq. (8), exp(-δf / T_f) > r with r uniform in
  [0, 1]; improvements are always accepted, a diverged proposal (inf) never.
  The temperature is measured in units of the start point's value:
  T_f = (T / T0)·|f(x0)|, so at T0 a move 10% worse than the start is
  accepted with probability 0.9 whatever the objective's scale (MATLAB uses
  the raw T, which ties its behaviour to the objective's units);
* temperature: T = T0·0.95^k (MATLAB's `temperatureexp`), T0 = 100 (MATLAB's
  default), k the annealing parameter, which grows by one every
  `iterations_per_temperature` iterations (the paper: "certain number of
  iterations is carried out at each temperature and then the temperature is
  decreased");
* no reannealing: MATLAB's reannealing (every 100 accepted points) rescales
  per-coordinate temperatures by estimated sensitivities while keeping the
  hottest one; with the single isotropic temperature used here it would
  change nothing, so it is omitted.

Batching: `chains` independent chains (default 8) advance together, so each
iteration is one engine call of `chains` episodes and the cores are used;
the result is the best point any chain has visited. With `chains=1` this is
the sequential algorithm.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from tuners.problem import finite_mean
from tuners.space import SCALE
from tuners.validation import check_integer, check_open_unit, check_positive

if TYPE_CHECKING:
    from tuners.problem import Problem


@dataclass(frozen=True)
class SA:
    """Simulated annealing settings."""

    chains: int = 8
    initial_temperature: float = 100.0
    cooling: float = 0.95
    iterations_per_temperature: int = 10

    name = "sa"
    deterministic = False
    block_scores = False
    residuals = False

    def __post_init__(self) -> None:
        check_integer("chains", self.chains)
        check_positive("initial_temperature", self.initial_temperature, "temperature")
        check_open_unit("cooling", self.cooling)
        check_integer("iterations_per_temperature", self.iterations_per_temperature)

    def run(self, problem: Problem, rng: np.random.Generator, x0: np.ndarray | None = None) -> None:
        """Anneal from x0 (unit cube; default the box centre) until a budget stops the problem."""
        d = problem.box.dim
        start = np.full(d, 0.5) if x0 is None else np.asarray(x0, dtype=float)
        s = np.tile(start * SCALE, (self.chains, 1))
        f0 = problem.evaluate(start[None])[0]
        f = np.full(self.chains, f0)
        problem.end_iteration()
        f_unit = abs(f0) / self.initial_temperature if np.isfinite(f0) and f0 != 0 else 1.0 / self.initial_temperature
        iteration = 0
        while True:
            level = iteration // self.iterations_per_temperature
            T = self.initial_temperature * self.cooling**level
            direction = rng.standard_normal((self.chains, d))
            direction /= np.linalg.norm(direction, axis=1, keepdims=True)
            proposal = _honor_bounds(s, s + T * direction, rng)
            f_new = problem.evaluate(proposal / SCALE)
            n = len(f_new)
            with np.errstate(invalid="ignore", over="ignore"):
                delta = f_new - f[:n]
                accept = (delta <= 0) | (np.exp(-delta / (T * f_unit)) > rng.random(n))
            accept &= np.isfinite(f_new)
            accept |= np.isinf(f[:n]) & np.isfinite(f_new)
            s[:n][accept] = proposal[:n][accept]
            f[:n][accept] = f_new[accept]
            iteration += 1
            problem.end_iteration(mean=finite_mean(f))


def _honor_bounds(current: np.ndarray, proposal: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Redraw out-of-box coordinates uniformly between the current value and the crossed bound."""
    low = proposal < 0.0
    high = proposal > SCALE
    r = rng.random(proposal.shape)
    out = proposal.copy()
    out[low] = current[low] * r[low]
    out[high] = current[high] + (SCALE - current[high]) * r[high]
    return out
