"""Puma560Track-v0: registration, the engine's score, the vector form, conformance, rendering."""

import copy
import os
import pickle
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import imageio
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import puma_env
from puma_env.envs.view import SCENE_SHARE
from puma_env.episodes.gains import gain_bounds, untuned_gains
from puma_env.episodes.tracking import DIVERGENCE_PENALTY


def _run(env, action):
    env.reset(seed=0)
    total, steps = 0.0, 0
    while True:
        _, reward, terminated, truncated, info = env.step(action)
        total += reward
        steps += 1
        if terminated or truncated:
            return total, steps, info, terminated


def test_make_without_prior_import_registers_the_environment():
    code = "import gymnasium as gym; env = gym.make('puma_env:Puma560Track-v0'); print(env.observation_space.shape)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "(37,)"


@pytest.mark.parametrize(("trajectory", "disturbance"), [("circle", False), ("circle", True), ("butterfly", True)])
def test_constant_gains_action_scores_the_engines_itse(trajectory, disturbance):
    action = np.linspace(-0.6, 0.8, 18).astype(np.float32)
    env = gym.make("Puma560Track-v0", trajectory=trajectory, disturbance=disturbance)
    total, steps, info, terminated = _run(env, action)
    gains = untuned_gains() * 3.0 ** action.astype(float)   # the paper's box, [k0/3, 3·k0]
    engine = puma_env.evaluate(gains, trajectory, disturbance)
    assert not terminated
    assert steps == int(np.ceil(engine.nsteps / 10))
    assert -total == pytest.approx(engine.itse[0], rel=1e-9)
    assert info["itse"] == pytest.approx(engine.itse[0], rel=1e-9)
    assert info["isex"] == pytest.approx(engine.isex[0], rel=1e-9)
    assert info["isey"] == pytest.approx(engine.isey[0], rel=1e-9)


def test_gains_actions_span_the_hardware_box_from_k0_to_either_face():
    from puma_env.episodes.tracking import TrackingBatch

    batch = TrackingBatch(3, preset="hardware", duration=0.05)
    try:
        gains = batch.gains_of(np.repeat([[-1.0], [0.0], [1.0]], 18, axis=1))
    finally:
        batch.close()
    lower, upper = gain_bounds("hardware")
    np.testing.assert_allclose(gains, [lower, untuned_gains(), upper], rtol=1e-12)
    # kp up to 5·k0, ki up to 200·k0, kd up to 20·k0; all down to k0/30
    np.testing.assert_allclose(upper / untuned_gains(), np.repeat([5.0, 200.0, 20.0], 6), rtol=1e-12)
    np.testing.assert_allclose(untuned_gains() / lower, 30.0, rtol=1e-12)


def test_zero_residual_equals_the_pid_at_fixed_gains():
    gains_env = gym.make("Puma560Track-v0", duration=0.5)
    residual_env = gym.make("Puma560Track-v0", action_mode="residual", duration=0.5)
    assert _run(gains_env, np.zeros(18, np.float32))[0] == pytest.approx(
        _run(residual_env, np.zeros(6, np.float32))[0], rel=1e-12)


def test_voltage_mode_drives_the_motors_directly():
    env = gym.make("Puma560Track-v0", action_mode="voltage", duration=0.3)
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(np.array([0.5, 0, 0, 0, 0, 0], np.float32))
    assert obs[6] > 0.05, "joint 1 spins up under +20 V"
    assert abs(obs[7]) > 0 and obs[8] != 0, "gravity pulls the unpowered arm"


def test_vector_env_equals_single_envs_with_changing_actions_and_autoreset():
    n, steps = 3, 14
    options = {"duration": 0.1, "disturbance": True, "initial_noise": 0.05}
    vec = gym.make_vec("Puma560Track-v0", num_envs=n, vectorization_mode="vector_entry_point", **options)
    singles = [gym.make("Puma560Track-v0", **options) for _ in range(n)]
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.2, 1.2, size=(steps, n, 18)).astype(np.float32)
    obs_v, _ = vec.reset(seed=10)
    obs_s = [env.reset(seed=10 + i)[0] for i, env in enumerate(singles)]
    np.testing.assert_array_equal(obs_v, np.stack(obs_s))
    done = [False] * n
    crossed = False
    for k in range(steps):
        obs_v, rew_v, term_v, trunc_v, info_v = vec.step(actions[k])
        for i, env in enumerate(singles):
            if done[i]:  # next-step autoreset: the vector env resets this one now
                obs, _ = env.reset()
                reward, term, trunc = 0.0, False, False
            else:
                obs, reward, term, trunc, _ = env.step(actions[k, i])
            done[i] = term or trunc
            crossed |= done[i]
            np.testing.assert_array_equal(obs_v[i], obs)
            assert rew_v[i] == reward and term_v[i] == term and trunc_v[i] == trunc
    assert crossed, "the test must cross an episode boundary"
    assert info_v["itse"].shape == (n,) and info_v["tool_position"].shape == (n, 3)


def test_gymnasium_env_checker():
    check_env(gym.make("Puma560Track-v0", duration=0.2).unwrapped)
    check_env(gym.make("Puma560Track-v0", duration=0.2, action_mode="voltage").unwrapped)


def test_stable_baselines3_env_checker():
    sb3 = pytest.importorskip("stable_baselines3", reason="the 'rl' extra is not installed")
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    assert sb3.__version__
    sb3_check_env(gym.make("Puma560Track-v0", duration=0.2).unwrapped)


def test_seeding_follows_gymnasium_rules():
    env = gym.make("Puma560Track-v0", initial_noise=0.1, duration=0.1)
    a, _ = env.reset(seed=3)
    b, _ = env.reset(seed=3)
    c, _ = env.reset(seed=4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    quiet = gym.make("Puma560Track-v0", duration=0.1)
    np.testing.assert_array_equal(quiet.reset(seed=1)[0], quiet.reset(seed=2)[0])


def test_bad_actions_raise_and_out_of_range_actions_are_clipped():
    env = gym.make("Puma560Track-v0", duration=0.1).unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full(18, np.nan))
    with pytest.raises(ValueError, match=r"action must have shape \(18,\) for action_mode .gains., got \(6,\)"):
        env.step(np.zeros(6))
    clipped = gym.make("Puma560Track-v0", duration=0.1)
    clipped.reset(seed=0)
    env.reset(seed=0)
    assert env.step(np.full(18, 5.0))[1] == clipped.step(np.ones(18))[1]


def test_divergence_terminates_with_the_documented_penalty():
    env = gym.make("Puma560Track-v0", action_mode="voltage", voltage_scale=1e7, duration=1.0)
    total, _, info, terminated = _run(env, np.ones(6, np.float32))
    assert terminated and info["diverged"]
    assert total <= -DIVERGENCE_PENALTY


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"action_mode": "torque"}, "action_mode must be one of gains, voltage, residual"),
    ({"control_dt": 0.0025}, "control_dt must be a positive multiple"),
    ({"trajectory": "square"}, "unknown trajectory 'square'"),
    ({"render_mode": "ascii"}, "render_mode must be one of"),
    ({"width": 5000, "render_mode": "rgb_array"}, "width and height must lie in"),
])
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("Puma560Track-v0", **kwargs)


def _frame_at(q, **options):
    env = gym.make("Puma560Track-v0", render_mode="rgb_array", width=320, height=240, duration=0.2, initial_q=q,
                   camera="workspace", **options)
    env.reset(seed=0)
    frame = env.render()
    env.close()
    return frame


def _changed_pixels(a, b):
    """Fraction of pixels whose colour differs by more than 30 levels in some channel."""
    return float(np.mean(np.abs(a.astype(int) - b.astype(int)).max(axis=2) > 30))


def test_rgb_array_rendering_draws_the_arm():
    """Sky and floor alone look the same in every pose: a large part of the 3D view (the frame's top 55 %, the
    arm drawn translucent) must follow the arm."""
    zero = _frame_at(np.zeros(6))
    assert zero.shape == (240, 320, 3) and zero.dtype == np.uint8
    np.testing.assert_array_equal(_frame_at(np.zeros(6)), zero)
    ready = _frame_at(puma_env.params.NAMED_POSES["qr"])
    scene = slice(None, round(240 * SCENE_SHARE))
    assert _changed_pixels(zero[scene], ready[scene]) > 0.03


def test_import_sets_no_environment_variable_and_renders_headless():
    """No MUJOCO_GL and no display: `import puma_env` writes nothing to os.environ, and rendering still works."""
    code = ("import os; before = dict(os.environ)\n"
            "import numpy as np, gymnasium as gym, puma_env\n"
            "assert dict(os.environ) == before, set(os.environ.items()) ^ set(before.items())\n"
            "from puma_env.envs.render import gl_backend; assert gl_backend() == 'egl'\n"
            "env = gym.make('Puma560Track-v0', render_mode='rgb_array', width=64, height=48, duration=0.1)\n"
            "env.reset(seed=0); frame = env.render(); env.close(); print(frame.shape)\n")
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY",
                                                              "WAYLAND_DISPLAY")}
    env["PYTHONPATH"] = str(Path(puma_env.__file__).parents[1])
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "(48, 64, 3)"


def test_unknown_gl_backend_is_named(monkeypatch):
    from puma_env.envs.render import gl_backend

    monkeypatch.setenv("MUJOCO_GL", "vulkan")
    with pytest.raises(ValueError, match=r"MUJOCO_GL must be one of egl, osmesa, glfw, cgl, wgl .* got 'vulkan'"):
        gl_backend()


def _play(env, actions):
    out = []
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        out.append((obs, reward, terminated, truncated, info["itse"], info["tool_position"]))
    return out


def _assert_same_play(a, b):
    for x, y in zip(a, b, strict=True):
        for u, v in zip(x, y, strict=True):
            np.testing.assert_array_equal(u, v)


@pytest.mark.parametrize(("action_mode", "size"), [("gains", 18), ("residual", 6)])
@pytest.mark.parametrize("copier", [copy.deepcopy, lambda env: pickle.loads(pickle.dumps(env))],
                         ids=["deepcopy", "pickle"])
def test_environment_copies_continue_exactly_as_the_original(copier, action_mode, size):
    """Mid-episode, after changing actions: the copy steps to the same observations, rewards and infos."""
    env = gym.make("Puma560Track-v0", action_mode=action_mode, disturbance=True, initial_noise=0.05, duration=0.3,
                   render_mode="rgb_array", width=64, height=48)
    rng = np.random.default_rng(5)
    actions = rng.uniform(-1, 1, size=(12, size)).astype(np.float32)
    env.reset(seed=7)
    _play(env, actions[:6])
    env.render()  # a live GL context is not copied
    twin = copier(env)
    held = np.repeat(actions[5:6], 6, axis=0)  # the last action, held: the copy's PIDs must already run at it
    _assert_same_play(_play(env, held), _play(twin, held))
    assert twin.render().shape == (48, 64, 3)
    fresh = copier(env)
    first, _ = env.reset(seed=3)
    again, _ = fresh.reset(seed=3)
    np.testing.assert_array_equal(first, again)
    _assert_same_play(_play(env, actions), _play(fresh, actions))
    for e in (env, twin, fresh):
        e.close()


@pytest.mark.parametrize("copier", [copy.deepcopy, lambda env: pickle.loads(pickle.dumps(env))],
                         ids=["deepcopy", "pickle"])
def test_vector_environment_copies_continue_exactly_as_the_original(copier):
    vec = gym.make_vec("Puma560Track-v0", num_envs=3, vectorization_mode="vector_entry_point", duration=0.05,
                       initial_noise=0.05, nthread=2)
    actions = np.random.default_rng(6).uniform(-1, 1, size=(9, 3, 18)).astype(np.float32)
    vec.reset(seed=1)
    for a in actions[:4]:
        vec.step(a)
    twin = copier(vec)
    for a in actions[4:]:  # crosses the end of the 5-step episodes: the autoreset and the reset draws carry over
        for x, y in zip(vec.step(a), twin.step(a), strict=True):
            if isinstance(x, dict):
                for key in x:
                    np.testing.assert_array_equal(x[key], y[key], err_msg=key)
            else:
                np.testing.assert_array_equal(x, y)
    vec.close()
    twin.close()


def test_render_command_writes_a_decodable_mp4(tmp_path):
    out = tmp_path / "episode.mp4"
    done = subprocess.run([sys.executable, "-m", "puma_env.cli", "render", "--compare", "untuned,table1",
                           "--trajectory", "circle", "--disturbance", "--width", "160", "--height", "120", "--fps", "5",
                           "--out", str(out)], check=True, capture_output=True, text=True)
    assert "untuned, paper preset: ITSE" in done.stdout and "table1, paper preset: ITSE" in done.stdout
    with imageio.get_reader(out) as reader:
        frames = [frame for frame in reader]  # list(reader) fails: the reader reports an infinite length
    assert len(frames) == 1 + int(np.ceil(np.pi * 5 - 1e-9))
    assert frames[0].shape == (120, 2 * 160, 3), "two controllers side by side"
    for side in (slice(None, 160), slice(160, None)):
        assert _changed_pixels(frames[0][:, side], frames[-1][:, side]) > 0.01, "the arm moves through the frames"
