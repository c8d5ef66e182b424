"""A model of the loops a point's gains close, for model-based methods (`tuners.migo`): robot-free, fed by the caller
the way residuals are."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from tuners.validation import check_number


@dataclass(frozen=True)
class Loops:
    """A model of the loops a point's gains close: each loop's maximum sensitivity, and the bound it must keep.

    `sensitivity` maps points (n, d) in the box's units to Ms (n, b), inf where a loop is unstable; cheap
    (no evaluation). `bound` is the problem's bound on Ms (None: none is imposed, and MIGO uses its own).

    Coupled loops, whose Ms each depend on every loop's coordinates, also give `around`: (a point (d,) in the
    box's units, the design's bound) to the `Loops` in which loop j's Ms depends on loop j's own coordinates
    alone, the others held at that point's (None: the loops are independent). Its Ms need only be exact up
    to the bound given (above it, any value above the bound will do).

    `names` name the b loops in messages (default "loop 1", "loop 2", ...).
    """

    sensitivity: Callable[[np.ndarray], np.ndarray]
    bound: float | None = None
    around: Callable[[np.ndarray, float], Loops] | None = None
    names: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        check_number("bound", self.bound, minimum=1.0, optional=True)
        if self.names is not None and not (isinstance(self.names, tuple)
                                           and all(isinstance(n, str) for n in self.names)):
            raise ValueError(f"names must be a tuple of strings or None, got {self.names!r}")

    def name(self, loop: int) -> str:
        """How messages name loop `loop` (0-based)."""
        return self.names[loop] if self.names is not None and loop < len(self.names) else f"loop {loop + 1}"
