"""Stepping the digital servo's episodes in compiled code, through MuJoCo's C API.

The hardware preset's controller runs between 1 ms physics steps, so a
Python loop pays an interpreter round trip per step, as large as the physics
of a few arms. Here the whole loop, the servo law and `mj_step` for every
arm of a group, is one compiled call (`numba`, which calls MuJoCo's shared
library through `ctypes`) that releases the interpreter lock: a group costs
its physics, whatever its size.

Each step of each arm does what `mujoco.rollout` does for one step (and what
this loop replaced): load the arm's full physics state into the group's
`MjData`, zero the solver's warm start, load the controls, `mj_step`, save
the state. So an arm's trajectory does not depend on which arms share its
group, and matches rollout's bit for bit.

The library is the one the `mujoco` package loaded (its own file in the
package directory); pointers pass as integers of pointer width.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import mujoco
import numpy as np
from numba import njit

from puma_env.episodes.servo import ServoLaw, sample_law
from puma_env.episodes.setup import CONTROL_SPEC, STATE_SPEC, state_slices


def _library() -> ctypes.CDLL:
    folder = Path(mujoco.__file__).parent
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll"):
        found = sorted(folder.glob(pattern))
        if found:
            return ctypes.CDLL(str(found[0]))
    raise ImportError(f"MuJoCo's shared library is not in {folder}")


def _function(name: str, *argtypes: type) -> ctypes._CFuncPtr:
    function = getattr(_LIBRARY, name)
    function.argtypes = argtypes
    function.restype = None
    return function


_LIBRARY = _library()
_POINTER = ctypes.c_size_t
_mj_step = _function("mj_step", _POINTER, _POINTER)
_mj_set_state = _function("mj_setState", _POINTER, _POINTER, _POINTER, ctypes.c_int)
_mj_get_state = _function("mj_getState", _POINTER, _POINTER, _POINTER, ctypes.c_int)
_FULLPHYSICS = int(STATE_SPEC)
_WARMSTART = int(mujoco.mjtState.mjSTATE_WARMSTART)
_CONTROLS = int(CONTROL_SPEC)


@njit(nogil=True)  # not cached: the ctypes functions are addresses of this process
def _steps(model, data, states, controls, kept, keep, first, last, qpos, qvel, q_ref, qd_ref, joint_torque,
           disturbance_voltage, at_armature, warmstart, kp, ki, kd, integral, velocity, last_measurement, pending,
           extra, effects, constants, per_joint):
    """Steps first..last-1 of every arm in `states` (k, nstate), advanced in place; with `keep`, the state
    after each step into kept (k, last - first, nstate). `extra` (steps, 6), V, is added to the law's output
    at each step, for every arm (the feedforward)."""
    joints = kp.shape[1]
    for step in range(first, last):
        sample_law(states[:, qpos: qpos + joints], states[:, qvel: qvel + joints], q_ref[step: step + 1],
                   qd_ref[step: step + 1], extra[step: step + 1], kp, ki, kd, integral, velocity, last_measurement,
                   pending, controls[:, :joints], effects, constants, per_joint)
        for i in range(states.shape[0]):
            for j in range(joints):
                if at_armature:
                    controls[i, j] += disturbance_voltage[step, j]
                controls[i, joints + j] = joint_torque[step, j]
            row = states[i]
            _mj_set_state(model, data, row.ctypes.data, _FULLPHYSICS)
            _mj_set_state(model, data, warmstart.ctypes.data, _WARMSTART)
            _mj_set_state(model, data, controls[i].ctypes.data, _CONTROLS)
            _mj_step(model, data)
            _mj_get_state(model, data, row.ctypes.data, _FULLPHYSICS)
            if keep:
                kept[i, step - first] = row


def servo_steps(model: mujoco.MjModel, data: mujoco.MjData, law: ServoLaw, states: np.ndarray,
                controls: np.ndarray, start: int, stop: int, kept: np.ndarray | None, references: tuple) -> None:
    """Advance the arms of `states` (k, nstate, C-contiguous) through steps start..stop-1 under `law`.

    `controls` (k, 12) is the scratch buffer of one step's controls; `references` is (q_ref, qd_ref,
    joint_torque, disturbance_voltage, at_armature, feedforward), per step. `kept` (k, stop - start, nstate),
    if given, receives the state after each step.
    """
    q_ref, qd_ref, joint_torque, disturbance_voltage, at_armature, feedforward = references
    keep = kept is not None
    kept = kept if keep else np.empty((0, 0, states.shape[1]))
    qpos, qvel = state_slices(model)
    # The feedforward takes the place of the law's zero `extra`.
    kp, ki, kd, integral, velocity, last_measurement, pending, _, *settings = law.compiled_arguments()
    _steps(model._address, data._address, states, controls, kept, keep, start, stop, qpos.start, qvel.start, q_ref,
           qd_ref, joint_torque, disturbance_voltage, at_armature, np.zeros(model.nv), kp, ki, kd, integral, velocity,
           last_measurement, pending, feedforward, *settings)
