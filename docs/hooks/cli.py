"""MkDocs hook: the CLI reference page rendered from `puma_env.cli.build_parser()` at build time, so it cannot drift.

The page `reference/cli.md` holds the marker `<!-- cli-reference -->`; this hook replaces it with one section per
`puma560` command: its description, its usage line and a table of every flag (the flag's forms, its value,
default and help), grouped as the parser groups them. argparse keeps its actions and groups in underscored
attributes; they have been stable since Python 3.2 and are the only way to read a parser's structure.
"""

from __future__ import annotations

import argparse
import html
import re
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from mkdocs.config.defaults import MkDocsConfig
    from mkdocs.structure.files import Files
    from mkdocs.structure.pages import Page

MARKER = "<!-- cli-reference -->"
PAGE = "reference/cli.md"


def on_page_markdown(markdown: str, page: Page, config: MkDocsConfig, files: Files) -> str:
    """Replace the marker on the CLI page with the rendered parser."""
    if page.file.src_uri != PAGE:
        return markdown
    if MARKER not in markdown:
        raise ValueError(f"{PAGE} lost its marker {MARKER}")
    from puma_env.cli import build_parser

    return markdown.replace(MARKER, render(build_parser()))


def render(parser: argparse.ArgumentParser) -> str:
    """Markdown for every command of `parser` (a command's own subcommands, `bench compare`, as sections of their
    own), in the order the parser lists them."""
    sub = _subcommands(parser)
    lines = [f"`{parser.prog}` has {len(sub.choices)} commands: "
             + ", ".join(f"[`{name}`](#{name})" for name in sub.choices) + ".", ""]
    for name, command in commands(parser):
        lines += [f"## {name}", "", _cell(command.description or ""), "", "```text",
                  command.format_usage().strip(), "```", ""]
        for group in command._action_groups:
            actions = [a for a in group._group_actions
                       if not isinstance(a, argparse._HelpAction | argparse._SubParsersAction)]
            if not actions:
                continue
            lines += [f"**{group.title}**", "", "| flag | value | default | what |", "|---|---|---|---|"]
            lines += [_row(action) for action in actions]
            lines.append("")
    return "\n".join(lines)


def commands(parser: argparse.ArgumentParser, prefix: str = "") -> list[tuple[str, argparse.ArgumentParser]]:
    """(name, parser) of every command and nested subcommand ("bench compare"), depth first in the parser's order."""
    sub = _subcommands(parser)
    found = []
    for name, command in ({} if sub is None else sub.choices).items():
        found.append((prefix + name, command))
        found += commands(command, prefix + name + " ")
    return found


def _subcommands(parser: argparse.ArgumentParser) -> argparse._SubParsersAction | None:
    return next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)), None)


def _row(action: argparse.Action) -> str:
    flags = ", ".join(f"`{f}`" for f in action.option_strings) or f"`{action.dest}`"
    if action.choices is not None and not isinstance(action.choices, dict):
        value = " \\| ".join(f"`{c}`" for c in action.choices)
    elif action.nargs == 0:
        value = "(switch)"
    else:
        value = f"`{action.metavar or action.dest.upper()}`"
    if action.required:
        default = "required"
    elif isinstance(action, argparse.BooleanOptionalAction):
        default = "on" if action.default else "off"
    elif action.nargs == 0:
        default = "off"  # a switch: not given
    elif action.default in (None, argparse.SUPPRESS, False, []):
        default = "—"  # no default value: the flag's help says what happens without it
    else:
        default = f"`{action.default}`"
    what = (action.help or "") % {**vars(action), "prog": "puma560"}  # argparse's own %(default)s expansion
    return f"| {flags} | {value} | {default} | {_cell(what)} |"


PLACEHOLDER = re.compile(r"^([(\[]?)(\S*<[^<>\s]+>\S*?|--[A-Za-z][\w-]*(?:=\S*?)?)([.,;:)\]]*)$")
"""A word holding a placeholder (`<out>.<timestamp>`) or naming a flag (`--out`): shown as code, so that a table
cell never breaks it ("--|overwrite")."""


def _cell(text: str) -> str:
    """Text safe inside a Markdown table cell: HTML-escaped, pipes escaped, on one line, placeholders as code."""
    words = []
    for word in text.split():
        found = PLACEHOLDER.match(word)
        words.append(f"{html.escape(found[1])}`{found[2]}`{found[3]}" if found else html.escape(word, quote=False))
    return " ".join(words).replace("|", "\\|")
