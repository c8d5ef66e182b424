"""Every script in examples/ runs to the end at its small budget and prints what its tutorial and the examples
page show: the output recorded in docs/outputs/example-NAME.json (scripts/refresh_docs_outputs.py), numbers
within that entry's relative tolerance."""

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
_spec = importlib.util.spec_from_file_location("refresh_docs_outputs", ROOT / "scripts" / "refresh_docs_outputs.py")
refresh = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = refresh  # its dataclasses look their module up
_spec.loader.exec_module(refresh)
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
    entry = refresh.BY_NAME[f"example-{script.stem}"]
    difference = refresh.same(entry, refresh.load(entry.name)["outputs"][0], done.stdout.rstrip("\n"))
    assert difference is None, (f"{script.name} prints something else than the docs show: {difference}; refresh "
                                f"it: python scripts/refresh_docs_outputs.py {entry.name}")
    assert not list(tmp_path.iterdir()), "an example left files in the current directory"
