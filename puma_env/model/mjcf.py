"""Generate the PUMA 560 MJCF from the published numbers.

`assets/puma560.xml` is `build_mjcf()` written to disk by
`scripts/generate_mjcf.py`; a test keeps the two identical, so the parameters
module stays the single source of truth.

Bodies sit in the DH frames: body i's frame is DH frame i at q = 0, and its
hinge turns it about z_{i-1}, the axis of frame i-1. Inertials are therefore
entered exactly as published (see `puma_env.model.realization` for links 1 and 3).
Visual geoms are in their own class with no collisions and no mass
(`inertiafromgeom="false"`), so they never change the dynamics.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import replace

import numpy as np

from puma_env.model import params, realization
from puma_env.model.motor import dcmotor_settings
from puma_env.model.options import ModelOptions

PAYLOAD_BODY = "payload"

DCMOTOR_INPUT = {"voltage": "voltage", "pid": "pos vel ff", "pid+voltage": "pos vel ff voltage"}
"""Actuator input signatures: raw armature voltage; the on-board PID with its
setpoints (pos, vel, ff); both, the voltage added after the PID."""
INPUTS = tuple(DCMOTOR_INPUT)

FRICTION_SOLIMP = "0.9999 0.9999 0.001"
"""Impedance of the Coulomb-friction constraints. MuJoCo's default (0.9) lets a
joint held by friction creep at about 1% of the applied torque's effect; 0.9999
brings the creep below 1e-5 rad/s at 90% of the breakaway torque while
leaving sliding friction unchanged (see tests/test_model.py)."""


def _fmt(*values: float) -> str:
    """Shortest round-trip text of floats, with exact zeros for |x| < 1e-15.

    cos(±π/2) evaluates to 6e-17 rather than 0; writing 0 keeps the file
    readable and moves nothing by more than round-off.
    """
    return " ".join(repr(float(0.0 if abs(v) < 1e-15 else v)) for v in values)


def _dh_placement(row: params.DHRow) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Body pose in its parent (DH frame i-1) at q = 0, and the hinge in the body.

    Returns (pos, quat, joint_pos, joint_axis): T = Tz(d) Tx(a) Rx(alpha) gives
    pos = (a, 0, d), quat = rotation alpha about x; the parent's z axis seen
    from the child is the line through -Rᵀ·pos along Rᵀ·e_z.
    """
    ca, sa = np.cos(row.alpha), np.sin(row.alpha)
    pos = np.array([row.a, 0.0, row.d])
    quat = np.array([np.cos(row.alpha / 2), np.sin(row.alpha / 2), 0.0, 0.0])
    rot_t = np.array([[1.0, 0.0, 0.0], [0.0, ca, sa], [0.0, -sa, ca]])
    return pos, quat, -rot_t @ pos, rot_t @ np.array([0.0, 0.0, 1.0])


CAMERA_POS = np.array([1.45, -0.95, 1.05])
CAMERA_TARGET = np.array([0.3, 0.12, 0.42])
"""The `workspace` camera looks from the front right at the region the paper's
circle and butterfly trajectories (x = 0.2..0.5 m, y = 0.05..0.35 m) sweep."""


def _look_at(pos: np.ndarray, target: np.ndarray) -> np.ndarray:
    """MJCF `xyaxes` of a camera at pos looking at target with z up."""
    forward = (target - pos) / np.linalg.norm(target - pos)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    return np.round(np.concatenate([right, np.cross(right, forward)]), 6)


def _sub(parent: ET.Element, tag: str, **attrib: str) -> ET.Element:
    return ET.SubElement(parent, tag, {k.rstrip("_"): v for k, v in attrib.items()})


# Visual shapes per link, in DH frame i: (type, size, fromto or pos, rgba class).
# Chosen to look like the arm; they carry no mass and collide with nothing.
_LINK_VISUALS: tuple[tuple[tuple[str, str, str], ...], ...] = (
    (("cylinder", "0.09", "0 0 -0.13 0 0 0.13"),),
    (
        ("capsule", "0.075", "-0.4318 0 0.09 0 0 0.09"),
        ("cylinder", "0.11", "-0.4318 0 0 -0.4318 0 0.16"),
        ("cylinder", "0.075", "0 0 0 0 0 0.16"),
    ),
    (("capsule", "0.055", "0 0 0 0 0 0.38"), ("cylinder", "0.07", "0 -0.06 0 0 0.06 0")),
    (("cylinder", "0.045", "0 0 -0.05 0 0 0.05"),),
    (("cylinder", "0.035", "0 0 -0.04 0 0 0.04"),),
    (("cylinder", "0.03", "0 0 0 0 0 0.05"),),
)


def build_mjcf(
    options: ModelOptions | None = None,
    *,
    inputs: str = "voltage",
    controller: np.ndarray | None = None,
    payload_body: bool = False,
    **overrides: bool | float,
) -> str:
    """The MJCF text of the PUMA 560 with voltage-driven DC motors.

    Args:
        options: the model's options (default `ModelOptions()`, the asset file).
        inputs: the motors' control inputs, one of `INPUTS`.
        controller: with a PID in `inputs`, MuJoCo `controller` values per
            joint, (6, 6), from `puma_env.episodes.pid.controller_settings`.
        payload_body: the payload's body even at 0 kg (it is left out by default), so that models whose payload
            is drawn from a range that includes 0 all have the same bodies.
        overrides: fields of `ModelOptions` replacing those of `options`
            (`build_mjcf(friction=False)`).
    """
    o = options or ModelOptions()
    if overrides:
        o = replace(o, **overrides)
    if inputs not in DCMOTOR_INPUT:
        raise ValueError(f"inputs must be one of {', '.join(map(repr, DCMOTOR_INPUT))}, got {inputs!r}")
    has_pid = inputs != "voltage"
    if has_pid != (controller is not None):
        raise ValueError("controller settings are required with a PID input and meaningless without one")

    root = ET.Element("mujoco", model="puma560")
    root.append(ET.Comment(" Generated by scripts/generate_mjcf.py from puma_env/params.py; do not edit. "))
    _sub(root, "compiler", angle="radian", inertiafromgeom="false", autolimits="true")
    option = _sub(root, "option", timestep=_fmt(o.physics_timestep), gravity=_fmt(0, 0, -params.GRAVITY),
                  integrator=o.mujoco_integrator, solver="PGS")
    # Each step's constraint solve starts from zero, so a step depends on the
    # physical state alone: episodes split into chunks reproduce bit for bit.
    # No geom collides with anything, so collision detection is switched off
    # (it would only ever find nothing, at 15% of the step's cost).
    _sub(option, "flag", warmstart="disable", contact="disable")
    visual = _sub(root, "visual")
    _sub(visual, "global", offwidth="1280", offheight="720", azimuth="-130", elevation="-20")
    _sub(visual, "headlight", ambient="0.3 0.3 0.3", diffuse="0.5 0.5 0.5")

    asset = _sub(root, "asset")
    _sub(asset, "texture", name="sky", type="skybox", builtin="gradient", width="128", height="128",
         rgb1="0.55 0.65 0.78", rgb2="0.12 0.14 0.18")
    _sub(asset, "texture", name="grid", type="2d", builtin="checker", width="128", height="128",
         rgb1="0.82 0.84 0.86", rgb2="0.72 0.74 0.77")
    _sub(asset, "material", name="floor", texture="grid", texrepeat="8 8", reflectance="0.1")
    _sub(asset, "material", name="arm", rgba="0.86 0.86 0.84 1")
    _sub(asset, "material", name="joint", rgba="0.25 0.3 0.4 1")

    default = _sub(root, "default")
    _sub(default, "joint", type="hinge")
    vis = _sub(default, "default", class_="visual")
    _sub(vis, "geom", contype="0", conaffinity="0", group="1", material="arm")

    world = _sub(root, "worldbody")
    _sub(world, "light", name="key", pos="1.5 -1.5 3", dir="-0.5 0.5 -1", diffuse="0.7 0.7 0.7")
    _sub(world, "geom", name="floor", type="plane", size="2 2 0.05", material="floor",
         contype="0", conaffinity="0")
    _sub(world, "geom", name="pedestal", class_="visual", type="cylinder", size="0.12",
         fromto=_fmt(0, 0, 0, 0, 0, params.DH[0].d - 0.13), material="joint")
    _sub(world, "camera", name="workspace", pos=_fmt(*CAMERA_POS), xyaxes=_fmt(*_look_at(CAMERA_POS, CAMERA_TARGET)))

    inertials = realization.link_inertials(o.mass_scale)
    armature = realization.joint_armature(o.mass_scale)
    parent = world
    for j, (row, link, visuals) in enumerate(zip(params.DH, inertials, _LINK_VISUALS, strict=True)):
        pos, quat, jpos, jaxis = _dh_placement(row)
        body = _sub(parent, "body", name=f"link{j + 1}", pos=_fmt(*pos), quat=_fmt(*quat))
        joint_attrib = {
            "name": f"joint{j + 1}",
            "pos": _fmt(*jpos),
            "axis": _fmt(*jaxis),
            "range": _fmt(row.qmin, row.qmax),
            "armature": _fmt(armature[j]),
        }
        if o.friction:
            joint_attrib["damping"] = _fmt(o.friction_scale * params.VISCOUS[j])
            if o.coulomb:
                joint_attrib["frictionloss"] = _fmt(o.friction_scale * dcmotor_settings(params.MOTORS[j]).frictionloss)
                joint_attrib["solimpfriction"] = FRICTION_SOLIMP
        _sub(body, "joint", **joint_attrib)
        _sub(body, "inertial", pos=_fmt(*link.com), mass=_fmt(link.mass), diaginertia=_fmt(*link.inertia))
        for k, (gtype, size, fromto) in enumerate(visuals):
            _sub(body, "geom", name=f"link{j + 1}_visual{k}", class_="visual", type=gtype, size=size,
                 fromto=fromto, material="joint" if k else "arm")
        parent = body

    _sub(parent, "site", name="tool", pos=_fmt(0, 0, params.TOOL_OFFSET), size="0.01", rgba="1 0.3 0.1 1")
    if o.payload > 0 or payload_body:
        load = _sub(parent, "body", name=PAYLOAD_BODY, pos=_fmt(0, 0, params.TOOL_OFFSET))
        _sub(load, "inertial", pos="0 0 0", mass=_fmt(o.payload), diaginertia="0 0 0")
        _sub(load, "geom", class_="visual", type="box", size="0.04 0.04 0.04", material="joint")

    actuators = _sub(root, "actuator")
    for j, motor in enumerate(params.MOTORS):
        s = dcmotor_settings(motor)
        attrib = {
            "name": f"motor{j + 1}",
            "joint": f"joint{j + 1}",
            "gear": _fmt(s.gear),
            "resistance": _fmt(s.resistance),
            "motorconst": _fmt(s.motorconst),
        }
        if o.inductance:
            attrib["inductance"] = _fmt(s.inductance, 0)
        if o.friction and o.coulomb and s.coulomb_offset != 0:
            attrib["cogging"] = _fmt(o.friction_scale * s.coulomb_offset, 0, np.pi / 2)
        if has_pid:
            attrib["input"] = DCMOTOR_INPUT[inputs]
            attrib["controller"] = _fmt(*controller[j])
        _sub(actuators, "dcmotor", **attrib)

    keyframes = _sub(root, "keyframe")
    for name, q in params.NAMED_POSES.items():
        _sub(keyframes, "key", name=name, qpos=_fmt(*q))

    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"
