"""The hardware preset's closed loop, step by step in plain Python, one joint at a time.

A second implementation of the digital servo, written from its description
(docs/hardware.md) and sharing no code with `puma_env.episodes.servo` or
`puma_env.episodes.hardware`: scalar arithmetic per joint, one `mj_step` per
millisecond on a voltage-driven model, the scores from their definitions.
Published numbers are typed here again, on purpose.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from puma_env import load_model
from puma_env.model.kinematics import fkine
from puma_env.model.options import ModelOptions
from reference import plant_step

COUNTS_PER_DEGREE = (173.92, 239.59, 149.18, 211.21, 199.79, 106.51)
WRIST = -0.180556
GEAR = (62.55, 107.81, 53.15, 76.04, 71.92, 76.65)
KE = (0.19, 0.19, 0.19, 0.12, 0.12, 0.12)
RESISTANCE = (1.6, 1.6, 1.6, 3.9, 3.9, 3.9)


def _measure(q, quantization):
    if not quantization:
        return [float(x) for x in q]
    c = [cpd * 180.0 / math.pi for cpd in COUNTS_PER_DEGREE]
    counts = [float(round(q[j] * c[j])) for j in range(5)]
    counts.append(float(round((q[5] + WRIST * q[4]) * c[5])))
    y = [counts[j] / c[j] for j in range(6)]
    y[5] = y[5] - WRIST * y[4]
    return y


def run(gains, reference, disturbance_torque, *, delay=False, quantization=False, derivative_filter=None,
        voltage_limit=None, current_limit=None, integral_limit=None, anti_windup=False, start_on_path=False,
        approach_steps=0, entry="joint", settle_time=0.5, feedforward=None, **model_options):
    """One episode; returns dict of itse, isex, isey, their settled parts and the joint trajectory.

    `feedforward` (nsteps, 6), V, the voltage meant for each step of the path (no approach): the controller
    adds it to its output before the limits, that of the next step when a delay holds its output back.
    """
    model = load_model(inputs="voltage", **model_options)
    data = mujoco.MjData(model)
    h = reference.timestep
    kp, ki, kd = list(gains[:6]), list(gains[6:12]), list(gains[12:])
    if start_on_path:
        data.qpos[:] = reference.q[0]
        if approach_steps == 0:
            data.qvel[:] = reference.qd[0]
    integral = [0.0] * 6
    velocity = [float(v) for v in data.qvel]
    last = _measure(data.qpos, quantization)
    pending = [0.0] * 6
    q = np.zeros((reference.nsteps, 6))
    voltages = np.zeros((approach_steps + reference.nsteps, 6))
    for k in range(approach_steps + reference.nsteps):
        path = k - approach_steps
        q_ref = reference.q[max(path, 0)]
        qd_ref = reference.qd[path] if path >= 0 else np.zeros(6)
        d = disturbance_torque[max(path, 0)]
        y = _measure(data.qpos, quantization)
        applied = [0.0] * 6
        for j in range(6):
            e = q_ref[j] - y[j]
            if derivative_filter is None:
                rate = qd_ref[j] - data.qvel[j]
            else:
                velocity[j] = (derivative_filter * velocity[j] + y[j] - last[j]) / (derivative_filter + h)
                rate = qd_ref[j] - velocity[j]
            wanted = kp[j] * e + ki[j] * integral[j] + kd[j] * rate
            if feedforward is not None:
                wanted += feedforward[min(path + 1, reference.nsteps - 1) if delay else path][j]
            out = wanted
            if voltage_limit is not None:
                out = min(max(wanted, -voltage_limit), voltage_limit)
            clamped_further = anti_windup and out != wanted and (e > 0) == (wanted > out) and e != 0
            if not clamped_further:
                integral[j] += h * e
            if integral_limit is not None:
                integral[j] = min(max(integral[j], -integral_limit), integral_limit)
            if delay:
                out, pending[j] = pending[j], out
            if current_limit is not None:
                emf = KE[j] * GEAR[j] * data.qvel[j]
                band = RESISTANCE[j] * current_limit[j]
                out = min(max(out, emf - band), emf + band)
            if entry == "armature_voltage":
                out += d[j]
            applied[j] = out
        last = y
        data.ctrl[:] = applied
        voltages[k] = applied
        data.qfrc_applied[:] = {"joint": d, "motor_shaft": np.array(GEAR) * d}.get(entry, np.zeros(6))
        plant_step.period(model, data, ModelOptions(**model_options))
        if path >= 0:
            q[path] = data.qpos
    t = reference.t[1:]
    itse_per_joint = np.sum((reference.q[1:] - q) ** 2 * (t**2)[:, None], axis=0)
    tool = fkine(q)[:, :3, 3]
    dx = reference.position[1:, 0] - tool[:, 0]
    dy = reference.position[1:, 1] - tool[:, 1]
    late = t >= settle_time
    return {
        "itse": itse_per_joint.sum(),
        "isex": float(np.sum(dx**2)),
        "isey": float(np.sum(dy**2)),
        "isex_settled": float(np.sum(dx[late] ** 2)),
        "isey_settled": float(np.sum(dy[late] ** 2)),
        "q": q,
        "voltage": voltages[approach_steps:],
    }
