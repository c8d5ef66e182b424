"""The PUMA's digital joint servo, computed outside the model for many arms at once.

The paper's PID sees the true joint angle and velocity and acts within the
same step. A real joint controller does not (sources in docs/hardware.md):

* it is digital: the encoders are read at sample k, the voltage computed from
  them is applied from sample k+1 (one period of computation delay) and held
  for one period (zero-order hold at 1 kHz);
* it sees the joints through incremental encoders on the motor shafts:
  `COUNTS_PER_DEGREE` counts per degree of joint motion, and the count of
  encoder 6 includes joint 5's motion through the wrist gearing
  (`WRIST_COUPLING`);
* it has no velocity sensor of its own: the derivative is the filtered
  difference of the quantized angle, v_k = (T_f·v_{k-1} + y_k - y_{k-1})/(T_f + h)
  (backward Euler of s/(1 + T_f·s), the derivative filter of Åström &
  Hägglund), with T_f the hardware preset's
  `puma_env.episodes.presets.DERIVATIVE_FILTER_TIME`;
* its amplifier saturates: the command is clamped to ±`voltage_limit`, and
  the amplifier keeps the armature current within ±`current_limit` by holding
  its output within Eb ± R·I_max of the back-EMF Eb = Ke·N·q̇ (which is
  what a current limit does to a voltage drive once the L/R = 1-3 ms
  transient is over); the integrator stops while the command is clamped and
  the error would drive it further (conditional integration, anti-windup).

Every effect has its own switch, and with all of them off the law is the
paper's, E_k = kp·e_k + ki·S_k + kd·(q̇_ref,k - q̇_k), S_{k+1} = S_k + h·e_k,
applied within step k (what `tests/reference/paper_loop.py` does). Every
operation is per arm and per joint, so one arm's voltages do not depend on
which other arms share the batch.

One sample of the law is one compiled loop over the arms, `sample_law`
(`numba`, without fast-math: the same IEEE operations in the same order as
the numpy expressions of `encoder_counts`, `decoded_angles` and the
formulas above). The law runs once per 1 ms physics step, where numpy's
thirty-odd array operations would cost more than the physics of a few arms:
the episodes and the step-wise batch call it from their compiled stepping
loop (`puma_env.episodes.native`), the tests through `ServoLaw.command`.
Its measurement (`measure_arm`) and amplifier (`amplify`) are compiled
functions of their own, which computed torque's loop
(`puma_env.episodes.computed_torque`) calls too: every controller stepped
outside the model sees the arm, and drives it, through this one code.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from puma_env.episodes.observer import ORDER, ObserverFilter
from puma_env.model import params

COUNTS_PER_DEGREE = np.array([173.92, 239.59, 149.18, 211.21, 199.79, 106.51])
"""Encoder counts per degree of joint motion, joints 1-6 (about 0.1 mrad per count)."""
WRIST_COUPLING = -0.180556
"""Joint 5's motion seen by encoder 6, per unit of joint 5 angle: encoder 6 counts q6 + κ·q5."""
COUNTS_PER_RADIAN = COUNTS_PER_DEGREE * 180.0 / np.pi

_BACK_EMF = np.array([m.Ke * m.N for m in params.MOTORS])
"""Ke·N per joint: back-EMF volts per rad/s of joint speed."""
_RESISTANCE = np.array([m.R for m in params.MOTORS])


def encoder_counts(q: np.ndarray) -> np.ndarray:
    """The encoders' counts (..., 6) at joint angles q (..., 6), rad (counts are whole numbers)."""
    seen = np.array(q, dtype=float, copy=True)
    seen[..., 5] += WRIST_COUPLING * seen[..., 4]
    seen *= COUNTS_PER_RADIAN
    return np.round(seen, out=seen)


def decoded_angles(counts: np.ndarray) -> np.ndarray:
    """The joint angles (..., 6), rad, that the controller decodes from encoder counts."""
    q = counts / COUNTS_PER_RADIAN
    q[..., 5] -= WRIST_COUPLING * q[..., 4]
    return q


@dataclass(frozen=True)
class ServoSettings:
    """Which effects the servo law has (see the module docstring); all off is the paper's PID."""

    timestep: float = params.TIMESTEP
    delay: bool = False
    quantization: bool = False
    derivative_filter: float | None = None
    """None: the true joint velocity (the paper); 0: the raw difference of the measured angle; > 0: T_f, s."""
    voltage_limit: float | None = None
    current_limit: np.ndarray | None = None
    """Per joint, A (or None)."""
    integral_limit: float | None = None
    anti_windup: bool = False
    observer: ObserverFilter | None = None
    """The disturbance observer subtracted from the command (`puma_env.episodes.observer`), or None."""

    def __post_init__(self) -> None:
        for name in ("voltage_limit", "integral_limit"):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number or None, got {value!r}")
        if self.derivative_filter is not None and not (np.isfinite(self.derivative_filter)
                                                       and self.derivative_filter >= 0):
            raise ValueError(f"derivative_filter must be None or a time constant >= 0 s, got "
                             f"{self.derivative_filter!r}")
        if self.current_limit is not None:
            limit = np.asarray(self.current_limit, dtype=float)
            if limit.shape not in ((), (params.NJOINTS,)) or not np.all(np.isfinite(limit) & (limit > 0)):
                raise ValueError(f"current_limit must be positive amperes (one or six), got {self.current_limit!r}")
            object.__setattr__(self, "current_limit", np.broadcast_to(limit, (params.NJOINTS,)).copy())


@njit(cache=True, nogil=True)
def _clamp(value: float, low: float, high: float) -> float:
    """min(max(value, low), high) with numpy's NaN rule (a NaN operand gives NaN), as np.clip does."""
    if not (value >= low or value != value):
        value = low
    if not (value <= high or value != value):
        value = high
    return value


_QUANTIZATION, _FILTERED, _ANTI_WINDUP, _DELAY, _CURRENT_LIMIT, _OBSERVER = 1, 2, 4, 8, 16, 32
"""Bits of the compiled code's `effects` argument."""


@njit(cache=True, nogil=True)
def measure_arm(q, qvel, i, velocity, last_measurement, y, v, effects, constants, per_joint):
    """What the controller measures of arm i at this sample: its joint angles into y (6,), rad, and velocities
    into v (6,), rad/s.

    q, qvel (n, 6): the arms' true joint angles and velocities. y: the angles decoded from the encoder counts
    where `effects` has the quantization, else the true ones. v: where it has the derivative filter, the
    filtered difference of y, whose state (velocity, last_measurement (n, 6)) advances in place; else the
    true velocities. effects, constants, per_joint: as `sample_law`'s. This is the one measurement of every
    controller stepped outside the model (the PID's `sample_law`, computed torque's loop), in the operations
    and order of `encoder_counts` and `decoded_angles`.
    """
    hold, gain, wrist_coupling = constants[0], constants[1], constants[5]
    counts_per_radian = per_joint[0]
    joints = q.shape[1]
    for j in range(joints):
        y[j] = q[i, j]
    if effects & _QUANTIZATION:
        y[5] = np.rint((q[i, 5] + wrist_coupling * q[i, 4]) * counts_per_radian[5]) / counts_per_radian[5]
        for j in range(5):
            y[j] = np.rint(q[i, j] * counts_per_radian[j]) / counts_per_radian[j]
        y[5] -= wrist_coupling * y[4]
    for j in range(joints):
        if effects & _FILTERED:
            velocity[i, j] = velocity[i, j] * hold + gain * (y[j] - last_measurement[i, j])
            last_measurement[i, j] = y[j]
            v[j] = velocity[i, j]
        else:
            v[j] = qvel[i, j]


@njit(cache=True, nogil=True)
def amplify(wanted, i, j, qvel, pending, effects, constants, per_joint):
    """The amplifier of joint j of arm i: (the command clamped to ±voltage_limit, the voltage applied during
    this step), V, for the controller's command `wanted`, V.

    With the delay in `effects`, the voltage applied is the one clamped at the previous sample, held in
    pending (n, 6), which takes this one's; with the current limit, it is then held within the current band
    around the back-EMF of the true velocity qvel[i, j]. The clamped command is what the anti-windup compares
    with `wanted`. This is the one amplifier of every controller stepped outside the model.
    """
    voltage_limit = constants[3]
    voltage = _clamp(wanted, -voltage_limit, voltage_limit)
    applied = voltage
    if effects & _DELAY:
        applied, pending[i, j] = pending[i, j], voltage
    if effects & _CURRENT_LIMIT:
        emf = per_joint[1, j] * qvel[i, j]
        applied = _clamp(applied, emf - per_joint[2, j], emf + per_joint[2, j])
    return voltage, applied


@njit(cache=True, nogil=True)
def sample_law(q, qvel, q_ref, qd_ref, extra, known, kp, ki, kd, integral, velocity, last_measurement, pending,
               observed, observed_pending, out, effects, constants, per_joint, observer):
    """One sample of the servo law for every arm (see `ServoLaw.command`), into `out`; the state arrays
    advance in place.

    q_ref, qd_ref, extra, known: one row for all arms or one per arm; `known` is the compensation c the
    observer leaves to the feedforward (V). `effects`: the bits above. `constants`: the filter's hold and
    gain, the timestep, the voltage and integral limits (inf: none) and the wrist coupling. `per_joint`
    (4, 6): encoder counts per radian, back-EMF V per rad/s, current band V, the observer's D. `observer`
    (6, 3, 6): its A, By, Bu and C per joint (`ObserverFilter.matrices`); `observed` (n, 6, 3) its state and
    `observed_pending` (n, 6) its input held back by the delay. The measurement is `measure_arm`'s, the
    amplifier `amplify`'s.
    """
    timestep, integral_limit = constants[2], constants[4]
    joints = q.shape[1]
    order = observer.shape[1]
    y = np.empty(joints)
    v = np.empty(joints)
    w = np.empty(order)
    for i in range(q.shape[0]):
        r = i if q_ref.shape[0] > 1 else 0
        x = i if extra.shape[0] > 1 else 0
        c = i if known.shape[0] > 1 else 0
        measure_arm(q, qvel, i, velocity, last_measurement, y, v, effects, constants, per_joint)
        for j in range(joints):
            e = q_ref[r, j] - y[j]
            rate_error = qd_ref[r, j] - v[j]
            wanted = kp[i, j] * e + ki[i, j] * integral[i, j] + rate_error * kd[i, j] + extra[x, j]
            if effects & _OBSERVER:
                estimate = per_joint[3, j] * y[j]
                for m in range(order):
                    estimate += observer[j, m, order + 2] * observed[i, j, m]
                wanted -= estimate
            voltage, out[i, j] = amplify(wanted, i, j, qvel, pending, effects, constants, per_joint)
            if effects & _OBSERVER:
                drive = voltage - known[c, j]
                if effects & _DELAY:
                    drive, observed_pending[i, j] = observed_pending[i, j], drive
                for m in range(order):
                    w[m] = observer[j, m, order] * y[j] + observer[j, m, order + 1] * drive
                    for n in range(order):
                        w[m] += observer[j, m, n] * observed[i, j, n]
                for m in range(order):
                    observed[i, j, m] = w[m]
            step = timestep * e
            if effects & _ANTI_WINDUP and e * (wanted - voltage) > 0:
                step = 0.0
            integral[i, j] = _clamp(integral[i, j] + step, -integral_limit, integral_limit)


class ServoLaw:
    """The controller state of n arms and one sample of the servo law.

    `command(k, q, qvel, ...)` is called once per 1 ms sample with the arms'
    joint angles and velocities at sample k, and returns the armature
    voltages to apply during step k.
    """

    def __init__(self, settings: ServoSettings, kp: np.ndarray, ki: np.ndarray, kd: np.ndarray):
        self.settings = s = settings
        self.kp, self.ki, self.kd = kp, ki, kd
        n = kp.shape[0]
        self.integral = np.zeros((n, params.NJOINTS))
        self.velocity = np.zeros((n, params.NJOINTS))
        self.last_measurement = np.zeros((n, params.NJOINTS))
        self.pending = np.zeros((n, params.NJOINTS))
        self.observed = np.zeros((n, params.NJOINTS, ORDER))
        self.observed_pending = np.zeros((n, params.NJOINTS))
        self._voltage = np.empty((n, params.NJOINTS))
        self._no_extra = np.zeros((1, params.NJOINTS))
        tf = s.derivative_filter
        hold, gain = (0.0, 0.0) if tf is None else (tf / (tf + s.timestep), 1.0 / (tf + s.timestep))
        self._effects = (_QUANTIZATION * s.quantization | _FILTERED * (tf is not None) | _ANTI_WINDUP * s.anti_windup
                         | _DELAY * s.delay | _CURRENT_LIMIT * (s.current_limit is not None)
                         | _OBSERVER * (s.observer is not None))
        self._constants = np.array([hold, gain, s.timestep, np.inf if s.voltage_limit is None else s.voltage_limit,
                                    np.inf if s.integral_limit is None else s.integral_limit, WRIST_COUPLING])
        band = _RESISTANCE * (np.inf if s.current_limit is None else s.current_limit)
        observer = s.observer
        feedthrough = np.zeros(params.NJOINTS) if observer is None else observer.feedthrough
        self._per_joint = np.stack([COUNTS_PER_RADIAN, _BACK_EMF, band, feedthrough])
        self._observer = (np.zeros((params.NJOINTS, ORDER, ORDER + 3)) if observer is None
                          else np.ascontiguousarray(observer.matrices))

    STATE_FIELDS = ("integral", "velocity", "last_measurement", "pending", "observed", "observed_pending")
    """The attributes that hold the law's state, (n, 6) each but the observer's `observed` (n, 6, 3), in
    `compiled_arguments`' order."""

    def start(self, q: np.ndarray, qvel: np.ndarray | None = None, rows: np.ndarray | slice = slice(None)) -> None:
        """Arms `rows` start at q (k, 6) moving at qvel (default at rest): the filter starts from this
        reading and speed, the integral is empty and no voltage is pending."""
        self.last_measurement[rows] = self.measure(q)
        self.velocity[rows] = 0.0 if qvel is None else qvel
        self.integral[rows] = 0.0
        self.pending[rows] = 0.0
        self.observed_pending[rows] = 0.0
        observer = self.settings.observer
        self.observed[rows] = 0.0 if observer is None else observer.rest_state(self.last_measurement[rows])

    def select(self, rows: np.ndarray) -> ServoLaw:
        """A law over the arms `rows` only, with copies of their gains and state (see `store`)."""
        part = ServoLaw(self.settings, self.kp[rows], self.ki[rows], self.kd[rows])
        for name in self.STATE_FIELDS:
            setattr(part, name, getattr(self, name)[rows])
        return part

    def store(self, rows: np.ndarray, part: ServoLaw) -> None:
        """Write the state of a law made by `select(rows)` back into these arms."""
        for name in self.STATE_FIELDS:
            getattr(self, name)[rows] = getattr(part, name)

    def measure(self, q: np.ndarray) -> np.ndarray:
        return decoded_angles(encoder_counts(q)) if self.settings.quantization else q

    def command(self, q: np.ndarray, qvel: np.ndarray, q_ref: np.ndarray, qd_ref: np.ndarray,
                extra: np.ndarray | None = None, out: np.ndarray | None = None,
                known: np.ndarray | None = None) -> np.ndarray:
        """Voltages (n, 6) to apply during this step, from the state at its start and the reference.

        q, qvel (n, 6): rad, rad/s; q_ref, qd_ref (6,) or (n, 6). `extra`
        (n, 6) or (1, 6), V, is added to the controller's output before the amplifier
        (the feedforward, an agent's residual action); `known` (n, 6) or (1, 6), V, is the part of it the
        observer leaves alone (`puma_env.episodes.observer`; default none). The voltages are written into
        `out` (n, 6) if given, else into the law's own buffer, valid until the next call; the array written
        is returned.
        """
        n = len(self.kp)
        rows = ((1, params.NJOINTS), (n, params.NJOINTS))
        out = self._voltage if out is None else written_array("out", out, (n, params.NJOINTS))
        kp, ki, kd, *state, no_extra, effects, constants, per_joint, observer = self.compiled_arguments()
        q, qvel = (read_array(name, a, (n, params.NJOINTS)) for name, a in (("q", q), ("qvel", qvel)))
        q_ref, qd_ref = (read_array(name, a, ((params.NJOINTS,), *rows)) for name, a in (("q_ref", q_ref),
                                                                                          ("qd_ref", qd_ref)))
        extra, known = (no_extra if a is None else read_array(name, a, rows) for name, a in (("extra", extra),
                                                                                             ("known", known)))
        sample_law(q, qvel, q_ref.reshape(-1, params.NJOINTS), qd_ref.reshape(-1, params.NJOINTS), extra, known,
                   kp, ki, kd, *state, out, effects, constants, per_joint, observer)
        return out

    def compiled_arguments(self) -> tuple:
        """The law's gains, state (advanced in place by `sample_law`) and settings, in `sample_law`'s order
        around its inputs: kp, ki, kd, the `STATE_FIELDS`, a zero row of `extra`, then effects, constants,
        per_joint and the observer's matrices."""
        return (self.kp, self.ki, self.kd, *(getattr(self, name) for name in self.STATE_FIELDS), self._no_extra,
                self._effects, self._constants, self._per_joint, self._observer)


def _shape_error(name: str, array: np.ndarray, shapes: tuple) -> ValueError:
    allowed = " or ".join(str(shape) for shape in shapes)
    return ValueError(f"{name} must have shape {allowed}, got {array.shape}")


def read_array(name: str, values: object, shapes: tuple) -> np.ndarray:
    """`values` as the C-contiguous float64 array compiled code reads, if its shape is one of `shapes`.

    Compiled loops index without bounds checks, so a wrong shape would read
    past an array instead of failing: checked here, with a ValueError that
    names the array and the shapes allowed. `shapes` is one shape or a tuple of them.
    """
    shapes = (shapes,) if isinstance(shapes[0], int) else shapes
    array = np.asarray(values)
    if array.dtype.kind not in "fiub":
        raise ValueError(f"{name} must hold real numbers, got dtype {array.dtype}")
    if array.shape not in shapes:
        raise _shape_error(name, array, shapes)
    return np.ascontiguousarray(array, dtype=np.float64)


def written_array(name: str, array: object, shape: tuple[int, ...]) -> np.ndarray:
    """`array` itself, which compiled code writes in place, if it is a writeable C-contiguous float64 array
    of `shape`."""
    if not isinstance(array, np.ndarray):
        raise ValueError(f"{name} must be a numpy array (it is written in place), got {type(array).__name__}")
    if array.dtype != np.float64 or not array.flags.c_contiguous or not array.flags.writeable:
        raise ValueError(f"{name} must be a writeable C-contiguous float64 array (it is written in place), got "
                         f"dtype {array.dtype}, C-contiguous {array.flags.c_contiguous}, "
                         f"writeable {array.flags.writeable}")
    if array.shape != shape:
        raise _shape_error(name, array, (shape,))
    return array
