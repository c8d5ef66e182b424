"""Videos of tracking episodes: the arm, the desired path (blue) and the tool's trace (orange), the path's
plane in millimetres and a heads-up line (time, running ITSE, controller); several controllers side by side."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

import numpy as np

from puma_env.envs.render import video_writer
from puma_env.envs.track import Puma560TrackEnv

DEFAULT_FPS = 30


def controller_label(spec: str, preset: str) -> str:
    """A gain set's name in a video: 'untuned', 'table1' or a gains.json's method and run directory, with the
    preset."""
    name = spec
    path = Path(spec)
    if spec not in ("untuned", "table1") and path.is_file():
        method = json.loads(path.read_text()).get("method")
        name = f"{method} ({path.parent.name})" if method else str(path)
    return f"{name}, {preset} preset"


VIDEO_SUFFIX = ".mp4"


def check_video_path(path: str | Path) -> Path:
    """The path of a video to write: an .mp4 file (the one format written)."""
    if Path(path).suffix.lower() != VIDEO_SUFFIX:
        raise ValueError(f"the video must be an {VIDEO_SUFFIX} file, got {str(path)!r}")
    return Path(path)


STILL_SUFFIX = ".png"


def check_still_path(path: str | Path) -> Path:
    """The path of a still frame to write: a .png file."""
    if Path(path).suffix.lower() != STILL_SUFFIX:
        raise ValueError(f"the still frame must be a {STILL_SUFFIX} file, got {str(path)!r}")
    return Path(path)


def write_still(path: Path, frame: np.ndarray) -> None:
    """Write one RGB frame as a PNG."""
    import imageio.v3 as iio

    path.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(path, frame)


def render_episodes(
    path: str | Path,
    controllers: dict[str, np.ndarray],
    trajectory: str = "circle",
    disturbance: bool = False,
    *,
    width: int = 640,
    height: int = 480,
    fps: int = DEFAULT_FPS,
    camera: str = "path",
    still: tuple[float, str | Path] | None = None,
    **options: object,
) -> dict[str, dict]:
    """Simulate one episode per controller (label: gains) and write them side by side, on one time base, as
    one MP4 (each `width` x `height`); returns each controller's final info (ITSE, ...) with the frame count.

    `still` = (seconds, png): also write the video's first frame at or after that episode time as a PNG, the
    exact picture rather than one decoded back from the compressed video (the documentation's example frame).

    The gains may lie outside the paper's box (the paper's own Table I does):
    the PID runs at exactly these gains, as the "residual" action mode with a
    zero residual. A controller whose episode diverges keeps its last frame.
    """
    check_video_path(path)
    if not (isinstance(fps, int) and fps > 0):
        raise ValueError(f"fps must be a positive integer, got {fps!r}")
    if not controllers:
        raise ValueError("at least one controller (label: gains) is needed to render")
    still_time, still_path = (None, None) if still is None else (float(still[0]), check_still_path(still[1]))
    if still_time is not None and not (np.isfinite(still_time) and still_time >= 0):
        raise ValueError(f"the still's time must be a finite number of seconds >= 0, got {still[0]!r}")
    envs = {}
    with contextlib.ExitStack() as stack:
        for label, gains in controllers.items():
            envs[label] = Puma560TrackEnv(trajectory=trajectory, disturbance=disturbance, action_mode="residual",
                                          gains=gains, render_mode="rgb_array", width=width, height=height,
                                          camera=camera, label=label, **options)
            stack.callback(envs[label].close)
        writer = stack.enter_context(video_writer(path, fps))
        infos = {label: env.reset()[1] for label, env in envs.items()}
        tiles = {label: env.render() for label, env in envs.items()}
        frame = np.concatenate(list(tiles.values()), axis=1)
        writer.append_data(frame)
        frames = 1
        if still_time is not None and still_time <= 0:
            write_still(still_path, frame)
            still_time = None
        running = list(envs)
        zero = np.zeros(envs[running[0]].action_space.shape, dtype=np.float32)
        frame_dt = 1.0 / fps
        next_frame = frame_dt
        while running:  # every episode steps on the same control period: one clock
            ended = []
            for label in running:
                _, _, terminated, truncated, infos[label] = envs[label].step(zero)
                time = infos[label]["time"]
                if terminated or truncated:
                    ended.append(label)
            running = [label for label in running if label not in ended]
            on_frame = time + 1e-9 >= next_frame or not running
            for label in ended + (running if on_frame else []):
                tiles[label] = envs[label].render()
            if on_frame:
                frame = np.concatenate(list(tiles.values()), axis=1)
                writer.append_data(frame)
                frames += 1
                if still_time is not None and (time + 1e-9 >= still_time or not running):
                    write_still(still_path, frame)
                    still_time = None
                next_frame += frame_dt
    return {label: {**info, "frames": frames} for label, info in infos.items()}


def render_episode(
    path: str | Path,
    gains: np.ndarray,
    trajectory: str = "circle",
    disturbance: bool = False,
    *,
    label: str | None = None,
    **options: object,
) -> dict:
    """`render_episodes` for one controller; `label` names it in the heads-up line (default: "gains" and the
    preset). Returns the final info (ITSE, ...) with the frame count."""
    name = label or f"gains, {options.get('preset', 'paper')} preset"
    return render_episodes(path, {name: gains}, trajectory, disturbance, **options)[name]
