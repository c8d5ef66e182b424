"""PUMA 560 trajectory control in MuJoCo: model, kinematics, motors and tracking episodes.

Layers, each importing only those before it: `model` (the arm) <- `episodes`
(the paper's experiment) <- `envs` (Gymnasium) and `reproduction` (tuning
runs, the report) <- `cli`. `rundir` (run directories, files written whole)
imports none of them and serves `envs` and `reproduction` alike.

Examples:
    >>> import puma_env
    >>> model = puma_env.load_model()
    >>> model.nu  # six armature voltages, V
    6
    >>> result = puma_env.evaluate(puma_env.untuned_gains(), "circle")
    >>> round(float(result.itse[0]), 2)  # the untuned gains' ITSE on the circle, rad²·s²
    7.19
"""

import gymnasium as gym

from puma_env.envs import Puma560TrackEnv
from puma_env.episodes import TABLE1_GAINS, Episode, EpisodeOptions, EpisodeResult, evaluate, gain_bounds, untuned_gains
from puma_env.model import ModelOptions, armature_current, kinematics, load_model, params

__all__ = [
    "TABLE1_GAINS",
    "Episode",
    "EpisodeOptions",
    "EpisodeResult",
    "ModelOptions",
    "Puma560TrackEnv",
    "analyze",
    "armature_current",
    "evaluate",
    "gain_bounds",
    "kinematics",
    "load_model",
    "params",
    "tune",
    "untuned_gains",
]
__version__ = "0.1.0"

if "Puma560Track-v0" not in gym.registry:
    gym.register(
        id="Puma560Track-v0",
        entry_point="puma_env.envs.track:Puma560TrackEnv",
        vector_entry_point="puma_env.envs.vector_env:Puma560TrackVectorEnv",
    )


def __getattr__(name: str) -> object:
    """`puma_env.tune` and `puma_env.analyze` on first use: the tuning layer pulls in the tuners and matplotlib,
    the analysis python-control and scipy.signal."""
    if name == "tune":
        from puma_env.reproduction.tuning import tune

        return tune
    if name == "analyze":
        from puma_env.episodes.analysis import analyze

        return analyze
    raise AttributeError(f"module 'puma_env' has no attribute {name!r}")
