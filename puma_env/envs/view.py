"""One controller's video frame: the 3D view framed on the path under a heads-up line, over the path's plane.

The 3D view (`SceneRenderer`) takes the top `SCENE_SHARE` of the frame, the
plane panel (`PlanePanel`: the whole path and a millimetre-scale window) the
rest. The heads-up line gives the time, the running ITSE and the controller's
label. Imported on first render: the panel needs matplotlib, which
`import puma_env` does not load.
"""

from __future__ import annotations

import mujoco
import numpy as np

from puma_env.envs.plane import PlanePanel
from puma_env.envs.render import SceneRenderer

SCENE_SHARE = 0.55
"""Share of the frame's height the 3D view takes; the plane panel has the rest."""


def heads_up(time: float, itse: float, label: str, diverged: bool = False) -> str:
    """The heads-up line: time (s), running ITSE and the controller's label."""
    state = "   DIVERGED" if diverged else ""
    return f"t {time:5.2f} s   ITSE {itse:.4g}   {label}{state}".rstrip()


class TrackingView:
    """Renders frames of one tracking episode: (height, width, 3) uint8."""

    def __init__(self, model: mujoco.MjModel, path: np.ndarray, width: int, height: int, camera: str = "path",
                 label: str = ""):
        """`path` (n, 3) is the desired tool path, m; `label` names the controller (method and preset)."""
        scene_height = max(1, round(height * SCENE_SHARE))
        self.label = label
        self.path = np.asarray(path, dtype=float)
        self.scene = SceneRenderer(model, width, scene_height, camera=camera, path=self.path)
        self.panel = PlanePanel(self.path[:, :2], width, height - scene_height) if height > scene_height else None

    def render(self, state: np.ndarray, trace: np.ndarray, desired: np.ndarray, time: float, itse: float,
               diverged: bool = False) -> np.ndarray:
        """Frame of a full physics state, the tool's trace so far (m, 3) and the desired point now (3,), m, at
        `time` s with the running `itse`."""
        trace = np.asarray(trace, dtype=float).reshape(-1, 3)
        scene = self.scene.render(state, self.path, trace, heads_up(time, itse, self.label, diverged))
        if self.panel is None:
            return scene
        return np.concatenate([scene, self.panel.draw(trace[:, :2], np.asarray(desired)[:2])], axis=0)

    def close(self) -> None:
        """Free the GL resources (idempotent)."""
        self.scene.close()
