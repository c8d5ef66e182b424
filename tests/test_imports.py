"""What the package imports, and when: `import puma_env` loads neither the compiled loop nor the loop model.

numba (LLVM) and the ctypes MuJoCo calls cost most of a second on import: every episode steps in the compiled
loop (both presets), so an episode loads them, but importing the package does not. The loop model
(`robustness`, with scipy.linalg) loads only where a gain set is checked against the Ms bound. Checked in a
fresh interpreter, where nothing else has imported them.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SERVO_MODULES = ("numba", "puma_env.episodes.native", "puma_env.episodes.servo", "puma_env.episodes.hardware",
                 "puma_env.episodes.robustness")


def _loaded_after(code: str) -> list[str]:
    script = f"import json, sys\n{code}\nprint(json.dumps([m for m in {SERVO_MODULES!r} if m in sys.modules]))"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, cwd=ROOT,
                          timeout=300, check=True)
    return json.loads(done.stdout.splitlines()[-1])


def test_importing_the_package_loads_neither_the_compiled_loop_nor_the_loop_model():
    assert _loaded_after("import puma_env") == []


def test_importing_the_package_loads_no_scipy():
    """scipy.optimize (the tuners reach it) and scipy.linalg (the observer's sampling) cost 0.3 s each; they
    load where a tuner or an observer runs."""
    script = "import sys, puma_env\nprint(sorted(m for m in sys.modules if m.split('.')[0] == 'scipy'))"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, cwd=ROOT,
                          timeout=300, check=True)
    assert done.stdout.splitlines()[-1] == "[]"


@pytest.mark.parametrize("code", [
    "import puma_env; puma_env.evaluate(puma_env.untuned_gains(), 'butterfly', True, duration=0.05)",
    "import gymnasium as gym, puma_env; env = gym.make('Puma560Track-v0', duration=0.05); env.reset(seed=0); "
    "env.step(env.action_space.sample())",
])
def test_a_paper_episode_loads_the_compiled_loop_but_not_the_loop_model(code):
    assert set(_loaded_after(code)) == set(SERVO_MODULES) - {"puma_env.episodes.robustness"}


def test_an_episode_with_an_ms_bound_loads_the_loop_model_too():
    loaded = _loaded_after("import puma_env; puma_env.evaluate(puma_env.untuned_gains(), 'circle', "
                           "preset='hardware', duration=0.05)")
    assert set(loaded) == set(SERVO_MODULES)


LAYERS = {"model": set(), "episodes": {"model"}, "envs": {"model", "episodes"},
          "reproduction": {"model", "episodes", "envs", "distributed"}, "distributed": {"model", "episodes"}}
"""Which of `puma_env`'s layers each layer may import at run time (besides `rundir`, which imports none of them;
annotations under `TYPE_CHECKING` are not imports)."""


def _puma_imports(path: Path) -> set[str]:
    import ast

    tree = ast.parse(path.read_text())
    typing_only = {id(node) for block in ast.walk(tree) if isinstance(block, ast.If)
                   and getattr(block.test, "id", None) == "TYPE_CHECKING" for node in ast.walk(block)}
    names = set()
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.add(node.module)
    return {name.split(".")[1] for name in names if name.startswith("puma_env.") and name.count(".") >= 1}


@pytest.mark.parametrize("layer", sorted(LAYERS))
def test_a_layer_imports_only_the_layers_below_it(layer):
    for path in sorted((ROOT / "puma_env" / layer).rglob("*.py")):
        upward = _puma_imports(path) - LAYERS[layer] - {layer, "rundir"}
        assert not upward, f"{path.relative_to(ROOT)} imports puma_env.{sorted(upward)}"


def test_rundir_imports_no_layer_of_puma_env():
    assert _puma_imports(ROOT / "puma_env" / "rundir.py") == set()


def test_the_benchmark_suite_imports_nothing_from_the_reproduction():
    """The suite poses its problems with the episodes' pieces and the tuners' runtime arithmetic alone, the same
    ones the reproduction uses (`episodes.feasibility`, `episodes.scenarios`, `tuners.runtime_report`)."""
    for path in sorted((ROOT / "puma_env" / "benchmark").rglob("*.py")):
        assert "reproduction" not in _puma_imports(path), f"{path.relative_to(ROOT)} imports puma_env.reproduction"


def test_a_saved_policy_imports_nothing_from_training():
    """Loading and scoring a policy needs the policy building and scoring of `envs.policies`, not the trainer."""
    import ast

    tree = ast.parse((ROOT / "puma_env" / "envs" / "saved_policy.py").read_text())
    modules = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    modules |= {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
    assert "puma_env.envs.train" not in modules
    assert not any(isinstance(node, ast.ImportFrom) and node.module == "puma_env.envs"
                   and any(alias.name == "train" for alias in node.names) for node in ast.walk(tree))
