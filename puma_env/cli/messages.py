"""A command's messages: progress on stderr as it is, warnings and errors prefixed with the program's name."""

from __future__ import annotations

import contextlib
import logging
import sys
from collections.abc import Iterator

from puma_env.cli.errors import PROG


class _Formatter(logging.Formatter):
    """Progress as it is; warnings and errors prefixed with the program's name."""

    def format(self, record: logging.LogRecord) -> str:
        message = super().format(record)
        return message if record.levelno < logging.WARNING else f"{PROG}: {record.levelname.lower()}: {message}"


@contextlib.contextmanager
def command_logging(quiet: bool) -> Iterator[None]:
    """The one handler of a command: stderr, INFO and up (WARNING and up with --quiet)."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_Formatter("%(message)s"))
    root = logging.getLogger()
    level = root.level
    root.addHandler(handler)
    root.setLevel(logging.WARNING if quiet else logging.INFO)
    try:
        yield
    finally:
        root.removeHandler(handler)
        root.setLevel(level)
