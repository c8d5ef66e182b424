"""The options of the compiled arm, written once: `build_mjcf`, `load_model` and `EpisodeOptions` share them.

How the motors are driven (`inputs`, and the on-board `controller` a PID input
needs) is not among them: the two go together, and each runner of an episode
chooses them for itself (the engine runs the PID on board, the step-wise batch
whatever its action mode needs), so they are arguments of `build_mjcf` and
`load_model` beside these options.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from puma_env.model import params
from puma_env.model.checks import check_flag, check_real


@dataclass(frozen=True, kw_only=True)
class ModelOptions:
    """The physical options of the PUMA 560 model (SI units); the defaults are `assets/puma560.xml`.

    Attributes:
        friction: joint friction on (viscous B·N² as joint damping, and Coulomb
            friction when `coulomb` is also true) or all friction off.
        coulomb: Coulomb friction on; ignored when `friction` is false.
        payload: point mass at the tool site, kg (the PUMA's rated payload is 2.5).
        timestep: physics timestep, s (the paper samples at 1 ms).
        inductance: armature inductance on (the current is a state) or off
            (the current is algebraic, I = (E - Ke·N·Ω)/R).
        mass_scale: factor on every link's mass and inertia (rotors and payload
            unchanged), for robustness studies.
        friction_scale: factor on every friction term (viscous, Coulomb and its
            asymmetric offset), for robustness studies.
    """

    friction: bool = True
    coulomb: bool = True
    payload: float = 0.0
    timestep: float = params.TIMESTEP
    inductance: bool = True
    mass_scale: float = 1.0
    friction_scale: float = 1.0

    def __post_init__(self) -> None:
        for name in ("friction", "coulomb", "inductance"):
            check_flag(name, getattr(self, name))
        check_real("timestep", self.timestep, "a positive number of seconds")
        check_real("payload", self.payload, "a non-negative mass in kg")
        for name in ("mass_scale", "friction_scale"):
            check_real(name, getattr(self, name), "a positive factor")
        if not (np.isfinite(self.timestep) and self.timestep > 0):
            raise ValueError(f"timestep must be a positive number of seconds, got {self.timestep!r}")
        if not (np.isfinite(self.payload) and self.payload >= 0):
            raise ValueError(f"payload must be a non-negative mass in kg, got {self.payload!r}")
        for name in ("mass_scale", "friction_scale"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive factor, got {value!r}")
