"""`puma560 bench`: the tuning problems as a benchmark suite: `bench problems` lists them, `bench compare` sets
observed runs beside the archive's reference runs."""

from __future__ import annotations

import argparse

from puma_env.cli.options import Groups


def add(sub: argparse._SubParsersAction, groups: Groups) -> None:
    """The `bench` command and its two subcommands."""
    bench = sub.add_parser("bench", help="the tuning problems as a benchmark suite for any optimizer (docs: "
                           "benchmark your optimizer)", description="the tuning problems as a benchmark suite")
    bench_sub = bench.add_subparsers(dest="bench_command", required=True, metavar="{problems,compare}")
    listing = bench_sub.add_parser("problems", help="the suite's problems, their constraint and f_best",
                                   parents=[groups.messages])
    listing.set_defaults(func=problems)
    compared = bench_sub.add_parser("compare", help="ERT table and ECDF of observed runs beside the archive's "
                                    "reference runs", parents=[groups.messages])
    compared.set_defaults(func=compare)
    compared.add_argument("runs", nargs="+", metavar="RUN_DIR", help="run directories written by "
                          "puma_env.benchmark.observe")
    compared.add_argument("--problem", help="compare the runs of this problem (needed when the runs are of several; "
                          "`puma560 bench problems` lists them)")
    compared.add_argument("--out", default="benchmark-compare",
                          help="directory for ert.csv and the ECDF figure (default: benchmark-compare)")
    compared.add_argument("--archive", help="the reference runs' CSV, as "
                          "benchmarks/archive_runs.py writes it (default: the package's archive)")


def problems(_: argparse.Namespace) -> None:
    """List the suite's problems with their constraint and f_best."""
    from puma_env.benchmark import problem, problems
    from tuners.runtime_report import markdown_table

    rows = []
    for name in problems():
        with problem(name) as p:
            bound = "none" if p.ms_bound is None else f"Ms <= {p.ms_bound:g} per joint"
            rows.append([name, p.dimension, bound, p.f_best, p.f_best_source])
    print("\n".join(markdown_table(["problem", "dimension", "constraint", "f_best", "f_best source"], rows)))


def compare(args: argparse.Namespace) -> None:
    """Compare observed runs with the archive's: print the ERT table, write it and the ECDF."""
    from puma_env.benchmark import compare

    comparison = compare(args.runs, args.problem, args.out, *([args.archive] if args.archive else []))
    print(f"{comparison.problem}: ERT in evaluations (episodes) to f_best·(1 + ε)")
    print(comparison.table)
    if comparison.beaten:
        print(f"a compared run beat the problem's f_best: the targets are relative to its value "
              f"{comparison.rows[0][3]}")
    print(f"wrote {comparison.csv} and {comparison.ecdf}")
