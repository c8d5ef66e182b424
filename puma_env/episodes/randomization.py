"""Domain randomization of the step-wise episodes: the arm's and the disturbance's parameters drawn per reset.

An environment built with `randomize={"payload": (0.5, 2.5), "mass_scale": (0.8, 1.2)}`
draws, at every reset and from the environment's own `np_random`, each named
parameter uniformly from its (low, high) range, runs the episode with it and
reports it in `info`. Off by default: without `randomize` nothing is drawn and
every episode is the engine's.

| name | meaning | unit | nominal |
|---|---|---|---|
| "payload" | point mass at the tool (`ModelOptions.payload`) | kg | the option's value |
| "mass_scale" | factor on every link's mass and inertia (`ModelOptions.mass_scale`) | 1 | the option's value |
| "friction_scale" | factor on every friction term (`ModelOptions.friction_scale`) | 1 | the option's value |
| "disturbance_scale" | factor on the disturbance's amplitude: a·D(t + φ) | 1 | 1 |
| "disturbance_phase" | φ, the disturbance's time shift: a·D(t + φ) | s | 0 |

A drawn payload needs the payload body in every arm's model (all arms of
one `mujoco.rollout` must have the same sizes), so its range must lie above 0.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from puma_env.model.checks import real_array

MODEL_PARAMETERS = ("payload", "mass_scale", "friction_scale")
"""Randomized parameters that change the compiled model (it is rebuilt for the arm at its reset)."""
DISTURBANCE_PARAMETERS = ("disturbance_scale", "disturbance_phase")
"""Randomized parameters of the disturbance torque a·D(t + φ)."""
PARAMETERS = MODEL_PARAMETERS + DISTURBANCE_PARAMETERS


@dataclass(frozen=True)
class Randomization:
    """The (low, high) range of each randomized parameter (see the module docstring); the draw order is `PARAMETERS`."""

    ranges: dict[str, tuple[float, float]]

    @classmethod
    def of(cls, spec: Mapping[str, tuple[float, float]]) -> Randomization:
        """Validate a `randomize` option: names from `PARAMETERS`, finite ranges with low <= high."""
        if not isinstance(spec, Mapping):
            raise ValueError(f"randomize must be a mapping of parameter names to (low, high), got {spec!r}")
        unknown = sorted(map(str, set(spec) - set(PARAMETERS)))
        if unknown:
            raise ValueError(f"randomize: unknown parameters {', '.join(unknown)}; allowed: {', '.join(PARAMETERS)}")
        ranges = {}
        for name in PARAMETERS:
            if name not in spec:
                continue
            bounds = real_array(f"randomize[{name!r}]", spec[name])
            if bounds.shape != (2,) or not np.all(np.isfinite(bounds)) or bounds[0] > bounds[1]:
                raise ValueError(f"randomize[{name!r}] must be a finite (low, high) with low <= high, "
                                 f"got {spec[name]!r}")
            if name != "disturbance_phase" and bounds[0] <= 0:
                raise ValueError(f"randomize[{name!r}] must lie above 0, got {spec[name]!r}")
            ranges[name] = (float(bounds[0]), float(bounds[1]))
        return cls(ranges)

    @property
    def changes_model(self) -> bool:
        return any(name in self.ranges for name in MODEL_PARAMETERS)

    @property
    def changes_disturbance(self) -> bool:
        return any(name in self.ranges for name in DISTURBANCE_PARAMETERS)

    def draw(self, rng: np.random.Generator) -> dict[str, float]:
        """One episode's parameters, each uniform in its range, drawn from rng in the order of `PARAMETERS`."""
        return {name: float(rng.uniform(lo, hi)) for name, (lo, hi) in self.ranges.items()}
