"""Where the optimum lies under the hardware preset, and which effect puts it there.

Acceptance (default): on the circle, per-joint, CMA-ES, least-squares and GPS
(`--methods`) each get `--budget` episodes (3000) from seed 1 under the
hardware preset. Prints, per method, the best ITSE, how many of the 18 best
gains lie strictly inside the preset's log box (u in [0.02, 0.98]), the
nearest face, each joint loop's Ms, and the ITSE of the two corners (all
gains at the upper bound; kp and ki at the upper bound with kd at the lower)
against the best, both as the preset scores them (a gain set breaking the Ms
bound is inf, flagged) and as simulated without the bound. The bar: per-joint
ends with 18/18 inside and Ms within 2% of the bound on at least one joint.

`--ablation`: the effects added one at a time (CMA-ES only, `--ablation-budget`
episodes each, seed 1), in the hardware preset's box, each row one effect on
top of the rows before it: where the optimum lies, the corners against the
best, the cost per episode (wall time over episodes, on this machine).

`--ms-reach`: how far up each gain type can go with the joint loop keeping the
Ms bound, per joint, measured from k0: alone (the other two gains at k0), and
at all (the largest value for which some pair of the other two, on a log grid
over [k0/100, 300·k0], keeps the bound; the grid over the gain itself is 3%
fine, over 2-6·k0 for kp, 20-200·k0 for ki and 3-15·k0 for kd). The hardware
preset's upper faces (`presets.BOX_FACTORS`) are set from the second.

`--full-run DIR`: where each run of a full hardware reproduction (`puma560 reproduce --full --preset hardware
--out DIR`) ended, read from its `runs/<method>-seed<k>/gains.json`: per method, how many of the 18 best gains of
each seed lie inside the box, the best ITSE over the seeds (median, min, max), and the best seed's Ms per joint and
nearest face, as a Markdown table sorted by the median.

`--wide-ki F ...`: per-joint CMA-ES (seed 1, `--wide-ki-budget` episodes) in the
preset's box with the integral gains' upper face moved to F·k0: where ki goes
when a face stops it, or does not (the best ITSE, how many gains lie inside
that box, ki over k0, each joint's Ms). F = 30 is the face of the box the
preset had before its faces were set by the Ms bound.

Run: python benchmarks/hardware_optimum.py [--budget 3000] [--methods per-joint cma least-squares gps]
     [--ablation --ablation-budget 600] [--ms-reach] [--wide-ki 30 --wide-ki-budget 4000] [--full-run DIR]
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from puma_env.episodes.engine import Episode
from puma_env.episodes.feasibility import search_box
from puma_env.episodes.presets import BOX_FACTORS, PRESET_OPTIONS
from puma_env.reproduction.tuning import tune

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


def joint_ms_batch(gains: np.ndarray) -> np.ndarray:
    """Ms (n, 6) of each joint loop of the hardware preset at each gain set (n, 18)."""
    from puma_env.episodes.robustness import max_sensitivity

    return max_sensitivity(gains, delay=PRESET_OPTIONS[PRESET]["control_delay"],
                           derivative_filter=PRESET_OPTIONS[PRESET]["derivative_filter"])


def joint_ms(gains: np.ndarray) -> np.ndarray:
    """Ms (6,) of each joint loop of the hardware preset at `gains` (18,)."""
    return joint_ms_batch(gains)[0]


def nearest_face(u: np.ndarray) -> str:
    """The gain nearest a face of the box, by its unit coordinate, and which face."""
    names = [f"{t}{j}" for t in ("kp", "ki", "kd") for j in range(1, 7)]
    i = int(np.argmin(np.minimum(u, 1.0 - u)))
    return f"{names[i]} at u = {u[i]:.3f} ({'upper' if u[i] > 0.5 else 'lower'})"


def describe(label: str, best: np.ndarray, best_itse: float, options: dict, seconds: float, episodes: int) -> str:
    u = search_box(PRESET).to_unit(best)
    inside = interior(u)
    episode = Episode(trajectory="circle", **options)
    free = Episode(trajectory="circle", **{**options, "ms_bound": None})
    ms = joint_ms(best)
    parts = [f"{label}: best ITSE {best_itse:.5g}, {inside}/18 gains interior, nearest face {nearest_face(u)}",
             f"Ms per joint {np.array2string(ms, precision=3)} (bound {PRESET_OPTIONS[PRESET]['ms_bound']})"]
    for name, g in corners(PRESET).items():
        scored = episode.run(g)
        raw = free.run(g)
        flag = " (breaks Ms bound)" if scored.violated[0] else (" (diverged)" if scored.diverged[0] else "")
        parts.append(f"corner {name}: {scored.itse[0] / best_itse:.3g}x best{flag}, "
                     f"simulated without the bound {raw.itse[0] / best_itse:.3g}x")
    parts.append(f"{seconds / episodes * 1e3:.2f} ms per episode")
    return "\n    ".join(parts) + f"\n    u = {np.array2string(u, precision=3, max_line_width=200)}"


def acceptance(budget: int, methods: list[str]) -> None:
    print(f"hardware preset, circle, seed 1, {budget} episodes per method")
    for method in methods:
        start = time.perf_counter()
        run = tune(method, "circle", preset=PRESET, seed=1, max_evals=budget, quiet=True)
        seconds = time.perf_counter() - start
        r = run.result
        s = run.scenarios["circle"]
        print(describe(method, r.x, r.fun, {"preset": PRESET}, seconds, r.nfev))
        print(f"    settled Cartesian errors (t >= 0.5 s): ISEX {s.isex_settled[0]:.4g}, ISEY {s.isey_settled[0]:.4g}, "
              f"max {s.max_cartesian_error[0] * 1e3:.3g} mm; gains {np.array2string(r.x, precision=4)}")
        if method == "per-joint":
            inside = interior(search_box(PRESET).to_unit(r.x))
            bound = PRESET_OPTIONS[PRESET]["ms_bound"]
            held = int(np.sum(joint_ms(r.x) >= 0.98 * bound))
            verdict = "met" if inside == 18 and held >= 1 else "MISSED"
            print(f"    bar: 18/18 inside and Ms within 2% of {bound} on >= 1 joint: {verdict} "
                  f"({inside}/18 inside, {held} joints within 2%)")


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


def _feasible(factors: np.ndarray) -> np.ndarray:
    """Per gain set (n, 3) of factors on k0's (kp, ki, kd), whether each joint's loop keeps the Ms bound (n, 6)."""
    from puma_env.episodes.gains import untuned_gains

    gains = np.repeat(factors, 6, axis=1) * untuned_gains(PRESET)
    ms = np.concatenate([joint_ms_batch(chunk) for chunk in np.array_split(gains, max(1, len(gains) // 4000))])
    return ms <= PRESET_OPTIONS[PRESET]["ms_bound"]


def ms_reach() -> None:
    """The largest factor on k0 of each gain type that keeps the Ms bound, alone and with the other two free, as a
    Markdown table with the preset's face and where the largest reach lies in the log box (u: 0 at the lower
    face, 1 at the upper)."""
    names = ("kp", "ki", "kd")
    print("The Ms bound's reach, per joint 1-6, as a factor on k0:\n")
    print("| gain | alone (the other two at k0) | with the other two free | face | largest reach in the box, u |")
    print("|---|---|---|---|---|")
    alone_grid = np.geomspace(1.0, 100.0, 400)
    free_grid = np.geomspace(1e-2, 300.0, 45)
    ranges = {"kp": (2.0, 6.0), "ki": (20.0, 200.0), "kd": (3.0, 15.0)}
    for t, name in enumerate(names):
        factors = np.ones((len(alone_grid), 3))
        factors[:, t] = alone_grid
        ok = _feasible(factors)
        alone = [alone_grid[ok[:, j]].max() for j in range(6)]
        values = np.geomspace(*ranges[name], int(np.log(ranges[name][1] / ranges[name][0]) / np.log(1.03)) + 1)
        a, b = (x.ravel() for x in np.meshgrid(free_grid, free_grid, indexing="ij"))
        reach = np.zeros(6)
        for value in values:
            factors = np.empty((a.size, 3))
            factors[:, t] = value
            factors[:, [i for i in range(3) if i != t]] = np.stack([a, b], axis=1)
            reach = np.where(_feasible(factors).any(axis=0), value, reach)
        below, above = BOX_FACTORS[PRESET][name]
        u = np.log(reach.max() * below) / np.log(above * below)
        print(f"| {name} | {', '.join(f'{v:.2f}' for v in alone)} | {', '.join(f'{v:.2f}' for v in reach)} | "
              f"{above:g} | {u:.3f} (joint {int(reach.argmax()) + 1}) |")


def full_run(out: Path) -> None:
    """The table of `--full-run`: each method's runs of the reproduction in `out`, where their best gains ended."""
    runs: dict[str, list[dict]] = defaultdict(list)
    for path in sorted((out / "runs").glob("*-seed*/gains.json")):
        run = json.loads(path.read_text())
        if run["preset"] != PRESET:
            raise ValueError(f"{path} is a run of the {run['preset']} preset; --full-run reads a {PRESET} reproduction")
        runs[run["method"]].append(run)
    if not runs:
        raise FileNotFoundError(f"no runs/<method>-seed<k>/gains.json under {out}: not a full reproduction's --out")
    box = search_box(PRESET)
    print("| method | interior, per seed | best ITSE, median [min, max] | best seed: Ms per joint "
          "| best seed: nearest face |")
    print("|---|---|---|---|---|")
    for method, seeds in sorted(runs.items(), key=lambda item: np.median([run["itse"] for run in item[1]])):
        seeds.sort(key=lambda run: run["seed"])
        itse = np.array([run["itse"] for run in seeds])
        units = [box.to_unit(np.asarray(run["gains"])) for run in seeds]
        best = int(np.argmin(itse))
        ms = joint_ms(np.asarray(seeds[best]["gains"]))
        spread = f"{np.median(itse):.3g} [{itse.min():.3g}, {itse.max():.3g}]" if len(seeds) > 1 else f"{itse[0]:.3g}"
        print(f"| {method} | {', '.join(str(interior(u)) for u in units)} | {spread} | "
              f"{ms.min():.2f}-{ms.max():.2f} | {nearest_face(units[best])} |")


def wide_ki(factors: list[float], budget: int) -> None:
    """Per-joint CMA-ES with ki's upper face at each F·k0 of `factors`, the rest of the preset's box kept."""
    from puma_env.episodes.gains import untuned_gains
    from puma_env.reproduction.tuning import ITSEObjective
    from tuners import Box, minimize

    box = search_box(PRESET)
    k0 = untuned_gains(PRESET)
    episode = Episode(trajectory="circle", preset=PRESET)
    below = BOX_FACTORS[PRESET]["ki"][0]
    for factor in factors:
        upper = box.upper.copy()
        upper[6:12] = factor * k0[6:12]
        wide = Box(box.lower, upper, log=True)
        run = minimize("per-joint", ITSEObjective(episode, per_joint=True), wide, seed=1, x0=k0, max_evals=budget,
                       quiet=True)
        inside = interior(wide.to_unit(run.x))
        ki = np.array2string(run.x[6:12] / k0[6:12], precision=3)
        print(f"ki in [k0/{below:g}, {factor:g}·k0], per-joint, {run.nfev} episodes: best ITSE {run.fun:.5g}, "
              f"{inside}/18 gains interior, nearest face {nearest_face(wide.to_unit(run.x))}\n"
              f"    ki / k0 = {ki}, Ms = {np.array2string(joint_ms(run.x), precision=3)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--budget", type=int, default=3000)
    parser.add_argument("--methods", nargs="+", default=["per-joint", "cma", "least-squares", "gps"])
    parser.add_argument("--ablation", action="store_true")
    parser.add_argument("--ablation-budget", type=int, default=600)
    parser.add_argument("--skip-acceptance", action="store_true")
    parser.add_argument("--ms-reach", action="store_true")
    parser.add_argument("--wide-ki", type=float, nargs="+", default=[])
    parser.add_argument("--wide-ki-budget", type=int, default=4000)
    parser.add_argument("--full-run", type=Path, help="a full hardware reproduction's --out: where its runs ended")
    args = parser.parse_args()
    if not args.skip_acceptance:
        acceptance(args.budget, args.methods)
    if args.ablation:
        ablation(args.ablation_budget)
    if args.ms_reach:
        ms_reach()
    if args.wide_ki:
        wide_ki(args.wide_ki, args.wide_ki_budget)
    if args.full_run is not None:
        full_run(args.full_run)


if __name__ == "__main__":
    main()
