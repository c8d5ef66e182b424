"""One benchmark problem: a counted batch objective over the PID's 18 gains, its box, start and constraint.

    with problem("hardware/circle") as p:
        values = p(X)              # X (n, 18) gains, or one point (18,): ITSE per point, inf if diverged/infeasible
        margins = p.constraint(X)  # (n, 6) Ms margins per joint, >= 0 feasible; no episode, not counted
        U = p.to_unit(X)           # the unit cube the shipped methods search (log gains), and back: p.from_unit(U)

One evaluation is one episode: every row of `p(X)` and of `p.residuals(X)` counts, infeasible rows too
(`evaluations`). Nothing public hands out an uncounted objective: the episode is private and the count is
read-only. Points are checked before any episode runs (`puma_env.benchmark.points`): a wrong shape, a NaN
or inf, or a point outside [lower, upper] is refused with a `ValueError` and counts nothing.

The constraint is the tuners' own Ms check (`puma_env.reproduction.tuning.ms_constraint`), negated so that a
margin >= 0 is feasible (SciPy's and nevergrad's sign): per joint 1/Ms - 1/bound for a stable loop and
-(1/bound + ρ - 1) for an unstable one (ρ the closed loop's spectral radius), finite everywhere. A point
with a negative margin on some joint breaks the bound: the episode is not run and its value is inf, as the
tuners see it (they rank such points by their violation, `VIOLATION_SCORE`; a benchmark value is the
ITSE or inf). The paper's problems have no bound: `constraint` returns (n, 0).
"""

from __future__ import annotations

from collections.abc import Mapping
from types import TracebackType

import numpy as np

from puma_env.benchmark.points import checked_points
from puma_env.benchmark.reference import best_known, target_values
from puma_env.benchmark.suite import problem_options
from puma_env.episodes.controllers import gain_names, untuned_gains
from puma_env.episodes.engine import Episode
from puma_env.reproduction.tuning import ms_constraint, search_box


def _read_only(array: np.ndarray) -> np.ndarray:
    array = np.array(array, dtype=float)
    array.flags.writeable = False
    return array


class BenchmarkProblem:
    """A named problem of the suite (see the module docs); build it with `puma_env.benchmark.problem`."""

    def __init__(self, name: str):
        self.name = name
        self.options: Mapping[str, object] = problem_options(name)
        preset = str(self.options["preset"])
        self._box = search_box(preset)
        self.lower = _read_only(self._box.lower)
        """Lower bounds of the gains, the preset's box (paper: [k0/3, 3·k0]; hardware: the box its Ms bound sets,
        docs/hardware.md), in V/rad, V/(rad·s) and V·s/rad."""
        self.upper = _read_only(self._box.upper)
        self.x0 = _read_only(untuned_gains("pid", preset))
        """k0, the untuned gains the shipped methods start from (the unit cube's centre under the paper preset)."""
        self.gain_names = gain_names("pid")
        known = best_known(name)
        self.f_best = known.value
        """The lowest ITSE known on the problem (`puma_env.benchmark.reference`)."""
        self.f_best_source = known.source
        self.targets = _read_only(target_values(self.f_best))
        """f_best·(1 + ε) for ε in `tuners.runtime.EPSILONS`."""
        self._episode: Episode | None = Episode(**self.options)
        self._margins = ms_constraint(self._episode)
        self.ms_bound = self._episode.options.ms_bound
        """The Ms bound of each joint's loop (None: no constraint)."""
        self._evaluations = 0

    @property
    def dimension(self) -> int:
        """18: kp, ki, kd of the six joints, in that order (`gain_names`)."""
        return self._box.dim

    @property
    def n_constraints(self) -> int:
        """Columns of `constraint`: 6 (one margin per joint) with an Ms bound, else 0."""
        return 0 if self._margins is None else len(self.gain_names) // 3

    @property
    def evaluations(self) -> int:
        """Episodes run so far through `__call__` and `residuals`, one per point."""
        return self._evaluations

    def to_unit(self, X: object) -> np.ndarray:
        """Unit-cube coordinates of gains: u = log(x / lower) / log(upper / lower), the shipped methods' map."""
        points, single = checked_points(X, self.lower, self.upper, self.gain_names)
        unit = self._box.to_unit(points)
        return unit[0] if single else unit

    def from_unit(self, U: object) -> np.ndarray:
        """Gains of unit-cube points u in [0, 1]: lower·(upper/lower)^u, clipped to the box (which the map's
        rounding can miss by an ulp at u = 0 or 1)."""
        unit, single = checked_points(U, np.zeros(self.dimension), np.ones(self.dimension), self.gain_names)
        gains = np.clip(self._box.from_unit(unit), self.lower, self.upper)
        return gains[0] if single else gains

    def constraint(self, X: object) -> np.ndarray:
        """Ms margins (n, 6) per joint, >= 0 where the joint meets the bound ((n, 0) without one); no episode,
        not counted. One point (18,) gives (6,)."""
        points, single = checked_points(X, self.lower, self.upper, self.gain_names)
        margins = np.zeros((len(points), 0)) if self._margins is None else -self._margins(points)
        return margins[0] if single else margins

    def __call__(self, X: object) -> np.ndarray | float:
        """ITSE of each point (n,), inf for a diverged episode or a point breaking the Ms bound; a float for one
        point (18,). Counts one evaluation per point."""
        points, single = checked_points(X, self.lower, self.upper, self.gain_names)
        values = self._run(points).itse
        return float(values[0]) if single else values

    def residuals(self, X: object) -> np.ndarray:
        """Weighted errors t_k·e_j(k) (n, 6·nsteps) of each point's episode, rad·s, whose sum of squares is its
        ITSE; a row of inf for a diverged or infeasible point. Counts one evaluation per point."""
        points, single = checked_points(X, self.lower, self.upper, self.gain_names)
        weighted = self._run(points, residuals=True).residuals
        flat = weighted.reshape(len(weighted), -1)
        return flat[0] if single else flat

    def _run(self, points: np.ndarray, residuals: bool = False):
        if self._episode is None:
            raise RuntimeError(f"the problem {self.name} is closed; open it again with problem({self.name!r})")
        result = self._episode.run(points, residuals=residuals)
        self._evaluations += len(points)
        return result

    def close(self) -> None:
        """Free the episode engine's threads and models (idempotent)."""
        if self._episode is not None:
            self._episode.close()
            self._episode = None

    def __enter__(self) -> BenchmarkProblem:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"<BenchmarkProblem {self.name}: dimension {self.dimension}, f_best {self.f_best:.6g}, "
                f"{self.evaluations} evaluations>")


def problem(name: str) -> BenchmarkProblem:
    """The named problem of the suite (`puma_env.benchmark.problems()` lists the names)."""
    return BenchmarkProblem(name)
