import os
import sys
from pathlib import Path

# Off-screen rendering on a headless Linux machine, chosen before any test module imports mujoco
# (puma_env does the same on import, but some tests import mujoco first).
if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
    os.environ.setdefault("MUJOCO_GL", "egl")

sys.path.insert(0, str(Path(__file__).resolve().parent))
