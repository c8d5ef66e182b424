"""Figures scaled to what they show: the Cartesian error of a tuned controller, about a millimetre, is readable
beside the untuned centimetre."""

import itertools
from types import SimpleNamespace

import numpy as np

from puma_env.reproduction.figures import cartesian_tracking


def _circle_trace(error_m):
    """A circle tracked at a constant radial error (m): the error norm is exactly `error_m` throughout."""
    t = np.linspace(0.0, np.pi, 400)
    ref = np.column_stack([0.35 + 0.15 * np.cos(2 * t), 0.2 + 0.15 * np.sin(2 * t), np.full_like(t, 0.15)])
    tool = ref.copy()
    tool[:, 0] += error_m * np.cos(2 * t)
    tool[:, 1] += error_m * np.sin(2 * t)
    return SimpleNamespace(t=t, tool_ref=ref, tool=tool)


def test_the_error_norm_panels_show_a_millimetre_beside_a_centimetre(tmp_path):
    fig = cartesian_tracking({"untuned": _circle_trace(0.01), "tuned": _circle_trace(0.001)}, tmp_path / "c.png",
                             "test")
    assert (tmp_path / "c.png").read_bytes()[:4] == b"\x89PNG"
    paper_rows, norm_row = fig.axes[:4], fig.axes[4:]
    assert all(ax.get_ylim() == (-0.1, 0.1) for ax in paper_rows if ax.get_xlabel() == "t (s)"), \
        "the paper-style error panels keep Fig. 14's axis"
    assert len(norm_row) == 2
    for ax, expected_mm in zip(norm_row, (10.0, 1.0), strict=True):
        assert ax.get_yscale() == "log" and "mm" in ax.get_ylabel()
        np.testing.assert_allclose(ax.lines[0].get_ydata(), expected_mm, rtol=1e-9)
        low, high = ax.get_ylim()
        assert low < 1.0 and high > 10.0, "one scale, shared, on which both errors lie inside"


def _run(history):
    from tuners import Result
    from tuners.problem import IterationRecord

    records = [IterationRecord(i + 1, nfev, best, best, 0.0) for i, (nfev, best) in enumerate(history)]
    return Result(x=np.ones(18), fun=history[-1][1] if history else 7.0, nfev=history[-1][0] if history else 5,
                  nit=len(history), history=records, wall_time=0.0, message="evaluation budget exhausted",
                  method="m", seed=0)


def test_a_method_that_ran_no_iteration_is_a_panel_that_says_so(tmp_path):
    from puma_env.reproduction.figures import convergence_over_seeds, convergence_plot

    runs = {"iterated": [_run([(10, 4.0), (20, 2.0)]), _run([])], "idle": [_run([]), _run([])]}
    fig = convergence_over_seeds(runs, tmp_path / "c.png", "circle")
    assert (tmp_path / "c.png").read_bytes()[:4] == b"\x89PNG"
    iterated, idle = fig.axes[:2]
    assert not iterated.texts and iterated.lines, "a curve, over the runs that iterated"
    assert "min-max over 1 of 2 seeds" in [t.get_text() for t in iterated.get_legend().get_texts()]
    np.testing.assert_allclose(np.nanmax(iterated.lines[0].get_ydata()), 4.0)
    assert not idle.lines and idle.texts[0].get_text().startswith("no iteration"), "no curve"
    convergence_plot(_run([]), tmp_path / "one.png")
    assert (tmp_path / "one.png").read_bytes()[:4] == b"\x89PNG"


def test_a_method_of_one_episode_per_run_is_a_point_with_its_value(tmp_path):
    # MIGO: every run one episode; a band over a single episode would draw nothing.
    from puma_env.reproduction.figures import convergence_over_seeds

    fig = convergence_over_seeds({"migo": [_run([(1, 0.8446)])] * 5}, tmp_path / "c.png", "circle")
    ax = fig.axes[0]
    assert [(list(line.get_xdata()), list(line.get_ydata())) for line in ax.lines] == [([1], [0.8446])]
    assert [t.get_text() for t in ax.texts] == ["ITSE 0.8446"]


def _tick_labels(ax):
    low, high = ax.get_ylim()
    ticks = [t for t in ax.yaxis.get_major_ticks() + ax.yaxis.get_minor_ticks()
             if low <= t.get_loc() <= high and t.label1.get_visible() and t.label1.get_text()]
    return [t.label1.get_text() for t in ticks]


def test_a_converged_runs_log_axis_has_distinct_tick_labels(tmp_path):
    # The least-squares panel of the committed paper report: the best ITSE varies in its sixth digit only.
    from puma_env.reproduction.figures import convergence_over_seeds, convergence_plot

    history = [(10, 0.6935799), (50, 0.6935796), (200, 0.6935793), (600, 0.69357914)]
    wide = [(10, 7.0), (50, 2.0), (200, 0.7)]
    fig = convergence_over_seeds({"least-squares": [_run(history)], "ga": [_run(wide)]}, tmp_path / "c.png",
                                 "circle")
    for ax in fig.axes[:2]:
        labels = _tick_labels(ax)
        assert len(labels) >= 2 and len(set(labels)) == len(labels), labels
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "median best, 0.69357914 at the end" in legend, "the digits in which the run converged"
    convergence_plot(_run(history), tmp_path / "one.png")


def test_a_panels_labels_are_plain_numbers_that_do_not_overlap_and_its_legend_gives_the_end(tmp_path):
    # The GPS panel of a paper reproduction: 7.0 down to 0.709 (a decade) over 28,000 episodes, in a 4.2-inch panel.
    from puma_env.reproduction.figures import convergence_over_seeds

    history = [(1, 7.0), (500, 2.0), (2000, 0.72), (28000, 0.709041)]
    fig = convergence_over_seeds({"gps": [_run(history)]}, tmp_path / "c.png", "circle")
    ax = fig.axes[0]
    labels = _tick_labels(ax)
    assert len(labels) >= 3 and all(float(label) > 0 for label in labels), labels  # "2", not "2 x 10^0"
    assert "median best, 0.709 at the end" in [t.get_text() for t in ax.get_legend().get_texts()]
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    renderer = FigureCanvasAgg(fig).get_renderer()
    low, high = ax.get_xlim()
    boxes = sorted((t.label1.get_window_extent(renderer) for t in ax.xaxis.get_major_ticks()
                    if low <= t.get_loc() <= high and t.label1.get_text()), key=lambda box: box.x0)
    em = ax.xaxis.get_major_ticks()[0].label1.get_fontsize() * fig.dpi / 72  # px
    gaps = [right.x0 - left.x1 for left, right in itertools.pairwise(boxes)]
    assert len(boxes) >= 3 and min(gaps) >= 2 * em, f"x labels {gaps} px apart, where 2 em is {2 * em:.0f} px"


def test_the_table2_bars_keep_clear_of_their_legend_and_label_their_axis_in_plain_numbers(tmp_path):
    # butterfly+D of the paper report: the paper's ITSE near 1,600, this model's near 2, three decades.
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from puma_env.reproduction.figures import itse_bars

    scenarios = ("circle", "butterfly+D")
    ours = {"untuned": [7.19, 21.4], "ga": [0.77, 2.3], "gps": [0.709, 2.09], "table1": [3.27, 7.6]}
    paper = {"untuned": (1.78, 1617.0), "ga": (1.72, 1353.0), "gps": (0.26, 990.0)}
    fig = itse_bars(ours, paper, scenarios, tmp_path / "t.png")
    renderer = FigureCanvasAgg(fig).get_renderer()
    for ax in fig.axes:
        labels = _tick_labels(ax)
        assert len(labels) >= 2 and all(float(label) > 0 for label in labels), labels
    legend_ax = next(ax for ax in fig.axes if ax.get_legend() is not None)
    legend = legend_ax.get_legend().get_window_extent(renderer)
    assert not any(legend.overlaps(bar.get_window_extent(renderer)) for bar in legend_ax.patches), \
        "the legend covers a bar"
