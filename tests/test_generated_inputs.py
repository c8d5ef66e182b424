"""Generated bad input over the episode API: gains, trajectories and episode options.

Each property draws good and bad values alike, decides with its own check (not the code's) whether the
input is good, and asserts the contract of tests/generated.py: a good input gives a result of the right
shape, finite or flagged; a bad one a ValueError or TypeError naming the argument. Episodes last
20-50 ms, so no generated input can make one run long.
"""

from __future__ import annotations

import json
from dataclasses import fields
from functools import cache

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
from puma_env import Episode, EpisodeOptions
from puma_env.episodes.controllers import gain_bounds, load_gains, untuned_gains
from puma_env.episodes.presets import PRESETS
from puma_env.episodes.trajectories import MAX_STEPS, tool_rotation
from puma_env.model import params
from puma_env.model.options import INTEGRATORS, MAX_SUBSTEPS

pytestmark = pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")  # gains up to 1e300

DURATION = 0.02
"""s: 20 physics steps, enough to run every part of an episode."""
CONTROLLERS = {"pid": 18, "computed_torque": 12}
"""Each controller's number of gains (an independent statement of `puma_env.episodes.controllers`)."""
ON_PATH = np.array([0.35, 0.2, 0.15])
"""A tool position the default orientation and configuration reach (the circle's centre), m."""


@pytest.fixture(autouse=True)
def _bounded():
    with hang_guard():
        yield


@cache
def _episode(controller: str) -> Episode:
    return Episode(trajectory="circle", duration=DURATION, controller=controller)


def _gain_sets(ngains: int) -> st.SearchStrategy[np.ndarray]:
    """Valid gains: (ngains,) or (n, ngains), positive and finite, from 1e-300 to 1e300."""
    shapes = st.sampled_from([(ngains,), (1, ngains), (2, ngains), (3, ngains)])
    return shapes.flatmap(lambda s: hnp.arrays(np.float64, s, elements=st.floats(1e-300, 1e300)))


def _gain_inputs(ngains: int) -> st.SearchStrategy[object]:
    valid = _gain_sets(ngains)
    near_k0 = st.floats(-1.0, 1.0).map(lambda u: untuned_gains("pid" if ngains == 18 else "computed_torque")
                                       * 3.0**u)
    return st.one_of(as_given(valid), as_given(near_k0), as_given(corrupted(valid)),
                     wrong_arrays(((ngains,), *((n, ngains) for n in range(1, 21)))), JUNK)


def _expected_sets(gains: object, ngains: int) -> int | None:
    """The number of gain sets in a valid input, None for an invalid one (the test's own rule)."""
    g = real_array_or_none(gains)
    if g is None or g.ndim not in (1, 2) or g.shape[-1] != ngains or g.size == 0:
        return None
    return len(np.atleast_2d(g)) if np.all(np.isfinite(g)) and np.all(g > 0) else None


def _assert_scored(result: puma_env.EpisodeResult, n: int) -> None:
    assert result.itse.shape == (n,)
    assert result.itse_per_joint.shape == (n, params.NJOINTS)
    assert result.diverged.shape == result.violated.shape == (n,)
    flagged = result.diverged | result.violated
    assert np.all(np.isfinite(result.itse) | flagged), "a score is inf or NaN without a flag"
    assert np.all(np.isinf(result.itse[flagged])), "a flagged run has a finite score"


@pytest.mark.parametrize("controller", CONTROLLERS)
@given(gains=st.data())
@counted
def test_episode_run_scores_valid_gains_and_names_invalid_ones(controller, gains):
    ngains = CONTROLLERS[controller]
    value = gains.draw(_gain_inputs(ngains), label="gains")
    result, err = outcome(lambda: _episode(controller).run(value))
    n = _expected_sets(value, ngains)
    if n is None:
        assert_refused(err, "gains")
    else:
        assert err is None, f"valid gains refused: {err}"
        _assert_scored(result, n)


@given(gains=_gain_inputs(18), nthread=st.one_of(st.none(), st.integers(-2, 3), JUNK))
@counted
def test_evaluate_takes_gains_and_nthread_or_names_them(gains, nthread):
    result, err = outcome(lambda: puma_env.evaluate(gains, "circle", duration=DURATION, nthread=nthread))
    n = _expected_sets(gains, 18)
    threads = plain_number(nthread)
    nthread_ok = nthread is None or (threads is not None and threads.is_integer() and threads >= 1)
    if n is None or not nthread_ok:
        assert_refused(err, *(["gains"] if n is None else []), *([] if nthread_ok else ["nthread"]))
    else:
        assert err is None, f"valid input refused: {err}"
        _assert_scored(result, n)


NAMES = st.one_of(st.sampled_from(["pid", "computed_torque", "paper", "hardware", "circle"]), JUNK)


@given(controller=NAMES, preset=NAMES)
@counted
def test_untuned_gains_and_gain_bounds_take_known_names_only(controller, preset):
    known = isinstance(controller, str) and controller in CONTROLLERS and isinstance(preset, str) and preset in PRESETS
    g0, err = outcome(lambda: untuned_gains(controller, preset))
    box, box_err = outcome(lambda: gain_bounds(controller, preset))
    if not known:
        names = ["controller" if not (isinstance(controller, str) and controller in CONTROLLERS) else "preset"]
        assert_refused(err, *names)
        assert_refused(box_err, *names)
        return
    n = CONTROLLERS[controller]
    assert err is None and box_err is None
    assert g0.shape == (n,) and np.all(np.isfinite(g0) & (g0 > 0))
    lower, upper = box
    assert lower.shape == upper.shape == (n,) and np.all((lower < g0) & (g0 < upper))
    if controller == "pid":
        assert np.array_equal(puma_env.untuned_gains(preset), g0)


@st.composite
def _gains_files(draw: st.DrawFn) -> str:
    """The content of a gains file: a valid one, bad values under "gains" or another key, other JSON, or text."""
    kind = draw(st.sampled_from(["valid", "values", "json", "text"]))
    if kind == "valid":
        return json.dumps({"gains": (untuned_gains() * 2.0 ** draw(st.floats(-1, 1))).tolist()})
    if kind == "values":
        values = draw(st.one_of(st.lists(st.one_of(st.floats(allow_nan=False), st.text(max_size=2), st.none(),
                                                   st.booleans()), max_size=20),
                                st.floats(allow_nan=False), st.text(max_size=3), st.none()))
        document = {"gains": values} if draw(st.booleans()) else {"x": values}
        return json.dumps(document)
    if kind == "json":
        return json.dumps(draw(JUNK.filter(lambda v: isinstance(v, (list, dict, str, int, float)) or v is None)))
    return draw(st.text(max_size=30))


def _valid_file_gains(content: str) -> bool:
    try:
        data = json.loads(content)
    except ValueError:
        return False
    values = data.get("gains") if isinstance(data, dict) else None
    if not isinstance(values, list) or any(isinstance(v, bool) for v in values):
        return False
    return _expected_sets(values, 18) == 1 and np.shape(values) == (18,)


@given(text=_gains_files(), spec=st.one_of(st.sampled_from(["untuned", "tuned", "table1", "file", "missing",
                                                                "directory"]), JUNK))
@counted
def test_load_gains_reads_names_and_files_or_names_the_problem(tmp_path_factory, text, spec):
    folder = tmp_path_factory.mktemp("gains")
    (folder / "gains.json").write_text(text)
    paths = {"file": str(folder / "gains.json"), "missing": str(folder / "none.json"), "directory": str(folder)}
    argument = paths.get(spec, spec) if isinstance(spec, str) else spec
    gains, err = outcome(lambda: load_gains(argument))
    named = isinstance(spec, str) and spec in ("untuned", "tuned", "table1")
    if named or (spec == "file" and _valid_file_gains(text)):
        assert err is None, f"valid gains refused: {err}"
        assert gains.shape == (18,) and np.all(np.isfinite(gains) & (gains > 0))
        if spec == "file":
            assert np.array_equal(gains, json.loads(text)["gains"])
    else:
        assert_refused(err, "gains")


# -- trajectories -------------------------------------------------------------------------------------------------

def _path(kind: str, value: object):
    """A path callable of the given misbehaviour."""
    def path(t):
        n = len(t)
        if kind == "good":
            return np.tile(ON_PATH, (n, 1)) + 0.01 * np.sin(t)[:, None]
        if kind == "raises":
            raise value if isinstance(value, Exception) else RuntimeError(value)
        if kind == "constant":
            return value
        if kind == "shape":
            return np.zeros(value)
        if kind == "special":  # a bad value from some time on
            p = np.tile(ON_PATH, (n, 1))
            p[t >= 0.01] = value
            return p
        raise AssertionError(kind)
    return path


CALLABLES = st.one_of(
    st.just(("good", None)),
    st.tuples(st.just("raises"), st.sampled_from([ZeroDivisionError("x"), KeyError("k"), RuntimeError("r"),
                                                  MemoryError(), IndexError("i"), AttributeError("a")])),
    st.tuples(st.just("constant"), JUNK),
    st.tuples(st.just("shape"), hnp.array_shapes(min_dims=0, max_dims=3, max_side=25)),
    st.tuples(st.just("special"), SPECIAL.filter(lambda v: not np.isfinite(v))),
)


@given(path=CALLABLES, duration=st.one_of(st.floats(0.002, 0.05), st.just(None), SPECIAL, NOT_NUMBERS))
@counted
def test_a_trajectory_callable_gives_an_episode_or_names_the_trajectory(path, duration):
    kind, value = path
    episode, err = outcome(lambda: Episode(trajectory=_path(kind, value), duration=duration))
    seconds = plain_number(duration)
    duration_ok = seconds is not None and params.TIMESTEP <= seconds <= MAX_STEPS * params.TIMESTEP
    if kind == "good" and duration_ok:
        assert err is None, f"a good path refused: {err}"
        assert episode.nsteps == round(duration / params.TIMESTEP)
        _assert_scored(episode.run(untuned_gains()), 1)
        episode.close()
    else:
        assert_refused(err, "trajectory", *([] if duration_ok else ["duration"]))


@given(name=st.one_of(st.sampled_from(["circle", "butterfly", "Circle", "square", ""]), st.text(max_size=8)))
@counted
def test_a_trajectory_name_is_circle_or_butterfly(name):
    episode, err = outcome(lambda: Episode(trajectory=name, duration=DURATION))
    if name in ("circle", "butterfly"):
        assert err is None and episode.nsteps == round(DURATION / params.TIMESTEP)
        episode.close()
    else:
        assert_refused(err, "trajectory")


SAMPLES = st.one_of(
    st.integers(3, 30).map(lambda n: np.tile(ON_PATH, (n, 1))),
    st.integers(3, 30).map(lambda n: np.tile(np.eye(4), (n, 1, 1))),
    corrupted(st.integers(3, 30).map(lambda n: np.tile(ON_PATH, (n, 1)))),
    wrong_arrays(tuple((n, 3) for n in range(3, 31)) + tuple((n, 4, 4) for n in range(3, 31))),
    JUNK,
)


@given(samples=SAMPLES)
@counted
def test_sampled_trajectories_give_an_episode_or_name_the_trajectory(samples):
    episode, err = outcome(lambda: Episode(trajectory=samples))
    a = real_array_or_none(samples)
    shaped = a is not None and len(a.shape) in (2, 3) and a.shape[1:] in ((3,), (4, 4)) and len(a) >= 3
    if shaped and a.ndim == 2 and np.allclose(a, ON_PATH, rtol=0, atol=1e-9):
        assert err is None, f"reachable samples refused: {err}"
        assert episode.nsteps == len(a) - 1
    elif shaped and np.all(np.isfinite(a)):
        # Other poses may or may not be reachable: a path, or refused as an infeasible trajectory.
        if err is not None:
            assert_refused(err, "trajectory")
    else:
        assert_refused(err, "trajectory")
    if episode is not None:
        episode.close()


# -- episode options -----------------------------------------------------------------------------------------------

FLAGS = ("friction", "coulomb", "inductance", "control_delay", "encoder_quantization", "anti_windup",
         "start_on_path")
"""The options that are True or False."""


def _good_number(name: str, value: object) -> bool | None:
    """Whether `value` is a good value of the numeric option `name` (the test's own statement of docs/episodes.md
    and docs/hardware.md); None for a height that may or may not put the path in reach."""
    if value is None:
        return name in ("voltage_limit", "integral_limit", "derivative_filter", "ms_bound", "current_limit",
                        "duration")
    value = plain_number(value)
    if value is None or np.isnan(value):
        return False
    finite = np.isfinite(value)
    return {
        "payload": finite and value >= 0,
        "mass_scale": finite and value > 0,
        "friction_scale": finite and value > 0,
        "timestep": False,  # drawn separately
        "duration": finite and params.TIMESTEP <= value <= MAX_STEPS * params.TIMESTEP,
        "voltage_limit": finite and value > 0,
        "integral_limit": finite and value > 0,
        "settle_time": finite and value >= 0,
        "max_speed": value > 0,
        "derivative_filter": finite and value >= 0,
        "current_limit": finite and value > 0,
        "approach_time": finite and 0 <= value <= MAX_STEPS * params.TIMESTEP
        and abs(value / params.TIMESTEP - round(value / params.TIMESTEP)) < 1e-9,
        "ms_bound": finite and value > 1,
        "height": (finite and abs(value - 0.15) < 1e-3) or (None if finite else False),
    }[name]


NUMBER_OPTIONS = ("payload", "mass_scale", "friction_scale", "duration", "voltage_limit", "integral_limit",
                  "settle_time", "max_speed", "derivative_filter", "approach_time", "ms_bound", "height")
NUMBERS = st.one_of(st.floats(-1.0, 3.0), st.sampled_from([0.0, 0.001, 0.01, 0.02, 0.5, 1.5, 2.0, 0.14, 0.16]),
                    SPECIAL, st.integers(-2, 3), NOT_NUMBERS)
CHOICES = {
    "preset": PRESETS,
    "controller": tuple(CONTROLLERS),
    "feedforward": (None, "inverse_dynamics"),
    "disturbance_entry": ("joint", "motor_shaft", "armature_voltage"),
}


def _option_values(name: str) -> st.SearchStrategy[tuple[object, bool | None]]:
    """(a value of the option, whether the test deems it good: True, False, or None for a value that shapes the
    path, which is good or an infeasible trajectory)."""
    if name in FLAGS:
        return st.one_of(st.booleans(), JUNK).map(lambda v: (v, isinstance(v, bool)))
    if name == "current_limit":
        six = hnp.arrays(np.float64, 6, elements=st.floats(0.5, 10.0))
        return st.one_of(NUMBERS, six, corrupted(six), wrong_arrays(((), (6,)))).map(
            lambda v: (v, _good_current_limit(v)))
    if name in NUMBER_OPTIONS:
        return NUMBERS.map(lambda v: (v, _good_number(name, v)))
    if name in CHOICES:
        allowed = CHOICES[name]
        return st.one_of(st.sampled_from(allowed), JUNK).map(
            lambda v: (v, (v is None or isinstance(v, str)) and v in allowed))
    return {"initial_q": _initial_q, "rotation": _rotation, "config": _config, "disturbance_joints": _joints,
            "disturbance": _disturbance, "timestep": _timestep, "substeps": _substeps, "integrator": _integrator,
            "actearly": _actearly, "observer": _observer}[name]()


def _substeps() -> st.SearchStrategy[tuple[object, bool]]:
    values = st.one_of(st.integers(-2, MAX_SUBSTEPS + 2), st.sampled_from([2.0, True, np.int64(3)]), SPECIAL, JUNK)
    return values.map(lambda v: (v, isinstance(v, int | np.integer) and not isinstance(v, bool)
                                 and 1 <= v <= MAX_SUBSTEPS))


def _integrator() -> st.SearchStrategy[tuple[object, bool]]:
    """Every integrator goes with the default actearly (off); "RK4-forward" needs it off."""
    values = st.one_of(st.sampled_from([*INTEGRATORS, "euler", "RK45"]), JUNK)
    return values.map(lambda v: (v, isinstance(v, str) and v in INTEGRATORS))


def _good_observer(value: object) -> bool:
    """None, "dob", "oracle", or "dob:" and one or six finite bandwidths >= 0, comma-separated."""
    if value is None or value in ("dob", "oracle"):
        return True
    if not isinstance(value, str) or not value.startswith("dob:"):
        return False
    try:
        bandwidths = [float(part) for part in value[4:].split(",")]
    except ValueError:
        return False
    return len(bandwidths) in (1, 6) and all(np.isfinite(b) and b >= 0 for b in bandwidths)


def _observer() -> st.SearchStrategy[tuple[object, bool]]:
    named = ["dob", "oracle", "dob:80", "dob:0", "dob:10,20,30,40,50,60", "dob:", "dob:-1", "dob:nan", "dob:inf",
             "dob:1,2", "dob:x", "DOB", "oracle:1"]
    bandwidths = st.floats(-10.0, 500.0).map(lambda w: f"dob:{w}")
    values = st.one_of(st.none(), st.sampled_from(named), bandwidths, JUNK)
    return values.map(lambda v: (v, _good_observer(v)))


def _actearly() -> st.SearchStrategy[tuple[object, bool]]:
    """With the default integrator, RK4-forward, actearly must be off: True is refused, naming it."""
    return st.one_of(st.booleans(), JUNK).map(lambda v: (v, v is False))


def _good_current_limit(value: object) -> bool:
    if value is None or plain_number(value) is not None:
        return _good_number("current_limit", value)
    limit = real_array_or_none(value)
    return limit is not None and limit.shape in ((), (6,)) and bool(np.all(np.isfinite(limit) & (limit > 0)))


def _initial_q() -> st.SearchStrategy[tuple[object, bool]]:
    near_zero = hnp.arrays(np.float64, 6, elements=st.floats(-0.5, 0.5))
    values = st.one_of(as_given(near_zero), corrupted(near_zero), wrong_arrays(((6,),)), JUNK)

    def good(value: object) -> bool:
        q = real_array_or_none(value)
        return q is not None and q.shape == (6,) and bool(np.all(np.isfinite(q)))
    return values.map(lambda v: (v, good(v)))


def _rotation() -> st.SearchStrategy[tuple[object, bool | None]]:
    angles = st.tuples(st.floats(-0.3, 0.3), st.floats(-0.9, -0.6))
    values = st.one_of(angles.map(lambda a: tool_rotation(*a)), corrupted(st.just(tool_rotation(0.0, -np.pi / 4))),
                       angles.map(lambda a: 2 * tool_rotation(*a)), wrong_arrays(((3, 3),)), JUNK)

    def good(value: object) -> bool | None:
        R = real_array_or_none(value)
        rotation = (R is not None and R.shape == (3, 3) and bool(np.all(np.isfinite(R)))
                    and np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) > 0)
        return None if rotation else False
    return values.map(lambda v: (v, good(v)))


def _config() -> st.SearchStrategy[tuple[object, bool | None]]:
    values = st.one_of(st.just((-1, 1, 1)), st.lists(st.sampled_from([1, -1, 0, 2, True]), max_size=4).map(tuple),
                       JUNK)

    def good(value: object) -> bool | None:
        signs = (isinstance(value, tuple | list) and len(value) == 3
                 and all(not isinstance(k, bool) and k in (1, -1) for k in value))
        return (True if tuple(value) == (-1, 1, 1) else None) if signs else False
    return values.map(lambda v: (v, good(v)))


def _joints() -> st.SearchStrategy[tuple[object, bool]]:
    values = st.one_of(st.lists(st.integers(-1, 6), max_size=7), JUNK)
    return values.map(lambda v: (v, isinstance(v, list) and len(v) > 0 and len(set(v)) == len(v)
                                 and all(type(j) is int and 0 <= j < 6 for j in v)))


def _disturbance() -> st.SearchStrategy[tuple[object, bool]]:
    values = st.one_of(st.booleans(), st.none(), st.just(np.sin), st.just(lambda t: np.full(len(t), np.nan)),
                       st.just(lambda t: np.zeros((len(t), 2))), st.just(lambda t: 1 / 0), st.just(lambda: 0), JUNK)
    return values.map(lambda v: (v, v is None or isinstance(v, bool) or v is np.sin))


def _timestep() -> st.SearchStrategy[tuple[object, bool]]:
    good = (0.001, 0.002, 0.0005)
    values = st.one_of(st.sampled_from([*good, 1e-300, 1e300]), SPECIAL, JUNK)
    return values.map(lambda v: (v, isinstance(v, float) and v in good))


OPTION_NAMES = sorted({f.name for f in fields(EpisodeOptions)} - {"trajectory"})


def test_every_episode_option_has_generated_values():
    """A new option must get its strategy here: the property below covers every field."""
    for name in OPTION_NAMES:
        assert _option_values(name) is not None


@pytest.mark.parametrize("name", OPTION_NAMES)
@settings(max_examples=max(5, settings.default.max_examples // 2))
@given(data=st.data())
@counted
def test_every_episode_option_gives_an_episode_or_names_itself(name, data):
    value, good = data.draw(_option_values(name), label=name)
    overrides = {"duration": DURATION, name: value}
    if name == "disturbance_joints":
        overrides["disturbance"] = True  # the joints take effect with a disturbance
    episode, err = outcome(lambda: Episode(trajectory="circle", **overrides))
    if good is None:
        # A value that shapes the path: an unreachable path is refused as an infeasible trajectory.
        if err is not None:
            assert_refused(err, "trajectory")
    elif good:
        assert err is None, f"a good {name} refused: {err}"
    else:
        assert_refused(err, name)
    if episode is not None:
        gains = untuned_gains(episode.options.controller, episode.options.preset)
        _assert_scored(episode.run(gains), 1)
        episode.close()


@given(options=st.one_of(st.builds(dict), JUNK, st.just(EpisodeOptions(duration=DURATION))))
@counted
def test_episode_takes_an_episode_options_or_keywords(options):
    episode, err = outcome(lambda: Episode(options))
    if isinstance(options, EpisodeOptions):
        assert err is None
        episode.close()
    elif options is None:
        assert err is None
        episode.close()
    else:
        assert_refused(err, "options")
