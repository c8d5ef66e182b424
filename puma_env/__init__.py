"""PUMA 560 trajectory control in MuJoCo: model, kinematics, motors and tracking episodes.

>>> import puma_env
>>> model = puma_env.load_model()
>>> result = puma_env.evaluate(puma_env.untuned_gains(), "circle")
>>> result.itse
"""

import os
import sys

if "MUJOCO_GL" not in os.environ and sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
    # Headless Linux: render off-screen through EGL unless told otherwise (must precede importing mujoco).
    os.environ["MUJOCO_GL"] = "egl"

import gymnasium as gym

from puma_env import kinematics, params
from puma_env.controller import TABLE1_GAINS, gain_bounds, untuned_gains
from puma_env.engine import Episode, evaluate
from puma_env.model import load_model
from puma_env.motor import armature_current

__all__ = [
    "TABLE1_GAINS",
    "Episode",
    "armature_current",
    "evaluate",
    "gain_bounds",
    "kinematics",
    "load_model",
    "params",
    "untuned_gains",
]
__version__ = "0.1.0"

if "Puma560Track-v0" not in gym.registry:
    gym.register(
        id="Puma560Track-v0",
        entry_point="puma_env.env:Puma560TrackEnv",
        vector_entry_point="puma_env.vector_env:Puma560TrackVectorEnv",
    )
