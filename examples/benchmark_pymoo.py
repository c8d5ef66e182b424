"""Benchmark a pymoo algorithm on a constrained problem of the suite: the Ms margins are pymoo's inequality
constraints (G <= 0 feasible, so G = -margin), each generation one vectorized batch in the unit cube, then the
ERT table beside the archive's reference runs. A small budget: a demonstration, not a measurement.
Needs the 'bench' extra (pip install -e ".[bench]").

Run: python examples/benchmark_pymoo.py [RUN_ROOT]   (default: a new temporary directory)
"""

import sys
import tempfile
from pathlib import Path

from pymoo.algorithms.soo.nonconvex.ga import GA
from pymoo.core.problem import Problem
from pymoo.optimize import minimize

from puma_env import benchmark

root = Path(sys.argv[1] if len(sys.argv) > 1 else tempfile.mkdtemp(prefix="benchmark-pymoo-"))


class Tuning(Problem):
    def __init__(self, p, f):
        super().__init__(n_var=p.dimension, n_obj=1, n_ieq_constr=p.n_constraints, xl=0.0, xu=1.0)
        self.p, self.f = p, f

    def _evaluate(self, U, out, *args, **kwargs):
        X = self.p.from_unit(U)
        out["F"], out["G"] = self.f(X), -self.p.constraint(X)


with benchmark.problem("hardware/circle") as p:
    for seed in (1, 2):
        with benchmark.observe(p, root / f"ga-{seed}", optimizer="pymoo-ga", seed=seed) as f:
            minimize(Tuning(p, f), GA(pop_size=10), ("n_eval", 40), seed=seed)
print(benchmark.compare([root / "ga-1", root / "ga-2"], out=root / "compare").table)
