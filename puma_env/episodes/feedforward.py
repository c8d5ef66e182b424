"""Inverse-dynamics feedforward: the armature voltages the nominal model says the reference needs.

The path is known when an episode is set up, so its feedforward is computed
once there, for every sample, and reaches the controller as one more input
(docs/episodes.md derives it):

1. joint torques of the reference from the nominal model: MuJoCo's inverse
   dynamics (`mj_inverse`) at q_ref, q̇_ref, q̈_ref gives
   M(q)·q̈ + c(q, q̇) + g(q) with the rotors' inertia Jm·N² (the joints'
   armature) and the viscous friction B·N²·q̇ (their damping); the Coulomb
   friction N·(b·sign(q̇) + c) of `puma_env.model.motor` is added in closed
   form, because MuJoCo models its symmetric part as a constraint that
   inverse dynamics does not resolve into the published friction law;
2. armature current, eq. (5) with the gear: I = τ/(N·Km);
3. armature voltage, eqs. (2)-(3): E = Ke·N·q̇ + R·I + L·dI/dt, with dI/dt
   the second-order central difference of I along the samples.

q̈_ref is the second-order central difference of q̇_ref (which the reference
holds to about 1e-9 relative). The model is the *nominal* one on purpose:
`payload`, `mass_scale` and `friction_scale` change the simulated plant, not
the feedforward, as on a real arm whose model is only approximately known.
The model's structure (`friction`, `coulomb`, `inductance`, `timestep`) is
the episode's own.
"""

from __future__ import annotations

from dataclasses import fields, replace

import mujoco
import numpy as np

from puma_env.model import params
from puma_env.model.load import load_model
from puma_env.model.motor import dcmotor_settings
from puma_env.model.options import ModelOptions

FEEDFORWARDS = ("inverse_dynamics",)
"""Values of the episode option `feedforward` besides None (no feedforward)."""

_SETTINGS = [dcmotor_settings(m) for m in params.MOTORS]
_SYMMETRIC_COULOMB = np.array([s.frictionloss for s in _SETTINGS])
"""N·b per joint, N·m: the part of Coulomb friction that takes the sign of the joint velocity."""
_COULOMB_OFFSET = -params.GEAR * np.array([s.coulomb_offset for s in _SETTINGS])
"""N·c per joint, N·m: the constant part of Coulomb friction (resisting the positive direction)."""
_N = params.GEAR
_R = np.array([m.R for m in params.MOTORS])
_L = np.array([m.L for m in params.MOTORS])
_KE = np.array([m.Ke for m in params.MOTORS])
_KM = np.array([m.Km for m in params.MOTORS])
MOTOR_INVERSION = np.stack([_N * _KM, _KE * _N, _R, _L, _SYMMETRIC_COULOMB, _COULOMB_OFFSET])
"""The constants of the torque model's Coulomb term and of `armature_voltage`, per joint (6, 6): N·Km (N·m/A),
Ke·N (V per rad/s), R (Ω), L (H), N·b and N·c (N·m), for laws that invert the motor sample by sample in
compiled code (`puma_env.episodes.computed_torque`) with the same operations."""


def check_feedforward(feedforward: str | None) -> str | None:
    if feedforward is not None and (not isinstance(feedforward, str) or feedforward not in FEEDFORWARDS):
        raise ValueError(f"feedforward must be None or one of {', '.join(map(repr, FEEDFORWARDS))}, "
                         f"got {feedforward!r}")
    return feedforward


def nominal_options(options: ModelOptions) -> ModelOptions:
    """The model the feedforward believes in: the episode's, without payload, mass or friction changes."""
    model_fields = {f.name: getattr(options, f.name) for f in fields(ModelOptions)}
    return replace(ModelOptions(**model_fields), payload=0.0, mass_scale=1.0, friction_scale=1.0)


def nominal_model(options: ModelOptions) -> mujoco.MjModel:
    """The nominal model without its Coulomb constraints: its inverse dynamics give the rigid body, the rotors'
    inertia (the joints' armature) and the viscous friction (their damping)."""
    return load_model(replace(nominal_options(options), coulomb=False), inputs="voltage")


def has_coulomb(options: ModelOptions) -> bool:
    """Whether the episode's model, hence the torque model, has Coulomb friction."""
    return bool(options.friction and options.coulomb)


def joint_torques(options: ModelOptions, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Joint torques (n, 6), N·m, that the nominal model needs for the motion q, q̇, q̈ (n, 6).

    Rigid body, rotor inertia and viscous friction by `mj_inverse` (on the model without its Coulomb
    constraints), plus Coulomb friction in closed form where the episode's model has it.
    """
    model = nominal_model(options)
    data = mujoco.MjData(model)
    out = np.empty((len(q), params.NJOINTS))
    for k in range(len(q)):
        data.qpos[:], data.qvel[:], data.qacc[:] = q[k], qd[k], qdd[k]
        mujoco.mj_inverse(model, data)
        out[k] = data.qfrc_inverse
    if has_coulomb(options):
        out += _SYMMETRIC_COULOMB * np.sign(qd) + _COULOMB_OFFSET
    return out


def armature_voltage(torque: np.ndarray, qd: np.ndarray, timestep: float) -> np.ndarray:
    """The paper's motor, eqs. (2)-(5), inverted: armature voltages (n, 6), V, for joint torques (n, 6) at
    joint velocities q̇ (n, 6), samples `timestep` apart (dI/dt by central differences; 0 for fewer than 3)."""
    current = torque / (_N * _KM)
    slope = (np.gradient(current, timestep, axis=0, edge_order=2) if len(current) > 2
             else np.zeros_like(current))
    return _KE * _N * qd + _R * current + _L * slope


def reference_acceleration(qd: np.ndarray, timestep: float) -> np.ndarray:
    """q̈ (n, 6), rad/s², of joint velocities (n, 6) sampled `timestep` apart: second-order central
    differences (0 for fewer than 3 samples)."""
    return np.gradient(qd, timestep, axis=0, edge_order=2) if len(qd) > 2 else np.zeros_like(qd)


def feedforward_voltage(options: ModelOptions, q: np.ndarray, qd: np.ndarray, timestep: float) -> np.ndarray:
    """Feedforward voltages (n, 6), V, along a sampled motion q, q̇ (n, 6) (q̈ by central differences)."""
    return armature_voltage(joint_torques(options, q, qd, reference_acceleration(qd, timestep)), qd, timestep)
