"""Computed torque: its law and motor inversion against Newton-Euler and the paper's motor in plain Python, its
closed-loop error against the analytic second-order error dynamics, the hardware limits, bad input and tuning."""

import json

import numpy as np
import pytest
from amplifier_limits import assert_limits_bind_and_hold
from reference import dh_dynamics, servo_loop

import puma_env
from puma_env.episodes.controllers import check_gains, gain_bounds, untuned_gains
from puma_env.episodes.engine import Episode, trace
from puma_env.episodes.presets import AMPLIFIER_CURRENT_LIMIT
from puma_env.episodes.setup import EpisodeOptions, EpisodeSetup
from puma_env.model import params

CT = "computed_torque"
G0 = np.concatenate([[30.0, 50.0, 55.0, 60.0, 60.0, 60.0], np.ones(6)])
"""The documented untuned gains, typed again: ωn the PID's bandwidths, ζ = 1."""


def _plain_law(gains, y, v, q_ref, qd_ref, qdd_ref, last_current, h):
    """The law in plain Python: Newton-Euler M and bias on the DH table (nominal: no payload), the published
    friction (Coulomb's sign: the reference velocity's), the paper's motor inverted with a backward difference
    of the current (None: first sample)."""
    wn, zeta = gains[:6], gains[6:]
    a = qdd_ref + wn**2 * (q_ref - y) + 2 * zeta * wn * (qd_ref - v)
    tau = dh_dynamics.inertia_matrix(y) @ a + dh_dynamics.bias(y, v)
    voltage, current = np.empty(6), np.empty(6)
    for j, m in enumerate(params.MOTORS):
        coulomb = m.Tc_pos if qd_ref[j] > 0 else m.Tc_neg if qd_ref[j] < 0 else (m.Tc_pos + m.Tc_neg) / 2
        current[j] = (tau[j] + m.B * m.N**2 * v[j] + m.N * coulomb) / (m.N * m.Km)
        slope = 0.0 if last_current is None else (current[j] - last_current[j]) / h
        voltage[j] = m.Ke * m.N * v[j] + m.R * current[j] + m.L * slope
    return voltage, current


def _arms(episode, gains, rng):
    """A thread group of arms near the path's start, moving, and what each arm's law will see first."""
    servo = episode.servo
    states = np.tile(servo.initial_state, (len(gains), 1))
    states[:, servo.qpos] = servo.q_ref[0] + rng.uniform(-0.05, 0.05, (len(gains), 6))
    states[:, servo.qvel] = rng.uniform(-1.0, 1.0, (len(gains), 6))
    return servo.group(gains, states)


@pytest.mark.parametrize("plant", [{}, {"payload": 2.5, "mass_scale": 1.2}])
def test_law_is_newton_euler_through_the_paper_motor(plant):
    """Paper preset (the true state), three arms, three samples each: the voltages equal the plain-Python law
    on the nominal model to round-off, whatever the plant."""
    episode = Episode(trajectory="butterfly", duration=0.1, controller=CT, **plant)
    servo, h = episode.servo, episode.options.timestep
    gains = G0 * np.array([[1.0], [0.5], [2.0]])
    group = _arms(episode, gains, np.random.default_rng(1))
    out = np.empty((len(gains), 1, len(servo.initial_state)))
    last = [None] * len(gains)
    for k in range(3):
        before = group.state.copy()
        group.advance(k, k + 1, out)
        for i in range(len(gains)):
            expected, last[i] = _plain_law(gains[i], before[i, servo.qpos], before[i, servo.qvel], servo.q_ref[k],
                                           servo.qd_ref[k], servo.qdd_ref[k], last[i], h)
            scale = np.abs(expected).max()
            np.testing.assert_allclose(group.controls[i, :6] / scale, expected / scale, rtol=0, atol=1e-11)
    episode.close()


def test_law_sees_the_hardware_servos_measurement():
    """Hardware preset without the delay and limits (so the law's output is what the motor gets): the law runs
    on the decoded encoder angles and the filtered difference, as the plain-Python servo measures them."""
    tf = 2.5e-3
    episode = Episode(trajectory="circle", duration=0.1, controller=CT, preset="hardware", control_delay=False,
                      voltage_limit=None, current_limit=None)
    servo, h = episode.servo, episode.options.timestep
    gains = G0[None] * 1.5
    group = _arms(episode, gains, np.random.default_rng(2))
    out = np.empty((1, 1, len(servo.initial_state)))
    last_y = servo_loop._measure(group.state[0, servo.qpos], True)
    velocity = group.state[0, servo.qvel].copy()
    last = None
    for k in range(4):
        q = group.state[0, servo.qpos].copy()
        group.advance(k, k + 1, out)
        y = np.array(servo_loop._measure(q, True))
        velocity = (tf * velocity + y - last_y) / (tf + h)
        last_y = y
        expected, last = _plain_law(gains[0], y, velocity, servo.q_ref[k], servo.qd_ref[k], servo.qdd_ref[k], last, h)
        scale = np.abs(expected).max()
        np.testing.assert_allclose(group.controls[0, :6] / scale, expected / scale, rtol=0, atol=1e-11)
    episode.close()


def _offset_error(timestep):
    """Joint errors (n, 6) of computed torque after a 0.02 rad offset on every joint, beside the analytic
    e(t) = (e0 + (ė0 + ωn·e0)·t)·exp(-ωn·t) of ë + 2ωn·ė + ωn²·e = 0 (ζ = 1)."""
    model = {"coulomb": False, "inductance": False, "timestep": timestep}
    ref = EpisodeSetup(EpisodeOptions(trajectory="circle", duration=0.3, **model)).reference
    delta = 0.02
    with Episode(trajectory="circle", duration=0.3, controller=CT, initial_q=ref.q[0] + delta, **model) as episode:
        tr = trace(episode, G0)
    wn, t = G0[:6], tr.t[:, None]
    e0, de0 = -delta, ref.qd[0]  # the arm starts at rest, the path does not
    analytic = (e0 + (de0 + wn * e0) * t) * np.exp(-wn * t)
    return tr.q_ref - tr.q, analytic


def test_error_decays_as_the_linear_second_order_dynamics():
    """Exact model (no disturbance, no limits; no Coulomb constraint and no inductance, which the law would
    invert only approximately): the error equals the analytic e(t) up to the discretisation. The control is
    held over each sample and MuJoCo's semi-implicit Euler step is first order, so the deviation is
    O(ωn·h) of the error: within ωn·h·max|e| at 1 ms (measured 0.11-0.55 of that), and four times smaller
    at h/4 (first order; measured 4.0x)."""
    errors = {h: _offset_error(h) for h in (1e-3, 2.5e-4)}
    deviation = {}
    for h, (e, analytic) in errors.items():
        scale = np.abs(analytic).max(axis=0)
        deviation[h] = np.abs(e - analytic).max(axis=0) / scale
        assert np.all(deviation[h] < G0[:6] * h), (h, deviation[h])
    assert np.all(deviation[1e-3] / deviation[2.5e-4] > 3.5), "first order in the timestep"
    e, _ = errors[1e-3]
    assert np.all(np.abs(e[-1]) < 5e-3 * 0.02), "decayed after 0.3 s to the path's own discretisation error"


def test_from_the_path_tracks_far_better_than_the_pid():
    """Default model (Coulomb friction, inductance), started on the path, no disturbance: within 0.3 mrad
    everywhere (measured 0.25 mrad, joint 6), and an ITSE 2e-5 of the untuned PID's."""
    options = {"trajectory": "circle", "start_on_path": True}
    with Episode(controller=CT, **options) as torque, Episode(**options) as pid:
        ct = torque.run(G0)
        k0 = pid.run(puma_env.untuned_gains())
    assert np.all(ct.max_joint_error[0] < 3e-4), ct.max_joint_error
    assert ct.itse[0] < 2e-5 * k0.itse[0]


def test_hardware_limits_hold():
    """Voltage and armature current stay within the amplifier's limits (current: plus the L/R transient), and
    both limits bind when they are tight."""
    voltage_limit, current_limit = 6.0, AMPLIFIER_CURRENT_LIMIT / 4
    episode = Episode(trajectory="butterfly", disturbance=True, duration=1.0, preset="hardware", controller=CT,
                      voltage_limit=voltage_limit, current_limit=current_limit)
    servo = episode.servo
    group = servo.group(G0[None] * np.array([[2.0] * 6 + [1.0] * 6]), servo.initial_state[None].copy())
    assert_limits_bind_and_hold(servo, group, voltage_limit, current_limit)
    episode.close()


def test_same_result_at_any_thread_count_and_unstable_gains_are_a_result():
    """Any split of the arms into thread groups gives the same scores; far beyond the sample rate's stability
    limit (ωn = 5000 rad/s, ωn·h = 5) the paper preset's episode diverges and scores inf, flagged."""
    unstable = np.concatenate([np.full(6, 5000.0), np.ones(6)])
    gains = np.stack([G0, G0 * 2, G0 / 2, unstable])
    for preset in ("hardware", "paper"):
        with Episode(trajectory="butterfly", disturbance=True, duration=0.3, preset=preset, controller=CT) as e:
            one, two = e.run(gains, nthread=1), e.run(gains, nthread=2)
        np.testing.assert_array_equal(one.itse, two.itse)
        assert not one.violated.any(), "the PID's Ms bound does not screen computed torque"
    assert list(one.diverged) == [False, False, False, True] and one.itse[3] == np.inf


def test_defaults_and_box():
    np.testing.assert_array_equal(untuned_gains(CT), G0)
    np.testing.assert_array_equal(untuned_gains(CT, "hardware"), G0)
    lower, upper = gain_bounds(CT)
    np.testing.assert_allclose(lower, G0 / 3)
    np.testing.assert_allclose(upper, G0 * 3)
    assert EpisodeOptions().controller == "pid"


def test_bad_input_names_the_value_and_what_is_allowed():
    with pytest.raises(ValueError, match=r"controller must be one of 'pid', 'computed_torque', got 'lqr'"):
        EpisodeOptions(controller="lqr")
    with pytest.raises(ValueError, match=r"feedforward must be None, got 'inverse_dynamics'"):
        EpisodeOptions(controller=CT, feedforward="inverse_dynamics")
    with pytest.raises(ValueError, match=r"shape \(12,\) or \(n, 12\).*got \(18,\)"):
        check_gains(np.ones(18), CT)
    with pytest.raises(ValueError, match=r"must be positive: gain set 0 has zeta2 = -1.0"):
        check_gains(np.r_[np.ones(7), -1.0, np.ones(4)], CT)
    with Episode(duration=0.05, controller=CT) as episode, pytest.raises(ValueError, match=r"\(12,\)"):
        episode.run(puma_env.untuned_gains())
    import gymnasium as gym

    with pytest.raises(ValueError, match=r"controller 'computed_torque' runs in whole episodes"):
        gym.make("Puma560Track-v0", controller=CT)


def test_tune_and_evaluate_take_the_controller(tmp_path, capsys):
    from puma_env.cli import main

    out = tmp_path / "ct"
    main(["tune", "--method", "cma", "--controller", CT, "--trajectory", "circle", "--max-evals", "12", "--quiet",
          "--out", str(out)])
    data = json.loads((out / "gains.json").read_text())
    assert data["controller"] == CT and data["gain_names"][:2] == ["wn1", "wn2"] and len(data["gains"]) == 12
    lower, upper = gain_bounds(CT)
    assert np.all((lower <= data["gains"]) & (np.array(data["gains"]) <= upper))
    capsys.readouterr()
    main(["evaluate", "--controller", CT, "--gains", str(out / "gains.json"), "--trajectory", "circle",
          "--no-disturbance"])
    row = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("circle "))
    assert float(row.split()[1]) == pytest.approx(data["scenarios"]["circle"]["itse"], rel=1e-5)
