"""A disturbance observer (DOB) beside the PID, and the oracle that cancels the true disturbance.

The observer (Ohnishi's; Umeno & Hori 1991; the review of Sariyildiz, Oboe &
Ohnishi 2020) runs per joint on what the servo has: the measured angle y and
the voltage u it applied. Each joint's nominal plant, from armature voltage to
joint angle, is the paper's motor driving the joint's own inertia at qn,

    Pn(s) = N·Km / (s·((J·s + B·N²)·(L·s + R) + N·Km·Ke·N)),

with J the nominal arm's M_jj(qn) (the rotor's Jm·N² included) and B·N² the
viscous friction. Whatever moves the joint otherwise (gravity, the other
joints, Coulomb friction, a payload, D(t)) is, in volts at the armature,
d = Pn⁻¹·y - u. The observer estimates it through a low-pass Q of order 3,
Q(s) = ωQ³/(s + ωQ)³, the least order that makes Q·Pn⁻¹ proper,

    d̂ = Q·Pn⁻¹·y - Q·(u - c),

and the law subtracts d̂ from its command. Below ωQ the joint then behaves as
its nominal plant; above it the observer lets go. c is what the episode's
feedforward already compensates beyond the nominal plant (the feedforward
minus Pn⁻¹ of the reference, `known_compensation`), so the observer does not
cancel it a second time; without feedforward c = 0 and this is the textbook
observer.

In the loop, y is the encoder's reading at the sample and u the voltage
applied over the sample (the one computed a sample earlier where the servo
has the delay), so the observer is a discrete filter: the continuous filter
above sampled by a zero-order hold at h (`ObserverFilter`), one state of
three per joint. Its u path has no direct term (Q is strictly proper), so the
estimate at sample k needs only y_k and past voltages. The loop model
(`puma_env.episodes.robustness`) closes the same filter.

The oracle knows D(t): it adds the voltage that cancels the disturbance's
torque through the motor's inverse, -(R·I + L·İ) with I = τ_D/(N·Km), as the
feedforward does for the path. No estimator can do better than cancel the
true disturbance, so the oracle bounds what the observer can reach.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from puma_env.episodes.gains import nominal_inertia
from puma_env.model import params

OBSERVERS = ("dob", "oracle")
"""The episode option `observer`'s kinds besides None: "dob" (or "dob:WQ", ωQ in rad/s) and "oracle"."""
ORDER = 3
"""The order of Q: the relative degree of the nominal plant, so that Q·Pn⁻¹ is proper."""
DESIGN_BANDWIDTHS = {"paper": (120.0, 120.0, 120.0, 120.0, 120.0, 120.0),
                     "hardware": (120.0, 120.0, 120.0, 120.0, 120.0, 120.0)}
"""ωQ per joint, rad/s, of "dob" under each preset (`scripts/design_observer.py` derives them)."""

_TORQUE_PER_AMP = np.array([m.N * m.Km for m in params.MOTORS])
_RESISTANCE = np.array([m.R for m in params.MOTORS])
_INDUCTANCE = np.array([m.L for m in params.MOTORS])


@dataclass(frozen=True)
class ObserverSpec:
    """The parsed option: `kind` "dob" or "oracle", and for "dob" ωQ per joint (6,), rad/s."""

    kind: str
    bandwidth: tuple[float, ...] | None = None


def parse_observer(observer: str | None, preset: str) -> ObserverSpec | None:
    """The option `observer` read: None, "oracle", "dob" (the preset's `DESIGN_BANDWIDTHS`) or "dob:WQ" (ωQ rad/s
    on every joint, >= 0) or "dob:W1,...,W6" (one per joint).

    Raises:
        ValueError: anything else, naming the value and what is allowed.
    """
    if observer is None:
        return None
    allowed = "None, 'dob', 'dob:WQ' (rad/s, one or six comma-separated, >= 0) or 'oracle'"
    if not isinstance(observer, str):
        raise ValueError(f"observer must be {allowed}, got {observer!r}")
    if observer == "oracle":
        return ObserverSpec("oracle")
    if observer == "dob":
        return ObserverSpec("dob", DESIGN_BANDWIDTHS[preset])
    match = re.fullmatch(r"dob:(.+)", observer)
    if match is None:
        raise ValueError(f"observer must be {allowed}, got {observer!r}")
    try:
        values = [float(v) for v in match.group(1).split(",")]
    except ValueError:
        raise ValueError(f"observer must be {allowed}, got {observer!r}") from None
    if len(values) not in (1, params.NJOINTS) or not all(np.isfinite(v) and v >= 0 for v in values):
        raise ValueError(f"observer must be {allowed}, got {observer!r}")
    return ObserverSpec("dob", tuple(np.broadcast_to(values, (params.NJOINTS,)).tolist()))


@dataclass(frozen=True, eq=False)
class ObserverFilter:
    """The observer of every joint sampled at h: per joint j, the state w (3,) and

        d̂_k = C_j·w_k + D_j·y_k,   w_{k+1} = A_j·w_k + By_j·y_k + Bu_j·(u_k - c_k),

    with y the measured angle (rad), u the voltage applied over sample k and c the compensation the
    feedforward already gives (V); d̂ in V.

    Attributes:
        matrices: (6, 3, 6) per joint: A (3, 3), then the columns By, Bu and C (the row C as a column).
        feedthrough: D (6,), V/rad.
        bandwidth: ωQ (6,), rad/s.
        timestep: h, s.
    """

    matrices: np.ndarray
    feedthrough: np.ndarray
    bandwidth: np.ndarray
    timestep: float

    @property
    def A(self) -> np.ndarray:
        return self.matrices[:, :, :ORDER]

    @property
    def By(self) -> np.ndarray:
        return self.matrices[:, :, ORDER]

    @property
    def Bu(self) -> np.ndarray:
        return self.matrices[:, :, ORDER + 1]

    @property
    def C(self) -> np.ndarray:
        return self.matrices[:, :, ORDER + 2]

    def rest_state(self, y: np.ndarray) -> np.ndarray:
        """States (n, 6, 3) of observers that have read the angles y (n, 6) for ever with no voltage: their
        estimate is zero (Q·Pn⁻¹ has no gain at zero frequency), so the episode starts without a jump."""
        steady = np.zeros((params.NJOINTS, ORDER))                                     # per radian
        on = self.bandwidth > 0                                                          # ωQ = 0: no filter
        steady[on] = np.linalg.solve(np.eye(ORDER)[None] - self.A[on], self.By[on][..., None])[..., 0]
        return np.asarray(y)[..., None] * steady

    def responses(self, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The filter's responses (F, 6) at z = e^(jωh): from the angle, Fy = C·(zI - A)⁻¹·By + D, and from the
        voltage, Fu = C·(zI - A)⁻¹·Bu (-Q sampled), so that d̂ = Fy·y + Fu·u."""
        z = np.exp(1j * np.asarray(omega) * self.timestep)
        shifted = z[:, None, None, None] * np.eye(ORDER) - self.A[None]                  # (F, 6, 3, 3)
        inputs = np.stack([self.By, self.Bu], axis=-1)                                  # (6, 3, 2)
        through = np.linalg.solve(shifted, np.broadcast_to(inputs, (len(z), *inputs.shape)))  # (F, 6, 3, 2)
        gains = np.einsum("jm,fjmk->fjk", self.C, through)
        return gains[..., 0] + self.feedthrough, gains[..., 1]


def continuous_observer(bandwidth: np.ndarray, inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                                               np.ndarray]:
    """Per joint, the continuous filter [Q·Pn⁻¹, -Q] from (y, u) to d̂ in observable canonical form: A (6, 3, 3),
    B (6, 3, 2), C (3,) and D (6, 2). The denominator is (s + ωQ)³; Q·Pn⁻¹'s numerator is
    ωQ³/(N·Km)·s·((J·s + B·N²)(L·s + R) + N·Km·Ke·N)."""
    w = np.asarray(bandwidth, dtype=float)
    joints = len(w)
    den = np.stack([3 * w, 3 * w**2, w**3], axis=-1)                      # s³ + a2·s² + a1·s + a0: (a2, a1, a0)
    j, b = inertia, params.VISCOUS
    plant_inverse = np.stack([j * _INDUCTANCE, j * _RESISTANCE + b * _INDUCTANCE,
                              b * _RESISTANCE + _TORQUE_PER_AMP * params.BACK_EMF, np.zeros(joints)], axis=-1)
    numerator_y = (w**3 / _TORQUE_PER_AMP)[:, None] * plant_inverse     # (6, 4): s³, s², s, 1
    numerator_u = np.zeros((joints, 4))
    numerator_u[:, 3] = -(w**3)
    a = np.zeros((joints, ORDER, ORDER))
    a[:, 1, 0] = a[:, 2, 1] = 1.0
    a[:, :, 2] = -den[:, ::-1]                                          # last column: -a0, -a1, -a2
    b_matrix, d_matrix = np.zeros((joints, ORDER, 2)), np.zeros((joints, 2))
    for k, numerator in enumerate((numerator_y, numerator_u)):
        direct = numerator[:, 0]
        remainder = numerator[:, 1:] - direct[:, None] * den            # s², s, 1 after the direct term
        b_matrix[:, :, k] = remainder[:, ::-1]                          # rows: 1, s, s² (observable form)
        d_matrix[:, k] = direct
    return a, b_matrix, np.array([0.0, 0.0, 1.0]), d_matrix


def observer_filter(bandwidth: np.ndarray, timestep: float = params.TIMESTEP) -> ObserverFilter:
    """The observer with ωQ `bandwidth` (6,), rad/s, on the nominal arm, sampled exactly by a zero-order hold at
    `timestep` s (y and u held over each sample)."""
    from scipy.linalg import expm  # here, not at import: scipy.linalg costs `import puma_env` 0.3 s

    bandwidth = np.asarray(bandwidth, dtype=float)
    a, b, c, d = continuous_observer(bandwidth, nominal_inertia())
    matrices = np.zeros((params.NJOINTS, ORDER, ORDER + 3))
    for joint in range(params.NJOINTS):
        augmented = np.zeros((ORDER + 2, ORDER + 2))
        augmented[:ORDER, :ORDER], augmented[:ORDER, ORDER:] = a[joint], b[joint]
        held = expm(augmented * timestep)
        matrices[joint, :, :ORDER + 2] = held[:ORDER]
        matrices[joint, :, ORDER + 2] = c
    return ObserverFilter(matrices, d[:, 0].copy(), bandwidth, float(timestep))


def nominal_voltage(q_ddot: np.ndarray, qd: np.ndarray, timestep: float) -> np.ndarray:
    """Pn⁻¹ of a motion: the voltages (n, 6), V, the nominal joint plants need for joint velocities q̇ and
    accelerations q̈ (n, 6) sampled `timestep` apart (the feedforward's motor inversion on J·q̈ + B·N²·q̇)."""
    from puma_env.episodes.feedforward import armature_voltage

    return armature_voltage(nominal_inertia() * q_ddot + params.VISCOUS * qd, qd, timestep)


def oracle_voltage(joint_torque: np.ndarray, voltage: np.ndarray, timestep: float) -> np.ndarray:
    """The voltages (n, 6), V, that cancel the disturbance per sample: the joint torques (n, 6), N·m, through the
    motor's inverse at rest (the feedforward's `armature_voltage` without back-EMF: R·I + L·İ, I = τ/(N·Km)),
    negated, and a disturbance that enters at the armature as a voltage (n, 6), V, by its opposite."""
    from puma_env.episodes.feedforward import armature_voltage

    torque = np.asarray(joint_torque)
    return -armature_voltage(torque, np.zeros_like(torque), timestep) - np.asarray(voltage)
