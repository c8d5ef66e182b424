"""The checks on what an optimizer hands a problem: one point (d,) or a batch (n, d) of finite gains in the box.

Every refusal is a `ValueError` naming what was wrong and what is allowed: the shape and the expected one,
the row that holds a NaN or an infinity, the row and coordinate (by gain name) outside the bounds. Points
are never clipped into the box: a point outside it is a bug in the optimizer's handling of the bounds, and
an evaluation spent on a silently moved point would be counted against the wrong point.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from tuners.validation import real_points


def checked_points(X: object, lower: np.ndarray, upper: np.ndarray,
                   names: Sequence[str]) -> tuple[np.ndarray, bool]:
    """(points (n, d) as floats, whether X was a single point (d,)); refuses anything else (module docs)."""
    d = lower.size
    array = real_points("points", X, wrong_kind=ValueError, expected=f"one point ({d},) or a batch (n, {d}) of numbers")
    single = array.ndim == 1
    if not ((single and array.shape == (d,)) or (array.ndim == 2 and array.shape[1] == d and len(array) > 0)):
        raise ValueError(f"points must be one point ({d},) or a batch (n, {d}) with n >= 1, got shape "
                         f"{array.shape}")
    points = np.atleast_2d(array)
    bad_rows = np.flatnonzero(~np.isfinite(points).all(axis=1))
    if bad_rows.size:
        row = int(bad_rows[0])
        raise ValueError(f"row {row} of the points holds NaN or inf ({points[row].tolist()}); every coordinate must "
                         "be a finite number")
    outside = (points < lower) | (points > upper)
    if outside.any():
        row, col = (int(i) for i in np.argwhere(outside)[0])
        raise ValueError(f"row {row}, coordinate {col} ({names[col]}) = {float(points[row, col])!r} is outside the "
                         f"bounds [{float(lower[col])!r}, {float(upper[col])!r}]; points outside the box are refused, "
                         "not clipped")
    return points, single
