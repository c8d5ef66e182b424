"""Computed-torque control: the nominal model's inverse dynamics at the measured state, every sample.

With y and v the measured joint angles and velocities (the true state on the paper preset; the decoded
encoder counts and the filtered difference of the hardware preset's servo, `puma_env.episodes.servo`),
e = q_ref - y and ė = q̇_ref - v, the law asks each joint for the acceleration

    a = q̈_ref + Kp·e + Kd·ė,     Kp = ωn²,  Kd = 2·ζ·ωn   (gains: `puma_env.episodes.controllers`),

and for the joint torques that the nominal model says produce it at the measured state,

    τ = M(y)·a + c(y, v) + g(y) + B·N²·v + N·Tc(q̇_ref),

M with the rotors' inertia Jm·N², the torque model of the feedforward (`puma_env.episodes.feedforward`)
at the measured state instead of the reference, except the Coulomb friction's sign: that of the reference
velocity, as the feedforward takes it. At the measured velocity it would flip back and forth around every
reversal of a joint, where the plant's friction sticks (and, on the hardware preset, the filtered velocity
of the quantized angle is noise around zero), and the law has no integrator to absorb a wrong 2·N·b:
on the circle from the path's start the largest joint error is 4.8 mrad that way, 0.16 mrad this way.

The paper's motor inverted, as for the feedforward, turns the torques into armature voltage:
I = τ/(N·Km), E = Ke·N·v + R·I + L·dI/dt, with dI/dt the backward difference of the commanded current (a
sample law knows no later sample; 0 at the first sample; no L term when the model has no inductance). On
an exact model with an ideal motor, every joint's error then obeys ë + 2·ζ·ωn·ė + ωn²·e = 0, decoupled
from the others.

The model is the nominal one (no payload, mass or friction scale), as the feedforward's. The law measures
the arm with the servo PID's own measurement (`puma_env.episodes.servo.measure_arm`: the decoded encoder
counts and the filtered difference, where the episode has them) and its voltage goes through the servo
PID's own amplifier (`puma_env.episodes.servo.amplify`: the ±`voltage_limit` clamp, the one-sample delay and
the current band around the back-EMF, where the episode has them). The law has no integrator, so no
anti-windup.

How: one compiled loop per group of arms (`numba`). Per arm and sample, on a nominal model's own `MjData`:
its link torques (`puma_env.episodes.native.link_torques`: `mj_kinematics`, `mj_comPos`, `mj_comVel`, then
`mj_rne` with the acceleration a, the links' M·a + c + g); the joints' armature·a and damping·v and the
Coulomb friction are added in closed form. Then the plant's step as in the servo runner
(`puma_env.episodes.native.step_arm`). The runner is the servo runner
(`puma_env.episodes.hardware.ServoEpisode`) with this group in place of the PID's, on both presets (on the
paper preset with no servo effect on).
"""

from __future__ import annotations

import mujoco
import numpy as np
from numba import njit

from puma_env.episodes.controllers import check_gains
from puma_env.episodes.feedforward import MOTOR_INVERSION, has_coulomb, nominal_model, reference_acceleration
from puma_env.episodes.hardware import ServoEpisode
from puma_env.episodes.native import Stepping, address, link_torques, step_arm
from puma_env.episodes.servo import ServoLaw, amplify, measure_arm, read_array, written_array
from puma_env.episodes.setup import CONTROL_SPEC, STATE_SPEC
from puma_env.episodes.trajectories import JointReference
from puma_env.model import params

CONTROLLER = "computed_torque"


def stiffness_damping(gains: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Kp = ωn² (1/s²) and Kd = 2·ζ·ωn (1/s), each (n, 6), of gain sets [wn1..wn6, zeta1..zeta6] (n, 12)."""
    wn, zeta = gains[:, : params.NJOINTS], gains[:, params.NJOINTS:]
    return wn**2, 2.0 * zeta * wn


@njit(nogil=True)  # not cached: native's MuJoCo calls are addresses of this process
def _steps(model, data, nominal, nominal_data, position, rate, acceleration, torque, armature, damping, states,
           controls, kept, keep, first, last, qpos, qvel, q_ref, qd_ref, qdd_ref, joint_torque, disturbance_voltage,
           at_armature, warmstart, kp, kd, velocity, last_measurement, pending, current, effects, constants,
           per_joint, inversion, stepping):
    """Samples first..last-1 of every arm in `states` (k, nstate) under computed torque, advanced in place; with
    `keep`, the state after each step into kept (k, last - first, nstate).

    position, rate, acceleration: the nominal `MjData`'s qpos, qvel, qacc; torque (6,): its link torques.
    velocity, last_measurement, pending: the servo's filter and delay state (`ServoLaw`); current (k, 6):
    the last commanded armature currents (NaN: none yet). effects, constants, per_joint: `ServoLaw`'s
    settings, for the servo's measurement (`measure_arm`) and amplifier (`amplify`); inversion (6, 6):
    `MOTOR_INVERSION`, its inductance and Coulomb rows zero where the model has none.
    """
    timestep = constants[2]
    torque_per_amp, emf_per_speed, resistance, inductance, coulomb, coulomb_offset = inversion
    joints = kp.shape[1]
    angles, speeds = states[:, qpos: qpos + joints], states[:, qvel: qvel + joints]
    y = np.empty(joints)
    v = np.empty(joints)
    for step in range(first, last):
        for i in range(states.shape[0]):
            measure_arm(angles, speeds, i, velocity, last_measurement, y, v, effects, constants, per_joint)
            for j in range(joints):
                position[j] = y[j]
                rate[j] = v[j]
                acceleration[j] = (qdd_ref[step, j] + kp[i, j] * (q_ref[step, j] - y[j])
                                   + kd[i, j] * (qd_ref[step, j] - v[j]))
            link_torques(nominal, nominal_data, torque)
            for j in range(joints):
                tau = (torque[j] + armature[j] * acceleration[j] + damping[j] * v[j]
                       + coulomb[j] * np.sign(qd_ref[step, j]) + coulomb_offset[j])
                amps = tau / torque_per_amp[j]
                slope = 0.0 if current[i, j] != current[i, j] else (amps - current[i, j]) / timestep
                current[i, j] = amps
                wanted = emf_per_speed[j] * v[j] + resistance[j] * amps + inductance[j] * slope
                voltage = amplify(wanted, i, j, speeds, pending, effects, constants, per_joint)[1]
                if at_armature:
                    voltage += disturbance_voltage[step, j]
                controls[i, j] = voltage
                controls[i, joints + j] = joint_torque[step, j]
            step_arm(model, data, states[i], warmstart, controls[i], stepping)
            if keep:
                kept[i, step - first] = states[i]


class ComputedTorqueEpisode(ServoEpisode):
    """One episode definition run under computed torque (see the module docstring), gain sets (n, 12).

    Everything but the law is the servo runner's: the reference rows, the approach segment, the disturbance's
    entry, the initial state, the thread groups and the scoring. The hardware preset's Ms bound is a bound on
    the PID's linear loops and does not apply: unstable gains diverge and score inf.
    """

    def __init__(self, options, reference: JointReference, torques: np.ndarray):
        super().__init__(options, reference, torques)
        na = self.approach_steps
        self.qdd_ref = np.concatenate([np.zeros((na, params.NJOINTS)),
                                       reference_acceleration(reference.qd, reference.timestep)[:-1]])
        self.nominal = nominal_model(options)
        self.inversion = MOTOR_INVERSION.copy()
        if not options.inductance:
            self.inversion[3] = 0.0
        if not has_coulomb(options):
            self.inversion[4:] = 0.0

    def check(self, gains: np.ndarray) -> np.ndarray:
        return check_gains(gains, CONTROLLER)

    def group(self, gains: np.ndarray, states: np.ndarray) -> _Group:
        return _Group(self, gains, states)

    def violations(self, gains: np.ndarray) -> np.ndarray:
        return np.zeros(len(self.check(gains)))


class _Group:
    """Arms stepped together on one thread under computed torque: their gains, state, plant and nominal
    `MjData`."""

    def __init__(self, episode: ComputedTorqueEpisode, gains: np.ndarray, states: np.ndarray):
        self.episode = e = episode
        self.kp, self.kd = stiffness_damping(gains)
        self.state = np.ascontiguousarray(states)
        zero = np.zeros_like(self.kp)
        # The servo's measurement and amplifier settings and state, without its PID.
        self.law = ServoLaw(e.settings, zero, zero, zero)
        self.law.start(self.state[:, e.qpos], self.state[:, e.qvel])
        self.current = np.full_like(self.kp, np.nan)
        self.controls = np.empty((len(gains), mujoco.mj_stateSize(e.model, CONTROL_SPEC)))
        self.data = mujoco.MjData(e.model)
        self.nominal_data = mujoco.MjData(e.nominal)
        self.torque = np.empty(e.nominal.nv)

    def advance(self, start: int, stop: int, out: np.ndarray | None) -> None:
        """Steps start..stop-1; the state after each into out (n, stop - start, nstate)."""
        e, law, nd = self.episode, self.law, self.nominal_data
        k, joints, steps = len(self.state), params.NJOINTS, len(e.q_ref)
        nstate = mujoco.mj_stateSize(e.model, STATE_SPEC)
        # Compiled code indexes without bounds checks: every array it reads or writes is checked first.
        written_array("states", self.state, (k, nstate))
        written_array("controls", self.controls, (k, mujoco.mj_stateSize(e.model, CONTROL_SPEC)))
        if e.model.nv != joints or e.nominal.nv != joints or not 0 <= start <= stop <= steps:
            raise ValueError(f"computed torque steps {joints} joints through steps {start}..{stop} of {steps}; got "
                             f"models with nv={e.model.nv} and {e.nominal.nv}")
        rows = [read_array(name, a, (steps, joints)) for name, a in
                (("q_ref", e.q_ref), ("qd_ref", e.qd_ref), ("qdd_ref", e.qdd_ref), ("joint_torque", e.joint_torque),
                 ("disturbance_voltage", e.disturbance_voltage))]
        keep = out is not None
        kept = written_array("kept", out, (k, stop - start, nstate)) if keep else np.empty((0, 0, nstate))
        effects, constants, per_joint, _ = law.compiled_arguments()[-4:]
        _steps(address(e.model), address(self.data), address(e.nominal), address(nd), nd.qpos, nd.qvel, nd.qacc,
               self.torque, e.nominal.dof_armature, e.nominal.dof_damping, self.state, self.controls, kept, keep,
               start, stop, e.qpos.start, e.qvel.start, *rows, e.options.disturbance_entry == "armature_voltage",
               np.zeros(e.model.nv), self.kp, self.kd, law.velocity, law.last_measurement, law.pending, self.current,
               effects, constants, per_joint, e.inversion,
               Stepping(e.model, self.data, e.options.timestep, e.options.integrator).compiled())
