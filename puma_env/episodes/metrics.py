"""Episode scores: the paper's ITSE (eq. 7), ISEX and ISEY (eqs. 9-10), and companions.

With samples k = 1..n at t_k = k·h (the state after each 1 ms step) and
e_j(k) = q_ref,j(t_k) - q_j(t_k):

* ``itse`` = Σ_j Σ_k e_j(k)²·t_k², exactly eq. (7): no dt factor, t in seconds;
* ``itse_integral`` = h·itse, the integral ∫ Σ_j e_j² t² dt it approximates;
* ``ise`` = h·Σ_j Σ_k e_j(k)², the integral of squared joint error;
* ``isex`` = Σ_k (x_d(k) - x(k))², ``isey`` likewise (eqs. 9, 10, no dt),
  with (x, y) the tool position from the forward kinematics of the actual joints;
* ``residuals`` (only on request): the weighted errors t_k·e_j(k), (n, samples, 6), whose
  sum of squares is ``itse`` (to rounding: the engine sums e²·t² chunk by chunk), for
  least-squares tuners;
* ``max_joint_error`` (per joint) and ``max_cartesian_error`` (3-D tool
  position error), both over t >= `settle_time` so that the opening step
  (the arm starts at rest away from the path) does not mask the tracking;
  ``isex_settled`` and ``isey_settled`` are ISEX and ISEY over those samples.

A gain set that breaks a robustness constraint (`puma_env.episodes.robustness`)
is not simulated: it is ``violated``, every score is inf, and ``violation``
says by how much it misses the constraint (`robustness.bound_violation`).

A run whose state blows up is ``diverged``: a non-finite value, a joint speed
above `max_speed`, or MuJoCo's own divergence handling (which freezes the
rollout, so time stops increasing). Every score of a diverged run is inf.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from puma_env.model.kinematics import tool_position


@dataclass(frozen=True)
class EpisodeResult:
    """Scores of n episodes, one per gain set; arrays have leading dimension n."""

    itse: np.ndarray
    itse_per_joint: np.ndarray
    itse_integral: np.ndarray
    ise: np.ndarray
    isex: np.ndarray
    isey: np.ndarray
    max_joint_error: np.ndarray
    """(n, 6), rad."""
    max_cartesian_error: np.ndarray
    """(n,), m."""
    diverged: np.ndarray
    nsteps: int
    """1 ms steps (samples) per episode."""
    isex_settled: np.ndarray
    isey_settled: np.ndarray
    violated: np.ndarray
    """(n,) bool: the gain set breaks the episode's robustness constraint (not simulated)."""
    violation: np.ndarray
    """(n,) how far from satisfying the constraint (0 where it is satisfied or there is none)."""
    residuals: np.ndarray | None = None
    """(n, nsteps, 6) t_k·e_j(k), rad·s, if asked for (inf for a diverged or violated episode), else None."""


class MetricsAccumulator:
    """Accumulates scores over consecutive chunks of n episodes."""

    def __init__(self, n: int, timestep: float, settle_time: float, max_speed: float, residual_steps: int = 0):
        """`residual_steps` > 0 also keeps the weighted errors t_k·e_j(k) of that many samples (`residuals`)."""
        self.h = timestep
        self.settle_time = settle_time
        self.max_speed = max_speed
        self.itse = np.zeros((n, 6))
        self.ise = np.zeros(n)
        self.isex = np.zeros(n)
        self.isey = np.zeros(n)
        self.isex_settled = np.zeros(n)
        self.isey_settled = np.zeros(n)
        self.violated = np.zeros(n, dtype=bool)
        self.violation = np.zeros(n)
        self.max_joint = np.zeros((n, 6))
        self.max_cart = np.zeros(n)
        self.diverged = np.zeros(n, dtype=bool)
        self.nsteps = 0
        self.last_time = np.full(n, -np.inf)
        self.residuals = np.zeros((n, residual_steps, 6)) if residual_steps else None
        self.last_tool = np.full((n, 3), np.nan)
        """(n, 3) m: the tool position at each episode's last sample added (the step-wise views report it)."""

    def add(self, time: np.ndarray, q: np.ndarray, qvel: np.ndarray, t: np.ndarray,
            q_ref: np.ndarray, p_ref: np.ndarray, rows: np.ndarray | slice = slice(None)) -> None:
        """One chunk: simulated time, joints and velocities (k, m[, 6]) of episodes `rows`; reference at t (m,)."""
        with np.errstate(invalid="ignore", over="ignore"):
            finite = np.isfinite(q).all(axis=(1, 2)) & np.isfinite(qvel).all(axis=(1, 2))
            runaway = np.abs(qvel).max(axis=(1, 2)) > self.max_speed
            stalled = (np.diff(time, axis=1, prepend=self.last_time[rows, None]) <= 0).any(axis=1)
            self.diverged[rows] |= ~finite | runaway | stalled
            self.last_time[rows] = time[:, -1]

            e = q_ref[None] - q
            e2 = e**2
            self.itse[rows] += np.einsum("nmj,m->nj", e2, t**2)
            if self.residuals is not None:
                self.residuals[rows, self.nsteps : self.nsteps + len(t)] = e * t[:, None]
            self.ise[rows] += self.h * e2.sum(axis=(1, 2))
            tool = tool_position(q)
            self.last_tool[rows] = tool[:, -1]
            d = p_ref[None] - tool
            self.isex[rows] += (d[..., 0] ** 2).sum(axis=1)
            self.isey[rows] += (d[..., 1] ** 2).sum(axis=1)
            late = t >= self.settle_time
            if late.any():
                self.isex_settled[rows] += (d[:, late, 0] ** 2).sum(axis=1)
                self.isey_settled[rows] += (d[:, late, 1] ** 2).sum(axis=1)
                self.max_joint[rows] = np.maximum(self.max_joint[rows], np.abs(e[:, late]).max(axis=1))
                self.max_cart[rows] = np.maximum(self.max_cart[rows],
                                                 np.linalg.norm(d[:, late], axis=-1).max(axis=1))
        self.nsteps += len(t)

    def restart(self, rows: np.ndarray) -> None:
        """Zero the scores of episodes `rows` (bool mask or indices) for a new episode."""
        for scores in (self.itse, self.ise, self.isex, self.isey, self.isex_settled, self.isey_settled,
                       self.max_joint, self.max_cart):
            scores[rows] = 0.0
        self.diverged[rows] = False
        self.last_time[rows] = -np.inf

    def result(self) -> EpisodeResult:
        bad = self.diverged | self.violated
        itse_j = np.where(bad[:, None], np.inf, self.itse)
        itse = itse_j.sum(axis=1)

        def mask(x: np.ndarray) -> np.ndarray:
            return np.where(bad.reshape((-1,) + (1,) * (x.ndim - 1)), np.inf, x)

        return EpisodeResult(
            itse=itse,
            itse_per_joint=itse_j,
            itse_integral=self.h * itse,
            ise=mask(self.ise),
            isex=mask(self.isex),
            isey=mask(self.isey),
            max_joint_error=mask(self.max_joint),
            max_cartesian_error=mask(self.max_cart),
            diverged=self.diverged.copy(),
            nsteps=self.nsteps,
            isex_settled=mask(self.isex_settled),
            isey_settled=mask(self.isey_settled),
            violated=self.violated.copy(),
            violation=self.violation.copy(),
            residuals=None if self.residuals is None else mask(self.residuals),
        )
