"""The fast episode engine is the paper's controller: it equals the plain-Python loop."""

import logging
import os
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
from reference import paper_loop

import puma_env
from puma_env.episodes import hardware
from puma_env.episodes.engine import Episode, evaluate, trace
from puma_env.episodes.gains import gain_bounds, untuned_gains
from puma_env.episodes.pid import controller_settings, set_model_gains
from puma_env.model.kinematics import fkine


def _random_gains(n, seed):
    lo, hi = gain_bounds()
    rng = np.random.default_rng(seed)
    return np.exp(rng.uniform(np.log(lo), np.log(hi), size=(n, 18)))


@pytest.mark.parametrize(("trajectory", "disturbance", "seed"), [
    ("circle", False, 11), ("circle", True, 12), ("butterfly", False, 13), ("butterfly", True, 14)])
def test_engine_equals_plain_python_paper_loop(trajectory, disturbance, seed):
    gains = _random_gains(2, seed=seed)
    episode = Episode(trajectory=trajectory, disturbance=disturbance)
    result = episode.run(gains)
    assert not result.diverged.any()
    for i, g in enumerate(gains):
        ref = paper_loop.run(g, episode.reference, episode.disturbance_torque)
        assert result.itse[i] == pytest.approx(ref["itse"], rel=1e-9)
        np.testing.assert_allclose(result.itse_per_joint[i], ref["itse_per_joint"], rtol=1e-9)
        assert result.isex[i] == pytest.approx(ref["isex"], rel=1e-9)
        assert result.isey[i] == pytest.approx(ref["isey"], rel=1e-9)


def test_engine_equals_paper_loop_with_voltage_and_integral_limits():
    gains = untuned_gains()
    episode = Episode(trajectory="circle", duration=1.0, voltage_limit=40.0, integral_limit=0.002)
    result = episode.run(gains)
    ref = paper_loop.run(gains, episode.reference, episode.disturbance_torque,
                         voltage_limit=40.0, integral_limit=0.002)
    assert result.itse[0] == pytest.approx(ref["itse"], rel=1e-9)
    free = Episode(trajectory="circle", duration=1.0).run(gains)
    assert abs(free.itse[0] - result.itse[0]) > 1e-3 * free.itse[0], "the limits must bind in this test"


def test_results_are_bit_identical_across_thread_counts():
    gains = _random_gains(5, seed=3)
    episode = Episode(trajectory="butterfly", disturbance=True, duration=1.5)
    one = episode.run(gains, nthread=1)
    two = episode.run(gains, nthread=2)
    again = episode.run(gains, nthread=2)
    for field in ("itse", "itse_per_joint", "ise", "isex", "isey", "max_joint_error", "max_cartesian_error"):
        np.testing.assert_array_equal(getattr(one, field), getattr(two, field))
        np.testing.assert_array_equal(getattr(two, field), getattr(again, field))


def test_chunk_size_changes_only_the_summation_order(monkeypatch):
    """The simulation is chunk-independent (no warm start); only the scores' sums regroup."""
    gains = _random_gains(3, seed=8)
    episode = Episode(trajectory="circle", disturbance=True, duration=1.5)
    whole = episode.run(gains)
    monkeypatch.setattr(hardware, "SCORE_CHUNK", 137)
    chunked = episode.run(gains)
    np.testing.assert_allclose(chunked.itse, whole.itse, rtol=1e-13)
    np.testing.assert_array_equal(chunked.max_joint_error, whole.max_joint_error)


def test_each_episode_is_independent_of_its_batch():
    gains = _random_gains(4, seed=4)
    episode = Episode(trajectory="circle", duration=1.0)
    batch = episode.run(gains)
    for i, g in enumerate(gains):
        assert episode.run(g).itse[0] == batch.itse[i]


def test_set_model_gains_equals_the_compiled_controller():
    gains = _random_gains(1, seed=5)[0]
    compiled = puma_env.load_model(inputs="pid", controller=controller_settings(gains, 30.0, 0.1)[0])
    rewritten = puma_env.load_model(inputs="pid", controller=controller_settings(untuned_gains())[0])
    set_model_gains(rewritten, controller_settings(gains, 30.0, 0.1)[0])
    np.testing.assert_array_equal(compiled.actuator_gainprm, rewritten.actuator_gainprm)
    np.testing.assert_array_equal(compiled.actuator_dynprm, rewritten.actuator_dynprm)
    np.testing.assert_array_equal(compiled.actuator_biasprm, rewritten.actuator_biasprm)


def test_unstable_gains_are_flagged_not_raised_and_do_not_disturb_the_batch():
    good = untuned_gains()
    wild = good * np.r_[np.full(6, 1e4), np.full(6, 1e4), np.full(6, 1e-3)]
    episode = Episode(trajectory="circle", duration=1.0)
    result = episode.run(np.stack([good, wild, good]))
    assert list(result.diverged) == [False, True, False]
    assert np.isinf(result.itse[1]) and np.isinf(result.isex[1])
    assert result.itse[0] == result.itse[2] == episode.run(good).itse[0]


def test_result_shapes_and_step_count():
    result = evaluate(_random_gains(3, seed=6), "circle", duration=0.2)
    assert result.nsteps == 200
    assert result.itse.shape == result.isex.shape == result.isey.shape == result.diverged.shape == (3,)
    assert result.max_joint_error.shape == (3, 6)
    assert result.itse_integral == pytest.approx(result.itse * 1e-3)


@pytest.mark.parametrize(("gains", "match"), [
    (np.ones(17), r"shape \(18,\) or \(n, 18\)"),
    (np.ones((2, 3, 18)), r"shape \(18,\) or \(n, 18\)"),
    (np.r_[np.nan, np.ones(17)], "finite: gain set 0 has kp1 = nan"),
    (np.r_[np.ones(7), np.inf, np.ones(10)], "finite: gain set 0 has ki2 = inf"),
    (np.r_[np.ones(12), -1.0, np.ones(5)], "positive: gain set 0 has kd1 = -1.0"),
    (np.r_[np.ones(5), 0.0, np.ones(12)], "positive: gain set 0 has kp6 = 0.0"),
])
def test_bad_gains_are_rejected_with_the_offending_value(gains, match):
    with pytest.raises(ValueError, match=match):
        evaluate(gains, "circle", duration=0.01)


def test_unknown_trajectory_lists_the_valid_ones():
    with pytest.raises(ValueError, match="unknown trajectory 'square'; valid names: circle, butterfly"):
        evaluate(untuned_gains(), "square")


def test_engine_model_is_the_asset():
    """The engine simulates the same physics as the asset."""
    asset = mujoco.MjModel.from_xml_path(str(puma_env.model.load.ASSET_PATH))
    pid = Episode(trajectory="circle", duration=0.01).base_model
    for field in ("body_mass", "body_inertia", "dof_armature", "dof_damping", "dof_frictionloss", "jnt_range",
                  "actuator_gear", "actuator_biasprm"):
        np.testing.assert_array_equal(getattr(asset, field), getattr(pid, field), err_msg=field)


def _matches_paper_loop(episode, gains, torques, **loop_options):
    """The engine's scores of one gain set equal the plain-Python loop's with the same options."""
    result = episode.run(gains)
    ref = paper_loop.run(gains, episode.reference, torques, **loop_options)
    assert not result.diverged[0]
    assert result.itse[0] == pytest.approx(ref["itse"], rel=1e-9)
    assert result.isex[0] == pytest.approx(ref["isex"], rel=1e-9)
    return result.itse[0]


NO_TORQUE = np.zeros((1000, 6))
"""No disturbance over the 1 s episodes below."""


def test_initial_q_starts_the_episode_there():
    q0 = np.array([0.2, 0.5, -0.4, 0.3, 0.6, -0.2])
    gains = _random_gains(1, seed=21)[0]
    with Episode(trajectory="circle", duration=1.0, initial_q=q0) as episode:
        np.testing.assert_array_equal(episode.initial_state[1:7], q0)
        moved = _matches_paper_loop(episode, gains, NO_TORQUE, initial_q=q0)
    with Episode(trajectory="circle", duration=1.0) as at_zero:
        assert abs(at_zero.run(gains).itse[0] - moved) > 0.01 * moved, "the start pose must matter here"


@pytest.mark.parametrize("initial_q", [np.zeros(5), [0, 0, np.nan, 0, 0, 0]])
def test_bad_initial_q_is_rejected(initial_q):
    with pytest.raises(ValueError, match="initial_q must be 6 finite joint angles"):
        Episode(trajectory="circle", duration=0.01, initial_q=initial_q)


def test_disturbance_joints_select_which_joints_feel_the_torque():
    """D(t) on joint 2 only (0-based index 1): the loop is given that torque column by hand."""
    gains = _random_gains(1, seed=22)[0]
    with Episode(trajectory="circle", duration=1.0, disturbance=True, disturbance_joints=(1,)) as episode:
        t = episode.reference.t[:-1]
        torques = np.zeros((len(t), 6))
        torques[:, 1] = 7.5 * np.sin(4.3575 * t) + 3.5 * np.sin(9.825 * t) + 3.5 * np.sin(2.7075 * t) - 4.5
        one_joint = _matches_paper_loop(episode, gains, torques)
    with Episode(trajectory="circle", duration=1.0, disturbance=True) as everywhere:
        assert abs(everywhere.run(gains).itse[0] - one_joint) > 1e-3 * one_joint, "the joints must matter here"


@pytest.mark.parametrize("options", [
    {"payload": 2.5},
    {"inductance": False},
    {"mass_scale": 1.2, "friction_scale": 0.8},
    {"friction": False},
])
def test_model_options_reach_the_engines_model(options):
    """Each model option changes the episode, exactly as it changes the plain loop's voltage-driven model."""
    gains = _random_gains(1, seed=23)[0]
    with Episode(trajectory="circle", duration=1.0, **options) as episode:
        changed = _matches_paper_loop(episode, gains, NO_TORQUE, **options)
    with Episode(trajectory="circle", duration=1.0) as default:
        assert abs(default.run(gains).itse[0] - changed) > 1e-4 * changed, f"{options} must change the ITSE"


def test_options_instance_and_keywords_build_the_same_episode():
    options = puma_env.EpisodeOptions(trajectory="butterfly", duration=0.3, payload=1.0)
    gains = _random_gains(2, seed=24)
    with Episode(options) as from_instance, Episode(trajectory="butterfly", duration=0.3, payload=1.0) as from_kw:
        np.testing.assert_array_equal(from_instance.run(gains).itse, from_kw.run(gains).itse)
    with Episode(options, payload=0.0) as overridden:
        assert overridden.options.payload == 0.0 and overridden.options.trajectory == "butterfly"


def test_unknown_option_is_refused():
    with pytest.raises(TypeError, match="paylaod"):
        Episode(trajectory="circle", paylaod=2.5)


def test_a_closed_episode_refuses_to_run():
    with Episode(trajectory="circle", duration=0.05) as episode:
        episode.run(untuned_gains())
    with pytest.raises(RuntimeError, match="closed"):
        episode.run(untuned_gains())
    episode.close()


def test_trace_is_the_plain_loops_trajectory():
    gains = _random_gains(1, seed=25)[0]
    q0 = np.array([0.1, 0.3, -0.2, 0.0, 0.4, 0.1])
    with Episode(trajectory="butterfly", disturbance=True, duration=0.8, initial_q=q0) as episode:
        tr = trace(episode, gains)
        ref = paper_loop.run(gains, episode.reference, episode.disturbance_torque, initial_q=q0)
        itse = episode.run(gains).itse[0]
    n = len(ref["q"])
    assert tr.t.shape == (n + 1,) and tr.t[0] == 0.0 and tr.t[-1] == pytest.approx(n * 1e-3)
    np.testing.assert_array_equal(tr.q[0], q0)
    np.testing.assert_allclose(tr.q[1:], ref["q"], rtol=0, atol=1e-10)
    np.testing.assert_allclose(tr.tool, fkine(tr.q)[:, :3, 3], rtol=0, atol=1e-12)
    assert np.sum((tr.q_ref - tr.q) ** 2 * tr.t[:, None] ** 2) == pytest.approx(itse, rel=1e-9)
    assert np.sum((tr.tool_ref[1:, 0] - tr.tool[1:, 0]) ** 2) == pytest.approx(ref["isex"], rel=1e-9)


DIVERGING = (
    "import numpy as np, gymnasium as gym, puma_env\n"
    "from puma_env.episodes.gains import untuned_gains\n"
    "wild = untuned_gains() * np.r_[np.full(12, 1e4), np.full(6, 1e-3)]\n"
    "assert puma_env.evaluate(np.stack([wild, wild]), 'circle', duration=0.2, nthread=2).diverged.all()\n"
    "env = gym.make_vec('Puma560Track-v0', num_envs=2, vectorization_mode='vector_entry_point', nthread=2,\n"
    "                   action_mode='voltage', voltage_scale=1e7, duration=0.2)\n"
    "env.reset(seed=0)\n"
    "assert env.step(np.ones((2, 6)))[2].all()\n"
)


def test_diverging_candidates_leave_no_file_in_the_working_directory(tmp_path):
    """MuJoCo's divergence warnings go to logging at DEBUG, not to MUJOCO_LOG.TXT or stderr."""
    out = subprocess.run([sys.executable, "-c", DIVERGING], cwd=tmp_path, capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": str(Path(puma_env.__file__).parents[1])})
    assert out.returncode == 0, out.stderr
    assert list(tmp_path.iterdir()) == []
    assert "Nan, Inf or huge value" not in out.stderr + out.stdout


def test_mujoco_warnings_are_logged_at_debug(caplog):
    wild = untuned_gains() * np.r_[np.full(12, 1e4), np.full(6, 1e-3)]
    with caplog.at_level(logging.DEBUG, logger="puma_env.mujoco"):
        assert evaluate(wild, "circle", duration=0.2).diverged[0]
    records = [r for r in caplog.records if r.name == "puma_env.mujoco"]
    assert records and all(r.levelno == logging.DEBUG for r in records)
    assert "Nan, Inf or huge value" in records[0].getMessage()


def test_the_on_board_pid_of_the_model_is_the_papers_loop():
    """`load_model(inputs="pid")` keeps the paper's PID as the dcmotor's on-board controller (for plain MuJoCo):
    stepped by mujoco.rollout with its setpoints, one MuJoCo Euler step per sample (the dcmotor's own stepping,
    actearly on), it equals the paper's loop stepped the same way in plain Python."""
    import mujoco
    from mujoco import rollout

    from puma_env.episodes.pid import setpoint_controls
    from puma_env.episodes.setup import CONTROL_SPEC
    from puma_env.model.options import LEGACY_STEPPING

    gains = _random_gains(1, seed=31)[0]
    with Episode(trajectory="circle", duration=0.6) as episode:
        reference = episode.reference
    model = puma_env.load_model(inputs="pid", controller=controller_settings(gains)[0], **LEGACY_STEPPING)
    controls = np.concatenate([setpoint_controls(reference.q[:-1], reference.qd[:-1], None),
                               np.zeros((reference.nsteps, 6))], axis=1)[None]
    data = mujoco.MjData(model)
    state = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    kept, _ = rollout.rollout(model, data, state[None], controls, control_spec=CONTROL_SPEC)
    ref = paper_loop.run(gains, reference, np.zeros((reference.nsteps, 6)), **LEGACY_STEPPING)
    np.testing.assert_allclose(kept[0][:, 1:7], ref["q"], rtol=0, atol=1e-9)
