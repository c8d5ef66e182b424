"""The plant's convergence study: how the physics of each 1 ms sample is stepped, against the exact loop.

For each stepping of the sampling period (MuJoCo's Euler, implicitfast and
RK4 with 1-16 substeps and `actearly` on or off, and "RK4-forward", the
classic Runge-Kutta method on MuJoCo's forward dynamics) and each preset, it
prints:

* per joint, the simulated arm's stability boundary: the factor on one joint's
  (kp, ki, kd) of the shipped tuned gains, the others held, at which the arm's
  loops go unstable, from the simulator's own stepping linearized at rest at
  qn (`puma_env.episodes.linearization`), over the loop model's
  (`puma_env.episodes.robustness`, the exact sampled-data loop of the coupled
  arm): 1 means the two agree;
* the shipped gains' ITSE on the paper's four scenarios (the Ms bound off, so
  that every episode runs), relative to the most accurate setting's;
* the cost per arm and sample: 8 butterfly+D episodes on one thread, µs (the per-arm cost does not depend
  on the batch; `benchmarks/bench_episode.py --against` times the default against another checkout).

Then it names the cheapest setting within 2% of the converged boundary on
every joint of both presets. Writes the table as Markdown with --markdown FILE.
`--cost-only` prints the cost alone, per setting and preset beside the legacy
stepping's (one Euler step per sample, `actearly` on), as a Markdown table: the
figures a timing needs an idle machine for, apart from the slow, exact rest
(progress on stderr, the table on stdout).

Run: python benchmarks/plant_convergence.py [--markdown FILE] [--quick] [--cost-only]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from puma_env.episodes.engine import Episode
from puma_env.episodes.gains import tuned_gains
from puma_env.episodes.linearization import simulated_plant
from puma_env.episodes.presets import PRESET_OPTIONS
from puma_env.episodes.robustness import sampled_plant, stability_factor
from puma_env.model.options import LEGACY_STEPPING, RUNGE_KUTTA, ModelOptions

SETTINGS = ([(n, integrator, early) for integrator in ("Euler", "implicitfast", "RK4") for early in (True, False)
             for n in (1, 2, 4, 8, 16)] + [(n, RUNGE_KUTTA, False) for n in (1, 2)])
"""(substeps, integrator, actearly) of the study; the converged reference is the last."""
QUICK_SETTINGS = [(1, "Euler", True), (1, "Euler", False), (16, "Euler", False), (1, "RK4", False),
                  (1, RUNGE_KUTTA, False), (2, RUNGE_KUTTA, False)]
SCENARIOS = (("circle", False), ("circle", True), ("butterfly", False), ("butterfly", True))
TOLERANCE = 0.02
"""The boundary's allowed distance from the converged one."""
POPULATION = 8


def _structure(preset: str) -> tuple:
    o = PRESET_OPTIONS[preset]
    return 1e-3, bool(o["control_delay"]), o["derivative_filter"]


def boundaries(preset: str, options: ModelOptions | None) -> np.ndarray:
    """(6,) the stability factors per joint of the simulated arm of `options` (None: the loop model's)."""
    h, delay, derivative_filter = _structure(preset)
    plant = sampled_plant(h) if options is None else simulated_plant(options)
    gains = tuned_gains(preset)
    return np.array([stability_factor(gains, j, True, h, delay, derivative_filter, plant) or np.inf
                     for j in range(6)])


def itse(preset: str, stepping: dict) -> np.ndarray:
    """(4,) the shipped gains' ITSE on the four scenarios."""
    out = []
    for trajectory, disturbance in SCENARIOS:
        with Episode(trajectory=trajectory, disturbance=disturbance, preset=preset, ms_bound=None,
                     **stepping) as episode:
            out.append(episode.run(tuned_gains(preset), nthread=1).itse[0])
    return np.array(out)


def cost(preset: str, stepping: dict) -> float:
    """µs per arm and sample of `POPULATION` butterfly+D episodes on one thread (best of three, after a warm-up)."""
    gains = np.tile(tuned_gains(preset), (POPULATION, 1)) * np.linspace(0.9, 1.1, POPULATION)[:, None]
    with Episode(trajectory="butterfly", disturbance=True, preset=preset, ms_bound=None, **stepping) as episode:
        episode.run(gains[:2], nthread=1)
        best = np.inf
        for _ in range(3):
            start = time.perf_counter()
            episode.run(gains, nthread=1)
            best = min(best, time.perf_counter() - start)
        return best / POPULATION / episode.nsteps * 1e6


def _name(substeps: int, integrator: str, early: bool) -> str:
    return f"{integrator}, {substeps} substep{'s' if substeps > 1 else ''}, actearly {'on' if early else 'off'}"


def cost_table(settings: list[tuple[int, str, bool]], presets: tuple[str, ...]) -> str:
    """The cost per arm and sample of each setting and preset, µs and over the legacy stepping's, as Markdown (the
    legacy stepping timed once, so that its own row reads 1)."""
    legacy = {p: cost(p, LEGACY_STEPPING) for p in presets}
    lines = ["| stepping | " + " | ".join(f"{p}: µs per arm-sample | {p}: over legacy" for p in presets) + " |",
             "|---|" + "---|---|" * len(presets)]
    for substeps, integrator, early in settings:
        stepping = {"substeps": substeps, "integrator": integrator, "actearly": early}
        costs = {p: legacy[p] if stepping == LEGACY_STEPPING else cost(p, stepping) for p in presets}
        lines.append(f"| {_name(substeps, integrator, early)} | "
                     + " | ".join(f"{costs[p]:.2f} | {costs[p] / legacy[p]:.2f}" for p in presets) + " |")
        print(lines[-1], file=sys.stderr, flush=True)
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--markdown", type=Path, help="also write the table as Markdown to this file")
    parser.add_argument("--quick", action="store_true", help="six settings instead of the whole study")
    parser.add_argument("--cost-only", action="store_true", help="only the cost per arm and sample, beside the "
                        "legacy stepping's")
    args = parser.parse_args()
    settings = QUICK_SETTINGS if args.quick else SETTINGS
    presets = ("hardware", "paper")
    if args.cost_only:
        table = cost_table(settings, presets)
        print(f"µs per arm and sample, {POPULATION} butterfly+D episodes on one thread, best of three (on a shared "
              "machine a timing varies by up to 30% from run to run; `bench_episode.py --against` alternates two "
              "checkouts for their ratio):\n\n" + table)
        if args.markdown:
            args.markdown.write_text(table + "\n")
        return
    model = {p: boundaries(p, None) for p in presets}
    print("loop model's boundaries (factor on one joint's gains):")
    for p in presets:
        print(f"  {p:8s} " + " ".join(f"{b:8.4g}" for b in model[p]))
    rows = []
    for substeps, integrator, early in settings:
        stepping = {"substeps": substeps, "integrator": integrator, "actearly": early}
        options = ModelOptions(**stepping)
        row = {"setting": stepping}
        for p in presets:
            row[p] = {"boundary": boundaries(p, options) / model[p], "itse": itse(p, stepping),
                      "cost": cost(p, stepping)}
        rows.append(row)
        print(f"{_name(substeps, integrator, early):42s} " + "  ".join(
            f"{p}: " + " ".join(f"{b:.4f}" for b in row[p]["boundary"]) + f" | {row[p]['cost']:.2f} us"
            for p in presets), flush=True)
    reference = rows[-1]
    lines = ["| stepping | preset | boundary / loop model, joints 1-6 | ITSE / converged, circle, circle+D, "
             "butterfly, butterfly+D | µs per arm-sample |", "|---|---|---|---|---|"]
    chosen = None
    for row in rows:
        within = all(np.all(np.abs(row[p]["boundary"] / reference[p]["boundary"] - 1) <= TOLERANCE)
                     for p in presets)
        cheapest = max(row[p]["cost"] for p in presets)
        if within and (chosen is None or cheapest < chosen[1]):
            chosen = (row["setting"], cheapest)
        for p in presets:
            setting = row["setting"]
            lines.append(f"| {_name(setting['substeps'], setting['integrator'], setting['actearly'])} | {p} | "
                         + ", ".join(f"{b:.4f}" for b in row[p]["boundary"]) + " | "
                         + ", ".join(f"{v:.4f}" for v in row[p]["itse"] / reference[p]["itse"])
                         + f" | {row[p]['cost']:.2f} |")
    table = "\n".join(lines)
    print("\n" + table)
    if chosen is not None:
        print(f"\ncheapest within {TOLERANCE:.0%} of the converged boundary on every joint of both presets: "
              f"{chosen[0]} ({chosen[1]:.2f} us per arm-sample, the dearer preset)")
    if args.markdown:
        args.markdown.write_text(table + "\n")


if __name__ == "__main__":
    main()
