"""The amplifier's limits checked sample by sample on one arm of a servo runner's group."""

import mujoco
import numpy as np

import puma_env
from puma_env.model import params

BACK_EMF = np.array([m.Ke * m.N for m in params.MOTORS])
"""Back-EMF per joint, V per rad/s of joint velocity."""


def assert_limits_bind_and_hold(servo, group, voltage_limit: float, current_limit: float) -> None:
    """Step `group` (one arm) sample by sample: every commanded voltage stays in the current band around the
    back-EMF and, inside it, within ±voltage_limit; the armature current stays within current_limit (plus 5%,
    the L/R transient); and both limits bind somewhere, or the check would prove nothing."""
    model, data = servo.model, mujoco.MjData(servo.model)
    out = np.empty((1, 1, len(servo.initial_state)))
    peak_current, peak_voltage = np.zeros(6), np.zeros(6)
    band = np.array([m.R for m in params.MOTORS]) * current_limit
    for k in range(servo.nsteps):
        velocity = group.state[0, 1 + model.nq: 1 + model.nq + model.nv].copy()
        group.advance(k, k + 1, out)
        voltage = group.controls[0, :6]
        emf = BACK_EMF * velocity
        assert np.all(voltage >= emf - band - 1e-9) and np.all(voltage <= emf + band + 1e-9)
        inside = (voltage > emf - band + 1e-9) & (voltage < emf + band - 1e-9)
        assert np.all(np.abs(voltage[inside]) <= voltage_limit + 1e-12)
        mujoco.mj_setState(model, data, out[0, 0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
        peak_current = np.maximum(peak_current, np.abs(puma_env.armature_current(model, data)))
        peak_voltage = np.maximum(peak_voltage, np.abs(voltage))
    assert np.all(peak_current <= 1.05 * current_limit)
    assert np.any(peak_current >= 0.95 * current_limit), "the current limit must bind in this test"
    assert np.any(peak_voltage >= voltage_limit - 1e-9), "the voltage limit must bind in this test"
