"""The hardware preset: each servo effect against the plain-Python reference loop, its k0, box and Ms bound."""

import math

import numpy as np
import pytest
from reference import paper_loop, servo_loop

import puma_env
from puma_env.episodes.engine import Episode, EpisodeOptions
from puma_env.episodes.gains import gain_bounds, untuned_gains
from puma_env.episodes.hardware import ServoEpisode
from puma_env.episodes.presets import AMPLIFIER_CURRENT_LIMIT, PRESET_OPTIONS
from puma_env.episodes.robustness import closed_loop_poles, max_sensitivity
from puma_env.episodes.servo import ServoSettings, decoded_angles, encoder_counts

HARDWARE = PRESET_OPTIONS["hardware"]
EFFECTS = {
    "delay": ({"control_delay": True}, {"delay": True}),
    "quantization": ({"encoder_quantization": True}, {"quantization": True}),
    "raw difference": ({"encoder_quantization": True, "derivative_filter": 0.0},
                       {"quantization": True, "derivative_filter": 0.0}),
    "filtered derivative": ({"derivative_filter": 2.5e-3}, {"derivative_filter": 2.5e-3}),
    "limits and anti-windup": ({"voltage_limit": 12.0, "current_limit": AMPLIFIER_CURRENT_LIMIT / 3,
                                "anti_windup": True},
                               {"voltage_limit": 12.0, "current_limit": AMPLIFIER_CURRENT_LIMIT / 3,
                                "anti_windup": True}),
    "start on path": ({"start_on_path": True}, {"start_on_path": True}),
    "approach": ({"start_on_path": True, "approach_time": 0.05}, {"start_on_path": True, "approach_steps": 50}),
    "motor shaft": ({"disturbance_entry": "motor_shaft"}, {"entry": "motor_shaft"}),
    "armature voltage": ({"disturbance_entry": "armature_voltage"}, {"entry": "armature_voltage"}),
    "hardware preset": ({"preset": "hardware", "ms_bound": None},
                        {"delay": True, "quantization": True, "derivative_filter": HARDWARE["derivative_filter"],
                         "voltage_limit": HARDWARE["voltage_limit"], "current_limit": HARDWARE["current_limit"],
                         "anti_windup": True, "start_on_path": True}),
}


def _gains_near_k0(n, seed, spread=1.5):
    rng = np.random.default_rng(seed)
    return untuned_gains() * spread ** rng.uniform(-1, 1, size=(n, 18))


@pytest.mark.parametrize("effect", list(EFFECTS))
def test_each_effect_equals_the_reference_loop(effect):
    options, reference_options = EFFECTS[effect]
    episode = Episode(trajectory="circle", disturbance=True, duration=0.8, **options)
    assert episode.servo is not None
    gains = _gains_near_k0(2, seed=len(effect))
    result = episode.run(gains)
    assert not result.diverged.any()
    for i, g in enumerate(gains):
        ref = servo_loop.run(g, episode.reference, episode.disturbance_torque, **reference_options)
        for name in ("itse", "isex", "isey", "isex_settled", "isey_settled"):
            assert getattr(result, name)[i] == pytest.approx(ref[name], rel=1e-9), name


def test_each_effect_changes_the_episode():
    """Every switch does something: its episode differs from the paper's."""
    gains = untuned_gains()
    paper = Episode(trajectory="circle", disturbance=True, duration=0.8).run(gains).itse[0]
    for effect, (options, _) in EFFECTS.items():
        itse = Episode(trajectory="circle", disturbance=True, duration=0.8, **options).run(gains).itse[0]
        assert abs(itse - paper) > 1e-6 * paper, effect


def test_the_paper_preset_runs_the_servo_law_with_every_effect_off():
    """One servo code path: the paper preset's episode is the servo runner with no servo effect on, and scores
    what the paper's loop stepped in plain Python scores."""
    gains = _gains_near_k0(3, seed=4, spread=3.0)
    episode = Episode(trajectory="butterfly", disturbance=True, duration=1.0)
    assert isinstance(episode.servo, ServoEpisode)
    assert episode.servo.settings == ServoSettings()
    ref = paper_loop.run(gains[0], episode.reference, episode.disturbance_torque)
    assert episode.run(gains[:1]).itse[0] == pytest.approx(ref["itse"], rel=1e-9)


def test_hardware_episodes_are_bit_identical_at_any_thread_count():
    gains = _gains_near_k0(5, seed=7)
    episode = Episode(trajectory="butterfly", disturbance=True, duration=0.6, preset="hardware")
    runs = [episode.run(gains, nthread=n) for n in (1, 2, 3, 2)]
    for other in runs[1:]:
        for name in ("itse", "itse_per_joint", "isex", "isey", "isex_settled", "max_cartesian_error", "violated"):
            np.testing.assert_array_equal(getattr(runs[0], name), getattr(other, name))


@pytest.mark.parametrize("stepping", [{"integrator": "Euler", "actearly": True},
                                      {"integrator": "Euler", "substeps": 3}, {"integrator": "implicitfast"}])
def test_compiled_stepping_with_mujocos_integrators_is_rollouts(stepping):
    """With MuJoCo's own integrators, the compiled loop (servo law, then `substeps` mj_step through MuJoCo's C
    API, the voltages held) against the law stepped by mujoco.rollout, `substeps` steps per call: the same
    joint trajectories, bit for bit."""
    import mujoco
    from mujoco import rollout

    from puma_env.episodes.servo import ServoLaw

    gains = _gains_near_k0(3, seed=11)
    episode = Episode(trajectory="circle", disturbance=True, duration=0.3, preset="hardware", ms_bound=None,
                      **stepping)
    substeps = episode.options.substeps
    servo = episode.servo
    kept = servo.simulate(gains, nthread=2, keep=True)[1]
    law = ServoLaw(servo.settings, gains[:, :6], gains[:, 6:12], gains[:, 12:])
    state = np.tile(servo.initial_state, (len(gains), 1))
    qpos, qvel = servo.qpos, servo.qvel
    law.start(state[:, qpos], state[:, qvel])
    controls = np.empty((len(gains), substeps, 12))
    after = np.empty((len(gains), substeps, state.shape[1]))
    data = [mujoco.MjData(servo.model)]
    spec = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_QFRC_APPLIED
    with rollout.Rollout(nthread=0) as pool:
        for step in range(servo.nsteps):
            controls[:, :, :6] = law.command(state[:, qpos], state[:, qvel], servo.q_ref[step],
                                             servo.qd_ref[step])[:, None]
            controls[:, :, 6:] = servo.joint_torque[step]
            pool.rollout([servo.model] * len(gains), data, state, controls, control_spec=spec, nstep=substeps,
                         state=after)
            state = after[:, -1].copy()
            np.testing.assert_array_equal(kept[:, step + 1], state[:, qpos])


def test_paper_preset_is_the_default_and_unchanged():
    gains = _gains_near_k0(2, seed=1)
    default = Episode(trajectory="circle", duration=0.5)
    explicit = Episode(trajectory="circle", duration=0.5, preset="paper")
    np.testing.assert_array_equal(default.run(gains).itse, explicit.run(gains).itse)
    assert default.options.voltage_limit is None and not default.options.start_on_path
    np.testing.assert_array_equal(gain_bounds()[1], gain_bounds("paper")[1])


def test_preset_sets_only_the_options_not_given():
    o = EpisodeOptions(preset="hardware", encoder_quantization=False)
    assert o.control_delay and not o.encoder_quantization and o.voltage_limit == HARDWARE["voltage_limit"]
    assert EpisodeOptions(control_delay=True).encoder_quantization is False


def test_encoder_counts_and_decoding_by_hand():
    q = np.deg2rad([1.0, -2.0, 0.5, 3.0, 10.0, 0.0])
    counts = encoder_counts(q)
    # 173.92 counts/deg x 1 deg = 173.92 -> 174; joint 6: 106.51 x (0 - 0.180556 x 10) = -192.31 -> -192.
    np.testing.assert_array_equal(counts, [174, -479, 75, 634, 1998, -192])
    decoded = np.rad2deg(decoded_angles(counts))
    assert decoded[0] == pytest.approx(174 / 173.92)
    assert decoded[5] == pytest.approx(-192 / 106.51 + 0.180556 * 1998 / 199.79)
    assert np.all(np.abs(np.rad2deg(q) - decoded)[:5] <= 0.5 / np.array([173.92, 239.59, 149.18, 211.21, 199.79]))


def test_filtered_derivative_of_a_ramp_lags_by_its_time_constant():
    """For a ramp y = r·k·h the filter's output tends to r, and its step response is 1 - (T/(T + h))^k."""
    from puma_env.episodes.servo import ServoLaw, ServoSettings

    h, tf, rate = 1e-3, 2.5e-3, 0.3
    law = ServoLaw(ServoSettings(derivative_filter=tf), np.zeros((1, 6)), np.zeros((1, 6)), np.ones((1, 6)))
    law.start(np.zeros((1, 6)))
    for k in range(1, 40):
        law.command(np.full((1, 6), rate * k * h), np.zeros((1, 6)), np.zeros(6), np.zeros(6))
        assert law.velocity[0, 0] == pytest.approx(rate * (1 - (tf / (tf + h)) ** k), rel=1e-12)


def test_current_limit_holds_the_armature_current():
    """With the limit on, the paper's armature current stays within the limit (plus the L/R transient)."""
    import mujoco

    limit = np.full(6, 1.0)
    episode = Episode(trajectory="circle", duration=0.3, start_on_path=True, current_limit=limit)
    model = episode.servo.model
    data = mujoco.MjData(model)
    from puma_env.episodes.servo import ServoLaw

    law = ServoLaw(episode.servo.settings, *(untuned_gains()[None, 6 * i: 6 * i + 6] * 3 for i in range(3)))
    mujoco.mj_setState(model, data, episode.servo.initial_state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    law.start(data.qpos[None].copy())
    peak = np.zeros(6)
    for k in range(episode.nsteps):
        data.ctrl[:] = law.command(data.qpos[None].copy(), data.qvel[None].copy(), episode.servo.q_ref[k],
                                   episode.servo.qd_ref[k])[0]
        mujoco.mj_step(model, data)
        peak = np.maximum(peak, np.abs(puma_env.armature_current(model, data)))
    assert np.all(peak <= 1.05 * limit)
    assert np.any(peak >= 0.95 * limit), "the limit must bind in this test"


def test_hardware_k0_and_box():
    k0 = untuned_gains("hardware")
    np.testing.assert_array_equal(k0, untuned_gains())
    lo, hi = gain_bounds("hardware")
    # kp1 of k0 is 403.15 V/rad (docs/episodes.md): the hardware box holds kp1 in [k0/30, 5·k0].
    assert lo[0] == pytest.approx(13.438, abs=1e-3) and hi[0] == pytest.approx(2015.75, abs=0.05)
    hardware = {"delay": True, "derivative_filter": HARDWARE["derivative_filter"]}
    assert np.all(max_sensitivity(k0, **hardware)[0] < HARDWARE["ms_bound"]), "k0 must satisfy the preset's own bound"


def test_hardware_box_contains_every_joint_loop_that_keeps_the_ms_bound():
    """At each upper face of kp, ki and kd, no joint loop keeps Ms <= 2, whatever its other two gains in the box
    (a 25 x 25 log grid): going up, the bound stops a tuner before a face does."""
    lo, hi = gain_bounds("hardware")
    hardware = {"delay": True, "derivative_filter": HARDWARE["derivative_filter"]}
    grid = np.linspace(0.0, 1.0, 25)
    for kind in range(3):
        others = [t for t in range(3) if t != kind]
        u1, u2 = (a.ravel() for a in np.meshgrid(grid, grid))
        gains = np.empty((u1.size, 18))
        gains[:, 6 * kind:6 * kind + 6] = hi[6 * kind:6 * kind + 6]
        for t, u in zip(others, (u1, u2), strict=True):
            sl = slice(6 * t, 6 * t + 6)
            gains[:, sl] = lo[sl] * (hi[sl] / lo[sl]) ** u[:, None]
        ms = max_sensitivity(gains, **hardware)
        assert np.all(ms > HARDWARE["ms_bound"]), f"{'kp ki kd'.split()[kind]} face: a feasible loop on it"


def test_max_sensitivity_against_python_control():
    """Ms and the closed loop's poles against the coupled arm built with python-control from the DH equations of
    motion (`reference.coupled_loop`): each joint's Ms the peak of the diagonal of its input sensitivity
    (I + K·P)⁻¹ on a dense sweep, the poles those of python-control's closed loop."""
    from reference import coupled_loop

    gains = _gains_near_k0(1, seed=2, spread=2.0)[0]
    h, tf = 1e-3, 2.5e-3
    omega = np.geomspace(1e-2, math.pi / h, 20000)
    expected = np.abs(coupled_loop.responses(gains, True, tf, omega)[0]).max(axis=1)
    np.testing.assert_allclose(max_sensitivity(gains, delay=True, derivative_filter=tf)[0], expected, rtol=1e-3)
    radius = np.abs(coupled_loop.input_sensitivity(gains, True, tf).poles()).max()
    assert np.abs(closed_loop_poles(gains, delay=True, derivative_filter=tf)[0]).max() == pytest.approx(radius,
                                                                                                      rel=1e-6)


def test_gains_that_break_the_bound_are_flagged_not_simulated():
    hi = gain_bounds("hardware")[1]
    episode = Episode(trajectory="circle", duration=0.3, preset="hardware")
    result = episode.run(np.stack([untuned_gains(), hi]))
    assert list(result.violated) == [False, True]
    assert np.isfinite(result.itse[0]) and np.isinf(result.itse[1]) and not result.diverged[1]
    assert np.isinf(result.isex_settled[1])


@pytest.mark.parametrize(("options", "message"), [
    ({"preset": "robot"}, "preset must be one of paper, hardware"),
    ({"disturbance_entry": "gearbox"}, "disturbance_entry must be one of joint, motor_shaft, armature_voltage"),
    ({"approach_time": 0.0005}, "approach_time must be a non-negative multiple"),
    ({"derivative_filter": -1.0}, "derivative_filter must be None or a time constant"),
    ({"current_limit": [1.0, 2.0]}, "current_limit must be positive amperes"),
    ({"ms_bound": 0.5}, "ms_bound must be None or a number above 1"),
])
def test_bad_options_name_the_value_and_what_is_allowed(options, message):
    with pytest.raises(ValueError, match=message):
        Episode(trajectory="circle", duration=0.2, **options)


def test_step_wise_batch_under_the_hardware_preset_scores_the_engines_itse():
    import gymnasium as gym

    env = gym.make("Puma560Track-v0", preset="hardware", ms_bound=None, disturbance=True, duration=0.4)
    env.reset(seed=0)
    done, info = False, {}
    while not done:
        _, _, terminated, truncated, info = env.step(np.zeros(18, dtype=np.float32))
        done = terminated or truncated
    engine = Episode(trajectory="circle", disturbance=True, duration=0.4, preset="hardware").run(untuned_gains())
    assert info["itse"] == pytest.approx(engine.itse[0], rel=1e-9)


def test_tune_searches_the_presets_box_from_its_k0(monkeypatch):
    from puma_env.reproduction import tuning

    seen = {}

    def fake_minimize(method, objective, box, *, x0, **kwargs):
        seen.update(box=box, x0=x0, preset=objective.episode.options.preset)
        raise RuntimeError("stop")

    monkeypatch.setattr(tuning, "minimize", fake_minimize)
    with pytest.raises(RuntimeError, match="stop"):
        tuning.tune("gps", "circle", preset="hardware", max_evals=10)
    lo, hi = gain_bounds("hardware")
    np.testing.assert_array_equal(seen["box"].lower, lo)
    np.testing.assert_array_equal(seen["box"].upper, hi)
    np.testing.assert_array_equal(seen["x0"], untuned_gains("hardware"))
    assert seen["preset"] == "hardware"


def test_render_episode_passes_the_preset_through(tmp_path):
    from puma_env.envs.video import render_episode

    info = render_episode(tmp_path / "hw.mp4", untuned_gains(), duration=0.1, width=64, height=48, fps=10,
                          preset="hardware")
    assert (tmp_path / "hw.mp4").stat().st_size > 0
    expected = Episode(trajectory="circle", duration=0.1, preset="hardware").run(untuned_gains())
    assert info["itse"] == pytest.approx(expected.itse[0], rel=1e-9)


def test_encoder_resolution_agrees_with_corkes_gear_ratios():
    """Counts per degree = counts per motor revolution x gear ratio / 360, with whole-number encoders.

    Gear ratios as Corke lists them (PARAMETERS.md): a second, independent check of the resolution table.
    """
    from puma_env.episodes.servo import COUNTS_PER_DEGREE

    corke_gears = np.array([62.6111, 107.815, 53.7063, 76.0364, 71.923, 76.686])
    counts_per_rev = COUNTS_PER_DEGREE * 360 / corke_gears
    np.testing.assert_allclose(counts_per_rev, [1000, 800, 1000, 1000, 1000, 500], rtol=2e-4)


def test_bound_violation_is_zero_inside_and_grows_through_the_stability_limit():
    """Along joint 1's kp: the violation is zero inside the bound and never falls moving out; joint 1's own
    margin rises continuously through the stability limit (its loop is the one that goes unstable)."""
    from puma_env.episodes.robustness import bound_margins, bound_violation

    hardware = {"delay": True, "derivative_filter": HARDWARE["derivative_filter"]}
    k0 = untuned_gains()
    assert bound_violation(k0, 2.0, **hardware)[0] == 0.0
    # kp of joint 1 alone across its stability limit (6.5-11·k0, see presets.BOX_FACTORS).
    scales = np.geomspace(1.0, 30.0, 400)
    gains = np.tile(k0, (len(scales), 1))
    gains[:, 0] *= scales
    v = bound_violation(gains, 2.0, **hardware)
    radius = np.abs(closed_loop_poles(gains, **hardware)).max(axis=1)
    assert np.all(np.diff(v) >= -1e-9), "moving further out never looks nearer to feasible"
    assert np.any(radius >= 1.0) and np.all(v[radius >= 1.0] > 0)
    own = bound_margins(gains, 2.0, **hardware)[:, 0]
    assert np.all(np.diff(own) >= -1e-9) and np.all(np.abs(np.diff(own)) < 0.05), "no jump at the stability limit"
    ms = max_sensitivity(gains, **hardware)[:, 0]
    np.testing.assert_array_equal(v > 0, ms > 2.0)


def test_tuning_objective_ranks_every_feasible_gain_set_first():
    from puma_env.reproduction.tuning import VIOLATION_SCORE, ITSEObjective

    hi = gain_bounds("hardware")[1]
    episode = Episode(trajectory="circle", duration=0.3, preset="hardware")
    scores = ITSEObjective(episode)(np.stack([untuned_gains(), hi, untuned_gains() * 3]))
    assert scores[0] == episode.run(untuned_gains()).itse[0]
    assert VIOLATION_SCORE < scores[2] < scores[1]
