"""Checks for the methods' and budgets' settings: one message style, naming the field, the value and what is allowed."""

from __future__ import annotations

from collections.abc import Callable
from numbers import Integral, Real

import numpy as np


def check_integer(name: str, value: object, minimum: int = 1, optional: bool = False) -> None:
    """An integral number >= minimum (None too, if optional); 3.0 counts as 3, True does not."""
    if optional and value is None:
        return
    if not (_real(value) and (isinstance(value, Integral) or float(value).is_integer()) and value >= minimum):
        allowed = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"
        raise ValueError(f"{name} must be {allowed}{' or None' if optional else ''}, got {value!r}")


def check_number(name: str, value: object, minimum: float | None = None, optional: bool = False) -> None:
    """A number, not NaN, >= minimum if one is given (None too, if optional)."""
    if optional and value is None:
        return
    if not (_real(value) and not (isinstance(value, float | np.floating) and np.isnan(value))
            and (minimum is None or value >= minimum)):
        allowed = "a number" if minimum is None else f"a number >= {minimum:g}"
        raise ValueError(f"{name} must be {allowed}{' or None' if optional else ''}, got {value!r}")


def check_positive(name: str, value: object, what: str = "number") -> None:
    """A finite number > 0."""
    if not (_real(value) and np.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive {what}, got {value!r}")


def check_probability(name: str, value: object) -> None:
    """A number in [0, 1]."""
    if not (_real(value) and 0.0 <= value <= 1.0):
        raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}")


def check_open_unit(name: str, value: object) -> None:
    """A number strictly between 0 and 1 (a contraction or cooling factor)."""
    if not (_real(value) and 0.0 < value < 1.0):
        raise ValueError(f"{name} must lie in (0, 1), got {value!r}")


def check_flag(name: str, value: object) -> None:
    """True or False (numpy's too)."""
    if not isinstance(value, bool | np.bool_):
        raise ValueError(f"{name} must be True or False, got {value!r}")


def check_choice(name: str, value: object, allowed: tuple[str, ...]) -> None:
    """One of the allowed strings."""
    if value not in allowed:
        raise ValueError(f"{name} must be one of {', '.join(repr(a) for a in allowed)}, got {value!r}")


def _real(value: object) -> bool:
    return isinstance(value, Real) and not isinstance(value, (bool, np.bool_))


def real_points(name: str, values: object, show: Callable[[object], str] | None = None,
                wrong_kind: type[Exception] = TypeError, expected: str = "an array of numbers") -> np.ndarray:
    """An array of real numbers (ints or floats; not bools, strings or complex numbers) as floats.

    The one check of "real numbers" for the tuners and the package alike; the callers' messages differ only by
    the parameters: `show` puts the values in the message (default: their dtype only), `wrong_kind` is the
    exception for values of another kind, `expected` says what a ragged sequence should have been.

    Raises:
        ValueError: a ragged nesting of sequences.
        wrong_kind: values of another kind.
    """
    try:
        array = np.asarray(values)
    except ValueError:
        raise ValueError(f"{name} must be {expected}, got a ragged sequence"
                         + ("" if show is None else f" {show(values)}")) from None
    if array.dtype.kind not in "iuf":
        raise wrong_kind(f"{name} must be real numbers (ints or floats), got "
                         + (f"{array.dtype} values" if show is None else show(values)))
    return array.astype(float)
