"""How a command's failure reaches the person who ran it: one line on stderr, and the exit code.

Exit codes: 0 done; 1 a runtime error, printed as one line `puma560: error: <what> (<where>)`; 2 an argument
error, with the usage (argparse's); 130 interrupted by SIGINT (Ctrl-C) and 143 by SIGTERM, after which `tune`,
`train` and `reproduce` print the command that resumes the run.
"""

from __future__ import annotations

import argparse
import signal

from puma_env.rundir import run_kind

PROG = "puma560"
RUNTIME_ERRORS = (ValueError, RuntimeError, OSError)
"""What a command may raise for a person to act on: printed as one line, exit code 1."""
DEFAULT_REPRODUCE_OUT = "results"
"""`reproduce`'s run directory without --out (where the resume hint looks for its run)."""


def one_line(err: BaseException) -> str:
    """An error's message on one line (an OSError's: its reason and file)."""
    if isinstance(err, OSError) and err.filename is not None:
        return f"{err.strerror} ({err.filename})"
    return " ".join(str(err).split())


def error_line(err: BaseException) -> str:
    """The line printed for a runtime error."""
    return f"{PROG}: error: {one_line(err)}"


def interrupted_line(signum: int, args: argparse.Namespace) -> str:
    """The line printed when a signal stopped the command, with what was kept and how to resume it."""
    return f"{PROG}: interrupted by {signal.Signals(signum).name}{resume_hint(args)}"


def resume_hint(args: argparse.Namespace) -> str:
    """For a run command, what an interrupted run kept and the command that resumes it."""
    if args.command not in ("tune", "reproduce", "train"):
        return ""
    if args.command == "tune" and not args.out:
        return "; nothing was kept (no --out)"
    if run_kind(args.out or DEFAULT_REPRODUCE_OUT) is None:
        return "; nothing was kept yet: start the command again without --resume"
    argv = [a for a in args.argv if a != "--overwrite"]
    resume = " ".join([PROG, *argv, *([] if "--resume" in argv else ["--resume"])])
    kept = "the last evaluation is" if args.command == "train" else "every finished iteration is"
    return f"; {kept} checkpointed, resume with: {resume}"
