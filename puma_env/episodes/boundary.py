"""The simulated arm's stability boundary, found on episodes: raise one joint's loop gain until its fast mode grows.

The loop model (`puma_env.episodes.robustness`) gives each joint's gain margin: the factor on its (kp, ki, kd),
the others held, at which the linearized loops go unstable. This module measures the same factor on the
simulated arm itself, by bisection on circle episodes, so that the margin can be checked against the physics
and measured where the model does not reach: with Coulomb friction, the amplifier's limits and the encoder's
quantization on (`benchmarks/nonlinear_boundary.py`).

On the linear arm an episode is called unstable when the joint's fast mode grows (`fast_mode_grows`): the
second difference of its tracking error, a high-pass that the slow path and its tracking do not reach, carries
more energy over some later eighth of the episode than over the second (the first holds the start's
transient). A stable mode decays through every eighth; an unstable one grows until it diverges. On the arm with
its nonlinear effects the encoder's quantization keeps a floor of fast motion and the amplifier's limits hold a
growing mode in a limit cycle, so there the criterion is the size of the fast motion against the unscaled
gains' (`GROWTH`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from puma_env.episodes.engine import Episode, trace
from puma_env.episodes.robustness import scaled_loop

LINEAR = {"coulomb": False, "voltage_limit": None, "current_limit": None, "encoder_quantization": False,
          "ms_bound": None}
"""The episode options that make the simulated arm linear about the path (and run every gain set)."""
NONLINEAR = {"ms_bound": None}
"""The preset's own arm, its friction, limits and quantization as the preset has them, every gain set run."""
CRITERIA = ("fast-mode", "itse", "fast-energy")
GROWTH = 100.0
"""The "itse" and "fast-energy" criteria: an episode whose ITSE, or whose fast-mode energy over its second half,
exceeds 100 times the unscaled gains' counts as unstable."""


def fast_mode_energy(episode: Episode, gains: np.ndarray, joint: int) -> np.ndarray:
    """(8,) the energy of joint `joint`'s (0-5) fast mode, the second difference of its tracking error (rad²),
    over each eighth of `episode` with the gains (18,); inf where the trace is not finite."""
    traced = trace(episode, gains)
    fast = np.diff(traced.q_ref[:, joint] - traced.q[:, joint], 2)
    eighth = len(fast) // 8
    with np.errstate(over="ignore", invalid="ignore"):
        energy = np.array([np.sum(fast[k * eighth: (k + 1) * eighth] ** 2) for k in range(8)])
    return np.where(np.isfinite(energy), energy, np.inf)


def _grows(energy: np.ndarray) -> bool:
    return bool(not np.all(np.isfinite(energy)) or np.any(energy[2:] > energy[1]))


def fast_mode_grows(preset: str, gains: np.ndarray, joint: int, duration: float, **options: Any) -> bool:
    """Whether the fast mode of joint `joint` (0-5) grows in a circle episode of `duration` s of the gains
    (18,): its energy over a later eighth of the episode exceeds its energy over the second eighth, or the
    trace is not finite (`fast_mode_energy`). `options` are the episode's (e.g. `LINEAR`). A mode that diverges
    within the second eighth escapes it; `episode_boundary` checks the episode's own divergence as well."""
    with Episode(trajectory="circle", preset=preset, duration=duration, **options) as episode:
        return _grows(fast_mode_energy(episode, gains, joint))


def episode_boundary(preset: str, gains: np.ndarray, joint: int, low: float, high: float, duration: float,
                     criterion: str = "fast-mode", resolution: float = 1e-3, **options: Any) -> float:
    """The factor on joint `joint`'s loop gain at which a circle episode of `duration` s turns unstable, by
    bisection in [low, high] to a relative `resolution`. `criterion`: the episode diverges, or
    "fast-mode": the joint's fast mode grows (`fast_mode_grows`), the exact boundary of the linear arm;
    "itse": its ITSE exceeds `GROWTH` times the unscaled gains';
    "fast-energy": the fast mode's energy over the episode's second half exceeds `GROWTH` times the unscaled
    gains' (a limit cycle: on the arm with the amplifier's limits a growing mode saturates, and its ITSE may
    stay small).

    Raises:
        ValueError: an unknown criterion, or a bracket that holds no boundary (unstable at `low`, or stable at
            `high`).
    """
    if criterion not in CRITERIA:
        raise ValueError(f"criterion must be one of {', '.join(CRITERIA)}, got {criterion!r}")

    with Episode(trajectory="circle", preset=preset, duration=duration, **options) as episode:
        nominal = {"itse": float(episode.run(gains).itse[0]),
                   "fast-energy": float(fast_mode_energy(episode, gains, joint)[4:].sum())
                   if criterion == "fast-energy" else None}

        def unstable(factor: float) -> bool:
            scaled = scaled_loop(gains, joint, factor)[0]
            itse = float(episode.run(scaled).itse[0])
            if not np.isfinite(itse):
                return True
            if criterion == "itse":
                return itse > GROWTH * nominal["itse"]
            energy = fast_mode_energy(episode, scaled, joint)
            if criterion == "fast-energy":
                return float(energy[4:].sum()) > GROWTH * nominal["fast-energy"]
            return _grows(energy)

        at_low, at_high = unstable(low), unstable(high)
        if at_low or not at_high:
            raise ValueError(f"joint {joint + 1}: the bracket [{low:g}, {high:g}] holds no boundary (unstable "
                             f"{f'at {low:g}' if at_low else f'nowhere up to {high:g}'})")
        while high / low > 1.0 + resolution:
            middle = float(np.sqrt(low * high))
            low, high = (low, middle) if unstable(middle) else (middle, high)
    return float(np.sqrt(low * high))
