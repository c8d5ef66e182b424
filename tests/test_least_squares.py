"""least-squares on residual problems with known minima, its constraint, seeds and resume; the episodes' residuals.

The synthetic problems have analytic minima (Rosenbrock's (1, 1), a noise-free
exponential fit's parameters, the nearest point of a disc); the episodes'
weighted errors are checked against the ITSE and against the errors of a
trace recomputed from its samples.
"""

import json
import sys

import numpy as np
import pytest
from killed_run import assert_resumed_as_uninterrupted, kill_after
from scipy import optimize

from tuners import Box, LeastSquares, minimize, read_checkpoint

# The test problems, as source so that the killed subprocess runs the very same code.
PROBLEMS = """
import time
import numpy as np

T = np.linspace(0.0, 4.0, 40)
TRUE = np.array([2.5, 1.3, 0.4])


def rosenbrock(X):
    # Rosenbrock's function as residuals: 100·(x2 - x1²)² + (1 - x1)², minimum 0 at (1, 1).
    return np.stack([10.0 * (X[:, 1] - X[:, 0] ** 2), 1.0 - X[:, 0]], axis=1)


def exponential_fit(X):
    # a·exp(-b·t) + c fitted to noise-free data of TRUE: minimum 0 at TRUE.
    a, b, c = X[:, :1], X[:, 1:2], X[:, 2:]
    return a * np.exp(-b * T) + c - (TRUE[0] * np.exp(-TRUE[1] * T) + TRUE[2])


def slow_fit(X):
    time.sleep(0.02)
    return exponential_fit(X)
"""
namespace: dict = {}
exec(PROBLEMS, namespace)
rosenbrock, exponential_fit, TRUE = namespace["rosenbrock"], namespace["exponential_fit"], namespace["TRUE"]

FIT_BOX = Box(np.array([0.1, 0.1, -1.0]), np.array([10.0, 10.0, 1.0]))
FIT_START = np.array([1.0, 3.0, 0.0])


def test_rosenbrock_as_residuals_reaches_its_minimum_to_1e_8():
    box = Box(np.array([-2.0, -2.0]), np.array([2.0, 2.0]))
    result = minimize(LeastSquares(diff_step=1e-6), rosenbrock, box, seed=1, x0=np.array([-1.2, 1.0]),
                      max_evals=300)
    np.testing.assert_allclose(result.x, [1.0, 1.0], atol=1e-8)
    assert result.fun < 1e-16


@pytest.mark.parametrize("differences", ["forward", "central"])
def test_a_curve_fit_reaches_the_true_parameters_to_1e_8(differences):
    result = minimize(LeastSquares(diff_step=1e-6, differences=differences), exponential_fit, FIT_BOX, seed=2,
                      x0=FIT_START, max_evals=400)
    np.testing.assert_allclose(result.x, TRUE, atol=1e-8)


def test_a_jacobian_batch_counts_every_evaluation():
    result = minimize("least-squares", exponential_fit, FIT_BOX, seed=0, x0=FIT_START, max_evals=100)
    assert result.history[0].nfev == 4  # the start and one neighbour per coordinate
    assert result.nfev == 100  # restarts use the whole budget


@pytest.mark.parametrize("constrained_step", ["subproblem", "backtrack"])
def test_every_evaluated_point_keeps_to_the_box_and_the_constraint(constrained_step):
    # Nearest point to (2, 2) in the disc x² + y² <= 1: (1, 1)/√2, on the constraint's boundary.
    box = Box(np.array([-0.5, -0.5]), np.array([3.0, 3.0]))
    seen = []

    def towards_corner(X):
        seen.append(X.copy())
        return X - 2.0

    def disc(X):
        return (X**2).sum(axis=1, keepdims=True) - 1.0

    result = minimize(LeastSquares(constrained_step=constrained_step), towards_corner, box, seed=3,
                      x0=np.array([0.0, 0.0]), max_evals=150, constraint=disc)
    points = np.vstack(seen)
    assert np.all(points >= box.lower) and np.all(points <= box.upper)
    assert np.all(disc(points) <= 0.0)
    np.testing.assert_allclose(result.x, [2**-0.5, 2**-0.5], atol=1e-3)


def test_the_exact_constraint_step_keeps_a_curved_bound_and_ends_on_it():
    # Nearest point to (3, 0.2) in the ellipse (x/2)² + (4y)² <= 1, a boundary point found by the exact constraint
    # (the linearized one and a backtrack end short of it); no point asked for breaks the ellipse, and no point
    # is asked for twice (an accepted trial is the next Jacobian's base, not evaluated again).
    box = Box(np.array([-0.5, -0.5]), np.array([3.0, 3.0]))
    seen = []

    def towards(X):
        seen.append(X.copy())
        return X - np.array([3.0, 0.2])

    def ellipse(X):
        return ((X[:, :1] / 2.0) ** 2 + (4.0 * X[:, 1:]) ** 2) - 1.0

    result = minimize(LeastSquares(), towards, box, seed=5, x0=np.array([0.0, 0.0]), max_evals=120,
                      constraint=ellipse)
    points = np.vstack(seen)
    assert len(points) == result.nfev == 120
    assert np.all(ellipse(points) <= 0.0)
    assert len(np.unique(points, axis=0)) == len(points), "a point was evaluated twice"
    # The nearest point: (x, y) = (2 cos t, sin t / 4) with the residual normal to the ellipse there.
    t = optimize.brentq(lambda t: (2 * np.cos(t) - 3.0) * (-2 * np.sin(t)) + (np.sin(t) / 4 - 0.2) * np.cos(t) / 4,
                        0.0, np.pi / 2)
    np.testing.assert_allclose(result.x, [2 * np.cos(t), np.sin(t) / 4], atol=1e-5)


def test_no_point_is_evaluated_twice_on_an_unconstrained_fit():
    # 120 evaluations: the descent to the fit's exact minimum and the next (a later restart may end on the same
    # exact minimum, and so ask for the same points again).
    seen = []

    def recorded(X):
        seen.append(X.copy())
        return exponential_fit(X)

    result = minimize(LeastSquares(restart_sigma=0.3), recorded, FIT_BOX, seed=3, x0=FIT_START, max_evals=120)
    points = np.vstack(seen)
    assert len(points) == result.nfev == 120
    assert len(np.unique(points, axis=0)) == len(points)
    assert result.fun < 1e-20


def test_the_same_seed_gives_the_same_run_and_another_seed_another():
    def runs(seed):
        return minimize(LeastSquares(restart_sigma=0.3), exponential_fit, FIT_BOX, seed=seed, x0=FIT_START,
                        max_evals=300)

    one, again, other = runs(4), runs(4), runs(5)
    assert [(h.nfev, h.best, h.mean) for h in one.history] == [(h.nfev, h.best, h.mean) for h in again.history]
    np.testing.assert_array_equal(one.x, again.x)
    assert [h.mean for h in one.history] != [h.mean for h in other.history]


def test_the_checkpoint_keeps_each_batchs_gram_matrix(tmp_path):
    checkpoint = tmp_path / "checkpoint.jsonl"
    minimize("least-squares", exponential_fit, FIT_BOX, seed=0, x0=FIT_START, max_evals=30, checkpoint=checkpoint)
    first = json.loads(checkpoint.read_text().splitlines()[1])["evaluations"][0]
    assert set(first) == {"points", "values", "gram"}
    U = np.array(first["points"])
    R = exponential_fit(FIT_BOX.from_unit(U))
    np.testing.assert_allclose(first["gram"], R @ R.T, rtol=1e-12)
    np.testing.assert_allclose(first["values"], (R**2).sum(axis=1), rtol=1e-12)
    assert read_checkpoint(checkpoint).iterations[0].evaluations[0][2].shape == (4, 4)


_KILLABLE = PROBLEMS + """
import sys
from tuners import Box, LeastSquares, minimize
box = Box(np.array([0.1, 0.1, -1.0]), np.array([10.0, 10.0, 1.0]))
minimize(LeastSquares(restart_sigma=0.3), slow_fit, box, seed=7, x0=np.array([1.0, 3.0, 0.0]), max_evals=400,
         checkpoint=sys.argv[1])
"""


def test_a_killed_run_resumes_to_the_identical_result(tmp_path):
    checkpoint = tmp_path / "checkpoint.jsonl"
    done_before_kill = kill_after([sys.executable, "-c", _KILLABLE, str(checkpoint)], checkpoint, 10)
    calls = []

    def counted(X):
        calls.append(len(X))
        return exponential_fit(X)

    method = LeastSquares(restart_sigma=0.3)
    resumed = minimize(method, counted, FIT_BOX, seed=7, x0=FIT_START, max_evals=400, checkpoint=checkpoint,
                       resume=True)
    uninterrupted = minimize(method, exponential_fit, FIT_BOX, seed=7, x0=FIT_START, max_evals=400)
    # The base of the first live Jacobian may be a replayed point, whose residuals the checkpoint does not keep:
    # recomputed once, uncounted.
    assert_resumed_as_uninterrupted(resumed, uninterrupted, calls, done_before_kill, recomputed=1)


def test_an_objective_without_residuals_is_refused_with_what_is_needed():
    with pytest.raises(ValueError, match=r"residuals \(n, m\) for 4 points, got shape \(4,\)"):
        minimize("least-squares", lambda X: (X**2).sum(axis=1), FIT_BOX, seed=0, max_evals=10)


def test_a_residual_problem_gives_no_block_scores_and_a_plain_one_no_residuals():
    from tuners.problem import Budget, Problem

    residual = Problem(exponential_fit, FIT_BOX, Budget(max_evals=10), method="least-squares", seed=0,
                       residuals=True)
    with pytest.raises(ValueError, match=r"this objective returns residuals \(n, m\)"):
        residual.evaluate_blocks(np.full((1, 3), 0.5))
    plain = Problem(lambda X: (X**2).sum(axis=1), FIT_BOX, Budget(max_evals=10), method="cma", seed=0)
    with pytest.raises(ValueError, match="evaluate_residuals needs a residual objective"):
        plain.evaluate_residuals(np.full((1, 3), 0.5))


@pytest.mark.parametrize(("factory", "match"), [
    (lambda: LeastSquares(diff_step=0.0), "diff_step must be a positive step"),
    (lambda: LeastSquares(differences="backward"), "differences must be one of 'forward', 'central'"),
    (lambda: LeastSquares(min_radius=-1.0), "min_radius must be a positive radius"),
    (lambda: LeastSquares(constrained_step="penalty"), "constrained_step must be one of 'subproblem', 'backtrack'"),
])
def test_bad_settings_are_rejected(factory, match):
    with pytest.raises(ValueError, match=match):
        factory()


# -- the episodes' residuals --------------------------------------------------------------------------------


@pytest.mark.parametrize("preset", ["paper", "hardware"])
def test_the_episode_residuals_are_the_itse_terms_of_its_trace(preset):
    from puma_env.episodes.engine import Episode, trace
    from puma_env.episodes.gains import untuned_gains

    episode = Episode(trajectory="circle", duration=0.3, preset=preset)
    gains = np.vstack([untuned_gains(preset), 1.4 * untuned_gains(preset)])
    result = episode.run(gains, residuals=True)
    assert result.residuals.shape == (2, episode.nsteps, 6)
    np.testing.assert_allclose((result.residuals**2).sum(axis=(1, 2)), result.itse, rtol=1e-12)
    np.testing.assert_array_equal(episode.run(gains).itse, result.itse)  # asking for them changes no score
    for i in range(2):
        # Independently: the joint errors of the trace's samples 1..n, weighted by their times.
        samples = trace(episode, gains[i])
        weighted = (samples.q_ref[1:] - samples.q[1:]) * samples.t[1:, None]
        np.testing.assert_allclose(result.residuals[i], weighted, rtol=1e-9, atol=1e-15)


def test_a_gain_set_that_breaks_the_ms_bound_has_inf_residuals():
    from puma_env.episodes.engine import Episode
    from puma_env.episodes.gains import untuned_gains

    episode = Episode(trajectory="circle", duration=0.1, preset="hardware")
    result = episode.run(np.vstack([untuned_gains("hardware"), 30 * untuned_gains("hardware")]), residuals=True)
    assert result.violated.tolist() == [False, True]
    assert np.isfinite(result.residuals[0]).all() and np.isinf(result.residuals[1]).all()


def test_tuning_the_hardware_preset_never_simulates_a_gain_set_that_breaks_the_ms_bound(tmp_path):
    from puma_env.episodes.engine import Episode
    from puma_env.episodes.gains import untuned_gains
    from puma_env.episodes.presets import DERIVATIVE_FILTER_TIME, MS_BOUND
    from puma_env.episodes.robustness import bound_violation
    from puma_env.reproduction.tuning import ITSEObjective, ms_constraint, search_box

    episode = Episode(trajectory="circle", preset="hardware", duration=0.1)
    objective = ITSEObjective(episode, residuals=True)
    simulated = []

    def recorded(gains):
        simulated.append(gains.copy())
        return objective(gains)

    result = minimize("least-squares", recorded, search_box("hardware"), seed=1, x0=untuned_gains("hardware"),
                      max_evals=50, constraint=ms_constraint(episode))
    gains = np.vstack(simulated)
    assert len(gains) == result.nfev == 50
    assert np.all(bound_violation(gains, MS_BOUND, delay=True, derivative_filter=DERIVATIVE_FILTER_TIME) == 0.0)
    assert result.fun < result.history[0].best  # it improved on k0
