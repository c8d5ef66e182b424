"""The checkpoint file: JSON lines, one header and one record per finished iteration.

A checkpoint is data, never code: reading one parses JSON and checks its
layout, and nothing in it is executed (the pickle files of earlier versions
are refused, never loaded). Line 1 is the header, which says what run wrote
the file::

    {"format": "tuners-checkpoint", "version": 1, "method": "ga", "seed": 3,
     "settings": {"dim": 18, "config": {...}, "budget": {...}, "x0": [...]},
     "identity": {...}}

and every further line is one finished iteration, its evaluation batches in
the order the method asked for them, in unit-cube coordinates::

    {"iteration": 1, "wall_time": 0.84,
     "evaluations": [{"points": [[u11, ..., u1d], ...], "values": [f1, ...],
                      "blocks": [[b11, ..., b1b], ...]}]}

("blocks" only for block objectives; residual objectives record their
batches' Gram matrices (n, n) under "gram" instead). Floats are written by Python's `json`,
which uses `repr`, the shortest string that reads back to the same double,
so a replayed run sees its values bit for bit; inf is written `Infinity`
(values never hold NaN, which the problem reads as inf).

Each iteration is appended as one line with a single write, so a process
killed mid-write leaves at most a torn last line without its newline, which
reading drops. The header is written together with the first record, through
a temporary file and `os.replace`, so a checkpoint file always begins with a
complete header. Any other damage (an empty file, a header cut short, a
line that is not JSON or not laid out as above, another format or version)
is refused with `InvalidCheckpoint`, naming the file and what is wrong.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

FORMAT = "tuners-checkpoint"
VERSION = 1
HEADER_FIELDS = ("format", "version", "method", "seed", "settings", "identity")

Evaluation = tuple[np.ndarray, np.ndarray, "np.ndarray | None"]
"""One batch as a checkpoint records it: unit-cube points (n, d), values (n,), blocks (n, b), a residual
objective's Gram matrix (n, n), or None."""


class InvalidCheckpoint(ValueError):
    """A file that is not a readable checkpoint; the message names the file and what is wrong."""


class CheckpointMismatch(RuntimeError):
    """The run differs from the one its checkpoint records (settings, seed, problem or points asked)."""


@dataclass
class IterationLog:
    """One finished iteration as recorded: its evaluation batches and the run's elapsed seconds."""

    evaluations: list[Evaluation]
    wall_time: float


@dataclass
class Checkpoint:
    """A checkpoint as read: header, finished iterations, and the bytes they take (a torn tail excluded)."""

    header: dict
    iterations: list[IterationLog]
    size: int


def header_record(method: str, seed: int, settings: dict, identity: Any) -> dict:
    """The header of a run's checkpoint, as JSON data (tuples become lists, numpy numbers Python's)."""
    header = {"format": FORMAT, "version": VERSION, "method": method, "seed": seed, "settings": settings,
              "identity": identity}
    try:
        return json.loads(json.dumps(header, default=_plain))
    except (TypeError, ValueError) as error:
        raise ValueError(f"a checkpointed run's settings and identity must be JSON data: {error}") from None


def read_checkpoint(path: str | os.PathLike) -> Checkpoint:
    """Read and check a checkpoint file; raise `InvalidCheckpoint` if it is not one."""
    path = Path(path)
    data = path.read_bytes()
    if not data:
        raise InvalidCheckpoint(f"{path} is empty, not a checkpoint")
    if data[:1] == b"\x80":
        raise InvalidCheckpoint(f"{path} is a pickle file, the checkpoint format of earlier versions; "
                                f"checkpoints are JSON lines now and a pickle is never loaded: start the run afresh")
    lines = data.split(b"\n")
    complete, torn = lines[:-1], lines[-1]
    if not complete:
        raise InvalidCheckpoint(f"{path} has a truncated header (its first line is incomplete), "
                                f"not a checkpoint")
    header = _parse(path, 1, complete[0])
    _check_header(path, header)
    iterations = [_iteration(path, number, _parse(path, number + 1, line))
                  for number, line in enumerate(complete[1:], start=1)]
    return Checkpoint(header, iterations, len(data) - len(torn))


def mismatches(recorded: dict, asked: dict) -> list[str]:
    """Each field where two headers differ, with both values: "method: ga in the checkpoint, sa asked".

    Fields of the method's own configuration are left out when the methods
    differ: they are settings of two different things.
    """
    differ = _diff("", recorded, asked)
    if any(name == "method" for name, _, _ in differ):
        differ = [d for d in differ if not d[0].startswith("settings.config")]
    return [f"{name}: {_show(a)} in the checkpoint, {_show(b)} asked" for name, a, b in differ]


class CheckpointWriter:
    """Appends a run's iterations to its checkpoint, one line and one write each, on disk (fsync) when
    `append` returns: an iteration a power cut loses is at most the one that was running."""

    def __init__(self, path: Path, header: dict, resume_at: int | None = None, parts: str = "blocks"):
        """A writer for a new file (`resume_at` None: replaced at the first record) or one read to `resume_at` bytes.

        `parts`: the key of each batch's third array, "blocks" or "gram"."""
        self.path = path
        self.header = header
        self.parts = parts
        self._file: IO[bytes] | None = None
        if resume_at is not None:
            self._file = open(path, "r+b")  # kept open for the whole run
            self._file.truncate(resume_at)
            self._file.seek(resume_at)

    def append(self, iteration: int, evaluations: list[Evaluation], wall_time: float) -> None:
        line = _line({"iteration": iteration, "wall_time": wall_time,
                      "evaluations": [_evaluation_record(e, self.parts) for e in evaluations]})
        if self._file is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            partial = self.path.with_name(self.path.name + ".partial")
            with open(partial, "wb") as fh:
                fh.write(_line(self.header) + line)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(partial, self.path)
            self._file = open(self.path, "ab")  # kept open for the whole run
        else:
            self._file.write(line)
            self._file.flush()
            os.fsync(self._file.fileno())

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


def _line(record: dict) -> bytes:
    return (json.dumps(record, separators=(",", ":")) + "\n").encode()


def _evaluation_record(evaluation: Evaluation, parts: str) -> dict:
    points, values, blocks = evaluation
    record = {"points": points.tolist(), "values": values.tolist()}
    if blocks is not None:
        record[parts] = blocks.tolist()
    return record


def _parse(path: Path, number: int, line: bytes) -> Any:
    try:
        return json.loads(line)
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise InvalidCheckpoint(f"{path}: line {number} is not JSON ({error}), not a checkpoint") from None


def _check_header(path: Path, header: Any) -> None:
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        found = header.get("format") if isinstance(header, dict) else type(header).__name__
        raise InvalidCheckpoint(f"{path} is not a tuners checkpoint: its header's format is {found!r}, "
                                f"expected {FORMAT!r}")
    if header.get("version") != VERSION:
        raise InvalidCheckpoint(f"{path} is a checkpoint of format version {header.get('version')!r}; "
                                f"this version of tuners reads version {VERSION}")
    missing = [name for name in HEADER_FIELDS if name not in header]
    if missing:
        raise InvalidCheckpoint(f"{path}: the header lacks {', '.join(missing)}")


def _iteration(path: Path, number: int, record: Any) -> IterationLog:
    where = f"{path}: line {number + 1} (iteration {number})"
    if not isinstance(record, dict) or set(record) != {"iteration", "wall_time", "evaluations"}:
        raise InvalidCheckpoint(f"{where} is not an iteration record "
                                f"(expected the keys iteration, wall_time and evaluations)")
    if record["iteration"] != number:
        raise InvalidCheckpoint(f"{where} is numbered {record['iteration']!r}")
    wall = record["wall_time"]
    if isinstance(wall, bool) or not isinstance(wall, (int, float)) or not np.isfinite(wall):
        raise InvalidCheckpoint(f"{where}: wall_time must be a finite number of seconds, got {wall!r}")
    if not isinstance(record["evaluations"], list):
        raise InvalidCheckpoint(f"{where}: evaluations must be a list of batches")
    return IterationLog([_batch(where, e) for e in record["evaluations"]], float(wall))


def _batch(where: str, record: Any) -> Evaluation:
    keys = set(record) if isinstance(record, dict) else set()
    if not {"points", "values"} <= keys <= {"points", "values", "blocks"} | {"points", "values", "gram"}:
        raise InvalidCheckpoint(f"{where}: a batch must have points and values (and blocks, for block scores, "
                                f"or gram, for residuals)")
    points = _floats(where, record, "points")
    values = _floats(where, record, "values")
    parts = next((key for key in ("blocks", "gram") if key in record), None)
    blocks = _floats(where, record, parts) if parts else None
    n = len(values)
    if values.ndim != 1 or points.ndim != 2 or len(points) != n or (blocks is not None and (
            blocks.ndim != 2 or len(blocks) != n)):
        shapes = ", ".join(f"{k} {a.shape}" for k, a in (("points", points), ("values", values),
                                                          ("blocks", blocks)) if a is not None)
        raise InvalidCheckpoint(f"{where}: a batch needs points (n, d), values (n,) and blocks (n, b); "
                                f"got {shapes}")
    return points, values, blocks


def _floats(where: str, record: dict, key: str) -> np.ndarray:
    try:
        return np.array(record[key], dtype=float)
    except (TypeError, ValueError):
        raise InvalidCheckpoint(f"{where}: {key} must be an array of numbers") from None


def _diff(prefix: str, a: Any, b: Any) -> list[tuple[str, Any, Any]]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in list(a) + [k for k in b if k not in a]:
            out += _diff(f"{prefix}.{key}" if prefix else key, a.get(key, _ABSENT), b.get(key, _ABSENT))
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [d for i, (x, y) in enumerate(zip(a, b, strict=True)) for d in _diff(f"{prefix}[{i}]", x, y)]
    if a is _ABSENT or b is _ABSENT or json.dumps(a) != json.dumps(b):
        return [(prefix, a, b)]
    return []


class _Absent:
    def __repr__(self) -> str:
        return "absent"


_ABSENT = _Absent()


def _show(value: Any) -> str:
    return value if isinstance(value, str) else repr(value)


def _plain(value: Any) -> Any:
    """JSON form of the numpy values a run's settings may hold."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{value!r} ({type(value).__name__}) is not JSON data")
