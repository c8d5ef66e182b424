"""What the paper's path imports: neither the digital servo's compiled loop nor the Ms-bound model.

numba (LLVM), the ctypes MuJoCo calls and scipy.signal cost most of a second and a hundred megabytes on
import; only an episode with the servo outside the model needs them. Checked in a fresh interpreter,
where nothing else has imported them.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SERVO_MODULES = ("numba", "scipy.signal", "puma_env.episodes.native", "puma_env.episodes.servo",
                 "puma_env.episodes.hardware", "puma_env.episodes.robustness")


def _loaded_after(code: str) -> list[str]:
    script = f"import json, sys\n{code}\nprint(json.dumps([m for m in {SERVO_MODULES!r} if m in sys.modules]))"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, cwd=ROOT,
                          timeout=300, check=True)
    return json.loads(done.stdout.splitlines()[-1])


@pytest.mark.parametrize("code", [
    "import puma_env",
    "import puma_env; puma_env.evaluate(puma_env.untuned_gains(), 'butterfly', True, duration=0.05)",
    "import gymnasium as gym, puma_env; env = gym.make('Puma560Track-v0', duration=0.05); env.reset(seed=0); "
    "env.step(env.action_space.sample())",
])
def test_the_paper_path_loads_neither_numba_nor_scipy_signal(code):
    assert _loaded_after(code) == []


def test_a_servo_episode_loads_the_compiled_loop_and_the_ms_bound_model():
    loaded = _loaded_after("import puma_env; puma_env.evaluate(puma_env.untuned_gains(), 'circle', "
                           "preset='hardware', duration=0.05)")
    assert set(loaded) == set(SERVO_MODULES)
