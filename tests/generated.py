"""What the property-based tests of bad input share (tests/test_generated_*.py): strategies of wrong values,
the contract every public entry point keeps, the count of inputs tried and the hang guard.

The contract: an input gives a result, or a ValueError or TypeError whose message names the argument.
Any other exception fails the property, and so does a result where the test's own independent check
says the input is bad, or a refusal where it says the input is good.
"""

from __future__ import annotations

import faulthandler
import functools
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

EXAMPLES: Counter[str] = Counter()
"""Inputs tried per property, printed at the end of the session (tests/conftest.py)."""

SHARE_SECONDS = 120.0
"""No single property may run longer than this: a hang is dumped (every thread's stack) and ends the run."""


def counted(test: Callable) -> Callable:
    """Count each input the property is called with (under `@given`, which calls it once per input)."""

    @functools.wraps(test)
    def run(*args, **kwargs):
        EXAMPLES[test.__name__] += 1
        return test(*args, **kwargs)

    return run


@contextmanager
def hang_guard(seconds: float = SHARE_SECONDS) -> Iterator[None]:
    """End the process with every thread's stack if the block takes longer than `seconds` (a C loop that never
    returns cannot be interrupted from Python: faulthandler's watchdog thread is what still runs)."""
    faulthandler.dump_traceback_later(seconds, exit=True)
    try:
        yield
    finally:
        faulthandler.cancel_dump_traceback_later()


def outcome(call: Callable[[], object]) -> tuple[object | None, Exception | None]:
    """(result, None) or (None, the ValueError or TypeError raised); any other exception propagates."""
    try:
        return call(), None
    except (ValueError, TypeError) as err:
        return None, err


def assert_refused(err: Exception | None, *names: str) -> None:
    """The input was refused with a ValueError or TypeError naming one of `names`."""
    assert err is not None, f"an input that breaks the contract of {names} was accepted"
    assert isinstance(err, ValueError | TypeError), repr(err)
    assert any(name in str(err) for name in names), f"the message names none of {names}: {err}"


NUMERIC_DTYPES = st.sampled_from([np.float64, np.float32, np.int64, np.int32, np.uint8])
ODD_DTYPES = st.sampled_from([np.bool_, np.complex128, np.str_, object])
SPECIAL = st.sampled_from([np.nan, np.inf, -np.inf, 0.0, -0.0, -1.0, -1e300, 1e-320, 1e300])

NOT_NUMBERS = st.one_of(
    st.none(),
    st.booleans(),
    st.just(10**400),
    st.complex_numbers(max_magnitude=1e3),
    st.text(max_size=6),
    st.binary(max_size=4),
    st.lists(st.floats(allow_nan=True), max_size=4),
    st.lists(st.text(max_size=2), max_size=3),
    st.dictionaries(st.text(max_size=2), st.integers(), max_size=2),
    st.tuples(st.integers(), st.text(max_size=2)),
    st.builds(object),
    st.just(np.array(0.5)),
)
"""Values of the wrong kind for a number (an int too big for a float, a 0-d array), and for almost anything else."""
JUNK = st.one_of(NOT_NUMBERS, st.integers(-(10**20), 10**20), st.floats(allow_nan=True, allow_infinity=True))
"""Values of the wrong kind for almost any argument (numbers of any size included: not for times, which would
make valid episodes of any length)."""


def wrong_arrays(valid_shapes: tuple[tuple[int, ...], ...]) -> st.SearchStrategy[np.ndarray]:
    """Float arrays of any shape but `valid_shapes`, and arrays of a valid shape in an odd dtype (bool, complex,
    str, object)."""
    shapes = hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=20).filter(lambda s: s not in valid_shapes)
    numeric = shapes.flatmap(lambda s: hnp.arrays(np.float64, s, elements=st.floats(0.1, 10.0)))
    odd = st.tuples(ODD_DTYPES, st.sampled_from(valid_shapes)).map(lambda d: np.ones(d[1], dtype=d[0]))
    return st.one_of(numeric, odd)


@st.composite
def corrupted(draw: st.DrawFn, valid: st.SearchStrategy[np.ndarray]) -> np.ndarray:
    """A valid array with one entry replaced by a special value (NaN, inf, zero, a negative, a huge or a tiny one)."""
    a = np.array(draw(valid), dtype=float)
    index = tuple(draw(st.integers(0, n - 1)) for n in a.shape)
    a[index] = draw(SPECIAL)
    return a


def as_given(arrays: st.SearchStrategy[np.ndarray]) -> st.SearchStrategy[object]:
    """The arrays as arrays, in another numeric dtype, or as nested lists."""
    return st.one_of(arrays, arrays.map(lambda a: a.tolist()),
                     st.tuples(arrays, NUMERIC_DTYPES).map(lambda p: _cast(*p)))


def _cast(a: np.ndarray, dtype: type) -> np.ndarray:
    with np.errstate(invalid="ignore", over="ignore"):
        return a.astype(dtype)


def real_array_or_none(values: object) -> np.ndarray | None:
    """The test's own reading of "an array of real numbers": ints or floats, not bools, strings, complex, objects."""
    if isinstance(values, str | bytes) or values is None:
        return None
    try:
        array = np.asarray(values)
    except ValueError:
        return None
    return array.astype(float) if array.dtype.kind in "iuf" else None


def plain_number(value: object) -> float | None:
    """The test's own reading of "a real number": an int or float (not a bool) that a float holds, else None."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        return None
    try:
        return float(value)
    except OverflowError:
        return None
