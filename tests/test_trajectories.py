"""Paths, their joint references, feasibility checks and the documented default margins."""

import mujoco
import numpy as np
import pytest

from puma_env import load_model
from puma_env.episodes.trajectories import (
    DEFAULT_CONFIG,
    DEFAULT_ROTATION,
    butterfly_xy,
    circle_xy,
    joint_reference,
    tool_rotation,
)
from puma_env.model import params
from puma_env.model.kinematics import arm_config, fkine

A2, A3, D4 = params.A[1], params.A[2], params.D[3]


@pytest.mark.parametrize("name", ["circle", "butterfly"])
def test_reference_reproduces_the_path_and_orientation(name):
    ref = joint_reference(name)
    T = fkine(ref.q)
    xy = (circle_xy if name == "circle" else butterfly_xy)(ref.t)
    np.testing.assert_allclose(T[:, :2, 3], xy, atol=1e-12)
    np.testing.assert_allclose(T[:, 2, 3], 0.15, atol=1e-12)
    np.testing.assert_allclose(T[:, :3, :3], np.broadcast_to(DEFAULT_ROTATION, T[:, :3, :3].shape), atol=1e-12)
    k = arm_config(ref.q)
    assert all(np.all(ki == ci) for ki, ci in zip(k, DEFAULT_CONFIG, strict=True))


@pytest.mark.parametrize("name", ["circle", "butterfly"])
def test_default_paths_keep_the_documented_margins(name):
    q = joint_reference(name).q
    margin = np.minimum(q - params.QMIN, params.QMAX - q).min()
    assert np.rad2deg(margin) >= 27
    assert np.abs(np.sin(q[:, 4])).min() >= 0.6
    q23 = q[:, 1] + q[:, 2]
    reach = A2 * np.cos(q[:, 1]) + A3 * np.cos(q23) - D4 * np.sin(q23)
    assert np.abs(reach).min() >= 0.15
    elbow = np.abs(np.arcsin(np.sin(q[:, 2] + np.arctan2(D4, A3))))
    assert np.rad2deg(elbow).min() >= 72
    assert np.abs(np.diff(q, axis=0)).max() < 0.01, "continuous: no branch jumps"


def test_velocity_reference_moves_the_tool_along_the_path():
    """J(q)·q̇_ref is the path's analytic velocity, with no rotation (MuJoCo's site Jacobian)."""
    ref = joint_reference("circle")
    model = load_model()
    data = mujoco.MjData(model)
    jacp, jacr = np.zeros((3, 6)), np.zeros((3, 6))
    for k in range(0, ref.nsteps, 97):
        data.qpos[:] = ref.q[k]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_jacSite(model, data, jacp, jacr, model.site("tool").id)
        t = ref.t[k]
        np.testing.assert_allclose(jacp @ ref.qd[k], [-0.3 * np.sin(2 * t), 0.3 * np.cos(2 * t), 0], atol=1e-8)
        np.testing.assert_allclose(jacr @ ref.qd[k], 0, atol=1e-8)


def test_durations_and_sampling():
    assert joint_reference("circle").nsteps == round(np.pi / 1e-3)
    assert joint_reference("butterfly").nsteps == round(2 * np.pi / 1e-3)
    assert joint_reference("circle", duration=0.5).nsteps == 500


def test_the_episode_opens_with_a_step():
    q0 = joint_reference("circle").q[0]
    assert np.abs(q0).max() > 1.0  # the arm starts at q = 0, the reference does not


def test_callable_and_sampled_trajectories():
    def line(t):
        return np.column_stack([0.40 + 0.05 * t, 0.2 + 0 * t, 0.15 + 0 * t])

    ref = joint_reference(line, duration=1.0)
    np.testing.assert_allclose(fkine(ref.q)[:, :3, 3], line(ref.t), atol=1e-12)
    sampled = joint_reference(line(ref.t))
    np.testing.assert_allclose(sampled.q, ref.q, atol=1e-12)
    np.testing.assert_allclose(sampled.qd[1:-1], ref.qd[1:-1], atol=1e-7)
    poses = fkine(ref.q)
    np.testing.assert_allclose(joint_reference(poses).q, ref.q, atol=1e-12)


def test_unreachable_point_names_its_time_and_reason():
    def away(t):
        return np.column_stack([0.4 + t, 0.2 + 0 * t, 0.15 + 0 * t])

    with pytest.raises(ValueError, match=r"infeasible at t = 0\.3[0-9]* s: out of reach"):
        joint_reference(away, duration=1.0)


def test_path_beyond_joint_limits_names_its_time_and_the_joint():
    with pytest.raises(ValueError, match=r"infeasible at t = \d+\.\d{3} s: .*joint3 outside the joint limits"):
        joint_reference("circle", height=0.45)


def test_jump_through_a_configuration_boundary_is_rejected():
    def across(t):  # passes over the joint-1 axis: the shoulder flips from one side to the other
        return np.column_stack([0.5 - t, 0.3 + 0 * t, 0.15 + 0 * t])

    with pytest.raises(ValueError, match=r"infeasible at t = .* (jumps|unreachable|out of reach|limits)"):
        joint_reference(across, duration=1.0)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"trajectory": "square"}, "unknown trajectory 'square'; valid names: circle, butterfly"),
    ({"trajectory": lambda t: t}, "duration is required"),
    ({"trajectory": "circle", "duration": -1.0}, "duration must be"),
    ({"trajectory": "circle", "timestep": 0.0}, "timestep must be"),
    ({"trajectory": np.zeros((5, 2))}, r"positions \(n, 3\), poses \(n, 4, 4\) or joint angles \(n, 6\)"),
])
def test_bad_trajectory_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        joint_reference(**kwargs)


def test_tool_rotation_is_a_rotation_pointing_where_asked():
    R = tool_rotation(0.3, -0.7)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-15)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 2], [np.cos(-0.7) * np.cos(0.3), np.cos(-0.7) * np.sin(0.3), np.sin(-0.7)])
    with pytest.raises(ValueError, match="vertically"):
        tool_rotation(0.0, -np.pi / 2)
