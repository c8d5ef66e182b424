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

A drawn payload puts the payload's body in every arm's model, even at 0 kg
(all arms of one `mujoco.rollout` must have the same sizes), so its range may
start at 0; every other range but the phase's must lie above 0.

`MODEL_ERROR` is the range set that `puma560 train --randomize model-error`
names: the nominal model wrong in every way the robustness scenarios test.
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
MODEL_ERROR = {"payload": (0.0, 2.5), "mass_scale": (0.8, 1.2), "friction_scale": (0.8, 1.2),
               "disturbance_scale": (0.5, 1.5), "disturbance_phase": (0.0, 6.3)}
"""Model error to train under: a payload up to the PUMA's rated 2.5 kg, link masses and friction +-20%, the
disturbance's amplitude x0.5-1.5 and its time shift over one butterfly (6.3 s), so that D(t) cannot be learned by
heart from the time."""
UNITS = {"payload": "kg", "mass_scale": "x", "friction_scale": "x", "disturbance_scale": "x",
         "disturbance_phase": "s"}
"""The unit of each parameter, as the module docstring's table gives it ("x": a factor)."""
NAMED = {"model-error": MODEL_ERROR}
"""Range sets by name (`parse_randomize`)."""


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
            if name == "payload" and bounds[0] < 0:
                raise ValueError(f"randomize['payload'] must lie at or above 0 kg, got {spec[name]!r}")
            if name not in ("payload", "disturbance_phase") and bounds[0] <= 0:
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


def parse_randomize(text: str) -> dict[str, tuple[float, float]]:
    """A `randomize` option from its command-line form: a name of `NAMED`, or NAME=LOW:HIGH[,NAME=LOW:HIGH...].

    >>> parse_randomize("payload=0:2.5,mass_scale=0.8:1.2")
    {'payload': (0.0, 2.5), 'mass_scale': (0.8, 1.2)}
    """
    if text in NAMED:
        return dict(NAMED[text])
    allowed = f"{' or '.join(map(repr, NAMED))}, or NAME=LOW:HIGH[,...] with NAME one of {', '.join(PARAMETERS)}"
    spec: dict[str, tuple[float, float]] = {}
    for item in text.split(","):
        name, equals, bounds = item.partition("=")
        low, colon, high = bounds.partition(":")
        try:
            pair = (float(low), float(high))
        except ValueError:
            pair = None
        if not (equals and colon and pair) or name.strip() in spec:
            raise ValueError(f"randomize: {item!r} of {text!r} is not NAME=LOW:HIGH (or is repeated); allowed: "
                             f"{allowed}")
        spec[name.strip()] = pair
    return dict(Randomization.of(spec).ranges)
