"""What a tuned PID is in control-engineering terms: each joint loop's margins, and the episode's effort.

Two views of one gain set, the figures by which Garpinger, Hägglund and
Åström ("Criteria and trade-offs in PID design", IFAC PID 2012) judge a PID:

* the joint loops, linear, each with the other five closed, exactly the model
  the Ms bound is checked on (`puma_env.episodes.robustness`: the coupled arm
  at qn, with the preset's delay and derivative filter, on the scenario's
  arm): the maximum sensitivity Ms and complementary sensitivity Mt, the
  gain margin (from the arm's poles: the factor on the loop's gains at which
  it goes unstable) and the phase margin with their frequencies, the closed
  loop's bandwidth (where |T| falls below 1/√2) and its slowest pole's
  damping, the step response of T = 1 - S (rise 10-90%, overshoot, 2%
  settling time, python-control's `step_info`), the noise gain max_ω |C·S|
  from the measured angle to the voltage (V/rad, and V per encoder count
  where the encoders are quantized), and how far the model's loop is from
  the simulated arm's own (its stepping linearized at qn,
  `puma_env.episodes.linearization`) up to the crossover, in gain and phase;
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
    """Whether the arm's linear closed loop is stable (every pole of the six loops together inside the unit
    circle); the margins and the step response are of a stable loop, None for an unstable one."""
    ms: float | None
    """Maximum sensitivity, max_ω |S|, S = 1/(1 + L)."""
    mt: float | None
    """Maximum complementary sensitivity, max_ω |T|, T = L/(1 + L)."""
    gain_margin: float | None
    """The factor by which the loop gain (its kp, ki, kd together, the other joints held) may rise before the
    arm goes unstable (inf: a thousandfold and more); None for an arm that is unstable already."""
    gain_reduction_margin: float | None
    """The factor below 1 by which the loop gain may fall before it goes unstable, for a conditionally stable
    loop (the PID's integral on the motor's integrator makes most of them so); None where it may fall a
    thousandfold, or the arm is unstable."""
    phase_margin_deg: float | None
    """180° plus L's phase where |L| = 1 (the crossing nearest -180°); None for an unstable arm."""
    gain_crossover_rad_s: float | None
    """Where |L| = 1."""
    phase_crossover_rad_s: float | None
    """The frequency at which the arm goes unstable when the loop gain rises by the gain margin (NaN where it
    never does)."""
    model_mismatch_gain: float | None
    """The largest relative gap in |L| between the simulated arm's own loop (its stepping linearized,
    `puma_env.episodes.linearization`) and the loop model's, up to the gain crossover."""
    model_mismatch_phase_deg: float | None
    """The same in L's phase, degrees."""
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
    """A joint loop's responses, for plots: on the sweep ω (rad/s) L, S and T = 1 - S, T's step response, and the
    simulated arm's own L (`puma_env.episodes.linearization`)."""

    omega: np.ndarray
    loop: np.ndarray
    sensitivity: np.ndarray
    step_t: np.ndarray
    step_y: np.ndarray
    simulated_loop: np.ndarray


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
        """The JSON document of `puma560 analyze --json` (NaN and inf written as strings): the figures per joint,
        and `model_mismatch`, the worst joint's gap between the simulated arm's loop and the model's (None for
        computed torque)."""
        def value(x: object) -> object:
            return x if not isinstance(x, float) or math.isfinite(x) else str(x)

        gain, phase = self.worst("model_mismatch_gain"), self.worst("model_mismatch_phase_deg")
        mismatch = None if gain is None else {"gain": gain, "phase_deg": phase}
        return {"preset": self.preset, "controller": self.controller, "scenario": self.scenario,
                "gains": list(self.gains), "itse": value(self.itse), "model_mismatch": mismatch,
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
            "feedforward": options.feedforward, **({"observer": options.observer} if options.observer else {})}


_LOOP_FIGURES = FIGURES[: FIGURES.index("peak_voltage")]
"""The figures of the linear loop (the rest are the episode's)."""


STEP_HORIZON = (1.0, 5.0)
"""The step response's horizon, s: ten time constants of the slowest pole, within these bounds."""


def _loop_figures(gains: np.ndarray, options: EpisodeOptions) -> tuple[list[dict], tuple[LoopCurves, ...]]:
    """Per joint, the linear loop's figures (see the module docstring) and its curves, the simulator's loop
    beside the model's."""
    from puma_env.episodes import robustness
    from puma_env.episodes.hardware import servo_settings
    from puma_env.episodes.linearization import simulated_plant
    from puma_env.episodes.servo import COUNTS_PER_RADIAN

    h = options.timestep
    delay, derivative_filter = bool(options.control_delay), options.derivative_filter
    plant = robustness.sampled_plant(h, robustness.loop_plant(options.payload, options.mass_scale,
                                                               options.friction_scale))
    observer = servo_settings(options).observer
    structure = (h, delay, derivative_filter)
    omega = robustness.sweep_frequencies(h)
    found = robustness.modes(gains, *structure, plant, observer)
    stable = bool(found.radius[0] < 1.0)
    sensitivity = found.sensitivity(omega, h)[0]
    loop = 1.0 / sensitivity - 1.0
    simulated = 1.0 / robustness.modes(gains, *structure, simulated_plant(options), observer).sensitivity(
        omega, h)[0] - 1.0
    peak = found.peak(h)[0]
    angle_part = robustness.controller_responses(gains, omega, *structure, observer)[0][0].T     # (6, F)
    out, curves = [], []
    for j in range(params.NJOINTS):
        t = 1.0 - sensitivity[j]
        margins = _margins(gains, j, omega, loop[j], structure, plant, observer) if stable else _UNSTABLE_MARGINS
        step_t, step_y = _step_response(found, j, h) if stable else (np.empty(0), np.empty(0))
        step = control_step_info(step_y, step_t) if stable else {}
        below = np.flatnonzero(np.abs(t) < 1 / math.sqrt(2))
        curves.append(LoopCurves(omega, loop[j], sensitivity[j], step_t, step_y, simulated[j]))
        noise = float(np.max(np.abs(angle_part[j] * sensitivity[j])))
        out.append({
            "stable": stable,
            "ms": float(peak[j]) if stable else math.inf,
            "mt": float(np.max(np.abs(t))) if stable else math.inf,
            **margins,
            **_mismatch(omega, loop[j], simulated[j], margins["gain_crossover_rad_s"]),
            "bandwidth_rad_s": float(omega[below[0]]) if below.size else math.nan,
            "slowest_pole_damping": _slowest_damping(found, j, h),
            "rise_time_s": float(step["RiseTime"]) if stable else None,
            "overshoot": float(step["Overshoot"]) / 100.0 if stable else None,
            "settling_time_s": float(step["SettlingTime"]) if stable else None,
            "noise_gain": noise,
            "noise_gain_per_count": noise / COUNTS_PER_RADIAN[j] if options.encoder_quantization else None,
        })
    return out, tuple(curves)


RESOLVED_LOOP_GAIN = 1e6
"""Above this |L| the loop's S = 1/(1 + L) is within a millionth of 0, where L = 1/S - 1 from the modal S
carries the round-off of the plant's differences, not the loop (a loop with the disturbance observer and the
integrator reaches |L| ~ 1e11 at 0.01 rad/s): `model_mismatch` compares the loops below it."""
_UNSTABLE_MARGINS = {"gain_margin": None, "phase_crossover_rad_s": math.nan, "gain_reduction_margin": None,
                     "phase_margin_deg": None, "gain_crossover_rad_s": math.nan}
"""An unstable arm's loops have no margins (its table says "unstable" in the row `stable`)."""


def _margins(gains: np.ndarray, joint: int, omega: np.ndarray, loop: np.ndarray, structure: tuple,
             plant: object, observer: object) -> dict:
    """A stable loop's gain margin (the factor on its kp, ki, kd together, the other joints held, at which the
    coupled arm goes unstable; inf if it stays stable to a thousandfold), its gain reduction margin (the factor
    below 1 at which it does, for a conditionally stable loop; None if it may fall a thousandfold), the
    frequency at which the arm goes unstable at the gain margin, and the phase margin at the crossover of
    |L| = 1 nearest to -180°, with that crossover, rad/s.

    The margins come from the arm's poles (`robustness.stability_factor`), not from crossings of the sweep,
    so a loop whose phase creeps along -180° at low frequency (the paper's type-2 loops) reports no
    spurious margin there.
    """
    from puma_env.episodes import robustness

    h = structure[0]
    rise = robustness.stability_factor(gains, joint, True, *structure, plant, observer)
    fall = robustness.stability_factor(gains, joint, False, *structure, plant, observer)
    crossing = math.nan
    if rise is not None:
        poles = robustness.closed_loop_poles(robustness.scaled_loop(gains, joint, rise * (1 + 1e-5)), *structure,
                                             plant, observer)[0]
        crossing = float(abs(np.angle(poles[np.argmax(np.abs(poles))])) / h)
    magnitude = np.log(np.abs(loop))
    crossings = np.flatnonzero(np.sign(magnitude[:-1]) != np.sign(magnitude[1:]))
    pm, w_gc = math.inf, math.nan
    for k in crossings:
        share = magnitude[k] / (magnitude[k] - magnitude[k + 1])
        w = float(np.exp(np.log(omega[k]) + share * np.log(omega[k + 1] / omega[k])))
        value = loop[k] + share * (loop[k + 1] - loop[k])
        margin = float(np.degrees(np.angle(-value)))
        if abs(margin) < abs(pm):
            pm, w_gc = margin, w
    return {"gain_margin": math.inf if rise is None else rise, "phase_crossover_rad_s": crossing,
            "gain_reduction_margin": fall, "phase_margin_deg": pm, "gain_crossover_rad_s": w_gc}


def _mismatch(omega: np.ndarray, model: np.ndarray, simulated: np.ndarray, crossover: float) -> dict:
    """The largest relative gap in |L| and in L's phase (deg) between the simulator's loop and the model's, up
    to the model's gain crossover (the whole sweep where there is none), where |L| < `RESOLVED_LOOP_GAIN`."""
    upto = omega <= crossover if np.isfinite(crossover) else np.ones(len(omega), bool)
    upto &= np.abs(model) < RESOLVED_LOOP_GAIN
    ratio = simulated[upto] / model[upto]
    return {"model_mismatch_gain": float(np.max(np.abs(np.abs(ratio) - 1.0))),
            "model_mismatch_phase_deg": float(np.max(np.abs(np.degrees(np.angle(ratio)))))}


def _slowest_damping(found: object, joint: int, timestep: float) -> float:
    """Damping ratio of the closed-loop pole nearest the unit circle among those the joint's loop shows (a
    residue of its sensitivity above 1e-6 of its largest), mapped to s = ln(z)/h."""
    residues = np.abs(found.residues[0, joint])
    shown = residues > 1e-6 * residues.max()
    poles = found.poles[0][shown]
    pole_s = np.log(complex(poles[np.argmax(np.abs(poles))])) / timestep
    return float(-pole_s.real / abs(pole_s)) if abs(pole_s) > 0 else 1.0


def _step_response(found: object, joint: int, timestep: float) -> tuple[np.ndarray, np.ndarray]:
    """T = 1 - S_jj's response to a unit step of the reference, from its modes: T(z) = -Σ_i r_i/(z - λ_i), so
    its impulse response is -Σ_i r_i·λ_i^(k-1) for k >= 1; over ten time constants of the slowest pole."""
    poles, residues = found.poles[0], found.residues[0, joint]
    slowest = np.min(np.abs(np.log(poles[np.abs(residues) > 1e-6 * np.abs(residues).max()]))) / timestep
    horizon = float(np.clip(10.0 / slowest, *STEP_HORIZON)) if slowest > 0 else STEP_HORIZON[1]
    k = np.arange(1, round(horizon / timestep) + 1)
    impulse = -(poles[None, :] ** (k[:, None] - 1) @ residues).real
    return np.concatenate([[0.0], k * timestep]), np.concatenate([[0.0], np.cumsum(impulse)])


def control_step_info(response: np.ndarray, times: np.ndarray) -> dict:
    """python-control's `step_info` of a step response (rise 10-90%, overshoot, 2% settling)."""
    import control

    return control.step_info(response, timepts=times, SettlingTimeThreshold=0.02)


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
