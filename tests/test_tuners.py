"""The tuners on functions with known minima, on bad input and inf, and their determinism."""

import numpy as np
import pytest

from tuners import CMAES, GA, GPS, METHODS, SA, Box, DifferentialEvolution, DualAnnealing, Hybrid, minimize

D = 18
BUDGET = 20_000


def sphere(X):
    return (X**2).sum(axis=1)


def rosenbrock(X):
    return (100 * (X[:, 1:] - X[:, :-1] ** 2) ** 2 + (1 - X[:, :-1]) ** 2).sum(axis=1)


def rastrigin(X):
    return 10 * X.shape[1] + (X**2 - 10 * np.cos(2 * np.pi * X)).sum(axis=1)


FUNCTIONS = {
    "sphere": (sphere, 5.12),
    "rosenbrock": (rosenbrock, 2.048),
    "rastrigin": (rastrigin, 5.12),
}
# Documented in docs/tuners.md: worst of seeds 1-3 with margin, 18 dimensions, 20,000 evaluations,
# starting point (1.3, ..., 1.3) where a method takes one. Minima are all 0.
TOLERANCES = {
    "ga": {"sphere": 2.0, "rosenbrock": 300.0, "rastrigin": 40.0},
    "sa": {"sphere": 5.0, "rosenbrock": 10.0, "rastrigin": 120.0},
    "gps": {"sphere": 1e-10, "rosenbrock": 0.2, "rastrigin": 20.0},
    "ga-sa": {"sphere": 1.0, "rosenbrock": 15.0, "rastrigin": 40.0},
    "ga-gps": {"sphere": 1e-10, "rosenbrock": 8.0, "rastrigin": 15.0},
    "cma": {"sphere": 1e-10, "rosenbrock": 8.0, "rastrigin": 50.0},
    "de": {"sphere": 0.5, "rosenbrock": 80.0, "rastrigin": 120.0},
    "dual-annealing": {"sphere": 1e-8, "rosenbrock": 1e-6, "rastrigin": 1e-6},
}


def _box(half_width):
    return Box(np.full(D, -half_width), np.full(D, half_width))


@pytest.mark.parametrize("method", list(METHODS))
@pytest.mark.parametrize("function", list(FUNCTIONS))
def test_reaches_documented_tolerance_within_budget(method, function):
    fn, half = FUNCTIONS[function]
    result = minimize(method, fn, _box(half), seed=1, max_evals=BUDGET, x0=np.full(D, 1.3))
    assert result.nfev <= BUDGET
    assert result.fun <= TOLERANCES[method][function]
    assert fn(result.x[None])[0] == result.fun
    assert np.all(np.abs(result.x) <= half)


@pytest.mark.parametrize("method", list(METHODS))
def test_same_seed_same_result_and_history(method):
    box = _box(5.12)
    a = minimize(method, rastrigin, box, seed=7, max_evals=1500, x0=np.full(D, 1.3))
    b = minimize(method, rastrigin, box, seed=7, max_evals=1500, x0=np.full(D, 1.3))
    np.testing.assert_array_equal(a.x, b.x)
    assert a.fun == b.fun and a.nfev == b.nfev and a.nit == b.nit
    assert [(h.best, h.mean) for h in a.history] == [(h.best, h.mean) for h in b.history]


@pytest.mark.parametrize("method", list(METHODS))
def test_diverged_candidates_are_the_worst_not_a_crash(method):
    """Half the box is 'unstable' (inf); NaN counts as inf. Every method still finds the good half."""
    def objective(X):
        f = sphere(X - 1.0)
        f[X[:, 0] > 2.0] = np.inf
        f[X[:, 1] > 3.0] = np.nan
        return f

    result = minimize(method, objective, _box(5.12), seed=3, max_evals=3000, x0=np.full(D, 1.3))
    assert np.isfinite(result.fun)
    assert result.nfev <= 3000


@pytest.mark.parametrize("method", list(METHODS))
def test_an_everywhere_infinite_objective_ends_by_budget(method):
    result = minimize(method, lambda X: np.full(len(X), np.inf), _box(1.0), seed=0, max_evals=400)
    assert result.fun == np.inf
    assert result.nfev <= 400


@pytest.mark.parametrize(("factory", "match"), [
    (lambda: GA(population=1), "population must be an integer >= 2"),
    (lambda: GA(crossover_fraction=1.2), r"crossover_fraction must be a probability in \[0, 1\]"),
    (lambda: GA(mutation_rate=-0.1), r"mutation_rate must be a probability in \[0, 1\]"),
    (lambda: GPS(initial_mesh=0.0), "initial_mesh must be a positive mesh size"),
    (lambda: GPS(max_mesh=-1.0), "max_mesh must be a positive mesh size"),
    (lambda: GPS(poll="3N"), "poll must be '2N' or 'N\\+1'"),
    (lambda: SA(chains=0), "chains must be a positive integer"),
    (lambda: SA(cooling=1.0), r"cooling must lie in \(0, 1\)"),
    (lambda: CMAES(sigma0=0.0), "sigma0 must be positive"),
    (lambda: DifferentialEvolution(recombination=2.0), r"recombination must be a probability"),
    (lambda: DualAnnealing(evals_per_iteration=0), "evals_per_iteration must be a positive integer"),
    (lambda: Hybrid(GA(), GPS(), first_iterations=0), "first_iterations must be a positive integer"),
])
def test_bad_settings_are_rejected(factory, match):
    with pytest.raises(ValueError, match=match):
        factory()


def test_unknown_method_and_bad_budgets():
    with pytest.raises(ValueError, match="unknown method 'pso'; valid methods: ga, sa, gps"):
        minimize("pso", sphere, _box(1.0))
    with pytest.raises(ValueError, match="max_evals must be a positive integer"):
        minimize("ga", sphere, _box(1.0), max_evals=0)
    with pytest.raises(ValueError, match="x0 must be a point"):
        minimize("gps", sphere, _box(1.0), x0=np.full(D, 2.0))
    with pytest.raises(ValueError, match="lower bound must be below"):
        Box(np.zeros(3), np.array([1.0, 0.0, 1.0]))


def test_hybrid_switches_after_the_first_stage():
    result = minimize(Hybrid(GA(), GPS(), first_iterations=5), sphere, _box(5.12), seed=2, max_evals=5000)
    assert result.extra["switch_iteration"] == 5
    assert result.method == "ga-gps"


def test_log_box_maps_ratios_evenly():
    box = Box(np.array([1.0, 10.0]), np.array([9.0, 90.0]), log=True)
    np.testing.assert_allclose(box.from_unit([0.5, 0.5]), [3.0, 30.0])
    np.testing.assert_allclose(box.to_unit(box.from_unit([0.2, 0.7])), [0.2, 0.7])
