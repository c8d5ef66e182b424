"""The paper's DC motor, eqs. (2)-(5), expressed as MuJoCo 4 `dcmotor` settings.

The paper's motor (per joint, Ω the joint velocity, I the armature current):

    L·dI/dt = E_a - Ke·N·Ω - R·I,        joint torque = N·Km·I.

MuJoCo's `dcmotor` with gear N, resistance R', motor constant K', inductance
L' and terminal voltage v integrates

    L'·dI'/dt = v - K'·N·Ω - R'·I',      joint torque = N·K'·I'.

It has one constant K' for torque and back-EMF (the geometric mean when two
are given), so Ke != Km cannot be entered as such. Write I' = s·I and keep
v = E_a, so that the control input is the paper's armature voltage in volts.
Matching the two equations term by term gives

    s = Km/Ke,   K' = Ke,   R' = R·Ke/Km,   L' = L·Ke/Km,

and the electrical time constant L'/R' = L/R is unchanged. The joint torque,
the back-EMF and the current's dynamics are then the paper's exactly; only
MuJoCo's current state is the paper's current times Km/Ke, which
`armature_current` undoes.

Coulomb friction. The published pair (Tc+, Tc-) resists positive motion with
Tc+ and negative motion with |Tc-|. With b = (Tc+ - Tc-)/2 and
c = (Tc+ + Tc-)/2 this is b·sign(Ω) + c: a symmetric part, which MuJoCo's
`frictionloss` models (N·b at the joint), plus a constant c that always
opposes the positive direction. The constant is given to the motor as a
`cogging` torque with zero poles (amplitude -c, phase π/2, so its
sin(0·θ + π/2) is exactly 1). At rest the frictionloss constraint holds the
joint while the applied torque lies in [N·Tc-, N·Tc+], which is the published
breakaway band on both sides.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from puma_env.model import params


@dataclass(frozen=True)
class DCMotorSettings:
    """The `dcmotor` attributes that reproduce one published motor."""

    gear: float
    resistance: float
    motorconst: float
    inductance: float
    frictionloss: float
    """Symmetric Coulomb friction at the joint, N·b, N·m."""
    coulomb_offset: float
    """Constant motor-side torque -c, N·m (the asymmetric part of Coulomb friction)."""


def dcmotor_settings(motor: params.Motor) -> DCMotorSettings:
    """Map a published motor onto exactly equivalent `dcmotor` attributes."""
    scale = motor.Ke / motor.Km
    return DCMotorSettings(
        gear=motor.N,
        resistance=motor.R * scale,
        motorconst=motor.Ke,
        inductance=motor.L * scale,
        frictionloss=motor.N * (motor.Tc_pos - motor.Tc_neg) / 2,
        coulomb_offset=-(motor.Tc_pos + motor.Tc_neg) / 2,
    )


CURRENT_SCALE = np.array([m.Km / m.Ke for m in params.MOTORS])
"""MuJoCo's current state divided by the paper's armature current, per joint."""


def armature_current(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """The paper's armature currents I (A) of motors 1..6 from a simulation state.

    Requires the model's inductance (the current is then an activation state,
    the last of each motor's activations, after the PID's integrator if any).
    """
    return data.act[_current_addresses(model)] / CURRENT_SCALE


def armature_currents(model: mujoco.MjModel, states: np.ndarray) -> np.ndarray:
    """The paper's armature currents I (..., 6), A, from full physics states (..., nstate) of `model`
    (`mujoco.mjtState.mjSTATE_FULLPHYSICS`: time, qpos, qvel, act), as `armature_current` reads one MjData."""
    return np.asarray(states)[..., 1 + model.nq + model.nv + _current_addresses(model)] / CURRENT_SCALE


def has_current_state(model: mujoco.MjModel) -> bool:
    """Whether the model's motors keep their current as a state (built with inductance)."""
    ids = [model.actuator(f"motor{j + 1}").id for j in range(params.NJOINTS)]
    return bool(np.all(model.actuator_dynprm[ids, 0] > 0))


def _current_addresses(model: mujoco.MjModel) -> np.ndarray:
    """Where motors 1..6 keep their current among the activations (the last of each motor's)."""
    if not has_current_state(model):
        raise ValueError("the model has no current state: it was built without inductance")
    ids = [model.actuator(f"motor{j + 1}").id for j in range(params.NJOINTS)]
    return model.actuator_actadr[ids] + model.actuator_actnum[ids] - 1
