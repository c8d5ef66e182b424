"""The tuners on functions with known minima, on bad input and inf, and their determinism."""

import ast
import itertools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

import tuners
from tuners import (
    CMAES,
    GA,
    GPS,
    METHODS,
    SA,
    Box,
    Budget,
    DifferentialEvolution,
    DualAnnealing,
    Hybrid,
    Method,
    minimize,
)
from tuners.problem import Problem, Stop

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
# starting point (1.3, ..., 1.3) where a method takes one. Minima are all 0. Each tolerance is below the
# start's value (sphere 30.42, Rosenbrock 260.1, Rastrigin 266.0), which a GA keeps as an elite: the
# GA's 200 on Rosenbrock (worst of seeds 1-3: 161) fails a GA whose mutation does nothing (245-260).
TOLERANCES = {
    "ga": {"sphere": 2.0, "rosenbrock": 200.0, "rastrigin": 40.0},
    "sa": {"sphere": 5.0, "rosenbrock": 10.0, "rastrigin": 120.0},
    "gps": {"sphere": 1e-10, "rosenbrock": 0.2, "rastrigin": 20.0},
    "ga-sa": {"sphere": 1.0, "rosenbrock": 15.0, "rastrigin": 40.0},
    "ga-gps": {"sphere": 1e-10, "rosenbrock": 8.0, "rastrigin": 15.0},
    "cma": {"sphere": 1e-10, "rosenbrock": 8.0, "rastrigin": 50.0},
    "de": {"sphere": 0.5, "rosenbrock": 80.0, "rastrigin": 120.0},
    "dual-annealing": {"sphere": 1e-8, "rosenbrock": 1e-6, "rastrigin": 1e-6},
}
PLAIN_METHODS = list(TOLERANCES)
"""The methods for plain objectives on the core dependencies; per-joint (block objectives) and the peers
(optional extra) have their own tests (test_per_joint.py, test_peers.py)."""


def _box(half_width):
    return Box(np.full(D, -half_width), np.full(D, half_width))


@pytest.mark.parametrize("method", PLAIN_METHODS)
@pytest.mark.parametrize("function", list(FUNCTIONS))
def test_reaches_documented_tolerance_within_budget(method, function):
    fn, half = FUNCTIONS[function]
    result = minimize(method, fn, _box(half), seed=1, max_evals=BUDGET, x0=np.full(D, 1.3))
    assert result.nfev <= BUDGET
    assert result.fun <= TOLERANCES[method][function]
    assert fn(result.x[None])[0] == result.fun
    assert np.all(np.abs(result.x) <= half)


@pytest.mark.parametrize("method", PLAIN_METHODS)
def test_same_seed_same_result_and_history(method):
    box = _box(5.12)
    a = minimize(method, rastrigin, box, seed=7, max_evals=1500, x0=np.full(D, 1.3))
    b = minimize(method, rastrigin, box, seed=7, max_evals=1500, x0=np.full(D, 1.3))
    np.testing.assert_array_equal(a.x, b.x)
    assert a.fun == b.fun and a.nfev == b.nfev and a.nit == b.nit
    assert [(h.best, h.mean) for h in a.history] == [(h.best, h.mean) for h in b.history]


@pytest.mark.parametrize("method", PLAIN_METHODS)
def test_diverged_candidates_are_the_worst_not_a_crash(method):
    """The sphere's centre (3, ..., 3) lies where the objective fails: inf beyond x0 = 2, NaN beyond x1 = 2.5.

    Every method must return a point of the finite part, whose best is on its edge.
    """
    def objective(X):
        f = sphere(X - 3.0)
        f[X[:, 0] > 2.0] = np.inf
        f[X[:, 1] > 2.5] = np.nan
        return f

    result = minimize(method, objective, _box(5.12), seed=3, max_evals=3000, x0=np.full(D, 1.3))
    assert result.x[0] <= 2.0 and result.x[1] <= 2.5, "the result must lie in the finite part"
    assert result.fun == objective(result.x[None])[0] < np.inf
    assert result.fun <= objective(np.full((1, D), 1.3))[0]
    assert result.nfev <= 3000


@pytest.mark.parametrize("method", PLAIN_METHODS)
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
    (lambda: GPS(poll="3N"), r"poll must be one of '2N', 'N\+1', got '3N'"),
    (lambda: SA(chains=0), "chains must be a positive integer"),
    (lambda: SA(cooling=1.0), r"cooling must lie in \(0, 1\)"),
    (lambda: CMAES(sigma0=0.0), "sigma0 must be a positive step in unit-cube coordinates, got 0.0"),
    (lambda: DifferentialEvolution(recombination=2.0), r"recombination must be a probability"),
    (lambda: DualAnnealing(evals_per_iteration=0), "evals_per_iteration must be a positive integer"),
    (lambda: Hybrid(GA(), GPS(), first_iterations=0), "first_iterations must be a positive integer"),
    (lambda: GA(population=2.5), "population must be an integer >= 2, got 2.5"),
    (lambda: GA(stall_generations=0), "stall_generations must be a positive integer or None, got 0"),
    (lambda: GA(tolerance=-1e-6), "tolerance must be a number >= 0, got -1e-06"),
    (lambda: GA(elite_fraction=1.0), r"the elite \(60 of 60, elite_fraction 1.0\) must leave room for children"),
    (lambda: SA(chains=True), "chains must be a positive integer, got True"),
    (lambda: SA(initial_temperature=np.inf), "initial_temperature must be a positive temperature, got inf"),
    (lambda: SA(iterations_per_temperature="10"), "iterations_per_temperature must be a positive integer, got '10'"),
    (lambda: GPS(expansion=0.5), "expansion must be a number >= 1, got 0.5"),
    (lambda: GPS(contraction=np.nan), r"contraction must lie in \(0, 1\), got nan"),
    (lambda: GPS(complete_poll="yes"), "complete_poll must be True or False, got 'yes'"),
    (lambda: CMAES(popsize=1), "popsize must be an integer >= 2 or None, got 1"),
    (lambda: DifferentialEvolution(popsize=0.5), "popsize must be a positive integer, got 0.5"),
    (lambda: DualAnnealing(initial_temp=-1.0), "initial_temp must be a positive temperature, got -1.0"),
    (lambda: Budget(max_iter=1.5), "max_iter must be a positive integer or None, got 1.5"),
    (lambda: Budget(target=np.nan), "target must be a number or None, got nan"),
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


def test_every_method_follows_the_protocol_and_says_whether_it_draws_random_numbers():
    methods = {name: make() for name, make in METHODS.items()}
    assert all(isinstance(m, Method) for m in methods.values())
    assert {name for name, m in methods.items() if m.deterministic} == {"gps", "migo"}
    assert Hybrid(GPS(), GPS(poll="N+1")).deterministic
    assert {name for name, m in methods.items() if m.block_scores} == {"per-joint"}
    assert {name for name, m in methods.items() if m.residuals} == {"least-squares"}
    assert {name for name, m in methods.items() if getattr(m, "ends_itself", False)} == {
        "gps", "ga-gps", "cma", "per-joint", "migo"}
    protocol_members = r"name, deterministic, block_scores and run \(tuners.Method; residuals and ends_itself"
    with pytest.raises(TypeError, match=rf"method must be a name .* or an object with {protocol_members}"):
        minimize(object(), sphere, _box(1.0), max_evals=10)


def test_a_deterministic_method_gives_the_same_run_for_every_seed():
    runs = [minimize("gps", rastrigin, _box(5.12), seed=seed, max_evals=600, x0=np.full(D, 1.3)) for seed in (1, 2)]
    assert [h.best for h in runs[0].history] == [h.best for h in runs[1].history]


def test_no_import_circle_in_tuners_and_no_import_of_puma_env():
    """Runtime imports only: those under `if TYPE_CHECKING:` are for annotations and never run."""
    package = Path(tuners.__file__).parent
    graph = {}
    for path in package.glob("*.py"):
        tree = ast.parse(path.read_text())
        typing_only = {id(node) for block in ast.walk(tree) if isinstance(block, ast.If)
                       and ast.unparse(block.test) == "TYPE_CHECKING" for node in ast.walk(block)}
        imported = set()
        for node in ast.walk(tree):
            if id(node) in typing_only:
                continue
            if isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            assert not any(n.split(".")[0] == "puma_env" for n in names), f"{path.name} imports puma_env"
            imported |= {n.split(".")[1] for n in names if n.startswith("tuners.")}
        graph[path.stem] = imported & {p.stem for p in package.glob("*.py")} - {path.stem}
    graph.pop("__init__")
    visiting, done = [], set()

    def visit(module):
        assert module not in visiting, f"import circle: {' -> '.join([*visiting[visiting.index(module):], module])}"
        if module not in done:
            visiting.append(module)
            for other in graph[module]:
                visit(other)
            visiting.pop()
            done.add(module)

    for module in graph:
        visit(module)
    assert graph["method"] == set(), "the protocol imports its types only for annotations"


def test_hybrid_switches_after_the_first_stage():
    result = minimize(Hybrid(GA(), GPS(), first_iterations=5), sphere, _box(5.12), seed=2, max_evals=5000)
    assert result.extra["switch_iteration"] == 5
    assert result.method == "ga-gps"


def test_log_box_maps_ratios_evenly():
    box = Box(np.array([1.0, 10.0]), np.array([9.0, 90.0]), log=True)
    np.testing.assert_allclose(box.from_unit([0.5, 0.5]), [3.0, 30.0])
    np.testing.assert_allclose(box.to_unit(box.from_unit([0.2, 0.7])), [0.2, 0.7])


# -- block objectives ---------------------------------------------------------------------------------

def squares(X):
    """Block scores of the sphere: one square per coordinate, so a row's sum is `sphere`."""
    return X**2


def _problem(objective, dim=3, **budget):
    return Problem(objective, _box_of(dim), Budget(**budget), method="test", seed=0)


def _box_of(dim):
    return Box(np.full(dim, -1.0), np.full(dim, 1.0))


def test_block_values_are_the_row_sums_and_a_non_finite_block_is_inf():
    blocks = np.array([[0.1, 0.2, 0.3], [1.0, np.inf, 2.0], [1.0, np.nan, 2.0], [np.inf, -np.inf, 0.0]])
    problem = _problem(lambda X: blocks.copy())
    values, got = problem.evaluate_blocks(np.zeros((4, 3)))
    assert values[0] == 0.1 + 0.2 + 0.3 == np.float64(0.1) + 0.2 + 0.3
    assert values[1:].tolist() == [np.inf, np.inf, np.inf]
    np.testing.assert_array_equal(got[0], [0.1, 0.2, 0.3])
    assert got[2].tolist() == [1.0, np.inf, 2.0], "a NaN block counts as inf"
    assert problem.best_f == 0.1 + 0.2 + 0.3 and problem.nfev == 4


def test_evaluate_returns_the_values_of_a_block_objective():
    problem = _problem(squares)
    U = np.array([[0.0, 0.5, 1.0], [0.25, 0.75, 0.5]])
    np.testing.assert_array_equal(problem.evaluate(U), [2.0, 0.25 + 0.25])


def test_evaluate_blocks_refuses_an_objective_without_blocks():
    with pytest.raises(ValueError, match=r"evaluate_blocks needs an objective that returns block scores \(n, b\)"):
        _problem(sphere).evaluate_blocks(np.zeros((2, 3)))


def test_an_objective_of_the_wrong_shape_is_refused():
    with pytest.raises(ValueError, match=r"must return 2 values \(n,\) or block scores \(n, b\).*got shape \(3,\)"):
        _problem(lambda X: np.zeros(3)).evaluate(np.zeros((2, 3)))


def test_block_batches_are_cut_to_the_evaluation_budget():
    problem = _problem(squares, max_evals=5)
    values, blocks = problem.evaluate_blocks(np.full((8, 3), 0.75))
    assert values.shape == (5,) and blocks.shape == (5, 3)
    with pytest.raises(Stop):
        problem.evaluate_blocks(np.full((1, 3), 0.75))


@pytest.mark.parametrize("method", ["ga", "gps", "cma"])
def test_a_block_objective_gives_the_run_of_its_row_sums(method):
    box = _box(5.12)
    blocks = minimize(method, squares, box, seed=4, max_evals=800, x0=np.full(D, 1.3))
    values = minimize(method, sphere, box, seed=4, max_evals=800, x0=np.full(D, 1.3))
    np.testing.assert_array_equal(blocks.x, values.x)
    assert blocks.fun == values.fun and blocks.nfev == values.nfev
    assert [(h.best, h.mean) for h in blocks.history] == [(h.best, h.mean) for h in values.history]


@dataclass(frozen=True)
class BlockRandomSearch:
    """A minimal block method: random batches scored by `evaluate_blocks`, keeping what it was told."""

    seen: list = field(default_factory=list, compare=False)
    name = "block-random-search"
    deterministic = False
    block_scores = True
    residuals = False

    def run(self, problem, rng, x0=None):
        while True:
            values, blocks = problem.evaluate_blocks(rng.random((4, problem.box.dim)))
            self.seen.append((values, blocks))
            problem.end_iteration()


def _unstable_squares(X):
    blocks = X**2 / 3.0
    blocks[X[:, 0] > 0.5, 1] = np.inf
    blocks[X[:, 1] > 0.8, 2] = np.nan
    return blocks


def test_a_checkpoint_replays_block_scores_bit_for_bit(tmp_path):
    checkpoint = tmp_path / "run.jsonl"
    first = BlockRandomSearch()
    minimize(first, _unstable_squares, _box_of(3), seed=9, max_iter=6, checkpoint=checkpoint)

    def must_not_run(X):
        raise AssertionError("a recorded batch was evaluated again")

    replayed = BlockRandomSearch()
    minimize(replayed, must_not_run, _box_of(3), seed=9, max_iter=6, checkpoint=checkpoint, resume=True)
    assert len(replayed.seen) == 6
    assert any(np.isinf(v).any() for v, _ in first.seen), "the test must include failed blocks"
    for (v1, b1), (v2, b2) in zip(first.seen, replayed.seen, strict=True):
        assert v1.tobytes() == v2.tobytes() and b1.tobytes() == b2.tobytes()


# -- GPS polls, GA stall, target and callback, checked against hand-worked runs --------------------

UNIT_SQUARE = Box(np.zeros(2), np.ones(2))


def _batches(method, objective, box=UNIT_SQUARE, **kwargs):
    """The batches of points the objective is asked for, and the result."""
    asked = []

    def recorded(X):
        asked.append(X.copy())
        return objective(X)

    return asked, minimize(method, recorded, box, **kwargs)


def tilted(X):
    """-u1 - 2·u2 on the unit square: both coordinate steps up improve, the second more."""
    return -X[:, 0] - 2 * X[:, 1]


@pytest.mark.parametrize(("complete", "second_centre"), [(False, (0.6, 0.5)), (True, (0.5, 0.6))])
def test_gps_opportunistic_poll_takes_the_first_improvement_and_complete_poll_the_best(complete, second_centre):
    # From (50, 50) in scaled units with mesh 10, the 2N poll is +e1, +e2, -e1, -e2: values -1.6, -1.7, -1.4,
    # -1.3 against -1.5 at the centre. Opportunistic takes +e1 (the first improvement), complete takes +e2
    # (the best); either way the mesh doubles to 20 for the next poll.
    asked, _ = _batches(GPS(complete_poll=complete), tilted, x0=np.array([0.5, 0.5]), max_iter=3)
    np.testing.assert_allclose(asked[0], [[0.5, 0.5]])
    np.testing.assert_allclose(asked[1], [[0.6, 0.5], [0.5, 0.6], [0.4, 0.5], [0.5, 0.4]])
    c1, c2 = second_centre
    np.testing.assert_allclose(asked[2], [[c1 + 0.2, c2], [c1, c2 + 0.2], [c1 - 0.2, c2], [c1, c2 - 0.2]])


def test_gps_n_plus_1_polls_the_axes_and_minus_their_sum_and_skips_infeasible_points():
    def bowl(X):
        return ((X - [0.95, 0.5]) ** 2).sum(axis=1)

    # At (95, 50) with mesh 10: e1 -> (105, 50) lies outside the box and is not evaluated; e2 -> (95, 60),
    # -(e1 + e2) -> (85, 40). The centre is the minimum, so the poll fails and the mesh halves to 5.
    asked, result = _batches(GPS(poll="N+1"), bowl, x0=np.array([0.95, 0.5]), max_iter=3)
    np.testing.assert_allclose(asked[1], [[0.95, 0.6], [0.85, 0.4]])
    np.testing.assert_allclose(asked[2], [[1.0, 0.5], [0.95, 0.55], [0.9, 0.45]])
    assert result.nfev == 1 + 2 + 3


def test_gps_ends_when_the_mesh_falls_below_its_tolerance():
    # The start is the minimum: every poll fails and the mesh halves, 10 -> 10/2^k; it is below 1e-6 after
    # k = 24 halvings (10/2^24 = 6.0e-7), so the run is the start plus 24 polls of 4 points.
    result = minimize(GPS(), lambda X: ((X - 0.5) ** 2).sum(axis=1), UNIT_SQUARE, x0=np.array([0.5, 0.5]))
    assert result.nit == 25 and result.nfev == 1 + 24 * 4
    assert result.message == "mesh size 5.96e-07 below tolerance 1e-06"


def _improving_for(calls, step=1.0, drift=0.0):
    """An objective whose every value is -min(k, calls)·step - drift·k at its k-th call."""
    count = [0]

    def objective(X):
        count[0] += 1
        return np.full(len(X), -min(count[0], calls) * step - drift * count[0])

    return objective


@pytest.mark.parametrize("drift", [0.0, 1e-9])
def test_ga_stops_after_stall_generations_without_improvement(drift):
    # Generations 0, 1, 2 improve the best to -1, -2, -3 (each a call of the objective); from generation 3
    # on it stays at -3 (up to a drift below the 1e-6 relative tolerance). The rule compares the best with
    # the best 5 generations earlier: at generation 7 that is generation 2's, so the run ends after 8.
    result = minimize(GA(population=10, stall_generations=5), _improving_for(3, drift=drift), _box(1.0),
                      seed=0, max_iter=50)
    assert result.nit == 8
    assert result.message == "no improvement in 5 generations"


def test_ga_without_stall_rule_runs_its_generations():
    result = minimize(GA(population=10), _improving_for(3), _box(1.0), seed=0, max_iter=20)
    assert result.nit == 20 and result.message == "iteration budget exhausted"


def test_a_run_stops_at_the_end_of_the_iteration_that_reaches_the_target():
    # The k-th generation's values are all 10 - k: the target 6.5 is first met by generation 4 (value 6).
    improving = _improving_for(100)
    result = minimize(GA(population=10), lambda X: 10 + improving(X), _box(1.0), seed=0, max_iter=50, target=6.5)
    assert (result.nit, result.fun, result.message) == (4, 6.0, "target reached")
    assert result.nfev == 10 + 3 * 9, "a population of 10 keeps 1 elite: 9 new children per generation"


def test_the_callback_sees_every_iteration_and_stops_the_run_by_returning_true():
    seen = []

    def callback(record):
        seen.append(record)
        return True if record.iteration == 3 else None

    result = minimize("ga", sphere, _box(5.12), seed=1, max_iter=50, callback=callback)
    assert (result.nit, result.message) == (3, "stopped by callback")
    assert [(r.iteration, r.nfev) for r in seen] == [(1, 60), (2, 117), (3, 174)]
    assert seen == result.history
    assert all(a.best >= b.best for a, b in itertools.pairwise(seen))


@pytest.mark.parametrize("method", ["cma", "per-joint", "ga-gps"])
def test_runs_on_threads_at_once_equal_the_runs_one_after_the_other(method):
    """No method draws from a global random state: runs side by side (as a reproduction on a cluster runs
    them) give each seed's result bit for bit, and the other methods' global draws do not disturb them."""
    import threading

    objective = squares if method == "per-joint" else sphere
    box = _box_of(6) if method == "per-joint" else _box(2.0)
    alone = {seed: minimize(method, objective, box, seed=seed, max_evals=300) for seed in (1, 2, 3)}
    together: dict = {}
    barrier = threading.Barrier(3)

    def run(seed):
        barrier.wait()
        np.random.seed(seed + 100)  # noqa: NPY002 - the global state that other code in the process may move
        together[seed] = minimize(method, objective, box, seed=seed, max_evals=300)

    threads = [threading.Thread(target=run, args=(seed,)) for seed in alone]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    for seed, result in alone.items():
        assert together[seed].fun == result.fun
        np.testing.assert_array_equal(together[seed].x, result.x)
