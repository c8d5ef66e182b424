"""Load the compiled PUMA 560 model."""

from __future__ import annotations

from pathlib import Path

import mujoco

from puma_env import params
from puma_env.mjcf import build_mjcf

ASSET_PATH = Path(__file__).resolve().parent.parent / "assets" / "puma560.xml"
"""`assets/puma560.xml` of a source checkout: `build_mjcf()` with its defaults."""

JOINT_NAMES = tuple(f"joint{j + 1}" for j in range(params.NJOINTS))
ACTUATOR_NAMES = tuple(f"motor{j + 1}" for j in range(params.NJOINTS))
TOOL_SITE = "tool"


def load_model(
    *,
    friction: bool = True,
    coulomb: bool = True,
    payload: float = 0.0,
    timestep: float = params.TIMESTEP,
    inductance: bool = True,
) -> mujoco.MjModel:
    """The compiled MJCF of `assets/puma560.xml`, with options applied.

    With the default options this is exactly the model in the asset file (a
    test keeps them identical); the MJCF is generated from `puma_env.params`
    rather than read from disk so that installed copies need no data files.

    Args:
        friction: joint friction (viscous, and Coulomb with `coulomb`) on or off.
        coulomb: Coulomb friction on; ignored when `friction` is false.
        payload: point mass at the tool site, kg.
        timestep: physics timestep, s (the paper samples at 1 ms).
        inductance: armature inductance on (current is a state) or off.
    """
    return mujoco.MjModel.from_xml_string(
        build_mjcf(friction=friction, coulomb=coulomb, payload=payload, timestep=timestep, inductance=inductance)
    )
