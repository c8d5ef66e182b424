"""A robustness constraint on each joint's loop: maximum sensitivity Ms, as in MIGO, on the coupled arm.

Åström & Hägglund's MIGO design ("Revisiting the Ziegler-Nichols step response
method for PID control", J. Process Control 14, 2004) maximises integral gain
subject to a bound on the maximum sensitivity Ms = max_ω |1/(1 + L(jω))|, the
inverse of the shortest distance from the Nyquist curve to -1. Ms <= 1.4
guarantees a gain margin of at least Ms/(Ms - 1) = 3.5 and a phase margin of
at least 2·asin(1/(2·Ms)) = 41°.

The loops are those of the arm linearized at rest at the nominal pose qn, all
six together: the paper's motors (inductance, back-EMF, gears) driving the
full inertia matrix M(qn), rotors included, with the viscous friction and the
stiffness of gravity K = ∂G/∂q at qn,

    q̇ = ω,   M·ω̇ = N·Km·I - B·N²·ω - K·q,   L·İ = E - R·I - Ke·N·ω,

sampled by a zero-order hold at h, exactly (the matrix exponential), and
closed by the servo law of `puma_env.episodes.servo` without its nonlinear
effects: the integral of past errors, the derivative of the true velocity
(the paper) or the filtered difference of the measured angle, and the
one-sample delay where the episode has it (`closed_loop_matrix`). The arm's
stability is that closed loop's: its spectral radius below 1. Each joint's
loop is the loop at a time, broken at that joint's motor with the other five
closed: its sensitivity S_jj is the diagonal of the input sensitivity
(I + C·P)⁻¹, evaluated in modal form from one eigendecomposition of the
closed loop per gain set (`sensitivity`), and Ms_j = max_ω |S_jj|. A gain
set whose arm is unstable has Ms = inf on every joint.

Why the coupled arm: the simulated arm is coupled, through M's off-diagonal
terms (joints 2 and 3 above all) and gravity. A decoupled model of each
joint on M_jj alone put hardware joints 2 and 3 at Ms 2.00 where their loops,
the others closed, are at 2.13-2.15, and its stability boundary of paper
joint 3 10% below the simulated arm's (docs/explanation/model.md). The coupled
model equals the simulator's own linearization (`puma_env.episodes.linearization`)
to the discretization's round-off.

The plant is the nominal arm's unless a `LoopPlant` says otherwise
(`loop_plant(payload=2.5)`: the arm carrying a tool), so a scenario's loops are
checked on the arm the scenario runs.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import mujoco
import numpy as np
from scipy.linalg import expm

from puma_env.episodes.observer import ORDER, ObserverFilter
from puma_env.model import params
from puma_env.model.mjcf import build_mjcf

FREQUENCIES = 4000
"""Points of the frequency sweep, log-spaced from 0.01 rad/s to the Nyquist frequency π/h."""
COARSE_FREQUENCIES = 512
"""Points of the coarse sweep on which Ms is first located (`peak_sensitivity`)."""
REFINEMENTS = (33, 33)
"""Points of each local sweep about the peak found so far, each spanning two steps of the previous one."""
GRAVITY_STEP = 1e-6
"""Central differences' step of gravity's stiffness ∂G/∂q, rad."""
_JOINTS = params.NJOINTS
_TORQUE_PER_AMP = np.array([m.N * m.Km for m in params.MOTORS])
_EMF_PER_SPEED = params.BACK_EMF
_RESISTANCE = np.array([m.R for m in params.MOTORS])
_INDUCTANCE = np.array([m.L for m in params.MOTORS])


@dataclass(frozen=True)
class LoopPlant:
    """The arm at rest at qn, linearized: its inertia M (6x6, kg·m², rotors included), gravity's stiffness
    K = ∂G/∂q (6x6, N·m/rad) and a factor on the viscous friction B·N² (`ModelOptions.friction_scale`)."""

    inertia: tuple[tuple[float, ...], ...]
    stiffness: tuple[tuple[float, ...], ...]
    friction_scale: float = 1.0

    def continuous(self) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) of ẋ = A·x + B·E, x = (q, q̇, I) (rad, rad/s, A), E the armature voltages, V."""
        m_inv = np.linalg.inv(np.array(self.inertia))
        damping = self.friction_scale * np.diag(params.VISCOUS)
        a = np.zeros((3 * _JOINTS, 3 * _JOINTS))
        q, v, i = (slice(k * _JOINTS, (k + 1) * _JOINTS) for k in range(3))
        a[q, v] = np.eye(_JOINTS)
        a[v, q] = -m_inv @ np.array(self.stiffness)
        a[v, v] = -m_inv @ damping
        a[v, i] = m_inv * _TORQUE_PER_AMP[None, :]
        a[i, v] = -np.diag(_EMF_PER_SPEED / _INDUCTANCE)
        a[i, i] = -np.diag(_RESISTANCE / _INDUCTANCE)
        b = np.zeros((3 * _JOINTS, _JOINTS))
        b[i] = np.diag(1.0 / _INDUCTANCE)
        return a, b


@cache
def loop_plant(payload: float = 0.0, mass_scale: float = 1.0, friction_scale: float = 1.0,
               pose: tuple[float, ...] | None = None) -> LoopPlant:
    """The loops' plant for the arm with `payload` kg at the tool, link masses times `mass_scale` and friction
    times `friction_scale` (the `ModelOptions` of those names), at rest at `pose` (6 joint angles, rad; default
    qn, the loop model's); the defaults are the nominal arm.

    M is MuJoCo's (`mj_fullM`), gravity's torque G(q) its bias force at rest, differentiated centrally."""
    model = mujoco.MjModel.from_xml_string(build_mjcf(friction=False, payload=payload, mass_scale=mass_scale))
    data = mujoco.MjData(model)
    qn = np.array(params.NAMED_POSES["qn"] if pose is None else pose, dtype=float)

    def gravity(q: np.ndarray) -> np.ndarray:
        data.qpos[:], data.qvel[:] = q, 0.0
        mujoco.mj_forward(model, data)
        return data.qfrc_bias.copy()

    stiffness = np.array([(gravity(qn + GRAVITY_STEP * e) - gravity(qn - GRAVITY_STEP * e)) / (2 * GRAVITY_STEP)
                          for e in np.eye(_JOINTS)]).T
    gravity(qn)
    inertia = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, inertia)
    return LoopPlant(tuple(map(tuple, inertia)), tuple(map(tuple, stiffness)), float(friction_scale))


@dataclass(frozen=True, eq=False)
class SampledPlant:
    """An arm over one sampling period with its voltages held: x⁺ = A·x + B·E (deviations from rest at qn).

    Attributes:
        A: (nx, nx); the state's first 6 entries are the joint angles, the next 6 their velocities.
        B: (nx, 6), per volt of each armature voltage.
        timestep: the sampling period h, s.
    """

    A: np.ndarray
    B: np.ndarray
    timestep: float

    def outputs(self) -> tuple[np.ndarray, np.ndarray]:
        """(6, nx) each: the rows of the joint angles and of the joint velocities."""
        eye = np.eye(len(self.A))
        return eye[:_JOINTS], eye[_JOINTS: 2 * _JOINTS]


@cache
def sampled_plant(timestep: float = params.TIMESTEP, plant: LoopPlant | None = None) -> SampledPlant:
    """The loop model's plant (`LoopPlant`, the nominal arm's without one) sampled exactly by a zero-order hold."""
    a, b = (plant or loop_plant()).continuous()
    n, m = b.shape
    augmented = np.zeros((n + m, n + m))
    augmented[:n, :n], augmented[:n, n:] = a, b
    held = expm(augmented * timestep)
    return SampledPlant(held[:n, :n], held[:n, n:], timestep)


def sweep_frequencies(timestep: float = params.TIMESTEP) -> np.ndarray:
    """The sweep's frequencies, rad/s: `FREQUENCIES` points from 0.01 rad/s to π/h."""
    return np.geomspace(1e-2, np.pi / timestep, FREQUENCIES)


def closed_loop_matrix(gains: np.ndarray, plant: SampledPlant, delay: bool,
                       derivative_filter: float | None,
                       observer: ObserverFilter | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The coupled closed loop over one sample for a zero reference: Φ (n, d, d), and the map (n, 6, d) from its
    state to the voltages applied during the sample.

    The state is (x, S, v, y_prev, pending, w): the plant's, the integrals of past errors, and where the law has
    them the filtered velocities, the last measured angles, the voltages held back by the delay and the
    disturbance observer's states. One sample of the law (`puma_env.episodes.servo.sample_law` without its
    nonlinear effects): y = q; v the true velocity, or v⁺ = T_f/(T_f + h)·v + (y - y_prev)/(T_f + h);
    E = -kp·y + ki·S - kd·v⁺ - d̂ with the observer's estimate d̂ = C·w + D·y; S⁺ = S - h·y; E applied during
    this sample, or held one sample in `pending` with the delay; w⁺ = A·w + By·y + Bu·u with u the voltage
    applied (`puma_env.episodes.observer.ObserverFilter`).
    """
    g = np.atleast_2d(gains)
    n, j, h = len(g), _JOINTS, plant.timestep
    nx = len(plant.A)
    angles, velocities = plant.outputs()
    blocks = {"x": nx, "S": j}
    if derivative_filter is not None:
        blocks |= {"v": j, "y": j}
    if delay:
        blocks["p"] = j
    if observer is not None:
        blocks["w"] = ORDER * j
    starts = np.cumsum([0, *blocks.values()])
    at = {name: slice(starts[k], starts[k + 1]) for k, name in enumerate(blocks)}
    d = int(starts[-1])
    y_now = np.zeros((j, d))
    y_now[:, at["x"]] = angles
    s_now = np.zeros((j, d))
    s_now[:, at["S"]] = np.eye(j)
    v_next = np.zeros((j, d))
    if derivative_filter is None:
        v_next[:, at["x"]] = velocities
    else:
        tf = derivative_filter
        v_next[:, at["v"]] = tf / (tf + h) * np.eye(j)
        v_next[:, at["x"]] = angles / (tf + h)
        v_next[:, at["y"]] = -np.eye(j) / (tf + h)
    kp, ki, kd = (g[:, k * j: (k + 1) * j, None] for k in range(3))
    wanted = -kp * y_now[None] + ki * s_now[None] - kd * v_next[None]
    if observer is not None:
        estimate = observer.feedthrough[:, None] * y_now
        w_rows = np.zeros((ORDER * j, d))
        for joint in range(j):
            block = slice(at["w"].start + ORDER * joint, at["w"].start + ORDER * (joint + 1))
            estimate[joint, block] += observer.C[joint]
            w_rows[ORDER * joint: ORDER * (joint + 1), block] = observer.A[joint]
            w_rows[ORDER * joint: ORDER * (joint + 1)] += observer.By[joint][:, None] * y_now[joint]
        wanted = wanted - estimate[None]
    if delay:
        applied = np.zeros((n, j, d))
        applied[:, :, at["p"]] = np.eye(j)
    else:
        applied = wanted
    phi = np.zeros((n, d, d))
    phi[:, at["x"], at["x"]] = plant.A
    phi[:, at["x"]] += plant.B @ applied
    phi[:, at["S"]] = s_now - h * y_now
    if derivative_filter is not None:
        phi[:, at["v"]] = v_next
        phi[:, at["y"]] = y_now
    if delay:
        phi[:, at["p"]] = wanted
    if observer is not None:
        drive = observer.Bu.reshape(-1)[None, :, None] * np.repeat(applied, ORDER, axis=1)
        phi[:, at["w"]] = w_rows[None] + drive
    return phi, applied


def _structure(timestep: float, plant: LoopPlant | SampledPlant | None) -> SampledPlant:
    return plant if isinstance(plant, SampledPlant) else sampled_plant(timestep, plant)


def closed_loop_poles(gains: np.ndarray, timestep: float = params.TIMESTEP, delay: bool = False,
                      derivative_filter: float | None = None,
                      plant: LoopPlant | SampledPlant | None = None,
        observer: ObserverFilter | None = None) -> np.ndarray:
    """Poles (n, d) of the coupled closed loop in the z-plane."""
    phi, _ = closed_loop_matrix(gains, _structure(timestep, plant), delay, derivative_filter, observer)
    return np.linalg.eigvals(phi)


def spectral_radius(gains: np.ndarray, timestep: float = params.TIMESTEP, delay: bool = False,
                    derivative_filter: float | None = None,
                    plant: LoopPlant | SampledPlant | None = None,
        observer: ObserverFilter | None = None) -> np.ndarray:
    """(n,) the coupled closed loop's spectral radius: below 1 where the arm's loops are stable."""
    return np.abs(closed_loop_poles(gains, timestep, delay, derivative_filter, plant, observer)).max(axis=-1)


@dataclass(frozen=True)
class Modes:
    """The coupled closed loop of n gain sets in modal form: its poles λ (n, d), and per joint j the residues
    r (n, 6, d) of its input sensitivity, S_jj(z) = 1 + Σ_i r_ji/(z - λ_i)."""

    poles: np.ndarray
    residues: np.ndarray

    @property
    def radius(self) -> np.ndarray:
        """(n,) the spectral radius."""
        return np.abs(self.poles).max(axis=-1)

    def sensitivity(self, omega: np.ndarray, timestep: float) -> np.ndarray:
        """S_jj (n, 6, F) at z = e^(jωh), ω (F,) rad/s."""
        z = np.exp(1j * np.asarray(omega) * timestep)
        resolvent = 1.0 / (z[None, :, None] - self.poles[:, None, :])
        return 1.0 + np.swapaxes(resolvent @ np.swapaxes(self.residues, -1, -2), -1, -2)

    def peak(self, timestep: float) -> np.ndarray:
        """max_ω |S_jj| (n, 6) over 0.01 rad/s to π/h: on a coarse log sweep together with the closed loop's own
        pole frequencies (where a resonance peaks, however narrow), then on local sweeps about each joint's
        peak (`REFINEMENTS`)."""
        top = np.pi / timestep
        coarse = np.geomspace(1e-2, top, COARSE_FREQUENCIES)
        own = np.clip(np.abs(np.angle(self.poles)) / timestep, 1e-2, top)
        omega = np.concatenate([np.broadcast_to(coarse, (len(own), len(coarse))), own], axis=1)  # (n, K)
        z = np.exp(1j * omega * timestep)
        resolvent = 1.0 / (z[:, :, None] - self.poles[:, None, :])
        magnitude = np.abs(1.0 + resolvent @ np.swapaxes(self.residues, -1, -2))    # (n, K, 6)
        best = np.take_along_axis(omega, magnitude.argmax(axis=1), axis=1)         # (n, 6)
        peak = magnitude.max(axis=1)
        step = np.log(coarse[1] / coarse[0])
        for points in REFINEMENTS:
            local = np.clip(best[..., None] * np.exp(np.linspace(-step, step, points)), 1e-2, top)  # (n, 6, R)
            zl = np.exp(1j * local * timestep)
            resolvent = 1.0 / (zl[..., None] - self.poles[:, None, None, :])              # (n, 6, R, d)
            values = np.abs(1.0 + (resolvent @ self.residues[..., None])[..., 0])
            better = values.max(axis=-1) > peak
            best = np.where(better, np.take_along_axis(local, values.argmax(axis=-1)[..., None], -1)[..., 0], best)
            peak = np.maximum(peak, values.max(axis=-1))
            step *= 2.0 / (points - 1)
        return peak


def modes(gains: np.ndarray, timestep: float = params.TIMESTEP, delay: bool = False,
          derivative_filter: float | None = None, plant: LoopPlant | SampledPlant | None = None,
        observer: ObserverFilter | None = None) -> Modes:
    """The coupled closed loop's `Modes`: one eigendecomposition per gain set.

    A voltage d added at the motors' inputs enters the plant as B·d and the motors receive E + d, so the input
    sensitivity is I + C_u·(zI - Φ)⁻¹·B_d with C_u the map to the voltages applied (`closed_loop_matrix`); with
    Φ = V·Λ·V⁻¹ its diagonal is 1 + Σ_i (C_u·V)_ji·(V⁻¹·B_d)_ij/(z - λ_i).
    """
    sampled = _structure(timestep, plant)
    phi, applied = closed_loop_matrix(gains, sampled, delay, derivative_filter, observer)
    poles, vectors = np.linalg.eig(phi)
    entry = np.zeros((phi.shape[-1], _JOINTS))
    entry[: len(sampled.A)] = sampled.B
    left = np.linalg.solve(vectors, np.broadcast_to(entry, (len(phi), *entry.shape)))   # V⁻¹·B_d (n, d, 6)
    right = applied @ vectors                                                          # C_u·V (n, 6, d)
    return Modes(poles, right * np.swapaxes(left, -1, -2))


def sensitivity(gains: np.ndarray, timestep: float = params.TIMESTEP, delay: bool = False,
                derivative_filter: float | None = None,
                plant: LoopPlant | SampledPlant | None = None,
        observer: ObserverFilter | None = None) -> np.ndarray:
    """S_jj = 1/(1 + L_j) (n, 6, FREQUENCIES) of each joint's loop, the other five closed, on the sweep
    (`sweep_frequencies`); the complementary sensitivity is T = 1 - S."""
    return modes(gains, timestep, delay, derivative_filter, plant, observer).sensitivity(sweep_frequencies(timestep),
                                                                               timestep)


def _margins(gains: np.ndarray, timestep: float, delay: bool, derivative_filter: float | None,
             plant: LoopPlant | SampledPlant | None,
             observer: ObserverFilter | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per joint (n, 6) the peak of |S_jj| over the sweep, and (n,) the closed loop's spectral radius."""
    found = modes(gains, timestep, delay, derivative_filter, plant, observer)
    return found.peak(timestep), found.radius


def max_sensitivity(gains: np.ndarray, timestep: float = params.TIMESTEP, delay: bool = False,
                    derivative_filter: float | None = None,
                    plant: LoopPlant | SampledPlant | None = None,
        observer: ObserverFilter | None = None) -> np.ndarray:
    """Ms (n, 6) of each joint's loop, the others closed; inf on every joint where the arm's loop is unstable."""
    peak, radius = _margins(gains, timestep, delay, derivative_filter, plant, observer)
    return np.where(radius[:, None] < 1.0, peak, np.inf)


def bound_margins(gains: np.ndarray, bound: float, timestep: float = params.TIMESTEP, delay: bool = False,
                  derivative_filter: float | None = None,
                  plant: LoopPlant | SampledPlant | None = None,
        observer: ObserverFilter | None = None) -> np.ndarray:
    """Per joint (n, 6), the signed distance to the bound Ms <= bound: <= 0 where the joint satisfies it.

    For a stable arm 1/bound - 1/|S_jj|max (negative inside the bound: how much
    farther than 1/bound the Nyquist curve passes by -1), for an unstable one
    1/bound + (ρ - 1) > 0 on every joint (the arm's loops are unstable together);
    continuous at the stability limit on the joint whose loop goes unstable (its
    |S| peak grows without end as ρ reaches 1) and growing past it; a constraint
    function for methods that keep every point they evaluate feasible
    (`tuners.least_squares`).
    """
    peak, radius = _margins(gains, timestep, delay, derivative_filter, plant, observer)
    return np.where(radius[:, None] < 1.0, 1.0 / bound - 1.0 / peak, 1.0 / bound + radius[:, None] - 1.0)


def bound_violation(gains: np.ndarray, bound: float, timestep: float = params.TIMESTEP, delay: bool = False,
                    derivative_filter: float | None = None,
                    plant: LoopPlant | SampledPlant | None = None,
        observer: ObserverFilter | None = None) -> np.ndarray:
    """How far each gain set (n,) is from satisfying Ms <= bound on every joint; 0 where it does.

    Per joint, for a stable arm max(0, 1/bound - 1/|S_jj|max) (how much closer
    than 1/bound the Nyquist curve passes by -1), and for an unstable one
    1/bound + (ρ - 1), with ρ the closed loop's spectral radius (`bound_margins`);
    summed over joints. It grows the further a loop is from the bound, also past the
    stability limit (where |S|max falls again), so an unstable gain set always
    looks further from feasible than a stable one, which lets a tuner move an
    infeasible point towards the feasible set
    (`puma_env.reproduction.tuning.ITSEObjective`).
    """
    margins = bound_margins(gains, bound, timestep, delay, derivative_filter, plant, observer)
    return np.maximum(0.0, margins).sum(axis=-1)


def with_loop(context: np.ndarray, gains: np.ndarray, joint: int) -> np.ndarray:
    """Gain sets (k, 18): `context` (18,) with joint `joint`'s (kp, ki, kd) taken from each row of `gains`."""
    out = np.tile(np.asarray(context, dtype=float), (len(gains), 1))
    columns = [joint, _JOINTS + joint, 2 * _JOINTS + joint]
    out[:, columns] = np.asarray(gains)[:, columns]
    return out


@cache
def plant_responses(plant: SampledPlant) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sweep ω (F,) and the plant's responses (F, 6, 6) from the voltages to the joint angles and to the
    joint velocities, C·(zI - A)⁻¹·B at z = e^(jωh). Cached per plant (the sampled plants are cached)."""
    omega = sweep_frequencies(plant.timestep)
    z = np.exp(1j * omega * plant.timestep)
    eye = np.eye(len(plant.A))
    resolvent_b = np.linalg.solve(z[:, None, None] * eye[None] - plant.A[None],
                                  np.broadcast_to(plant.B, (len(z), *plant.B.shape)))
    angles, velocities = plant.outputs()
    return omega, angles @ resolvent_b, velocities @ resolvent_b


def controller_responses(gains: np.ndarray, omega: np.ndarray, timestep: float, delay: bool,
                         derivative_filter: float | None,
                         observer: ObserverFilter | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The servo law's responses (n, F, 6) from the measured angle and from the true velocity to the voltage
    applied, sign included (E = -(Cq·q + Cv·q̇) for a zero reference), at z = e^(jωh): Cq = d·(kp + ki·h·z⁻¹/(1 - z⁻¹)
    + kd·F) and Cv = 0 with the filter F = (1 - z⁻¹)/(T_f + h - T_f·z⁻¹), else Cq = d·(kp + ki·h·z⁻¹/(1 - z⁻¹))
    and Cv = d·kd (the paper: the true velocity); d = z⁻¹ with the delay, else 1. With the observer, whose
    estimate d̂ = Fy·y + Fu·E the law subtracts, Cq becomes (Cq + d·Fy)/(1 + d·Fu) and Cv becomes Cv/(1 + d·Fu)."""
    g = np.atleast_2d(gains)
    kp, ki, kd = (g[:, None, k * _JOINTS: (k + 1) * _JOINTS] for k in range(3))
    zinv = np.exp(-1j * np.asarray(omega) * timestep)[None, :, None]
    lag = zinv if delay else np.ones_like(zinv)
    integral = timestep * zinv / (1.0 - zinv)
    if derivative_filter is None:
        cq, cv = lag * (kp + ki * integral), lag * kd
    else:
        filtered = (1.0 - zinv) / (derivative_filter + timestep - derivative_filter * zinv)
        cq, cv = lag * (kp + ki * integral + kd * filtered), np.zeros_like(lag * kd)
    if observer is None:
        return cq, cv
    from_angle, from_voltage = (r[None] for r in observer.responses(omega))
    closing = 1.0 + lag * from_voltage
    return (cq + lag * from_angle) / closing, cv / closing


def effective_plants(context: np.ndarray, timestep: float = params.TIMESTEP, delay: bool = False,
                     derivative_filter: float | None = None,
                     plant: LoopPlant | SampledPlant | None = None,
        observer: ObserverFilter | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What each joint's controller drives with the other five loops closed at the gains `context` (18,): the
    sweep ω (F,) and the responses (6, F) of joint j's angle and velocity to its own voltage, so that its loop
    at a time is L_j = Cq_j·P̃q_j + Cv_j·P̃v_j for any gains of its own.

    With R = C·P the return ratio at the inputs (row i: joint i's controller on the plant's outputs),
    L_j = R_jj - R_jo·(I + R_oo)⁻¹·R_oj over the other joints o; R_jj and R_jo are joint j's controller times
    the plant's rows j, so P̃_j = P_jj - P_jo·(I + R_oo)⁻¹·R_oj."""
    sampled = _structure(timestep, plant)
    omega, pq, pv = plant_responses(sampled)
    cq, cv = (c[0] for c in controller_responses(context, omega, timestep, delay, derivative_filter, observer))
    ratio = cq[:, :, None] * pq + cv[:, :, None] * pv                                   # (F, 6, 6)
    out_q, out_v = np.empty((_JOINTS, len(omega)), complex), np.empty((_JOINTS, len(omega)), complex)
    for j in range(_JOINTS):
        o = [i for i in range(_JOINTS) if i != j]
        closed = np.linalg.solve(np.eye(_JOINTS - 1) + ratio[:, o][:, :, o], ratio[:, o, j][..., None])[..., 0]
        out_q[j] = pq[:, j, j] - np.sum(pq[:, j, o] * closed, axis=-1)
        out_v[j] = pv[:, j, j] - np.sum(pv[:, j, o] * closed, axis=-1)
    return omega, out_q, out_v


class HeldLoops:
    """Each joint's loop as a function of its own gains, the other joints' held at `context` (18,): for a design
    that takes the loops one at a time (`tuners.migo` on coupled loops). The effective plants
    (`effective_plants`) are computed once, here."""

    def __init__(self, context: np.ndarray, timestep: float = params.TIMESTEP, delay: bool = False,
                 derivative_filter: float | None = None, plant: LoopPlant | SampledPlant | None = None,
                 observer: ObserverFilter | None = None):
        self.context = np.asarray(context, dtype=float)
        self.structure = (timestep, delay, derivative_filter, _structure(timestep, plant), observer)
        self.omega, self.angle, self.velocity = effective_plants(self.context, *self.structure)

    def max_sensitivity(self, gains: np.ndarray, bound: float) -> np.ndarray:
        """(k, 6): column j is joint j's Ms with its gains from each row of `gains` (k, 18), the others at the
        context. Where the sweep's peak is within `bound` the coupled arm's stability is checked (its spectral
        radius), an unstable one inf; where the peak exceeds the bound it is returned as it is, unstable or
        not: above the bound either way."""
        timestep, delay, derivative_filter, sampled, observer = self.structure
        g = np.atleast_2d(gains)
        cq, cv = controller_responses(g, self.omega, timestep, delay, derivative_filter, observer)
        ms = np.abs(1.0 / (1.0 + cq * self.angle.T[None] + cv * self.velocity.T[None])).max(axis=1)
        for j in range(_JOINTS):
            rows = np.flatnonzero(ms[:, j] <= bound)
            if rows.size:
                radius = spectral_radius(with_loop(self.context, g[rows], j), timestep, delay, derivative_filter,
                                         sampled, observer)
                ms[rows[radius >= 1.0], j] = np.inf
        return ms


def scaled_loop(gains: np.ndarray, joint: int, factor: float | np.ndarray) -> np.ndarray:
    """Gain sets (k, 18): `gains` (18,) with joint `joint`'s (kp, ki, kd) times each `factor` (the loop's gain
    times the factor, as a gain margin is defined)."""
    factors = np.atleast_1d(np.asarray(factor, dtype=float))
    out = np.tile(np.asarray(gains, dtype=float), (len(factors), 1))
    for column in (joint, _JOINTS + joint, 2 * _JOINTS + joint):
        out[:, column] *= factors
    return out


def stability_factor(gains: np.ndarray, joint: int, upward: bool, timestep: float = params.TIMESTEP,
                     delay: bool = False, derivative_filter: float | None = None,
                     plant: LoopPlant | SampledPlant | None = None,
                     observer: ObserverFilter | None = None, limit: float = 1e3,
                     resolution: float = 1e-6) -> float | None:
    """The factor on one joint's loop gain (its kp, ki, kd together, the others held) at which the coupled arm
    goes unstable: above 1 with `upward` (the gain margin), else below 1 (the gain reduction margin of a
    conditionally stable loop); None where the arm stays stable up to `limit` (or down to 1/`limit`), and
    1.0 where it is unstable at the gains themselves. Bisection in log factor to a relative `resolution`."""
    sampled = _structure(timestep, plant)

    def stable(factor: float) -> bool:
        return bool(spectral_radius(scaled_loop(gains, joint, factor), timestep, delay, derivative_filter,
                                    sampled, observer)[0] < 1.0)

    if not stable(1.0):
        return 1.0
    inner, outer = 1.0, limit if upward else 1.0 / limit
    if stable(outer):
        return None
    while abs(np.log(outer / inner)) > resolution:
        middle = float(np.sqrt(inner * outer))
        inner, outer = (middle, outer) if stable(middle) else (inner, middle)
    return float(np.sqrt(inner * outer))
