"""The path's plane beside the 3D view: desired path and the tool's trace in millimetres, whole and magnified.

In the 3D view a millimetre is a pixel or less; here the right-hand plot is a
window of ±`ZOOM_HALF_WIDTH` around the desired point of the moment, with a
1 mm grid, so a tuned controller's millimetre and an untuned one's centimetre
both show. The left-hand plot is the whole path at true scale, the window
marked on it. Both are drawn with matplotlib's Agg canvas, off-screen, onto
one figure reused frame after frame: axes, grid and the whole desired path are
drawn once, and each frame redraws only what moves over that background.
"""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
from matplotlib.ticker import MultipleLocator

from puma_env.envs.render import PATH_RGBA, TRACE_RGBA

ZOOM_HALF_WIDTH = 10.0
"""Half-width of the magnified window, mm: the untuned k0's error on the paper's paths is 4-10 mm after the
first half second, a tuned controller's 1-4 mm."""
GRID = 1.0
"""Minor grid of the magnified window, mm."""
DPI = 100
LEFT, BOTTOM, TOP = 44, 38, 22
"""Room for tick labels and axis labels, px (between the plots too: `wspace` is a share of a plot's width,
about a quarter of the panel's)."""
SMALL_PANEL_WIDTH = 480
"""Narrower panels get smaller titles, px."""
MARGIN = 0.08
"""Space around the whole path, as a share of its extent."""


class PlanePanel:
    """Draws the desired path and the trace so far in the path's (x, y) plane into an RGB image."""

    def __init__(self, path_xy: np.ndarray, width: int, height: int, zoom_half_width: float = ZOOM_HALF_WIDTH):
        """`path_xy` (n, 2) is the desired path, m; the image is `width` x `height` pixels."""
        self._path = np.asarray(path_xy, dtype=float) * 1e3
        self._zoom = float(zoom_half_width)
        self._size = (width, height)
        self._figure = Figure(figsize=(width / DPI, height / DPI), dpi=DPI, facecolor="white")
        self._canvas = FigureCanvasAgg(self._figure)
        self._figure.subplots_adjust(left=min(0.45, LEFT / width), right=0.99, bottom=min(0.45, BOTTOM / height),
                                     top=max(0.55, 1 - TOP / height), wspace=min(0.9, 4 * LEFT / width))
        whole, zoom = self._figure.subplots(1, 2)
        path_color, trace_color = tuple(PATH_RGBA[:3]), tuple(TRACE_RGBA[:3])

        whole.plot(self._path[:, 0], self._path[:, 1], color=path_color, lw=2.0, label="desired")
        self._whole_trace = whole.plot([], [], color=trace_color, lw=1.0, label="actual")[0]
        low, high = self._path.min(axis=0), self._path.max(axis=0)
        _fill(whole, (low + high) / 2, (0.5 + MARGIN) * (high - low), self._size)
        whole.set_xlabel("x (mm)", fontsize=8)
        whole.set_ylabel("y (mm)", fontsize=8)
        title_size = 8 if width >= SMALL_PANEL_WIDTH else 6
        whole.set_title("whole path, true scale", fontsize=title_size)
        whole.legend(fontsize=6, loc="lower left", handlelength=1.2, framealpha=0.8)

        self._zoom_path = zoom.plot([], [], color=path_color, lw=2.0)[0]
        self._zoom_trace = zoom.plot([], [], color=trace_color, lw=1.2)[0]
        zoom.plot([0], [0], "+", color=path_color, ms=9, mew=1.5)
        self._tool = zoom.plot([], [], "o", color=trace_color, ms=5)[0]
        _fill(zoom, (0.0, 0.0), (self._zoom, self._zoom), self._size)
        self._window_half = np.array([zoom.get_xlim()[1], zoom.get_ylim()[1]])
        self._window = Rectangle((0, 0), *(2 * self._window_half), fill=False, color="black", lw=0.8)
        whole.add_patch(self._window)
        zoom.xaxis.set_minor_locator(MultipleLocator(GRID))
        zoom.yaxis.set_minor_locator(MultipleLocator(GRID))
        zoom.grid(True, which="minor", lw=0.3, alpha=0.5)
        zoom.grid(True, which="major", lw=0.6, alpha=0.7)
        zoom.set_xlabel("Δx from the desired point (mm)", fontsize=8)
        zoom.set_ylabel("Δy (mm)", fontsize=8)
        self._zoom_title = zoom.set_title("", fontsize=title_size)
        for ax in (whole, zoom):
            ax.tick_params(labelsize=7)
        self._moving = (self._whole_trace, self._window, self._zoom_path, self._zoom_trace, self._tool,
                        self._zoom_title)
        for artist in self._moving:
            artist.set_animated(True)
        self._canvas.draw()
        self._background = self._canvas.copy_from_bbox(self._figure.bbox)

    def draw(self, trace_xy: np.ndarray, desired_xy: np.ndarray) -> np.ndarray:
        """RGB image (height, width, 3) uint8 of the trace so far (m, 2) and the desired point now (2,), m."""
        trace = np.asarray(trace_xy, dtype=float).reshape(-1, 2) * 1e3
        centre = np.asarray(desired_xy, dtype=float) * 1e3
        self._whole_trace.set_data(trace[:, 0], trace[:, 1])
        self._window.set_xy(tuple(centre - self._window_half))
        reach = 2 * float(self._window_half.max())
        self._zoom_path.set_data(*_near(self._path - centre, reach).T)
        self._zoom_trace.set_data(*_near(trace - centre, reach).T)
        error = trace[-1] - centre
        distance = float(np.hypot(*error))
        shown = error if distance <= self._zoom else error * (self._zoom / distance)
        self._tool.set_data([shown[0]], [shown[1]])
        self._tool.set_markerfacecolor(self._tool.get_color() if distance <= self._zoom else "none")
        outside = ", off view" if distance > self._zoom else ""
        self._zoom_title.set_text(f"● tool {distance:.2f} mm from + desired{outside}")
        self._canvas.restore_region(self._background)
        for artist in self._moving:
            self._figure.draw_artist(artist)
        return np.asarray(self._canvas.buffer_rgba())[:, :, :3].copy()


def _fill(ax: Axes, centre: tuple[float, float], half: tuple[float, float], size: tuple[int, int]) -> None:
    """Limits at equal scale on x and y that cover centre ± half and fill the axes' box."""
    box = ax.get_position()
    aspect = (box.width * size[0]) / (box.height * size[1])
    half_x, half_y = max(half[0], half[1] * aspect), max(half[1], half[0] / aspect)
    ax.set_xlim(centre[0] - half_x, centre[0] + half_x)
    ax.set_ylim(centre[1] - half_y, centre[1] + half_y)
    ax.set_aspect("equal")


def _near(points: np.ndarray, radius: float) -> np.ndarray:
    """`points` (n, 2) with those farther than `radius` (each axis) from the origin set to NaN, so matplotlib
    breaks the line there and draws only the part near the window."""
    return np.where((np.abs(points) <= radius).all(axis=1, keepdims=True), points, np.nan)
