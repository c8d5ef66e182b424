"""Every script in examples/ runs to the end at its small budget and prints what its tutorial shows."""

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))
NEEDS = {"train_policy.py": ("stable_baselines3", "the rl extra (pip install torch==2.13.0 && pip install -e '.[rl]')"),
         "benchmark_nevergrad.py": ("nevergrad", "the peers extra (pip install -e '.[peers]')"),
         "benchmark_optuna.py": ("optuna", "the peers extra (pip install -e '.[peers]')"),
         "benchmark_pymoo.py": ("pymoo", "the bench extra (pip install -e '.[bench]')")}
"""Examples that need an optional extra: the module they import and the install that provides it."""
SHOWS = {
    "score_gains.py": "circle               7.182",  # the untuned gains' circle ITSE of docs/results/REPORT.md
    "tune_pid.py": "least-squares: ITSE 0.69",
    "reproduce_paper.py": "| untuned | 7.182 |",
    "your_own_optimizer.py": "random-local",
    "train_policy.py": "base PID (tuned)         ITSE 0.003039",
}
"""A line, or part of one, each example's tutorial shows from its output."""
TIMEOUT = 300
"""Seconds one example may take on a loaded 2-core machine (each runs in well under a minute when idle)."""


def test_examples_exist():
    assert {"score_gains.py", "tune_pid.py", "own_path_and_payload.py", "train_policy.py",
            "your_own_optimizer.py"} <= {path.name for path in EXAMPLES}


@pytest.mark.parametrize("script", EXAMPLES, ids=[path.name for path in EXAMPLES])
def test_example_runs(script, tmp_path):
    module, install = NEEDS.get(script.name, (None, None))
    if module is not None and importlib.util.find_spec(module) is None:
        pytest.skip(f"{script.name} needs {install}")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=TIMEOUT)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip(), "printed nothing"
    if script.name in SHOWS:
        assert SHOWS[script.name] in done.stdout, done.stdout
    assert not list(tmp_path.iterdir()), "an example left files in the current directory"
