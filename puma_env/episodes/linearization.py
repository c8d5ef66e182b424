"""The simulated arm's own sampled plant: the compiled stepping, linearized over one sampling period.

The loop model of `puma_env.episodes.robustness` is built from the equations:
the arm's inertia and gravity at qn, the paper's motors, a zero-order hold.
This module takes the same plant from the simulator itself, to check the
model against it (`puma560 analyze`'s `model_mismatch`, and the tests):
the episodes' voltage-input model (its integrator, substeps and `actearly`)
at rest at qn, the holding voltages keeping it there against gravity, one
sampling period of the compiled loop's stepping (`puma_env.episodes.native`:
the very code the episodes run) differentiated centrally in each state and
voltage, x⁺ = A·x + B·E with x = (q, q̇, motor currents). It is what
`mujoco.mjd_transitionFD` does for one `mj_step`, over the whole held period
and through the stepping the episodes use, which MuJoCo's function cannot
follow (it steps `mj_step`, not "RK4-forward").

Coulomb friction has no derivative at rest (its constraint sticks), so the
plant is linearized without it; the loop model leaves it out as well.
"""

from __future__ import annotations

from dataclasses import fields, replace
from functools import cache

import mujoco
import numpy as np

from puma_env.episodes.native import Stepping, address, step_arm
from puma_env.episodes.robustness import SampledPlant
from puma_env.episodes.setup import CONTROL_SPEC, STATE_SPEC
from puma_env.model import params
from puma_env.model.load import load_model
from puma_env.model.motor import CURRENT_SCALE
from puma_env.model.options import ModelOptions

LINEARIZATION_STEP = 1e-6
"""The central differences' step, in state and control units (rad, rad/s, the model's current, V)."""


def plant_options(options: ModelOptions) -> ModelOptions:
    """The options the plant is linearized with: the model options of `options` (an `EpisodeOptions` is one),
    without Coulomb friction."""
    return replace(ModelOptions(**{f.name: getattr(options, f.name) for f in fields(ModelOptions)}), coulomb=False)


def simulated_plant(options: ModelOptions | None = None) -> SampledPlant:
    """The simulated arm of `options` (default `ModelOptions()`; an `EpisodeOptions` is one) at rest at qn over
    one sampling period, linearized (see the module docstring). Cached per model options."""
    return _linearized(plant_options(options or ModelOptions()))


@cache
def _linearized(o: ModelOptions) -> SampledPlant:
    model = load_model(o, inputs="voltage")
    data = mujoco.MjData(model)
    data.qpos[:] = params.NAMED_POSES["qn"]
    mujoco.mj_inverse(model, data)
    current = data.qfrc_inverse / np.array([m.N * m.Km for m in params.MOTORS])
    hold = current * np.array([m.R for m in params.MOTORS])
    if o.inductance:
        data.act[:] = current * CURRENT_SCALE
    state = np.empty(mujoco.mj_stateSize(model, STATE_SPEC))
    mujoco.mj_getState(model, data, state, STATE_SPEC)
    stepping = Stepping(model, data, o.timestep, o.integrator).compiled()
    warmstart = np.zeros(model.nv)
    controls = np.zeros(mujoco.mj_stateSize(model, CONTROL_SPEC))
    # The linearized state: qpos, qvel, act (the full physics state less its time).
    physical = slice(1, 1 + model.nq + model.nv + model.na)

    def period(x: np.ndarray, voltage: np.ndarray) -> np.ndarray:
        full = state.copy()
        full[physical] = x
        controls[: model.nu] = voltage
        step_arm(address(model), address(data), full, warmstart, controls, stepping)
        return full[physical]

    x0, step = state[physical], LINEARIZATION_STEP
    a = np.array([(period(x0 + step * e, hold) - period(x0 - step * e, hold)) / (2 * step)
                  for e in np.eye(len(x0))]).T
    b = np.array([(period(x0, hold + step * e) - period(x0, hold - step * e)) / (2 * step)
                  for e in np.eye(model.nu)]).T
    return SampledPlant(a, b, o.timestep)
