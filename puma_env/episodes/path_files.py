"""A user's path from a CSV file: tool positions `t,x,y,z` (m) or joint angles `t,q1,...,q6` (rad).

The file has a header naming its columns and one row per sample, times in
seconds strictly increasing from 0. Both forms are resampled to the control
rate the same way, by a cubic spline through the rows (not-a-knot; rows
already on the 1 ms grid are taken as they are), into the sampled
trajectories that `puma_env.episodes.trajectories.joint_reference` takes:
tool positions (n + 1, 3), solved by the closed-form IK with the episode's
tool orientation and arm configuration, or joint angles (n + 1, 6), used
as they are. The episode's duration is the file's last time.

Everything a file can get wrong is refused with the row and column named:
a missing or unknown column, a non-numeric or non-finite cell, times that do
not start at 0 or do not increase, a tool row the arm cannot reach (with the
IK's reason), a joint row outside the joint limits, and a path faster than a
joint can follow (`trajectories.MAX_JOINT_STEP` per sample). The resampled
path is checked too, as the episode will solve it: a spline that leaves a
joint's limits between rows that keep them is refused with the time, the joint
and the rows, and any other fault of the whole path with its time.
"""

from __future__ import annotations

import csv
import hashlib
from pathlib import Path

import numpy as np

from puma_env.episodes.trajectories import (
    DEFAULT_CONFIG,
    DEFAULT_ROTATION,
    MAX_JOINT_STEP,
    PathFile,
    joint_reference,
)
from puma_env.model import params
from puma_env.model.kinematics import IKError, ikine

TOOL_COLUMNS = ("t", "x", "y", "z")
JOINT_COLUMNS = ("t", *(f"q{j + 1}" for j in range(params.NJOINTS)))


def read_path_file(path: str | Path, timestep: float = params.TIMESTEP,
                   rotation: np.ndarray | None = None, config: tuple[int, int, int] | None = None) -> PathFile:
    """Read and resample a CSV path (see the module docstring).

    `rotation` and `config` (default: the episodes' own, `trajectories.DEFAULT_ROTATION` and
    `DEFAULT_CONFIG`) are the tool orientation and arm configuration with which each row of a tool path
    is checked for reach.

    Raises:
        ValueError: the file cannot be read or breaks a rule of the module docstring; the message names
            the file, and the row (1 = the first after the header) and the column where it can.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise ValueError(f"cannot read the path file: {err.strerror} ({path})") from None
    try:
        rows = list(csv.reader(raw.decode("utf-8-sig").splitlines()))
    except (UnicodeDecodeError, csv.Error) as err:
        raise ValueError(f"the path file is not a CSV text file: {err} ({path})") from None
    rows = [row for row in rows if any(cell.strip() for cell in row)]
    if not rows:
        raise ValueError(f"the path file is empty: it needs a header {','.join(TOOL_COLUMNS)} or "
                         f"{','.join(JOINT_COLUMNS)} and rows ({path})")
    header = tuple(cell.strip().lower() for cell in rows[0])
    kind = {TOOL_COLUMNS: "tool", JOINT_COLUMNS: "joints"}.get(header)
    if kind is None:
        tool_like = len(set(header) & set(TOOL_COLUMNS[1:])) >= len(set(header) & set(JOINT_COLUMNS[1:]))
        expected = TOOL_COLUMNS if tool_like else JOINT_COLUMNS
        missing = [c for c in expected if c not in header]
        extra = [c for c in header if c not in expected]
        what = (f"missing column {', '.join(missing)}" if missing else "") + (
            ("; " if missing and extra else "") + f"unknown column {', '.join(extra)}" if extra else "")
        raise ValueError(f"the path file's header must be {','.join(TOOL_COLUMNS)} (tool positions, m) or "
                         f"{','.join(JOINT_COLUMNS)} (joint angles, rad), in that order, got "
                         f"{','.join(header)}: {what or 'columns out of order'} ({path})")
    values = np.empty((len(rows) - 1, len(header)))
    for i, row in enumerate(rows[1:], start=1):
        if len(row) != len(header):
            raise ValueError(f"row {i} has {len(row)} cells, the header {len(header)} ({path})")
        for c, cell in enumerate(row):
            try:
                values[i - 1, c] = float(cell)
            except ValueError:
                raise ValueError(f"row {i}, column {header[c]}: {cell.strip()!r} is not a number ({path})") from None
            if not np.isfinite(values[i - 1, c]):
                raise ValueError(f"row {i}, column {header[c]}: {cell.strip()!r} is not finite ({path})")
    if len(values) < 2:
        raise ValueError(f"the path file needs at least 2 rows of samples, got {len(values)} ({path})")
    t = values[:, 0]
    if t[0] != 0.0:
        raise ValueError(f"row 1, column t: the times must start at 0 s, got {t[0]!r} ({path})")
    steps = np.diff(t)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0)) + 2
        raise ValueError(f"row {i}, column t: the times must increase strictly, got {t[i - 1]!r} after "
                         f"{t[i - 2]!r} ({path})")
    points = values[:, 1:]
    if kind == "tool":
        _check_reach(points, DEFAULT_ROTATION if rotation is None else rotation,
                     DEFAULT_CONFIG if config is None else config, path)
    else:
        outside = (points < params.QMIN) | (points > params.QMAX)
        if np.any(outside):
            i, j = (int(k) for k in np.argwhere(outside)[0])
            raise ValueError(f"row {i + 1}, column q{j + 1}: {float(points[i, j]):g} rad lies outside joint {j + 1}'s "
                             f"limits [{params.QMIN[j]:.4f}, {params.QMAX[j]:.4f}] rad ({path})")
    samples = _resample(t, points, timestep)
    if kind == "joints":
        jumps = np.abs(np.diff(samples, axis=0))
        if np.any(jumps > MAX_JOINT_STEP):
            k, j = (int(i) for i in np.argwhere(jumps > MAX_JOINT_STEP)[0])
            raise ValueError(f"the path is too fast at t = {(k + 1) * timestep:.3f} s: joint {j + 1} moves "
                             f"{jumps[k, j]:.3f} rad in one {timestep:g} s sample, more than {MAX_JOINT_STEP} rad "
                             f"({path})")
        _check_resampled_limits(samples, t, timestep, path)
    path_file = PathFile(path.name, hashlib.sha256(raw).hexdigest(), kind, samples, float(timestep))
    try:  # the whole resampled path as the episode will solve it, so that no fault waits for the episode
        joint_reference(path_file, rotation=DEFAULT_ROTATION if rotation is None else rotation,
                        config=DEFAULT_CONFIG if config is None else config, timestep=timestep)
    except ValueError as err:
        raise ValueError(f"the path resampled to {timestep:g} s: {err} ({path})") from None
    return path_file


def _check_resampled_limits(samples: np.ndarray, t: np.ndarray, timestep: float, path: Path) -> None:
    """Refuse a joint path whose spline leaves a joint's limits between rows that keep them."""
    outside = (samples < params.QMIN) | (samples > params.QMAX)
    if np.any(outside):
        k, j = (int(i) for i in np.argwhere(outside)[0])
        row = int(np.searchsorted(t, k * timestep))  # the sample lies between rows `row` and `row + 1`
        raise ValueError(f"the path leaves joint {j + 1}'s limits [{params.QMIN[j]:.4f}, {params.QMAX[j]:.4f}] rad "
                         f"at t = {k * timestep:.3f} s, between rows {row} and {row + 1}: the cubic spline through "
                         f"the rows reaches q{j + 1} = {float(samples[k, j]):.4f} rad there; add rows or move them "
                         f"away from the limit ({path})")


def _check_reach(points: np.ndarray, rotation: np.ndarray, config: tuple[int, int, int], path: Path) -> None:
    """Refuse the first tool row the arm cannot reach with this orientation and configuration."""
    poses = np.zeros((len(points), 4, 4))
    poses[:, :3, :3] = rotation
    poses[:, :3, 3] = points
    poses[:, 3, 3] = 1.0
    try:
        ikine(poses, *config)
    except IKError as err:
        raise ValueError(f"row {int(err.index[0]) + 1}: the tool position {points[err.index[0]].tolist()} m is "
                         f"unreachable: {err.reason} ({path})") from None


def _resample(t: np.ndarray, points: np.ndarray, timestep: float) -> np.ndarray:
    """The points at t = k·timestep, k = 0..round(t_last/timestep): the rows themselves where they already lie
    on that grid, else a not-a-knot cubic spline through them (a straight line through two rows)."""
    n = round(t[-1] / timestep)
    grid = np.arange(n + 1) * timestep
    if len(t) == n + 1 and np.allclose(t, grid, rtol=0, atol=1e-9 * timestep):
        return points.copy()
    if len(t) == 2:
        return points[0] + (grid[:, None] / t[-1]) * (points[1] - points[0])
    from scipy.interpolate import CubicSpline

    return CubicSpline(t, points, axis=0, bc_type="not-a-knot")(np.minimum(grid, t[-1]))
