"""`puma560 --help` and every command's `--help` against the help of cec84dc (`tests/data/help_baseline.json`,
written by `tests/data/record_help.py`): the CLI's split into a package kept every word, and only the changes
listed here differ. And every option says what it does."""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).with_name("data")))
from record_help import BASELINE, help_texts

from puma_env.cli import build_parser

OPTION_HELP = ("arrays as comma-separated numbers)",
               "arrays as comma-separated numbers, rotation as its 9 numbers row by row)")
"""#42: `--option rotation=` takes the matrix's 9 numbers (every command with the scenario flags)."""
PLOTS_HELP = ("the step response as PNG", "the step response as PNG (for the PID), and the episode's voltage, current "
              "and saturation (effort.png)")
"""#42: `analyze --plots` writes the episode's effort.png too."""
NEWLY_DOCUMENTED = {"tune": "--method", "render": "--fps", "train": "--algo", "reproduce": "--tune-on"}
"""#43: the options that had no help."""
STEPPING_KEYS = ("timestep, inductance,", "timestep, substeps, integrator, actearly, inductance,")
"""#41: the plant's stepping options among the `--option` keys (every command with the scenario flags)."""
TRAIN_ALGOS = ("--algo {ppo,sac,td3}", "--algo {ppo,sac,td3,recurrent-ppo}")
"""#44: train's recurrent-ppo."""
TRAIN_FLAGS = (("--history", "--torch-threads"), "--randomize RANGES")
"""#44: train's new options, listed before this one."""
RENDER_STILL = ("--still", "--camera")
"""#43: render's `--still SECONDS PNG` (the documentation's example frame), after `--camera`."""
OBSERVER_AFTER = "--feedforward {inverse_dynamics}"
"""#44: `--observer` follows `--feedforward` on every command that has it."""


def _flat(text: str) -> str:
    """Help text with every run of whitespace as one space: argparse's wrapping moves when a line's words do."""
    return " ".join(text.split())


def _command(parser: argparse.ArgumentParser, path: str) -> argparse.ArgumentParser:
    for name in path.split():
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parser = sub.choices[name]
    return parser


def _with_help(text: str, command: argparse.ArgumentParser, flag: str) -> str:
    """The baseline's text with `flag`'s help added where its option is listed (after the usage)."""
    action = next(a for a in command._actions if flag in a.option_strings)
    shown = f"{flag} {{{','.join(action.choices)}}}" if action.choices else f"{flag} {action.dest.upper()}"
    usage, sep, options = text.partition(" options: ")
    assert shown in options, f"{flag} is not listed in the baseline's options"
    return usage + sep + options.replace(shown, f"{shown} {action.help}", 1)


def _with_options(text: str, command: argparse.ArgumentParser, flags: tuple[str, ...], before: str) -> str:
    """The baseline's text with the options `flags` added, in the usage and with their help, before `before`."""
    actions = [next(a for a in command._actions if flag in a.option_strings) for flag in flags]
    text = text.replace(f"[{before}]", " ".join(f"[{a.option_strings[0]} {a.metavar}]" for a in actions)
                        + f" [{before}]", 1)
    usage, sep, options = text.partition(" options: ")
    assert f"{before} " in options, f"{before} is not listed in the baseline's options"
    listed = " ".join(f"{a.option_strings[0]} {a.metavar} {_flat(a.help)}" for a in actions)
    return usage + sep + options.replace(f"{before} ", f"{listed} {before} ", 1)


def _with_option_after(text: str, command: argparse.ArgumentParser, flag: str, after: str) -> str:
    """The baseline's text with option `flag` added after option `after`, in the usage and with its help."""
    new, previous = (next(a for a in command._actions if f in a.option_strings) for f in (flag, after))

    def shown(action: argparse.Action) -> str:
        metavar = action.metavar if action.metavar is not None else action.dest.upper()
        return " ".join([action.option_strings[0], *(metavar if isinstance(metavar, tuple) else (metavar,))])

    text = text.replace(f"[{shown(previous)}]", f"[{shown(previous)}] [{shown(new)}]", 1)
    listed = f"{shown(previous)} {_flat(previous.help)}"
    return text.replace(listed, f"{listed} {shown(new)} {_flat(new.help)}", 1)


def _with_observer(text: str, command: argparse.ArgumentParser) -> str:
    """The baseline's text with `--observer` after `--feedforward`, in the usage and with its help."""
    feedforward, observer = (next(a for a in command._actions if flag in a.option_strings)
                             for flag in ("--feedforward", "--observer"))
    shown = f"--observer {observer.metavar}"
    text = text.replace(f"[{OBSERVER_AFTER}]", f"[{OBSERVER_AFTER}] [{shown}]", 1)
    listed = f"{OBSERVER_AFTER} {_flat(feedforward.help)}"
    return text.replace(listed, f"{listed} {shown} {_flat(observer.help)}", 1)


def expected_help(path: str, baseline: str, parser: argparse.ArgumentParser) -> str:
    """cec84dc's help of the command at `path` ("" for the program) with the allowed changes made."""
    text = _flat(baseline)
    if path == "":
        text = text.replace("usage: puma560 [-h] {", "usage: puma560 [-h] [--version] {", 1)
        text = text.replace("show this help message and exit", "show this help message and exit --version print the "
                            "package's version and exit", 1)
    text = text.replace(*OPTION_HELP)
    text = text.replace(*STEPPING_KEYS)
    if path == "analyze":
        text = text.replace(*PLOTS_HELP)
    if path == "train":
        text = _with_options(text.replace(*TRAIN_ALGOS), _command(parser, path), *TRAIN_FLAGS)
    if path == "render":
        text = _with_option_after(text, _command(parser, path), *RENDER_STILL)
    if path in NEWLY_DOCUMENTED:
        text = _with_help(text, _command(parser, path), NEWLY_DOCUMENTED[path])
    if path and f"[{OBSERVER_AFTER}]" in text:
        text = _with_observer(text, _command(parser, path))
    return text


@pytest.fixture(scope="module")
def texts():
    return help_texts()


def test_every_command_is_in_the_baseline_and_the_baseline_in_the_parser(texts):
    assert set(texts) == set(json.loads(BASELINE.read_text()))


@pytest.mark.parametrize("path", sorted(json.loads(BASELINE.read_text())))
def test_the_help_is_cec84dcs_but_for_the_listed_changes(path, texts):
    baseline = json.loads(BASELINE.read_text())[path]
    assert _flat(texts[path]) == expected_help(path, baseline, build_parser())


def test_the_listed_changes_are_there(texts):
    """The comparison above would pass if the baseline were today's: each change must show in today's help."""
    baseline = json.loads(BASELINE.read_text())
    for path, text in texts.items():
        assert (_flat(text) == _flat(baseline[path])) is (path in ("info", "bench", "bench problems",
                                                                   "bench compare")), path
    assert "--version" in texts[""] and OPTION_HELP[1] in _flat(texts["tune"])


def _options(parser: argparse.ArgumentParser, prefix: str = ""):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, command in action.choices.items():
                yield from _options(command, f"{prefix}{name} ")
        elif action.option_strings:
            yield prefix.strip(), action


def test_every_option_of_every_command_says_what_it_does():
    empty = [f"{command or 'puma560'} {'/'.join(action.option_strings)}" for command, action in _options(build_parser())
             if not (action.help or "").strip()]
    assert not empty


def test_version_prints_the_installed_distributions_version():
    done = subprocess.run([sys.executable, "-m", "puma_env.cli", "--version"], capture_output=True, text=True,
                          check=True)
    assert done.stdout.strip() == f"puma560 {version('puma560-mujoco')}"
    assert re.fullmatch(r"puma560 \d+\.\d+\.\d+\S*", done.stdout.strip())


def test_the_tune_summary_says_what_each_figure_is_and_its_unit(tmp_path, capsys):
    from puma_env.cli import main

    out = tmp_path / "run"
    assert main(["tune", "--method", "per-joint", "--max-evals", "12", "--duration", "0.05", "--out", str(out),
                 "--quiet"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("the tuned loops' worst joint: "))
    joints = json.loads((out / "analysis.json").read_text())["joints"]
    assert f"ms {max(j['ms'] for j in joints):.4g} (Ms, max sensitivity |S|)" in line
    assert f"phase_margin_deg {min(j['phase_margin_deg'] for j in joints):.4g} (deg)" in line
    assert line.endswith(f"peak_voltage {max(j['peak_voltage'] for j in joints):.4g} (V, armature)")
