"""Off-screen rendering of the arm with the desired path and the tool's trace, and MP4 writing.

Rendering needs an OpenGL context. The renderer opens its own, with the
backend `gl_backend()` names: `MUJOCO_GL` if set (egl, osmesa, glfw, cgl or
wgl, as for MuJoCo), otherwise EGL on Linux without a display (so video and
`render()` work headless with no set-up) and the platform's window-system
context elsewhere. Like Gymnasium's MuJoCo renderer it reads `MUJOCO_GL` and
never writes it. The model's off-screen buffer is 1280 x 720, the largest
frame it can render.

Cameras: "path" (the default) looks down at the desired path from in front of
the arm, close enough that the path fills most of the view and the tool and
wrist are in it; "workspace" is the model's fixed camera on the whole arm and
"free" MuJoCo's default free camera.
"""

from __future__ import annotations

import importlib
import itertools
import logging
import os
import sys
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from puma_env.model.checks import check_count

PATH_RGBA = np.array([0.1, 0.45, 0.95, 0.9], dtype=np.float32)
"""Desired path: blue."""
TRACE_RGBA = np.array([0.95, 0.3, 0.1, 1.0], dtype=np.float32)
"""The tool's actual trace: orange."""
PATH_SEGMENTS = 300
LINE_WIDTH = 3.0
"""Width of the drawn path and trace, pixels (GL lines: cheap even for a software renderer)."""
ARM_ALPHA = 0.45
"""Opacity of the arm's geoms: the path behind the wrist shows through."""
MAX_WIDTH, MAX_HEIGHT = 1280, 720
SMALL_FONT_WIDTH = 800
"""Frames up to this width get MuJoCo's smaller font for the heads-up line, px."""
MAX_GEOM = 4000
"""Scene capacity: the arm's few dozen geoms plus the path's and the trace's segments."""

PATH_CAMERA_AZIMUTH = 200.0
PATH_CAMERA_ELEVATION = -55.0
"""Direction of the "path" camera, deg: from in front of the arm (+x) and its left (+y), looking down on the
paths' horizontal plane, so that the wrist does not hide the path."""
PATH_FILL = 0.7
"""Share of the view's smaller extent the path's bounding circle spans under the "path" camera."""

GL_CONTEXTS = {"egl": "mujoco.egl", "osmesa": "mujoco.osmesa", "glfw": "mujoco.glfw", "cgl": "mujoco.cgl",
               "wgl": "mujoco.glfw"}
"""`MUJOCO_GL` values and the MuJoCo module whose `GLContext` each opens."""
QUIET_LOGGERS = ("OpenGL.acceleratesupport",)
"""Loggers of the libraries the contexts import that report, at INFO, an optional speed-up they did not find
(PyOpenGL: "No OpenGL_accelerate module loaded"): under a command's INFO logging a user would read that as an
error. Their warnings and errors still show."""


def has_display() -> bool:
    """Whether a window system is there to open a context (always, off Linux)."""
    return not sys.platform.startswith("linux") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def gl_backend() -> str:
    """The OpenGL backend off-screen rendering uses: `MUJOCO_GL` if set, else egl without a display, else the
    platform's own (cgl on macOS, glfw elsewhere)."""
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    if chosen:
        if chosen not in GL_CONTEXTS:
            raise ValueError(f"MUJOCO_GL must be one of {', '.join(GL_CONTEXTS)} to render, got {chosen!r}")
        return chosen
    if not has_display():
        return "egl"
    return "cgl" if sys.platform == "darwin" else "glfw"


def gl_context(width: int, height: int) -> Any:
    """A new off-screen OpenGL context of the `gl_backend()`, current on this thread."""
    for name in QUIET_LOGGERS:
        logging.getLogger(name).setLevel(logging.WARNING)
    context = importlib.import_module(GL_CONTEXTS[gl_backend()]).GLContext(width, height)
    context.make_current()
    return context


def check_frame_size(width: int, height: int) -> None:
    """Frames must fit the model's off-screen buffer."""
    check_count("width", width)
    check_count("height", height)
    if not (0 < width <= MAX_WIDTH and 0 < height <= MAX_HEIGHT):
        raise ValueError(f"width and height must lie in 1..{MAX_WIDTH} and 1..{MAX_HEIGHT}, got {width}x{height}")


def check_camera(model: mujoco.MjModel, camera: str) -> int:
    """The id of the model's camera called `camera`, or -1 for "path" and "free" (which are not the model's)."""
    if not isinstance(camera, str):
        raise TypeError(f"camera must be a camera's name, got {camera!r}")
    camera_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    if camera_id < 0 and camera not in ("path", "free"):
        names = [model.camera(i).name for i in range(model.ncam)]
        raise ValueError(f"unknown camera {camera!r}; the model has {', '.join(names)} (or 'path', 'free')")
    return camera_id


class SceneRenderer:
    """Renders a model's state from a camera, with a path and a trace drawn into the scene."""

    def __init__(self, model: mujoco.MjModel, width: int = 640, height: int = 480, camera: str = "path",
                 path: np.ndarray | None = None):
        """`path` (n, 3), m, is what the "path" camera frames; the other cameras ignore it."""
        check_frame_size(width, height)
        camera_id = check_camera(model, camera)
        self.model = model
        self.data = mujoco.MjData(model)
        self.camera = mujoco.MjvCamera()
        if camera == "path":
            if path is None:
                raise ValueError("the 'path' camera needs the path it frames")
            path_camera(self.camera, path, width / height, model.vis.global_.fovy)
        elif camera == "free":
            mujoco.mjv_defaultFreeCamera(model, self.camera)
        else:
            self.camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
            self.camera.fixedcamid = camera_id
        self._floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self.option = mujoco.MjvOption()
        self.scene = mujoco.MjvScene(model, maxgeom=MAX_GEOM)
        self.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0  # a mirrored path reads as a second one
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._pixels = np.empty((height, width, 3), dtype=np.uint8)
        self._gl = gl_context(width, height)
        font = mujoco.mjtFontScale.mjFONTSCALE_150 if width > SMALL_FONT_WIDTH else mujoco.mjtFontScale.mjFONTSCALE_100
        self._context: mujoco.MjrContext | None = mujoco.MjrContext(model, font)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)

    def render(self, state: np.ndarray, path: np.ndarray, trace: np.ndarray, heads_up: str = "") -> np.ndarray:
        """RGB frame (height, width, 3) uint8 of a full physics state, path (n, 3) and trace (m, 3) in m, with
        the `heads_up` text in its top left corner."""
        if self._context is None:
            raise RuntimeError("this renderer is closed")
        mujoco.mj_setState(self.model, self.data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        mujoco.mj_forward(self.model, self.data)
        mujoco.mjv_updateScene(self.model, self.data, self.option, None, self.camera, mujoco.mjtCatBit.mjCAT_ALL,
                               self.scene)
        for geom in self.scene.geoms[:self.scene.ngeom]:
            if geom.objtype == mujoco.mjtObj.mjOBJ_GEOM and geom.objid != self._floor:
                geom.rgba[3] = ARM_ALPHA
        step = max(1, len(path) // PATH_SEGMENTS)
        _polyline(self.scene, path[::step], PATH_RGBA)
        _polyline(self.scene, trace, TRACE_RGBA)
        self._gl.make_current()
        mujoco.mjr_render(self._rect, self.scene, self._context)
        if heads_up:
            mujoco.mjr_overlay(mujoco.mjtFont.mjFONT_NORMAL, mujoco.mjtGridPos.mjGRID_TOPLEFT, self._rect, heads_up,
                               "", self._context)
        mujoco.mjr_readPixels(self._pixels, None, self._rect, self._context)
        return np.flipud(self._pixels).copy()

    def close(self) -> None:
        """Free the GL resources (idempotent)."""
        if self._context is not None:
            self._gl.make_current()
            self._context.free()
            self._context = None
            self._gl.free()


def path_camera(camera: mujoco.MjvCamera, path: np.ndarray, aspect: float, fovy: float) -> None:
    """Point a free camera at the centre of `path` (n, 3), m, from `PATH_CAMERA_AZIMUTH` and
    `PATH_CAMERA_ELEVATION`, at the distance where the path's bounding circle spans `PATH_FILL` of the view's
    smaller extent (`aspect` = width / height, `fovy` the vertical field of view, deg)."""
    low, high = path.min(axis=0), path.max(axis=0)
    radius = max(float(np.linalg.norm(high - low)) / 2, 1e-3)
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:] = (low + high) / 2
    camera.distance = radius / (PATH_FILL * np.tan(np.deg2rad(fovy) / 2) * min(1.0, aspect))
    camera.azimuth = PATH_CAMERA_AZIMUTH
    camera.elevation = PATH_CAMERA_ELEVATION


def _polyline(scene: mujoco.MjvScene, points: np.ndarray, rgba: np.ndarray) -> None:
    for a, b in itertools.pairwise(points):
        if scene.ngeom >= scene.maxgeom:
            return
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba)
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, LINE_WIDTH, a, b)
        scene.ngeom += 1


def video_writer(path: str | Path, fps: float) -> Any:
    """An H.264 MP4 writer (imageio-ffmpeg ships its own ffmpeg): `append_data(frame)` RGB frames one by one,
    so a video never holds all its frames in memory; a context manager that closes the file."""
    import imageio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return imageio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=8)
