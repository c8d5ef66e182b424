"""The PUMA's six joint loops closed together, built with python-control from the DH equations of motion.

Independent of `puma_env.episodes.robustness`: the arm linearized at rest at qn from `dh_dynamics` (M(qn) and
gravity's stiffness by central differences of its bias torques), the paper's motors as a continuous state
space, python-control's zero-order hold, and the servo law per joint as transfer functions on the measured angle
and (for the paper's law) the true velocity. The input sensitivity (I + K·P)⁻¹ is python-control's `feedback`
of the identity on K·P; each joint's loop at a time is L_j = 1/S_jj - 1.
"""

from __future__ import annotations

import control
import numpy as np

from puma_env.model import params
from reference import dh_dynamics

H = params.TIMESTEP
N = params.NJOINTS


def plant(pose: np.ndarray | None = None) -> control.StateSpace:
    """The sampled arm: 6 voltages in; the joint angles, then the joint velocities out (12)."""
    q0 = np.array(params.NAMED_POSES["qn"] if pose is None else pose, dtype=float)
    inertia = dh_dynamics.inertia_matrix(q0)
    step = 1e-6
    stiffness = np.array([(dh_dynamics.bias(q0 + step * e, np.zeros(N)) - dh_dynamics.bias(q0 - step * e, np.zeros(N)))
                          / (2 * step) for e in np.eye(N)]).T
    inv = np.linalg.inv(inertia)
    torque = np.array([m.N * m.Km for m in params.MOTORS])
    a = np.block([
        [np.zeros((N, N)), np.eye(N), np.zeros((N, N))],
        [-inv @ stiffness, -inv @ np.diag(params.VISCOUS), inv @ np.diag(torque)],
        [np.zeros((N, N)), -np.diag([m.Ke * m.N / m.L for m in params.MOTORS]),
         -np.diag([m.R / m.L for m in params.MOTORS])]])
    b = np.vstack([np.zeros((2 * N, N)), np.diag([1 / m.L for m in params.MOTORS])])
    c = np.hstack([np.eye(2 * N), np.zeros((2 * N, N))])
    return control.sample_system(control.ss(a, b, c, 0), H, "zoh")


def laws(gains: np.ndarray, delay: bool, derivative_filter: float | None) -> list[tuple[object, object]]:
    """Per joint, the law's transfer functions (on the measured angle, on the true velocity) to the voltage."""
    z = control.TransferFunction.z
    lag = 1 / z if delay else 1
    out = []
    for j in range(N):
        kp, ki, kd = gains[j], gains[N + j], gains[2 * N + j]
        if derivative_filter is None:
            out.append((lag * (kp + ki * H / (z - 1)), lag * kd + 0 * z))
        else:
            filtered = (z - 1) / ((derivative_filter + H) * z - derivative_filter)
            out.append((lag * (kp + ki * H / (z - 1) + kd * filtered), 0 * z))
    return out


def controller(gains: np.ndarray, delay: bool, derivative_filter: float | None) -> control.StateSpace:
    """K: the 12 measurements (angles, velocities) to the 6 voltages, one law per joint: the laws on the angles
    after a selection of the first six, plus those on the velocities after a selection of the last six."""
    per_joint = laws(gains, delay, derivative_filter)
    angles = control.ss([], [], [], np.hstack([np.eye(N), np.zeros((N, N))]), H)
    speeds = control.ss([], [], [], np.hstack([np.zeros((N, N)), np.eye(N)]), H)
    on_angle = control.append(*[control.ss(law[0]) for law in per_joint])
    on_speed = control.append(*[control.ss(law[1]) for law in per_joint])
    return control.parallel(control.series(angles, on_angle), control.series(speeds, on_speed))


def input_sensitivity(gains: np.ndarray, delay: bool, derivative_filter: float | None,
                      pose: np.ndarray | None = None) -> control.StateSpace:
    """(I + K·P)⁻¹, 6x6: from a voltage added at the motors' inputs to the voltages they receive."""
    loop = control.series(plant(pose), controller(gains, delay, derivative_filter))
    identity = control.ss([], [], [], np.eye(N), H)
    return control.feedback(identity, loop)


def responses(gains: np.ndarray, delay: bool, derivative_filter: float | None,
              omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """On the sweep ω: S_jj (6, F) of each joint's loop with the others closed, and each law's part on the
    measured angle (6, F), from the frequency responses of P and the laws."""
    z = np.exp(1j * omega * H)
    p = plant()(z)                                                   # (12, 6, F)
    per_joint = laws(gains, delay, derivative_filter)
    on_angle = np.array([law[0](z) for law in per_joint])            # (6, F)
    on_speed = np.array([law[1](z) for law in per_joint])
    ratio = on_angle[:, None, :] * p[:N] + on_speed[:, None, :] * p[N:]
    s = np.diagonal(np.linalg.inv(np.eye(N) + np.moveaxis(ratio, -1, 0)), axis1=1, axis2=2).T
    return s, on_angle
