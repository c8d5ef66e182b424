"""The reproduction's projected tuning time against the time its runs then take, on one machine in one run.

`puma_env.reproduction.projection.projected_seconds` prices what each run will do (its batch sizes, its
method's own time, the overhead of a run) with measurements taken here. This runs a reproduction
(`reproduce`, quick protocol, no robustness study, no videos) and prints the projection, the measured wall
time of its tuning runs and their ratio. tests/test_reproduce.py checks the ratio on a far smaller
protocol; the quick protocol takes minutes, the more so under the hardware preset, so its ratio is printed
here. Under the hardware preset the projection counts every evaluation as simulated: an upper bound.

Run: python benchmarks/bench_projection.py [--preset paper|hardware] [--seeds N] [--generations N]
     [--max-evals N] [--scheduler ADDRESS]
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile

from puma_env.distributed import cluster_for
from puma_env.reproduction.reproduce import QUICK, reproduce


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", choices=("paper", "hardware"), default="paper")
    parser.add_argument("--seeds", type=int, default=QUICK.seeds)
    parser.add_argument("--generations", type=int, default=QUICK.ga_generations, help="the GA's generations")
    parser.add_argument("--max-evals", type=int, default=QUICK.evals, help="every other method's episodes")
    parser.add_argument("--scheduler", help="a Dask scheduler (local:N for N workers here); default: this process")
    args = parser.parse_args()
    protocol = dataclasses.replace(QUICK, seeds=args.seeds, ga_generations=args.generations, evals=args.max_evals)
    with tempfile.TemporaryDirectory() as out, cluster_for(args.scheduler) as cluster:
        rep = reproduce(out, protocol=protocol, preset=args.preset, robustness=False, videos=False, cluster=cluster)
    print(f"{protocol.seeds} seeds, GA {protocol.ga_generations} generations, {protocol.evals} episodes, "
          f"{args.preset} preset, {'here' if cluster is None else args.scheduler}: projected "
          f"{rep.projected_tuning_time:.1f} s, the tuning runs took {rep.tuning_time:.1f} s, "
          f"ratio {rep.projected_tuning_time / rep.tuning_time:.2f}")


if __name__ == "__main__":
    main()
