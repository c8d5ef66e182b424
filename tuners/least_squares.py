"""Gauss-Newton in a trust region, for objectives that are sums of squares, with restarts.

An objective f(x) = ||r(x)||² (the PUMA's ITSE: one residual t_k·e_j(k) per
joint and sample) is minimized by linearizing r: from a point x and the
Jacobian J of r there, the step p minimizes the Gauss-Newton model
||r + J·p||² within the box and a trust region ||p||∞ <= Δ. The method is
written out here rather than run through `scipy.optimize.least_squares`,
because that solver asks for one residual vector at a time and keeps every
residual and the m x d Jacobian itself, while here

* **the Jacobian is one batch**: x and its d forward-difference neighbours
  x + s_i·e_i (central differences: x ± s_i·e_i) are a single
  `Problem.evaluate_residuals` call, which the episode engine runs in
  parallel; the batch counts all its d + 1 evaluations. After an accepted
  step, x is the trial point the previous batch evaluated: the batch then
  holds the neighbours only, and x's inner products with them come from the
  residuals the problem kept (`evaluate_residuals(..., against=x)`), so no
  point is evaluated twice (d evaluations per Jacobian, not d + 1);
* **only inner products are kept**: the batch's Gram matrix G = R·Rᵀ of its
  residual vectors gives M = Tᵀ·G·T, the Gram matrix of [J, r] (T holds the
  difference quotients' coefficients), which is all the model needs:
  ||r + J·p||² = [p; 1]ᵀ·M·[p; 1]. So neither memory nor the checkpoint
  grows with the number of residuals, and a resumed run replays the batches'
  Gram matrices bit for bit. The model is handed to SciPy as the equivalent
  (d + 1)-row least-squares problem A·p ≈ b with AᵀA = JᵀJ, Aᵀb = -Jᵀr
  (from M's eigendecomposition);
* **the step respects a constraint**: `Problem.constraints` (cheap, no
  evaluation; the hardware preset's Ms bound) must hold at every point sent
  to the objective, the trial steps and the difference neighbours alike. The
  box-bounded model step is `scipy.optimize.lsq_linear` (BVLS, exact); if it
  breaks the constraint, `constrained_step` says what happens:
  "subproblem" minimizes the same model under the constraint itself,
  nonlinear (SLSQP within box and trust region, the constraint's Jacobian by
  one batch of forward differences of the cheap constraint per SLSQP
  iteration), so a step can follow a curved bound such as Ms = 2 instead of
  stalling on it; an answer SLSQP's tolerance left outside is shortened until
  it is feasible; "backtrack" shortens the box-bounded step until it is
  feasible. A difference
  neighbour that breaks the constraint or leaves the box is taken on the
  other side, then at a quarter and a sixteenth of the step; a coordinate
  with no feasible neighbour is held fixed for that step.

Trust region (the textbook rules, Nocedal & Wright ch. 4, in the ∞-norm so
that box ∩ region is a box): a step is accepted if it lowers f (ρ > 1e-4, ρ
the actual over the predicted decrease); then Δ doubles if ρ > 0.75 and the
step reached the region's edge, and is halved if ρ < 0.25; a rejected step
sets Δ to a quarter of its length. A descent ends when Δ falls below
`min_radius` or the model predicts a decrease below `ftol`·f; then the method
restarts from a point drawn about the best point so far (normal, σ =
`restart_sigma` in unit-cube units, clipped to the box, redrawn until it
satisfies the constraint), so a run uses all of its budget. The first descent
starts, with a loop model that carries an Ms bound (`minimize(loops=...)`),
from the MIGO design (`tuners.migo`, `start`) under a bound `start_margin`
(2%) inside the problem's, else from x0. At the design itself kp and kd are
stationary for Ms (the largest ki), so every neighbour of theirs breaks the
bound and the first Jacobian would lack their columns: a descent from there
stays at the design on those joints (hardware circle, seeds 1-4: 1.023·f_best
after 1,500 episodes), while from 2% inside it reaches 1.01·f_best in 53
episodes (docs/tuners.md).

Coordinates are the unit cube's (`tuners.space`): for the PID box, log-gains,
so a difference step of s multiplies a gain by (upper/lower)^s.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from tuners.migo import MIGO
from tuners.validation import check_choice, check_number, check_positive

if TYPE_CHECKING:
    from tuners.problem import Problem

ACCEPT = 1e-4
"""A step is accepted when its actual decrease is at least this share of the predicted one."""
NEIGHBOUR_SHRINK = (1.0, 0.25, 0.0625)
"""Difference steps tried, as shares of `diff_step`, when a neighbour leaves the box or the feasible set."""
BACKTRACKS = 40
"""Shortenings of a step (by `BACKTRACK_FACTOR` each) before a constrained step gives up (the region shrinks)."""
BACKTRACK_FACTOR = 0.8
SUBPROBLEM_ITERATIONS = 30
"""SLSQP iterations of a constrained step at most (each costs one batch of d + 1 constraint values)."""
SUBPROBLEM_FTOL = 1e-10
"""SLSQP's tolerance on the model, which is scaled to 1 at the step's base: a relative decrease."""
CONSTRAINT_DELTA = 1e-6
"""Forward-difference step (unit cube) of the constraint's Jacobian."""
CONSTRAINT_MARGIN = 1e-6
"""The constraint is asked to hold with this margin inside SLSQP, whose answers may break it by its tolerance."""
RESTART_DRAWS = 200
"""Draws of a feasible restart point; σ shrinks by 2% per infeasible draw."""


@dataclass(frozen=True)
class LeastSquares:
    """Trust-region Gauss-Newton on residual objectives, with batched difference Jacobians and restarts."""

    diff_step: float = 1e-2
    """Difference step in unit-cube coordinates: where quantized residuals' forward and backward differences
    agree best (`benchmarks/bench_least_squares.py --steps`, docs/tuners.md)."""
    differences: str = "forward"
    """"forward" (d + 1 evaluations per Jacobian) or "central" (2d + 1)."""
    initial_radius: float = 0.25
    """Initial trust-region radius (∞-norm, unit cube), at the start and at each restart."""
    min_radius: float = 1e-6
    """A descent ends when the trust region is smaller than this."""
    ftol: float = 1e-10
    """A descent ends when the model predicts a decrease below ftol·f."""
    restart_sigma: float = 0.2
    """Spread of the restart points about the best point so far, unit cube."""
    constrained_step: str = "subproblem"
    """With a constraint: "subproblem" (SLSQP on the model under the exact constraint) or "backtrack"."""
    start: str = "migo"
    """"migo": the first descent starts from the MIGO design (`tuners.migo`) when the problem has a loop model
    with an Ms bound, where the optimum lies on the bound as MIGO's design does; else, and with "x0", from x0."""

    start_margin: float = 0.02
    """The MIGO start's Ms bound lies this share below the problem's, so that the first Jacobian has every column
    (at the design itself kp and kd break the bound both ways)."""

    name = "least-squares"
    deterministic = False
    block_scores = False
    residuals = True
    """The objective must return residuals (n, m) (`tuners.problem.Problem.evaluate_residuals`)."""

    def __post_init__(self) -> None:
        check_positive("diff_step", self.diff_step, "step in unit-cube coordinates")
        check_choice("differences", self.differences, ("forward", "central"))
        check_positive("initial_radius", self.initial_radius, "radius in unit-cube coordinates")
        check_positive("min_radius", self.min_radius, "radius in unit-cube coordinates")
        check_positive("ftol", self.ftol, "relative decrease")
        check_positive("restart_sigma", self.restart_sigma, "spread in unit-cube coordinates")
        check_choice("constrained_step", self.constrained_step, ("subproblem", "backtrack"))
        check_choice("start", self.start, ("migo", "x0"))
        check_number("start_margin", self.start_margin, minimum=0.0)
        if not self.start_margin < 1.0:
            raise ValueError(f"start_margin must be a share below 1 of the Ms bound, got {self.start_margin!r}")

    def run(self, problem: Problem, rng: np.random.Generator, x0: np.ndarray | None = None) -> None:
        x = np.full(problem.box.dim, 0.5) if x0 is None else np.asarray(x0, dtype=float)
        if self.start == "migo" and problem.loops is not None and problem.loops.bound is not None:
            x = MIGO().design(problem, problem.loops.bound * (1.0 - self.start_margin))[0]
        if not _feasible(problem, x[None])[0]:
            x = self._restart_point(problem, rng, x)
        while True:
            self._descend(problem, x)
            centre = x if problem.best_u is None else problem.best_u
            x = self._restart_point(problem, rng, centre)

    def _descend(self, problem: Problem, x: np.ndarray) -> None:
        """Trust-region Gauss-Newton from x until it converges (returns) or the budget ends (raises)."""
        radius = self.initial_radius
        f, M, free = self._linearize(problem, x)
        while np.isfinite(f):
            p = self._step(problem, x, M, free, radius)
            if p is None:
                return
            predicted = f - _model(M, p)
            if not predicted > self.ftol * f:
                return
            length = float(np.abs(p).max())
            trial = np.clip(x + p, 0.0, 1.0)
            if np.array_equal(trial, x):
                return  # a step below the coordinates' resolution: the descent has converged
            f_trial = problem.evaluate(trial[None])[0]
            problem.end_iteration()
            rho = (f - f_trial) / predicted
            if rho > ACCEPT:
                if rho > 0.75 and length > 0.99 * radius:
                    radius = min(2.0 * radius, 1.0)
                elif rho < 0.25:
                    radius = 0.5 * radius
                x = trial
                f, M, free = self._linearize(problem, x, f_trial)
            else:
                radius = 0.25 * length
                if radius < self.min_radius:
                    return

    def _linearize(self, problem: Problem, x: np.ndarray,
                   f_x: float | None = None) -> tuple[float, np.ndarray, np.ndarray]:
        """f(x), M (d + 1, d + 1) the Gram matrix of [J, r] at x, and which coordinates have a Jacobian column.

        `f_x`: x's value, when x was the previous batch's point: then the batch holds only its neighbours, and
        x's inner products with them come from the residuals the problem kept (no point is evaluated twice)."""
        d = len(x)
        steps = self._difference_steps(problem, x)
        central = np.zeros(d, dtype=bool)
        if self.differences == "central":
            backward = x - np.diag(steps)
            central = (steps != 0) & _inside(backward) & _feasible(problem, backward)
        forward_rows = np.flatnonzero(steps != 0)
        backward_rows = np.flatnonzero(central)
        neighbours = np.vstack([x + np.diag(steps)[forward_rows], x - np.diag(steps)[backward_rows]])
        U = np.vstack([x[None], neighbours])
        if f_x is None:
            values, gram = problem.evaluate_residuals(U)
            if len(values) < len(U):
                problem.exhausted()
        elif not len(neighbours):
            return f_x, np.zeros((d + 1, d + 1)), np.zeros(d, dtype=bool)
        else:
            found, cross = problem.evaluate_residuals(neighbours, against=x)
            if len(found) < len(neighbours):
                problem.exhausted()
            values = np.concatenate([[f_x], found])
            gram = np.empty((len(U), len(U)))
            gram[0, 0] = f_x
            gram[0, 1:] = gram[1:, 0] = cross[:, 0]
            gram[1:, 1:] = cross[:, 1:]
        problem.end_iteration()
        good = np.isfinite(values)
        T = np.zeros((len(U), d + 1))
        T[0, d] = 1.0
        free = np.zeros(d, dtype=bool)
        for k, j in enumerate(forward_rows, start=1):
            back = np.flatnonzero(backward_rows == j)
            if back.size and good[k] and good[1 + len(forward_rows) + back[0]]:
                T[k, j], T[1 + len(forward_rows) + back[0], j] = 0.5 / steps[j], -0.5 / steps[j]
            elif good[k]:
                T[k, j], T[0, j] = 1.0 / steps[j], -1.0 / steps[j]
            else:
                continue
            free[j] = True
        G = np.where(np.outer(good, good), gram, 0.0)
        return float(values[0]), T.T @ G @ T, free

    def _difference_steps(self, problem: Problem, x: np.ndarray) -> np.ndarray:
        """Signed steps (d,) with x + s_i·e_i inside the box and feasible; 0 where none of the tried ones is."""
        d = len(x)
        steps = np.zeros(d)
        for share in NEIGHBOUR_SHRINK:
            for sign in (1.0, -1.0):
                todo = steps == 0
                if not todo.any():
                    return steps
                trial = np.where(todo, sign * share * self.diff_step, 0.0)
                points = x + np.diag(trial)
                ok = todo & _inside(points) & _feasible(problem, points)
                steps[ok] = trial[ok]
        return steps

    def _step(self, problem: Problem, x: np.ndarray, M: np.ndarray, free: np.ndarray,
              radius: float) -> np.ndarray | None:
        """The model's minimizer within box, trust region and constraint (only `free` coordinates move)."""
        if not free.any():
            return None
        from scipy import optimize  # here, not at import: `import puma_env` reaches the tuners, and it costs 0.3 s

        A, b = _least_squares_form(M)
        lower = np.maximum(-x, -radius)[free]
        upper = np.minimum(1.0 - x, radius)[free]
        solution = optimize.lsq_linear(A[:, free], b, bounds=(lower, upper), method="bvls")
        p = np.zeros_like(x)
        p[free] = np.clip(solution.x, lower, upper)
        if _feasible(problem, (x + p)[None])[0]:
            return p
        if self.constrained_step == "subproblem":
            p = _constrained_step(problem, x, M, free, lower, upper)
        return _backtrack(problem, x, p)

    def _restart_point(self, problem: Problem, rng: np.random.Generator, centre: np.ndarray) -> np.ndarray:
        """A feasible point drawn about `centre` (which is returned if no draw is feasible)."""
        sigma = self.restart_sigma
        for _ in range(RESTART_DRAWS):
            x = np.clip(centre + sigma * rng.standard_normal(len(centre)), 0.0, 1.0)
            if _feasible(problem, x[None])[0]:
                return x
            sigma *= 0.98
        return centre.copy()


def _inside(points: np.ndarray) -> np.ndarray:
    return ((points >= 0.0) & (points <= 1.0)).all(axis=-1)


def _feasible(problem: Problem, points: np.ndarray) -> np.ndarray:
    return (problem.constraints(points) <= 0.0).all(axis=1)


def _model(M: np.ndarray, p: np.ndarray) -> float:
    """||r + J·p||² = [p; 1]ᵀ·M·[p; 1]."""
    z = np.append(p, 1.0)
    return float(z @ M @ z)


def _least_squares_form(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A (d + 1, d), b with ||A·p - b||² = [p; 1]ᵀ·M·[p; 1], from M = V·Λ·Vᵀ: [A, -b] = Λ^½·Vᵀ."""
    w, V = np.linalg.eigh(M)
    R = np.sqrt(np.clip(w, 0.0, None))[:, None] * V.T
    return R[:, :-1], -R[:, -1]


def _constrained_step(problem: Problem, x: np.ndarray, M: np.ndarray, free: np.ndarray, lower: np.ndarray,
                      upper: np.ndarray) -> np.ndarray:
    """The model's minimizer under the exact constraint: SLSQP on [q; 1]ᵀ·M·[q; 1] (the free coordinates' step q,
    within box and trust region) with c(x + q) <= -`CONSTRAINT_MARGIN` itself, its Jacobian by one batch of
    forward differences (`CONSTRAINT_DELTA`) at each point SLSQP asks about. Starts from q = 0 (x is feasible);
    the caller checks the answer and backtracks it if SLSQP's tolerance left it outside."""
    from scipy import optimize  # here, not at import (see LeastSquares._step)

    scale = max(M[-1, -1], np.finfo(float).tiny)
    H, g = M[:-1, :-1][np.ix_(free, free)] / scale, M[:-1, -1][free] / scale
    identity = np.eye(len(x))[free]
    values: dict[bytes, np.ndarray] = {}

    def point(q: np.ndarray) -> np.ndarray:
        at = x.copy()
        at[free] += q
        return at

    def constraint(q: np.ndarray) -> np.ndarray:
        """c(x + q) + margin (c,); the last few kept, for the Jacobian's base."""
        key = q.tobytes()
        if key not in values:
            if len(values) > 8:
                values.clear()
            values[key] = problem.constraints(point(q)[None])[0] + CONSTRAINT_MARGIN
        return values[key]

    def jacobian(q: np.ndarray) -> np.ndarray:
        """(c, free) by forward differences: one batch of constraint values."""
        return ((problem.constraints(point(q) + CONSTRAINT_DELTA * identity) + CONSTRAINT_MARGIN
                 - constraint(q)) / CONSTRAINT_DELTA).T

    solution = optimize.minimize(lambda q: q @ H @ q + 2.0 * g @ q + 1.0, np.zeros(free.sum()),
                                 jac=lambda q: 2.0 * (H @ q + g), method="SLSQP",
                                 bounds=optimize.Bounds(lower, upper),
                                 constraints={"type": "ineq", "fun": lambda q: -constraint(q),
                                              "jac": lambda q: -jacobian(q)},
                                 options={"maxiter": SUBPROBLEM_ITERATIONS, "ftol": SUBPROBLEM_FTOL})
    p = np.zeros_like(x)
    p[free] = np.clip(solution.x, lower, upper)
    return p


def _backtrack(problem: Problem, x: np.ndarray, p: np.ndarray) -> np.ndarray | None:
    """p shortened until x + p satisfies the constraint; None if it does not within `BACKTRACKS` shortenings."""
    for _ in range(BACKTRACKS):
        if _feasible(problem, (x + p)[None])[0]:
            return p
        p = BACKTRACK_FACTOR * p
    return None
