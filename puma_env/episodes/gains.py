"""Untuned PID gains, the paper's search box, and the paper's Table I gains.

Untuned gains k0: pole placement on each joint's linearised motor-plus-inertia
model, the conventional starting point the paper's search box is built on.
Neglecting the inductance (L/R = 1..3 ms, fast against the loop) and the
coupling between joints, joint j obeys

    J·q̈ = b·E - a·q̇,   b = N·Km/R,   a = N²·Km·Ke/R + B·N²,

with J the joint's diagonal inertia M_jj(q) (rotor included) at the nominal
pose qn. With E = kp·e + ki·∫e + kd·ė the closed loop has the characteristic
polynomial J·s³ + (a + b·kd)·s² + b·kp·s + b·ki. We place a double pole at
-ω (the PD part, critically damped) and the integral's pole at -ω/8 (slow,
so the integral trims steady error without overshoot):

    kp = J·(ω² + 2·ω·ω/8)/b,   ki = J·ω²·(ω/8)/b,   kd = (J·(2ω + ω/8) - a)/b.

The motors' back-EMF already damps each joint at a/J = 35 rad/s (joint 1) to
about 95 rad/s (joints 3-6), so kd > 0 needs 2.125·ω > a/J. `UNTUNED_BANDWIDTH`
takes for each joint a round ω at least 15% above that minimum and no lower
than 30 rad/s.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from functools import cache
from pathlib import Path

import mujoco
import numpy as np

from puma_env.episodes.pid import GAIN_NAMES, check_gains
from puma_env.episodes.presets import BOX_FACTORS, GAIN_TYPES, check_preset
from puma_env.model import params
from puma_env.model.checks import shown
from puma_env.model.mjcf import build_mjcf

UNTUNED_BANDWIDTH = np.array([30.0, 50.0, 55.0, 60.0, 60.0, 60.0])
"""Closed-loop double-pole location ω per joint for the untuned gains, rad/s."""

INTEGRAL_POLE_RATIO = 8.0
"""The integral's closed-loop pole sits at -ω/8."""

TABLE1_GAINS = np.array([
    644.31, 738.38, 659.89, 1320.55, 1312.88, 1344.77,
    1978.01, 1803.18, 2457.19, 7179.15, 7289.25, 7971.69,
    14.03, 21.39, 10.13, 15.13, 15.19, 15.19,
])
"""The paper's GA-GPS gains (its Table I) in the order [kp1..6, ki1..6, kd1..6]."""


@cache
def joint_inertia(payload: float = 0.0, mass_scale: float = 1.0) -> np.ndarray:
    """Diagonal of M(q) at qn, rotor inertia included, kg·m², of the arm carrying `payload` kg at the tool with
    its links' masses scaled by `mass_scale` (read-only)."""
    model = mujoco.MjModel.from_xml_string(build_mjcf(friction=False, payload=payload, mass_scale=mass_scale))
    data = mujoco.MjData(model)
    data.qpos[:] = params.NAMED_POSES["qn"]
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    diagonal = np.diag(M).copy()
    diagonal.setflags(write=False)
    return diagonal


def nominal_inertia() -> np.ndarray:
    """Diagonal of M(q) at qn of the nominal arm (no payload), rotor inertia included, kg·m² (read-only)."""
    return joint_inertia()


def untuned_gains(preset: str = "paper") -> np.ndarray:
    """The 18 untuned gains k0 (V/rad, V/(rad·s), V·s/rad), pole placement at qn.

    Both presets start from the same rule: the hardware preset's servo changes
    what the loop sees, not the plant the rule is built on, and its k0 keeps
    every joint's Ms below the hardware bound (tests/test_hardware.py).
    """
    check_preset(preset)
    J = nominal_inertia()
    w = UNTUNED_BANDWIDTH
    wi = w / INTEGRAL_POLE_RATIO
    b = np.array([m.N * m.Km / m.R for m in params.MOTORS])
    a = np.array([m.N**2 * m.Km * m.Ke / m.R for m in params.MOTORS]) + params.VISCOUS
    return np.concatenate([J * (w**2 + 2 * w * wi) / b, J * w**2 * wi / b, (J * (2 * w + wi) - a) / b])


def box_factors(preset: str = "paper") -> tuple[np.ndarray, np.ndarray]:
    """Per gain (18,), the factors (below, above) of the preset's box [k0/below, above·k0] (`presets.BOX_FACTORS`)."""
    factors = BOX_FACTORS[check_preset(preset)]
    below, above = (np.repeat([factors[t][side] for t in GAIN_TYPES], params.NJOINTS) for side in (0, 1))
    return below, above


def gain_bounds(preset: str = "paper") -> tuple[np.ndarray, np.ndarray]:
    """The preset's search box, each (18,): [k0/below, above·k0] per gain type (`presets.BOX_FACTORS`), for the
    paper [k0/3, 3·k0], for the hardware preset as far up as the Ms bound reaches."""
    k0 = untuned_gains(preset)
    below, above = box_factors(preset)
    return k0 / below, k0 * above

TUNED_GAINS_DIR = Path(__file__).with_name("tuned_gains")
"""Package data: per preset, `<preset>.json` holds its best committed tuned gains (key "gains") and their
provenance, and `<preset>-dob.json` the gains tuned with the feedforward and the disturbance observer."""


def tuned_gains_file(preset: str = "paper", observer: bool = False) -> Path:
    """The file of the preset's shipped tuned gains: the PID's, or with `observer` those tuned with the
    feedforward and the disturbance observer ("dob", `puma_env.episodes.observer`)."""
    check_preset(preset)
    return TUNED_GAINS_DIR / f"{preset}{'-dob' if observer else ''}.json"


def tuned_gains(preset: str = "paper", observer: bool = False) -> np.ndarray:
    """The preset's best committed tuned gains (18,), shipped with the package (with `observer`, the set tuned
    with the disturbance observer); their source is in the JSON file."""
    return check_gains(np.asarray(json.loads(tuned_gains_file(preset, observer).read_text())["gains"]))[0]


def tuned_itse(preset: str = "paper", observer: bool = False) -> dict[str, float]:
    """The ITSE the preset's shipped tuned gains score on each of the paper's four scenarios (whole paths), as
    their file records it: {"circle": ..., "circle+D": ..., "butterfly": ..., "butterfly+D": ...} (the observer's
    set with the feedforward and the observer on)."""
    return json.loads(tuned_gains_file(preset, observer).read_text())["itse"]


def check_gains_spec(spec: object, allowed: str) -> str | os.PathLike:
    """A gains spec is a name or a path; `allowed` lists the names the caller takes besides a file."""
    if not isinstance(spec, str | os.PathLike):
        raise TypeError(f"gains must be {allowed} or an existing gains.json file, got {shown(spec)}")
    return spec


def load_gains(spec: str | os.PathLike, preset: str = "paper", observer: str | None = None) -> np.ndarray:
    """Gains from 'untuned' (the preset's k0), 'tuned' (`tuned_gains`: for an episode with a disturbance observer
    `observer` "dob" or "dob:WQ", the set tuned with it), 'table1' or a gains.json file of `tune`."""
    allowed = "'untuned', 'tuned', 'table1'"
    if check_gains_spec(spec, allowed) == "untuned":
        return untuned_gains(preset)
    if spec == "tuned":
        return tuned_gains(preset, observer=isinstance(observer, str) and observer.startswith("dob"))
    if spec == "table1":
        return TABLE1_GAINS.copy()
    return read_gains_file(existing_gains_file(spec, allowed), len(GAIN_NAMES), check_gains)


def existing_gains_file(spec: str | os.PathLike, allowed: str) -> Path:
    """The file a gains spec names; `allowed` lists the names the caller takes besides a file, for the
    message when `spec` names neither."""
    path = Path(check_gains_spec(spec, allowed))
    try:
        exists = bool(str(spec)) and path.exists()
    except (OSError, ValueError):  # a NUL byte or an over-long name: no file of that name can exist
        exists = False
    if not exists:
        raise ValueError(f"gains must be {allowed} or an existing gains.json file, got {str(spec)!r}")
    return path


def read_json_file(path: str | Path, what: str) -> object:
    """The JSON value a file holds (JSON only: reading it runs no code); every error is a ValueError naming the
    file, `what` saying what it is ("the gains file", "policy.json")."""
    try:
        return json.loads(Path(path).read_text())
    except UnicodeDecodeError:
        raise ValueError(f"{what} is not JSON text ({path})") from None
    except json.JSONDecodeError as err:
        raise ValueError(f"{what} is not valid JSON: {err.msg} at line {err.lineno} column {err.colno} "
                         f"({path})") from None
    except OSError as err:
        raise ValueError(f"cannot read {what}: {err.strerror} ({path})") from None


def read_gains_file(path: str | Path, count: int, check: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """The gain set under the key "gains" of a JSON file (`tune`'s gains.json, a policy's base_gains.json),
    checked by `check` (a controller's `check_gains`, `count` gains); every error is a ValueError that names
    the file and what it should hold."""
    data = read_json_file(path, "the gains file")
    try:
        gains = np.asarray(data["gains"], dtype=float)
    except (KeyError, TypeError, IndexError, ValueError):  # no such key, not an object, strings, ragged lists
        raise ValueError(f"the gains file has no list of {count} gains under the key \"gains\" ({path})") from None
    try:
        return check(gains)[0]
    except ValueError as err:
        raise ValueError(f"{err} ({path})") from None


RECORDED_TUNING = ("preset", "controller", "feedforward", "scenario")
"""What a run's gains.json records of the episode its gains were tuned on (`recorded_tuning`)."""


def recorded_tuning(spec: str) -> dict | None:
    """What a gains.json of `tune` says its gains were tuned under (the keys of `RECORDED_TUNING` it has), or
    None for a named gain set ('untuned', 'tuned', 'table1') or a file that records none of them.

    Raises:
        ValueError: the file's "scenario" is not an object (naming the file and the key).
    """
    if spec in ("untuned", "tuned", "table1"):
        return None
    data = read_json_file(spec, "the gains file")
    recorded = {key: data[key] for key in RECORDED_TUNING if isinstance(data, dict) and key in data}
    if not isinstance(recorded.get("scenario", {}), dict):
        raise ValueError(f"the gains file's \"scenario\" must be an object of episode options (as `tune` writes "
                         f"it), got {shown(recorded['scenario'])} ({spec})")
    return recorded or None
