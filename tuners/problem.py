"""What every method sees: a counted, recorded, checkpointed batch objective.

A method is a plain loop that calls `Problem.evaluate(U)` (or
`Problem.evaluate_blocks(U)`, for the parts of a block objective) with a batch of
unit-cube points (one engine call per generation or poll set) and
`Problem.end_iteration()` after each generation or iteration. The problem

* maps points to the user's units and calls the user's batch objective;
* treats NaN and -inf as +inf, so a diverged candidate is simply the worst, and sums
  block scores into values (`BatchObjective`);
* keeps the best point, the evaluation count and the per-iteration history;
* enforces the budgets by raising `Stop` (the method's loop unwinds and the
  driver returns the best so far);
* writes a checkpoint after every iteration and replays one on resume.

Checkpoints (`tuners.checkpoint`, JSON lines). A checkpoint file holds the
run's settings and seed, then one record per finished iteration with that
iteration's evaluations (points, values and blocks, in order) and the
elapsed time. Each record is appended with a single write, so a process
killed mid-write leaves at most a torn last record, which reading detects
and drops: what is read is always the run up to a finished iteration (the
file is atomic per iteration, and appending costs microseconds where
rewriting a growing file would not). Resuming re-runs the method from its
seed against the recorded evaluations: each batch it asks for is checked
bit for bit against the record and answered from it, without calling the
objective, until the record is exhausted; from there the run continues
live, appending to the same file. Because each method is deterministic
given its seed, the resumed run ends with the identical result of an
uninterrupted one, and an interruption loses at most the iteration that was
running. The same mechanism serves our own methods and CMA-ES and SciPy's
optimizers, whose internal state cannot be saved.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tuners.checkpoint import (
    CheckpointMismatch,
    CheckpointWriter,
    Evaluation,
    InvalidCheckpoint,
    header_record,
    mismatches,
    read_checkpoint,
)
from tuners.space import Box
from tuners.validation import check_integer, check_number, real_points

if TYPE_CHECKING:
    from tuners.loops import Loops

log = logging.getLogger("tuners")

BatchObjective = Callable[[np.ndarray], np.ndarray]
"""Maps points (n, d) in the user's units to values (n,), or to block scores (n, b).

Block scores are the parts an objective is a sum of (one ITSE per joint, for
instance): the value of a point is its row's sum, `blocks.sum(axis=1)` as
numpy computes it, and inf if any of its blocks is not finite. inf, -inf or
NaN marks a failure, and each counts as +inf: a -inf (no real score is one)
must not become the best point of a run.
"""


def values_and_gram(returned: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(values (n,), Gram matrix (n, n)) of the residuals (n, m) a residual objective returned for n points.

    The value of a point is the sum of squares of its residuals, the Gram
    matrix's diagonal: gram[i, k] = r_i·r_k (`np.einsum`, which sums without
    BLAS, so the same residuals give the same bits on any number of threads).
    A row with a non-finite residual has the value inf and an inf row and
    column in the Gram matrix.
    """
    residuals = real_points("the residual objective's residuals", returned)
    if residuals.ndim != 2 or residuals.shape[0] != n or residuals.shape[1] < 1:
        raise ValueError(f"a residual objective must return residuals (n, m) for {n} points, "
                         f"got shape {residuals.shape}")
    finite = np.isfinite(residuals).all(axis=1)
    clean = np.where(finite[:, None], residuals, 0.0)
    gram = np.einsum("im,km->ik", clean, clean)
    gram[~finite, :] = np.inf
    gram[:, ~finite] = np.inf
    return np.diagonal(gram).copy(), gram


def values_and_blocks(returned: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray | None]:
    """(values (n,), blocks (n, b) or None) of what a batch objective returned for n points.

    NaN and -inf become inf, in values and in blocks alike; a row with a
    non-finite block has the value inf.
    """
    out = real_points("the objective's values", returned)
    failed = np.isnan(out) | (out == -np.inf)
    if out.ndim == 2 and out.shape[0] == n and out.shape[1] >= 1:
        blocks = np.where(failed, np.inf, out)
        with np.errstate(invalid="ignore"):
            values = blocks.sum(axis=1)
        values[~np.isfinite(blocks).all(axis=1)] = np.inf
        return values, blocks
    if out.shape != (n,):
        raise ValueError(f"the objective must return {n} values (n,) or block scores (n, b) for {n} points, "
                         f"got shape {out.shape}")
    return np.where(failed, np.inf, out), None


class Stop(Exception):
    """Raised inside a method's loop when a budget or stopping rule ends the run."""


class Finished(Stop):
    """A method's own stopping rule ended it (a hybrid then moves to its next stage)."""


class StageEnd(Exception):
    """The current stage of a hybrid used up its iterations."""


@dataclass
class IterationRecord:
    """One row of a run's history."""

    iteration: int
    nfev: int
    best: float
    """Best value found so far."""
    mean: float
    """Mean of the iteration's finite values (the population's, for a GA), or NaN."""
    wall_time: float
    """Seconds since the run started (checkpointed runs add up their sessions)."""


@dataclass
class Result:
    """The outcome of a tuning run: best point and value, counts, history, time."""

    x: np.ndarray
    fun: float
    nfev: int
    nit: int
    history: list[IterationRecord]
    wall_time: float
    message: str
    method: str
    seed: int
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The result as JSON-safe data: finite floats stay floats (`json` writes them with `repr`, so they
        read back exactly), inf and NaN become the strings "inf", "-inf", "nan"; `extra` must be JSON-safe."""
        data = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        data["x"] = [_json_float(v) for v in self.x]
        data["fun"] = _json_float(self.fun)
        data["wall_time"] = _json_float(self.wall_time)
        data["history"] = [{k: _json_float(v) if isinstance(v, float) else v for k, v in dataclasses.asdict(h).items()}
                           for h in self.history]
        return data

    @classmethod
    def from_dict(cls, data: dict) -> Result:
        """The exact inverse of `to_dict`."""
        return cls(**{**data, "x": np.array([float(v) for v in data["x"]]), "fun": float(data["fun"]),
                      "wall_time": float(data["wall_time"]),
                      "history": [IterationRecord(**{k: float(v) if isinstance(v, str) else v for k, v in h.items()})
                                  for h in data["history"]]})


def _json_float(value: float) -> float | str:
    value = float(value)
    return value if math.isfinite(value) else repr(value)


@dataclass
class Budget:
    """Stopping rules shared by every method (None: no limit)."""

    max_evals: int | None = None
    max_iter: int | None = None
    target: float | None = None
    """Stop once a value <= target is found."""

    def __post_init__(self) -> None:
        for name in ("max_evals", "max_iter"):
            check_integer(name, getattr(self, name), optional=True)
        check_number("target", self.target, optional=True)


class Problem:
    """A batch objective with budgets, history, progress and checkpoints."""

    def __init__(
        self,
        objective: BatchObjective,
        box: Box,
        budget: Budget,
        *,
        method: str,
        seed: int,
        checkpoint: str | os.PathLike | None = None,
        resume: bool = False,
        overwrite: bool = False,
        callback: Callable[[IterationRecord], bool | None] | None = None,
        quiet: bool = True,
        settings: dict | None = None,
        identity: object = None,
        residuals: bool = False,
        constraint: Callable[[np.ndarray], np.ndarray] | None = None,
        loops: Loops | None = None,
    ):
        """`checkpoint` is continued with `resume`, replaced with `overwrite`, and otherwise must not exist yet
        (FileExistsError): a new run never silently destroys an earlier run's record.

        `residuals`: the objective returns residuals (n, m), its value their sum of squares (a method's
        `residuals` flag); `constraint`: points (n, d) in the user's units to (n, c), feasible where every
        entry is <= 0, computed without an evaluation (see `constraints`); `loops`: a model of the loops the
        point's gains close, for model-based methods (`tuners.migo`)."""
        self.objective = objective
        self.loops = loops
        self.residuals = residuals
        self.constraint = constraint
        self.box = box
        self.budget = budget
        self.method = method
        self.seed = seed
        self.callback = callback
        self.quiet = quiet
        self.checkpoint = Path(checkpoint) if checkpoint is not None else None
        if self.checkpoint is not None and self.checkpoint.suffix == ".pkl":
            raise InvalidCheckpoint(f"{self.checkpoint}: checkpoints are JSON lines (.jsonl) now; the pickle "
                                    f"format of earlier versions is neither read nor written")
        if self.checkpoint is not None and not (resume or overwrite) and self.checkpoint.exists():
            raise FileExistsError(f"{self.checkpoint} holds an earlier run's checkpoint: resume it (resume=True) "
                                  f"or replace it (overwrite=True)")
        self.header = header_record(method, seed, {"dim": box.dim, **(settings or {})}, identity)
        self.nfev = 0
        self.nit = 0
        self.best_u: np.ndarray | None = None
        self.best_f = np.inf
        self.history: list[IterationRecord] = []
        self._pending: list[Evaluation] = []
        self._replay: list[Evaluation] = []
        self._replay_times: list[float] = []
        self._iteration_values: list[np.ndarray] = []
        self._start = time.perf_counter()
        self._time_offset = 0.0
        self.message = "budget exhausted"
        self.stage_end: int | None = None
        """The iteration at which the current stage of a hybrid ends (`StageEnd`), or None."""
        self.switch_iteration: int | None = None
        """The iteration after which a hybrid moved to its second stage, or None."""
        self.extra: dict = {}
        self._kept: tuple[np.ndarray, np.ndarray] | None = None
        """The last residual batch's points and residuals, for `evaluate_residuals(..., against=...)`."""
        """What a method reports beside the result (JSON-safe), merged into `Result.extra`."""
        self._parts = "gram" if residuals else "blocks"
        self._writer = (None if self.checkpoint is None
                        else CheckpointWriter(self.checkpoint, self.header, parts=self._parts))
        if resume:
            self._load()

    # -- what methods call ------------------------------------------------

    def evaluate(self, U: np.ndarray) -> np.ndarray:
        """Values (n,) of unit-cube points U (n, d); NaN and -inf become inf."""
        return self._evaluate(U)[0]

    def evaluate_blocks(self, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values (n,) and block scores (n, b) of unit-cube points U (n, d).

        For objectives that return block scores (see `BatchObjective`), e.g.
        one ITSE per joint; a value is its row's sum, inf if a block is not
        finite. Counted, recorded and checkpointed exactly as `evaluate`.
        """
        values, blocks = self._evaluate(U)
        if blocks is None or self.residuals:
            raise ValueError("evaluate_blocks needs an objective that returns block scores (n, b), "
                             f"one row per point; this objective returns "
                             f"{'residuals (n, m)' if self.residuals else 'values (n,)'}")
        return values, blocks

    def evaluate_residuals(self, U: np.ndarray, against: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Values (n,) and the Gram matrix (n, n) of the residuals of unit-cube points U (n, d).

        For residual objectives (`residuals=True`): gram[i, k] = r_i·r_k, the
        value of point i is gram[i, i]. A batch that holds a point and its
        perturbations gives a Gauss-Newton method all it needs (JᵀJ, Jᵀr and
        rᵀr are linear combinations of these inner products), and the
        checkpoint keeps n² numbers instead of n·m residuals, which replay
        returns bit for bit. Counted, recorded and checkpointed as `evaluate`.

        `against`: a point (d,) of the previous residual batch; the Gram
        matrix then has a first column more (n, n + 1), the inner products
        r_i·r_against, so a point evaluated once serves as the base of the
        next batch's differences without being evaluated again. The problem
        keeps the previous batch's residuals for that, in memory; a resumed
        run, whose replayed batches have none, recomputes the one it is asked
        against once, without counting it (it was counted when first evaluated).
        """
        if not self.residuals:
            raise ValueError("evaluate_residuals needs a residual objective (a method with residuals = True), "
                             "whose points return residuals (n, m)")
        return self._evaluate(U, against=None if against is None else np.asarray(against, dtype=float))

    def constraints(self, U: np.ndarray) -> np.ndarray:
        """The constraint's values (n, c) at unit-cube points U (n, d), feasible where all are <= 0; (n, 0)
        without a constraint. Costs no evaluation and is not counted or recorded: it must be cheap."""
        U = np.atleast_2d(np.asarray(U, dtype=float))
        if self.constraint is None:
            return np.zeros((len(U), 0))
        values = np.asarray(self.constraint(self.box.from_unit(U)), dtype=float).reshape(len(U), -1)
        return np.where(np.isnan(values), np.inf, values)

    def _evaluate(self, U: np.ndarray, against: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        U = np.atleast_2d(np.asarray(U, dtype=float))
        if U.shape[1] != self.box.dim:
            raise ValueError(f"points must have {self.box.dim} coordinates, got shape {U.shape}")
        if self.budget.max_evals is not None:
            room = self.budget.max_evals - self.nfev
            if room <= 0:
                self.message = "evaluation budget exhausted"
                raise Stop
            U = U[:room]
        if self._replay:
            U_log, f, blocks = self._replay.pop(0)
            if U_log.shape != U.shape or not np.array_equal(U_log, U):
                raise CheckpointMismatch(
                    f"this run does not retrace its checkpoint {self.checkpoint} at evaluation {self.nfev + 1} "
                    f"(another version of the method or the objective?); start it afresh without resume")
        elif self.residuals:
            residuals = _finite_rows(self.objective(self.box.from_unit(U)), len(U))
            f, blocks = values_and_gram(residuals, len(U))
            if against is not None:
                blocks = np.hstack([_inner_products(residuals, self._kept_residuals(against))[:, None], blocks])
            self._kept = (U.copy(), residuals)
        else:
            f, blocks = values_and_blocks(self.objective(self.box.from_unit(U)), len(U))
        self._pending.append((U.copy(), f.copy(), None if blocks is None else blocks.copy()))
        self._iteration_values.append(f)
        self.nfev += len(U)
        i = int(np.argmin(f))
        if f[i] < self.best_f:
            self.best_f = float(f[i])
            self.best_u = U[i].copy()
        return f, blocks

    def _kept_residuals(self, point: np.ndarray) -> np.ndarray:
        """The residuals (m,) of `point`, a point of the previous residual batch (recomputed, uncounted, when that
        batch was replayed from the checkpoint)."""
        if self._kept is not None:
            rows = np.flatnonzero((self._kept[0] == point).all(axis=1))
            if rows.size:
                return self._kept[1][rows[0]]
        return _finite_rows(self.objective(self.box.from_unit(point[None])), 1)[0]

    def end_iteration(self, mean: float | None = None) -> None:
        """Close an iteration: history, progress, checkpoint, stopping rules."""
        self.nit += 1
        values = np.concatenate(self._iteration_values) if self._iteration_values else np.array([])
        self._iteration_values = []
        if mean is None:
            mean = finite_mean(values)
        replaying = bool(self._replay_times)  # this iteration is one the checkpoint records
        wall = self._replay_times.pop(0) if replaying else self.elapsed()
        record = IterationRecord(self.nit, self.nfev, self.best_f, float(mean), wall)
        self.history.append(record)
        if not self.quiet and not replaying:
            self._progress(record)
        if self._writer is not None and not replaying:
            self._writer.append(self.nit, self._pending, wall)
        self._pending = []
        if self.callback is not None and self.callback(record):
            self.message = "stopped by callback"
            raise Stop
        if self.budget.target is not None and self.best_f <= self.budget.target:
            self.message = "target reached"
            raise Stop
        if self.budget.max_iter is not None and self.nit >= self.budget.max_iter:
            self.message = "iteration budget exhausted"
            raise Stop
        if self.stage_end is not None and self.nit >= self.stage_end:
            raise StageEnd

    def finish(self, message: str) -> None:
        """A method's own stopping rule ended the run (e.g. mesh below tolerance)."""
        self.message = message
        raise Finished

    def exhausted(self) -> None:
        """The evaluation budget ran out inside a batch the method cannot use partly."""
        self.message = "evaluation budget exhausted"
        raise Stop

    # -- bookkeeping ------------------------------------------------------

    def elapsed(self) -> float:
        return self._time_offset + time.perf_counter() - self._start

    def result(self, extra: dict | None = None) -> Result:
        x = self.box.from_unit(self.best_u) if self.best_u is not None else np.full(self.box.dim, np.nan)
        return Result(x=x, fun=self.best_f, nfev=self.nfev, nit=self.nit, history=list(self.history),
                      wall_time=self.elapsed(), message=self.message, method=self.method, seed=self.seed,
                      extra=extra or {})

    def _progress(self, r: IterationRecord) -> None:
        rate = r.nfev / r.wall_time if r.wall_time > 0 else float("nan")
        left = ""
        if self.budget.max_evals is not None and rate > 0:
            left = f" | ~{_duration((self.budget.max_evals - r.nfev) / rate)} left"
        elif self.budget.max_iter is not None and r.iteration:
            left = f" | ~{_duration((self.budget.max_iter - r.iteration) * r.wall_time / r.iteration)} left"
        log.info(f"{self.method} it {r.iteration:4d} | evals {r.nfev:6d} | best {r.best:.6g} | mean {r.mean:.6g} "
                 f"| {rate:.1f} evals/s{left}")

    def close(self) -> None:
        """Close the checkpoint file (the driver calls this when the run ends)."""
        if self._writer is not None:
            self._writer.close()

    def _load(self) -> None:
        if self.checkpoint is None:
            raise ValueError("resume needs a checkpoint path")
        if not self.checkpoint.exists():
            old = self.checkpoint.with_suffix(".pkl")
            if old.exists():
                raise InvalidCheckpoint(f"{old} is a checkpoint in the pickle format of earlier versions, "
                                        f"which is no longer read (checkpoints are JSON lines now): "
                                        f"start the run afresh")
            return
        checkpoint = read_checkpoint(self.checkpoint)
        differ = mismatches(checkpoint.header, self.header)
        if differ:
            raise CheckpointMismatch(f"the checkpoint {self.checkpoint} is another run's: {'; '.join(differ)}")
        for iteration in checkpoint.iterations:
            self._replay.extend(iteration.evaluations)
            self._replay_times.append(iteration.wall_time)
        self._time_offset = self._replay_times[-1] if self._replay_times else 0.0
        self._writer = CheckpointWriter(self.checkpoint, self.header, resume_at=checkpoint.size, parts=self._parts)


def _finite_rows(returned: np.ndarray, n: int) -> np.ndarray:
    """Residuals (n, m) as floats, each row with a non-finite entry made all inf (checked by `values_and_gram`)."""
    residuals = np.array(returned, dtype=float)
    if residuals.ndim == 2 and residuals.shape[0] == n:
        residuals[~np.isfinite(residuals).all(axis=1)] = np.inf
    return residuals


def _inner_products(residuals: np.ndarray, base: np.ndarray) -> np.ndarray:
    """r_i·base (n,), summed as `values_and_gram` sums (einsum, no BLAS); inf where a row or base is not finite."""
    finite = np.isfinite(residuals).all(axis=1) & bool(np.isfinite(base).all())
    clean = np.where(finite[:, None], residuals, 0.0)
    products = np.einsum("im,m->i", clean, np.where(np.isfinite(base), base, 0.0))
    products[~finite] = np.inf
    return products


def finite_mean(values: np.ndarray) -> float:
    """Mean of the finite values, NaN if there are none (the history's mean, which ignores failures)."""
    finite = values[np.isfinite(values)]
    return float(finite.mean()) if finite.size else float("nan")


def _duration(seconds: float) -> str:
    seconds = max(0.0, seconds)
    if seconds < 60:
        return f"{seconds:.0f}s"
    if seconds < 3600:
        return f"{seconds // 60:.0f}m{seconds % 60:02.0f}s"
    return f"{seconds // 3600:.0f}h{seconds % 3600 // 60:02.0f}m"
