"""Episode presets: the paper's experiment, and the PUMA as its servo loop really sees it.

A preset is a bundle of episode options (`puma_env.episodes.engine.EpisodeOptions`)
plus its search box. Every option of the bundle can still be set on its own:
`Episode(preset="hardware", encoder_quantization=False)` is the hardware
preset without quantization, `Episode(control_delay=True)` the paper's
episode with the one-sample delay only.

* "paper" (the default): the reproduction, exactly as the paper sets it up.
  The PID sees the true joint state and acts within the sample; no limits;
  the arm starts at rest at q = 0, so the episode opens with a step; the
  search box is [k0/3, 3·k0].
* "hardware": the digital servo of `puma_env.episodes.servo` with every
  effect on (one-sample delay, encoder quantization, filtered derivative of
  the measured angle, ±40 V and current limits with anti-windup); the arm
  starts on the path (at the reference's first pose and velocity); the
  disturbance enters as a joint torque; each joint's loop must keep the
  maximum sensitivity Ms <= 2.0 (`puma_env.episodes.robustness`),
  and the search box (kp in [k0/30, 5·k0], ki in [k0/30, 200·k0], kd in
  [k0/30, 20·k0]) contains every gain set of a joint loop that keeps that
  bound, so the bound sets the optimum (`BOX_FACTORS`). docs/hardware.md
  gives the sources and the measurements.
"""

from __future__ import annotations

import numpy as np

AMPLIFIER_VOLTAGE_LIMIT = 40.0
"""±V of the hardware preset's amplifiers."""
AMPLIFIER_CURRENT_LIMIT = np.array([6.0, 6.0, 6.0, 3.0, 3.0, 3.0])
"""Armature current limit per motor, A, of the hardware preset's amplifiers (read-only: options share it)."""
AMPLIFIER_CURRENT_LIMIT.setflags(write=False)
DERIVATIVE_FILTER_TIME = 2.5e-3
"""T_f, s, of the hardware preset's derivative filter (`puma_env.episodes.servo`): its pole at 400 rad/s,
four times the fastest loop's crossover (about 100 rad/s), where it costs 14 degrees of phase, while it
divides the 0.1 rad/s velocity quantum of a raw 1 ms difference by 3.5."""
MS_BOUND = 2.0
"""The bound on each joint loop's maximum sensitivity (see `puma_env.episodes.robustness`)."""

DISTURBANCE_ENTRIES = ("joint", "motor_shaft", "armature_voltage")
"""Where D(t) enters: a torque on the joint (N·m), a torque on the motor shaft
(N·m, N·D at the joint), or a voltage added at the armature (D's value read as volts)."""

PRESET_OPTIONS: dict[str, dict[str, object]] = {
    "paper": {
        "control_delay": False,
        "encoder_quantization": False,
        "derivative_filter": None,
        "voltage_limit": None,
        "current_limit": None,
        "anti_windup": False,
        "start_on_path": False,
        "approach_time": 0.0,
        "disturbance_entry": "joint",
        "ms_bound": None,
    },
    "hardware": {
        "control_delay": True,
        "encoder_quantization": True,
        "derivative_filter": DERIVATIVE_FILTER_TIME,
        "voltage_limit": AMPLIFIER_VOLTAGE_LIMIT,
        "current_limit": AMPLIFIER_CURRENT_LIMIT,
        "anti_windup": True,
        "start_on_path": True,
        "approach_time": 0.0,
        "disturbance_entry": "joint",
        "ms_bound": MS_BOUND,
    },
}
PRESETS = tuple(PRESET_OPTIONS)

GAIN_TYPES = ("kp", "ki", "kd")
"""The PID's gain types, in the order of the 18-gain vector [kp1..kp6, ki1..ki6, kd1..kd6]."""

BOX_FACTORS: dict[str, dict[str, tuple[float, float]]] = {
    "paper": {"kp": (3.0, 3.0), "ki": (3.0, 3.0), "kd": (3.0, 3.0)},
    "hardware": {"kp": (30.0, 5.0), "ki": (30.0, 200.0), "kd": (30.0, 20.0)},
}
"""Each preset's search box per gain type: (below, above) puts every gain of the type in [k0/below, above·k0].

The paper's box is [k0/3, 3·k0]. The hardware preset's upper faces come from the Ms bound: over the gain
sets whose joint loops keep Ms <= 2, the largest kp, ki and kd of any joint are 4.59, 60.5 and 9.31·k0
(joints 1, 1 and 3, on the coupled loop model), each inside its face (u = 0.983, 0.86, 0.88 in the log box),
so the bound, not a face, stops a tuner going up; the faces were chosen on the decoupled model as the
smallest factors of the 1-2-5 series that left its extents at u <= 0.98. The lower
faces stay at k0/30: the feasible set reaches down to zero in ki and kd (a log box cannot contain it), and
the per-joint and least-squares optima keep every gain at u >= 0.67. docs/hardware.md derives them."""


def check_preset(preset: str) -> str:
    if not isinstance(preset, str) or preset not in PRESET_OPTIONS:
        raise ValueError(f"preset must be one of {', '.join(PRESETS)}, got {preset!r}")
    return preset

