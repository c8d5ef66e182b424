"""The episode's controllers and their gain vectors: the paper's PID (18 gains) and computed torque (12).

Everything that handles a gain vector without running it (the tuners' box and start, gains.json, the
command line) asks here, by the episode option `controller`, so that the vector's length and names come
from the controller.

Computed torque (`puma_env.episodes.computed_torque`, docs/episodes.md) makes every joint's error obey
ë + 2·ζ·ωn·ė + ωn²·e = 0 on the nominal model; its gains are per joint the natural frequency ωn (rad/s)
and the damping ratio ζ, [wn1..wn6, zeta1..zeta6]. Untuned: ωn the untuned PID's double-pole bandwidth
(`puma_env.episodes.gains.UNTUNED_BANDWIDTH`, 30-60 rad/s, safely below the 1 kHz sample and, on the
hardware preset, the derivative filter's 400 rad/s), ζ = 1 (critically damped: no overshoot). Box: each
gain within a factor `COMPUTED_TORQUE_BOX_FACTOR` = 3 of its untuned value, as the paper's box is for the
PID, on both presets.
"""

from __future__ import annotations

import os

import numpy as np

from puma_env.episodes import gains as pid_gains
from puma_env.episodes import pid
from puma_env.episodes.presets import check_preset
from puma_env.model import params
from puma_env.model.checks import real_array

CONTROLLERS = ("pid", "computed_torque")
"""Values of the episode option `controller`."""
COMPUTED_TORQUE_GAIN_NAMES = tuple(f"{kind}{j + 1}" for kind in ("wn", "zeta") for j in range(params.NJOINTS))
"""Computed torque's gain order: natural frequencies ωn (rad/s), then damping ratios ζ."""
UNTUNED_DAMPING = 1.0
"""ζ of the untuned computed torque: critically damped."""
COMPUTED_TORQUE_BOX_FACTOR = 3.0
"""Computed torque's search box: every gain in [g0/3, 3·g0], both presets."""


def check_controller(controller: str) -> str:
    if not isinstance(controller, str) or controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {', '.join(map(repr, CONTROLLERS))}, got {controller!r}")
    return controller


def gain_names(controller: str = "pid") -> tuple[str, ...]:
    return pid.GAIN_NAMES if check_controller(controller) == "pid" else COMPUTED_TORQUE_GAIN_NAMES


def untuned_gains(controller: str = "pid", preset: str = "paper") -> np.ndarray:
    """The controller's untuned gains: the PID's k0 (18,) or computed torque's (ωn0, ζ = 1) (12,)."""
    if check_controller(controller) == "pid":
        return pid_gains.untuned_gains(preset)
    check_preset(preset)
    return np.concatenate([pid_gains.UNTUNED_BANDWIDTH, np.full(params.NJOINTS, UNTUNED_DAMPING)])


def gain_bounds(controller: str = "pid", preset: str = "paper") -> tuple[np.ndarray, np.ndarray]:
    """The controller's search box under the preset, lower and upper bounds."""
    if check_controller(controller) == "pid":
        return pid_gains.gain_bounds(preset)
    g0 = untuned_gains(controller, preset)
    return g0 / COMPUTED_TORQUE_BOX_FACTOR, g0 * COMPUTED_TORQUE_BOX_FACTOR


def check_gains(gains: np.ndarray, controller: str = "pid") -> np.ndarray:
    """Validate a controller's gains; return them as an (n, ngains) float array.

    Raises:
        TypeError: values that are not real numbers (strings, None, complex, bools).
        ValueError: wrong shape, NaN, inf, or a gain that is not positive (named with its value).
    """
    if check_controller(controller) == "pid":
        return pid.check_gains(gains)
    names = COMPUTED_TORQUE_GAIN_NAMES
    g = real_array("computed-torque gains", gains)
    if g.ndim not in (1, 2) or g.shape[-1] != len(names) or g.size == 0:
        raise ValueError(f"computed-torque gains must have shape ({len(names)},) or (n, {len(names)}), n >= 1, "
                         f"in the order [wn1..wn6, zeta1..zeta6], got {g.shape}")
    g = np.atleast_2d(g)
    for mask, what in ((~np.isfinite(g), "finite"), (np.isfinite(g) & (g <= 0), "positive")):
        if np.any(mask):
            row, col = (int(i) for i in np.argwhere(mask)[0])
            raise ValueError(f"computed-torque gains must be {what}: gain set {row} has {names[col]} = {g[row, col]}")
    return g


def load_gains(spec: str | os.PathLike, preset: str = "paper", controller: str = "pid",
               observer: str | None = None) -> np.ndarray:
    """The controller's gains from 'untuned', a gains.json file written by `tune`, or (PID) 'tuned' (with the
    episode's `observer`: `puma_env.episodes.gains.load_gains`) or 'table1'."""
    if check_controller(controller) == "pid":
        return pid_gains.load_gains(spec, preset, observer)
    if pid_gains.check_gains_spec(spec, "'untuned'") == "untuned":
        return untuned_gains(controller, preset)
    path = pid_gains.existing_gains_file(spec, "'untuned'")
    return pid_gains.read_gains_file(path, len(gain_names(controller)), lambda g: check_gains(g, controller))
