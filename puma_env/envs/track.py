"""`Puma560Track-v0`: one PUMA 560 tracking episode as a Gymnasium environment."""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from puma_env.envs.render import check_camera, check_frame_size, has_display
from puma_env.episodes.tracking import DIVERGENCE_PENALTY, TrackingBatch
from puma_env.model.checks import real_array

HUMAN_MODES = ["human"] if has_display() else []
""""human" rendering opens MuJoCo's viewer window, so it is offered only where a display exists."""
_DISPLAY_ATTRIBUTES = ("_renderer", "_viewer", "_viewer_data")
"""What holds a GL context or a window: never copied, reopened on first use."""


class Puma560TrackEnv(gym.Env):
    """Track the paper's circle or butterfly with a PUMA 560 driven by DC motors.

    ## Description

    The arm starts at rest at q = 0 (paper preset) or on the path (hardware
    preset) and must follow a Cartesian path whose
    joint reference comes from closed-form inverse kinematics; physics run
    at 1 kHz with armature-voltage DC motors (inductance, gears, friction).
    One episode is one tracking run of `puma_env.evaluate`, stepped every
    `control_dt`: a constant "gains" action scores exactly the engine's ITSE.

    ## Action space

    `Box(-1, 1, (n,), float32)`; values outside are clipped.

    | action_mode | n | meaning |
    |---|---|---|
    | "gains" (default) | 18 | PID gains [kp1..kp6, ki1..ki6, kd1..kd6] in the preset's box: k0·3^a (paper) |
    | "voltage" | 6 | armature voltages a·`voltage_scale` (V); no PID |
    | "residual" | 6 | voltages a·`voltage_scale` added to the output of the PID at fixed `gains` (default k0) |

    A "gains" action a = 0 is k0 and ±1 the box's faces (`gain_bounds`); in
    between, k0·above^a for a >= 0 and k0·below^a for a < 0, the box being
    [k0/below, above·k0] per gain type (`puma_env.episodes.presets.BOX_FACTORS`).

    ## Observation space

    `Box(-inf, inf, (37·history,), float64)`: the 37 entries below, or with
    the option `history` K > 1 the last K of them side by side, oldest first
    (all K the first observation at a reset):

    | index | observation | unit |
    |---|---|---|
    | 0-5 | joint angles q | rad |
    | 6-11 | joint velocities q̇ | rad/s |
    | 12-17 | reference q_ref at the current sample | rad |
    | 18-23 | reference velocities q̇_ref | rad/s |
    | 24-29 | joint errors e = q_ref - q (entries 12-17 minus 0-5) | rad |
    | 30-35 | integral of the errors ∫e dt since t = 0 | rad·s |
    | 36 | phase of the trajectory t / duration | 1 |

    Where q, q̇ and ∫e come from is the `observation` option; the reference
    and the phase are the same in both:

    | | `observation="true"` | `observation="measured"` |
    |---|---|---|
    | default of | the paper preset (its only choice) | the hardware preset |
    | q | the simulated joint angles now | the servo's encoder reading at its last sample, 1 ms ago (a) |
    | q̇ | the simulated joint velocities now | the servo's filtered difference of its readings |
    | ∫e | rectangle rule of the true error, unclamped | the servo's own integrator, with its anti-windup and clamp |

    (a) the angles decoded from the encoder counts (at a reset, the start's
    reading): on the encoder grid, joint 6 through the wrist coupling.

    "measured" is what the PID it is compared with sees: no sensor a real
    PUMA lacks. The paper's PID has no sensor model, so "measured" with the
    paper preset (or any episode whose servo has no `derivative_filter`) is
    refused. A saved policy whose policy.json names no observation was
    trained on "true" and loads with it.

    ## Rewards

    Minus the ITSE accrued during the step: -Σ_j Σ_k e_j(k)²·t_k² over the
    step's 1 ms samples (the paper's eq. 7), so the undiscounted return of an
    episode is exactly -ITSE. A step in which the state diverges earns
    -`DIVERGENCE_PENALTY` (-1e4) instead. `info` carries the running "itse",
    "isex", "isey", the "tool_position" and "reference_position" (m), the
    "time" (s) and "diverged".

    ## Starting state

    Paper preset (the default): at rest at `initial_q` (default q = 0), so
    the episode opens with a step onto the path. Hardware preset (or
    `start_on_path=True`): at the reference's first pose and velocity, so
    there is no opening step; with an `approach_time` > 0 at rest at that
    pose instead. Either way motor currents and integrators start at zero;
    with `initial_noise` > 0 each joint is offset uniformly within
    ±`initial_noise` rad (then clipped to the joint limits), drawn from the
    environment's `np_random`.

    ## Episode end

    Truncation at the end of the trajectory (π s for the circle, 2π s for the
    butterfly by default: 315 or 629 steps at the default `control_dt`);
    termination if the state diverges (non-finite, a joint above 1000 rad/s,
    or MuJoCo's own divergence handling).

    ## Arguments

    `gym.make("Puma560Track-v0", render_mode=None, width=640, height=480,
    camera="path", label=None, plane_height=None, **options)`: `width` and `height` are the
    rendered frame's size in pixels, so the named paths' plane height, m (the engine's `height`), is
    `plane_height` here (None: the engine's default); `camera` "path" frames the desired path
    and the arm's end ("workspace": the whole arm); `label` names the
    controller in the frame's heads-up line (default: the action mode and
    preset); `options` are the fields of
    `puma_env.episodes.tracking.TrackingOptions` (`action_mode="gains"`,
    `control_dt=0.01`, `voltage_scale=40.0`, `gains=None`, `initial_noise=0.0`,
    `randomize=None`: domain randomization of payload, link masses, friction and
    the disturbance's amplitude and phase, drawn per reset from `np_random` and
    reported in `info`, `puma_env.episodes.randomization`; `observation=None`:
    the preset's, see the observation space; `history=1`: the observations
    stacked)
    and of the engine's `puma_env.EpisodeOptions` (`trajectory="circle"`,
    `disturbance=False`, `duration`, `rotation`, `config`, `initial_q`,
    `disturbance_joints`, `voltage_limit`, `integral_limit`, and the model's
    `friction`, `coulomb`, `payload`, `inductance`, `mass_scale`,
    `friction_scale`, `timestep`, ...). Defaults equal the engine's. `control_dt`
    is a multiple of the 1 ms timestep (default 10 ms: the agent acts at 100 Hz).

    ## Rendering

    An "rgb_array" frame shows the arm with the desired path (blue) and the
    tool's trace (orange) above a panel of the path's plane in millimetres,
    the whole path and a ±10 mm window around the desired point of the
    moment (`puma_env.envs.view`); its heads-up line gives the time, the
    running ITSE and the label.

    ## Copying and pickling

    The environment deep-copies and pickles (as Gymnasium's `EzPickle`
    environments do, by its arguments, rebuilding the MuJoCo objects on
    load), mid-episode included: the copy continues exactly as the original
    would, same actions, same observations. A renderer or viewer is not
    copied; the copy opens its own on its first `render()`.

    ## Version history

    * v0: first release.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": [*HUMAN_MODES, "rgb_array"], "render_fps": 100}

    def __init__(
        self,
        *,
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
        camera: str = "path",
        label: str | None = None,
        plane_height: float | None = None,
        **options: Any,
    ):
        if render_mode is not None and (not isinstance(render_mode, str)
                                        or render_mode not in self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, "
                             f"got {render_mode!r}")
        if plane_height is not None:
            options["height"] = plane_height
        self.batch = TrackingBatch(1, nthread=1, **options)
        self.metadata = {**self.metadata, "render_fps": round(1 / self.batch.control_dt)}
        self.render_mode = render_mode
        self.action_space = spaces.Box(-1.0, 1.0, (self.batch.action_size,), np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.batch.observation_size,), np.float64)
        self._renderer = None
        self._viewer = None
        self._size = (width, height)
        self._camera = camera
        if label is not None and not isinstance(label, str):
            raise TypeError(f"label must be a string or None, got {label!r}")
        self._label = label or f"{self.batch.action_mode} actions, {self.batch.options.preset} preset"
        check_frame_size(width, height)
        check_camera(self.batch.model, camera)
        self._trace: list[np.ndarray] = []
        self._done = True

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        b = self.batch
        b.restart(np.ones(1, bool), [self.np_random])
        self._done = False
        info = self._info()
        self._trace = [info["tool_position"]]
        return b.observations()[0], info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self._done:
            raise RuntimeError("the episode has ended: call reset() before step()")
        b = self.batch
        a = real_array("action", action)
        if a.shape != (b.action_size,):
            raise ValueError(f"action must have shape ({b.action_size},) for action_mode {b.action_mode!r}, "
                             f"got {a.shape}")
        reward, diverged, finished = b.step(a[None], np.ones(1, bool))
        terminated = bool(diverged[0])
        truncated = bool(finished[0]) and not terminated
        self._done = terminated or truncated
        info = self._info()
        self._trace.append(info["tool_position"])
        if self.render_mode == "human":
            self.render()
        return b.observations()[0], float(reward[0]), terminated, truncated, info

    def _info(self) -> dict:
        info = {key: value[0] for key, value in self.batch.infos().items()}
        for key in ("itse", "isex", "isey", "time", *self.batch.variation):
            info[key] = float(info[key])
        info["diverged"] = bool(info["diverged"])
        return info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' to gym.make")
            return None
        if self.render_mode == "human":
            return self._render_human()
        if self._renderer is None:
            from puma_env.envs.view import TrackingView

            self._renderer = TrackingView(self.batch.model, self.batch.setup.reference.position, *self._size,
                                          camera=self._camera, label=self._label)
        info = self._info()
        return self._renderer.render(self.batch.state[0], np.array(self._trace), info["reference_position"],
                                     info["time"], info["itse"], info["diverged"])

    def _render_human(self) -> None:
        import mujoco
        import mujoco.viewer

        if self._viewer is None:
            self._viewer_data = mujoco.MjData(self.batch.model)
            self._viewer = mujoco.viewer.launch_passive(self.batch.model, self._viewer_data)
        mujoco.mj_setState(self.batch.model, self._viewer_data, self.batch.state[0],
                           mujoco.mjtState.mjSTATE_FULLPHYSICS)
        mujoco.mj_forward(self.batch.model, self._viewer_data)
        self._viewer.sync()

    def __getstate__(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k not in _DISPLAY_ATTRIBUTES}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._renderer = None
        self._viewer = None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
        self.batch.close()


__all__ = ["DIVERGENCE_PENALTY", "Puma560TrackEnv"]
