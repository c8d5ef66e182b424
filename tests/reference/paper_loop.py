"""The paper's closed loop, step by step in plain Python.

Six voltage PIDs computed in Python each 1 ms, E = kp·e + ki·∫e + kd·ė, the
raw voltage into the voltage-driven MJCF (whose motors `tests/test_motor.py`
proves equal to the paper's eqs. (2)-(5)), the disturbance as applied joint
torque, and the scores computed here from their definitions (eqs. 7, 9, 10)
with the full forward kinematics; the physics of each 1 ms sample stepped by
`reference.plant_step`. Nothing of the engine's fast path is used: no compiled
loop, no servo law, no chunking.
"""

from __future__ import annotations

import mujoco
import numpy as np

from puma_env import load_model
from puma_env.model.kinematics import fkine
from puma_env.model.options import ModelOptions
from reference import plant_step


def run(gains, reference, disturbance_torque, *, voltage_limit=None, integral_limit=None, initial_q=None,
        feedforward=None, **model_options):
    """One episode from rest at initial_q (default 0); returns dict of itse, isex, isey, per-joint itse and q.

    `feedforward` (nsteps, 6), V, is added to the PID's voltage before its clamp.
    """
    model = load_model(**model_options)
    data = mujoco.MjData(model)
    if initial_q is not None:
        data.qpos[:] = initial_q
    kp, ki, kd = gains[:6], gains[6:12], gains[12:]
    h = reference.timestep
    integral = np.zeros(6)
    q = np.zeros((reference.nsteps, 6))
    voltages = np.zeros((reference.nsteps, 6))
    for k in range(reference.nsteps):
        e = reference.q[k] - data.qpos
        e_dot = reference.qd[k] - data.qvel
        voltage = kp * e + ki * integral + kd * e_dot
        if feedforward is not None:
            voltage = voltage + feedforward[k]
        if voltage_limit is not None:
            voltage = np.clip(voltage, -voltage_limit, voltage_limit)
        integral = integral + h * e
        if integral_limit is not None:
            integral = np.clip(integral, -integral_limit, integral_limit)
        data.ctrl[:] = voltage
        voltages[k] = voltage
        data.qfrc_applied[:] = disturbance_torque[k]
        plant_step.period(model, data, ModelOptions(**model_options))
        q[k] = data.qpos
    t = reference.t[1:]
    itse_per_joint = np.sum((reference.q[1:] - q) ** 2 * (t**2)[:, None], axis=0)
    tool = fkine(q)[:, :3, 3]
    desired = reference.position[1:]
    return {
        "itse": itse_per_joint.sum(),
        "itse_per_joint": itse_per_joint,
        "isex": float(np.sum((desired[:, 0] - tool[:, 0]) ** 2)),
        "isey": float(np.sum((desired[:, 1] - tool[:, 1]) ** 2)),
        "q": q,
        "voltage": voltages,
    }
