"""Videos that show the tracking: the path fills the 3D view, the plane panel resolves a millimetre and tells
gain sets apart, and `render_episodes` puts controllers side by side on one time base."""

import os
import subprocess
import sys

import imageio
import mujoco
import numpy as np
import pytest

import puma_env
from puma_env.cli import main
from puma_env.envs.plane import PlanePanel
from puma_env.envs.render import PATH_RGBA, TRACE_RGBA, SceneRenderer
from puma_env.envs.video import render_episodes
from puma_env.episodes.engine import Episode
from puma_env.episodes.gains import TABLE1_GAINS, untuned_gains

SCENE = (320, 180)
"""A small 3D view, px."""
MIN_PATH_PIXELS = 0.01
"""The drawn path covers at least 1 % of the 3D view's pixels (the path camera: 1.6 % for the circle, 2.7 %
for the butterfly; the whole-arm "workspace" camera: 0.5 % and 0.2 %) ..."""
MIN_PATH_SPAN = 0.35
"""... and its pixels span at least 35 % of the view's height (path camera 43 % and 49 %, workspace 12 % and
6 %)."""


def _state_on_path(model, episode, fraction):
    data = mujoco.MjData(model)
    data.qpos[:] = episode.reference.q[int(fraction * (len(episode.reference.q) - 1))]
    mujoco.mj_forward(model, data)
    state = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    return state


def _path_pixels(camera, trajectory):
    """Pixels that change when the desired path is drawn (same state, same camera, no trace)."""
    model = puma_env.load_model()
    episode = Episode(trajectory=trajectory)
    path = episode.reference.position
    state = _state_on_path(model, episode, 0.3)
    renderer = SceneRenderer(model, *SCENE, camera=camera, path=path)
    try:
        drawn = renderer.render(state, path, path[:0]).astype(int)
        bare = renderer.render(state, path[:0], path[:0]).astype(int)
    finally:
        renderer.close()
    return np.abs(drawn - bare).max(axis=2) > 30


@pytest.mark.parametrize("trajectory", ["circle", "butterfly"])
def test_the_path_camera_frames_the_path(trajectory):
    path = _path_pixels("path", trajectory)
    rows = np.flatnonzero(path.any(axis=1))
    assert path.mean() >= MIN_PATH_PIXELS, f"the path covers {path.mean():.2%} of the view"
    assert (rows[-1] - rows[0] + 1) / SCENE[1] >= MIN_PATH_SPAN
    if trajectory == "butterfly":  # the room camera fails both, so the test can tell the cameras apart
        room = _path_pixels("workspace", trajectory)
        rows = np.flatnonzero(room.any(axis=1))
        assert room.mean() < MIN_PATH_PIXELS and (rows[-1] - rows[0] + 1) / SCENE[1] < MIN_PATH_SPAN


def test_the_plane_panel_shows_a_millimetre():
    """A tool 1 mm, then 2 mm right of the desired point: its marker moves by at least 5 px in a 640 x 216
    panel, the plane panel of a default 640 x 480 frame."""
    path = np.column_stack([np.linspace(0.30, 0.40, 200), np.full(200, 0.2)])  # a straight path along x
    desired = np.array([0.35, 0.2])
    columns = []
    for offset in (0.001, 0.002):
        image = PlanePanel(path, 640, 216).draw(desired[None] + [offset, 0.0], desired)[:, 320:].astype(int)
        blue = (np.abs(image - np.round(PATH_RGBA[:3] * 255)).max(axis=2) < 40).sum(axis=1)
        orange = np.abs(image - np.round(TRACE_RGBA[:3] * 255)).max(axis=2) < 40
        orange[np.argmax(blue) + 10:] = False  # the marker sits on the path's row; the legend lies below it
        columns.append(np.nonzero(orange)[1].mean())
    assert columns[1] - columns[0] >= 5


def test_the_plane_panel_tells_two_gain_sets_apart():
    """Frames at the same time of untuned and tuned episodes: same 3D camera and path, different traces."""
    frames = []
    for gains in (untuned_gains(), TABLE1_GAINS):
        env = puma_env.Puma560TrackEnv(action_mode="residual", gains=gains, duration=0.5, render_mode="rgb_array",
                                       width=320, height=240, label="test")
        env.reset()
        for _ in range(40):
            env.step(np.zeros(6, np.float32))
        frames.append(env.render().astype(int))
        env.close()
    panel = slice(round(240 * 0.55), None)
    changed = np.abs(frames[0][panel] - frames[1][panel]).max(axis=2) > 30
    assert changed.mean() > 0.01, f"{changed.mean():.3%} of the panel differs"


def test_render_episodes_puts_controllers_side_by_side(tmp_path):
    out = tmp_path / "compare.mp4"
    infos = render_episodes(out, {"untuned": untuned_gains(), "table1": TABLE1_GAINS}, "circle", duration=0.3,
                            width=160, height=120, fps=10)
    with imageio.get_reader(out) as reader:
        frames = [frame for frame in reader]  # list(reader) fails: the reader reports an infinite length
    assert len(frames) == 1 + 3 == infos["untuned"]["frames"]
    assert frames[0].shape == (120, 320, 3)
    assert infos["untuned"]["itse"] != infos["table1"]["itse"]
    with puma_env.Episode(trajectory="circle", duration=0.3) as episode:
        assert infos["untuned"]["itse"] == pytest.approx(episode.run(untuned_gains()).itse[0], rel=1e-9)


def test_the_still_is_the_environments_picture_at_that_time(tmp_path):
    # The still is the frame the environment renders after stepping to 0.2 s (10 fps: frames at 0.1 s steps),
    # not the first or the last frame, and not one decoded from the compressed video.
    png = tmp_path / "still.png"
    render_episodes(tmp_path / "one.mp4", {"untuned": untuned_gains()}, "circle", duration=0.3, width=160,
                    height=120, fps=10, still=(0.2, png))
    env = puma_env.Puma560TrackEnv(trajectory="circle", action_mode="residual", gains=untuned_gains(),
                                   render_mode="rgb_array", width=160, height=120, label="untuned", duration=0.3)
    try:
        _, info = env.reset()
        zero = np.zeros(env.action_space.shape, dtype=np.float32)
        while info["time"] + 1e-9 < 0.2:
            _, _, _, _, info = env.step(zero)
        expected = env.render()
    finally:
        env.close()
    assert np.array_equal(imageio.v3.imread(png), expected)
    with pytest.raises(ValueError, match=r"the still frame must be a \.png file, got 'still.jpg'"):
        render_episodes(tmp_path / "two.mp4", {"untuned": untuned_gains()}, "circle", duration=0.1,
                        still=(0.0, "still.jpg"))
    with pytest.raises(ValueError, match="the still's time must be a finite number of seconds >= 0, got -1"):
        render_episodes(tmp_path / "two.mp4", {"untuned": untuned_gains()}, "circle", duration=0.1,
                        still=(-1, tmp_path / "x.png"))


def test_compare_names_a_repeated_gain_set(tmp_path, capsys):
    out = tmp_path / "twice.mp4"
    with pytest.raises(SystemExit) as stop:
        main(["render", "--compare", "untuned,untuned", "--out", str(out)])
    assert stop.value.code == 1
    assert "--compare names a gain set twice: untuned,untuned" in capsys.readouterr().err
    assert not out.exists()


def test_opening_a_context_under_info_logging_prints_no_library_chatter():
    # MUJOCO_GL unset: the context's OpenGL library is imported when the first frame is rendered, after a command
    # has set its logging to INFO (as `puma560 reproduce` and `render` do), which is when PyOpenGL reports the
    # optional accelerator it did not find.
    code = ("import logging\nfrom puma_env.envs.render import gl_context\n"
            "logging.basicConfig(level=logging.INFO)\ngl_context(64, 64)\nlogging.getLogger('x').info('shown')\n")
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY")}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stderr.strip() == "INFO:x:shown"
