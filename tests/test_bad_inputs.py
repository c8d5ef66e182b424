"""Bad input, through the API, the `puma560` command and the env: each is refused with the right exception
or exit code and a message that names the problem. Crafted pickles are never loaded."""

from __future__ import annotations

import inspect
import json
import os
import pickle
import re
import subprocess
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import puma_env
from puma_env.episodes.engine import Episode
from puma_env.episodes.gains import untuned_gains
from puma_env.reproduction.reproduce import reproduce
from puma_env.reproduction.tuning import tune
from puma_env.rundir import RunDirectoryError
from tuners import CheckpointMismatch

MARKER = "crafted-pickle-ran"
"""The file a crafted pickle's payload would create: it must never appear."""


class _Payload:
    def __reduce__(self):
        return (os.system, (f"touch {MARKER}",))


@dataclass(frozen=True)
class Bad:
    """One bad input: `run` raises `expected` (API, env) or returns the argv of a command that must exit with
    `expected` (CLI); `message` is a regex the error message must match."""

    name: str
    run: Callable[[Path], object]
    expected: type[BaseException] | int
    message: str
    needs: str | None = None
    """A keyword ("preset") or command option ("--preset") the input needs: skipped until it exists."""


def _gains(**changes: float) -> np.ndarray:
    from puma_env.episodes.pid import GAIN_NAMES

    g = untuned_gains()
    for name, value in changes.items():
        g[GAIN_NAMES.index(name)] = value
    return g


@cache
def _short_episode() -> Episode:
    return Episode(trajectory="circle", duration=0.05)


def _run_gains(gains) -> Callable[[Path], object]:
    return lambda _: _short_episode().run(gains)


def _env_step(action) -> Callable[[Path], object]:
    def run(_: Path) -> None:
        env = gym.make("Puma560Track-v0")
        env.reset(seed=0)
        try:
            env.step(action)
        finally:
            env.close()
    return run


def _gains_file(content: str | None) -> Callable[[Path], list[str]]:
    """`puma560 evaluate --gains FILE` with FILE holding `content` (None: FILE is a directory)."""
    def run(tmp: Path) -> list[str]:
        path = tmp / "gains.json"
        if content is None:
            path.mkdir()
        else:
            path.write_text(content)
        return ["evaluate", "--gains", str(path), "--trajectory", "circle", "--no-disturbance"]
    return run


@cache
def _real_checkpoint() -> bytes:
    """The checkpoint of a one-generation GA run on 50 ms episodes (the refusals come before any episode), made
    once."""
    with tempfile.TemporaryDirectory() as tmp:
        source = Path(tmp) / "source"
        subprocess.run([sys.executable, "-m", "puma_env.cli", "tune", "--method", "ga", "--generations", "1",
                        "--duration", "0.05", "--quiet", "--out", str(source)], capture_output=True, text=True,
                       check=True)
        return (source / "checkpoint.jsonl").read_bytes()


def _checkpoint(write: Callable[[Path, bytes], None], method: str = "ga") -> Callable[[Path], list[str]]:
    """`puma560 tune --method METHOD --resume` on a run directory whose checkpoint
    `write(run_dir, real_checkpoint)` made from `_real_checkpoint`."""
    def run(tmp: Path) -> list[str]:
        out = tmp / "run"
        out.mkdir()
        write(out, _real_checkpoint())
        budget = ["--generations", "1"] if method == "ga" else ["--max-evals", "40"]
        return ["tune", "--method", method, *budget, "--duration", "0.05", "--quiet", "--resume", "--out", str(out)]
    return run


def _file(name: str, data: bytes) -> Callable[[Path, bytes], None]:
    return lambda out, _: (out / name).write_bytes(data)


def _unwritable_out(kind: str) -> Callable[[Path], list[str]]:
    def run(tmp: Path) -> list[str]:
        (tmp / "file").write_text("")
        out = tmp / "file" if kind == "file" else tmp / "file" / "sub"
        return ["tune", "--method", "gps", "--max-evals", "10", "--quiet", "--out", str(out)]
    return run


def _tune_into_a_file(tmp: Path) -> None:
    (tmp / "f").write_text("")
    tune("gps", max_evals=10, out=tmp / "f")


def _fixed(argv: list[str]) -> Callable[[Path], list[str]]:
    return lambda _: argv


CASES = [
    # gains through the API
    Bad("nan-gains", _run_gains(_gains(kp1=np.nan)), ValueError, r"gains must be finite: gain set 0 has kp1 = nan"),
    Bad("inf-gains", _run_gains(_gains(ki3=np.inf)), ValueError, r"gains must be finite: gain set 0 has ki3 = inf"),
    Bad("negative-gains", _run_gains(_gains(kd6=-2.0)), ValueError, r"must be positive: gain set 0 has kd6 = -2"),
    Bad("zero-gains", _run_gains(_gains(kp2=0.0)), ValueError, r"must be positive: gain set 0 has kp2 = 0"),
    Bad("short-gains", _run_gains(np.ones(17)), ValueError, r"shape \(18,\) or \(n, 18\).*got \(17,\)"),
    Bad("3d-gains", _run_gains(np.ones((2, 3, 18))), ValueError, r"got \(2, 3, 18\)"),
    Bad("no-gain-sets", _run_gains(np.ones((0, 18))), ValueError, r"at least one gain set"),
    # names and budgets through the API
    Bad("unknown-method", lambda _: tune("newton"), ValueError, r"unknown method 'newton'; valid methods: ga, sa"),
    Bad("unknown-trajectory", lambda _: Episode(trajectory="square"), ValueError,
        r"unknown trajectory 'square'; valid names: circle, butterfly"),
    Bad("unknown-preset", lambda _: puma_env.untuned_gains(preset="no-such-arm"), ValueError, r"no-such-arm",
        needs="preset"),
    Bad("zero-budget", lambda _: tune("ga", max_evals=0), ValueError, r"max_evals must be a positive integer.*got 0"),
    Bad("negative-budget", lambda _: tune("ga", generations=-3), ValueError,
        r"generations must be a positive integer.*got -3"),
    Bad("zero-seeds", lambda tmp: reproduce(tmp / "r", seeds=0), ValueError, r"seeds must be a positive integer"),
    Bad("reproduce-scenario-path", lambda tmp: reproduce(tmp / "r", scenario={"trajectory": "circle", "payload": 1.0}),
        ValueError, r"scenario cannot set trajectory: the reproduction's paths and D are the paper's"),
    Bad("out-of-reach-trajectory", lambda _: Episode(trajectory=lambda t: np.tile([3.0, 0.0, 1.0], (len(t), 1)),
                                                     duration=0.5),
        ValueError, r"trajectory infeasible at t = 0.000 s: out of reach"),
    Bad("out-is-a-file", _tune_into_a_file, RunDirectoryError,
        r"the output path exists and is not a directory \(.*/f\)"),
    # actions through the env
    Bad("nan-action", _env_step(np.full(18, np.nan, dtype=np.float32)), ValueError, r"actions must be finite"),
    Bad("wrong-shape-action", _env_step(np.zeros(5, dtype=np.float32)), ValueError,
        r"action must have shape \(18,\) for action_mode 'gains', got \(5,\)"),
    # the command line: argument errors exit 2 with argparse's usage
    Bad("cli-unknown-method", _fixed(["tune", "--method", "newton"]), 2, r"invalid choice: 'newton'"),
    Bad("cli-unknown-trajectory", _fixed(["tune", "--method", "ga", "--trajectory", "square"]), 2,
        r"argument --trajectory: must be one of circle, butterfly or a CSV file .*got 'square'"),
    Bad("cli-zero-budget", _fixed(["tune", "--method", "ga", "--max-evals", "0"]), 2,
        r"argument --max-evals: must be a positive integer, got 0"),
    Bad("cli-negative-budget", _fixed(["tune", "--method", "ga", "--generations", "-5"]), 2,
        r"argument --generations: must be a positive integer, got -5"),
    Bad("cli-zero-seeds", _fixed(["reproduce", "--seeds", "0"]), 2, r"argument --seeds: must be a positive integer"),
    Bad("cli-unknown-preset", _fixed(["tune", "--method", "ga", "--preset", "no-such-arm"]), 2,
        r"argument --preset: invalid choice: 'no-such-arm'", needs="--preset"),
    # the command line: runtime errors exit 1 with one line naming the file
    Bad("cli-missing-gains-file", _fixed(["evaluate", "--gains", "no/such/gains.json"]), 1,
        r"an existing gains.json file, got 'no/such/gains.json'"),
    Bad("cli-invalid-json-gains", _gains_file("{not json"), 1, r"not valid JSON: .* \(.*gains.json\)$"),
    Bad("cli-unreadable-gains", _gains_file(None), 1, r"cannot read the gains file: Is a directory \(.*gains.json\)"),
    Bad("cli-nan-gains-file", _gains_file(json.dumps({"gains": [float("nan")] + [1.0] * 17})), 1,
        r"gains must be finite: gain set 0 has kp1 = nan \(.*gains.json\)"),
    Bad("cli-short-gains-file", _gains_file(json.dumps({"gains": [1.0] * 17})), 1,
        r"shape \(18,\).*got \(17,\) \(.*gains.json\)"),
    Bad("cli-gains-file-without-gains", _gains_file(json.dumps({"x": 1})), 1, r"no list of 18 gains .*gains.json"),
    Bad("cli-out-is-a-file", _unwritable_out("file"), 1, r"the output path exists and is not a directory"),
    Bad("cli-out-under-a-file", _unwritable_out("under"), 1, r"Not a directory \(.*file/sub\)"),
    # checkpoints (tune --resume): refused by name, never executed
    Bad("truncated-checkpoint", _checkpoint(lambda out, real: (out / "checkpoint.jsonl").write_bytes(real[:100])),
        1, r"checkpoint.jsonl has a truncated header"),
    Bad("empty-checkpoint", _checkpoint(_file("checkpoint.jsonl", b"")), 1, r"checkpoint.jsonl is empty"),
    Bad("wrong-method-checkpoint", _checkpoint(lambda out, real: (out / "checkpoint.jsonl").write_bytes(real),
                                               method="sa"),
        1, r"is another run's: method: ga in the checkpoint, sa asked"),
    Bad("old-pickle-checkpoint", _checkpoint(_file("checkpoint.pkl", pickle.dumps(_Payload()))), 1,
        r"checkpoint.pkl is a checkpoint in the pickle format of earlier versions, which is no longer read"),
    Bad("pickle-as-checkpoint", _checkpoint(_file("checkpoint.jsonl", pickle.dumps(_Payload()))), 1,
        r"checkpoint.jsonl is a pickle file.*a pickle is never loaded"),
    Bad("text-as-checkpoint", _checkpoint(_file("checkpoint.jsonl", b"hello\n")), 1,
        r"checkpoint.jsonl: line 1 is not JSON"),
    Bad("json-as-checkpoint", _checkpoint(_file("checkpoint.jsonl", b'{"a": 1}\n')), 1,
        r"checkpoint.jsonl is not a tuners checkpoint"),
]


def _exists_on_main(option: str) -> bool:
    """A keyword of `untuned_gains`, or an option ("--preset") of `puma560 tune`."""
    if option.startswith("--"):
        return option in subprocess.run([sys.executable, "-m", "puma_env.cli", "tune", "--help"], capture_output=True,
                                        text=True).stdout
    return option in inspect.signature(puma_env.untuned_gains).parameters


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_bad_input_is_refused_with_a_message_naming_it(case, tmp_path, monkeypatch):
    if case.needs and not _exists_on_main(case.needs):
        pytest.skip(f"no {case.needs!r} option yet")
    monkeypatch.chdir(tmp_path)
    if isinstance(case.expected, int):
        argv = case.run(tmp_path)
        done = subprocess.run([sys.executable, "-m", "puma_env.cli", *argv], capture_output=True, text=True)
        assert done.returncode == case.expected, done.stderr
        if case.expected == 2:
            assert done.stderr.startswith("usage: puma560"), "argument errors show the usage"
        else:
            assert done.stderr.startswith("puma560: error: ") and done.stderr.count("\n") == 1, \
                "runtime errors are one line, without usage or traceback"
        assert re.search(case.message, done.stderr.strip()), done.stderr
    else:
        with pytest.raises(case.expected, match=case.message):
            case.run(tmp_path)
    assert not (tmp_path / MARKER).exists(), "a crafted pickle was loaded"
    assert not list(tmp_path.rglob(MARKER))


def test_a_mismatched_checkpoint_through_the_api_is_a_checkpoint_mismatch(tmp_path):
    tune("gps", "circle", max_evals=20, out=tmp_path, quiet=True, duration=0.2)
    with pytest.raises(CheckpointMismatch, match="method: gps in the checkpoint, sa asked"):
        tune("sa", "circle", max_evals=20, out=tmp_path, resume=True, quiet=True, duration=0.2)
