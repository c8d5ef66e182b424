"""migo: the classical design on a loop model with a known answer and on the PUMA's joint loops (its Ms checked by
python-control on loops built here); what `minimize` asks of a method (a budget, the optional attributes)."""

import math

import numpy as np
import pytest

from tuners import MIGO, Box, Loops, minimize
from tuners.migo import MIGO_DEFAULT_BOUND


def _bowl_loops(bound):
    """Two loops, coordinates (kp1, kp2, ki1, ki2, kd1, kd2); loop j's "Ms" is 1 + ki·(1 + (kp - 3)² + (kd - 5)²)/4,
    so under Ms <= 2 the largest ki is 4/(1 + (kp - 3)² + (kd - 5)²): 4 at kp = 3, kd = 5."""
    def sensitivity(X):
        kp, ki, kd = X[:, 0:2], X[:, 2:4], X[:, 4:6]
        return 1.0 + ki * (1.0 + (kp - 3.0) ** 2 + (kd - 5.0) ** 2) / 4.0
    return Loops(sensitivity, bound)


BOWL_BOX = Box(np.full(6, 0.5), np.full(6, 10.0))


def test_migo_finds_the_largest_integral_gain_of_a_known_loop_model_with_one_evaluation():
    evaluated = []

    def objective(X):
        evaluated.append(X.copy())
        return (X**2).sum(axis=1)

    result = minimize("migo", objective, BOWL_BOX, loops=_bowl_loops(2.0))
    np.testing.assert_allclose(result.x, [3.0, 3.0, 4.0, 4.0, 5.0, 5.0], atol=2e-2)
    assert len(evaluated) == 1 and result.nfev == 1 and np.array_equal(evaluated[0][0], result.x)
    np.testing.assert_allclose(result.extra["ms"], 2.0, rtol=1e-4)
    assert max(result.extra["ms"]) <= 2.0 and result.extra["ms_bound"] == 2.0


def test_migo_without_a_bound_uses_its_default_and_clips_to_the_box():
    # Ms <= 3 would allow ki = 8 at the bowl's bottom: the box's face 10 does not stop it; a bound of 20 would
    # (ki = 76 > 10): then ki is the face and Ms stays below the bound.
    free = minimize(MIGO(bound=3.0), lambda X: X.sum(axis=1), BOWL_BOX, loops=_bowl_loops(None))
    np.testing.assert_allclose(free.x[2:4], 8.0, atol=2e-2)
    clipped = minimize(MIGO(bound=20.0), lambda X: X.sum(axis=1), BOWL_BOX, loops=_bowl_loops(None))
    np.testing.assert_array_equal(clipped.x[2:4], 10.0)
    assert max(clipped.extra["ms"]) <= 20.0
    default = minimize("migo", lambda X: X.sum(axis=1), BOWL_BOX, loops=_bowl_loops(None))
    assert default.extra["ms_bound"] == MIGO_DEFAULT_BOUND == 2.0


def test_migo_needs_a_loop_model():
    with pytest.raises(ValueError, match="migo designs on a model of the loops: give minimize loops="):
        minimize("migo", lambda X: X.sum(axis=1), BOWL_BOX)


def test_migo_on_the_hardware_joint_loops_puts_each_at_the_ms_bound_by_python_control():
    """The design's Ms, per joint with the other five closed, from the coupled arm built with python-control
    (`reference.coupled_loop`: the DH equations of motion, the delayed PID with its filtered derivative, a dense
    sweep): stable, at the preset's bound 2 within 1%, and not above it by more than the sweep's resolution."""
    from reference import coupled_loop

    from puma_env.episodes.engine import Episode
    from puma_env.episodes.presets import DERIVATIVE_FILTER_TIME, MS_BOUND
    from puma_env.model import params
    from puma_env.reproduction.tuning import loop_model, search_box

    with Episode(trajectory="circle", preset="hardware", duration=0.1) as episode:
        loops = loop_model(episode)
    result = minimize("migo", lambda X: X.sum(axis=1), search_box("hardware"), loops=loops)
    gains = result.x
    closed = coupled_loop.input_sensitivity(gains, True, DERIVATIVE_FILTER_TIME)
    assert np.abs(closed.poles()).max() < 1.0, "the arm's loops are unstable"
    omega = np.geomspace(1e-2, math.pi / params.TIMESTEP, 40000)
    ms = np.abs(coupled_loop.responses(gains, True, DERIVATIVE_FILTER_TIME, omega)[0]).max(axis=1)
    np.testing.assert_allclose(ms, MS_BOUND, rtol=1e-2)
    assert np.all(ms <= MS_BOUND * (1 + 1e-3)), ms


def test_migo_refuses_a_bound_no_gains_in_the_box_keep_naming_each_loop_and_its_lowest_ms():
    """The bowl's Ms is 1 + ki·(1 + (kp - 3)² + (kd - 5)²)/4 >= 1 + 0.5/4 = 1.125 in the box (ki >= 0.5):
    under a bound 1.1 no point keeps it, and the lowest Ms the search finds is that minimum."""
    with pytest.raises(ValueError, match=r"migo: no gains in the box keep Ms <= 1.1 on loop 1 \(lowest Ms found "
                                         r"1.125\), loop 2 \(lowest Ms found 1.125\)"):
        minimize("migo", lambda X: X.sum(axis=1), BOWL_BOX, loops=_bowl_loops(1.1))
    named = Loops(_bowl_loops(None).sensitivity, 1.1, names=("joint 1", "joint 2"))
    with pytest.raises(ValueError, match=r"on joint 1 \(lowest Ms found 1.125\), joint 2"):
        minimize("migo", lambda X: X.sum(axis=1), BOWL_BOX, loops=named)


def test_migo_on_the_puma_refuses_a_bound_below_what_the_box_reaches_in_one_line(capsys):
    from puma_env.cli import main

    with pytest.raises(SystemExit) as stop:
        main(["tune", "--method", "migo", "--preset", "hardware", "--duration", "0.3", "--option", "ms_bound=1.01",
              "--quiet"])
    printed = capsys.readouterr()
    assert stop.value.code == 1 and "on every loop" not in printed.out
    lines = printed.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("puma560: error: migo: no gains in the box keep Ms <= 1.01 on "
                                                   "joint 1 (lowest Ms found ")
    found = [float(x) for x in lines[0].split("lowest Ms found ")[1:] for x in [x.split(")")[0]]]
    assert len(found) == 6 and all(1.01 < ms < 2.0 for ms in found)


def test_migo_over_a_scenario_set_keeps_the_tightest_bound_of_its_scenarios():
    """Two scenarios, bounds 2 and 1.6: the design keeps 1.6 on every joint of both, by each scenario's own loops."""
    from puma_env.episodes.engine import Episode
    from puma_env.reproduction.tuning import loop_model, tune

    scenarios = [{"ms_bound": 2.0}, {"ms_bound": 1.6, "payload": 2.5}]
    run = tune("migo", "circle", quiet=True, preset="hardware", duration=0.05, scenarios=scenarios)
    assert run.result.extra["ms_bound"] == 1.6
    for scenario in scenarios:
        with Episode(trajectory="circle", preset="hardware", duration=0.05, **scenario) as episode:
            ms = loop_model(episode).sensitivity(run.result.x[None])[0]
        assert max(ms) <= 1.6 * (1 + 1e-6), (scenario, ms)
    assert max(ms) == pytest.approx(1.6, rel=1e-2), "the bound, not the box, holds the design"


class OldStyle:
    """A method written before `residuals` and `ends_itself`: name, deterministic, block_scores and run only."""

    name = "old-style"
    deterministic = True
    block_scores = False

    def run(self, problem, rng, x0=None):
        while True:
            problem.evaluate(np.full((2, problem.box.dim), 0.25))
            problem.end_iteration()


def test_a_method_without_the_optional_attributes_runs():
    result = minimize(OldStyle(), lambda X: (X**2).sum(axis=1), BOWL_BOX, max_evals=5)
    assert result.nfev == 5 and result.method == "old-style"


@pytest.mark.parametrize("method", ["least-squares", "sa", "ga", "de", OldStyle()])
def test_minimize_without_a_budget_refuses_a_method_that_does_not_end_itself(method):
    name = method if isinstance(method, str) else method.name
    with pytest.raises(ValueError, match=f"{name} runs until a budget stops it: give max_evals or max_iter"):
        minimize(method, lambda X: (X**2).sum(axis=1), BOWL_BOX, target=0.0)


def test_methods_that_end_themselves_run_without_a_budget():
    result = minimize("gps", lambda X: ((X - 1.0) ** 2).sum(axis=1), BOWL_BOX, x0=np.full(6, 2.0))
    assert result.message.startswith("mesh size")


def test_least_squares_starts_from_the_migo_design_under_an_ms_bound_and_from_k0_without_one():
    """Under the hardware preset's Ms <= 2 the start is MIGO's design under a bound 2% inside (every joint's Ms
    1.96, by the loops' model), so that kp and kd have neighbours that keep the bound."""
    from puma_env.episodes.engine import Episode
    from puma_env.episodes.gains import untuned_gains
    from puma_env.reproduction.tuning import loop_model, tune
    from tuners import LeastSquares

    first = tune("least-squares", "circle", max_evals=1, quiet=True, duration=0.1, preset="hardware").result
    with Episode(trajectory="circle", duration=0.1, preset="hardware") as episode:
        ms = loop_model(episode).sensitivity(first.x[None])[0]
    assert LeastSquares().start_margin == 0.02
    # Every loop at the bound 2% inside, to the bisections' resolution (the coupled loops are settled one at a
    # time, each to its own ki's last halving).
    np.testing.assert_allclose(ms, 2.0 * (1 - 0.02), rtol=5e-4)
    assert np.all(ms <= 2.0 * (1 - 0.02) * (1 + 1e-9))
    paper = tune("least-squares", "circle", max_evals=1, quiet=True, duration=0.1).result
    np.testing.assert_allclose(paper.x, untuned_gains(), rtol=1e-12)
