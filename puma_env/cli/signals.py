"""SIGINT and SIGTERM during a command: raised as `Interrupted`, so that the command's files are left as its
checkpoints keep them and `main` exits 130 or 143 with the command that resumes the run."""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived while a command ran."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


@contextlib.contextmanager
def interruptible() -> Iterator[None]:
    """SIGINT and SIGTERM raise `Interrupted` (whatever handlers the parent process left us)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum: int, _frame: object) -> None:
        raise Interrupted(signum)

    previous = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def signal_number(stop: KeyboardInterrupt) -> int:
    """The signal that stopped a command: `Interrupted`'s own, SIGINT for a plain KeyboardInterrupt."""
    return stop.signum if isinstance(stop, Interrupted) else signal.SIGINT
