"""Benchmark a nevergrad optimizer on a constrained problem of the suite through its ask/tell interface: batches
of candidates in the unit cube, each told its ITSE (inf where its loops break the Ms bound), then its ERT table
beside the archive's reference runs. A small budget: a demonstration, not a measurement.

Run: python examples/benchmark_nevergrad.py [RUN_ROOT]   (default: a new temporary directory)
"""

import sys
import tempfile
from pathlib import Path

import nevergrad as ng
import numpy as np

from puma_env import benchmark

root = Path(sys.argv[1] if len(sys.argv) > 1 else tempfile.mkdtemp(prefix="benchmark-nevergrad-"))
with benchmark.problem("hardware/circle") as p:
    for seed in (1, 2):
        space = ng.p.Array(init=p.to_unit(p.x0)).set_mutation(sigma=0.05).set_bounds(0.0, 1.0)
        space.random_state = np.random.RandomState(seed)
        optimizer = ng.optimizers.NGOpt(parametrization=space, budget=40, num_workers=8)
        with benchmark.observe(p, root / f"ngopt-{seed}", optimizer="nevergrad-ngopt", seed=seed) as f:
            while optimizer.num_ask < optimizer.budget:
                asked = [optimizer.ask() for _ in range(optimizer.num_workers)]
                for candidate, value in zip(asked, f(p.from_unit([c.value for c in asked])), strict=True):
                    optimizer.tell(candidate, value)
print(benchmark.compare([root / "ngopt-1", root / "ngopt-2"], out=root / "compare").table)
