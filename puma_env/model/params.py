"""The published PUMA 560 numbers, once.

Every other module (the MJCF generator, the kinematics, the tests' reference
models) reads its numbers from here. SI units throughout: m, rad, kg, kg·m²,
N·m, V, A, Ω, H, s.

Sources
-------
* Kinematics and link inertias: Armstrong, Khatib & Burdick (1986), as
  consolidated by Corke & Armstrong-Hélouvry, "A search for consensus among
  model parameters reported for the PUMA 560 robot", ICRA 1994; standard
  Denavit-Hartenberg convention. Joint limits: Wang & Chen (1991).
* Motor inertia, viscous and Coulomb friction (motor side): the same sources,
  in the ordering of Corke's Robotics Toolbox (Coulomb pair = [positive,
  negative] direction of motion).
* Motor electrical constants R, L, Ke, Km and gear ratios N: Mazhari & Kumar,
  appendix A (after Tarn et al.).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GRAVITY = 9.81
"""Gravitational acceleration along -z of the base frame, m/s²."""

TIMESTEP = 1e-3
"""Sampling time of the paper and default physics timestep, s."""

TOOL_OFFSET = 0.056
"""Flange (tool point) distance along z6 from the wrist centre, m (paper's l4)."""

NJOINTS = 6


@dataclass(frozen=True)
class DHRow:
    """One row of the standard DH table: T = Rz(theta) Tz(d) Tx(a) Rx(alpha)."""

    d: float
    a: float
    alpha: float
    qmin: float
    qmax: float


DH: tuple[DHRow, ...] = tuple(
    DHRow(d, a, alpha, np.deg2rad(lo), np.deg2rad(hi))
    for d, a, alpha, lo, hi in (
        (0.67183, 0.0, np.pi / 2, -160.0, 160.0),
        (0.0, 0.4318, 0.0, -45.0, 225.0),
        (0.15005, 0.0203, -np.pi / 2, -225.0, 45.0),
        (0.4318, 0.0, np.pi / 2, -110.0, 170.0),
        (0.0, 0.0, -np.pi / 2, -100.0, 100.0),
        (0.0, 0.0, 0.0, -266.0, 266.0),
    )
)

D = np.array([row.d for row in DH])
A = np.array([row.a for row in DH])
ALPHA = np.array([row.alpha for row in DH])
QMIN = np.array([row.qmin for row in DH])
QMAX = np.array([row.qmax for row in DH])


@dataclass(frozen=True)
class LinkInertia:
    """Mass, centre of mass in DH frame i, and principal moments about the
    centre of mass along the axes of DH frame i (products of inertia are zero)."""

    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float]


LINKS: tuple[LinkInertia, ...] = (
    LinkInertia(0.0, (0.0, 0.0, 0.0), (0.0, 0.35, 0.0)),
    LinkInertia(17.4, (-0.3638, 0.006, 0.2275), (0.13, 0.524, 0.539)),
    LinkInertia(4.8, (-0.0203, -0.0141, 0.070), (0.066, 0.086, 0.0125)),
    LinkInertia(0.82, (0.0, 0.019, 0.0), (1.8e-3, 1.3e-3, 1.8e-3)),
    LinkInertia(0.34, (0.0, 0.0, 0.0), (0.3e-3, 0.4e-3, 0.3e-3)),
    LinkInertia(0.09, (0.0, 0.0, 0.032), (0.15e-3, 0.15e-3, 0.04e-3)),
)


@dataclass(frozen=True)
class Motor:
    """A joint's DC servo motor and gearbox, all quantities at the motor side.

    The paper's eqs. (2)-(5): E_a = Ke·N·Ω + L·dI/dt + R·I and τ = Km·I at the
    motor shaft, where Ω is the joint velocity, so N·Km·I acts on the joint.
    """

    R: float
    """Armature resistance, Ω."""
    L: float
    """Armature inductance, H."""
    Ke: float
    """Back-EMF constant, V·s/rad."""
    Km: float
    """Torque constant, N·m/A."""
    N: float
    """Gear ratio, motor turns per joint turn."""
    Jm: float
    """Rotor inertia, kg·m²."""
    B: float
    """Viscous friction, N·m·s/rad."""
    Tc_pos: float
    """Coulomb friction for positive velocity (a resisting torque magnitude), N·m."""
    Tc_neg: float
    """Coulomb friction for negative velocity (signed as published, <= 0), N·m."""


MOTORS: tuple[Motor, ...] = tuple(
    Motor(R, L, Ke, Km, N, Jm, B, tcp, tcn)
    for R, L, Ke, Km, N, Jm, B, tcp, tcn in (
        (1.6, 0.0048, 0.19, 0.2611, 62.55, 200e-6, 1.48e-3, 0.395, -0.435),
        (1.6, 0.0048, 0.19, 0.2611, 107.81, 200e-6, 0.817e-3, 0.126, -0.071),
        (1.6, 0.0048, 0.19, 0.2611, 53.15, 200e-6, 1.38e-3, 0.132, -0.105),
        (3.9, 0.0039, 0.12, 0.0988, 76.04, 33e-6, 71.2e-6, 11.2e-3, -16.9e-3),
        (3.9, 0.0039, 0.12, 0.0988, 71.92, 33e-6, 82.6e-6, 9.26e-3, -14.5e-3),
        (3.9, 0.0039, 0.12, 0.0988, 76.65, 33e-6, 36.7e-6, 3.96e-3, -10.5e-3),
    )
)

GEAR = np.array([m.N for m in MOTORS])
BACK_EMF = np.array([m.Ke * m.N for m in MOTORS])
"""Back EMF per joint speed, Ke·N, V·s/rad: at a voltage limit V a joint cannot outrun V / (Ke·N)."""
ROTOR_INERTIA = np.array([m.Jm * m.N**2 for m in MOTORS])
"""Rotor inertia reflected to the joint, Jm·N², kg·m²."""
VISCOUS = np.array([m.B * m.N**2 for m in MOTORS])
"""Viscous friction reflected to the joint, B·N², N·m·s/rad."""
COULOMB_POS = np.array([m.Tc_pos * m.N for m in MOTORS])
"""Joint torque that resists positive motion, Tc+·N, N·m."""
COULOMB_NEG = np.array([m.Tc_neg * m.N for m in MOTORS])
"""Joint torque that resists negative motion, Tc-·N (negative), N·m."""

NAMED_POSES = {
    "qz": np.zeros(NJOINTS),
    "qr": np.array([0.0, np.pi / 2, -np.pi / 2, 0.0, 0.0, 0.0]),
    "qn": np.array([0.0, np.pi / 4, -np.pi, 0.0, np.pi / 4, 0.0]),
}
"""Named joint vectors: zero ('L' shape), ready (vertical) and nominal."""
