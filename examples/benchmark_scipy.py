"""Benchmark SciPy's optimizers on a problem of the suite: Powell (one point at a time) and differential evolution
(vectorized, a population per call), both in the unit cube the shipped methods search, then their ERT table beside
the archive's reference runs. Small budgets: a demonstration, not a measurement.

Run: python examples/benchmark_scipy.py [RUN_ROOT]   (default: a new temporary directory)
"""

import sys
import tempfile
from pathlib import Path

from scipy.optimize import differential_evolution, minimize

from puma_env import benchmark

root = Path(sys.argv[1] if len(sys.argv) > 1 else tempfile.mkdtemp(prefix="benchmark-scipy-"))
bounds = [(0.0, 1.0)] * 18
with benchmark.problem("paper/circle") as p:
    with benchmark.observe(p, root / "powell-1", optimizer="scipy-powell", seed=1) as f:
        minimize(lambda u: f(p.from_unit(u)), p.to_unit(p.x0), method="Powell", bounds=bounds,
                 options={"maxfev": 60})
    with benchmark.observe(p, root / "de-1", optimizer="scipy-de", seed=1) as f:
        differential_evolution(lambda U: f(p.from_unit(U.T)), bounds, popsize=2, maxiter=2, seed=1,
                               vectorized=True, updating="deferred", polish=False, x0=p.to_unit(p.x0))
    print(f"{p.name}: {p.evaluations} episodes in all")
print(benchmark.compare([root / "powell-1", root / "de-1"], out=root / "compare").table)
