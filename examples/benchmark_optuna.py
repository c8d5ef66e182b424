"""Benchmark an Optuna sampler on a problem of the suite through its ask/tell interface: one trial per episode,
18 unit-cube coordinates per trial, then the ERT table beside the archive's reference runs. A small budget: a
demonstration, not a measurement.

Run: python examples/benchmark_optuna.py [RUN_ROOT]   (default: a new temporary directory)
"""

import sys
import tempfile
from pathlib import Path

import optuna

from puma_env import benchmark

optuna.logging.set_verbosity(optuna.logging.WARNING)
root = Path(sys.argv[1] if len(sys.argv) > 1 else tempfile.mkdtemp(prefix="benchmark-optuna-"))
with benchmark.problem("paper/circle") as p:
    for seed in (1, 2):
        study = optuna.create_study(sampler=optuna.samplers.TPESampler(seed=seed))
        study.enqueue_trial({f"u{i}": u for i, u in enumerate(p.to_unit(p.x0))})
        with benchmark.observe(p, root / f"tpe-{seed}", optimizer="optuna-tpe-example", seed=seed) as f:
            for _ in range(30):
                trial = study.ask()
                study.tell(trial, f(p.from_unit([trial.suggest_float(f"u{i}", 0, 1) for i in range(p.dimension)])))
print(benchmark.compare([root / "tpe-1", root / "tpe-2"], out=root / "compare").table)
