"""Runtime to target (ERT, ECDF) on a synthetic set of runs whose answers are worked out by hand below."""

from types import SimpleNamespace

import numpy as np
import pytest

from tuners import IterationRecord
from tuners.runtime import (
    EPSILONS,
    Run,
    best_value,
    ecdf,
    ert,
    ert_per_target,
    hitting_evaluations,
    median_evaluations,
    targets,
)

# Three runs of one method. f_best = 2.0 (run A's last value), so the targets f_best·(1+ε) are
# 4.0, 2.2, 2.02 and 2.002.
#   A reaches 4.0 at 20 evaluations (best 4), 2.2 at 30 (best 2.1), 2.02 and 2.002 at 40 (best 2.0).
#   B reaches 4.0 at 30 (best 3.9) and nothing else: it fails after its budget of 30.
#   C never finds a finite value: it fails everything after its budget of 50 (it was given 50 and
#     stopped recording at 20).
RUN_A = Run(np.array([10, 20, 30, 40]), np.array([8.0, 4.0, 2.1, 2.0]), budget=40, label="A")
RUN_B = Run(np.array([10, 20, 30]), np.array([9.0, 5.0, 3.9]), budget=30, label="B")
RUN_C = Run(np.array([10, 20]), np.array([np.inf, np.inf]), budget=50, label="C")
RUNS = [RUN_A, RUN_B, RUN_C]


def test_targets_are_relative_to_the_best_value_any_run_found():
    assert best_value(RUNS) == 2.0
    np.testing.assert_allclose(targets(2.0), [4.0, 2.2, 2.02, 2.002], rtol=1e-15)
    assert EPSILONS == (1.0, 0.1, 0.01, 0.001)


def test_evaluations_to_each_target_with_failures_as_nan():
    hits = hitting_evaluations(RUNS, targets(2.0))
    expected = np.array([[20, 30, 40, 40],
                         [30, np.nan, np.nan, np.nan],
                         [np.nan, np.nan, np.nan, np.nan]])
    np.testing.assert_array_equal(hits, expected)


def test_ert_counts_the_failed_runs_budgets():
    # target 4.0: A 20 + B 30 solved, C's budget 50 added; 2 successes -> 100 / 2 = 50.
    # target 2.2: A 30 solved, B's 30 and C's 50 added; 1 success -> 110.
    # targets 2.02 and 2.002: A 40, plus 30 + 50 -> 120.
    np.testing.assert_array_equal(ert_per_target(RUNS, targets(2.0)), [50.0, 110.0, 120.0, 120.0])
    assert ert([np.nan, np.nan], [100, 200]) == np.inf
    assert ert([7.0], [10]) == 7.0


def test_ecdf_pools_run_target_pairs_over_every_pair():
    # 3 runs x 4 targets = 12 pairs; solved at 20 (A), 30 (A at 2.2, B at 4.0), 40 (A twice).
    x, fraction = ecdf(RUNS, targets(2.0))
    np.testing.assert_array_equal(x, [20, 30, 30, 40, 40])
    np.testing.assert_array_equal(fraction, np.array([1, 2, 3, 4, 5]) / 12)


def test_median_counts_a_failed_run_as_infinite():
    assert median_evaluations(RUNS, 4.0) == 30.0  # 20, 30, inf
    assert median_evaluations(RUNS, 2.2) == np.inf  # 30, inf, inf


def test_a_run_from_a_result_history_uses_its_last_count_as_budget():
    history = [IterationRecord(1, 12, 5.0, 6.0, 0.1), IterationRecord(2, 24, 3.0, 4.0, 0.2),
               IterationRecord(3, 36, 3.0, 3.5, 0.3)]
    run = Run.from_history(history, label="cma")
    assert run.budget == 36 and run.final == 3.0
    assert run.evaluations_to(3.0) == 24 and np.isnan(run.evaluations_to(2.9))
    assert Run.from_history(history, budget=100).budget == 100


@pytest.mark.parametrize(("make", "match"), [
    (lambda: Run(np.array([10, 5]), np.array([2.0, 1.0]), budget=10), "nfev must be non-decreasing"),
    (lambda: Run(np.array([10]), np.array([1.0, 2.0]), budget=10), "one entry per record"),
    (lambda: Run(np.array([10]), np.array([np.nan]), budget=10), "must not contain NaN"),
    (lambda: Run(np.array([10, 20]), np.array([2.0, 1.0]), budget=15), "budget 15 is below"),
    (lambda: targets(-1.0), "finite f_best >= 0"),
    (lambda: targets(np.inf), "finite f_best >= 0"),
    (lambda: targets(1.0, [-0.1]), "epsilons must be"),
    (lambda: ert([1.0, 2.0], [3.0]), "of one length"),
])
def test_bad_input_is_rejected_with_the_reason(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def _result(run):
    """A stand-in for a tuning Result: its history and its evaluation count."""
    history = [IterationRecord(i + 1, int(n), float(b), float("nan"), 0.0)
               for i, (n, b) in enumerate(zip(run.nfev, run.best, strict=True))]
    return SimpleNamespace(history=history, nfev=run.budget)


def test_report_rows_per_method_share_the_scenarios_f_best():
    from tuners.runtime_report import ert_header, ert_rows, markdown_table

    groups = {"circle": {"a": [_result(RUN_A), _result(RUN_B)], "b": [_result(RUN_C)]}}
    header = ert_header()
    assert header[4:8] == ["ERT ε=1", "ERT ε=0.1", "ERT ε=0.01", "ERT ε=0.001"]
    rows = ert_rows(groups)
    # Method a (runs A, B), f_best 2.0 from A: target 4.0: (20 + 30) / 2 = 25; 2.2: (30 + B's 30) / 1 = 60;
    # 2.02 and 2.002: (40 + 30) / 1 = 70; median episodes to 2.02 over (40, inf) = inf.
    assert rows[0] == ["circle", "a", 2, 2.0, 25.0, 60.0, 70.0, 70.0, np.inf]
    # Method b (run C) reaches nothing: ERT inf everywhere.
    assert rows[1] == ["circle", "b", 1, 2.0, np.inf, np.inf, np.inf, np.inf, np.inf]
    table = markdown_table(header, rows)
    assert table[0].startswith("| scenario | method | runs | f_best | ERT ε=1")
    assert table[3].endswith("| ∞ | ∞ | ∞ | ∞ | ∞ |")


def test_report_ecdf_figure_is_a_png_with_one_line_per_method(tmp_path):
    from tuners.runtime_report import ecdf_figure, write_ecdf

    groups = {"circle": {"a": [_result(RUN_A), _result(RUN_B)], "b": [_result(RUN_C)]}}
    figure = ecdf_figure(groups, "paper")
    (ax,) = figure.axes
    assert ax.get_xscale() == "log"
    assert [line.get_label() for line in ax.get_lines()] == ["a", "b"]
    # a: 8 pairs, solved at 20, 30, 30, 40, 40 -> the curve ends at 5/8; b never leaves 0.
    assert ax.get_lines()[0].get_ydata()[-1] == 5 / 8
    assert max(ax.get_lines()[1].get_ydata()) == 0
    path = write_ecdf(groups, "paper", tmp_path / "figures")
    assert path == tmp_path / "figures" / "ecdf_paper.png"
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
