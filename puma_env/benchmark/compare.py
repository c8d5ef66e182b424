"""Comparing observed runs with the archive's: the ERT table and the ECDF figure of one problem.

The definitions are the reports' (`tuners.runtime_report` on `tuners.runtime`): runs are
grouped by optimizer (an observed run's label is its optimizer's name), each run's budget B_i is the
evaluations it spent, and the targets are f_best·(1 + ε) with f_best the problem's (`BenchmarkProblem.f_best`),
or a run's lower best if one of the compared runs beat it (then every row's targets move with it, and
`Comparison.beaten` says so).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from puma_env.benchmark.archive import ARCHIVE, Improvement, RecordedRun, read_archive
from puma_env.benchmark.reference import best_known
from puma_env.benchmark.runlog import RunLog, read_run
from puma_env.benchmark.suite import problem_dimension, problem_options, split_name
from puma_env.rundir import write_csv
from tuners.runtime_report import ert_header, ert_rows, markdown_table, write_ecdf

TABLE_NAME = "ert.csv"


@dataclass(frozen=True)
class Comparison:
    """The comparison's rows (`runtime_report.ert_header`), its Markdown lines and the files written."""

    problem: str
    header: list[str]
    rows: list[list[object]]
    table: str
    csv: Path | None
    ecdf: Path | None
    beaten: bool


def observed_run(log: RunLog) -> RecordedRun:
    """A run log's improvements, in the archive's shape (its budget the evaluations it spent)."""
    history, best = [], float("inf")
    for batch in log.batches:
        if batch.best < best:
            best = batch.best
            history.append(Improvement(batch.evaluations, batch.best))
    return RecordedRun(log.header["problem"], log.header["optimizer"], log.header["seed"] or 0, log.evaluations,
                       log.evaluations, tuple(history))


def compare(run_dirs: Sequence[str | os.PathLike], problem: str | None = None,
            out: str | os.PathLike | None = None, archive: str | os.PathLike = ARCHIVE) -> Comparison:
    """ERT rows of the observed runs beside the archive's methods on their problem, and with `out` the table as
    CSV (`ert.csv`) and the ECDF figure (`ecdf_<problem>.png`) written there. `archive`: the reference runs'
    CSV (default: the package's; another one, written by `benchmarks/archive_runs.py`, also sets f_best).

    Raises:
        ValueError: no runs, a directory that is not a run or holds no evaluations, a run whose points have
            another dimension than its problem's, runs of several problems without `problem`, no run of
            `problem`, or an observed optimizer named like an archived method.
    """
    if not run_dirs:
        raise ValueError("compare needs at least one run directory")
    logs = [read_run(d) for d in run_dirs]
    for log in logs:
        try:
            problem_options(log.header["problem"])
        except ValueError as error:
            raise ValueError(f"{log.path}: {error}") from None
        if not log.batches:
            raise ValueError(f"{log.path}: the run has no evaluations yet")
        dimension = problem_dimension(log.header["problem"])
        wrong = next((i for i, batch in enumerate(log.batches) if batch.points.shape[1] != dimension), None)
        if wrong is not None:
            raise ValueError(f"{log.path}: line {wrong + 2} holds points of {log.batches[wrong].points.shape[1]} "
                             f"coordinates, but a point of {log.header['problem']} has {dimension} (its gains): "
                             "not a run of that problem")
    if problem is not None:
        problem_options(problem)
        logs = [log for log in logs if log.header["problem"] == problem]
        if not logs:
            raise ValueError(f"none of the runs is of {problem}")
    names = sorted({log.header["problem"] for log in logs})
    if len(names) > 1:
        where = "; ".join(f"{n}: {', '.join(str(g.path) for g in logs if g.header['problem'] == n)}" for n in names)
        raise ValueError(f"the runs are of different problems ({where}); choose one with --problem "
                         "(Python: problem=...)")
    name = names[0]
    observed: dict[str, list[RecordedRun]] = {}
    for log in logs:
        observed.setdefault(log.header["optimizer"], []).append(observed_run(log))
    archived = read_archive(Path(archive)).get(name, {})
    clash = sorted(set(observed) & set(archived))
    if clash:
        where = ", ".join(str(log.path) for log in logs if log.header["optimizer"] in clash)
        raise ValueError(f"the observed optimizer names {', '.join(clash)} are also the archive's methods: name "
                         f"those runs ({where}) otherwise")
    _, scenario = split_name(name)
    groups = {scenario: {**observed, **archived}}
    f_best = best_known(name, Path(archive)).value
    rows = [[name, *row[1:]] for row in ert_rows(groups, known_best={scenario: f_best})]
    header = ["problem", *ert_header()[1:]]
    table = "\n".join(markdown_table(header, rows))
    csv_path = ecdf_path = None
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        csv_path = out / TABLE_NAME
        write_csv(csv_path, header, rows)
        ecdf_path = write_ecdf(groups, str(problem_options(name)["preset"]), out, {scenario: f_best},
                               f"ecdf_{name.replace('/', '_')}")
    return Comparison(name, header, rows, table, csv_path, ecdf_path, bool(rows) and rows[0][3] < f_best)
