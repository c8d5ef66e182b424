"""Your own optimizer: a complete `tuners.Method`, run by `tuners.minimize` and `puma_env.tune`, and its ERT table.

The method is a (1+λ) random local search in the unit cube: λ Gaussian steps around the best point as one batch,
the step shrunk after a batch that brings nothing. `minimize` counts, records, checkpoints and stops it.

Run: python examples/your_own_optimizer.py   (about 15 s)
"""

from dataclasses import dataclass

import numpy as np

import puma_env
from tuners import Box, minimize
from tuners.problem import Problem
from tuners.runtime import EPSILONS, Run, best_value, ert_per_target, targets


@dataclass(frozen=True)
class RandomLocalSearch:
    """(1+λ) random local search; `step` is in unit-cube coordinates (1 = the box's width)."""

    batch: int = 12
    step: float = 0.2
    shrink: float = 0.7

    name = "random-local"
    deterministic = False
    block_scores = False

    def run(self, problem: Problem, rng: np.random.Generator, x0: np.ndarray | None = None) -> None:
        """Search until `problem` raises its budget's Stop: the problem, not the method, holds the budget."""
        x = np.full(problem.box.dim, 0.5) if x0 is None else np.asarray(x0, dtype=float)
        fx = problem.evaluate(x[None])[0]
        problem.end_iteration()
        step = self.step
        while True:
            candidates = np.clip(x + step * rng.standard_normal((self.batch, x.size)), 0.0, 1.0)
            values = problem.evaluate(candidates)
            best = int(np.argmin(values))
            if values[best] < fx:
                x, fx = candidates[best], values[best]
            else:
                step *= self.shrink
            problem.end_iteration()


# 1. Any batch objective: a sphere in 18 dimensions whose minimum, 0, lies at x = 1.5 (the start is the box's centre).
box = Box(lower=np.full(18, -5.0), upper=np.full(18, 5.0))
result = minimize(RandomLocalSearch(), lambda X: ((X - 1.5) ** 2).sum(axis=1), box, seed=1, max_evals=3000)
print(f"sphere: f = {result.fun:.3g} after {result.nfev} evaluations, from {18 * 1.5**2:g} ({result.message})")

# 2. The PUMA's PID, beside CMA-ES, on the first second of the circle, three seeds each, and the ERT table.
runs = {}
for method in (RandomLocalSearch(), "cma"):
    label = method if isinstance(method, str) else method.name
    tuned = [puma_env.tune(method, "circle", seed=seed, max_evals=120, quiet=True, duration=1.0) for seed in range(3)]
    runs[label] = [Run.from_history(t.result.history, budget=120, label=label) for t in tuned]
f_best = best_value(run for group in runs.values() for run in group)
print(f"ERT (episodes to f_best·(1 + ε), f_best = {f_best:.5g}):")
print(f"{'method':14}" + "".join(f"{f'ε={eps:g}':>10}" for eps in EPSILONS))
for label, group in runs.items():
    print(f"{label:14}" + "".join(f"{ert:10.4g}" for ert in ert_per_target(group, targets(f_best))))
