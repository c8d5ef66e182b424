"""Generated bad input over the environments and the tuners: `gym.make` arguments, actions, the vector
environments, and `tuners.minimize` with its box, start, budgets, seeds, callbacks and objectives.

The contract is tests/generated.py's: a result of the right shape, or a ValueError or TypeError naming the
argument. Episodes last 20 ms and every tuning run has an evaluation or iteration budget of a few dozen.
"""

from __future__ import annotations

import importlib.util

import gymnasium as gym
import numpy as np
import pytest
from generated import (
    JUNK,
    NOT_NUMBERS,
    SPECIAL,
    as_given,
    assert_refused,
    corrupted,
    counted,
    hang_guard,
    outcome,
    plain_number,
    real_array_or_none,
    wrong_arrays,
)
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import puma_env
from puma_env.envs.track import Puma560TrackEnv
from puma_env.envs.vector_env import Puma560TrackVectorEnv
from puma_env.episodes.tracking import DIVERGENCE_PENALTY, OBS_SIZE
from tuners import METHODS, Box, minimize

DURATION = 0.02
"""s: two control steps of the default 10 ms."""
ACTION_SIZES = {"gains": 18, "voltage": 6, "residual": 6}
"""Each action mode's action length (an independent statement of the environment's docstring)."""


@pytest.fixture(autouse=True)
def _bounded():
    with hang_guard():
        yield


# -- gym.make arguments ---------------------------------------------------------------------------------------------

def _positive(value: object, finite: bool = True) -> bool:
    x = plain_number(value)
    return x is not None and x > 0 and (np.isfinite(x) or not finite)


def _env_argument(name: str) -> st.SearchStrategy[tuple[object, bool]]:
    """(a value of a `gym.make` keyword beyond the episode options, whether the test deems it good)."""
    numbers = st.one_of(st.sampled_from([0.0, 0.001, 0.01, 0.02, 0.015, 1.0, 40.0, -1.0]), SPECIAL,
                        st.integers(-2, 2), NOT_NUMBERS)
    if name == "action_mode":
        return st.one_of(st.sampled_from(list(ACTION_SIZES)), JUNK).map(
            lambda v: (v, isinstance(v, str) and v in ACTION_SIZES))
    if name == "control_dt":
        def good(v: object) -> bool:  # a positive whole number of 1 ms steps
            x = plain_number(v)
            steps = round(x / 0.001) if x is not None and np.isfinite(x) else 0
            return steps >= 1 and abs(steps * 0.001 - x) < 1e-12
        return numbers.map(lambda v: (v, good(v)))
    if name == "voltage_scale":
        return numbers.map(lambda v: (v, _positive(v)))
    if name == "initial_noise":
        return numbers.map(lambda v: (v, plain_number(v) is not None and 0 <= plain_number(v) < np.inf))
    if name == "gains":
        k0 = puma_env.untuned_gains()
        values = st.one_of(st.none(), st.just(k0), corrupted(st.just(k0)), wrong_arrays(((18,),)), JUNK)
        return values.map(lambda v: (v, v is None or (real_array_or_none(v) is not None
                                                       and np.shape(v) == (18,) and np.all(np.isfinite(v))
                                                       and np.all(np.asarray(v) > 0))))
    if name == "randomize":
        ranges = st.tuples(st.floats(0.5, 1.0), st.floats(1.0, 2.0))
        values = st.one_of(st.none(), st.fixed_dictionaries({"payload": ranges}),
                           st.dictionaries(st.sampled_from(["payload", "mass_scale", "friction_scale", "x"]),
                                           st.one_of(ranges, JUNK), max_size=2), JUNK)

        def good(v: object) -> bool:
            if v is None:
                return True
            if not isinstance(v, dict) or "x" in v:
                return False
            return all(isinstance(r, tuple) and len(r) == 2 and 0 < r[0] <= r[1] < np.inf
                       and all(plain_number(b) is not None for b in r) for r in v.values())
        return values.map(lambda v: (v, good(v)))
    if name in ("width", "height"):
        largest = {"width": 1280, "height": 720}[name]  # the model's off-screen buffer (assets/puma560.xml)
        return st.one_of(st.integers(-2, 5000), NOT_NUMBERS, st.floats(1.0, 10.0)).map(
            lambda v: (v, plain_number(v) is not None and float(v).is_integer() and 1 <= v <= largest))
    if name == "camera":
        return st.one_of(st.sampled_from(["path", "free", "workspace", "nope"]), JUNK).map(
            lambda v: (v, isinstance(v, str) and v in ("path", "free", "workspace")))
    if name == "label":
        return st.one_of(st.none(), st.text(max_size=5), JUNK).map(lambda v: (v, v is None or isinstance(v, str)))
    assert name == "render_mode"
    return st.one_of(st.none(), st.sampled_from(["rgb_array", "ansi"]), JUNK).map(
        lambda v: (v, v is None or (isinstance(v, str) and v == "rgb_array")))


ENV_ARGUMENTS = ("action_mode", "control_dt", "voltage_scale", "initial_noise", "gains", "randomize", "width",
                 "height", "camera", "label", "render_mode")


@pytest.mark.parametrize("name", ENV_ARGUMENTS)
@settings(max_examples=max(5, settings.default.max_examples // 2))
@given(data=st.data())
@counted
def test_gym_make_takes_its_arguments_or_names_them(name, data):
    value, good = data.draw(_env_argument(name), label=name)
    kwargs = {"duration": DURATION, name: value}
    if name == "gains":
        kwargs["action_mode"] = "residual"  # the fixed gains of the residual mode
    # gym.make reads render_mode itself (and fails on a non-string one): the class is what takes it.
    make = Puma560TrackEnv if name == "render_mode" else lambda **k: gym.make("Puma560Track-v0", **k)
    env, err = outcome(lambda: make(**kwargs))
    if not good:
        assert_refused(err, name)
        return
    assert err is None, f"a good {name} refused: {err}"
    try:
        obs, _ = env.reset(seed=0)
        assert obs.shape == (OBS_SIZE,)
        obs, reward, *_ = env.step(np.zeros(env.action_space.shape, np.float32))
        assert obs.shape == (OBS_SIZE,) and np.isfinite(reward)
    finally:
        env.close()


# -- actions ---------------------------------------------------------------------------------------------------------

def _actions(shape: tuple[int, ...]) -> st.SearchStrategy[object]:
    valid = hnp.arrays(np.float64, shape, elements=st.floats(-3.0, 3.0))  # outside [-1, 1] is clipped
    others = tuple(s for s in ((shape[-1],), (1, shape[-1]), (2, shape[-1])) if s != shape)
    return st.one_of(as_given(valid), as_given(corrupted(valid)), wrong_arrays((shape,)),
                     st.sampled_from(others).map(np.zeros), JUNK)


def _good_actions(action: object, shape: tuple[int, ...]) -> bool:
    a = real_array_or_none(action)
    return a is not None and a.shape == shape and bool(np.all(np.isfinite(a)))


def _assert_steps(obs: np.ndarray, reward: object, n: int | None) -> None:
    assert obs.shape == ((OBS_SIZE,) if n is None else (n, OBS_SIZE))
    r = np.asarray(reward, dtype=float)
    assert r.shape == (() if n is None else (n,))
    assert np.all(np.isfinite(r) & (r >= -DIVERGENCE_PENALTY)), "a reward is neither a score nor the penalty"


_ENVS: dict[str, gym.Env] = {}


@pytest.mark.parametrize("mode", ["gains", "voltage"])
@given(data=st.data())
@counted
def test_env_step_takes_an_action_of_its_space_or_names_it(mode, data):
    size = ACTION_SIZES[mode]
    action = data.draw(_actions((size,)), label="action")
    if mode not in _ENVS:
        _ENVS[mode] = gym.make("Puma560Track-v0", duration=DURATION, action_mode=mode)
    env = _ENVS[mode]
    env.reset(seed=0)
    step, err = outcome(lambda: env.step(action))
    if _good_actions(action, (size,)):
        assert err is None, f"a good action refused: {err}"
        obs, reward, terminated, truncated, info = step
        _assert_steps(obs, reward, None)
        assert isinstance(terminated, bool) and isinstance(truncated, bool) and info["time"] == pytest.approx(0.01)
    else:
        assert_refused(err, "action")


@given(num_envs=st.one_of(st.integers(-1, 3), st.floats(0.5, 2.5), NOT_NUMBERS),
       nthread=st.one_of(st.none(), st.integers(-1, 3), NOT_NUMBERS), data=st.data())
@counted
def test_the_vector_env_takes_a_count_and_actions_or_names_them(num_envs, nthread, data):
    env, err = outcome(lambda: Puma560TrackVectorEnv(num_envs, nthread=nthread, duration=DURATION))
    n = plain_number(num_envs)
    threads = plain_number(nthread)
    count_ok = n is not None and n.is_integer() and n >= 1
    threads_ok = nthread is None or (threads is not None and threads.is_integer() and threads >= 1)
    if not (count_ok and threads_ok):
        assert_refused(err, *(["num_envs"] if not count_ok else ["nthread"]))
        return
    assert err is None, f"a good vector env refused: {err}"
    try:
        obs, _ = env.reset(seed=1)
        assert obs.shape == (int(n), OBS_SIZE)
        actions = data.draw(_actions((int(n), 18)), label="actions")
        step, err = outcome(lambda: env.step(actions))
        if _good_actions(actions, (int(n), 18)):
            assert err is None, f"good actions refused: {err}"
            _assert_steps(step[0], step[1], int(n))
        else:
            assert_refused(err, "actions")
    finally:
        env.close()


@pytest.mark.skipif(importlib.util.find_spec("stable_baselines3") is None,
                    reason="the SB3 adapter needs the optional 'rl' extra")
@given(data=st.data())
@counted
def test_the_sb3_vec_env_takes_actions_of_its_batch_or_names_them(data):
    from puma_env.envs.sb3 import Puma560SB3VecEnv

    actions = data.draw(_actions((2, 18)), label="actions")
    venv = Puma560SB3VecEnv(2, duration=DURATION)
    try:
        venv.reset()
        step, err = outcome(lambda: venv.step(actions))
        if _good_actions(actions, (2, 18)):
            assert err is None, f"good actions refused: {err}"
            obs, rewards, dones, infos = step
            _assert_steps(obs, rewards, 2)
            assert dones.shape == (2,) and len(infos) == 2
        else:
            assert_refused(err, "actions")
    finally:
        venv.close()


# -- tuners.minimize -------------------------------------------------------------------------------------------------

DIM = 3
LOWER, UPPER = np.full(DIM, 0.5), np.full(DIM, 2.0)
"""A positive box, so that the log-scaled methods take it too."""


def _objective(kind: str):
    """A batch objective of the given kind: its values, blocks, NaN, or something that is not a batch of scores."""
    def objective(X):
        n = len(X)
        blocks = (np.log(X) ** 2)[:, :2]
        return {
            "values": blocks.sum(axis=1),
            "blocks": blocks,
            "nan": np.full((n, 2), np.nan),
            "some-nan": np.where(np.arange(n)[:, None] == 0, np.nan, blocks),
            "long": np.zeros(n + 1),
            "scalar": 1.0,
            "strings": np.array(["a"] * n),
            "none": None,
            "3d": np.zeros((n, 2, 2)),
        }[kind]
    return objective


OBJECTIVES = ("values", "blocks", "nan", "some-nan", "long", "scalar", "strings", "none", "3d")


def _counts(optional: bool, top: int) -> st.SearchStrategy[object]:
    return st.one_of(st.integers(-1, top), st.sampled_from([1.5, 2.0, np.nan]), NOT_NUMBERS,
                     *([st.none()] if optional else []))


def _count_ok(value: object, optional: bool) -> bool:
    if value is None:
        return optional
    if isinstance(value, int) and not isinstance(value, bool):
        return value >= 1
    x = plain_number(value)
    return x is not None and np.isfinite(x) and x.is_integer() and x >= 1


PEER_MODULES = {"optuna-tpe": "optuna", "optuna-cma": "cmaes", "ngopt": "nevergrad"}
"""The methods of the optional 'peers' extra, and the package each needs."""


def _method(name: str):
    missing = name in PEER_MODULES and any(importlib.util.find_spec(m) is None
                                           for m in {PEER_MODULES[name], "optuna" if name != "ngopt" else "nevergrad"})
    return pytest.param(name, marks=pytest.mark.skipif(missing, reason=f"{name} needs the optional 'peers' extra"))


STARTS = st.one_of(st.none(), st.just(np.ones(DIM)), corrupted(st.just(np.ones(DIM))), st.just(np.full(DIM, 3.0)),
                   wrong_arrays(((DIM,),)), JUNK)


def _start_ok(x0: object) -> bool:
    start = real_array_or_none(x0)
    return x0 is None or (start is not None and start.shape == (DIM,) and bool(np.all((LOWER <= start)
                                                                                      & (start <= UPPER))))


@given(x0=STARTS)
@counted
def test_minimize_starts_inside_the_box_or_names_x0(x0):
    result, err = outcome(lambda: minimize("gps", _objective("values"), Box(LOWER, UPPER), x0=x0, max_evals=8))
    if _start_ok(x0):
        assert err is None, f"a good start refused: {err}"
        assert result.x.shape == (DIM,) and np.isfinite(result.fun)
    else:
        assert_refused(err, "x0")


@pytest.mark.parametrize("method", [_method(name) for name in sorted(METHODS)])
@settings(max_examples=max(5, settings.default.max_examples // 4))
@given(objective=st.sampled_from(OBJECTIVES), seed=st.one_of(st.integers(-1, 2**64), NOT_NUMBERS),
       max_evals=_counts(True, 40), max_iter=_counts(True, 3), x0=STARTS,
       callback=st.one_of(st.none(), st.just(lambda record: None), st.just(lambda record: True), JUNK))
@counted
def test_minimize_runs_within_its_budget_or_names_the_argument(method, objective, seed, max_evals, max_iter, x0,
                                                              callback):
    if max_evals is None and not (type(max_iter) is int and 1 <= max_iter <= 3):
        max_evals = 30  # a run needs a small budget to end (a method may have no end of its own)
    box = Box(LOWER, UPPER, log=True)
    result, err = outcome(lambda: minimize(method, _objective(objective), box, seed=seed, x0=x0, max_evals=max_evals,
                                           max_iter=max_iter, callback=callback, quiet=True))
    bad = []
    if not (isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0):
        bad.append("seed")
    if not (_count_ok(max_evals, True) and _count_ok(max_iter, True)):
        bad.append("max_evals" if not _count_ok(max_evals, True) else "max_iter")
    if not _start_ok(x0):
        bad.append("x0")
    if callback is not None and not callable(callback):
        bad.append("callback")
    if bad:
        assert_refused(err, *bad)
        return
    if objective in ("long", "scalar", "strings", "none", "3d"):
        assert_refused(err, "objective")
        return
    if err is not None:
        # A method that needs block scores or residuals names the objective that gives plain values.
        assert objective == "values", f"a good run refused: {err}"
        assert_refused(err, "objective")
        return
    assert result.x.shape == (DIM,)
    assert np.isfinite(result.fun) or (result.fun == np.inf and objective == "nan")
    if np.isfinite(result.fun):
        assert np.all((LOWER <= result.x) & (result.x <= UPPER))
    if max_evals is not None:
        assert result.nfev <= max_evals


@given(method=st.one_of(st.text(max_size=6).filter(lambda name: name not in METHODS), JUNK))
@counted
def test_minimize_names_an_unknown_method(method):
    _, err = outcome(lambda: minimize(method, _objective("values"), Box(LOWER, UPPER), max_evals=5))
    assert_refused(err, "method")


BOUNDS = st.one_of(st.just(LOWER), st.just(UPPER), corrupted(st.just(LOWER)), wrong_arrays(((DIM,),)), JUNK)


@given(lower=BOUNDS, upper=BOUNDS, log=st.one_of(st.booleans(), JUNK))
@counted
def test_a_box_takes_ordered_finite_bounds_or_names_them(lower, upper, log):
    box, err = outcome(lambda: Box(lower, upper, log))
    lo, hi = real_array_or_none(lower), real_array_or_none(upper)
    good = (lo is not None and hi is not None and lo.ndim == 1 and lo.shape == hi.shape and lo.size > 0
            and np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo < hi) and isinstance(log, bool)
            and (not log or np.all(lo > 0)))
    if good:
        assert err is None, f"a good box refused: {err}"
        assert box.dim == lo.size
        assert np.allclose(box.from_unit(box.to_unit(np.sqrt(lo * hi) if log else (lo + hi) / 2)),
                           np.sqrt(lo * hi) if log else (lo + hi) / 2)
    else:
        assert_refused(err, "bound", "lower", "upper", "log")
