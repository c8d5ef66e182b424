"""What a tuned PID is in control-engineering terms: each joint loop's margins, and the episode's effort.

Two views of one gain set, the figures by which Garpinger, Hägglund and
Åström ("Criteria and trade-offs in PID design", IFAC PID 2012) judge a PID:

* the joint loops, each decoupled and linear, exactly the model the Ms bound
  is checked on (`puma_env.episodes.robustness`, with the preset's delay and
  derivative filter, on the scenario's arm): the maximum sensitivity Ms and
  complementary sensitivity Mt, the gain and phase margins and their
  crossover frequencies (python-control's `stability_margins`), the closed
  loop's bandwidth (where |T| falls below 1/√2) and its slowest pole's
  damping, the step response of T = L/(1 + L) (rise 10-90%, overshoot, 2%
  settling time, python-control's `step_info`), and the noise gain
  max_ω |C·S| from the measured angle to the voltage (V/rad, and V per
  encoder count where the encoders are quantized);
* the tracking episode itself, coupled and nonlinear (`engine.trace`): each
  joint's peak and RMS armature voltage, peak current, the fraction of steps
  in voltage or current saturation, and the electrical energy ∫E·I dt.

Computed torque's loops are not the PID's: for it only the episode's figures
are given, and the loop figures are None.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields

import numpy as np
from numpy.polynomial import polynomial as P

from puma_env.episodes.controllers import check_gains
from puma_env.episodes.engine import Episode, EpisodeTrace, trace
from puma_env.episodes.setup import EpisodeOptions
from puma_env.model import params

SATURATION_TOLERANCE = 1e-9
"""A step is in saturation when its voltage lies within this fraction of a limit (V, or the current band)."""


@dataclass(frozen=True)
class JointAnalysis:
    """One joint's figures (the JSON keys of `puma560 analyze --json`); None where a figure does not apply."""

    joint: int
    stable: bool | None
    """Whether the linear closed loop is stable (every pole inside the unit circle); the margins and the step
    response are of a stable loop, None for an unstable one."""
    ms: float | None
    """Maximum sensitivity, max_ω |S|, S = 1/(1 + L)."""
    mt: float | None
    """Maximum complementary sensitivity, max_ω |T|, T = L/(1 + L)."""
    gain_margin: float | None
    """The factor by which the loop gain may rise before the loop goes unstable (inf: without end; None: the
    loop is unstable already)."""
    gain_reduction_margin: float | None
    """The factor below 1 by which the loop gain may fall before it goes unstable, for a conditionally stable
    loop (the PID's integral on the motor's integrator makes most of them so); None where it may fall to 0."""
    phase_margin_deg: float | None
    gain_crossover_rad_s: float | None
    """Where |L| = 1."""
    phase_crossover_rad_s: float | None
    """Where the phase of L is -180° (NaN where it never is)."""
    bandwidth_rad_s: float | None
    """The lowest frequency where |T| < 1/√2."""
    slowest_pole_damping: float | None
    """Damping ratio of the closed loop's pole nearest the unit circle (mapped to s = ln(z)/h)."""
    rise_time_s: float | None
    overshoot: float | None
    """Of T's step response, a fraction (0.1 is 10%)."""
    settling_time_s: float | None
    """To within 2% of the final value."""
    noise_gain: float | None
    """max_ω |C·S| from the measured angle to the voltage, V/rad."""
    noise_gain_per_count: float | None
    """The same, V per encoder count (None without encoder quantization)."""
    peak_voltage: float
    rms_voltage: float
    peak_current: float
    saturation_fraction: float
    """Of the steps, those whose voltage is held at the voltage limit or the current limit's band."""
    energy_j: float
    """∫E·I dt over the episode, J (negative where the motor returns energy)."""


@dataclass(frozen=True)
class LoopCurves:
    """A joint loop's responses, for plots: on the sweep ω (rad/s) L, S and T = 1 - S, and T's step response."""

    omega: np.ndarray
    loop: np.ndarray
    sensitivity: np.ndarray
    step_t: np.ndarray
    step_y: np.ndarray


@dataclass(frozen=True)
class Analysis:
    """A gain set's figures on one scenario: per joint (`joints`), with the episode's ITSE."""

    preset: str
    controller: str
    scenario: dict
    gains: tuple[float, ...]
    itse: float
    joints: tuple[JointAnalysis, ...]
    curves: tuple[LoopCurves, ...] = field(default=(), repr=False, compare=False)
    """Per joint, the loop's responses (empty for computed torque)."""

    def to_json(self) -> dict:
        """The JSON document of `puma560 analyze --json` (NaN and inf written as strings)."""
        def value(x: object) -> object:
            return x if not isinstance(x, float) or math.isfinite(x) else str(x)

        return {"preset": self.preset, "controller": self.controller, "scenario": self.scenario,
                "gains": list(self.gains), "itse": value(self.itse),
                "joints": [{k: value(v) for k, v in asdict(j).items()} for j in self.joints]}

    def table(self) -> str:
        """The figures as a text table, a row per figure and a column per joint ("-": does not apply; a loop
        that is not stable says "unstable" in its row `stable`)."""
        def cell(value: object) -> str:
            if value is None:
                return "-"
            if isinstance(value, bool):
                return "yes" if value else "unstable"
            return format(value, ".4g")

        rows = [f"{'figure':24s}" + "".join(f"{'joint ' + str(j.joint):>12s}" for j in self.joints)]
        for name in FIGURES:
            rows.append(f"{name:24s}" + "".join(f"{cell(getattr(j, name)):>12s}" for j in self.joints))
        return "\n".join(rows)

    def worst(self, name: str) -> float | None:
        """The worst joint's value of a figure: the largest, but the smallest of a margin or a bandwidth (joints
        whose figure is None left out: an unstable loop shows in its Ms, inf)."""
        values = [getattr(j, name) for j in self.joints if getattr(j, name) is not None]
        if not values:
            return None
        smaller_is_worse = name in ("gain_margin", "phase_margin_deg", "bandwidth_rad_s", "slowest_pole_damping")
        if name == "gain_reduction_margin":
            smaller_is_worse = False
        return float(min(values) if smaller_is_worse else max(values))


FIGURES = tuple(f.name for f in fields(JointAnalysis) if f.name != "joint")
"""The figures of a joint, in the order of the printed table."""


def analyze(gains: np.ndarray, trajectory: object = "circle", disturbance: object = False,
            **options: object) -> Analysis:
    """The figures of a gain set (18,) (computed torque: (12,)) on a scenario: any `EpisodeOptions` field as a
    keyword (`preset="hardware"`, `payload=2.5`, ...), as for `puma_env.evaluate`."""
    with Episode(trajectory=trajectory, disturbance=disturbance, **options) as episode:
        o = episode.options
        g = check_gains(gains, o.controller)[0]
        traced = trace(episode, g)
        itse = float(episode.run(g).itse[0])
        armature = episode.disturbance_torque if o.disturbance_entry == "armature_voltage" else 0.0
    if o.controller == "pid":
        loops, curves = _loop_figures(g, o)
    else:
        loops, curves = [dict.fromkeys(_LOOP_FIGURES)] * params.NJOINTS, ()
    effort = _effort_figures(traced, o, armature)
    joints = tuple(JointAnalysis(joint=j + 1, **loops[j], **effort[j]) for j in range(params.NJOINTS))
    return Analysis(o.preset, o.controller, scenario_of(o), tuple(float(x) for x in g), itse, joints, curves)


def scenario_of(options: EpisodeOptions) -> dict:
    """The scenario options that define an analysis' episode, as JSON values (a callable path by its name)."""
    trajectory = options.trajectory if isinstance(options.trajectory, str) else getattr(options.trajectory, "name",
                                                                                        "custom")
    return {"trajectory": trajectory, "disturbance": bool(options.disturbance) if not callable(options.disturbance)
            else "custom", "duration": options.duration, "payload": options.payload,
            "mass_scale": options.mass_scale, "friction_scale": options.friction_scale, "height": options.height,
            "feedforward": options.feedforward}


_LOOP_FIGURES = FIGURES[: FIGURES.index("peak_voltage")]
"""The figures of the linear loop (the rest are the episode's)."""


@dataclass(frozen=True)
class _JointLoop:
    """One joint's linear loop as polynomials in z (ascending powers, `numpy.polynomial` order), on the model
    the Ms bound is checked on (`robustness.loop_polynomials`): L = feedback/a0, T = feedback/(a0 + feedback),
    and C·S = measured·den_q/((a0 + feedback)·num_q), with `measured` the controller's part on the measured
    angle (the derivative too, where it differentiates the angle) and num_q/den_q the plant from voltage to
    angle."""

    feedback: np.ndarray
    a0: np.ndarray
    measured: np.ndarray
    num_q: np.ndarray
    den_q: np.ndarray
    timestep: float

    def transfer_function(self) -> object:
        """L as a python-control discrete transfer function (descending powers, leading zeros trimmed)."""
        import control

        return control.tf(np.trim_zeros(self.feedback[::-1], "f"), np.trim_zeros(self.a0[::-1], "f"), self.timestep)

    def loop(self, z: np.ndarray) -> np.ndarray:
        """L(z)."""
        return P.polyval(z, self.feedback) / P.polyval(z, self.a0)

    def control_sensitivity(self, z: np.ndarray) -> np.ndarray:
        """C·S(z), V/rad: from the measured angle to the voltage."""
        char = self.a0 + self.feedback
        return P.polyval(z, self.measured) * P.polyval(z, self.den_q) / (P.polyval(z, char) * P.polyval(z, self.num_q))


def _joint_loops(gains: np.ndarray, options: EpisodeOptions) -> list[_JointLoop]:
    """The six joint loops of a PID gain set (18,) under the episode's servo (delay, derivative filter) and arm."""
    from puma_env.episodes import robustness

    h = options.timestep
    plant = robustness.loop_plant(options.payload, options.mass_scale, options.friction_scale)
    polys = robustness.loop_polynomials(h, bool(options.control_delay), options.derivative_filter, plant)
    loops = []
    for j, (num_q, den_q, _, _) in enumerate(robustness.plant_polynomials(h, plant)):
        kp, ki, kd = gains[j], gains[6 + j], gains[12 + j]
        a0, a1, a2, a3 = polys[j]
        feedback = kp * a1 + ki * a2 + kd * a3
        measured = feedback if options.derivative_filter is not None else kp * a1 + ki * a2
        loops.append(_JointLoop(feedback, a0, measured, num_q, den_q, h))
    return loops


def _step_figures(loop: object) -> tuple[dict, np.ndarray, np.ndarray]:
    """T's step response of a stable loop L: its rise time (10-90%), overshoot (a fraction) and 2% settling
    time, and the response (t, s; y)."""
    import control

    response = control.step_response(control.feedback(loop, 1))
    step = control.step_info(response.outputs, response.time, SettlingTimeThreshold=0.02)
    return ({"rise_time_s": float(step["RiseTime"]), "overshoot": float(step["Overshoot"]) / 100.0,
             "settling_time_s": float(step["SettlingTime"])}, response.time, response.outputs)


def _loop_figures(gains: np.ndarray, options: EpisodeOptions) -> tuple[list[dict], tuple[LoopCurves, ...]]:
    """Per joint, the linear loop's figures (see the module docstring) and its curves. The margins and the step
    response apply to a stable closed loop only: an unstable one has them None (and Mt inf)."""
    from puma_env.episodes import robustness
    from puma_env.episodes.servo import COUNTS_PER_RADIAN

    h = options.timestep
    plant = robustness.loop_plant(options.payload, options.mass_scale, options.friction_scale)
    structure = {"timestep": h, "delay": bool(options.control_delay),
                 "derivative_filter": options.derivative_filter, "plant": plant}
    ms = robustness.max_sensitivity(gains, **structure)[0]
    s = robustness.sensitivity(gains, **structure)[0]
    poles = robustness.closed_loop_poles(gains, **structure)[0]
    omega = robustness.sweep_frequencies(h)
    z = np.exp(1j * omega * h)
    out, curves = [], []
    for j, joint in enumerate(_joint_loops(gains, options)):
        stable = bool(ms[j] < np.inf)
        loop = joint.transfer_function()
        margins = _margins(loop, h, (float(omega[0]), float(omega[-1])))
        t = 1.0 - s[j]
        below = np.flatnonzero(np.abs(t) < 1 / math.sqrt(2))
        dominant = poles[j][np.argmax(np.abs(poles[j]))]
        pole_s = np.log(complex(dominant)) / h
        if stable:
            step, step_t, step_y = _step_figures(loop)
        else:
            margins |= dict.fromkeys(_MARGINS)
            step, step_t, step_y = dict.fromkeys(("rise_time_s", "overshoot", "settling_time_s")), np.empty(0), \
                np.empty(0)
        curves.append(LoopCurves(omega, joint.loop(z), s[j], step_t, step_y))
        noise = float(np.max(np.abs(joint.control_sensitivity(z))))
        out.append({
            "stable": stable,
            "ms": float(ms[j]),
            "mt": float(np.max(np.abs(t))) if stable else math.inf,
            **margins,
            "bandwidth_rad_s": float(omega[below[0]]) if below.size else math.nan,
            "slowest_pole_damping": float(-pole_s.real / abs(pole_s)) if abs(pole_s) > 0 else 1.0,
            **step,
            "noise_gain": noise,
            "noise_gain_per_count": noise / COUNTS_PER_RADIAN[j] if options.encoder_quantization else None,
        })
    return out, tuple(curves)


_MARGINS = ("gain_margin", "gain_reduction_margin", "phase_margin_deg")
"""The margins: the distances of a stable loop from instability (None for an unstable one)."""


def _margins(loop: object, timestep: float, band: tuple[float, float]) -> dict:
    """The gain margin (the factor by which the gain may rise; inf if it may rise without end), the gain
    reduction margin of a conditionally stable loop (the factor by which it may fall; None if it may fall to
    zero), and the phase margin, with their crossovers, rad/s, all within the sweep's `band` (rad/s).

    python-control finds every crossing of |L| = 1 and of the negative real axis on the frequency response
    (its polynomial method is ill-conditioned here, with the integrators' poles at z = 1); crossings it
    reports that the response does not confirm (at ω = 0), and those outside the band, are dropped: far below
    the sweep's lowest frequency the phase of a loop with two integrators lies within a hair of -180°, and a
    crossing found there is the solver's, not the loop's (its closed loop stays stable for every smaller gain).
    """
    import control

    gms, pms, _, w_pcs, w_gcs, _ = control.stability_margins(loop, returnall=True, method="frd")
    response = lambda w: complex(loop(np.exp(1j * w * timestep)))  # noqa: E731
    low, high = band
    phase = [(g, w) for g, w in zip(gms, w_pcs, strict=True) if low <= w <= high and g > 0
             and response(w).real < 0 and abs(response(w).imag) <= 1e-4 * abs(response(w))]
    gain = [(p, w) for p, w in zip(pms, w_gcs, strict=True) if low <= w <= high
            and abs(abs(response(w)) - 1) <= 1e-4]
    rising = [(g, w) for g, w in phase if g > 1]
    falling = [(g, w) for g, w in phase if g < 1]
    gm, w_pc = min(rising) if rising else (math.inf, math.nan)
    pm, w_gc = min(gain) if gain else (math.inf, math.nan)
    return {"gain_margin": float(gm), "phase_crossover_rad_s": float(w_pc),
            "gain_reduction_margin": float(max(falling)[0]) if falling else None,
            "phase_margin_deg": float(pm), "gain_crossover_rad_s": float(w_gc)}


def _effort_figures(traced: EpisodeTrace, options: EpisodeOptions,
                    armature_disturbance: np.ndarray | float) -> list[dict]:
    """Per joint, the episode's voltage, current, saturation and energy (see the module docstring);
    `armature_disturbance` (steps, 6), V, is the part of the traced voltage that enters after the amplifier
    (D as an armature voltage): the amplifier's limits hold the rest, so saturation is judged on the rest."""
    h = options.timestep
    current = traced.current
    voltage = traced.voltage
    if voltage is None or current is None:
        nan = math.nan
        peak = [nan] * params.NJOINTS if current is None else np.abs(current).max(axis=0)
        return [{"peak_voltage": nan, "rms_voltage": nan, "peak_current": float(peak[j]),
                 "saturation_fraction": nan, "energy_j": nan} for j in range(params.NJOINTS)]
    amplifier = voltage - armature_disturbance  # what the amplifier puts out, the part its limits hold
    saturated = np.zeros(voltage.shape, dtype=bool)
    if options.voltage_limit is not None:
        saturated |= np.abs(amplifier) >= options.voltage_limit * (1 - SATURATION_TOLERANCE)
    if options.current_limit is not None:
        emf = np.array([m.Ke * m.N for m in params.MOTORS]) * traced.qd[:-1]
        band = np.array([m.R for m in params.MOTORS]) * np.broadcast_to(options.current_limit, (params.NJOINTS,))
        saturated |= np.abs(amplifier - emf) >= band * (1 - SATURATION_TOLERANCE)
    power = voltage * (current[1:] + current[:-1]) / 2
    return [{"peak_voltage": float(np.abs(voltage[:, j]).max()),
             "rms_voltage": float(np.sqrt(np.mean(voltage[:, j] ** 2))),
             "peak_current": float(np.abs(current[:, j]).max()),
             "saturation_fraction": float(saturated[:, j].mean()),
             "energy_j": float(power[:, j].sum() * h)} for j in range(params.NJOINTS)]
