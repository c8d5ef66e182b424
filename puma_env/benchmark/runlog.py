"""The run format: one optimizer run on one problem, as a directory holding `evaluations.jsonl`.

JSON lines. Line 1, the header, says what ran::

    {"format": "puma560-benchmark-run", "version": 1, "problem": "hardware/circle", "optimizer": "random-search",
     "optimizer_version": "1.0", "seed": 3, "puma560_version": "0.1.0"}

and every further line is one batch the optimizer evaluated, in order::

    {"points": [[kp1, ..., kd6], ...], "values": [itse, ...], "evaluations": 40, "best": 0.0061}

(points in gains; "evaluations" the run's count after the batch; "best" the lowest value so far). A value
that is inf (a diverged or infeasible point, or "best" before anything finite) is written `Infinity`, as
Python's `json` writes and reads it. The header is written whole (`puma_env.rundir.write_text`); each batch
is appended as one line with a single write and fsync, so a process killed mid-write leaves at most a torn
last line without its newline, which reading drops. Reading parses JSON only: nothing in a run is executed.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

RUN_NAME = "evaluations.jsonl"
"""The run file inside a run directory."""
FORMAT = "puma560-benchmark-run"
VERSION = 1
HEADER_FIELDS = ("format", "version", "problem", "optimizer", "optimizer_version", "seed", "puma560_version")
BATCH_FIELDS = ("points", "values", "evaluations", "best")


@dataclass(frozen=True)
class Batch:
    """One logged batch: its points (n, 18) and values (n,), the run's count after it and the best so far."""

    points: np.ndarray
    values: np.ndarray
    evaluations: int
    best: float


@dataclass(frozen=True)
class RunLog:
    """A run directory as read: its header, its batches, and the bytes they take (a torn tail excluded)."""

    path: Path
    header: dict
    batches: tuple[Batch, ...]
    size: int

    @property
    def evaluations(self) -> int:
        return self.batches[-1].evaluations if self.batches else 0

    @property
    def best(self) -> float:
        return self.batches[-1].best if self.batches else float("inf")


def header_line(problem: str, optimizer: str, optimizer_version: str, seed: int | None, project: str) -> bytes:
    """Line 1 of a run file."""
    return _line({"format": FORMAT, "version": VERSION, "problem": problem, "optimizer": optimizer,
                  "optimizer_version": optimizer_version, "seed": seed, "puma560_version": project})


def batch_line(points: np.ndarray, values: np.ndarray, evaluations: int, best: float) -> bytes:
    """One batch's line."""
    return _line({"points": points.tolist(), "values": values.tolist(), "evaluations": evaluations, "best": best})


def _line(record: dict) -> bytes:
    return (json.dumps(record, separators=(",", ":")) + "\n").encode()


def append_line(path: Path, line: bytes) -> None:
    """Append one line with a single write, on disk (fsync) when this returns."""
    with open(path, "ab") as fh:
        fh.write(line)
        fh.flush()
        os.fsync(fh.fileno())


def read_run(directory: str | os.PathLike) -> RunLog:
    """Read and check a run directory; a `ValueError` names the directory and what is wrong with it."""
    directory = Path(directory)
    if not directory.is_dir():
        raise ValueError(f"no such run directory: {directory}")
    path = directory / RUN_NAME
    if not path.is_file():
        raise ValueError(f"{directory} is not a benchmark run directory (it has no {RUN_NAME})")
    data = path.read_bytes()
    lines = data.split(b"\n")
    complete, torn = lines[:-1], lines[-1]
    if not complete:
        raise ValueError(f"{path} has no complete header line: not a benchmark run")
    header = _parse(path, 1, complete[0])
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ValueError(f"{path} is not a benchmark run: its first line is not a {FORMAT!r} header")
    if header.get("version") != VERSION:
        raise ValueError(f"{path} is a run of format version {header.get('version')!r}; this version reads {VERSION}")
    missing = [f for f in HEADER_FIELDS if f not in header]
    if missing:
        raise ValueError(f"{path}: the header lacks {', '.join(missing)}")
    for field in ("problem", "optimizer", "optimizer_version"):
        if not isinstance(header[field], str):
            raise ValueError(f"{path}: the header's {field} must be a string, got {header[field]!r}")
    if header["seed"] is not None and (isinstance(header["seed"], bool) or not isinstance(header["seed"], int)):
        raise ValueError(f"{path}: the header's seed must be an integer or null, got {header['seed']!r}")
    batches: list[Batch] = []
    for number, line in enumerate(complete[1:], start=2):
        batch = _batch(path, number, _parse(path, number, line))
        before = batches[-1] if batches else Batch(np.empty((0, 0)), np.empty(0), 0, float("inf"))
        if batch.evaluations != before.evaluations + len(batch.values) or not batch.best <= before.best:
            raise ValueError(f"{path}: line {number} does not follow the line before it (its count must grow by its "
                             f"{len(batch.values)} points and its best must not rise)")
        batches.append(batch)
    return RunLog(directory, header, tuple(batches), len(data) - len(torn))


def _parse(path: Path, number: int, line: bytes) -> object:
    try:
        return json.loads(line)
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: line {number} is not JSON ({error})") from None


def _batch(path: Path, number: int, record: object) -> Batch:
    where = f"{path}: line {number}"
    if not isinstance(record, dict) or set(record) != set(BATCH_FIELDS):
        raise ValueError(f"{where} is not a batch record (expected the keys {', '.join(BATCH_FIELDS)})")
    try:
        points = np.array(record["points"], dtype=float)
        values = np.array(record["values"], dtype=float)
        evaluations, best = record["evaluations"], float(record["best"])
    except (TypeError, ValueError):
        raise ValueError(f"{where}: points, values and best must be numbers") from None
    if (points.ndim != 2 or values.shape != (len(points),) or isinstance(evaluations, bool)
            or not isinstance(evaluations, int)):
        raise ValueError(f"{where}: points (n, d), values (n,) and an integer count expected, got shapes "
                         f"{points.shape} and {values.shape}")
    if np.isnan(values).any() or np.isnan(best):
        raise ValueError(f"{where}: a value or the best is NaN (a failed point's value is inf)")
    return Batch(points, values, evaluations, best)
