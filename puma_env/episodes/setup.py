"""One episode set-up: what defines an episode (`EpisodeOptions`) and what is built from it (`EpisodeSetup`).

The whole-episode engine (`puma_env.episodes.engine.Episode`) and the
step-wise batch (`puma_env.episodes.tracking.TrackingBatch`) run the same
episodes. Both consume an `EpisodeSetup`: the joint reference of the path,
the disturbance torques, the PID setpoints, the compiled base model and the
initial state, built here once with the same calls, so the two runners can
never drift apart.

A new episode option is one field of `EpisodeOptions` (validated in its
`__post_init__` if need be) and its use in `EpisodeSetup`: every runner, and
every keyword interface (`Episode(**options)`, `evaluate(..., **options)`,
`gym.make("Puma560Track-v0", **options)`), takes it from the field list.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import InitVar, dataclass, field, fields
from typing import Any

import mujoco
import numpy as np

from puma_env.episodes.controllers import check_controller
from puma_env.episodes.disturbance import DEFAULT_JOINTS, Disturbance, check_joints, joint_torques
from puma_env.episodes.feedforward import check_feedforward, feedforward_voltage
from puma_env.episodes.gains import untuned_gains
from puma_env.episodes.observer import parse_observer
from puma_env.episodes.pid import check_gains
from puma_env.episodes.presets import DISTURBANCE_ENTRIES, PRESET_OPTIONS, check_preset
from puma_env.episodes.trajectories import (
    DEFAULT_CONFIG,
    DEFAULT_HEIGHT,
    DEFAULT_ROTATION,
    JointReference,
    check_config,
    check_rotation,
    joint_reference,
)
from puma_env.model import params
from puma_env.model.checks import check_flag, check_real, is_number, real_array, shown
from puma_env.model.mujoco_log import log_mujoco_warnings
from puma_env.model.options import ModelOptions

ROBUST = ("sum", "worst")
"""How a gain set's ITSE over several scenarios is combined into one objective (`tune(scenarios=...)`): their sum,
or the largest."""
DEFAULT_SETTLE_TIME = 0.5
"""Maximum errors are taken over t >= 0.5 s, after the opening step, s."""
DEFAULT_MAX_SPEED = 1000.0
"""A joint faster than this (rad/s, 160 rev/s) means the simulation has blown up."""

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS
"""The state the runners save and restore: time, qpos, qvel, act (the motor currents)."""
CONTROL_SPEC = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_QFRC_APPLIED
"""What the runners' open-loop control rows hold per step: the motors' controls, then the applied joint torques."""


def state_slices(model: mujoco.MjModel) -> tuple[slice, slice]:
    """Where qpos and qvel sit in a full physics state vector (time comes first)."""
    qpos = slice(1, 1 + model.nq)
    return qpos, slice(qpos.stop, qpos.stop + model.nv)


class _PresetDefault:
    """Marks an option whose default is its preset's value (`puma_env.episodes.presets`)."""

    def __repr__(self) -> str:
        return "<the preset's value>"


PRESET_DEFAULT: Any = _PresetDefault()


@dataclass(frozen=True, kw_only=True)
class EpisodeOptions(ModelOptions):
    """Everything that defines an episode except the gains: the model's options (`ModelOptions`) and these.

    Attributes:
        trajectory: "circle", "butterfly", a callable of time or sampled poses
            (`puma_env.episodes.trajectories.joint_reference`).
        disturbance: False, True (the paper's D(t)) or a callable of time, N·m.
        disturbance_joints: 0-based joints that feel a scalar disturbance.
        duration: episode length, s (default: one whole path).
        height, rotation, config: the paths' plane (m), the tool's orientation
            and the arm configuration (k1, k2, k3) of the inverse kinematics.
        initial_q: joint angles at rest at t = 0, rad.
        voltage_limit: the PID's output clamp, V (None: none, as in the paper).
        integral_limit: the PID's anti-windup clamp on ∫e dt, rad·s (None: none).
        settle_time: maximum errors are taken over t >= settle_time, s.
        max_speed: a joint faster than this, rad/s, flags the run as diverged.
        preset: "paper" or "hardware" (`puma_env.episodes.presets`): sets the
            servo options below, and `voltage_limit`, where they are not given.
            `dataclasses.replace(options, preset=...)` is refused: the copy
            would keep the first preset's servo options under the second's name.
        feedforward: None (the paper's PID alone) or "inverse_dynamics": the
            nominal model's armature voltages along the reference, added to
            the PID's (`puma_env.episodes.feedforward`, docs/episodes.md).
        controller: "pid" (the paper's, gains (18,)) or "computed_torque" (the
            nominal model's inverse dynamics at the measured state every sample,
            gains (12,): `puma_env.episodes.computed_torque`, docs/episodes.md).
        observer: None, "dob" (a disturbance observer beside the PID, the preset's
            bandwidths), "dob:WQ" (its bandwidth ωQ, rad/s, one or six) or
            "oracle" (the true disturbance cancelled through the motor's inverse):
            `puma_env.episodes.observer`.

    The servo options `control_delay`, `encoder_quantization`, `derivative_filter`, `current_limit`,
    `anti_windup`, `start_on_path`, `approach_time`, `disturbance_entry` and `ms_bound` are those of
    `puma_env.episodes.servo` and `puma_env.episodes.hardware` (docs/hardware.md).
    """

    preset: str = "paper"
    trajectory: str | Callable[[np.ndarray], np.ndarray] | np.ndarray = "circle"
    disturbance: Disturbance = False
    disturbance_joints: Sequence[int] = DEFAULT_JOINTS
    duration: float | None = None
    height: float = DEFAULT_HEIGHT
    rotation: np.ndarray = field(default_factory=lambda: DEFAULT_ROTATION)
    config: tuple[int, int, int] = DEFAULT_CONFIG
    initial_q: np.ndarray = field(default_factory=lambda: np.zeros(params.NJOINTS))
    voltage_limit: float | None = PRESET_DEFAULT
    integral_limit: float | None = None
    settle_time: float = DEFAULT_SETTLE_TIME
    max_speed: float = DEFAULT_MAX_SPEED
    control_delay: bool = PRESET_DEFAULT
    encoder_quantization: bool = PRESET_DEFAULT
    derivative_filter: float | None = PRESET_DEFAULT
    current_limit: float | np.ndarray | None = PRESET_DEFAULT
    anti_windup: bool = PRESET_DEFAULT
    start_on_path: bool = PRESET_DEFAULT
    approach_time: float = PRESET_DEFAULT
    disturbance_entry: str = PRESET_DEFAULT
    ms_bound: float | None = PRESET_DEFAULT
    feedforward: str | None = None
    controller: str = "pid"
    observer: str | None = None
    _resolved_preset: InitVar[str | None] = None
    """The preset whose values the servo options already hold: `dataclasses.replace` passes it on."""

    def __post_init__(self, _resolved_preset: str | None) -> None:
        super().__post_init__()
        if _resolved_preset is not None and _resolved_preset != self.preset:
            raise ValueError(f"replace(options, preset={self.preset!r}) would keep the {_resolved_preset!r} "
                             f"preset's servo options under the {self.preset!r} label; build "
                             f"EpisodeOptions(preset={self.preset!r}, ...) from keywords instead")
        for name, value in PRESET_OPTIONS[check_preset(self.preset)].items():
            if getattr(self, name) is PRESET_DEFAULT:
                object.__setattr__(self, name, value)
        object.__setattr__(self, "_resolved_preset", self.preset)
        self._check_kinds()
        initial_q = _read_only(real_array("initial_q", self.initial_q))
        if initial_q.shape != (params.NJOINTS,) or not np.all(np.isfinite(initial_q)):
            raise ValueError(f"initial_q must be 6 finite joint angles, got {self.initial_q!r}")
        object.__setattr__(self, "initial_q", initial_q)
        check_feedforward(self.feedforward)
        if check_controller(self.controller) != "pid" and self.feedforward is not None:
            raise ValueError(f"feedforward is the PID's: controller {self.controller!r} computes its own model "
                             f"torques, so feedforward must be None, got {self.feedforward!r}")
        if parse_observer(self.observer, self.preset) is not None and self.controller != "pid":
            raise ValueError(f"observer is the PID's: controller {self.controller!r} runs without one, so observer "
                             f"must be None, got {self.observer!r}")
        object.__setattr__(self, "rotation", _read_only(check_rotation(self.rotation)))
        object.__setattr__(self, "config", check_config(self.config))
        if self.current_limit is not None and np.ndim(self.current_limit):
            object.__setattr__(self, "current_limit", _read_only(self.current_limit))

    def _check_kinds(self) -> None:
        """Each option is of its kind (a flag, a number, a name); what values are allowed is checked where
        they are used, the servo's options in `puma_env.episodes.servo` and `puma_env.episodes.hardware`."""
        for name in _FLAGS:
            check_flag(name, getattr(self, name))
        for name, (allowed, optional) in _NUMBERS.items():
            value = getattr(self, name)
            if not (optional and value is None):
                check_real(name, value, allowed)
        if not (np.isfinite(self.settle_time) and self.settle_time >= 0):
            raise ValueError(f"settle_time must be {_NUMBERS['settle_time'][0]}, got {self.settle_time!r}")
        if not self.max_speed > 0:
            raise ValueError(f"max_speed must be {_NUMBERS['max_speed'][0]}, got {self.max_speed!r}")
        if not isinstance(self.disturbance_entry, str):
            raise TypeError(f"disturbance_entry must be one of {', '.join(DISTURBANCE_ENTRIES)}, "
                            f"got {shown(self.disturbance_entry)}")
        if self.current_limit is not None:
            allowed = "positive amperes (one or six) or None"
            if is_number(self.current_limit):
                check_real("current_limit", self.current_limit, allowed)
            else:
                real_array("current_limit", self.current_limit)
        if isinstance(self.disturbance, np.bool_):
            object.__setattr__(self, "disturbance", bool(self.disturbance))
        if not (self.disturbance is None or isinstance(self.disturbance, bool) or callable(self.disturbance)):
            raise TypeError(f"disturbance must be True, False, None or a callable of time, got "
                            f"{shown(self.disturbance)}")
        object.__setattr__(self, "disturbance_joints", check_joints(self.disturbance_joints))


_FLAGS = ("control_delay", "encoder_quantization", "anti_windup", "start_on_path")
"""The options that are True or False (`ModelOptions` checks the model's own)."""
_NUMBERS = {
    "duration": ("a number of seconds or None", True),
    "voltage_limit": ("a positive number of volts or None", True),
    "integral_limit": ("a positive number of rad·s or None", True),
    "settle_time": ("a non-negative number of seconds", False),
    "max_speed": ("a positive speed in rad/s (inf: no run is flagged for speed)", False),
    "derivative_filter": ("a time constant >= 0 s or None", True),
    "approach_time": ("a non-negative multiple of the timestep", False),
    "ms_bound": ("a number above 1 or None", True),
}
"""The options that are numbers: what each allows, and whether it may be None. `height` is checked with the path."""


def _read_only(values: object) -> np.ndarray:
    """A read-only float copy: options are shared between episodes and must not change under them."""
    array = np.array(values, dtype=float)
    array.setflags(write=False)
    return array


def has_servo_effects(options: EpisodeOptions) -> bool:
    """Whether the episode's servo law has an effect of the digital servo (any servo option off the paper's);
    without one it is the paper's PID."""
    for name, paper in PRESET_OPTIONS["paper"].items():
        if name == "voltage_limit":
            continue
        value = getattr(options, name)
        if (value is not None) if paper is None else (value != paper):
            return True
    return False


def split_options(kwargs: Mapping[str, Any], *kinds: type) -> tuple[Any, ...]:
    """One instance per dataclass in `kinds`, each of the keyword arguments that name its fields.

    Raises:
        TypeError: a keyword that names no field of any of them.
    """
    names = [{f.name for f in fields(kind)} for kind in kinds]
    unknown = set(kwargs).difference(*names)
    if unknown:
        allowed = sorted(set().union(*names))
        raise TypeError(f"unknown options: {', '.join(sorted(unknown))}; allowed: {', '.join(allowed)}")
    return tuple(kind(**{k: v for k, v in kwargs.items() if k in these}) for kind, these in zip(kinds, names,
                                                                                               strict=True))


def check_joint_speeds(reference: JointReference, voltage_limit: float | None) -> None:
    """Refuse a path no motor can follow: a joint speed whose back EMF Ke·N·q̇ alone exceeds the voltage limit
    (above the joint's no-load speed, V / (Ke·N) rad/s). Without a limit (the paper's model) any speed goes.
    Episodes check a path of the user's own (a file, an array, a function); the named paths are well inside
    at the presets' limits, and a lower limit asked for on them is a study of saturation, which they run."""
    if voltage_limit is None:
        return
    limit = voltage_limit / params.BACK_EMF
    over = np.abs(reference.qd) > limit
    if over.any():
        k, j = np.argwhere(over)[0]
        raise ValueError(f"path {reference.name}: joint {j + 1} moves at {abs(reference.qd[k, j]):.4g} rad/s at "
                         f"t = {reference.t[k]:.4g} s, above its no-load speed {limit[j]:.4g} rad/s at the "
                         f"{voltage_limit:g} V limit (its back EMF Ke·N·q̇ would exceed the supply); slow the path")


class EpisodeSetup:
    """The parts of an episode every runner needs, built once from its options.

    Attributes:
        options: the episode's `EpisodeOptions`.
        reference: the joint reference of the path (`JointReference`).
        torques: disturbance torques per step, (nsteps, 6), N·m.
        feedforward: the feedforward voltages per step, (nsteps, 6), V, or None
            (`puma_env.episodes.feedforward`).
        untuned_gains: the untuned gains k0 (18,).
        gains: the PID gains of a runner that holds fixed ones (the step-wise batch's residual mode) (18,), k0
            unless given.
    """

    def __init__(self, options: EpisodeOptions, *, gains: np.ndarray | None = None):
        log_mujoco_warnings()
        o = options
        self.options = o
        self.reference: JointReference = joint_reference(
            o.trajectory, duration=o.duration, height=o.height, rotation=o.rotation, config=o.config,
            timestep=o.timestep)
        ref = self.reference
        if not isinstance(o.trajectory, str):
            check_joint_speeds(ref, o.voltage_limit)
        self.torques = joint_torques(o.disturbance, ref.t[:-1], o.disturbance_joints)
        self.feedforward = (None if o.feedforward is None
                            else feedforward_voltage(o, ref.q, ref.qd, ref.timestep)[:-1])
        self.untuned_gains = untuned_gains()
        self.gains = self.untuned_gains if gains is None else check_gains(gains)[0]

    @property
    def nsteps(self) -> int:
        return self.reference.nsteps


def describe_scenario(options: dict) -> str:
    """A scenario's options in words, for titles and headers: 'payload 2.5 kg, path my_path.csv'."""
    parts = []
    for name, value in options.items():
        if name == "trajectory":
            parts.append(f"path {getattr(value, 'name', value)}")
        elif name == "payload":
            parts.append(f"payload {value:g} kg")
        elif isinstance(value, np.ndarray):
            parts.append(f"{name} {np.array2string(value, precision=4, separator=',').replace(chr(10), '')}")
        else:
            parts.append(f"{name} {value}")
    return ", ".join(parts)


def options_record(options: dict) -> dict:
    """Episode options (a dict of some of `EpisodeOptions`' fields) as JSON values, for a run's files: a CSV
    path by its file name, form and SHA-256, arrays and tuples as lists."""
    record = {}
    for name, value in options.items():
        if hasattr(value, "digest"):
            record[name] = {"file": value.name, "kind": value.kind, "sha256": value.digest}
        elif isinstance(value, np.ndarray):
            record[name] = value.tolist()
        elif isinstance(value, tuple):
            record[name] = list(value)
        else:
            record[name] = value
    return record
