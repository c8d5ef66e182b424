"""Runtime to target in a report: an ERT table and an ECDF figure from tuning runs' histories.

Input: runs grouped by scenario and method, each a list of results (one per
seed) with a `history` of (nfev, best) records. Per scenario, f_best is the
best value any method's run found there (or a better value known from elsewhere, `known_best`: the shipped
tuned gains' ITSE), and the targets are f_best·(1 + ε)
for ε in `tuners.runtime.EPSILONS` (`tuners.runtime` computes the counts).
The table has one row per (scenario, method) and one ERT column per target;
the figure `figures/ecdf_<preset>.png` has one panel per scenario, one
curve per method: the fraction of (run, target) pairs solved against
episodes, on a log axis. The reproduction's report and the benchmark suite's
comparison both use it; it knows nothing of the robot.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tuners.runtime import EPSILONS, Run, best_value, ecdf, ert_per_target, median_evaluations, targets

MEDIAN_EPSILON = 0.01
"""The target of the table's median column: 1.01 x f_best."""

RunsByScenario = Mapping[str, Mapping[str, Sequence[object]]]
"""{scenario: {method: [result with .history, one per seed]}}."""
if TYPE_CHECKING:
    from matplotlib.figure import Figure

KnownBest = Mapping[str, float]
"""{scenario: the best ITSE known there apart from the runs}; a scenario it lacks takes the runs' best alone."""


def scenario_best(runs: Mapping[str, Sequence[Run]], scenario: str, known_best: KnownBest | None = None) -> float:
    """f_best of a scenario: the lowest best value of its runs, or the known best if that is lower."""
    found = best_value(r for method_runs in runs.values() for r in method_runs)
    return min(found, (known_best or {}).get(scenario, np.inf))


def runs_of(results: Sequence[object]) -> list[Run]:
    """`tuners.runtime.Run`s of results (their histories, each budget its evaluations)."""
    return [Run.from_history(r.history, budget=r.nfev) for r in results]


def ert_header(epsilons: Sequence[float] = EPSILONS) -> list[str]:
    """Column names of `ert_rows`."""
    return ["scenario", "method", "runs", "f_best", *(f"ERT ε={eps:g}" for eps in epsilons),
            f"median episodes to ε={MEDIAN_EPSILON:g}"]


def ert_rows(groups: RunsByScenario, epsilons: Sequence[float] = EPSILONS,
             known_best: KnownBest | None = None) -> list[list[object]]:
    """Rows (scenario, method, runs, f_best, ERT per target, median episodes to f_best·(1 + MEDIAN_EPSILON)).

    ERT and the median are in episodes, inf where no run (ERT) or not half of
    the runs (median) reached the target.
    """
    rows = []
    for scenario, methods in groups.items():
        runs = {method: runs_of(results) for method, results in methods.items()}
        f_best = scenario_best(runs, scenario, known_best)
        levels = targets(f_best, epsilons)
        median_target = targets(f_best, [MEDIAN_EPSILON])[0]
        for method, method_runs in runs.items():
            rows.append([scenario, method, len(method_runs), f_best, *ert_per_target(method_runs, levels),
                         median_evaluations(method_runs, median_target)])
    return rows


def markdown_table(header: list[str], rows: list[list[object]]) -> list[str]:
    """Markdown lines of a table; floats with 4 significant digits, inf as ∞."""
    def cell(value: object) -> str:
        if isinstance(value, float | np.floating):
            return "∞" if np.isinf(value) else f"{value:.4g}"
        return str(value)

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return lines


def ecdf_figure(groups: RunsByScenario, preset: str, epsilons: Sequence[float] = EPSILONS,
                known_best: KnownBest | None = None) -> Figure:
    """The ECDF of solved (run, target) pairs against episodes, one panel per scenario, one line per method
    (matplotlib imported here: the arithmetic above needs none)."""
    from matplotlib.figure import Figure

    scenarios = list(groups)
    fig = Figure(figsize=(4.2 * len(scenarios), 3.6), dpi=120)
    axes = fig.subplots(1, len(scenarios), squeeze=False)[0]
    for ax, scenario in zip(axes, scenarios, strict=True):
        runs = {method: runs_of(results) for method, results in groups[scenario].items()}
        f_best = scenario_best(runs, scenario, known_best)
        levels = targets(f_best, epsilons)
        for method, method_runs in runs.items():
            x, fraction = ecdf(method_runs, levels)
            budget = max(r.budget for r in method_runs)
            ax.step(np.concatenate([[1], x, [budget]]), np.concatenate([[0], fraction, fraction[-1:] if x.size
                                                                        else [0]]), where="post", label=method)
        ax.set_xscale("log")
        ax.set_ylim(0, 1.02)
        ax.set_xlabel("episodes")
        ax.set_title(f"{scenario} ({preset}): targets f_best·(1+ε), ε ∈ {{{', '.join(f'{e:g}' for e in epsilons)}}}",
                     fontsize=8)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("fraction of (run, target) pairs solved")
    axes[-1].legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return fig


def write_ecdf(groups: RunsByScenario, preset: str, figures: Path, known_best: KnownBest | None = None,
               name: str | None = None) -> Path:
    """`figures/<name>.png` (default ecdf_<preset>): the ECDF figure of `ecdf_figure`, written; its path."""
    figures.mkdir(parents=True, exist_ok=True)
    path = figures / f"{name or f'ecdf_{preset}'}.png"
    ecdf_figure(groups, preset, known_best=known_best).savefig(path)
    return path
