"""The `puma560` command: info, tune, evaluate, analyze, render, train, reproduce, bench.

Exit codes: 0 done; 1 a runtime error, printed as one line `puma560: error: <what> (<where>)`; 2 an
argument error, with the usage (argparse's); 130 interrupted by SIGINT (Ctrl-C) and 143 by SIGTERM, after
which `tune` and `reproduce` print the command that resumes the run.
"""

from __future__ import annotations

import argparse
import sys
from importlib.metadata import PackageNotFoundError, version

from puma_env.cli import analyze, bench, evaluate, info, render, reproduce, train, tune
from puma_env.cli.errors import PROG, RUNTIME_ERRORS, error_line, interrupted_line
from puma_env.cli.messages import command_logging
from puma_env.cli.options import Groups
from puma_env.cli.signals import interruptible, signal_number

DISTRIBUTION = "puma560-mujoco"
"""The installed distribution whose version `--version` prints (pyproject.toml's project name)."""
COMMANDS = (info, tune, evaluate, render, train, analyze, reproduce)
"""The command modules, in the order `puma560 --help` lists them (then `bench`, with subcommands of its own)."""


def package_version() -> str:
    """The installed distribution's version (importlib.metadata), or a note that it is not installed."""
    try:
        return version(DISTRIBUTION)
    except PackageNotFoundError:
        return "unknown (not installed: pip install -e .)"


def build_parser() -> argparse.ArgumentParser:
    """The `puma560` argument parser: commands built from the shared option groups, one module each."""
    groups = Groups.make()
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"{PROG} {package_version()}",
                        help="print the package's version and exit")
    sub = parser.add_subparsers(dest="command", required=True)

    def command(name: str, func: object, help: str, *parents: argparse.ArgumentParser) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help, description=help, parents=[*parents, groups.messages])
        p.set_defaults(func=func)
        return p

    for module in COMMANDS:
        module.add(command, groups)
    bench.add(sub, groups)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `puma560` console script: 0 when the command is done; otherwise `SystemExit` with the
    exit code of the module docstring, as argparse does for an argument error."""
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    args.argv = argv
    with command_logging(args.quiet):
        try:
            with interruptible():
                args.func(args)
        except KeyboardInterrupt as stop:
            signum = signal_number(stop)
            print(interrupted_line(signum, args), file=sys.stderr)
            raise SystemExit(128 + signum) from None
        except RUNTIME_ERRORS as err:
            print(error_line(err), file=sys.stderr)
            raise SystemExit(1) from None
    return 0
