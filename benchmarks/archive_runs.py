"""Regenerate the benchmark suite's archive of reference runs from `bench_tuners.py` run files.

Reads every `*.json` run file in the given directories whose name marks a whole-path run (`_full`; see
`puma_env.benchmark.archive.RUN_FILE`), keeps each run's improvements (evaluations, best so far) and writes
them to `puma_env/benchmark/archive/runs.csv` (or `--archive FILE`). Other files are skipped and counted.

Run: python benchmarks/archive_runs.py --runs DIR [DIR ...] [--archive FILE]
"""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

from puma_env.benchmark.archive import ARCHIVE, bench_run, write_archive


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", nargs="+", type=Path, required=True, help="directories of bench_tuners.py runs")
    parser.add_argument("--archive", type=Path, default=ARCHIVE, help="the CSV to write (default: the package's)")
    args = parser.parse_args()
    runs, skipped = [], 0
    for directory in args.runs:
        if not directory.is_dir():
            parser.error(f"--runs: no such directory: {directory}")
        for path in sorted(directory.glob("*.json")):
            run = bench_run(path)
            if run is None:
                skipped += 1
            else:
                runs.append(run)
    rows = write_archive(runs, args.archive)
    counts = Counter((r.problem, r.method) for r in runs)
    print(f"{args.archive}: {rows} rows from {len(runs)} whole-path runs ({skipped} other files skipped)")
    for (problem, method), n in sorted(counts.items()):
        print(f"  {problem:22s} {method:26s} {n} runs")


if __name__ == "__main__":
    main()
