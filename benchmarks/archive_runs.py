"""Regenerate the benchmark suite's archive of reference runs from `bench_tuners.py` run files, and print it.

Reads every `*.json` run file in the given directories whose name marks a whole-path run (`_full`; see
`puma_env.benchmark.archive.RUN_FILE`), keeps each run's improvements (evaluations, best so far) and writes
them to `puma_env/benchmark/archive/runs.csv` (or `--archive FILE`). Other files are skipped and counted.

`--table`: the archive as one Markdown table (docs/tuners.md): per problem and method, the methods ordered by
the median of their runs' best ITSE, the runs, the ERT in episodes to f_best·(1 + ε) for each ε of the ladder
(the ε = 0.01 column bold), how many runs came within 1.01·f_best and that median; f_best is the problem's
(`puma560 bench problems`: the lower of the shipped tuned gains' and the archive's best). With `--runs` it is
printed after the archive is written; without, of the archive as it is.

Run: python benchmarks/archive_runs.py --runs DIR [DIR ...] [--archive FILE] [--table]
     python benchmarks/archive_runs.py --table [--archive FILE]
"""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

import numpy as np

from puma_env.benchmark.archive import ARCHIVE, RecordedRun, bench_run, read_archive, write_archive
from puma_env.benchmark.reference import best_known
from puma_env.benchmark.suite import split_name
from tuners.runtime import EPSILONS
from tuners.runtime_report import MEDIAN_EPSILON, ert_rows

PRESET_ORDER = ("hardware", "paper")
SCENARIO_ORDER = ("circle", "butterfly+D", "butterfly")


def number(value: float, digits: int) -> str:
    """A table cell: `digits` significant digits, inf as ∞."""
    return "∞" if np.isinf(value) else f"{value:.{digits}g}"


def final_best(run: RecordedRun) -> float:
    """The lowest ITSE a recorded run found (inf if it found no feasible gains)."""
    return run.history[-1].best if run.history else np.inf


def archive_table(archive: Path) -> list[str]:
    """The Markdown lines of `--table` for the archive CSV at `archive`."""
    recorded = read_archive(archive)

    def order(name: str) -> tuple[int, int]:
        preset, scenario = split_name(name)
        return PRESET_ORDER.index(preset), SCENARIO_ORDER.index(scenario)

    bold = EPSILONS.index(MEDIAN_EPSILON)
    ladder = " | ".join(f"ε={eps:g}" for eps in EPSILONS[1:])
    lines = [f"| preset, scenario (f_best) | method | runs | ERT ε={EPSILONS[0]:g} | {ladder} | "
             f"reached ε={MEDIAN_EPSILON:g} | median best ITSE |",
             "|---|---|---|" + "---|" * len(EPSILONS) + "---|---|"]
    for name in sorted(recorded, key=order):
        preset, scenario = split_name(name)
        f_best = best_known(name, archive).value
        bests = {method: [final_best(r) for r in runs] for method, runs in recorded[name].items()}
        methods = dict(sorted(recorded[name].items(), key=lambda item: np.median(bests[item[0]])))
        rows = ert_rows({scenario: methods}, known_best={scenario: f_best})
        for first, row in enumerate(rows):
            erts = [number(v, 4) for v in row[4:4 + len(EPSILONS)]]
            erts[bold] = f"**{erts[bold]}**"
            best = bests[row[1]]
            reached = sum(b <= f_best * (1 + MEDIAN_EPSILON) for b in best)
            label = f"{preset}, {scenario} ({f_best:.6g})" if first == 0 else ""
            lines.append(f"| {label} | {row[1]} | {row[2]} | {' | '.join(erts)} | {reached}/{len(best)} | "
                         f"{number(float(np.median(best)), 6)} |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", nargs="+", type=Path, help="directories of bench_tuners.py runs")
    parser.add_argument("--archive", type=Path, default=ARCHIVE, help="the CSV to write (default: the package's)")
    parser.add_argument("--table", action="store_true", help="print the archive as one Markdown table")
    args = parser.parse_args()
    if args.runs is None and not args.table:
        parser.error("give --runs DIR ... (to regenerate the archive), --table (to print it), or both")
    if args.runs is not None:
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
    if args.table:
        print("\n".join(archive_table(args.archive)))


if __name__ == "__main__":
    main()
