"""Every `puma560` command against a large table of bad arguments, as a new user might type them: each ends
without a traceback, with exit code 1 (one line `puma560: error: ...`) or 2 (argparse's usage error), and a
message that names the offending flag or file.

The table runs in-process (`puma_env.cli.main`) and fails before any work starts: each case's budgets are
tiny, so that a case that slipped through validation would cost seconds, not hours. A few cases run as real
processes (`test_cli.puma560`), the way a person meets them. Every output goes to one file, checked for
"Traceback" at the end.
"""

from __future__ import annotations

import importlib.util
import json
import re
import shutil
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from test_cli import puma560

from puma_env.cli import build_parser, main

POLICY = Path(__file__).resolve().parents[1] / "docs" / "results" / "rl" / "policies" / "hardware-ppo-residual"
"""A committed policy directory of `train`: the bad policy directories are copies of it, each broken once."""
HAS_SB3 = importlib.util.find_spec("stable_baselines3") is not None
NO_RL_EXTRA = "training needs the 'rl' extra"
"""Without SB3, `train` refuses any argument its parser lets through with this one line, before it reads them."""


@dataclass(frozen=True)
class Case:
    """`puma560 *argv` must exit 1 or 2 with `names` (a flag or a file) in its message."""

    argv: tuple[str, ...]
    names: str


def _case(names: str, *argv: str) -> Case:
    return Case(tuple(argv), names)


# -- the files the cases name, made once in the working directory ---------------------------------------

GAINS_FILES = {
    "junk.json": "{not json",
    "empty.json": "",
    "list.json": json.dumps([1.0] * 18),
    "number.json": "3",
    "nokey.json": json.dumps({"x": 1}),
    "string-gains.json": json.dumps({"gains": "abc"}),
    "null-gains.json": json.dumps({"gains": None}),
    "dict-gains.json": json.dumps({"gains": {"kp1": 1}}),
    "nan-gains.json": json.dumps({"gains": [float("nan")] + [100.0] * 17}),
    "inf-gains.json": json.dumps({"gains": [100.0] * 17 + [float("inf")]}),
    "negative-gains.json": json.dumps({"gains": [100.0] * 5 + [-1.0] + [100.0] * 12}),
    "zero-gains.json": json.dumps({"gains": [0.0] * 18}),
    "short-gains.json": json.dumps({"gains": [100.0] * 17}),
    "long-gains.json": json.dumps({"gains": [100.0] * 19}),
    "twelve-gains.json": json.dumps({"gains": [10.0] * 6 + [1.0] * 6}),
    "ragged-gains.json": json.dumps({"gains": [[100.0] * 18, [100.0] * 17]}),
    "text-gains.json": json.dumps({"gains": ["a"] * 18}),
    "empty-gains.json": json.dumps({"gains": []}),
}
BAD_GAINS = [*GAINS_FILES, "binary.json", "a-directory.json", "missing.json", "no/such/dir/gains.json", ""]
"""Every bad value of a gains option: the files above, binary bytes, a directory, paths that do not exist."""


def _write_files(root: Path) -> None:
    for name, text in GAINS_FILES.items():
        (root / name).write_text(text)
    (root / "binary.json").write_bytes(bytes(range(256)))
    (root / "a-directory.json").mkdir()
    (root / "afile").write_text("not a directory\n")
    for kind, marker in (("tune-run", "gains.json"), ("train-run", "progress.csv"), ("reproduce-run", "REPORT.md")):
        (root / kind).mkdir()
        (root / kind / marker).write_text("{}")
    (root / "empty-dir").mkdir()
    for name, text in PATH_FILES.items():
        (root / name).write_text(text)
    _write_bench_runs(root)
    if HAS_SB3:
        _write_policies(root)


# -- bad policy directories: a committed policy, broken one way each ---------------------------------------

def _policy_json(change):
    def edit(d: Path) -> None:
        settings = json.loads((d / "policy.json").read_text())
        change(settings)
        (d / "policy.json").write_text(json.dumps(settings))
    return edit


def _without(*keys: str):
    def change(settings: dict) -> None:
        inner = settings
        for key in keys[:-1]:
            inner = inner[key]
        del inner[keys[-1]]
    return _policy_json(change)


def _set(value, *keys: str):
    def change(settings: dict) -> None:
        inner = settings
        for key in keys[:-1]:
            inner = inner[key]
        inner[keys[-1]] = value
    return _policy_json(change)


def _write(name: str, data: bytes | str):
    def edit(d: Path) -> None:
        (d / name).unlink()
        (d / name).write_bytes(data if isinstance(data, bytes) else data.encode())
    return edit


def _truncate(name: str, keep: float = 0.5):
    def edit(d: Path) -> None:
        data = (d / name).read_bytes()
        (d / name).write_bytes(data[:int(len(data) * keep)])
    return edit


def _npz(name: str, change):
    def edit(d: Path) -> None:
        with np.load(d / name, allow_pickle=False) as f:
            arrays = {key: f[key] for key in f.files}
        change(arrays)
        np.savez(d / name, **arrays)
    return edit


def _remove(name: str):
    return lambda d: (d / name).unlink()


def _as_directory(name: str):
    def edit(d: Path) -> None:
        (d / name).unlink()
        (d / name).mkdir()
    return edit


POLICY_EDITS = {
    **{f"no-{name.replace('.', '-')}": (_remove(name), name)
       for name in ("policy.json", "policy.npz", "obs_rms.npz", "base_gains.json")},
    **{f"policy-json-without-{key}": (_without(key), key)
       for key in ("format", "algo", "seed", "env_options", "hyperparams")},
    **{f"env-options-without-{key}": (_without("env_options", key), key)
       for key in ("action_mode", "trajectory", "disturbance", "preset")},
    "hyperparams-without-policy-kwargs": (_without("hyperparams", "policy_kwargs"), "policy.json"),
    "hyperparams-without-hyperparameters": (_without("hyperparams", "hyperparameters"), "policy.json"),
    "format-as-string": (_set("1", "format"), "format"),
    "format-99": (_set(99, "format"), "format"),
    "algo-as-number": (_set(5, "algo"), "algo"),
    "unknown-algo": (_set("a2c", "algo"), "algo"),
    "seed-as-string": (_set("0", "seed"), "seed"),
    "seed-as-bool": (_set(True, "seed"), "seed"),
    "env-options-as-list": (_set([], "env_options"), "env_options"),
    "hyperparams-null": (_set(None, "hyperparams"), "hyperparams"),
    "unknown-action-mode": (_set("torque", "env_options", "action_mode"), "action_mode"),
    "unknown-trajectory": (_set("square", "env_options", "trajectory"), "policy.json"),
    "unknown-preset": (_set("no-such-arm", "env_options", "preset"), "policy.json"),
    "unknown-env-option": (_set(1, "env_options", "wings"), "policy.json"),
    "policy-json-junk": (_write("policy.json", "{not json"), "policy.json"),
    "policy-json-empty": (_write("policy.json", ""), "policy.json"),
    "policy-json-list": (_write("policy.json", "[]"), "policy.json"),
    "policy-json-binary": (_write("policy.json", bytes(range(256))), "policy.json"),
    "policy-json-directory": (_as_directory("policy.json"), "policy.json"),
    "policy-npz-truncated": (_truncate("policy.npz"), "policy.npz"),
    "policy-npz-empty": (_write("policy.npz", b""), "policy.npz"),
    "policy-npz-text": (_write("policy.npz", "not an archive"), "policy.npz"),
    "policy-npz-directory": (_as_directory("policy.npz"), "policy.npz"),
    "policy-npz-missing-array": (_npz("policy.npz", lambda a: a.pop("log_std")), "policy.npz"),
    "policy-npz-wrong-shape": (_npz("policy.npz", lambda a: a.update(log_std=np.zeros(3, np.float32))),
                               "policy.npz"),
    "obs-rms-truncated": (_truncate("obs_rms.npz"), "obs_rms.npz"),
    "obs-rms-text": (_write("obs_rms.npz", "not an archive"), "obs_rms.npz"),
    "obs-rms-without-mean": (_npz("obs_rms.npz", lambda a: a.pop("mean")), "obs_rms.npz"),
    "obs-rms-wrong-shape": (_npz("obs_rms.npz", lambda a: a.update(var=np.ones(5))), "obs_rms.npz"),
    "obs-rms-array-clip": (_npz("obs_rms.npz", lambda a: a.update(clip=np.ones(3))), "obs_rms.npz"),
    "base-gains-junk": (_write("base_gains.json", "{not json"), "base_gains.json"),
    "base-gains-nan": (_write("base_gains.json", json.dumps({"gains": [float("nan")] * 18})), "base_gains.json"),
    "base-gains-short": (_write("base_gains.json", json.dumps({"gains": [100.0] * 12})), "base_gains.json"),
    "base-gains-list": (_write("base_gains.json", json.dumps([100.0] * 18)), "base_gains.json"),
}


def _write_policies(root: Path) -> None:
    shutil.copytree(POLICY, root / "policies" / "intact")
    for name, (edit, _) in POLICY_EDITS.items():
        shutil.copytree(POLICY, root / "policies" / name)
        edit(root / "policies" / name)


# -- the table -------------------------------------------------------------------------------------------

POSITIVE_INT_BAD = ["0", "-1", "-100", "nan", "inf", "-inf", "1.5", "abc", "", "0x10", "1e3"]
SEED_BAD = ["-1", "-5", "nan", "inf", "1.5", "abc", ""]
POSITIVE_FLOAT_BAD = ["0", "-1", "nan", "inf", "-inf", "abc", ""]
SCHEDULER_BAD = ["garbage", "tcp://", "tcp://host", "tcp://host:", "tcp://host:0", "tcp://host:99999",
                 "tcp://host:port", "http://127.0.0.1:8786", "tcp:/127.0.0.1:8786", "127.0.0.1", "local:",
                 "local:0", "local:-2", "local:x", "local:1.5", "", " ", "tcp://a b:1"]
CHOICE_BAD = ["nope", "", "CIRCLE", "circle,butterfly"]


def _values(base: tuple[str, ...], flag: str, values: list[str]) -> list[Case]:
    return [Case((*base, flag, value), flag) for value in values]


def _tune_cases() -> list[Case]:
    base = ("tune", "--method", "gps", "--max-evals", "2", "--quiet")
    cases = [*(_values(base, flag, POSITIVE_INT_BAD) for flag in ("--max-evals", "--generations", "--nthread"))]
    cases = [c for group in cases for c in group]
    cases += _values(base, "--seed", SEED_BAD) + _values(base, "--scheduler", SCHEDULER_BAD)
    for flag in ("--method", "--trajectory", "--preset", "--controller", "--feedforward"):
        cases += _values(base, flag, CHOICE_BAD)
    cases += [
        _case("--method", "tune", "--max-evals", "2"),
        _case("--method", "tune", "--method"),
        _case("--overwrite", *base, "--resume", "--overwrite", "--out", "o-both"),
        _case("--resume", *base, "--resume"),
        _case("--overwrite", *base, "--overwrite"),
        _case("--resume", *base, "--resume", "--out", "empty-dir"),
        _case("--resume", *base, "--resume", "--out", "never-made"),
        _case("--out", *base, "--out", "train-run"),
        _case("--out", *base, "--out", "reproduce-run"),
        _case("--out", *base, "--out", "train-run", "--resume"),
        _case("tune-run", *base, "--out", "tune-run"),
        _case("afile", *base, "--out", "afile"),
        _case("afile", *base, "--out", "afile/sub"),
        _case("--feedforward", *base, "--controller", "computed_torque", "--feedforward", "inverse_dynamics"),
        _case("--bogus", *base, "--bogus"),
        _case("extra", *base, "extra"),
        _case("--disturbance", *base, "--disturbance=yes"),
        _case("--max-evals", *base, "--max-evals"),
        _case("--scenario", *base, "--scenario", "payload=-1"),
        _case("--scenario", *base, "--scenario", "colour=red"),
        _case("--scenario", *base, "--scenario", "payload"),
        _case("--scenario", *base, "--scenario", ""),
        _case("--scenario", *base, "--scenario", "disturbance=maybe"),
        _case("--robust", *base, "--robust", "mean"),
        _case("unreachable.csv", *base, "--scenario", "trajectory=unreachable.csv"),
    ]
    return cases + _scenario_cases(base)


def _evaluate_cases() -> list[Case]:
    base = ("evaluate", "--trajectory", "circle", "--no-disturbance")
    cases = [Case((*base, "--gains", name), name or "gains") for name in BAD_GAINS]
    cases += [Case((*base, "--controller", "computed_torque", "--gains", name), name or "gains")
              for name in ("junk.json", "nan-gains.json", "short-gains.json", "list.json", "a-directory.json",
                           "missing.json")]
    cases += [
        _case("long-gains.json", *base, "--controller", "computed_torque", "--gains", "long-gains.json"),
        _case("twelve-gains.json", *base, "--gains", "twelve-gains.json"),
        _case("table1", *base, "--controller", "computed_torque", "--gains", "table1"),
        _case("tuned", *base, "--controller", "computed_torque", "--gains", "tuned"),
        _case("--gains", *base),
        _case("--policy", *base, "--gains", "untuned", "--policy", "policies"),
        _case("--feedforward", *base, "--gains", "untuned", "--controller", "computed_torque", "--feedforward",
              "inverse_dynamics"),
        _case("empty-dir", "evaluate", "--policy", "empty-dir"),
        _case("afile", "evaluate", "--policy", "afile"),
        _case("never-made", "evaluate", "--policy", "never-made"),
        _case("a-directory.json", "evaluate", "--policy", "a-directory.json"),
        _case("--disturbance", *base, "--gains", "untuned", "--disturbance=1"),
        _case("--bogus", *base, "--gains", "untuned", "--bogus"),
    ]
    for flag in ("--trajectory", "--preset", "--controller", "--feedforward"):
        cases += _values(("evaluate", "--gains", "untuned"), flag, CHOICE_BAD)
    cases += _values(("evaluate", "--gains", "untuned"), "--scheduler", SCHEDULER_BAD)
    if HAS_SB3:
        cases += [Case(("evaluate", "--policy", f"policies/{name}"), names)
                  for name, (_, names) in POLICY_EDITS.items()]
        cases += [_case("--feedforward", "evaluate", "--policy", "policies/intact", "--feedforward",
                        "inverse_dynamics")]
    return cases + _scenario_cases(("evaluate", "--gains", "untuned"))


def _render_cases() -> list[Case]:
    base = ("render", "--width", "16", "--height", "16", "--fps", "1", "--quiet")
    cases = [Case((*base, "--gains", name, "--out", "v.mp4"), name or "gains") for name in BAD_GAINS]
    cases += [Case((*base, "--compare", f"untuned,{name}", "--out", "v.mp4"), name or "--compare")
              for name in ("junk.json", "missing.json", "nan-gains.json", "a-directory.json")]
    for flag in ("--width", "--height", "--fps"):
        cases += _values(base, flag, POSITIVE_INT_BAD)
    for flag in ("--trajectory", "--preset", "--feedforward"):
        cases += _values(base, flag, CHOICE_BAD)
    cases += [Case((*base, "--out", out), "--out")
              for out in ("v.txt", "v", "v.gif", "v.mp4.txt", "a-directory.json", "empty-dir", "", ".mp4/x")]
    cases += [
        _case("--width", *base, "--width", "100000", "--out", "v.mp4"),
        _case("--height", *base, "--height", "100000", "--out", "v.mp4"),
        _case("camera", *base, "--camera", "garbage", "--out", "v.mp4"),
        _case("camera", *base, "--camera", "", "--out", "v.mp4"),
        _case("--compare", *base, "--compare", "untuned", "--out", "v.mp4"),
        _case("--compare", *base, "--compare", "untuned,untuned", "--out", "v.mp4"),
        _case("--compare", *base, "--compare", "", "--out", "v.mp4"),
        _case("--compare", *base, "--compare", "untuned,", "--out", "v.mp4"),
        _case("--gains", *base, "--gains", "untuned", "--compare", "untuned,table1"),
        _case("--bogus", *base, "--bogus"),
        _case("--scheduler", *base, "--scheduler", "local:2"),
    ]
    return cases + _scenario_cases(base, tuple(f for f in SCENARIO_BAD if f != "--trajectory"), "--plane-height")


RANDOMIZE_BAD = ["", "payload", "payload=1", "payload=a:b", "payload=-1:2", "mass_scale=0:1.2", "gravity=0:1",
                 "mass_scale=1.2:0.8", "payload=0:1,payload=1:2", "model_error"]
"""Bad `--randomize` values: no range, a malformed or negative one, an unknown or repeated name, a misspelled set."""


def _train_cases() -> list[Case]:
    base = ("train", "--timesteps", "64", "--eval-freq", "64", "--quiet")
    cases = []
    for flag in ("--timesteps", "--eval-freq", "--nthread"):
        cases += _values(base, flag, POSITIVE_INT_BAD)
    cases += _values(base, "--seed", SEED_BAD) + _values(base, "--voltage-scale", POSITIVE_FLOAT_BAD)
    cases += _values(base, "--randomize", RANDOMIZE_BAD)
    cases += [_case("need a disturbance", *base, "--randomize", "model-error", "--out", "train-randomized")]
    for flag in ("--algo", "--action-mode", "--trajectory", "--preset", "--feedforward"):
        cases += _values(base, flag, CHOICE_BAD)
    cases += [Case((*base, "--base-gains", name, "--out", f"train-{i}"), name or "gains")
              for i, name in enumerate(BAD_GAINS)]
    cases += [
        _case("--overwrite", *base, "--resume", "--overwrite"),
        _case("--resume", *base, "--resume", "--out", "empty-dir"),
        _case("--resume", *base, "--resume", "--out", "never-made"),
        _case("--out", *base, "--out", "tune-run"),
        _case("--out", *base, "--out", "reproduce-run", "--resume"),
        _case("train-run", *base, "--out", "train-run"),
        _case("afile", *base, "--out", "afile"),
        _case("--bogus", *base, "--bogus"),
        _case("--scheduler", *base, "--scheduler", "local:2"),
    ]
    return cases + _scenario_cases(base, tuple(f for f in SCENARIO_BAD if f != "--trajectory"))


def _reproduce_cases() -> list[Case]:
    base = ("reproduce", "--max-evals", "1", "--generations", "1", "--seeds", "1", "--no-videos", "--quiet")
    cases = []
    for flag in ("--max-evals", "--generations", "--seeds", "--nthread"):
        cases += _values(base, flag, POSITIVE_INT_BAD)
    cases += _values(base, "--scheduler", SCHEDULER_BAD)
    for flag in ("--tune-on", "--preset", "--feedforward"):
        cases += _values(base, flag, CHOICE_BAD)
    cases += [
        _case("--full", *base, "--quick", "--full"),
        _case("--overwrite", *base, "--resume", "--overwrite"),
        _case("--resume", *base, "--resume", "--out", "empty-dir"),
        _case("--resume", *base, "--resume", "--out", "never-made"),
        _case("--out", *base, "--out", "tune-run"),
        _case("--out", *base, "--out", "train-run", "--resume"),
        _case("reproduce-run", *base, "--out", "reproduce-run"),
        _case("afile", *base, "--out", "afile"),
        _case("--videos", *base, "--videos=no"),
        _case("--bogus", *base, "--bogus"),
        _case("--method", *base, "--method", "ga"),
        _case("--trajectory", *base, "--trajectory", "circle"),
        _case("--disturbance", *base, "--disturbance"),
    ]
    return cases + _scenario_cases(base, tuple(f for f in SCENARIO_BAD if f != "--trajectory"))


SCENARIO_BAD = {"--payload": ["-1", "nan", "inf", "abc", ""], "--mass-scale": ["0", "-2", "nan", "x"],
                "--friction-scale": ["0", "-0.5", "inf"], "--duration": ["0", "-1", "nan", "1s"],
                "--option": ["colour=red", "voltage_limit", "voltage_limit=abc", "coulomb=maybe", "payload=2",
                             "initial_q=a,b", "=1", "preset=hardware"],
                "--trajectory": ["square", "missing.csv", "bad-header.csv", "bad-cell.csv", "unreachable.csv",
                                 "backwards.csv", "empty.csv", "a-directory.json"]}
"""Bad values of the scenario options, which every command that runs episodes takes."""
PATH_FILES = {"bad-header.csv": "t,x,y\n0,0.4,0.2\n", "bad-cell.csv": "t,x,y,z\n0,0.4,0.2,0.13\n0.01,a,0.2,0.13\n",
              "unreachable.csv": "t,x,y,z\n0,0.4,0.2,0.13\n0.01,3,0.2,0.13\n",
              "backwards.csv": "t,x,y,z\n0,0.4,0.2,0.13\n0.02,0.4,0.2,0.13\n0.01,0.4,0.2,0.13\n", "empty.csv": ""}


PLANE_HEIGHT_BAD = ["abc", "nan", "inf", ""]
"""Bad values of the plane's height (`--height`, or `--plane-height` where `--height` is the video frame's)."""


def _scenario_cases(base: tuple[str, ...], flags: tuple[str, ...] = tuple(SCENARIO_BAD),
                    height_flag: str = "--height") -> list[Case]:
    cases = [Case((*base, height_flag, value), height_flag) for value in PLANE_HEIGHT_BAD]
    for flag in flags:
        cases += [Case((*base, flag, value), value if value.endswith((".csv", ".json")) else flag)
                  for value in SCENARIO_BAD[flag]]
    return cases


def _analyze_cases() -> list[Case]:
    base = ("analyze", "--gains", "untuned", "--duration", "0.05")
    cases = [Case(("analyze", "--gains", name, "--duration", "0.05"), name or "gains") for name in BAD_GAINS]
    cases += _scenario_cases(base) + _values(base, "--preset", CHOICE_BAD) + _values(base, "--controller", CHOICE_BAD)
    cases += [
        _case("--feedforward", *base, "--controller", "computed_torque", "--feedforward", "inverse_dynamics"),
        _case("--json", *base, "--json"),
        _case("afile", *base, "--plots", "afile"),
        _case("a-directory.json", *base, "--json", "a-directory.json"),
        _case("--bogus", *base, "--bogus"),
    ]
    return cases


def _info_cases() -> list[Case]:
    return [
        _case("--bogus", "info", "--bogus"),
        _case("extra", "info", "extra"),
        _case("--seed", "info", "--seed", "1"),
        _case("--quiet", "info", "--quiet=yes"),
        _case("--preset", "info", "--preset", "hardware"),
        _case("--out", "info", "--out", "x"),
        _case("invalid choice: 'nfo'", "nfo"),
        _case("invalid choice: 'INFO'", "INFO"),
        _case("invalid choice: ''", ""),
        _case("--help", "--help=x"),
        _case("required: command"),
    ]


def _bench_header(**change: object) -> str:
    header = {"format": "puma560-benchmark-run", "version": 1, "problem": "hardware/circle", "optimizer": "mine",
              "optimizer_version": "", "seed": 1, "puma560_version": "0.1.0"}
    return json.dumps({k: v for k, v in (header | change).items() if v is not ...}) + "\n"


BATCH = json.dumps({"points": [[100.0] * 18], "values": [0.5], "evaluations": 1, "best": 0.5}) + "\n"
BENCH_RUNS = {
    "run-circle": _bench_header() + BATCH,
    "run-paper": _bench_header(problem="paper/circle") + BATCH,
    "run-empty": "",
    "run-header-only": _bench_header(),
    "run-no-newline": _bench_header().rstrip("\n"),
    "run-junk": "{not json\n",
    "run-list": "[1, 2]\n",
    "run-format": _bench_header(format="tuners-checkpoint"),
    "run-version": _bench_header(version=2),
    "run-no-problem": _bench_header(problem=...),
    "run-no-seed": _bench_header(seed=...),
    "run-seed-text": _bench_header(seed="one"),
    "run-seed-bool": _bench_header(seed=True),
    "run-optimizer-number": _bench_header(optimizer=5),
    "run-unknown-problem": _bench_header(problem="hardware/square") + BATCH,
    "run-archive-name": _bench_header(optimizer="cma") + BATCH,
    "run-batch-junk": _bench_header() + "{not json\n",
    "run-batch-keys": _bench_header() + json.dumps({"points": [[1.0] * 18]}) + "\n",
    "run-batch-text": _bench_header() + BATCH.replace("0.5]", '"a"]'),
    "run-batch-ragged": _bench_header() + json.dumps({"points": [[1.0] * 18, [1.0]], "values": [1, 2],
                                                      "evaluations": 2, "best": 1}) + "\n",
    "run-batch-count": _bench_header() + BATCH.replace('"evaluations": 1', '"evaluations": 3'),
    "run-batch-float-count": _bench_header() + BATCH.replace('"evaluations": 1', '"evaluations": 1.0'),
    "run-batch-rising": _bench_header() + BATCH + BATCH.replace('"evaluations": 1', '"evaluations": 2').replace(
        '"best": 0.5', '"best": 0.7'),
    "run-batch-nan": _bench_header() + BATCH.replace('"best": 0.5', '"best": NaN'),
}
"""Run directories of `puma_env.benchmark.observe`, two good and the rest broken once each."""
ARCHIVES = {"archive-junk.csv": "not,an,archive\n",
            "archive-row.csv": "problem,method,seed,budget,spent,evaluations,best\nhardware/circle,cma,x,1,1,1,1\n",
            "archive-empty.csv": ""}


def _write_bench_runs(root: Path) -> None:
    for name, text in BENCH_RUNS.items():
        (root / name).mkdir()
        (root / name / "evaluations.jsonl").write_text(text)
    (root / "run-binary").mkdir()
    (root / "run-binary" / "evaluations.jsonl").write_bytes(bytes(range(256)))
    (root / "run-file-is-dir").mkdir()
    (root / "run-file-is-dir" / "evaluations.jsonl").mkdir()
    for name, text in ARCHIVES.items():
        (root / name).write_text(text)


def _bench_cases() -> list[Case]:
    base = ("bench", "compare", "--out", "compare-out", "--quiet")
    broken = [name for name in BENCH_RUNS if name not in ("run-circle", "run-paper")]
    cases = [Case((*base, name), name) for name in broken]
    cases += [Case((*base, "run-circle", name), name) for name in ("run-binary", "run-file-is-dir", "run-junk")]
    cases += [
        _case("{problems,compare}", "bench"),
        _case("invalid choice: 'nope'", "bench", "nope"),
        _case("invalid choice: 'COMPARE'", "bench", "COMPARE"),
        _case("RUN_DIR", *base),
        _case("never-made", *base, "never-made"),
        _case("afile", *base, "afile"),
        _case("empty-dir", *base, "empty-dir"),
        _case("tune-run", *base, "tune-run"),
        _case("a-directory.json", *base, "a-directory.json"),
        _case("--problem", *base, "run-circle", "run-paper"),
        _case("nope", *base, "run-circle", "--problem", "nope"),
        _case("''", *base, "run-circle", "--problem", ""),
        _case("paper/butterfly", *base, "run-circle", "--problem", "paper/butterfly"),
        _case("--problem", *base, "run-circle", "--problem"),
        _case("missing.csv", *base, "run-circle", "--archive", "missing.csv"),
        _case("a-directory.json", *base, "run-circle", "--archive", "a-directory.json"),
        _case("afile", "bench", "compare", "run-circle", "--out", "afile", "--quiet"),
        _case("--bogus", *base, "run-circle", "--bogus"),
        _case("--quiet", *base, "run-circle", "--quiet=yes"),
        _case("extra", "bench", "problems", "extra"),
        _case("--bogus", "bench", "problems", "--bogus"),
        _case("--out", "bench", "problems", "--out", "x"),
    ]
    cases += [Case((*base, "run-circle", "--archive", name), name) for name in ARCHIVES]
    return cases


TABLE = {"info": _info_cases, "tune": _tune_cases, "evaluate": _evaluate_cases, "render": _render_cases,
         "train": _train_cases, "reproduce": _reproduce_cases, "analyze": _analyze_cases,
         "bench": _bench_cases}


def test_the_table_has_cases_for_every_command_of_the_parser():
    commands = re.search(r"\{(.*?)\}", build_parser().format_usage()).group(1).split(",")
    assert set(commands) == set(TABLE), "a command without bad-argument cases, or cases of no command"


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    root = tmp_path_factory.mktemp("bad-args")
    _write_files(root)
    return root


def _run(argv: tuple[str, ...], capsys) -> tuple[object, str]:
    """Exit code and output (stdout + stderr) of `puma560 *argv` in this process; an exception that
    escapes `main` is written out as the traceback a person would see."""
    code: object = 0
    escaped = ""
    try:
        main(list(argv))
    except SystemExit as stop:
        code = stop.code
    except Exception:  # whatever escapes `main` is the failure this test is after
        code, escaped = "exception", traceback.format_exc()
    out = capsys.readouterr()
    return code, out.out + out.err + escaped


@pytest.mark.parametrize("command", list(TABLE))
def test_every_bad_argument_ends_in_one_message_naming_it(command, workdir, monkeypatch, capsys):
    monkeypatch.chdir(workdir)
    cases = TABLE[command]()
    failures, log = [], []
    for case in cases:
        code, output = _run(case.argv, capsys)
        log.append(f"$ puma560 {' '.join(map(repr, case.argv))}\n[exit {code}]\n{output}")
        named = case.names in output or (command == "train" and not HAS_SB3 and NO_RL_EXTRA in output)
        problem = ("traceback" if "Traceback" in output else f"exit {code}" if code not in (1, 2)
                   else f"does not name {case.names!r}" if not named else None)
        if problem:
            failures.append(f"{problem}: puma560 {' '.join(case.argv)}\n    {output.strip()[-600:]}")
    record = workdir / f"outputs-{command}.txt"
    record.write_text("\n".join(log))
    print(f"{command}: {len(cases)} bad-argument cases, outputs in {record}")
    assert len(cases) >= (10 if command == "info" else 40)
    assert record.read_text().count("Traceback") == 0, "\n".join(failures)
    assert not failures, f"{len(failures)} of {len(cases)} cases:\n" + "\n".join(failures)


@pytest.mark.parametrize(("argv", "names"), [
    (("tune", "--method", "ga", "--scheduler", "garbage"), "argument --scheduler"),
    (("tune", "--method", "ga", "--seed", "-1"), "argument --seed"),
    (("render", "--out", "v.txt"), "argument --out"),
    (("evaluate", "--policy", "policies/policy-json-without-algo"), "policy.json"),
    (("bench", "compare", "run-circle", "run-paper"), "--problem"),
])
def test_as_a_process_a_bad_argument_is_one_line_and_no_traceback(argv, names, workdir):
    if "--policy" in argv and not HAS_SB3:
        pytest.skip("policies need the 'rl' extra")
    done = puma560(*argv, cwd=workdir, timeout=120)
    assert done.returncode in (1, 2)
    assert "Traceback" not in done.stderr + done.stdout
    assert names in done.stderr
    if done.returncode == 1:
        assert done.stderr.startswith("puma560: error: ") and done.stderr.count("\n") == 1, done.stderr


@pytest.mark.parametrize("scenario", ["circle", [1, 2], 3])
def test_evaluate_refuses_a_gains_file_whose_scenario_is_not_an_object_in_one_line(scenario, tmp_path, capsys):
    from puma_env.episodes.gains import untuned_gains

    path = tmp_path / "gains.json"
    path.write_text(json.dumps({"gains": untuned_gains().tolist(), "preset": "paper", "scenario": scenario}))
    with pytest.raises(SystemExit) as stop:
        main(["evaluate", "--gains", str(path), "--trajectory", "circle", "--duration", "0.05"])
    err = capsys.readouterr().err
    assert stop.value.code == 1 and "Traceback" not in err
    assert err.count("\n") == 1 and err.startswith("puma560: error: the gains file's \"scenario\" must be an object")
    assert err.rstrip().endswith(f"({path})")
