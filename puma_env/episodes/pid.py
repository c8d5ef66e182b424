"""The paper's voltage PID as MuJoCo's on-board `dcmotor` controller, exactly.

The paper's controller per joint (e = q_ref - q, gains in volts per rad,
per rad·s and per rad/s):

    E = kp·e + ki·∫e dt + kd·(q̇_ref - q̇).

MuJoCo's `dcmotor` controller (actuator length l = N·q) commands the torque

    τ = kp'·(u_pos - l) + kd'·(u_vel - l̇) + ki'·x_I + u_ff,   ẋ_I = u_pos - l,

and drives the voltage v = (R'/K')·τ + K'·l̇ (K' and R' as in
`puma_env.model.motor`). With setpoints u_pos = N·q_ref, u_vel = N·q̇_ref,
feedforward u_ff = -K'²·N·q̇_ref/R' and gains

    kp' = kp·K'/(R'·N),  ki' = ki·K'/(R'·N),  kd' = (kd + K'·N)·K'/(R'·N),

the drive voltage is v = E term by term: the extra K'·N in kd' cancels the
driver's back-EMF compensation K'·l̇, and u_ff cancels what that extra term
does to the velocity setpoint. The setpoints and the feedforward depend only
on the reference, so one control sequence serves every candidate gain set.
In discrete time MuJoCo applies E_k = kp·e_k + ki·S_k + kd·ė_k with
S_{k+1} = S_k + h·e_k (the integral of past errors), which is what
`tests/reference/paper_loop.py` does in plain Python.

Optional limits (off by default; the paper has none): `voltage_limit` clamps E
to ±V (the controller's Vmax), `integral_limit` clamps ∫e dt to ±I rad·s
(anti-windup; MuJoCo's Imax on x_I = N·∫e dt).
"""

from __future__ import annotations

import mujoco
import numpy as np

from puma_env.model import params
from puma_env.model.checks import real_array
from puma_env.model.motor import dcmotor_settings

NGAINS = 3 * params.NJOINTS
GAIN_NAMES = tuple(f"{kind}{j + 1}" for kind in ("kp", "ki", "kd") for j in range(params.NJOINTS))
"""The paper's gain order: [kp1..kp6, ki1..ki6, kd1..kd6]."""

_SETTINGS = [dcmotor_settings(m) for m in params.MOTORS]
_K = np.array([s.motorconst for s in _SETTINGS])
_R = np.array([s.resistance for s in _SETTINGS])
_N = params.GEAR
_VOLT_TO_TORQUE = _K / (_R * _N)
"""Per joint, K'/(R'·N): a voltage-space gain times this is MuJoCo's torque-space gain."""

SETPOINTS_PER_MOTOR = 3


def check_gains(gains: np.ndarray) -> np.ndarray:
    """Validate gains; return them as an (n, 18) float array.

    Raises:
        TypeError: values that are not real numbers (strings, None, complex, bools).
        ValueError: wrong shape, NaN, inf, or a gain that is not positive.
    """
    g = real_array("gains", gains)
    if g.ndim not in (1, 2) or g.shape[-1] != NGAINS:
        raise ValueError(f"gains must have shape (18,) or (n, 18) in the order "
                         f"[kp1..kp6, ki1..ki6, kd1..kd6], got {g.shape}")
    g = np.atleast_2d(g)
    if g.shape[0] == 0:
        raise ValueError("gains must hold at least one gain set, got shape (0, 18)")
    for mask, what in ((~np.isfinite(g), "finite"), (np.isfinite(g) & (g <= 0), "positive")):
        if np.any(mask):
            row, col = (int(i) for i in np.argwhere(mask)[0])
            raise ValueError(f"gains must be {what}: gain set {row} has {GAIN_NAMES[col]} = {g[row, col]}")
    return g


def controller_settings(
    gains: np.ndarray, voltage_limit: float | None = None, integral_limit: float | None = None
) -> np.ndarray:
    """MuJoCo `controller` values (kp', ki', kd', slewmax, Imax, Vmax) per joint: (n, 6, 6)."""
    g = check_gains(gains)
    for name, value in (("voltage_limit", voltage_limit), ("integral_limit", integral_limit)):
        if value is not None and not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive number or None, got {value!r}")
    kp, ki, kd = g[:, :6], g[:, 6:12], g[:, 12:]
    out = np.zeros((g.shape[0], params.NJOINTS, 6))
    out[..., 0] = kp * _VOLT_TO_TORQUE
    out[..., 1] = ki * _VOLT_TO_TORQUE
    out[..., 2] = (kd + _K * _N) * _VOLT_TO_TORQUE
    out[..., 4] = 0.0 if integral_limit is None else _N * integral_limit
    out[..., 5] = 0.0 if voltage_limit is None else voltage_limit
    return out


def setpoint_controls(q_ref: np.ndarray, qd_ref: np.ndarray, voltage: np.ndarray | None = None) -> np.ndarray:
    """Controls (..., 18) of the PID motors: per motor (u_pos, u_vel, u_ff) for references (..., 6).

    `voltage` (..., 6), V, is added to the PID's output E (a feedforward): u_ff gains K'/R'·voltage, which
    the driver turns back into that voltage (v = (R'/K')·τ + K'·l̇), before the Vmax clamp.
    """
    ctrl = np.empty((*np.shape(q_ref)[:-1], params.NJOINTS, SETPOINTS_PER_MOTOR))
    ctrl[..., 0] = _N * q_ref
    ctrl[..., 1] = _N * qd_ref
    ctrl[..., 2] = -(_K**2) * _N * qd_ref / _R
    if voltage is not None:
        ctrl[..., 2] += _K / _R * voltage
    return ctrl.reshape(*ctrl.shape[:-2], params.NJOINTS * SETPOINTS_PER_MOTOR)


def set_model_gains(model: mujoco.MjModel, settings: np.ndarray) -> None:
    """Write `controller` values (6, 6) into a compiled PID model, in place.

    Where MuJoCo keeps them: gainprm[4:7] = kp', ki', kd', gainprm[7] = Vmax,
    dynprm[7] = slewmax, dynprm[8] = Imax (checked against the compiler by
    tests/test_engine.py). Rewriting a compiled model this way is what lets one
    compiled model per candidate serve a whole tuning run.
    """
    model.actuator_gainprm[: params.NJOINTS, 4:7] = settings[:, :3]
    model.actuator_gainprm[: params.NJOINTS, 7] = settings[:, 5]
    model.actuator_dynprm[: params.NJOINTS, 7] = settings[:, 3]
    model.actuator_dynprm[: params.NJOINTS, 8] = settings[:, 4]
