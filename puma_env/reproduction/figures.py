"""Figures written as PNG.

Each is drawn on its own `matplotlib.figure.Figure`, never through `pyplot`,
so importing or using this module neither opens a window nor changes the
user's matplotlib backend, and it works on a machine without a display.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib import ticker
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from puma_env.rundir import atomic_file
from tuners import Result

if TYPE_CHECKING:
    from puma_env.episodes.analysis import Analysis


def _save(fig: Figure, path: str | Path) -> None:
    """Lay out and write `fig` atomically, in the format of the path's suffix."""
    fig.tight_layout()
    with atomic_file(path, "wb") as fh:
        fig.savefig(fh, format=Path(path).suffix.lstrip(".") or "png")


class DistinctFormatter(ticker.Formatter):
    """Tick labels with the fewest significant digits (at least 2) that tell every label of the axis apart and
    round none of them by more than a hundredth of the ticks' spacing, written out in positional notation
    ("100", "0.003", not "1e+02")."""

    def __call__(self, x: float, pos: int | None = None) -> str:
        return self.format_ticks([x])[0]

    def format_ticks(self, values: list[float]) -> list[str]:
        spacing = float(np.min(np.diff(np.sort(values)))) if len(values) > 1 else 0.0
        for digits in range(2, 17):
            labels = [np.format_float_positional(v, precision=digits, fractional=False, trim="-") for v in values]
            if len(set(labels)) == len(labels) and all(abs(float(t) - v) <= 0.01 * spacing
                                                       for t, v in zip(labels, values, strict=True)):
                break
        return labels


LABELLED_DECADES = 3
"""Up to this many decades a log axis labels 1, 2 and 5 of each; beyond, the powers of ten only."""


def log_y(ax: Axes) -> None:
    """A log y axis labelled in plain numbers that differ from one another.

    Over a decade or more: 1, 2 and 5 of each decade ("0.5, 1, 2, 5" rather than matplotlib's "10^0" with
    unlabelled minor ticks between, where a converged ITSE of 0.709 would lie below the last label). Over less (a
    converged run's best ITSE may vary in its sixth digit) matplotlib's minor ticks repeat a rounded label
    ("6.9358e-1" five times), so the axis takes evenly spaced ticks labelled with as many digits as tell them
    apart."""
    ax.set_yscale("log")
    low, high = ax.get_ylim()
    if high >= 10 * low:
        subs = (1.0, 2.0, 5.0) if high <= 10**LABELLED_DECADES * low else (1.0,)
        ax.yaxis.set_major_locator(ticker.LogLocator(subs=subs))
        ax.yaxis.set_minor_formatter(ticker.NullFormatter())
    else:
        ax.yaxis.set_major_locator(ticker.MaxNLocator(nbins=5))
        ax.yaxis.set_minor_locator(ticker.NullLocator())
    ax.yaxis.set_major_formatter(DistinctFormatter())


def convergence_plot(result: Result, path: str | Path, title: str | None = None) -> None:
    """Best (and mean) ITSE per iteration, like the paper's Figs. 4-8; log scale."""
    fig = Figure(figsize=(7, 4.2), dpi=120)
    ax = fig.subplots()
    title = title or f"{result.method}: best ITSE {result.fun:.4g} after {result.nfev} evaluations"
    if not result.history:
        _no_iteration(ax, title, result.nfev)
        _save(fig, path)
        return
    it = np.array([r.iteration for r in result.history])
    best = np.array([r.best for r in result.history])
    mean = np.array([r.mean for r in result.history])
    ax.plot(it, best, label="best", color="tab:blue", lw=1.8)
    finite = np.isfinite(mean)
    if finite.any():
        ax.plot(it[finite], mean[finite], label="mean", color="tab:orange", lw=1.0, alpha=0.8)
    switch = result.extra.get("switch_iteration")
    if switch is not None:
        ax.axvline(switch, color="grey", ls="--", lw=1, label=f"switch after iteration {switch}")
    log_y(ax)
    ax.set_xlabel("iteration (generation)")
    ax.set_ylabel("ITSE")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    _save(fig, path)


def _no_iteration(ax: Axes, title: str, nfev: int) -> None:
    """A panel without a curve: a run whose budget ended before its first iteration has no history."""
    ax.text(0.5, 0.5, f"no iteration\n({nfev} episodes, fewer than one iteration)", ha="center", va="center",
            transform=ax.transAxes)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title)


def _one_episode(ax: Axes, name: str, best: list[float], scenario: str) -> None:
    """A panel for a method whose runs are one episode each (MIGO designs on the loop model and scores once):
    no curve to draw, its ITSE as a point at episode 1 with its value written beside it."""
    value = float(np.median(best))
    ax.plot([1], [value], "o", color="tab:blue", label="one episode per run")
    ax.annotate(f"ITSE {value:.4g}", (1, value), textcoords="offset points", xytext=(8, 6), fontsize=8)
    ax.set_xticks([1])
    ax.set_title(name)
    ax.set_xlabel("episodes")
    ax.set_ylabel(f"best ITSE ({scenario})")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)


def _end_value(curve: np.ndarray) -> str:
    """A curve's last value with the digits that its own range needs to be told apart (at least 4): a search
    that converged in the seventh digit ends at 0.70904122, one that fell from 7 at 0.709."""
    finite = curve[np.isfinite(curve)]
    spread = (finite.max() - finite.min()) / abs(finite[-1]) if finite[-1] else 0.0
    digits = 4 if spread <= 0 else max(4, int(np.ceil(-np.log10(spread))) + 2)
    return f"{finite[-1]:.{digits}g}"


def convergence_over_seeds(runs: dict[str, list[Result]], path: str | Path, scenario: str) -> Figure:
    """Median best ITSE over seeds against episodes, min-max band, one panel per method (Figs. 4-8); a
    method none of whose runs finished an iteration says so in its panel, and the band and median are over
    the runs that did."""
    names = list(runs)
    cols = 3
    rows = int(np.ceil(len(names) / cols))
    fig = Figure(figsize=(4.2 * cols, 3.2 * rows), dpi=110)
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax, name in zip(axes.flat, names, strict=False):
        iterated = [r for r in runs[name] if r.history]
        if not iterated:
            _no_iteration(ax, name, max(r.nfev for r in runs[name]))
            continue
        if max(r.nfev for r in iterated) == 1:
            _one_episode(ax, name, [r.history[-1].best for r in iterated], scenario)
            continue
        grid = np.linspace(1, max(r.nfev for r in iterated), 200)
        curves = []
        for r in iterated:
            nfev = np.array([h.nfev for h in r.history])
            best = np.array([h.best for h in r.history])
            idx = np.clip(np.searchsorted(nfev, grid, side="right") - 1, 0, len(best) - 1)
            curves.append(np.where(grid >= nfev[0], best[idx], np.nan))
        curves = np.array(curves)
        seeds = f"{len(curves)}" if len(curves) == len(runs[name]) else f"{len(curves)} of {len(runs[name])}"
        seeds += " seed" if seeds == "1" else " seeds"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # columns before a run's first record are all NaN
            ax.fill_between(grid, np.nanmin(curves, axis=0), np.nanmax(curves, axis=0), alpha=0.25,
                            color="tab:blue", label=f"min-max over {seeds}")
            median = np.nanmedian(curves, axis=0)
            ax.plot(grid, median, color="tab:blue", lw=1.6, label=f"median best, {_end_value(median)} at the end")
        log_y(ax)
        ax.xaxis.set_major_locator(ticker.MaxNLocator(nbins=4, integer=True))
        ax.set_title(name)
        ax.set_xlabel("episodes")
        ax.set_ylabel(f"best ITSE ({scenario})")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(names):]:
        ax.axis("off")
    _save(fig, path)
    return fig


def joint_tracking(traces: dict[str, object], path: str | Path, title: str) -> None:
    """Desired and actual joint angles of several controllers, one panel per joint (Figs. 9-12)."""
    first = next(iter(traces.values()))
    fig = Figure(figsize=(11, 8), dpi=110)
    axes = fig.subplots(3, 2, sharex=True)
    for j, ax in enumerate(axes.flat):
        ax.plot(first.t, np.rad2deg(first.q_ref[:, j]), color="black", lw=1.2, label="desired")
        for (label, tr), color in zip(traces.items(), ("tab:red", "tab:blue", "tab:green"), strict=False):
            ax.plot(tr.t, np.rad2deg(tr.q[:, j]), color=color, lw=1.0, ls="--", label=label)
        ax.set_ylabel(f"q{j + 1} (deg)")
        ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title)
    _save(fig, path)


ERROR_FLOOR_MM = 1e-3
"""Lowest error the log-scale panels show, mm: an error norm of exactly zero has no logarithm."""


def cartesian_tracking(traces: dict[str, object], path: str | Path, title: str) -> Figure:
    """Desired and actual x-y path (Fig. 13) and the x, y errors over time (Fig. 14), per controller, on the
    paper's fixed axes; below them the error norm in mm on a log scale shared by all columns, where a tuned
    controller's millimetre shows beside the untuned centimetre. Returns the figure it wrote."""
    n = len(traces)
    fig = Figure(figsize=(4.4 * n, 10.5), dpi=110)
    axes = fig.subplots(3, n, squeeze=False, gridspec_kw={"height_ratios": [1.25, 1, 1]})
    for k, (label, tr) in enumerate(traces.items()):
        ax = axes[0, k]
        ax.plot(tr.tool_ref[:, 0], tr.tool_ref[:, 1], color="black", lw=1.2, label="desired")
        ax.plot(tr.tool[:, 0], tr.tool[:, 1], color="tab:orange", lw=1.0, label="actual")
        ax.set_xlim(0.15, 0.55)
        ax.set_ylim(0.0, 0.4)
        ax.set_aspect("equal")
        ax.set_title(label)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.legend(fontsize=8)
        ax.grid(True, alpha=0.3)
        err = axes[1, k]
        err.plot(tr.t, tr.tool_ref[:, 0] - tr.tool[:, 0], lw=1.0, label="dx")
        err.plot(tr.t, tr.tool_ref[:, 1] - tr.tool[:, 1], lw=1.0, label="dy")
        err.set_ylim(-0.1, 0.1)
        err.set_xlabel("t (s)")
        err.set_ylabel("error (m), the paper's axis")
        err.legend(fontsize=8)
        err.grid(True, alpha=0.3)
        norm = axes[2, k]
        error_mm = 1e3 * np.linalg.norm(tr.tool_ref[:, :2] - tr.tool[:, :2], axis=1)
        norm.plot(tr.t, np.maximum(error_mm, ERROR_FLOOR_MM), color="tab:red", lw=1.0, label="|(dx, dy)|")
        norm.set_yscale("log")
        norm.set_xlabel("t (s)")
        norm.set_ylabel("error norm (mm), log scale")
        norm.grid(True, which="both", alpha=0.3)
        norm.legend(fontsize=8)
    lows, highs = zip(*(ax.get_ylim() for ax in axes[2]), strict=True)
    for ax in axes[2]:
        ax.set_ylim(min(lows), max(highs))
    fig.suptitle(title)
    _save(fig, path)
    return fig


LEGEND_ROOM = 0.3
"""The bar panels' room above the tallest bar, as a fraction of their log range: the legend sits there."""


def itse_bars(ours: dict[str, list[float]], paper: dict[str, tuple[float, ...]], scenarios: tuple[str, ...],
              path: str | Path) -> Figure:
    """Table II as grouped bars, ours (median over seeds) beside the paper's, log scale; the figure, written."""
    methods = list(ours)
    fig = Figure(figsize=(4.0 * len(scenarios), 3.8), dpi=110)
    axes = fig.subplots(1, len(scenarios))
    x = np.arange(len(methods))
    for s, ax in enumerate(axes):
        ax.bar(x - 0.2, [ours[m][s] for m in methods], 0.4, label="this model (median)", color="tab:blue")
        ax.bar(x + 0.2, [paper.get(m, (np.nan,) * len(scenarios))[s] for m in methods], 0.4, label="paper",
               color="tab:gray")
        ax.set_xticks(x, methods, rotation=45, ha="right", fontsize=8)
        ax.set_yscale("log")
        low, high = ax.get_ylim()
        ax.set_ylim(low, high * (high / low) ** LEGEND_ROOM)
        log_y(ax)
        ax.set_title(scenarios[s])
        ax.grid(True, axis="y", which="both", alpha=0.3)
    axes[0].set_ylabel("ITSE")
    axes[-1].legend(fontsize=8, loc="upper right")
    _save(fig, path)
    return fig


def loop_plots(analysis: Analysis, out_dir: str | Path) -> list[Path]:
    """Per joint, `joint<j>.png` in out_dir: the Bode plot of L, |S| and |T| with the Ms and Mt marks, and the
    step response of T (`puma_env.episodes.analysis`; none for an unstable loop, whose margins are None too);
    the paths written. An analysis without loop curves (computed torque) has none to plot: nothing is written."""
    if not analysis.curves:
        return []
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for figures, curves in zip(analysis.joints, analysis.curves, strict=True):
        fig = Figure(figsize=(11, 7.5), dpi=110)
        (gain, phase), (sens, step) = fig.subplots(2, 2).reshape(2, 2)
        w = curves.omega
        for values, style, label in ((curves.loop, {"color": "C0"}, "loop model"),
                                     (curves.simulated_loop, {"color": "C3", "ls": "--"}, "simulated arm")):
            gain.semilogx(w, 20 * np.log10(np.abs(values)), label=label, **style)
            degrees = np.degrees(np.unwrap(np.angle(values)))
            phase.semilogx(w, degrees - 360.0 * np.ceil(degrees[0] / 360.0), label=label, **style)  # from (-360, 0]
        gain.axhline(0.0, color="0.6", lw=0.8)
        gain.set(ylabel="|L| (dB)", title=f"joint {figures.joint}: loop L, the other joints closed")
        gain.legend(fontsize=8)
        phase.axhline(-180.0, color="0.6", lw=0.8)
        margins = (f"GM {figures.gain_margin:.3g}, PM {figures.phase_margin_deg:.3g}°; model vs simulated: "
                   f"{100 * figures.model_mismatch_gain:.2g}%, {figures.model_mismatch_phase_deg:.2g}°"
                   if figures.stable else "the closed loop is unstable: no margins")
        phase.set(ylabel="phase of L (deg)", xlabel="ω (rad/s)", title=margins)
        sens.semilogx(w, 20 * np.log10(np.abs(curves.sensitivity)), color="C1", label="|S|")
        sens.semilogx(w, 20 * np.log10(np.abs(1 - curves.sensitivity)), color="C2", label="|T|")
        if figures.stable:
            sens.axhline(20 * np.log10(figures.ms), color="C1", ls="--", lw=0.8, label=f"Ms = {figures.ms:.3g}")
            sens.axhline(20 * np.log10(figures.mt), color="C2", ls="--", lw=0.8, label=f"Mt = {figures.mt:.3g}")
        sens.set(ylabel="dB", xlabel="ω (rad/s)", title="sensitivity S = 1/(1 + L), T = 1 - S")
        sens.legend(fontsize=8)
        if figures.stable:
            step.plot(curves.step_t, np.ravel(curves.step_y), color="C3")
            if np.isfinite(figures.settling_time_s):
                step.set_xlim(0.0, 3.0 * figures.settling_time_s)
            title = (f"step response of T: overshoot {figures.overshoot:.0%}, 2% settling "
                     f"{figures.settling_time_s:.3g} s")
        else:
            title = "no step response: the closed loop is unstable"
        step.axhline(1.0, color="0.6", lw=0.8)
        step.set(xlabel="t (s)", ylabel="q / q_ref", title=title)
        for ax in (gain, phase, sens, step):
            ax.grid(True, which="both", alpha=0.3)
        fig.tight_layout()
        path = out / f"joint{figures.joint}.png"
        _save(fig, path)
        paths.append(path)
    return paths


def effort_plot(analysis: Analysis, out_dir: str | Path) -> Path:
    """`effort.png` in out_dir: per joint the episode's peak and RMS armature voltage (V), peak current (A) and
    the fraction of steps in saturation, the figures every controller's episode gives; the path written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    joints = [j.joint for j in analysis.joints]
    fig = Figure(figsize=(11, 3.8), dpi=110)
    voltage, current, saturation = fig.subplots(1, 3)
    width = 0.4
    x = np.arange(len(joints))
    voltage.bar(x - width / 2, [j.peak_voltage for j in analysis.joints], width, label="peak", color="C0")
    voltage.bar(x + width / 2, [j.rms_voltage for j in analysis.joints], width, label="RMS", color="C9")
    voltage.set(ylabel="armature voltage (V)", title="voltage")
    voltage.legend(fontsize=8)
    current.bar(x, [j.peak_current for j in analysis.joints], color="C1")
    current.set(ylabel="peak current (A)", title="current")
    saturation.bar(x, [j.saturation_fraction for j in analysis.joints], color="C3")
    saturation.set(ylabel="fraction of steps", title="in voltage or current saturation", ylim=(0.0, 1.0))
    for ax in (voltage, current, saturation):
        ax.set_xticks(x, [f"joint {j}" for j in joints], fontsize=8)
        ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle(f"{analysis.controller} on {analysis.scenario['trajectory']}, {analysis.preset} preset: "
                 f"ITSE {analysis.itse:.4g}")
    path = out / "effort.png"
    _save(fig, path)
    return path
