"""Disturbance torques on the joints.

The paper's disturbance (section IV), reading the two sines it prints without
a time argument as functions of t:

    D(t) = 7.5·sin(4.3575·t) + 3.5·sin(9.825·t) + 3.5·sin(2.7075·t) - 4.5   [N·m]

The paper does not say which joints feel it. By default it acts on every
joint (`DEFAULT_JOINTS`), the reading of "a disturbance torque D is applied"
that treats all six servo loops alike; `joints` selects others. Any function
of time can stand in for D: it maps times (n,) to torques (n,) (applied to
each selected joint) or (n, 6) (one column per joint, `joints` ignored).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from numbers import Integral

import numpy as np

from puma_env.model import params
from puma_env.model.checks import real_array, shown

DEFAULT_JOINTS = tuple(range(params.NJOINTS))
"""0-based indices of the joints the disturbance acts on by default: all six."""

Disturbance = bool | None | Callable[[np.ndarray], np.ndarray]


def paper_disturbance(t: np.ndarray) -> np.ndarray:
    """The paper's D(t), N·m, for times t in seconds."""
    t = np.asarray(t, dtype=float)
    return 7.5 * np.sin(4.3575 * t) + 3.5 * np.sin(9.825 * t) + 3.5 * np.sin(2.7075 * t) - 4.5


CHIRP_SWEEP = (0.5, 8.0, 6.0)
"""The step + chirp disturbance's sweep: from 0.5 Hz to 8 Hz over 6 s."""


def load_step_and_chirp(t: np.ndarray) -> np.ndarray:
    """N·m: a 6 N·m load step at t = 1 s plus a 3 N·m chirp sweeping 0.5 -> 8 Hz over 6 s (`CHIRP_SWEEP`).

    Unlike the paper's D(t) (three fixed sines around a -4.5 N·m offset) it
    hits the loops with a sudden load and a sweep through their bandwidth.
    """
    t = np.asarray(t, dtype=float)
    f0, f1, span = CHIRP_SWEEP
    phase = 2 * np.pi * (f0 * t + (f1 - f0) * t**2 / (2 * span))
    return 6.0 * (t >= 1.0) + 3.0 * np.sin(phase)


def check_joints(joints: Sequence[int]) -> tuple[int, ...]:
    """Distinct 0-based joint indices, at least one, as a tuple."""
    if (isinstance(joints, str | bytes) or not (isinstance(joints, Sequence) or np.ndim(joints) == 1)
            or not all(isinstance(j, Integral) and not isinstance(j, bool | np.bool_) for j in joints)):
        raise TypeError(f"disturbance_joints must be a sequence of joint indices in 0..5, got {shown(joints)}")
    joints = tuple(int(j) for j in joints)
    if not joints or any(not (0 <= j < params.NJOINTS) for j in joints) or len(set(joints)) != len(joints):
        raise ValueError(f"disturbance_joints must be distinct indices in 0..5, at least one, got {list(joints)}")
    return joints


def joint_torques(disturbance: Disturbance, t: np.ndarray, joints: Sequence[int] = DEFAULT_JOINTS) -> np.ndarray:
    """Disturbance torques (n, 6), N·m, at times t (n,).

    Args:
        disturbance: False/None (no disturbance), True (the paper's D), or a callable of time.
        t: sample times, s.
        joints: 0-based joints that feel a scalar disturbance.
    """
    t = np.asarray(t, dtype=float)
    out = np.zeros((len(t), params.NJOINTS))
    if disturbance is None or disturbance is False:
        return out
    joints = check_joints(joints)
    if disturbance is True:
        values = paper_disturbance(t)
    elif callable(disturbance):
        try:
            returned = disturbance(t)
        except Exception as err:
            raise ValueError(f"the disturbance callable failed: {type(err).__name__}: {err}") from err
        values = real_array("the disturbance callable's torques", returned)
    else:
        raise ValueError(f"disturbance must be True, False, None or a callable of time, got {disturbance!r}")
    if values.shape == (len(t), params.NJOINTS):
        out[:] = values
    elif values.shape == (len(t),):
        out[:, joints] = values[:, None]
    else:
        raise ValueError(f"a disturbance callable must return shape (n,) or (n, 6) for n = {len(t)} times, "
                         f"got {values.shape}")
    if not np.all(np.isfinite(out)):
        raise ValueError("the disturbance returned NaN or inf")
    return out
