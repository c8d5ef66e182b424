"""Load the compiled PUMA 560 model."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from puma_env.model import params
from puma_env.model.mjcf import build_mjcf
from puma_env.model.options import ModelOptions

ASSET_PATH = Path(__file__).resolve().parents[2] / "assets" / "puma560.xml"
"""`assets/puma560.xml` of a source checkout: `build_mjcf()` with its defaults."""

JOINT_NAMES = tuple(f"joint{j + 1}" for j in range(params.NJOINTS))
ACTUATOR_NAMES = tuple(f"motor{j + 1}" for j in range(params.NJOINTS))
TOOL_SITE = "tool"


def load_model(
    options: ModelOptions | None = None,
    *,
    inputs: str = "voltage",
    controller: np.ndarray | None = None,
    payload_body: bool = False,
    **overrides: bool | float,
) -> mujoco.MjModel:
    """The compiled MJCF of `assets/puma560.xml`, with options applied.

    With the default options this is exactly the model in the asset file (a
    test keeps them identical); the MJCF is generated from `puma_env.model.params`
    rather than read from disk so that installed copies need no data files.

    Args:
        options: the model's options (`puma_env.model.options.ModelOptions`:
            friction, coulomb, payload, timestep, substeps, integrator, actearly, inductance, mass_scale,
            friction_scale); default the asset file's.
        inputs: "voltage" (each motor's control is its armature voltage, V),
            "pid" (the paper's voltage PID on board; controls are per motor the
            setpoints of `puma_env.episodes.pid.setpoint_controls`) or "pid+voltage"
            (the PID plus a voltage added to its output).
        controller: with a PID input, the on-board controller's values per
            joint, (6, 6) (`puma_env.episodes.pid.controller_settings` maps the
            paper's voltage gains onto them); required with a PID, refused without.
        payload_body: the payload's body even at 0 kg (`build_mjcf`).
        overrides: fields of `ModelOptions` replacing those of `options`.

    Examples:
        >>> from puma_env import load_model
        >>> model = load_model(friction=False, payload=2.5)  # or load_model(ModelOptions(...))
        >>> model.nu  # six armature voltages, V
        6
    """
    o = ModelOptions() if options is None else options
    model = mujoco.MjModel.from_xml_string(build_mjcf(o, inputs=inputs, controller=controller,
                                                      payload_body=payload_body, **overrides))
    # MJCF's dcmotor has no actearly attribute (the compiler sets it): the option is applied to the compiled model.
    model.actuator_actearly[:] = overrides.get("actearly", o.actearly)
    return model
