"""The inverse-dynamics feedforward: its voltages against the paper's motor and Newton-Euler, its injection into
both runners against the plain-Python loops, what it does alone, and the hardware limits with it on."""

import numpy as np
import pytest
from amplifier_limits import assert_limits_bind_and_hold
from reference import dh_dynamics, paper_loop, servo_loop

from puma_env.episodes.engine import Episode, EpisodeOptions
from puma_env.episodes.gains import tuned_gains, untuned_gains
from puma_env.episodes.presets import AMPLIFIER_CURRENT_LIMIT
from puma_env.episodes.setup import EpisodeSetup
from puma_env.model import params

FF = "inverse_dynamics"


def _central(values, h):
    """d/dt of samples (n, 6) h apart: central differences inside, second-order one-sided at the ends."""
    n = len(values)
    out = []
    for k in range(n):
        if k == 0:
            out.append((-3 * values[0] + 4 * values[1] - values[2]) / (2 * h))
        elif k == n - 1:
            out.append((3 * values[-1] - 4 * values[-2] + values[-3]) / (2 * h))
        else:
            out.append((values[k + 1] - values[k - 1]) / (2 * h))
    return np.array(out)


def _paper_motor_voltages(reference):
    """The feedforward in plain Python: Newton-Euler torques on the DH table, the published friction, the
    paper's eqs. (2)-(5) per joint."""
    h = reference.timestep
    qdd = _central(reference.qd, h)
    voltages = np.empty_like(reference.q)
    currents = np.empty_like(reference.q)
    for k, (q, qd) in enumerate(zip(reference.q, reference.qd, strict=True)):
        tau = dh_dynamics.rne(q, qd, qdd[k])
        for j, m in enumerate(params.MOTORS):
            coulomb = m.Tc_pos if qd[j] > 0 else m.Tc_neg if qd[j] < 0 else (m.Tc_pos + m.Tc_neg) / 2
            joint_torque = tau[j] + m.B * m.N**2 * qd[j] + m.N * coulomb
            currents[k, j] = joint_torque / m.N / m.Km
    slope = _central(currents, h)
    for k, qd in enumerate(reference.qd):
        for j, m in enumerate(params.MOTORS):
            voltages[k, j] = m.Ke * m.N * qd[j] + m.R * currents[k, j] + m.L * slope[k, j]
    return voltages


@pytest.mark.parametrize("trajectory", ["circle", "butterfly"])
def test_feedforward_voltage_is_the_paper_motor_on_newton_euler_torques(trajectory):
    setup = EpisodeSetup(EpisodeOptions(trajectory=trajectory, duration=0.4, feedforward=FF))
    expected = _paper_motor_voltages(setup.reference)[:-1]
    scale = np.abs(expected).max(axis=0)
    assert np.all(scale > 0.5), "every joint needs volts on this path"
    np.testing.assert_allclose(setup.feedforward / scale, expected / scale, rtol=0, atol=1e-12)


def test_feedforward_is_the_nominal_models_whatever_the_plant():
    nominal = EpisodeSetup(EpisodeOptions(duration=0.2, feedforward=FF)).feedforward
    for plant in ({"payload": 2.5}, {"mass_scale": 1.2}, {"friction_scale": 0.8}):
        np.testing.assert_array_equal(EpisodeSetup(EpisodeOptions(duration=0.2, feedforward=FF, **plant)).feedforward,
                                      nominal)


def test_off_by_default():
    assert EpisodeOptions().feedforward is None
    assert EpisodeSetup(EpisodeOptions(duration=0.2)).feedforward is None
    assert EpisodeSetup(EpisodeOptions(duration=0.2, feedforward=FF)).feedforward.shape == (200, 6)


def test_unknown_feedforward_names_the_allowed_ones():
    with pytest.raises(ValueError, match=r"feedforward must be None or one of 'inverse_dynamics', got 'pd'"):
        EpisodeOptions(feedforward="pd")


@pytest.mark.parametrize("disturbance, limits", [(False, {}), (True, {}),
                                                 (True, {"voltage_limit": 12.0, "integral_limit": 0.05})])
def test_paper_engine_adds_the_feedforward_to_the_pid_voltage(disturbance, limits):
    """Before the voltage clamp: the plain-Python paper loop with the voltage added, to round-off."""
    episode = Episode(trajectory="circle", disturbance=disturbance, duration=0.8, feedforward=FF, **limits)
    gains = untuned_gains() * np.linspace(0.5, 2.0, 18)
    result = episode.run(gains)
    ref = paper_loop.run(gains, episode.reference, episode.disturbance_torque, feedforward=episode.setup.feedforward,
                         **limits)
    for name in ("itse", "isex", "isey"):
        assert getattr(result, name)[0] == pytest.approx(ref[name], rel=1e-9), name


@pytest.mark.parametrize("options, reference_options", [
    ({"start_on_path": True}, {"start_on_path": True}),
    ({"preset": "hardware", "ms_bound": None}, {"delay": True, "quantization": True, "derivative_filter": 2.5e-3,
                                                "voltage_limit": 40.0, "current_limit": AMPLIFIER_CURRENT_LIMIT,
                                                "anti_windup": True, "start_on_path": True}),
])
def test_servo_adds_the_feedforward_before_its_delay_and_limits(options, reference_options):
    episode = Episode(trajectory="butterfly", disturbance=True, duration=0.6, feedforward=FF, **options)
    gains = untuned_gains() * np.linspace(0.5, 2.0, 18)
    result = episode.run(gains)
    ref = servo_loop.run(gains, episode.reference, episode.disturbance_torque,
                         feedforward=episode.setup.feedforward, **reference_options)
    for name in ("itse", "isex", "isey"):
        assert getattr(result, name)[0] == pytest.approx(ref[name], rel=1e-9), name


@pytest.mark.parametrize("preset", ["paper", "hardware"])
@pytest.mark.parametrize("action_mode", ["gains", "residual"])
def test_gym_env_with_feedforward_scores_the_engines_itse(preset, action_mode):
    """A zero action (k0, or no residual over k0) with the feedforward scores the engine's k0 with it."""
    import gymnasium as gym

    options = {"trajectory": "circle", "disturbance": True, "duration": 0.3, "preset": preset, "feedforward": FF}
    env = gym.make("Puma560Track-v0", action_mode=action_mode, **options)
    env.reset(seed=0)
    done, info = False, {}
    while not done:
        _, _, terminated, truncated, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        done = terminated or truncated
    env.close()
    with Episode(**options) as episode:
        assert info["itse"] == pytest.approx(episode.run(untuned_gains(preset)).itse[0], rel=1e-9)


def test_feedforward_alone_tracks_the_path():
    """Exact model, no disturbance, start on the path, no limits: negligible PID gains and the feedforward
    track the circle with an ITSE about 1.5e-3 of the untuned PID's alone (docs/episodes.md: why it is not zero)."""
    options = {"trajectory": "circle", "start_on_path": True}
    k0 = untuned_gains()
    with Episode(**options) as pid_alone, Episode(feedforward=FF, **options) as with_ff:
        pid = pid_alone.run(k0)
        alone = with_ff.run(k0 * 1e-6)
        both = with_ff.run(k0)
    assert not (pid.diverged[0] or alone.diverged[0])
    assert alone.itse[0] < 3e-3 * pid.itse[0]
    assert np.all(alone.max_joint_error[0] < 2e-3), "within 2 mrad of the path everywhere"
    assert both.itse[0] < alone.itse[0], "the PID removes what the discretisation leaves"


def test_hardware_limits_hold_with_the_feedforward_on():
    """Voltage and armature current stay within the amplifier's limits (current: plus the L/R transient),
    and both limits bind on this path when they are tight."""
    voltage_limit, current_limit = 6.0, AMPLIFIER_CURRENT_LIMIT / 4
    episode = Episode(trajectory="butterfly", disturbance=True, duration=1.0, preset="hardware", feedforward=FF,
                      voltage_limit=voltage_limit, current_limit=current_limit)
    servo = episode.servo
    group = servo.group(untuned_gains()[None] * 3, servo.initial_state[None].copy())
    assert_limits_bind_and_hold(servo, group, voltage_limit, current_limit)


def test_ms_bound_ignores_the_feedforward():
    """The feedforward lies outside the loop: the same gain sets break the hardware preset's bound."""
    gains = untuned_gains() * np.geomspace(1, 40, 8)[:, None]
    with Episode(preset="hardware", duration=0.1) as plain, Episode(preset="hardware", duration=0.1,
                                                                   feedforward=FF) as with_ff:
        np.testing.assert_array_equal(plain.servo.violations(gains), with_ff.servo.violations(gains))


def test_evaluate_prints_the_scores_with_the_feedforward_beside_the_pids(capsys):
    from puma_env.cli import main

    main(["evaluate", "--gains", "untuned", "--feedforward", FF, "--trajectory", "circle", "--no-disturbance"])
    out = capsys.readouterr().out.splitlines()
    assert "ITSE PID" in out[1] and "ITSE +FF" in out[1]
    row = next(line for line in out if line.startswith("circle "))
    plain, with_ff, ratio = (float(v) for v in row.split()[1:4])
    with Episode(trajectory="circle", feedforward=FF) as episode:
        assert with_ff == pytest.approx(float(episode.run(untuned_gains()).itse[0]), rel=1e-5)
    with Episode(trajectory="circle") as episode:
        assert plain == pytest.approx(float(episode.run(untuned_gains()).itse[0]), rel=1e-5)  # the PID alone
    assert ratio == pytest.approx(with_ff / plain, rel=1e-2)


@pytest.mark.parametrize("command", ["tune", "evaluate", "render", "train", "reproduce"])
def test_every_command_takes_feedforward_and_names_the_choices(command):
    from puma_env.cli import build_parser

    parser = build_parser()
    required = {"tune": ["--method", "cma"], "evaluate": ["--gains", "untuned"]}.get(command, [])
    assert parser.parse_args([command, *required, "--feedforward", FF]).feedforward == FF
    assert parser.parse_args([command, *required]).feedforward is None
    with pytest.raises(SystemExit):
        parser.parse_args([command, *required, "--feedforward", "pd"])


def test_reproduce_reports_the_pid_beside_the_feedforward_and_computed_torque(tmp_path):
    import csv

    from puma_env.reproduction.protocol import Protocol
    from puma_env.reproduction.reproduce import reproduce

    tiny = Protocol("tiny", seeds=1, ga_generations=2, hybrid_generations=1, evals=30, video_size=(160, 120),
                    video_fps=5)
    out = tmp_path / "rep"
    rep = reproduce(out, protocol=tiny, quiet=True, videos=False, robustness=False, methods=("gps",))
    assert (out / "runs" / "cma-feedforward-seed0" / "gains.json").exists()
    text = (out / "REPORT.md").read_text()
    assert "## Beyond the paper: model-based control" in text and "Ms bound unchanged" in text
    rows = {(r["controller"], r["condition"]): r for r in csv.DictReader(open(out / "model_based.csv"))}
    assert (out / "runs" / "cma-computed-torque-seed0" / "gains.json").exists()
    assert len(rows) == 9 * 4
    observed = tuned_gains("paper", observer=True)
    with Episode(trajectory="butterfly", disturbance=True, feedforward=FF, observer="dob") as episode:
        expected = episode.run(observed).itse[0]
    assert float(rows["PID + feedforward + observer", "butterfly+D"]["itse"]) == pytest.approx(expected, rel=1e-12)
    with Episode(trajectory="butterfly", disturbance=True, feedforward=FF, observer="oracle") as episode:
        expected = episode.run(rep.gains["gps"][0]).itse[0]
    assert float(rows["oracle: best tuned PID + feedforward, D cancelled", "butterfly+D"]["itse"]) == pytest.approx(
        expected, rel=1e-12)
    with Episode(trajectory="butterfly", disturbance=True, controller="computed_torque") as episode:
        expected = episode.run(np.stack([np.r_[30.0, 50.0, 55.0, 60.0, 60.0, 60.0, np.ones(6)],
                                         rep.model_based["computed_torque_gains"]])).itse
    assert float(rows["untuned computed torque", "butterfly+D"]["itse"]) == pytest.approx(expected[0], rel=1e-12)
    assert float(rows["tuned computed torque", "butterfly+D"]["itse"]) == pytest.approx(expected[1], rel=1e-12)
    assert "computed torque" in text and "does not screen it" in text
    with Episode(trajectory="butterfly", disturbance=True, feedforward=FF) as episode:
        expected = episode.run(np.stack([untuned_gains(), rep.gains["gps"][0]])).itse
    assert float(rows["untuned PID + feedforward", "butterfly+D"]["itse"]) == pytest.approx(expected[0], rel=1e-12)
    assert float(rows["best tuned PID + feedforward", "butterfly+D"]["itse"]) == pytest.approx(expected[1], rel=1e-12)
    with Episode(trajectory="circle") as episode:
        assert float(rows["untuned PID", "circle"]["itse"]) == pytest.approx(episode.run(untuned_gains()).itse[0],
                                                                            rel=1e-5)


def test_render_takes_the_feedforward(tmp_path):
    from puma_env.envs.video import render_episode

    info = render_episode(tmp_path / "ff.mp4", untuned_gains(), "circle", duration=0.2, width=64, height=48, fps=5,
                          feedforward=FF)
    with Episode(trajectory="circle", duration=0.2, feedforward=FF) as episode:
        assert info["itse"] == pytest.approx(episode.run(untuned_gains()).itse[0], rel=1e-9)
