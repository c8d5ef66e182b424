"""The PUMA tuning problems as a benchmark suite: bring your own optimizer.

    from puma_env import benchmark

    with benchmark.problem("hardware/circle") as p, benchmark.observe(p, "runs/mine-1", optimizer="mine", seed=1) as f:
        values = f(X)                     # X (n, 18) gains in [p.lower, p.upper]: ITSE per point, one episode each
    benchmark.compare(["runs/mine-1"])    # ERT table and ECDF beside the archive's reference runs

`problems()` lists the names; `problem(name)` is a `BenchmarkProblem` (`puma_env.benchmark.problem`);
`observe` logs a run (`puma_env.benchmark.observe`, format in `puma_env.benchmark.runlog`); `compare` ranks runs
by runtime to target (`puma_env.benchmark.compare`) against the archive (`puma_env.benchmark.archive`).
Guide: docs/benchmark.md.
"""

from puma_env.benchmark.compare import Comparison, compare
from puma_env.benchmark.observe import Observed, observe
from puma_env.benchmark.problem import BenchmarkProblem, problem
from puma_env.benchmark.runlog import read_run
from puma_env.benchmark.suite import problems

__all__ = ["BenchmarkProblem", "Comparison", "Observed", "compare", "observe", "problem", "problems", "read_run"]
