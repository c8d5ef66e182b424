"""Checks of the values a user hands the package, shared by every layer: one message style.

Each names the argument, shows the value and says what is allowed. A value of the wrong kind (a string,
None, a dict, complex or boolean numbers where real ones are wanted) is a TypeError; a number or array of
the right kind with a wrong value or shape is the caller's ValueError. Booleans are not numbers here:
`True` as a gain or a duration is a slip, not a 1.
"""

from __future__ import annotations

import reprlib
from numbers import Integral, Real

import numpy as np

from tuners.validation import real_points

_LARGEST = np.iinfo(np.int64).max
_REPR = reprlib.Repr()
_REPR.maxlist = _REPR.maxtuple = 4
_REPR.maxstring = 40
_REPR.maxother = 60


def shown(value: object) -> str:
    """A short repr of a value for an error message (long lists and arrays elided)."""
    if isinstance(value, np.ndarray):
        return np.array2string(value, threshold=8, edgeitems=2) if value.size else repr(value)
    return _REPR.repr(value)


def is_number(value: object) -> bool:
    """A real number (Python or numpy scalar), not a bool."""
    return isinstance(value, Real) and not isinstance(value, bool | np.bool_)


def check_flag(name: str, value: object) -> bool:
    """True or False (numpy's too)."""
    if not isinstance(value, bool | np.bool_):
        raise TypeError(f"{name} must be True or False, got {shown(value)}")
    return bool(value)


def check_real(name: str, value: object, allowed: str) -> float:
    """A real number as a float; `allowed` says what the caller accepts ("a positive number of seconds")."""
    if not is_number(value):
        raise TypeError(f"{name} must be {allowed}, got {shown(value)}")
    try:
        return float(value)
    except OverflowError:
        raise ValueError(f"{name} must be {allowed}, got {shown(value)}, beyond the range of a float") from None


def check_count(name: str, value: object, minimum: int = 1) -> int:
    """An integer >= minimum (3.0 counts as 3, True does not)."""
    allowed = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"
    if not is_number(value):
        raise TypeError(f"{name} must be {allowed}, got {shown(value)}")
    integral = isinstance(value, Integral) or (np.isfinite(value) and float(value).is_integer())
    if not (integral and value >= minimum):
        raise ValueError(f"{name} must be {allowed}, got {shown(value)}")
    if value > _LARGEST:
        raise ValueError(f"{name} must be {allowed} that a 64-bit integer holds, got {shown(value)}")
    return int(value)


def real_array(name: str, values: object) -> np.ndarray:
    """An array of real numbers (ints or floats, not bools, strings or complex numbers) as floats: the tuners'
    check (`tuners.validation.real_points`), with the values shown in its messages.

    Raises:
        TypeError: values of another kind.
        ValueError: a ragged nesting of sequences.
    """
    return real_points(name, values, show=shown)
