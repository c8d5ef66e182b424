"""The disturbance observer and the oracle (`puma_env.episodes.observer`).

* On the nominal joint plants, integrated here exactly (the matrix exponential of the paper's motor on each
  joint's inertia, written out from its equations), the observer's estimate of a torque step on one joint
  is the step's voltage (R + L·s)·τ/(N·Km) through Q: Q's step response 1 - e^(-ωt)·(1 + ωt + (ωt)²/2)
  plus L/R times its impulse response, settling to R·τ/(N·Km).
* With ωQ -> 0 the episode is the one without the observer.
* The loop model with the observer is the simulator's: its Ms on the simulator's own linearization, its
  modal Ms against the frequency responses of the held loops, and, raising one joint's gains, the episode
  with the observer turns unstable within 2% of the model's gain margin.
* The oracle cancels the disturbance: the paper's D(t) with the oracle scores as the path without D.
"""

import numpy as np
import pytest
from scipy.linalg import expm

from puma_env.episodes import robustness
from puma_env.episodes.analysis import analyze
from puma_env.episodes.boundary import LINEAR, fast_mode_grows
from puma_env.episodes.engine import Episode
from puma_env.episodes.gains import nominal_inertia, tuned_gains
from puma_env.episodes.linearization import simulated_plant
from puma_env.episodes.observer import observer_filter, parse_observer
from puma_env.episodes.servo import ServoLaw, ServoSettings
from puma_env.model import params
from puma_env.model.options import ModelOptions

H = 1e-3


def _nominal_plants():
    """Each joint's nominal plant x = (q, q̇, I), x⁺ = Ad·x + Bd·(E, τ) over one held sample (6 of them)."""
    out = []
    for j, m in enumerate(params.MOTORS):
        inertia, viscous = nominal_inertia()[j], m.B * m.N**2
        a = np.array([[0.0, 1.0, 0.0],
                      [0.0, -viscous / inertia, m.N * m.Km / inertia],
                      [0.0, -m.Ke * m.N / m.L, -m.R / m.L]])
        b = np.array([[0.0, 0.0], [0.0, 1.0 / inertia], [1.0 / m.L, 0.0]])
        augmented = np.zeros((5, 5))
        augmented[:3, :3], augmented[:3, 3:] = a, b
        held = expm(augmented * H)
        out.append((held[:3, :3], held[:3, 3:]))
    return out


def _estimate(law, y):
    """d̂ = C·w + D·y per joint (6,): the estimate the law will subtract at the sample that reads the angles y."""
    observer = law.settings.observer
    return np.einsum("jm,jm->j", observer.C, law.observed[0]) + observer.feedthrough * y


@pytest.mark.parametrize("delay", [False, True])
def test_the_estimate_of_a_torque_step_follows_q(delay):
    """A 5 N·m step on joint 2 at rest under the PID: the estimate is the step's voltage through Q, to 2% of it at
    every sample, and within 0.5% of R·τ/(N·Km) once 12/ωQ have passed (Q's 2% settling is at 7.5/ωQ)."""
    wq, joint, step = 50.0, 1, 5.0
    settings = ServoSettings(timestep=H, delay=delay, derivative_filter=2.5e-3,
                             observer=observer_filter(np.full(6, wq), H))
    gains = tuned_gains("hardware")
    law = ServoLaw(settings, gains[None, :6], gains[None, 6:12], gains[None, 12:])
    plants, x = _nominal_plants(), np.zeros((6, 3))
    law.start(x[None, :, 0])
    torque = np.zeros(6)
    torque[joint] = step
    motor = params.MOTORS[joint]
    expected = motor.R * step / (motor.N * motor.Km)
    estimates = []
    for _ in range(int(0.4 / H)):
        voltage = law.command(x[None, :, 0], x[None, :, 1], np.zeros(6), np.zeros(6))[0]
        x = np.array([a @ x[j] + b @ np.array([voltage[j], torque[j]]) for j, (a, b) in enumerate(plants)])
        estimates.append(_estimate(law, x[:, 0]))
    estimates = np.array(estimates)
    t = H * np.arange(1, len(estimates) + 1)
    # A torque step τ is, at the armature, the voltage (R + L·s)·τ/(N·Km): Q's step plus L/R times its impulse.
    q_step = 1.0 - np.exp(-wq * t) * (1.0 + wq * t + (wq * t) ** 2 / 2)
    q_impulse = wq**3 * t**2 * np.exp(-wq * t) / 2
    through_q = q_step + motor.L / motor.R * q_impulse
    assert np.max(np.abs(estimates[:, joint] - expected * through_q)) < 0.02 * expected
    settled = t >= 12 / wq
    np.testing.assert_allclose(estimates[settled, joint], expected, rtol=5e-3)
    others = [j for j in range(6) if j != joint]
    assert np.max(np.abs(estimates[:, others])) < 1e-6 * expected


SHORT = {"trajectory": "butterfly", "disturbance": True, "duration": 0.5}


@pytest.mark.parametrize("preset", ["hardware", "paper"])
def test_a_vanishing_bandwidth_is_the_episode_without_the_observer(preset):
    gains = tuned_gains(preset)
    with Episode(preset=preset, feedforward="inverse_dynamics", **SHORT) as episode:
        without = episode.run(gains).itse[0]
    with Episode(preset=preset, feedforward="inverse_dynamics", observer="dob:1e-4", **SHORT) as episode:
        tiny = episode.run(gains).itse[0]
    assert tiny == pytest.approx(without, rel=1e-9)


OBSERVED = observer_filter(np.full(6, 80.0), H)
"""The observer at ωQ = 80 rad/s on every joint, the loop-model tests' own."""


def _structure(preset):
    hardware = preset == "hardware"
    return H, hardware, 2.5e-3 if hardware else None


@pytest.mark.parametrize("preset", ["hardware", "paper"])
def test_the_loop_model_with_the_observer_is_the_simulators(preset):
    """Ms with the observer (ωQ 80 rad/s) on the model's plant and on the simulator's stepping linearized agree to
    1e-3; and the modal Ms (the closed loop's eigenvalues) equals the sweep of each held loop's frequency
    response (the observer in the controller's transfer function), two computations of one loop."""
    gains = tuned_gains(preset)
    observer = OBSERVED
    structure = _structure(preset)
    model = robustness.max_sensitivity(gains, *structure, robustness.sampled_plant(H), observer)
    simulated = robustness.max_sensitivity(gains, *structure, simulated_plant(ModelOptions()), observer)
    np.testing.assert_allclose(simulated, model, rtol=1e-3)
    held = robustness.HeldLoops(gains, *structure, None, observer).max_sensitivity(gains[None], 1e3)
    np.testing.assert_allclose(held, model, rtol=2e-3)
    assert np.all(model > robustness.max_sensitivity(gains, *structure) - 1e-3)


@pytest.mark.parametrize("preset", ["hardware", "paper"])
def test_analyze_with_the_observer_matches_the_simulated_loop(preset):
    """`analyze`'s loops with the observer: the simulator's loop within 2% and 2° of the model's."""
    document = analyze(tuned_gains(preset, observer=True), "circle", duration=0.2, preset=preset, ms_bound=None,
                       feedforward="inverse_dynamics", observer="dob").to_json()
    assert document["model_mismatch"]["gain"] < 0.02
    assert document["model_mismatch"]["phase_deg"] < 2.0


@pytest.mark.parametrize(("preset", "joint"), [("hardware", 3), ("paper", 4)])
def test_with_the_observer_the_episode_turns_unstable_where_the_model_says(preset, joint):
    """Joints 4 and 5, which the circle does not move: raising the joint's gains, the episode with the observer
    decays at 0.98 times the model's gain margin and grows at 1.02 times it."""
    gains = tuned_gains(preset)
    margin = robustness.stability_factor(gains, joint, True, *_structure(preset), None, OBSERVED)
    assert margin is not None
    observer = "dob:80"
    for factor, grows in ((0.98, False), (1.02, True)):
        scaled = robustness.scaled_loop(gains, joint, factor * margin)[0]
        assert fast_mode_grows(preset, scaled, joint, 1.5, observer=observer, **LINEAR) is grows


@pytest.mark.parametrize("preset", ["hardware", "paper"])
def test_the_oracle_cancels_the_disturbance(preset):
    """The paper's D(t) with the oracle scores as the path without D: the oracle removes 98% of what D adds to the
    ITSE (what is left is the held sample's share of D's change and İ's central differences), on the servo
    without its amplifier's current limit and the encoders' quantization (with them, the oracle's voltage is
    clamped like any other, and the cancelled path crosses other counts)."""
    gains = tuned_gains(preset)
    options = {"trajectory": "butterfly", "duration": 2.0, "preset": preset, "feedforward": "inverse_dynamics",
               "current_limit": None, "encoder_quantization": False}
    with Episode(disturbance=False, **options) as episode:
        without = episode.run(gains).itse[0]
    with Episode(disturbance=True, observer="oracle", **options) as episode:
        cancelled = episode.run(gains).itse[0]
    with Episode(disturbance=True, **options) as episode:
        disturbed = episode.run(gains).itse[0]
    assert abs(cancelled - without) < 0.02 * (disturbed - without)


@pytest.mark.parametrize("bad", ["dob:", "dob:-1", "dob:nan", "dob:1,2", "observer", 3, "DOB"])
def test_a_bad_observer_is_refused_naming_it(bad):
    with pytest.raises(ValueError, match="observer must be"):
        parse_observer(bad, "hardware")
    with pytest.raises(ValueError, match="observer must be"):
        Episode(observer=bad)


def test_the_observer_is_the_pids():
    with pytest.raises(ValueError, match="observer is the PID's"):
        Episode(controller="computed_torque", observer="dob")
