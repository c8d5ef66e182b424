"""PUMA 560 trajectory control in MuJoCo: model, kinematics and motors.

>>> import puma_env
>>> model = puma_env.load_model()
>>> T = puma_env.kinematics.fkine(puma_env.params.NAMED_POSES["qn"])
"""

from puma_env import kinematics, params
from puma_env.model import load_model
from puma_env.motor import armature_current

__all__ = ["armature_current", "kinematics", "load_model", "params"]
__version__ = "0.1.0"
