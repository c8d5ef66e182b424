"""The wall time of a reproduction across its invocations, kept in its run directory.

A reproduction may take several invocations: one is interrupted, `--resume` continues it. Each invocation
keeps its own entry in `INVOCATIONS_NAME`, {"started": its start in UTC, "seconds": its elapsed wall time,
"commit": the commit of the code it ran}, brought up to date every `HEARTBEAT_SECONDS` and when it ends, so
a killed invocation leaves its time up to its last update. The reproduction's wall time is the sum of the
entries: the time its invocations ran, from the first start to the end of the last, without the pauses
between them.

The file is rewritten whole each time (`rundir.write_text`), never appended to in place, so a crash
mid-write leaves the previous version. An invocation that does not resume starts a new list.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path

from puma_env.rundir import write_text

INVOCATIONS_NAME = "invocations.json"
"""The file of a reproduction's run directory with one entry per invocation."""
HEARTBEAT_SECONDS = 30.0
"""How often, s, a running invocation updates its entry: a killed one loses at most this much of its time."""


def git_commit() -> str:
    """The short hash of the checkout this code runs from, marked where it has uncommitted changes."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=here,
                             check=True)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, cwd=here, check=True).stdout.strip()
        return out.stdout.strip() + (" (with uncommitted changes)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"


class InvocationClock:
    """This invocation's elapsed wall time beside the earlier invocations' (seconds, from `INVOCATIONS_NAME`)."""

    def __init__(self, out: Path, earlier: list[dict]):
        self.path = out / INVOCATIONS_NAME
        self.earlier = earlier
        self.started = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
        self.commit = git_commit()
        self._start = time.perf_counter()
        self._lock = threading.Lock()

    @property
    def invocations(self) -> int:
        """How many invocations the reproduction has had, this one included."""
        return len(self.earlier) + 1

    def commits(self) -> list[str | None]:
        """Each invocation's commit, oldest first, this one's last; None where an entry predates the record."""
        return [entry.get("commit") for entry in self.earlier] + [self.commit]

    def elapsed(self) -> float:
        """This invocation's wall time so far, s."""
        return time.perf_counter() - self._start

    def total(self) -> float:
        """The reproduction's wall time so far, s: the earlier invocations' and this one's."""
        return sum(entry["seconds"] for entry in self.earlier) + self.elapsed()

    def record(self) -> None:
        """Write the earlier entries and this invocation's, as of now."""
        with self._lock:
            entries = [*self.earlier, {"started": self.started, "seconds": self.elapsed(),
                                        "commit": self.commit}]
            write_text(self.path, json.dumps(entries, indent=1) + "\n")


def read_invocations(out: Path) -> list[dict]:
    """The entries of the earlier invocations in `out` ([] if there are none).

    Raises:
        ValueError: the file is not a list of entries with their "seconds".
    """
    path = out / INVOCATIONS_NAME
    if not path.exists():
        return []
    try:
        entries = json.loads(path.read_text())
        for entry in entries:
            float(entry["seconds"])
    except (ValueError, KeyError, TypeError) as err:
        raise ValueError(f"not a list of invocations with their seconds: {type(err).__name__} {err} ({path})") \
            from None
    return entries


@contextlib.contextmanager
def invocation_clock(out: Path, *, resume: bool) -> Iterator[InvocationClock]:
    """Keep this invocation's entry in `out` up to date while the block runs (see the module docstring).

    With `resume` the earlier invocations' entries are kept; without, the list starts again with this one.
    """
    clock = InvocationClock(out, read_invocations(out) if resume else [])
    clock.record()
    done = threading.Event()

    def beat() -> None:
        while not done.wait(HEARTBEAT_SECONDS):
            clock.record()

    heart = threading.Thread(target=beat, name="invocation-clock", daemon=True)
    heart.start()
    try:
        yield clock
    finally:
        done.set()
        heart.join()
        clock.record()
