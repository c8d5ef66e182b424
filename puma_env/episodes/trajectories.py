"""Cartesian tracking paths and their joint-space references.

The paper's two paths lie in a horizontal plane (its eqs. 11-14):

* circle:    x = 0.15·cos(2u) + 0.35,  y = 0.15·sin(2u) + 0.2;
* butterfly: r = e^cos(u) - 2·cos(4u) - sin⁵(u/12),
             x = 0.02·cos(u)·r + 0.35,  y = 0.02·sin(u)·r + 0.2.

What the paper leaves open, and the defaults chosen here (all parameters):

* time scaling: u = t (seconds), so the circle is one revolution in
  `CIRCLE_DURATION` = π s (tool speed 0.3 m/s) and the butterfly one full
  figure, both wings, in `BUTTERFLY_DURATION` = 2π s (peak speed about
  0.35 m/s). Longer butterflies repeat the figure with the slow sin⁵(u/12)
  modulation.
* plane height and tool orientation: the tool point moves in the plane
  z = `DEFAULT_HEIGHT` = 0.15 m, the tool axis pointing along +x and 45° below
  the horizontal (`tool_rotation(0, -45°)`), the arm righty, elbow up, wrist
  not flipped (k = (-1, 1, 1)). Pointing the tool straight down is not
  feasible for this arm over the whole circle: the wrist would need q4 near
  180° (beyond the 170° limit) or, flipped, q5 near zero (the wrist
  singularity). With the defaults every point of both paths is reachable,
  at least 27° inside every joint limit, and far from all three
  singularities: |sin q5| >= 0.6, the wrist centre at least 0.15 m from the
  shoulder singularity (reach along x1), and the elbow at least 72° from full
  stretch (`tests/test_trajectories.py` checks these margins). Higher planes
  run into joint 3's limit, lower ones into the floor.

Joint references come from the closed-form IK for one arm configuration,
solved for the whole path at once and unwrapped in time; velocities are
central differences of the IK solution over ±1 µs (analytic to about 1e-9
relative). Each episode starts at q = 0 while the reference does not, so it
opens with a step, as in the paper.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from puma_env.model import params
from puma_env.model.checks import check_real, real_array, shown
from puma_env.model.kinematics import IKError, fkine, ikine

CIRCLE_DURATION = np.pi
BUTTERFLY_DURATION = 2 * np.pi
DEFAULT_HEIGHT = 0.15
"""Height of the paths' plane (the tool point) above the floor, m."""


@dataclass(frozen=True, eq=False)
class PathFile:
    """A path read from a CSV file (`puma_env.episodes.path_files.read_path_file`), resampled to the control
    rate: what `EpisodeOptions.trajectory` takes.

    Attributes:
        name: the file's name (how runs and reports name the path).
        digest: SHA-256 of the file's bytes (how a run recognises its path on resume).
        kind: "tool" (positions, m) or "joints" (angles, rad).
        samples: (n + 1, 3) positions or (n + 1, 6) angles at t = k·timestep.
        timestep: the control period the samples are on, s.
    """

    name: str
    digest: str
    kind: str
    samples: np.ndarray = field(repr=False)
    timestep: float

    @property
    def duration(self) -> float:
        return (len(self.samples) - 1) * self.timestep

    def __repr__(self) -> str:
        return f"PathFile({self.name!r}, sha256={self.digest[:16]})"


def tool_rotation(azimuth: float, elevation: float) -> np.ndarray:
    """Tool orientation whose z6 axis points at (azimuth, elevation), rad, x6 horizontal.

    z6 = (cos e·cos a, cos e·sin a, sin e) and x6 = z0 × z6 normalized, so the
    tool's x axis stays level; elevation must not be ±π/2.
    """
    z = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
    x = np.cross([0.0, 0.0, 1.0], z)
    norm = np.linalg.norm(x)
    if norm < 1e-9:
        raise ValueError(f"elevation {elevation!r} rad points the tool vertically: its x axis is undefined")
    x /= norm
    return np.column_stack([x, np.cross(z, x), z])


DEFAULT_ROTATION = tool_rotation(0.0, -np.pi / 4)
"""Tool axis along +x, 45° below the horizontal (read-only: every episode's default shares it)."""
DEFAULT_ROTATION.setflags(write=False)
DEFAULT_CONFIG = (-1, 1, 1)
"""Righty, elbow up, no flip."""
MAX_JOINT_STEP = 0.05
"""Largest joint change between two 1 ms samples of a feasible reference, rad
(50 rad/s): anything larger is a branch change or a singularity on the path."""
_VELOCITY_DELTA = 1e-6
MAX_STEPS = 10**8
"""The most samples an episode's reference may have: 28 hours at 1 ms, 5 GB of joint angles alone."""

NAMED = ("circle", "butterfly")


def circle_xy(t: np.ndarray) -> np.ndarray:
    """The paper's circle, eqs. (11)-(12), with u = t: (..., 2) in metres."""
    u = np.asarray(t, dtype=float)
    return np.stack([0.15 * np.cos(2 * u) + 0.35, 0.15 * np.sin(2 * u) + 0.2], axis=-1)


def butterfly_xy(t: np.ndarray) -> np.ndarray:
    """The paper's butterfly, eqs. (13)-(14), with u = t: (..., 2) in metres."""
    u = np.asarray(t, dtype=float)
    r = np.exp(np.cos(u)) - 2 * np.cos(4 * u) - np.sin(u / 12) ** 5
    return np.stack([0.02 * np.cos(u) * r + 0.35, 0.02 * np.sin(u) * r + 0.2], axis=-1)


_PATHS = {"circle": (circle_xy, CIRCLE_DURATION), "butterfly": (butterfly_xy, BUTTERFLY_DURATION)}


@dataclass(frozen=True, eq=False)
class JointReference:
    """A sampled reference: times t_k = k·h, k = 0..nsteps, and its joint and tool values."""

    name: str
    timestep: float
    t: np.ndarray
    """(nsteps + 1,) s."""
    q: np.ndarray
    """(nsteps + 1, 6) joint angles, rad."""
    qd: np.ndarray
    """(nsteps + 1, 6) joint velocities, rad/s."""
    position: np.ndarray
    """(nsteps + 1, 3) desired tool position, m."""

    @property
    def nsteps(self) -> int:
        return len(self.t) - 1


def _poses(position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    T = np.zeros((*position.shape[:-1], 4, 4))
    T[..., :3, :3] = rotation
    T[..., :3, 3] = position
    T[..., 3, 3] = 1.0
    return T


def _solve(poses: np.ndarray, t: np.ndarray, config: tuple[int, int, int]) -> np.ndarray:
    try:
        return ikine(poses, *config)
    except IKError as err:
        raise ValueError(f"trajectory infeasible at t = {t[err.index[0]]:.3f} s: {err.reason}") from err


def _check_continuity(q: np.ndarray, t: np.ndarray) -> None:
    jumps = np.abs(np.diff(q, axis=0))
    if np.any(jumps > MAX_JOINT_STEP):
        k, j = (int(i) for i in np.argwhere(jumps > MAX_JOINT_STEP)[0])
        raise ValueError(
            f"trajectory infeasible at t = {t[k + 1]:.3f} s: joint{j + 1} jumps by {jumps[k, j]:.3f} rad in one "
            f"step (more than {MAX_JOINT_STEP} rad): the path crosses a singularity or a configuration boundary"
        )
    outside = (q < params.QMIN) | (q > params.QMAX)
    if np.any(outside):
        k, j = (int(i) for i in np.argwhere(outside)[0])
        raise ValueError(f"trajectory infeasible at t = {t[k]:.3f} s: joint{j + 1} leaves its limits "
                         f"while the path unwinds ({q[k, j]:.3f} rad)")


def _unwrap_into_limits(q: np.ndarray) -> np.ndarray:
    """Unwrap in time, then shift each joint by whole turns so its start is the IK's in-limit value."""
    unwrapped = np.unwrap(q, axis=0)
    return unwrapped + (q[0] - unwrapped[0])


def joint_reference(
    trajectory: str | Callable[[np.ndarray], np.ndarray] | np.ndarray = "circle",
    *,
    duration: float | None = None,
    height: float = DEFAULT_HEIGHT,
    rotation: np.ndarray = DEFAULT_ROTATION,
    config: tuple[int, int, int] = DEFAULT_CONFIG,
    timestep: float = params.TIMESTEP,
) -> JointReference:
    """Sample a path and solve it into joint references.

    Args:
        trajectory: "circle" or "butterfly" (the paper's, in the plane z =
            `height`); a callable mapping times (n,) to tool positions (n, 3)
            in metres (orientation `rotation`); tool positions (n + 1, 3),
            poses (n + 1, 4, 4) or joint angles (n + 1, 6) sampled every
            `timestep` from t = 0; or a CSV file's path
            (`puma_env.episodes.path_files.read_path_file`).
        duration: episode length, s (default: the path's own; required for callables; for a sampled path
            or a file at most its own, which it then cuts).
        height: plane of the named paths, m.
        rotation: tool orientation for position-only paths, (3, 3).
        config: arm configuration (k1, k2, k3) for the IK.
        timestep: sampling time, s.

    Raises:
        ValueError: unknown name, bad arguments, or an infeasible path (naming
            the time of the first bad point and why).
    """
    height = check_real("height", height, "a finite height in m")
    if not np.isfinite(height):
        raise ValueError(f"height must be a finite height in m, got {height!r}")
    timestep = check_real("timestep", timestep, "a positive number of seconds")
    if duration is not None:
        duration = check_real("duration", duration, "a number of seconds or None")
    rotation = check_rotation(rotation)
    config = check_config(config)
    if isinstance(trajectory, PathFile):
        return _from_file(trajectory, duration, rotation, config, timestep)
    if isinstance(trajectory, str):
        if trajectory not in _PATHS:
            raise ValueError(f"unknown trajectory {trajectory!r}; valid names: {', '.join(NAMED)}")
        return _named_reference(trajectory, duration, height, rotation.tobytes(), config, timestep)
    if callable(trajectory):
        if duration is None:
            raise ValueError("duration is required for a trajectory given as a callable")
        return _from_callable("custom", trajectory, duration, rotation, config, timestep)
    return _from_samples(real_array("trajectory", trajectory), rotation, config, timestep, duration)


def check_rotation(rotation: object) -> np.ndarray:
    """A rotation matrix (3, 3): orthonormal, determinant +1, to within 1e-6."""
    R = real_array("rotation", rotation)
    if R.shape != (3, 3):
        raise ValueError(f"rotation must be a rotation matrix (3, 3), got shape {R.shape}")
    if not (np.all(np.isfinite(R)) and np.allclose(R.T @ R, np.eye(3), atol=1e-6)
            and np.isclose(np.linalg.det(R), 1.0, atol=1e-6)):
        raise ValueError(f"rotation must be a rotation matrix (orthonormal, determinant +1), got {shown(R)}")
    return R


def check_config(config: object) -> tuple[int, int, int]:
    """An arm configuration (k1, k2, k3), each +1 or -1."""
    values = tuple(config) if isinstance(config, tuple | list) or np.ndim(config) == 1 else None
    if values is None or len(values) != 3 or any(isinstance(k, bool | np.bool_) or k not in (1, -1) for k in values):
        raise ValueError(f"config must be three signs (k1, k2, k3), each +1 or -1, got {shown(config)}")
    return tuple(int(k) for k in values)


@lru_cache(maxsize=32)
def _named_reference(name: str, duration: float | None, height: float, rotation: bytes,
                     config: tuple[int, int, int], timestep: float) -> JointReference:
    xy, default_duration = _PATHS[name]

    def position(t: np.ndarray) -> np.ndarray:
        return np.concatenate([xy(t), np.full((*np.shape(t), 1), height)], axis=-1)

    R = np.frombuffer(rotation).reshape(3, 3)
    return _from_callable(name, position, default_duration if duration is None else duration, R, config, timestep)


def _check_time(duration: float, timestep: float) -> int:
    timestep = check_real("timestep", timestep, "a positive number of seconds")
    if not (np.isfinite(timestep) and timestep > 0):
        raise ValueError(f"timestep must be a positive number of seconds, got {timestep!r}")
    duration = check_real("duration", duration, f"a number of seconds, at least one timestep ({timestep} s)")
    if not (np.isfinite(duration) and duration >= timestep):
        raise ValueError(f"duration must be at least one timestep ({timestep} s), got {duration!r}")
    nsteps = duration / timestep
    if nsteps > MAX_STEPS:
        raise ValueError(f"duration {duration!r} s at the timestep {timestep!r} s is {nsteps:.3g} steps, more than "
                         f"an episode holds ({MAX_STEPS:.0e})")
    return round(nsteps)


def _from_callable(name: str, position: Callable[[np.ndarray], np.ndarray], duration: float,
                   rotation: np.ndarray, config: tuple[int, int, int], timestep: float) -> JointReference:
    nsteps = _check_time(duration, timestep)
    t = np.arange(nsteps + 1) * timestep
    p = _positions(position, t)
    q = _unwrap_into_limits(_solve(_poses(p, rotation), t, config))
    _check_continuity(q, t)
    ahead = _positions(position, t + _VELOCITY_DELTA)
    behind = _positions(position, t - _VELOCITY_DELTA)
    q_ahead = ikine(_poses(ahead, rotation), *config, check_limits=False)
    q_behind = ikine(_poses(behind, rotation), *config, check_limits=False)
    step = np.angle(np.exp(1j * (q_ahead - q_behind)))
    qd = step / (2 * _VELOCITY_DELTA)
    return JointReference(name, timestep, t, q, qd, p)


def _positions(position: Callable[[np.ndarray], np.ndarray], t: np.ndarray) -> np.ndarray:
    """A path callable's positions (n, 3), m, at times t (n,): whatever goes wrong in it names the trajectory."""
    try:
        returned = position(t)
    except Exception as err:
        raise ValueError(f"the trajectory callable failed at times {shown(t)}: {type(err).__name__}: {err}") from err
    p = real_array("the trajectory callable's positions", returned)
    if p.shape != (len(t), 3):
        raise ValueError(f"a trajectory callable must map times (n,) to positions (n, 3), got shape {p.shape}")
    _check_finite(p, t, "the trajectory callable returned")
    return p


def _check_finite(values: np.ndarray, t: np.ndarray, what: str) -> None:
    bad = ~np.isfinite(values.reshape(len(values), -1)).all(axis=1)
    if np.any(bad):
        k = int(np.argmax(bad))
        raise ValueError(f"trajectory positions must be finite: {what} {shown(values[k])} at t = {t[k]:.3f} s")


def _from_file(path: PathFile, duration: float | None, rotation: np.ndarray, config: tuple[int, int, int],
               timestep: float) -> JointReference:
    if path.timestep != timestep:
        raise ValueError(f"the path {path.name} was resampled to {path.timestep} s, the episode runs at {timestep} s")
    return _from_samples(path.samples, rotation, config, timestep, duration, name=path.name)


def _from_samples(samples: np.ndarray, rotation: np.ndarray, config: tuple[int, int, int], timestep: float,
                  duration: float | None = None, name: str = "sampled") -> JointReference:
    if duration is not None:
        if not (np.isfinite(duration) and timestep <= duration <= (len(samples) - 1) * timestep * (1 + 1e-12)):
            raise ValueError(f"duration must lie within the {name} path's {(len(samples) - 1) * timestep:g} s, "
                             f"got {duration!r}")
        samples = samples[: round(duration / timestep) + 1]
    joints = samples.ndim == 2 and samples.shape[1] == params.NJOINTS
    if samples.ndim == 2 and samples.shape[1] == 3:
        poses = _poses(samples, rotation)
    elif samples.ndim == 3 and samples.shape[1:] == (4, 4):
        poses = samples
    elif not joints:
        raise ValueError(f"a sampled trajectory must be positions (n, 3), poses (n, 4, 4) or joint angles (n, 6), "
                         f"got shape {samples.shape}")
    if len(samples) < 3:
        raise ValueError(f"a sampled trajectory needs at least 3 samples, got {len(samples)}")
    nsteps = len(samples) - 1
    _check_time(nsteps * timestep, timestep)
    t = np.arange(nsteps + 1) * timestep
    _check_finite(samples, t, "the sampled trajectory holds")
    q = samples.copy() if joints else _unwrap_into_limits(_solve(poses, t, config))
    _check_continuity(q, t)
    qd = np.gradient(q, timestep, axis=0, edge_order=2)
    position = fkine(q)[:, :3, 3] if joints else poses[:, :3, 3].copy()
    return JointReference(name, timestep, t, q, qd, position)
