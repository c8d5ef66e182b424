"""Episode traces: the voltages and currents of one episode, against the plain-Python reference loops.

The reference loops compute the voltage they apply at each step from their own scalar arithmetic
(`tests/reference`); the trace reads the engine's states and its controller's law. The currents are
checked against the motor equation they must satisfy, L·dI/dt = E - Ke·N·q̇ - R·I.
"""

import numpy as np
import pytest
from reference import paper_loop, servo_loop
from test_hardware import EFFECTS

from puma_env.episodes.engine import Episode, trace
from puma_env.episodes.gains import untuned_gains
from puma_env.episodes.presets import AMPLIFIER_CURRENT_LIMIT, AMPLIFIER_VOLTAGE_LIMIT
from puma_env.model import params


def _gains(seed, spread=1.5):
    rng = np.random.default_rng(seed)
    return untuned_gains() * spread ** rng.uniform(-1, 1, size=18)


@pytest.mark.parametrize(("options", "loop_options"), [
    ({}, {}),
    ({"disturbance": True, "feedforward": "inverse_dynamics"}, {}),
    ({"voltage_limit": 15.0, "integral_limit": 0.01}, {"voltage_limit": 15.0, "integral_limit": 0.01}),
], ids=["paper", "feedforward", "limits"])
def test_onboard_pid_trace_voltages_equal_the_paper_loop(options, loop_options):
    episode = Episode(trajectory="butterfly", duration=0.4, **options)
    gains = _gains(seed=len(options))
    traced = trace(episode, gains)
    ff = episode.setup.feedforward
    ref = paper_loop.run(gains, episode.reference, episode.disturbance_torque, feedforward=ff, **loop_options)
    assert traced.voltage.shape == (episode.nsteps, 6) and traced.current.shape == (episode.nsteps + 1, 6)
    np.testing.assert_allclose(traced.voltage, ref["voltage"], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(traced.q[1:], ref["q"], rtol=0, atol=1e-12)
    if "voltage_limit" in loop_options:
        assert np.abs(traced.voltage).max() == pytest.approx(15.0)


@pytest.mark.parametrize("effect", ["limits and anti-windup", "approach", "armature voltage", "hardware preset"])
def test_servo_trace_voltages_equal_the_servo_reference_loop(effect):
    options, loop_options = EFFECTS[effect]
    episode = Episode(trajectory="circle", disturbance=True, duration=0.3, **options)
    gains = _gains(seed=len(effect))
    traced = trace(episode, gains)
    ref = servo_loop.run(gains, episode.reference, episode.disturbance_torque, **loop_options)
    np.testing.assert_allclose(traced.voltage, ref["voltage"], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(traced.q[1:], ref["q"], rtol=0, atol=1e-12)
    assert traced.error == pytest.approx(traced.q_ref - traced.q)


def test_hardware_trace_keeps_the_amplifier_limits_and_the_motor_equation():
    episode = Episode(trajectory="butterfly", disturbance=True, duration=0.5, preset="hardware", ms_bound=None)
    traced = trace(episode, 3 * untuned_gains("hardware"))
    h = params.TIMESTEP
    assert np.abs(traced.voltage).max() <= AMPLIFIER_VOLTAGE_LIMIT + 1e-12
    assert np.all(np.abs(traced.current).max(axis=0) <= 1.05 * AMPLIFIER_CURRENT_LIMIT)
    qd = np.gradient(traced.q, h, axis=0)
    for j, m in enumerate(params.MOTORS):
        # L·dI/dt + R·I + Ke·N·q̇ = E over each step (midpoint values), to the accuracy of the difference.
        current, speed = traced.current[:, j], qd[:, j]
        lhs = m.L * np.diff(current) / h + m.R * (current[1:] + current[:-1]) / 2 + m.Ke * m.N * (
            speed[1:] + speed[:-1]) / 2
        scale = np.abs(traced.voltage[:, j]).max()
        assert np.median(np.abs(lhs - traced.voltage[:, j])) < 0.02 * scale, f"joint {j + 1}"


def test_tracing_does_not_change_the_scores():
    episode = Episode(trajectory="circle", disturbance=True, duration=0.3, preset="hardware")
    gains = untuned_gains("hardware")
    before = episode.run(gains).itse[0]
    traced = trace(episode, gains)
    t, e = traced.t[1:], traced.error[1:]
    assert np.sum(t[:, None] ** 2 * e**2) == pytest.approx(before, rel=1e-12)
    assert episode.run(gains).itse[0] == before
