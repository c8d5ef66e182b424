"""per-joint on block objectives with known optima: separable (stage 1 suffices), coupled (stage 2 needed).

Seeds, budgets, resume after a SIGKILL, bad input, and the PUMA wiring (per-joint ITSE blocks).
"""

import sys

import numpy as np
import pytest
from killed_run import assert_resumed_as_uninterrupted, kill_after

from tuners import CMAES, METHODS, Box, PerJoint, minimize

D, B = 18, 6
BOX = Box(np.full(D, -5.0), np.full(D, 5.0))
START = np.full(D, 1.3)

# The test objectives, as source so that the killed subprocess runs the very same code.
OBJECTIVES = """
import time
import numpy as np

D, B = 18, 6
_rng = np.random.default_rng(0)
CENTRE = _rng.uniform(-2, 2, D)
OTHER = _rng.uniform(-2, 2, D)
ROTATIONS = [np.linalg.qr(_rng.normal(size=(3, 3)))[0] for _ in range(B)]
SCALES = np.array([1.0, 10.0, 100.0])


def separable(X):
    # Block j: a rotated ellipsoid (condition 100) in coordinates j, j+6, j+12 only; minimum 0 at CENTRE.
    out = np.empty((len(X), B))
    for j in range(B):
        z = (X[:, j::B] - CENTRE[j::B]) @ ROTATIONS[j]
        out[:, j] = (SCALES * z**2).sum(axis=1)
    return out


def coupled(X):
    # Block j: |x_(j) - CENTRE_(j)|^2 + |x_(j+1) - OTHER_(j+1)|^2 (cyclic in j), a term in the next block's
    # coordinates. The sum is minimal at (CENTRE + OTHER) / 2 with value |CENTRE - OTHER|^2 / 2; each
    # block's own score is minimal at CENTRE, where the sum is twice that.
    out = np.empty((len(X), B))
    for j in range(B):
        k = (j + 1) % B
        out[:, j] = ((X[:, j::B] - CENTRE[j::B]) ** 2).sum(axis=1) + ((X[:, k::B] - OTHER[k::B]) ** 2).sum(axis=1)
    return out


def slow_separable(X):
    time.sleep(0.02)
    return separable(X)
"""
namespace: dict = {}
exec(OBJECTIVES, namespace)
separable, coupled, slow_separable = namespace["separable"], namespace["coupled"], namespace["slow_separable"]
CENTRE, OTHER = namespace["CENTRE"], namespace["OTHER"]


def test_registered_as_a_method_for_block_objectives():
    assert METHODS["per-joint"] is PerJoint
    assert PerJoint().block_scores
    groups = PerJoint().block_groups(18, 6)
    assert [list(g) for g in groups[:2]] == [[0, 6, 12], [1, 7, 13]], "joint j's kp, ki, kd"


def test_on_a_block_separable_function_it_needs_a_quarter_of_cma_es_evaluations():
    target = 1e-6
    per_joint = minimize("per-joint", separable, BOX, seed=1, x0=START, max_evals=20_000, target=target)
    cma = minimize(CMAES(), lambda X: separable(X).sum(axis=1), BOX, seed=1, x0=START, max_evals=20_000,
                   target=target)
    assert per_joint.message == cma.message == "target reached"
    np.testing.assert_allclose(per_joint.x, CENTRE, atol=1e-3)
    assert per_joint.nfev <= cma.nfev / 4, (per_joint.nfev, cma.nfev)


def test_on_a_coupled_function_stage_two_finds_the_joint_optimum():
    f_min = ((CENTRE - OTHER) ** 2).sum() / 2
    result = minimize("per-joint", coupled, BOX, seed=1, x0=START, max_evals=6000)
    switch = result.extra["switch_iteration"]
    after_stage1 = result.history[switch - 1].best
    assert after_stage1 > 1.5 * f_min, "stage 1 alone heads for each block's own optimum"
    assert result.fun <= f_min * (1 + 1e-9)
    np.testing.assert_allclose(result.x, (CENTRE + OTHER) / 2, atol=1e-4)
    assert result.nfev <= 6000


def test_same_seed_same_result_other_seed_other_run():
    a, b, c = (minimize("per-joint", coupled, BOX, seed=s, x0=START, max_evals=1500) for s in (4, 4, 5))
    np.testing.assert_array_equal(a.x, b.x)
    assert [(h.nfev, h.best, h.mean) for h in a.history] == [(h.nfev, h.best, h.mean) for h in b.history]
    assert a.fun != c.fun


def test_budgets_stage_share_and_history():
    result = minimize(PerJoint(stage1_share=0.25, stall_iterations=1000), coupled, BOX, seed=2, x0=START,
                      max_evals=701)
    assert result.nfev <= 701
    nfev = [h.nfev for h in result.history]
    assert nfev[0] == 1, "the start is evaluated first, alone"
    switch = result.extra["switch_iteration"]
    assert nfev[switch - 1] <= 0.25 * 701 and nfev[switch - 1] + 7 > 0.25 * 701
    assert np.all(np.diff(nfev[:switch]) == 7), "stage 1: batches of cma's population for 3 coordinates"
    assert np.all(np.diff(nfev[switch:]) == 12), "stage 2: CMA-ES's population for 18 coordinates"
    assert minimize("per-joint", coupled, BOX, seed=2, max_iter=20).nit == 20


def test_diverged_candidates_are_the_worst_not_a_crash():
    def objective(X):
        blocks = separable(X)
        blocks[X[:, 0] > 2.0, 0] = np.inf
        blocks[X[:, 1] > 2.5, :] = np.nan
        return blocks

    result = minimize("per-joint", objective, BOX, seed=3, x0=START, max_evals=3000)
    assert result.x[0] <= 2.0 and result.x[1] <= 2.5
    assert np.isfinite(result.fun) and result.fun <= objective(START[None]).sum()


def test_an_everywhere_infinite_objective_ends_by_budget():
    result = minimize("per-joint", lambda X: np.full((len(X), B), np.inf), BOX, seed=0, max_evals=400)
    assert result.fun == np.inf and result.nfev <= 400


def test_a_plain_objective_or_mismatched_blocks_are_refused_by_name():
    with pytest.raises(ValueError, match="evaluate_blocks needs an objective that returns block scores"):
        minimize("per-joint", lambda X: (X**2).sum(axis=1), BOX, seed=0, max_evals=100)
    with pytest.raises(ValueError, match="18 coordinates do not split into 5 interleaved blocks"):
        minimize("per-joint", lambda X: X[:, :5] ** 2, BOX, seed=0, max_evals=100)
    with pytest.raises(ValueError, match="groups must cover the 18 coordinates once in 6 blocks"):
        minimize(PerJoint(groups=tuple((j,) for j in range(6))), separable, BOX, seed=0, max_evals=100)


@pytest.mark.parametrize(("factory", "match"), [
    (lambda: PerJoint(sigma0=0.0), "sigma0 must be a positive step"),
    (lambda: PerJoint(popsize=1), "popsize must be an integer >= 2"),
    (lambda: PerJoint(stage1_share=1.5), r"stage1_share must be a probability in \[0, 1\]"),
    (lambda: PerJoint(stage1_iterations=0), "stage1_iterations must be a positive integer"),
    (lambda: PerJoint(polish_sigma=-1.0), "polish_sigma must be a positive step"),
    (lambda: PerJoint(stall_iterations=0), "stall_iterations must be a positive integer"),
    (lambda: PerJoint(stall_tolerance=0.0), "stall_tolerance must be a positive relative improvement"),
    (lambda: PerJoint(groups=((0, 1), (1, 2))), "groups must be non-empty, disjoint lists"),
])
def test_bad_settings_are_rejected(factory, match):
    with pytest.raises(ValueError, match=match):
        factory()


_KILLABLE = OBJECTIVES + """
import sys
from tuners import Box, minimize
box = Box(np.full(D, -5.0), np.full(D, 5.0))
minimize("per-joint", slow_separable, box, seed=11, x0=np.full(D, 1.3), max_evals=2000, checkpoint=sys.argv[1])
"""


def test_a_killed_run_resumes_to_the_identical_result(tmp_path):
    checkpoint = tmp_path / "checkpoint.jsonl"
    done_before_kill = kill_after([sys.executable, "-c", _KILLABLE, str(checkpoint)], checkpoint, 8)

    calls = []

    def counted(X):
        calls.append(len(X))
        return separable(X)

    resumed = minimize("per-joint", counted, BOX, seed=11, x0=START, max_evals=2000, checkpoint=checkpoint,
                       resume=True)
    uninterrupted = minimize("per-joint", separable, BOX, seed=11, x0=START, max_evals=2000)
    assert_resumed_as_uninterrupted(resumed, uninterrupted, calls, done_before_kill)
    assert resumed.extra == uninterrupted.extra


def test_the_puma_objective_hands_per_joint_its_joints_itse():
    from puma_env.episodes.engine import Episode
    from puma_env.episodes.gains import gain_bounds, untuned_gains
    from puma_env.reproduction.tuning import VIOLATION_SCORE, ITSEObjective, tune

    episode = Episode(trajectory="circle", duration=0.3)
    gains = np.vstack([untuned_gains(), 1.5 * untuned_gains()])
    blocks = ITSEObjective(episode, per_joint=True)(gains)
    itse = ITSEObjective(episode)(gains)
    assert blocks.shape == (2, 6)
    np.testing.assert_allclose(blocks.sum(axis=1), itse, rtol=1e-12)
    hardware = Episode(trajectory="circle", duration=0.3, preset="hardware")
    upper = gain_bounds("hardware")[1][None]  # every gain on its upper face: breaks the Ms bound, not simulated
    value, blocks = ITSEObjective(hardware)(upper), ITSEObjective(hardware, per_joint=True)(upper)
    assert value[0] >= VIOLATION_SCORE
    np.testing.assert_allclose(blocks[0], value[0] / 6, rtol=1e-15)
    run = tune("per-joint", "circle", seed=0, max_evals=60, quiet=True, duration=0.3)
    assert run.result.method == "per-joint" and run.result.nfev <= 60
    assert run.result.fun <= itse[0]
