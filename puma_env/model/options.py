"""The options of the compiled arm, written once: `build_mjcf`, `load_model` and `EpisodeOptions` share them.

How the motors are driven (`inputs`, and the on-board `controller` a PID input
needs) is not among them: the two go together, so they are arguments of
`build_mjcf` and `load_model` beside these options. The episodes always drive
the armature voltages (`inputs="voltage"`), their controller a sampled law
outside the model (`puma_env.episodes.servo`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from puma_env.model import params
from puma_env.model.checks import check_flag, check_real

RUNGE_KUTTA = "RK4-forward"
"""The classic Runge-Kutta method on MuJoCo's forward dynamics, stepped by the project's compiled loops
(`puma_env.episodes.native.rk4_step`); the model itself is compiled with MuJoCo's Euler for plain `mj_step`."""
INTEGRATORS = ("Euler", "implicitfast", "RK4", RUNGE_KUTTA)
"""How each physics step is integrated (`ModelOptions.integrator`): MuJoCo's own integrators, stepped by
`mj_step`, or `RUNGE_KUTTA`."""
MAX_SUBSTEPS = 64
"""The most physics steps per sampling period (`ModelOptions.substeps`)."""
DEFAULT_SUBSTEPS = 1
DEFAULT_INTEGRATOR = RUNGE_KUTTA
DEFAULT_ACTEARLY = False
"""The plant's default stepping: one `RUNGE_KUTTA` step per 1 ms sample, within 0.01% of the converged
stability boundary on every joint (the convergence study of docs/explanation/model.md,
`python benchmarks/plant_convergence.py`)."""
LEGACY_STEPPING = {"substeps": 1, "integrator": "Euler", "actearly": True}
"""The stepping of releases before the converged plant (one MuJoCo Euler step per sample, the dcmotor's
actearly): the options that reproduce their figures."""


@dataclass(frozen=True, kw_only=True)
class ModelOptions:
    """The physical options of the PUMA 560 model (SI units); the defaults are `assets/puma560.xml`.

    Attributes:
        friction: joint friction on (viscous B·N² as joint damping, and Coulomb
            friction when `coulomb` is also true) or all friction off.
        coulomb: Coulomb friction on; ignored when `friction` is false.
        payload: point mass at the tool site, kg (the PUMA's rated payload is 2.5).
        timestep: the sampling period, s (the paper samples at 1 ms): the controller computes a voltage from
            the state at each sample and holds it until the next, and the episode is scored at the samples.
        substeps: physics steps per sampling period; the model's own timestep is timestep / substeps, so that
            the continuous motor and arm are integrated accurately over each held voltage.
        integrator: how each physics step is integrated, one of `INTEGRATORS`: MuJoCo's Euler, implicitfast or
            RK4 (`mj_step`), or "RK4-forward", the classic Runge-Kutta method on MuJoCo's forward dynamics,
            the default (MuJoCo's own RK4 advances the dcmotor's current with a first-order error; see
            docs/explanation/model.md).
        actearly: each physics step's motor torque from the current after that step's update (MuJoCo's
            `actuator_actearly`, the `dcmotor` default) or from the current at its start, the continuous
            model's (required by "RK4-forward").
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
    substeps: int = DEFAULT_SUBSTEPS
    integrator: str = DEFAULT_INTEGRATOR
    actearly: bool = DEFAULT_ACTEARLY
    inductance: bool = True
    mass_scale: float = 1.0
    friction_scale: float = 1.0

    def __post_init__(self) -> None:
        for name in ("friction", "coulomb", "inductance", "actearly"):
            check_flag(name, getattr(self, name))
        check_real("timestep", self.timestep, "a positive number of seconds")
        check_real("payload", self.payload, "a non-negative mass in kg")
        for name in ("mass_scale", "friction_scale"):
            check_real(name, getattr(self, name), "a positive factor")
        if not (np.isfinite(self.timestep) and self.timestep > 0):
            raise ValueError(f"timestep must be a positive number of seconds, got {self.timestep!r}")
        if not (np.isfinite(self.payload) and self.payload >= 0):
            raise ValueError(f"payload must be a non-negative mass in kg, got {self.payload!r}")
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, int | np.integer) or not (
                1 <= self.substeps <= MAX_SUBSTEPS):
            raise ValueError(f"substeps must be a whole number of physics steps per sample, 1 to {MAX_SUBSTEPS}, "
                             f"got {self.substeps!r}")
        if not isinstance(self.integrator, str) or self.integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {', '.join(INTEGRATORS)}, got {self.integrator!r}")
        if self.integrator == RUNGE_KUTTA and self.actearly:
            raise ValueError(f"integrator {RUNGE_KUTTA!r} takes each stage's motor torque from that stage's current: "
                             f"actearly must be False")
        for name in ("mass_scale", "friction_scale"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive factor, got {value!r}")

    @property
    def physics_timestep(self) -> float:
        """The model's own timestep, s: the sampling period over the physics steps per sample."""
        return self.timestep / self.substeps

    @property
    def mujoco_integrator(self) -> str:
        """The integrator the model is compiled with: `integrator`, or Euler for `RUNGE_KUTTA` (whose steps do
        not call MuJoCo's integrator)."""
        return "Euler" if self.integrator == RUNGE_KUTTA else self.integrator
