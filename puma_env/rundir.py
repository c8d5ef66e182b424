"""One run, one directory: the rules that keep a run's files from being lost or mixed.

A run directory (the `--out` of `tune` and `reproduce`) holds one run. Opening
one with `run_directory(out, resume=..., overwrite=...)`:

* refuses a directory that already holds a run (`RUN_FILES`) unless the caller
  says `resume` (continue it) or `overwrite` (start over: the old run is first
  moved aside to `<out>.<timestamp>`, never deleted);
* holds a lock file (`LOCK_NAME`, with the holder's pid) for the whole run, so a
  second process on the same directory refuses at once and names that pid. The
  lock is an OS advisory lock (`fcntl.flock`), which the kernel drops when its
  process dies: a lock file left by a killed process is taken over, with a warning.

Files are written whole or not at all (`atomic_file`, `write_text`, `write_csv`, `write_npz`):
into a temporary file beside the target, then `os.replace`, so a crash or a
Ctrl-C mid-write leaves the previous version, never half of a new one.
"""

from __future__ import annotations

import contextlib
import csv
import datetime
import fcntl
import logging
import os
import tempfile
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import IO

import numpy as np

log = logging.getLogger(__name__)

LOCK_NAME = "run.lock"
"""The lock file inside a run directory, holding the pid of the process that runs there."""
RUN_KINDS = {"reproduce": ("REPORT.md", "runs"), "train": ("progress.csv",),
             "tune": ("gains.json", "history.csv", "checkpoint.jsonl", "checkpoint.pkl"),
             "bench": ("evaluations.jsonl",)}
"""The entries whose presence says a directory holds a run of `reproduce`, `train`, `tune` or an observed
benchmark run (`puma_env.benchmark.observe`)."""
RUN_FILES = tuple(name for names in RUN_KINDS.values() for name in names)
"""Entries whose presence says a directory already holds a run (of any kind)."""


class RunDirectoryError(RuntimeError):
    """A run directory cannot be used as asked; `what` is the problem, `where` the directory."""

    def __init__(self, what: str, where: str | os.PathLike):
        self.what, self.where = what, str(where)
        super().__init__(f"{what} ({self.where})")

    def __reduce__(self) -> tuple[type, tuple[str, str]]:
        """Pickled by its two arguments, so that it crosses from a worker process to the parent intact."""
        return type(self), (self.what, self.where)


def holds_run(path: str | os.PathLike) -> bool:
    """True if `path` is a directory with one of the `RUN_FILES` in it."""
    path = Path(path)
    return path.is_dir() and any((path / name).exists() for name in RUN_FILES)


def run_kind(path: str | os.PathLike) -> str | None:
    """The kind of run (a key of `RUN_KINDS`) that the directory `path` holds, or None."""
    path = Path(path)
    if not path.is_dir():
        return None
    return next((kind for kind, names in RUN_KINDS.items() if any((path / name).exists() for name in names)), None)


@contextlib.contextmanager
def run_directory(out: str | os.PathLike, *, resume: bool = False, overwrite: bool = False) -> Iterator[Path]:
    """Open `out` for one run (see the module docstring) and hold its lock until the block ends.

    Raises:
        ValueError: both `resume` and `overwrite`.
        RunDirectoryError: `out` holds a run and neither flag was given, another live process holds its
            lock, or `out` is not a directory.
    """
    if resume and overwrite:
        raise ValueError("resume and overwrite exclude each other: continue the run or start it over")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise RunDirectoryError("the output path exists and is not a directory", out)
    out.mkdir(parents=True, exist_ok=True)
    with _lock(out):
        if holds_run(out) and not resume:
            if not overwrite:
                raise RunDirectoryError("this directory already holds a run: continue it with --resume or start "
                                        "over with --overwrite", out)
            log.warning("moved the previous run aside to %s", _move_aside(out))
        yield out


def _move_aside(out: Path) -> Path:
    """Move everything in `out` but its lock into a new sibling `<out>.<timestamp>`; return that."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    where = out.resolve()
    aside = where.parent / f"{where.name}.{stamp}"
    suffix = 1
    while aside.exists():
        aside = where.parent / f"{where.name}.{stamp}-{suffix}"
        suffix += 1
    aside.mkdir()
    for entry in out.iterdir():
        if entry.name != LOCK_NAME:
            os.replace(entry, aside / entry.name)
    return aside


@contextlib.contextmanager
def _lock(out: Path) -> Iterator[None]:
    path = out / LOCK_NAME
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read_pid(fd)
            os.close(fd)
            raise RunDirectoryError(f"another process (pid {holder or 'unknown'}) is running in this directory; "
                                    "wait for it to finish or stop it", out) from None
        try:
            same_file = os.path.samestat(os.fstat(fd), os.stat(path))
        except FileNotFoundError:
            same_file = False
        if same_file:
            break
        os.close(fd)  # the holder removed the file as we opened it: lock the new one
    try:
        stale = _read_pid(fd)
        if stale and stale != os.getpid():
            log.warning("took over the lock left by pid %d, which no longer runs here (%s)", stale, path)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        yield
    finally:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
        os.close(fd)


def _read_pid(fd: int) -> int | None:
    os.lseek(fd, 0, os.SEEK_SET)
    text = os.read(fd, 64).decode(errors="replace").strip()
    os.lseek(fd, 0, os.SEEK_SET)
    return int(text) if text.isdigit() else None


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike, mode: str = "w", **open_kwargs: object) -> Iterator[IO]:
    """A file object whose contents replace `path` only when the block ends without an exception."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode, **open_kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write `text` to `path` atomically."""
    with atomic_file(path) as fh:
        fh.write(text)


def write_csv(path: str | os.PathLike, header: Sequence[str], rows: Iterable[Sequence[object]]) -> None:
    """Write a CSV table atomically; floats are written with `repr`, so they read back exactly."""
    with atomic_file(path, newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        writer.writerows([repr(float(v)) if isinstance(v, float) else v for v in row] for row in rows)


def write_npz(path: str | os.PathLike, **arrays: object) -> None:
    """Write NumPy arrays as an uncompressed .npz atomically (no object arrays: it loads with allow_pickle=False)."""
    with atomic_file(path, "wb") as fh:
        np.savez(fh, **arrays)
