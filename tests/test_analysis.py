"""`analyze`: a gain set's loop figures against the coupled arm's loops built with python-control from the DH
equations of motion (`reference.coupled_loop`), the classical bounds that Ms sets on the margins, and the
episode's voltages against their limits."""

import json
import math

import control
import numpy as np
import pytest
from reference import coupled_loop

from puma_env.episodes.analysis import FIGURES, analyze
from puma_env.episodes.gains import load_gains, untuned_gains
from puma_env.episodes.presets import AMPLIFIER_VOLTAGE_LIMIT, DERIVATIVE_FILTER_TIME, MS_BOUND
from puma_env.episodes.robustness import bound_margins, scaled_loop
from puma_env.episodes.servo import COUNTS_PER_RADIAN
from puma_env.model import params

SHORT = {"duration": 0.3}


@pytest.fixture(scope="module")
def hardware():
    gains = load_gains("tuned", "hardware")
    return gains, analyze(gains, preset="hardware", **SHORT)


def _stable(gains, delay, derivative_filter):
    """Whether the coupled arm's closed loop (python-control's) has every pole inside the unit circle."""
    return bool(np.max(np.abs(coupled_loop.input_sensitivity(gains, delay, derivative_filter).poles())) < 1.0)


def _scaled(gains, joint, factor):
    return scaled_loop(gains, joint, factor)[0]


def _gain_margin(gains, joint, delay, derivative_filter, steps=22):
    """The factor on one joint's gains at which python-control's closed loop goes unstable (bisection, log)."""
    low, high = 1.0, 1e3
    if _stable(_scaled(gains, joint, high), delay, derivative_filter):
        return math.inf
    for _ in range(steps):
        middle = math.sqrt(low * high)
        low, high = (middle, high) if _stable(_scaled(gains, joint, middle), delay, derivative_filter) else (low,
                                                                                                            middle)
    return math.sqrt(low * high)


@pytest.mark.parametrize("preset", ["hardware", "paper"])
def test_loop_figures_equal_an_independent_construction(preset, hardware):
    gains = hardware[0] if preset == "hardware" else load_gains("tuned", "paper")
    result = hardware[1] if preset == "hardware" else analyze(gains, **SHORT)
    delay, tf = (True, DERIVATIVE_FILTER_TIME) if preset == "hardware" else (False, None)
    h = params.TIMESTEP
    omega = np.geomspace(1e-2, math.pi / h, 40000)
    sensitivities, on_angle = coupled_loop.responses(gains, delay, tf, omega)
    closed = coupled_loop.input_sensitivity(gains, delay, tf)
    damping = [-p.real / abs(p) for p in np.log(closed.poles().astype(complex)) / h]
    for j, figures in enumerate(result.joints):
        sensitivity = sensitivities[j]
        assert figures.ms == pytest.approx(np.max(np.abs(sensitivity)), rel=1e-3)
        assert figures.mt == pytest.approx(np.max(np.abs(1 - sensitivity)), rel=1e-3)
        _, pm, _, _, w_gc, _ = control.stability_margins(control.frd(1 / sensitivity - 1, omega))
        assert figures.phase_margin_deg == pytest.approx(pm, rel=1e-3)
        assert figures.gain_crossover_rad_s == pytest.approx(w_gc, rel=1e-3)
        assert figures.gain_margin == pytest.approx(_gain_margin(gains, j, delay, tf), rel=1e-4)
        assert figures.noise_gain == pytest.approx(np.max(np.abs(on_angle[j] * sensitivity)), rel=1e-3)
        curve = result.curves[j]
        response = control.step_response(closed, curve.step_t, input=j, output=j)
        step = control.step_info(1.0 - np.ravel(response.outputs), timepts=curve.step_t, SettlingTimeThreshold=0.02)
        assert figures.overshoot == pytest.approx(step["Overshoot"] / 100, rel=1e-3, abs=1e-6)
        assert figures.rise_time_s == pytest.approx(step["RiseTime"], abs=1.5 * h)
        assert figures.settling_time_s == pytest.approx(step["SettlingTime"], abs=1.5 * h)
        assert min(abs(figures.slowest_pole_damping - d) for d in damping) < 1e-4, "a pole of the arm's loop"
        below = omega[np.abs(1 - sensitivity) < 1 / math.sqrt(2)][0]
        assert figures.bandwidth_rad_s == pytest.approx(below, rel=5e-3)  # the sweep steps by 0.3%


def test_margins_keep_the_classical_bounds_of_ms(hardware):
    """|1 + L| >= 1/Ms everywhere, so GM >= Ms/(Ms - 1) and PM >= 2·asin(1/(2·Ms))."""
    for figures in hardware[1].joints:
        ms = figures.ms
        assert figures.gain_margin >= ms / (ms - 1)
        assert figures.phase_margin_deg >= math.degrees(2 * math.asin(1 / (2 * ms)))
        if figures.gain_reduction_margin is not None:
            assert figures.gain_reduction_margin <= ms / (ms + 1)


def test_ms_is_the_tuners_ms_check_and_the_voltage_keeps_its_limit(hardware):
    gains, result = hardware
    margins = bound_margins(gains, MS_BOUND, delay=True, derivative_filter=DERIVATIVE_FILTER_TIME)[0]
    np.testing.assert_allclose([j.ms for j in result.joints], 1 / (1 / MS_BOUND - margins), rtol=1e-12)
    assert all(j.ms <= MS_BOUND for j in result.joints)
    assert all(0 < j.peak_voltage <= AMPLIFIER_VOLTAGE_LIMIT and j.rms_voltage <= j.peak_voltage
               for j in result.joints)
    for j, figures in enumerate(result.joints):
        assert figures.noise_gain_per_count == pytest.approx(figures.noise_gain / COUNTS_PER_RADIAN[j])


def test_a_payload_moves_the_loop_and_the_json_has_every_figure(hardware):
    gains, nominal = hardware
    loaded = analyze(gains, preset="hardware", payload=2.5, **SHORT)
    assert loaded.scenario["payload"] == 2.5
    assert max(j.ms for j in loaded.joints) > max(j.ms for j in nominal.joints)
    document = json.loads(json.dumps(nominal.to_json()))
    assert document["preset"] == "hardware" and len(document["joints"]) == 6
    assert set(FIGURES) <= set(document["joints"][0])


def test_saturation_and_energy_of_an_episode_that_hits_the_limits():
    gains = 4 * untuned_gains("hardware")
    result = analyze(gains, "butterfly", True, preset="hardware", ms_bound=None, voltage_limit=5.0, duration=0.4)
    assert max(j.saturation_fraction for j in result.joints) > 0.05
    assert all(j.peak_voltage <= 5.0 + 1e-12 for j in result.joints)
    unlimited = analyze(gains, "butterfly", True, preset="paper", duration=0.4)
    assert all(j.saturation_fraction == 0.0 for j in unlimited.joints)
    assert all(math.isfinite(j.energy_j) for j in unlimited.joints)


def test_computed_torque_has_the_episodes_figures_only():
    from puma_env.episodes.controllers import untuned_gains as controller_k0

    result = analyze(controller_k0("computed_torque", "hardware"), preset="hardware", controller="computed_torque",
                     **SHORT)
    assert all(j.ms is None and j.gain_margin is None for j in result.joints)
    assert all(j.peak_current > 0 for j in result.joints)


def test_saturation_counts_the_amplifier_at_its_limit_when_the_disturbance_enters_as_an_armature_voltage():
    """With D added to the armature voltage after the amplifier, the traced voltage is the amplifier's plus D:
    the amplifier is at its ±5 V limit where |traced - D| reaches 5 V, counted here from the trace itself."""
    from puma_env.episodes.engine import Episode, trace

    gains = 4 * untuned_gains("hardware")
    options = {"preset": "hardware", "ms_bound": None, "voltage_limit": 5.0, "current_limit": None,
               "disturbance_entry": "armature_voltage", "duration": 0.4}
    result = analyze(gains, "butterfly", True, **options)
    with Episode(trajectory="butterfly", disturbance=True, **options) as episode:
        traced = trace(episode, gains)
        amplifier = traced.voltage - episode.disturbance_torque
    assert np.abs(amplifier).max() == pytest.approx(5.0, rel=1e-9), "the amplifier's own limit holds"
    at_limit = (np.abs(amplifier) >= 5.0 * (1 - 1e-6)).mean(axis=0)
    assert max(at_limit) > 0.5, "a case where the amplifier sits at its limit much of the time"
    np.testing.assert_allclose([j.saturation_fraction for j in result.joints], at_limit, atol=1e-3)


def test_the_paper_presets_gain_reduction_margins_are_where_the_arm_goes_unstable():
    """The paper preset's tuned loops have two integrators: their phase nears -180° from above far below the
    sweep, where a crossing of the frequency response is no margin. Margins come from the arm's poles: a
    reported gain reduction margin is where python-control's closed loop goes unstable (stable a little above
    it, unstable a little below: gravity pulls joint 2 down once its gains fall far enough), and a joint without
    one is stable for every factor down to 1e-3."""
    gains = load_gains("tuned", "paper")
    result = analyze(gains, **SHORT)
    for j, figures in enumerate(result.joints):
        margin = figures.gain_reduction_margin
        if margin is None:
            assert all(_stable(_scaled(gains, j, k), False, None) for k in np.geomspace(1e-3, 1.0, 13)), j + 1
        else:
            assert _stable(_scaled(gains, j, margin * 1.001), False, None), j + 1
            assert not _stable(_scaled(gains, j, margin * 0.999), False, None), j + 1


def test_an_unstable_loop_has_no_margins_and_the_table_says_unstable():
    gains = untuned_gains("hardware").copy()
    gains[0] *= 30.0  # joint 1's kp, far past what the delayed loop takes
    assert not _stable(gains, True, DERIVATIVE_FILTER_TIME), "the case: an unstable closed loop"
    result = analyze(gains, preset="hardware", ms_bound=None, duration=0.05)
    for joint in result.joints:  # the arm's loops are unstable together
        assert joint.gain_margin is None and joint.phase_margin_deg is None and joint.gain_reduction_margin is None
        assert joint.stable is False and joint.ms == math.inf
    row = next(line for line in result.table().splitlines() if line.startswith("stable"))
    assert row.split()[1:] == ["unstable"] * 6
