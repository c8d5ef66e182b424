"""Batched black-box optimizers: GA, SA, GPS, hybrids, CMA-ES, SciPy's and the peers (Optuna, nevergrad).

The objective takes a batch of points (n, d) and returns n values, or block
scores (n, b) whose row sums are the values, so a whole generation or poll
set is one call. This package knows nothing of robots;
`puma_env.reproduction.tuning` wires it to the episode engine.

Examples:
    >>> import numpy as np
    >>> from tuners import Box, minimize
    >>> box = Box(lower=np.full(18, -5.0), upper=np.full(18, 5.0))
    >>> result = minimize("ga", lambda X: (X**2).sum(axis=1), box, seed=1, max_iter=200)
    >>> result.nfev, round(result.fun, 2)
    (11403, 0.99)
"""

from tuners.checkpoint import CheckpointMismatch, InvalidCheckpoint, read_checkpoint
from tuners.external import CMAES, DifferentialEvolution, DualAnnealing
from tuners.ga import GA
from tuners.gps import GPS
from tuners.hybrid import Hybrid
from tuners.least_squares import LeastSquares
from tuners.loops import Loops
from tuners.method import Method
from tuners.migo import MIGO
from tuners.minimize import METHODS, make_method, minimize
from tuners.peers import NGOpt, Optuna
from tuners.per_joint import PerJoint
from tuners.problem import Budget, IterationRecord, Result
from tuners.sa import SA
from tuners.space import SCALE, Box

__all__ = [
    "CMAES",
    "GA",
    "GPS",
    "METHODS",
    "MIGO",
    "SA",
    "SCALE",
    "Box",
    "Budget",
    "CheckpointMismatch",
    "DifferentialEvolution",
    "DualAnnealing",
    "Hybrid",
    "InvalidCheckpoint",
    "IterationRecord",
    "LeastSquares",
    "Loops",
    "Method",
    "NGOpt",
    "Optuna",
    "PerJoint",
    "Result",
    "make_method",
    "minimize",
    "read_checkpoint",
]
