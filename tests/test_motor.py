"""MuJoCo's dcmotor actuators reproduce the paper's motor equations (2)-(5)."""

import mujoco
import numpy as np
import pytest
from reference import dh_dynamics, paper_motor

from puma_env import armature_current, load_model
from puma_env.model import params
from puma_env.model.motor import dcmotor_settings

H = params.TIMESTEP


def _voltage_profile(steps, amplitudes, seed):
    """Sines, a square wave and a ramp: every frequency band the motors see."""
    rng = np.random.default_rng(seed)
    t = np.arange(steps)[:, None] * H
    freq = rng.uniform(1.0, 12.0, size=len(amplitudes))
    phase = rng.uniform(0, 2 * np.pi, size=len(amplitudes))
    square = np.sign(np.sin(2 * np.pi * 7.0 * t + phase))
    return np.asarray(amplitudes) * (0.6 * np.sin(2 * np.pi * freq * t + phase) + 0.3 * square + 0.4 * t)


def _single_joint_model(j, inertia):
    s = dcmotor_settings(params.MOTORS[j])
    xml = f"""
    <mujoco>
      <option timestep="{H}" gravity="0 0 0" integrator="Euler"/>
      <compiler inertiafromgeom="false"/>
      <worldbody><body>
        <joint name="joint" axis="0 0 1" damping="{params.VISCOUS[j]}" armature="{params.ROTOR_INERTIA[j]}"/>
        <inertial pos="0 0 0" mass="1" diaginertia="{inertia} {inertia} {inertia}"/>
      </body></worldbody>
      <actuator>
        <dcmotor name="motor" joint="joint" gear="{s.gear}" resistance="{s.resistance}"
                 motorconst="{s.motorconst}" inductance="{s.inductance} 0"/>
      </actuator>
    </mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


def _run_mujoco(model, voltages, q0=None):
    data = mujoco.MjData(model)
    if q0 is not None:
        data.qpos[:] = q0
    angles, act = [], []
    for v in voltages:
        data.ctrl[:] = v
        mujoco.mj_step(model, data)
        angles.append(data.qpos.copy())
        act.append(data.act.copy())
    return np.array(angles), np.array(act), data


@pytest.mark.parametrize("j", range(6))
def test_single_joint_matches_paper_equations(j):
    inertia = 1.5 if j < 3 else 0.05
    model = _single_joint_model(j, inertia)
    voltages = _voltage_profile(1500, [20.0], seed=j)
    angles, act, _ = _run_mujoco(model, voltages)
    current = act[:, 0] * params.MOTORS[j].Ke / params.MOTORS[j].Km
    ref_q, ref_i = paper_motor.simulate(
        inertia=lambda q: np.array([[inertia + params.ROTOR_INERTIA[j]]]),
        bias=lambda q, qd: np.zeros(1),
        damping=params.VISCOUS[j : j + 1],
        joints=[j],
        q0=np.zeros(1),
        voltages=voltages,
        timestep=H,
    )
    np.testing.assert_allclose(angles[:, 0], ref_q[:, 0], rtol=0, atol=1e-10 * np.abs(ref_q).max())
    np.testing.assert_allclose(current, ref_i[:, 0], rtol=0, atol=1e-10 * np.abs(ref_i).max())


def test_whole_arm_matches_paper_equations_with_rigid_body_dynamics():
    """MuJoCo's own Euler step (with the `dcmotor`'s actearly, as `paper_motor` steps it) on the whole arm."""
    model = load_model(coulomb=False, integrator="Euler", actearly=True)
    q0 = params.NAMED_POSES["qn"]
    voltages = _voltage_profile(600, [12.0, 14.0, 10.0, 3.0, 3.0, 3.0], seed=11)
    angles, _, _ = _run_mujoco(model, voltages, q0=q0)
    data = mujoco.MjData(model)
    data.qpos[:] = q0
    currents = []
    for v in voltages:
        data.ctrl[:] = v
        mujoco.mj_step(model, data)
        currents.append(armature_current(model, data))
    ref_q, ref_i = paper_motor.simulate(
        inertia=dh_dynamics.inertia_matrix,
        bias=dh_dynamics.bias,
        damping=params.VISCOUS,
        joints=list(range(6)),
        q0=q0,
        voltages=voltages,
        timestep=H,
    )
    assert np.ptp(ref_q, axis=0).min() > 0.01, "every joint must move for the test to mean anything"
    assert np.all((ref_q > params.QMIN) & (ref_q < params.QMAX)), "the reference knows no joint limits"
    np.testing.assert_allclose(angles, ref_q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.array(currents), ref_i, rtol=0, atol=1e-9 * np.abs(ref_i).max())


@pytest.mark.parametrize("j", [0, 4])
def test_locked_rotor_current_and_torque(j):
    """With the joint held, the current settles at E/R and the joint torque at N·Km·E/R."""
    model = load_model(friction=False)
    model.opt.gravity[:] = 0
    data = mujoco.MjData(model)
    voltage = 5.0
    motor = params.MOTORS[j]
    for _ in range(200):  # 200 ms >> L/R
        data.ctrl[:] = 0
        data.ctrl[j] = voltage
        mujoco.mj_step(model, data)
        data.qpos[:] = 0
        data.qvel[:] = 0
    mujoco.mj_forward(model, data)
    assert armature_current(model, data)[j] == pytest.approx(voltage / motor.R, rel=1e-12)
    assert data.qfrc_actuator[j] == pytest.approx(motor.N * motor.Km * voltage / motor.R, rel=1e-12)


@pytest.mark.parametrize("j", [0, 5])
def test_no_load_speed(j):
    """Unloaded (rotor only) and frictionless, the joint runs up to Ω = E/(Ke·N) and draws no current."""
    model = _single_joint_model(j, inertia=1e-6)
    model.dof_damping[:] = 0
    voltage = 10.0
    _, _, data = _run_mujoco(model, np.full((20000, 1), voltage))
    motor = params.MOTORS[j]
    assert data.qvel[0] == pytest.approx(voltage / (motor.Ke * motor.N), rel=1e-9)
    assert abs(data.act[0]) < 1e-9


def test_current_requires_inductance():
    model = load_model(inductance=False)
    with pytest.raises(ValueError, match="inductance"):
        armature_current(model, mujoco.MjData(model))
