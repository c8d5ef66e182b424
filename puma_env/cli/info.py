"""`puma560 info`: load the model and print the figures a user checks first."""

from __future__ import annotations

import argparse

import mujoco
import numpy as np

from puma_env.cli.options import Command, Groups
from puma_env.model import kinematics, params
from puma_env.model.load import load_model
from puma_env.model.options import ModelOptions


def add(command: Command, groups: Groups) -> None:
    """The `info` command."""
    command("info", run, "load the model and print its key figures")


def run(_: argparse.Namespace) -> None:
    """Load the model and print the figures a user checks first."""
    options = ModelOptions()
    model = load_model(options)
    data = mujoco.MjData(model)
    steps = f"{options.substeps} {options.integrator} step{'s' if options.substeps > 1 else ''}"
    print(f"PUMA 560, MuJoCo {mujoco.__version__}: nq={model.nq} nu={model.nu} na={model.na}, "
          f"sampled every {options.timestep * 1e3:g} ms, {steps} per sample")
    print(f"total mass {model.body_subtreemass[0]:.3f} kg (links 2-6 as published)")
    print("joint  limits (deg)        armature (kg m2)  damping (N m s)  gear")
    for j in range(params.NJOINTS):
        lo, hi = np.rad2deg(model.jnt_range[j])
        print(f"{j + 1:>5}  {lo:7.1f} .. {hi:6.1f}   {model.dof_armature[j]:14.4f}  "
              f"{model.dof_damping[j]:15.4f}  {model.actuator_gear[j, 0]:6.2f}")
    print("motor  R (ohm)  L/R (ms)  stall torque (N m/V)  no-load speed (rad/s/V)")
    for j, m in enumerate(params.MOTORS):
        print(f"{j + 1:>5}  {m.R:7.2f}  {m.L / m.R * 1e3:8.2f}  {m.N * m.Km / m.R:20.3f}  {1 / (m.Ke * m.N):23.4f}")
    for name, q in params.NAMED_POSES.items():
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        tool = kinematics.fkine(q)[:3, 3]
        print(f"{name}: tool at {np.array2string(tool, precision=4)} m, gravity torque "
              f"{np.array2string(data.qfrc_bias, precision=2)} N m")
