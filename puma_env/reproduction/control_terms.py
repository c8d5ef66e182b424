"""The report's table "The tuned loops in control terms": each gain set's worst joint, on butterfly+D.

The figures a control engineer judges a tuned PID by (`puma_env.episodes.analysis`, `puma560 analyze`): of
the decoupled linear joint loops, the maximum sensitivity Ms and complementary sensitivity Mt (peaks of |S|
and |T|), the gain margin GM (a ratio) and the phase margin PM, the closed loop's bandwidth; of the tracking
episode itself, the peak armature voltage and the fraction of steps in voltage or current saturation. Each
is the worst joint's: the largest Ms, Mt, voltage and saturation, the smallest margin and bandwidth. The
episode is butterfly+D, the paper's hardest scenario, under the reproduction's preset, feedforward and
scenario.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from puma_env.episodes.analysis import analyze

SCENARIO = ("butterfly", True)
"""The episode the effort figures come from: butterfly+D."""
FIGURES = {"ms": "Ms", "mt": "Mt", "gain_margin": "GM", "phase_margin_deg": "PM, deg",
           "bandwidth_rad_s": "bandwidth, rad/s", "peak_voltage": "peak voltage, V",
           "saturation_fraction": "saturated steps"}
"""The table's figures (`analysis.JointAnalysis` fields) and their column headings."""
COLUMNS = ("method", *(f"worst_{name}" for name in FIGURES), "itse_butterfly_D")
"""The CSV columns (control_terms.csv)."""
TITLE = "## The tuned loops in control terms"


def rows(gains: Mapping[str, np.ndarray], preset: str, feedforward: str | None = None,
         scenario: Mapping[str, object] | None = None) -> list[dict[str, object]]:
    """One row per gain set (label: gains (18,)): the worst joint's figures and the episode's ITSE."""
    options = {"preset": preset, **({} if feedforward is None else {"feedforward": feedforward}), **(scenario or {})}
    table = []
    for label, g in gains.items():
        analysis = analyze(np.asarray(g, dtype=float), *SCENARIO, **options)
        table.append({"method": label, **{f"worst_{name}": _number(analysis.worst(name)) for name in FIGURES},
                      "itse_butterfly_D": analysis.itse})
    return table


def _number(value: float | None) -> float:
    return np.nan if value is None else value


def render(table: list[dict[str, object]], marked: Callable[[str], str], voltage_limit: float | None,
           note: str = "") -> list[str]:
    """The section's Markdown lines: `marked` shows a label as the report's other tables do; `voltage_limit`
    (V, None: none) is the preset's clamp on the PID's output."""
    def cell(value: float) -> str:
        return "-" if not np.isfinite(value) else f"{value:.3g}"

    cells = [[marked(str(r["method"])), *(cell(float(r[f"worst_{name}"])) for name in FIGURES)] for r in table]
    header = ["| " + " | ".join(("method", *FIGURES.values())) + " |", "|" + "---|" * (len(FIGURES) + 1)]
    return [TITLE, "",
            "Each method's best seed, in the figures a control engineer judges a PID by (`puma560 analyze`; "
            "docs/scenarios.md, \"Analyse a controller\"), each the worst of the six joints. Ms and Mt: the peaks of "
            "the joint loop's sensitivity |S| and complementary sensitivity |T| (the decoupled linear loop the "
            "preset's Ms bound is checked on); GM: the gain margin, a ratio; PM: the phase margin; bandwidth: where "
            "|T| falls below 1/√2. Peak voltage and saturated steps (the fraction of steps at the voltage or "
            "current limit) come from the butterfly+D episode itself"
            + (f" (the preset clamps the voltage at {voltage_limit:g} V)" if voltage_limit is not None else
               " (the preset clamps no voltage, as the paper's model: a peak is what the PID asks for)")
            + ". Classical guides: Ms 1.2-2.0, GM >= 2, PM >= 30 deg.", "",
            *header, *("| " + " | ".join(row) + " |" for row in cells), "", *([note, ""] if note else [])]
