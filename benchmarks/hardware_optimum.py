"""Where the optimum lies under the hardware preset, and which effect puts it there.

Acceptance (default): on the circle, CMA-ES and GPS each get `--budget`
episodes (3000) from seed 1 under the hardware preset. Prints, per method, the
best ITSE, how many of the 18 best gains lie strictly inside the preset's log
box (u in [0.02, 0.98]), and the ITSE of the two corners (all gains at the
upper bound; kp and ki at the upper bound with kd at the lower) against the
best, both as the preset scores them (a gain set breaking the Ms bound is
inf, flagged) and as simulated without the bound.

`--ablation`: the effects added one at a time (CMA-ES only, `--ablation-budget`
episodes each, seed 1), in the hardware preset's box, each row one effect on
top of the rows before it: where the optimum lies, the corners against the
best, the cost per episode (wall time over episodes, on this machine).

`--wide-ki F ...`: per-joint CMA-ES (seed 1, `--wide-ki-budget` episodes) in the
preset's box with the integral gains' upper bound moved from 30·k0 to F·k0:
where ki goes when the box does not stop it (the best ITSE, how many gains
lie inside that box, ki over 30·k0, each joint's Ms).

Run: python benchmarks/hardware_optimum.py [--budget 3000] [--ablation --ablation-budget 600]
     [--wide-ki 120 300 --wide-ki-budget 4000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from puma_env.episodes.engine import Episode
from puma_env.episodes.presets import BOX_FACTORS, PRESET_OPTIONS
from puma_env.reproduction.tuning import search_box, tune

INTERIOR = (0.02, 0.98)
PRESET = "hardware"
ABLATION = (
    ("paper loop, start on the path", {"start_on_path": True}),
    ("+ 1 kHz digital controller (delay, ZOH)", {"control_delay": True}),
    ("+ encoder quantization", {"encoder_quantization": True}),
    ("+ filtered derivative of the measured angle", {"derivative_filter": PRESET_OPTIONS[PRESET]["derivative_filter"]}),
    ("+ amplifier voltage and current limits, anti-windup",
     {"voltage_limit": PRESET_OPTIONS[PRESET]["voltage_limit"],
      "current_limit": PRESET_OPTIONS[PRESET]["current_limit"], "anti_windup": True}),
    ("+ Ms <= 2.0 on each joint's loop (the hardware preset)", {"ms_bound": PRESET_OPTIONS[PRESET]["ms_bound"]}),
)


def corners(preset: str) -> dict[str, np.ndarray]:
    box = search_box(preset)
    lo, hi = box.lower, box.upper
    return {"all upper": hi.copy(), "kp, ki upper, kd lower": np.concatenate([hi[:12], lo[12:]])}


def interior(u: np.ndarray) -> int:
    """How many gains lie strictly inside the box, by their unit coordinates u."""
    return int(np.sum((u >= INTERIOR[0]) & (u <= INTERIOR[1])))


def describe(label: str, best: np.ndarray, best_itse: float, options: dict, seconds: float, episodes: int) -> str:
    u = search_box(PRESET).to_unit(best)
    inside = interior(u)
    episode = Episode(trajectory="circle", **options)
    free = Episode(trajectory="circle", **{**options, "ms_bound": None})
    parts = [f"{label}: best ITSE {best_itse:.5g}, {inside}/18 gains interior"]
    for name, g in corners(PRESET).items():
        scored = episode.run(g)
        raw = free.run(g)
        flag = " (breaks Ms bound)" if scored.violated[0] else (" (diverged)" if scored.diverged[0] else "")
        parts.append(f"corner {name}: {scored.itse[0] / best_itse:.3g}x best{flag}, "
                     f"simulated without the bound {raw.itse[0] / best_itse:.3g}x")
    parts.append(f"{seconds / episodes * 1e3:.2f} ms per episode")
    return "\n    ".join(parts) + f"\n    u = {np.array2string(u, precision=3, max_line_width=200)}"


def acceptance(budget: int) -> None:
    print(f"hardware preset, circle, seed 1, {budget} episodes per method")
    for method in ("cma", "gps"):
        start = time.perf_counter()
        run = tune(method, "circle", preset=PRESET, seed=1, max_evals=budget, quiet=True)
        seconds = time.perf_counter() - start
        r = run.result
        s = run.scenarios["circle"]
        print(describe(method, r.x, r.fun, {"preset": PRESET}, seconds, r.nfev))
        print(f"    settled Cartesian errors (t >= 0.5 s): ISEX {s.isex_settled[0]:.4g}, ISEY {s.isey_settled[0]:.4g}, "
              f"max {s.max_cartesian_error[0] * 1e3:.3g} mm; gains {np.array2string(r.x, precision=4)}")


def ablation(budget: int) -> None:
    print(f"\nablation: CMA-ES, circle, seed 1, {budget} episodes per row, hardware box")
    options: dict = {"preset": "paper"}
    for label, added in ABLATION:
        options = {**options, **added}
        start = time.perf_counter()
        run = tune_in_hardware_box(options, budget)
        seconds = time.perf_counter() - start
        print(describe(label, run.x, run.fun, options, seconds, run.nfev))


def tune_in_hardware_box(options: dict, budget: int):
    from puma_env.episodes.gains import untuned_gains
    from puma_env.reproduction.tuning import ITSEObjective
    from tuners import minimize

    episode = Episode(trajectory="circle", **options)
    return minimize("cma", ITSEObjective(episode), search_box(PRESET), seed=1, x0=untuned_gains(PRESET),
                    max_evals=budget, quiet=True)


def wide_ki(factors: list[float], budget: int) -> None:
    """Per-joint CMA-ES with ki's upper bound at each F·k0 of `factors`, the rest of the preset's box kept."""
    from puma_env.episodes.gains import untuned_gains
    from puma_env.episodes.robustness import max_sensitivity
    from puma_env.reproduction.tuning import ITSEObjective
    from tuners import Box, minimize

    box = search_box(PRESET)
    k0 = untuned_gains(PRESET)
    episode = Episode(trajectory="circle", preset=PRESET)
    f = BOX_FACTORS[PRESET]
    for factor in factors:
        upper = box.upper.copy()
        upper[6:12] = factor * k0[6:12]
        wide = Box(box.lower, upper, log=True)
        run = minimize("per-joint", ITSEObjective(episode, per_joint=True), wide, seed=1, x0=k0, max_evals=budget,
                       quiet=True)
        inside = interior(wide.to_unit(run.x))
        ms = max_sensitivity(run.x, delay=PRESET_OPTIONS[PRESET]["control_delay"],
                              derivative_filter=PRESET_OPTIONS[PRESET]["derivative_filter"])[0]
        ki = np.array2string(run.x[6:12] / box.upper[6:12], precision=3)
        print(f"ki in [k0/{f:g}, {factor:g}·k0], per-joint, {run.nfev} episodes: best ITSE {run.fun:.5g}, "
              f"{inside}/18 gains interior\n    ki / ({f:g}·k0) = {ki}, Ms = {np.array2string(ms, precision=3)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--budget", type=int, default=3000)
    parser.add_argument("--ablation", action="store_true")
    parser.add_argument("--ablation-budget", type=int, default=600)
    parser.add_argument("--skip-acceptance", action="store_true")
    parser.add_argument("--wide-ki", type=float, nargs="+", default=[])
    parser.add_argument("--wide-ki-budget", type=int, default=4000)
    args = parser.parse_args()
    if not args.skip_acceptance:
        acceptance(args.budget)
    if args.ablation:
        ablation(args.ablation_budget)
    if args.wide_ki:
        wide_ki(args.wide_ki, args.wide_ki_budget)


if __name__ == "__main__":
    main()
