"""Stepping the digital servo's episodes in compiled code, through MuJoCo's C API.

The hardware preset's controller runs between 1 ms physics steps, so a
Python loop pays an interpreter round trip per step, as large as the physics
of a few arms. Here the whole loop, the servo law and `mj_step` for every
arm of a group, is one compiled call (`numba`, which calls MuJoCo's shared
library through `ctypes`) that releases the interpreter lock: a group costs
its physics, whatever its size.

Each step of each arm does what `mujoco.rollout` does for one step (and what
this loop replaced): load the arm's full physics state into the group's
`MjData`, zero the solver's warm start, load the controls, `mj_step` on the
arm's model, save the state. So an arm's trajectory does not depend on which
arms share its group, and matches rollout's bit for bit (`step_arm`, which
computed torque's loop, `puma_env.episodes.computed_torque`, steps its arms
with too, beside `link_torques` for its nominal model). The whole-episode
runner steps arms of one model along one reference; the step-wise batch
(`puma_env.episodes.tracking`) steps one control step of arms that may each
have their own model (domain randomization), sample and disturbance, so the
references may also come as one row per arm and step.

The library is the one the `mujoco` package loaded (its own file in the
package directory); pointers pass as integers of pointer width, taken from
the bindings' `MjModel._address` and `MjData._address`. Those are private, so
this module checks them on import against the bindings' own `mj_step` on a
small model, bit for bit, and refuses to load (ImportError, naming the
MuJoCo versions it was tested with, `TESTED_MUJOCO`) if they no longer hold.

MuJoCo errors. The bindings turn a MuJoCo error into `mujoco.FatalError` by
jumping out of MuJoCo's C stack (longjmp); an `mj_step` called here is
outside that, and MuJoCo's own handler would end the process and write
`MUJOCO_LOG.TXT` (a handler that returns is undefined behaviour, and Python
cannot jump out of C). So no error is allowed to arise inside the loop:
`check_step_memory` takes, through the bindings, the step that needs the
most memory, and an episode whose model fails it raises there, in Python,
before the loop starts. Every array the loop reads or writes is checked for
shape, dtype and layout first (`ValueError`), since compiled code indexes
without bounds checks. The loop's cost per step is unchanged: the check is
one step per episode.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable, Sequence
from pathlib import Path

import mujoco
import numpy as np
from numba import njit

from puma_env.episodes.observer import ORDER
from puma_env.episodes.servo import ServoLaw, read_array, sample_law, written_array
from puma_env.episodes.setup import CONTROL_SPEC, STATE_SPEC, state_slices
from puma_env.model import params
from puma_env.model.mujoco_log import log_mujoco_warnings
from puma_env.model.options import RUNGE_KUTTA

TESTED_MUJOCO = ("4.0.1",)
"""The MuJoCo versions whose bindings' private `_address` this module was tested with (pyproject pins them)."""


def _library() -> ctypes.CDLL:
    folder = Path(mujoco.__file__).parent
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll"):
        found = sorted(folder.glob(pattern))
        if found:
            return ctypes.CDLL(str(found[0]))
    raise ImportError(f"MuJoCo's shared library is not in {folder}")


def _function(name: str, *argtypes: type, restype: type | None = None) -> Callable[..., object]:
    function = getattr(_LIBRARY, name)
    function.argtypes = argtypes
    function.restype = restype
    return function


_LIBRARY = _library()
_POINTER = ctypes.c_size_t
_mj_step = _function("mj_step", _POINTER, _POINTER)
_mj_set_state = _function("mj_setState", _POINTER, _POINTER, _POINTER, ctypes.c_int)
_mj_get_state = _function("mj_getState", _POINTER, _POINTER, _POINTER, ctypes.c_int)
_mj_state_size = _function("mj_stateSize", _POINTER, ctypes.c_int, restype=ctypes.c_int)
_FULLPHYSICS = int(STATE_SPEC)
_WARMSTART = int(mujoco.mjtState.mjSTATE_WARMSTART)
_CONTROLS = int(CONTROL_SPEC)


def address(struct: mujoco.MjModel | mujoco.MjData) -> int:
    """The pointer to the C struct of a model or its data, for the compiled calls here: the bindings' private
    `_address`, which this module checks on import (see the module docstring)."""
    return struct._address


_mj_forward = _function("mj_forward", _POINTER, _POINTER)
_mj_check_pos = _function("mj_checkPos", _POINTER, _POINTER)
_mj_check_vel = _function("mj_checkVel", _POINTER, _POINTER)
_mj_check_acc = _function("mj_checkAcc", _POINTER, _POINTER)
_mj_forward_skip = _function("mj_forwardSkip", _POINTER, _POINTER, ctypes.c_int, ctypes.c_int)
_SKIP_POSITION = int(mujoco.mjtStage.mjSTAGE_POS)
_mj_kinematics = _function("mj_kinematics", _POINTER, _POINTER)
_mj_com_pos = _function("mj_comPos", _POINTER, _POINTER)
_mj_com_vel = _function("mj_comVel", _POINTER, _POINTER)
_mj_rne = _function("mj_rne", _POINTER, _POINTER, ctypes.c_int, _POINTER)


@njit(nogil=True)  # not cached: the ctypes functions are addresses of this process
def step_arm(model, data, state, warmstart, controls, stepping):
    """One sampling period of the arm whose full physics state is `state` (nstate,), advanced in place: the
    state loaded into `data`, the solver's warm start zeroed (`warmstart`, nv zeros), the controls (nu + nv)
    loaded and held over the period, `stepping`'s steps on the model at address `model`, the state saved.

    `stepping` is a `Stepping.compiled()` tuple (see `Stepping`): its number of steps per period, whether they
    are MuJoCo's own `mj_step` (its integrator; with one step this is how `mujoco.rollout` steps an arm) or
    the classic Runge-Kutta method on MuJoCo's forward dynamics (`rk4_step`), and the buffers that needs.
    """
    substeps, runge_kutta, delta, qpos, qvel, act, qacc, act_dot, start, slope = stepping
    _mj_set_state(model, data, state.ctypes.data, _FULLPHYSICS)
    _mj_set_state(model, data, warmstart.ctypes.data, _WARMSTART)
    _mj_set_state(model, data, controls.ctypes.data, _CONTROLS)
    if not runge_kutta:
        for _ in range(substeps):
            _mj_step(model, data)
        _mj_get_state(model, data, state.ctypes.data, _FULLPHYSICS)
        return
    for _ in range(substeps):
        rk4_step(model, data, delta, qpos, qvel, act, qacc, act_dot, start, slope)
        state[0] += delta
    nq, nv = qpos.size, qvel.size
    state[1: 1 + nq] = qpos
    state[1 + nq: 1 + nq + nv] = qvel
    state[1 + nq + nv: 1 + nq + nv + act.size] = act


@njit(nogil=True)  # not cached, as above
def rk4_step(model, data, delta, qpos, qvel, act, qacc, act_dot, start, slope):
    """One classic Runge-Kutta step of `delta` s of the state y = (qpos, qvel, act) held in `data` (whose
    arrays `qpos`, `qvel`, `act`, `qacc`, `act_dot` are views), the controls held: y' = (qvel, qacc, act_dot)
    from MuJoCo's forward dynamics at each stage.

    The first stage is a full `mj_forward`, between `mj_step`'s checks; the three others skip its position stage
    (`mj_forwardSkip(mjSTAGE_POS)`): the inertia, the kinematics, gravity's direction and the constraints'
    Jacobians stay those of the step's start, while the velocities, the motor currents and the
    velocity-level constraints (Coulomb friction) are each stage's own. The step's positions move by
    q̇·delta, 1 mrad in a 1 ms step at 1 rad/s, so what that freezes is of that order against what the
    inertia changes over a whole path. `start` and `slope` are scratch buffers of y's size.
    """
    nq, nv = qpos.size, qvel.size
    # mj_step's own checks: a position, velocity or acceleration beyond MuJoCo's limits resets the data, with
    # a warning (`puma_env.model.mujoco_log`), and the metrics flag the run as diverged.
    _mj_check_pos(model, data)
    _mj_check_vel(model, data)
    start[:nq] = qpos
    start[nq: nq + nv] = qvel
    start[nq + nv:] = act
    _mj_forward(model, data)
    _mj_check_acc(model, data)
    y = (qpos, qvel, act)
    rates = (qvel, qacc, act_dot)
    offsets = (0, nq, nq + nv)
    for stage in range(4):
        # Stage k's slope is in `rates`; the next stage's state is start + step·slope, the last one the combination.
        weight = 1.0 if stage in (0, 3) else 2.0
        step = 0.5 * delta if stage < 2 else delta
        for part in range(3):
            rate, state, offset = rates[part], y[part], offsets[part]
            for i in range(rate.size):
                total = weight * rate[i] if stage == 0 else slope[offset + i] + weight * rate[i]
                slope[offset + i] = total
                state[i] = start[offset + i] + (delta / 6.0 * total if stage == 3 else step * rate[i])
        if stage < 3:
            _mj_forward_skip(model, data, _SKIP_POSITION, 0)


@njit(nogil=True)  # not cached, as above
def link_torques(model, data, torque):
    """The joint torques (nv,) into `torque` that the links of the model at address `model` need for the
    acceleration in its `data`'s qacc at its qpos and qvel (M·a + c + g of the links, without the joints'
    armature, damping and friction): `mj_kinematics`, `mj_comPos`, `mj_comVel`, then `mj_rne`."""
    _mj_kinematics(model, data)
    _mj_com_pos(model, data)
    _mj_com_vel(model, data)
    _mj_rne(model, data, 1, torque.ctypes.data)


@njit(nogil=True)  # not cached, as above
def _steps(models, data, states, controls, kept, keep, first, last, qpos, qvel, q_ref, qd_ref, joint_torque,
           disturbance_voltage, extra, known, at_armature, warmstart, kp, ki, kd, integral, velocity,
           last_measurement, pending, observed, observed_pending, effects, constants, per_joint, observer, stepping):
    """Samples first..last-1 of every arm in `states` (k, nstate), arm i on the model at address models[i],
    advanced in place; with `keep`, the state after each step into kept (k, last - first, nstate). Each
    per-step input is (steps, 1, 6), one row for every arm, or (steps, k, 6), one per arm; `extra`, V, is
    added to the law's output (the feedforward, and a residual action), `known`, V, is the part of the
    feedforward the observer leaves alone."""
    joints = kp.shape[1]
    per_arm = joint_torque.shape[1] > 1
    for step in range(first, last):
        sample_law(states[:, qpos: qpos + joints], states[:, qvel: qvel + joints], q_ref[step], qd_ref[step],
                   extra[step], known[step], kp, ki, kd, integral, velocity, last_measurement, pending, observed,
                   observed_pending, controls[:, :joints], effects, constants, per_joint, observer)
        for i in range(states.shape[0]):
            r = i if per_arm else 0
            for j in range(joints):
                if at_armature:
                    controls[i, j] += disturbance_voltage[step, r, j]
                controls[i, joints + j] = joint_torque[step, r, j]
            step_arm(models[i], data, states[i], warmstart, controls[i], stepping)
            if keep:
                kept[i, step - first] = states[i]


def servo_steps(model: mujoco.MjModel | Sequence[mujoco.MjModel], data: mujoco.MjData, law: ServoLaw,
                states: np.ndarray, controls: np.ndarray, start: int, stop: int, kept: np.ndarray | None,
                references: tuple, integrator: str) -> None:
    """Advance the arms of `states` (k, nstate, C-contiguous) through samples start..stop-1 under `law`.

    Each sampling period is stepped as `Stepping` says for `integrator` (`ModelOptions.integrator`, the
    options the models were built with).

    `model` is the arms' model, or k models of `data`'s sizes (`MjModel.signature`), one per arm.
    `controls` (k, nu + nv) is the scratch buffer of one step's controls; `references` is (q_ref, qd_ref,
    joint_torque, disturbance_voltage, at_armature, extra, known), per step: each (steps, 6), for every arm, or
    (steps, k, 6), one row per arm (all six alike); `extra` (V) is added to the law's output (the
    feedforward, plus a residual action), `known` (V) is the part of the feedforward the observer leaves alone
    (`puma_env.episodes.observer`). `kept` (k, stop - start, nstate), if given, receives the state
    after each step. Every model must have passed `check_step_memory`.

    Raises:
        ValueError: an array of the wrong shape, dtype or layout, steps outside the references, or models
            of other sizes than `data`'s.
    """
    q_ref, qd_ref, joint_torque, disturbance_voltage, at_armature, extra, known = references
    k, joints = len(law.kp), params.NJOINTS
    models = [model] * k if isinstance(model, mujoco.MjModel) else list(model)
    if len(models) != k or any(m.signature != data.model.signature for m in models):
        raise ValueError(f"the servo loop needs one model or {k} models (one per arm) of the sizes of its MjData, "
                         f"got {len(models)} models of signatures {sorted({m.signature for m in models})}, "
                         f"MjData of {data.model.signature}")
    nstate = mujoco.mj_stateSize(models[0], STATE_SPEC)
    written_array("states", states, (k, nstate))
    written_array("controls", controls, (k, mujoco.mj_stateSize(models[0], CONTROL_SPEC)))
    if models[0].nu != joints or models[0].nv != joints:
        raise ValueError(f"the servo loop drives {joints} motors on {joints} joints, got a model with "
                         f"nu={models[0].nu}, nv={models[0].nv}")
    steps = len(q_ref)
    per_arm = np.ndim(q_ref) == 3
    width = k if per_arm else 1
    rows = (steps, k, joints) if per_arm else (steps, joints)
    per_step = [read_array(name, a, rows).reshape(steps, width, joints) for name, a in
                (("q_ref", q_ref), ("qd_ref", qd_ref), ("joint_torque", joint_torque),
                 ("disturbance_voltage", disturbance_voltage), ("extra", extra), ("known", known))]
    if not (isinstance(start, int | np.integer) and isinstance(stop, int | np.integer)
            and 0 <= start <= stop <= steps):
        raise ValueError(f"steps start={start!r}..stop={stop!r} must lie within the {steps} reference steps")
    # The extra rows take the place of the law's zero `extra`.
    kp, ki, kd, *law_state, _, effects, constants, per_joint, observer = law.compiled_arguments()
    for name, array in zip(ServoLaw.STATE_FIELDS, law_state, strict=True):
        written_array(f"the law's {name}", array, (k, joints, ORDER) if name == "observed" else (k, joints))
    kp, ki, kd = (read_array(f"the law's {name}", array, (k, joints)) for name, array in (("kp", kp), ("ki", ki),
                                                                                           ("kd", kd)))
    constants, per_joint = read_array("the law's constants", constants, (6,)), read_array(
        "the law's per-joint constants", per_joint, (4, joints))
    observer = read_array("the law's observer", observer, (joints, ORDER, ORDER + 3))
    keep = kept is not None
    kept = written_array("kept", kept, (k, stop - start, nstate)) if keep else np.empty((0, 0, nstate))
    qpos, qvel = state_slices(models[0])
    addresses = np.array([address(m) for m in models], dtype=np.uintp)
    _steps(addresses, address(data), states, controls, kept, keep, int(start), int(stop), qpos.start, qvel.start,
           *per_step, bool(at_armature), np.zeros(models[0].nv), kp, ki, kd, *law_state, effects, constants,
           per_joint, observer, Stepping(models[0], data, law.settings.timestep, integrator).compiled())


class Stepping:
    """How the compiled loops step one sampling period of a model on one `MjData` (`step_arm`'s `stepping`).

    The controls are held over the period (the controller's zero-order hold). The period is
    `ModelOptions.substeps` steps of the model's timestep, each an `mj_step` with the model's own integrator,
    or, with `ModelOptions.integrator` "RK4-forward", one classic Runge-Kutta step on MuJoCo's forward
    dynamics (`rk4_step`; docs/explanation/model.md says why MuJoCo's own RK4 does not serve).
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, period: float, integrator: str):
        self.substeps = substeps_per_sample(model, period)
        self.runge_kutta = integrator == RUNGE_KUTTA
        if self.runge_kutta:
            nstate = mujoco.mj_stateSize(model, STATE_SPEC)
            if model.nq != model.nv or nstate != 1 + model.nq + model.nv + model.na:
                raise ValueError(f"{RUNGE_KUTTA} steps hinge and slide joints whose full physics state is time, "
                                 f"qpos, qvel and act; got nq={model.nq}, nv={model.nv} and a state of {nstate}")
            if np.any(model.actuator_actearly):
                raise ValueError(f"{RUNGE_KUTTA} needs each stage's force from that stage's activation: "
                                 f"actearly must be off")
        size = model.nq + model.nv + model.na
        self._start, self._slope = np.empty(size), np.empty(size)
        self._arrays = (data.qpos, data.qvel, data.act, data.qacc, data.act_dot)
        self.delta = float(model.opt.timestep)

    def compiled(self) -> tuple:
        """(substeps, Runge-Kutta or not, the model's timestep, the data's qpos, qvel, act, qacc, act_dot, two
        scratch buffers): `step_arm`'s `stepping`."""
        return (self.substeps, self.runge_kutta, self.delta, *self._arrays, self._start, self._slope)


def substeps_per_sample(model: mujoco.MjModel, period: float) -> int:
    """How many of the model's physics steps make one sampling period of `period` s (`ModelOptions.substeps`).

    Raises:
        ValueError: the period is not a whole number of the model's timesteps.
    """
    substeps = round(period / model.opt.timestep)
    if substeps < 1 or abs(substeps * model.opt.timestep - period) > 1e-9 * period:
        raise ValueError(f"the sampling period {period} s is not a whole number of the model's timestep "
                         f"{model.opt.timestep} s")
    return substeps


def check_step_memory(model: mujoco.MjModel) -> None:
    """Raise, here in Python, if a step of `model` could fail inside the compiled loop (see the module docs).

    The one MuJoCo error a valid model meets while stepping is the stack overflowing its arena
    (`mj_stackAlloc`), and the memory a step needs grows with its constraints. Without contacts and
    tendon limits, the only constraints that come and go are the joint limits, so the step with every
    joint beyond its upper limit needs the most. It is taken here through the bindings, which raise
    `mujoco.FatalError` where the loop would end the process; and it must keep all its constraints
    (MuJoCo drops them, with a warning, when they do not fit, which would change the physics).

    Raises:
        ValueError: the model has contacts or limited tendons, or its memory cannot hold that step.
    """
    log_mujoco_warnings()
    limited_tendons = model.ntendon and np.any(model.tendon_limited)
    if not model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT or limited_tendons:
        raise ValueError("the compiled servo loop needs a model whose constraints are bounded by its joint limits: "
                         "contacts disabled (<flag contact=\"disable\"/>) and no limited tendons")
    data = mujoco.MjData(model)
    slides = (model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE) | (model.jnt_type == mujoco.mjtJoint.mjJNT_SLIDE)
    for joint in np.flatnonzero(model.jnt_limited.astype(bool) & slides):
        data.qpos[model.jnt_qposadr[joint]] = model.jnt_range[joint, 1] + 1.0
    try:
        mujoco.mj_step(model, data)
    except mujoco.FatalError as err:
        raise ValueError(f"the model's memory ({model.narena} bytes of arena) cannot hold its largest step "
                         f"(every joint limit active): {str(err).strip()}; give it more (<size memory=...>)") from None
    full = data.warning[mujoco.mjtWarning.mjWARN_CNSTRFULL].number
    if full:
        raise ValueError(f"the model's memory ({model.narena} bytes of arena) cannot hold the constraints of its "
                         f"largest step (every joint limit active); give it more (<size memory=...>)")


_BINDINGS_CHECK_MODEL = """
<mujoco>
  <option timestep="0.001"><flag contact="disable" warmstart="disable"/></option>
  <worldbody>
    <body><joint name="a" axis="0 1 0" range="-1 1" damping="0.1" frictionloss="0.01"/>
      <geom type="capsule" size="0.02" fromto="0 0 0 0.3 0 0"/>
      <body pos="0.3 0 0"><joint axis="0 1 0"/><geom type="capsule" size="0.02" fromto="0 0 0 0.2 0 0"/></body>
    </body>
  </worldbody>
  <actuator><motor joint="a"/></actuator>
</mujoco>
"""


def _check_bindings() -> None:
    """The private `_address` of the bindings' MjModel and MjData still points at MuJoCo's structs: a known
    step through this module's calls equals the bindings' own `mj_step` bit for bit."""
    model = mujoco.MjModel.from_xml_string(_BINDINGS_CHECK_MODEL)
    ours, theirs = mujoco.MjData(model), mujoco.MjData(model)
    addresses = [getattr(model, "_address", None), getattr(ours, "_address", None)]
    problem = None
    if not all(isinstance(a, int) and a for a in addresses):
        problem = "MjModel._address or MjData._address is gone"
    elif _mj_state_size(addresses[0], _FULLPHYSICS) != mujoco.mj_stateSize(model, STATE_SPEC):
        problem = "MjModel._address does not point at the model"
    else:
        for data in (ours, theirs):
            data.qpos[:] = 0.4, -0.3
            data.ctrl[:] = 0.7
        mujoco.mj_step(model, theirs)
        _mj_step(addresses[0], addresses[1])
        state = [np.empty(mujoco.mj_stateSize(model, STATE_SPEC)) for _ in range(2)]
        mujoco.mj_getState(model, theirs, state[0], STATE_SPEC)
        _mj_get_state(addresses[0], addresses[1], state[1].ctypes.data, _FULLPHYSICS)
        if state[0].tobytes() != state[1].tobytes():
            problem = "a step through MjData._address differs from mujoco.mj_step"
    if problem is not None:
        raise ImportError(f"mujoco {mujoco.__version__}: {problem}, so the digital servo's compiled loop cannot "
                          f"run with these bindings (tested with mujoco {', '.join(TESTED_MUJOCO)})")


_check_bindings()
