"""A robustness constraint on each joint's loop: maximum sensitivity Ms, as in MIGO.

Åström & Hägglund's MIGO design ("Revisiting the Ziegler-Nichols step response
method for PID control", J. Process Control 14, 2004) maximises integral gain
subject to a bound on the maximum sensitivity Ms = max_ω |1/(1 + L(jω))|, the
inverse of the shortest distance from the Nyquist curve to -1. Ms <= 1.4
guarantees a gain margin of at least Ms/(Ms - 1) = 3.5 and a phase margin of
at least 2·asin(1/(2·Ms)) = 41°.

Each joint's loop is taken, as the untuned gains are, decoupled and linear
about the nominal pose qn: the paper's motor with inductance driving the
joint's inertia J = M_jj(qn) and viscous friction,

    q/E = N·Km / (s·((L·s + R)·(J·s + B·N²) + N²·Km·Ke)),

sampled by a zero-order hold at h (`scipy.signal.cont2discrete`), with the
servo's structure of `puma_env.episodes.servo`: the controller's one-sample
delay z⁻¹, the integral of past errors h·z⁻¹/(1 - z⁻¹), and the derivative
either of the true velocity (the paper) or of the measured angle through the
filter (1 - z⁻¹)/(T_f + h - T_f·z⁻¹). The closed loop's characteristic
polynomial is affine in the gains, A0 + kp·A1 + ki·A2 + kd·A3, so the poles
and Ms of n gain sets cost one batched eigenvalue problem and one
frequency sweep. A gain set whose loop is unstable on some joint has Ms = inf.

The plant is the nominal arm's unless a `LoopPlant` says otherwise
(`loop_plant(payload=2.5)`: the inertia at qn of the arm carrying a tool),
so a scenario's loops are checked on the arm the scenario runs.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
from numpy.polynomial import polynomial as P
from scipy.signal import cont2discrete

from puma_env.episodes.gains import joint_inertia
from puma_env.model import params

FREQUENCIES = 4000
"""Points of the frequency sweep, log-spaced from 0.01 rad/s to the Nyquist frequency π/h."""


@dataclass(frozen=True)
class LoopPlant:
    """What the joint loops drive: each joint's inertia J at qn, kg·m², and a factor on its viscous friction."""

    inertia: tuple[float, ...]
    friction_scale: float = 1.0


@cache
def loop_plant(payload: float = 0.0, mass_scale: float = 1.0, friction_scale: float = 1.0) -> LoopPlant:
    """The loops' plant for the arm with `payload` kg at the tool, link masses times `mass_scale` and friction
    times `friction_scale` (the `ModelOptions` of those names); the defaults are the nominal arm."""
    return LoopPlant(tuple(float(j) for j in joint_inertia(payload, mass_scale)), float(friction_scale))


def sweep_frequencies(timestep: float = params.TIMESTEP) -> np.ndarray:
    """The sweep's frequencies, rad/s: `FREQUENCIES` points from 0.01 rad/s to π/h."""
    return np.geomspace(1e-2, np.pi / timestep, FREQUENCIES)


def _zoh(num: np.ndarray, den: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH discretization; coefficients in ascending powers of z, trailing zeros dropped."""
    numd, dend, _ = cont2discrete((num, den), h, method="zoh")
    numd = np.trim_zeros(np.atleast_1d(np.squeeze(numd)), "f")
    return numd[::-1], np.asarray(dend)[::-1]


@cache
def plant_polynomials(timestep: float, plant: LoopPlant | None = None) -> tuple[tuple[np.ndarray, ...], ...]:
    """Per joint, the ZOH plant from voltage to angle and to velocity, (num_q, den_q, num_v, den_v), ascending
    powers of z (the nominal arm's without `plant`)."""
    plant = plant or loop_plant()
    rows = []
    for j, m in enumerate(params.MOTORS):
        electrical = np.array([m.L, m.R])
        mechanical = np.array([plant.inertia[j], plant.friction_scale * m.B * m.N**2])
        velocity_den = np.polymul(electrical, mechanical) + np.array([0.0, 0.0, m.N**2 * m.Km * m.Ke])
        num_p, den_p = _zoh([m.N * m.Km], np.polymul(velocity_den, [1.0, 0.0]), timestep)
        num_v, den_v = _zoh([m.N * m.Km], velocity_den, timestep)
        rows.append((num_p, den_p, num_v, den_v))
    return tuple(rows)


@cache
def loop_polynomials(timestep: float, delay: bool, derivative_filter: float | None,
                     plant: LoopPlant | None = None) -> np.ndarray:
    """(6, 4, d) coefficients (ascending powers of z) of A0, A1, A2, A3 per joint (see module docs)."""
    rows = []
    for num_p, den_p, num_v, den_v in plant_polynomials(timestep, plant):
        lag = np.array([0.0, 1.0]) if delay else np.array([1.0])
        z_minus_1 = np.array([-1.0, 1.0])
        if derivative_filter is None:
            base = P.polymul(P.polymul(lag, z_minus_1), P.polymul(den_p, den_v))
            a1 = P.polymul(z_minus_1, P.polymul(num_p, den_v))
            a2 = timestep * P.polymul(num_p, den_v)
            a3 = P.polymul(z_minus_1, P.polymul(num_v, den_p))
        else:
            tf = derivative_filter
            filt = np.array([-tf, tf + timestep])
            base = P.polymul(P.polymul(lag, den_p), P.polymul(z_minus_1, filt))
            a1 = P.polymul(num_p, P.polymul(z_minus_1, filt))
            a2 = timestep * P.polymul(num_p, filt)
            a3 = P.polymul(num_p, P.polymul(z_minus_1, z_minus_1))
        size = len(base)
        rows.append([np.pad(a, (0, size - len(a))) for a in (base, a1, a2, a3)])
    return np.array(rows)


def closed_loop_poles(gains: np.ndarray, timestep: float = params.TIMESTEP, delay: bool = False,
                      derivative_filter: float | None = None, plant: LoopPlant | None = None) -> np.ndarray:
    """Poles (n, 6, d - 1) of each joint's linear closed loop in the z-plane."""
    g = np.atleast_2d(gains)
    poly = _characteristic(g, loop_polynomials(timestep, delay, derivative_filter, plant))
    monic = poly[..., :-1] / poly[..., -1:]
    d = monic.shape[-1]
    companion = np.zeros((*monic.shape[:-1], d, d))
    companion[..., 1:, :-1] = np.eye(d - 1)
    companion[..., :, -1] = -monic
    return np.linalg.eigvals(companion)


def _characteristic(g: np.ndarray, polys: np.ndarray) -> np.ndarray:
    kp, ki, kd = g[:, :6], g[:, 6:12], g[:, 12:]
    return (polys[None, :, 0] + kp[..., None] * polys[None, :, 1] + ki[..., None] * polys[None, :, 2]
            + kd[..., None] * polys[None, :, 3])


@cache
def _frequency_responses(timestep: float, delay: bool, derivative_filter: float | None,
                         plant: LoopPlant | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A0..A3 of each joint on the sweep's points e^(jωh), computed once per loop structure (tuners call
    `bound_margins` for single points many times): real and imaginary parts of A0 (6, F) and of A1..A3
    (6, 3, F), and |A0|² (6, F), so that a batch's |A0 + kp·A1 + ki·A2 + kd·A3| is two real contractions."""
    polys = loop_polynomials(timestep, delay, derivative_filter, plant)
    z = np.exp(1j * sweep_frequencies(timestep) * timestep)
    powers = z[None, :] ** np.arange(polys.shape[-1])[:, None]
    response = polys @ powers
    parts = (np.ascontiguousarray(response.real), np.ascontiguousarray(response.imag), np.abs(response[:, 0]) ** 2)
    for part in parts:
        part.flags.writeable = False
    return parts


def sensitivity(gains: np.ndarray, timestep: float = params.TIMESTEP, delay: bool = False,
                derivative_filter: float | None = None, plant: LoopPlant | None = None) -> np.ndarray:
    """S(e^(jωh)) = 1/(1 + L) (n, 6, FREQUENCIES) of each joint's loop on the sweep (`sweep_frequencies`);
    the complementary sensitivity is T = 1 - S."""
    g = np.atleast_2d(gains)
    real, imag, _ = _frequency_responses(timestep, delay, derivative_filter, plant)
    k = np.stack([g[:, :6], g[:, 6:12], g[:, 12:]], axis=-1)
    a0 = real[:, 0] + 1j * imag[:, 0]
    char = a0[None] + np.einsum("njk,jkf->njf", k, real[:, 1:] + 1j * imag[:, 1:])
    return a0[None] / char


def _margins(gains: np.ndarray, timestep: float, delay: bool, derivative_filter: float | None,
             plant: LoopPlant | None) -> tuple[np.ndarray, np.ndarray]:
    """Per joint (n, 6): the peak of |S| over the sweep, and the closed loop's spectral radius."""
    g = np.atleast_2d(gains)
    real, imag, a0_squared = _frequency_responses(timestep, delay, derivative_filter, plant)
    k = np.stack([g[:, :6], g[:, 6:12], g[:, 12:]], axis=-1)
    char_real = real[None, :, 0] + np.einsum("njk,jkf->njf", k, real[:, 1:])
    char_imag = imag[None, :, 0] + np.einsum("njk,jkf->njf", k, imag[:, 1:])
    peak = np.sqrt(np.max(a0_squared[None] / (char_real**2 + char_imag**2), axis=-1))
    radius = np.abs(closed_loop_poles(g, timestep, delay, derivative_filter, plant)).max(axis=-1)
    return peak, radius


def max_sensitivity(gains: np.ndarray, timestep: float = params.TIMESTEP, delay: bool = False,
                    derivative_filter: float | None = None, plant: LoopPlant | None = None) -> np.ndarray:
    """Ms (n, 6) of each joint's loop; inf where the closed loop is unstable."""
    peak, radius = _margins(gains, timestep, delay, derivative_filter, plant)
    return np.where(radius < 1.0, peak, np.inf)


def bound_margins(gains: np.ndarray, bound: float, timestep: float = params.TIMESTEP, delay: bool = False,
                  derivative_filter: float | None = None, plant: LoopPlant | None = None) -> np.ndarray:
    """Per joint (n, 6), the signed distance to the bound Ms <= bound: <= 0 where the joint satisfies it.

    For a stable loop 1/bound - 1/|S|max (negative inside the bound: how much
    farther than 1/bound the Nyquist curve passes by -1), for an unstable one
    1/bound + (ρ - 1) > 0; a constraint function for methods that keep every
    point they evaluate feasible (`tuners.least_squares`).
    """
    peak, radius = _margins(gains, timestep, delay, derivative_filter, plant)
    return np.where(radius < 1.0, 1.0 / bound - 1.0 / peak, 1.0 / bound + radius - 1.0)


def bound_violation(gains: np.ndarray, bound: float, timestep: float = params.TIMESTEP, delay: bool = False,
                    derivative_filter: float | None = None, plant: LoopPlant | None = None) -> np.ndarray:
    """How far each gain set (n,) is from satisfying Ms <= bound on every joint; 0 where it does.

    Per joint, for a stable loop max(0, 1/bound - 1/|S|max) (how much closer
    than 1/bound the Nyquist curve passes by -1), and for an unstable one
    1/bound + (ρ - 1), with ρ the closed loop's spectral radius; summed over
    joints. It is continuous in the gains (at the stability limit the curve
    passes through -1 as ρ reaches 1) and grows the further a loop is from
    the bound, also past its stability limit (where |S|max falls again), which
    lets a tuner move an infeasible point towards the feasible set
    (`puma_env.reproduction.tuning.ITSEObjective`).
    """
    return np.maximum(0.0, bound_margins(gains, bound, timestep, delay, derivative_filter, plant)).sum(axis=-1)
