"""Logging a run: `observe(problem, out_dir, ...)` wraps a problem's objective so that every batch is written.

    with problem("hardware/circle") as p, observe(p, "runs/rs-1", optimizer="random-search", seed=1) as f:
        values = f(X)   # the same values as p(X), counted by p, and appended to runs/rs-1/evaluations.jsonl
        r = f.residuals(X)  # p.residuals(X), logged as their values (each row's sum of squares)

The run directory holds one run (`puma_env.benchmark.runlog` describes its format) and a lock for as long
as it is observed, so two processes cannot write one run. Reopening a directory that holds a run of the
same problem, optimizer, version and seed continues it: the count and the best so far go on from the file
(a torn last line is dropped first); a run of anything else there is refused, naming what differs.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from types import TracebackType

import numpy as np

import puma_env
from puma_env.benchmark.problem import BenchmarkProblem
from puma_env.benchmark.runlog import RUN_NAME, append_line, batch_line, header_line, read_run
from puma_env.rundir import RunDirectoryError, run_directory, run_kind, write_text


class Observed:
    """A problem's counted objective that logs every batch to a run directory (see the module docs).

    `evaluations` and `best` are the run's so far, earlier sessions' included."""

    evaluations: int
    best: float

    def __init__(self, problem: BenchmarkProblem, out_dir: str | os.PathLike, optimizer: str,
                 seed: int | None = None, version: str = ""):
        if not isinstance(problem, BenchmarkProblem):
            raise TypeError(f"observe needs a problem of the suite (puma_env.benchmark.problem), got "
                            f"{type(problem).__name__}")
        if not isinstance(optimizer, str) or not optimizer.strip():
            raise ValueError(f"optimizer must be a non-empty name, got {optimizer!r}")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
            raise ValueError(f"seed must be an integer or None, got {seed!r}")
        self.problem = problem
        self.path = Path(out_dir) / RUN_NAME
        kind = run_kind(out_dir)
        if kind not in (None, "bench"):
            raise RunDirectoryError(f"this directory holds a {kind} run, not a benchmark run", out_dir)
        self._lock = contextlib.ExitStack()
        self._lock.enter_context(run_directory(out_dir, resume=True))
        try:
            self._open(optimizer, seed, str(version))
        except BaseException:
            self._lock.close()
            raise

    def _open(self, optimizer: str, seed: int | None, version: str) -> None:
        asked = header_line(self.problem.name, optimizer, version, seed, puma_env.__version__)
        if not self.path.exists():
            write_text(self.path, asked.decode())
            self.evaluations, self.best = 0, float("inf")
            return
        run = read_run(self.path.parent)
        wanted = {"problem": self.problem.name, "optimizer": optimizer, "optimizer_version": version, "seed": seed}
        differ = [f"{k}: {run.header[k]!r} in the run, {v!r} asked" for k, v in wanted.items() if run.header[k] != v]
        if differ:
            raise RunDirectoryError("this directory holds another run (" + "; ".join(differ) + "): observe it into "
                                    "a directory of its own", self.path.parent)
        with open(self.path, "r+b") as fh:
            fh.truncate(run.size)
        self.evaluations, self.best = run.evaluations, run.best

    def __call__(self, X: object) -> np.ndarray | float:
        """The problem's values of X (as `BenchmarkProblem.__call__`), logged as one batch."""
        self._check_open()
        values = self.problem(X)
        self._log(X, np.atleast_1d(np.asarray(values, dtype=float)))
        return values

    def residuals(self, X: object) -> np.ndarray:
        """The problem's residuals of X (as `BenchmarkProblem.residuals`); logged as one batch of their values,
        each row's sum of squares (inf for a row of inf)."""
        self._check_open()
        residuals = self.problem.residuals(X)
        rows = np.atleast_2d(residuals)
        finite = np.isfinite(rows).all(axis=1)
        self._log(X, np.where(finite, np.sum(np.where(finite[:, None], rows, 0.0) ** 2, axis=1), np.inf))
        return residuals

    def _check_open(self) -> None:
        if self.path is None:
            raise RuntimeError("this observer is closed")

    def _log(self, X: object, values: np.ndarray) -> None:
        self.evaluations += len(values)
        self.best = float(min(self.best, values.min()))
        append_line(self.path, batch_line(np.atleast_2d(np.asarray(X, dtype=float)), values, self.evaluations,
                                          self.best))

    def close(self) -> None:
        """Release the run directory's lock (idempotent); the problem stays open."""
        self._lock.close()
        self.path = None

    def __enter__(self) -> Observed:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def observe(problem: BenchmarkProblem, out_dir: str | os.PathLike, optimizer: str, seed: int | None = None,
            version: str = "") -> Observed:
    """A counted, logged objective of `problem` writing to the run directory `out_dir` (see the module docs).

    Args:
        problem: from `puma_env.benchmark.problem(name)`.
        out_dir: the run directory, made if missing; one run per directory.
        optimizer: the optimizer's name, as the comparison labels its runs.
        seed: the run's seed (recorded; runs of one optimizer with different seeds are its repetitions).
        version: the optimizer's version (recorded, and checked when the run is continued).
    """
    return Observed(problem, out_dir, optimizer, seed, version)
