"""Write `help_baseline.json`: the `--help` text of `puma560` and of each of its commands, at a fixed width.

Run once, on the commit whose help is the baseline (`python tests/data/record_help.py`), and commit the file:
`tests/test_cli_help.py` compares today's help with it, allowing only the changes it lists. The width is fixed
(argparse wraps to the terminal's, read from COLUMNS) so the text does not depend on who runs it.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

WIDTH = 100
"""Columns the help is wrapped to, here and in the test."""
BASELINE = Path(__file__).with_name("help_baseline.json")


def help_texts() -> dict[str, str]:
    """{"" (the program), "tune", "bench compare", ...: that command's `--help` output}."""
    os.environ["COLUMNS"] = str(WIDTH)
    from puma_env.cli import build_parser

    parser = build_parser()
    texts = {"": parser.format_help()}
    pending = [("", parser)]
    while pending:
        prefix, current = pending.pop(0)
        sub = next((a for a in current._actions if a.__class__.__name__ == "_SubParsersAction"), None)
        for name, command in ({} if sub is None else sub.choices).items():
            path = f"{prefix} {name}".strip()
            texts[path] = command.format_help()
            pending.append((path, command))
    return texts


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    BASELINE.write_text(json.dumps(help_texts(), indent=1, sort_keys=True) + "\n")
    print(f"wrote {BASELINE}")
