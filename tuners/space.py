"""The box a tuner searches, and the scaled coordinates its step sizes live in.

Every method searches the unit cube u ∈ [0, 1]^d; `Box` maps it onto the
user's bounds, linearly or logarithmically. With `log=True` (positive bounds)
u = log(x / lower) / log(upper / lower), so equal steps in u are equal
*ratios* of x: for the paper's PID box [k0/3, 3·k0], u = 0.5 is k0 and a
step of 0.1 multiplies a gain by 3^0.2 = 1.25 whatever its magnitude.

Step and mesh sizes of SA and GPS are stated in `SCALE`d units s = 100·u, a
percentage of the box's width along each coordinate: GPS's initial mesh size
10 (the paper's) is a step of a tenth of the box, its maximum mesh size 100
the whole box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tuners.validation import check_flag, real_points

SCALE = 100.0
"""Scaled coordinates s = SCALE·u: 100 is the width of the box along any coordinate."""


@dataclass(frozen=True, eq=False)
class Box:
    """Bounds (d,) each, lower < upper; `log` maps the unit cube log-uniformly."""

    lower: np.ndarray
    upper: np.ndarray
    log: bool = False

    def __post_init__(self) -> None:
        lo = real_points("lower", self.lower)
        hi = real_points("upper", self.upper)
        check_flag("log", self.log)
        if lo.ndim != 1 or lo.shape != hi.shape or lo.size == 0:
            raise ValueError(f"bounds must be two 1-D arrays of one length, got shapes {lo.shape} and {hi.shape}")
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ValueError("bounds must be finite")
        if np.any(lo >= hi):
            i = int(np.argmax(lo >= hi))
            raise ValueError(f"every lower bound must be below its upper bound: coordinate {i} has "
                             f"[{lo[i]}, {hi[i]}]")
        if self.log and np.any(lo <= 0):
            raise ValueError("a logarithmic box needs positive lower bounds")
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    @property
    def dim(self) -> int:
        return self.lower.size

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        """Points x (..., d) in the user's units for unit-cube points u (..., d)."""
        u = np.asarray(u, dtype=float)
        if self.log:
            return self.lower * (self.upper / self.lower) ** u
        return self.lower + (self.upper - self.lower) * u

    def to_unit(self, x: np.ndarray) -> np.ndarray:
        """Unit-cube coordinates u of points x in the user's units."""
        x = np.asarray(x, dtype=float)
        if self.log:
            return np.log(x / self.lower) / np.log(self.upper / self.lower)
        return (x - self.lower) / (self.upper - self.lower)
