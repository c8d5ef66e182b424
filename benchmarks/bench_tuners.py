"""Tuners compared by runtime to target, and each tuner's own cost beside its episodes'.

Default: for the circle (`--trajectory butterfly` for the other path, `--disturbance` for the load
disturbance D) on both presets, every method of `COMPARED` over
`SEEDS` with a budget of `BUDGET` episodes, episodes shortened to
`DURATION` s (a third of the full circle: the machine is shared, and the
comparison is about evaluations, not seconds; `--duration 0` runs the whole path). Printed: each method's median
episodes to reach 1.01 x f_best (a run that misses counts as inf), the ERT table
(`tuners.runtime_report`), and whether per-joint needs at most half the episodes of the best other
method; the ECDF figures go to `--out` as ecdf_<preset>_<scenario>.png. f_best is the best ITSE any run found,
or on whole paths the shipped tuned gains' ITSE there (`puma_env/episodes/tuned_gains/`) if that is lower.
Finished runs are kept in `--out` (one JSON file each: the history, the best gains and the wall time) and not run
again. GPS and MIGO draw no random numbers, so their one run stands for every seed.
"least-squares-committed" is least-squares with the step rule and start it had before the exact-constraint
subproblem and the MIGO start (`LeastSquares(constrained_step="backtrack", start="x0")`), for the A/B.

--overhead: for every method, a run of 1200 circle episodes with a
checkpoint: the wall time inside the objective (the episode engine) and the
rest (the method's own work, bookkeeping and checkpoint writes), then the
paper's full GA protocol (500 generations of 60) once, unless
--skip-protocol.

--migo: the classical design (`tuners.migo`) on each preset: the design's seconds, its Ms per joint, and its
ITSE on the four scenarios (whole episodes) beside the shipped tuned gains' (`puma_env/episodes/tuned_gains/`,
whose circle ITSE is the best known, f_best).

Run: python benchmarks/bench_tuners.py [--presets paper hardware] [--methods ...] [--seeds N] [--budget B]
                                       [--trajectory circle|butterfly] [--disturbance]
                                       [--duration S (0: the whole path)] [--method-budget METHOD=B ...]
                                       [--out DIR] [--saved-only]
     python benchmarks/bench_tuners.py --overhead [--skip-protocol]
     python benchmarks/bench_tuners.py --migo [--presets paper hardware]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from puma_env.episodes.engine import Episode
from puma_env.episodes.gains import tuned_itse, untuned_gains
from puma_env.reproduction.tuning import (
    PAPER_GENERATIONS,
    ITSEObjective,
    evaluate_scenarios,
    loop_model,
    search_box,
    tune,
)
from tuners import METHODS, MIGO, IterationRecord, LeastSquares, make_method, minimize
from tuners.runtime import ert_per_target, median_evaluations
from tuners.runtime_report import (
    ert_header,
    ert_rows,
    markdown_table,
    runs_of,
    scenario_best,
    write_ecdf,
)

VARIANTS = {"least-squares-committed": lambda: LeastSquares(constrained_step="backtrack", start="x0")}
"""Configured methods compared under a name of their own."""
COMPARED = ("migo", "least-squares", "least-squares-committed", "per-joint", "cma", "gps", "ga-gps", "ngopt",
            "optuna-cma", "optuna-tpe")
SEEDS = (1, 2, 3, 4, 5)
BUDGET = 1500
DURATION = 1.0
OVERHEAD_BUDGET = 1200


def _method(name: str) -> object:
    """The method object a name of `COMPARED` stands for."""
    return VARIANTS[name]() if name in VARIANTS else make_method(name)


def scenario_label(trajectory: str, disturbance: bool) -> str:
    """The scenario's name in the reports: circle, butterfly+D, ..."""
    return trajectory + ("+D" if disturbance else "")


def _run(method: str, preset: str, seed: int, budget: int, out: Path, saved_only: bool,
         duration: float | None = DURATION, trajectory: str = "circle",
         disturbance: bool = False) -> SimpleNamespace | None:
    """One tuning run's history, from its file in `out` or run now (and saved there); None if not saved."""
    length = "" if duration == DURATION else f"_{'full' if duration is None else f'{duration:g}s'}"
    scenario = "" if trajectory == "circle" else "_" + trajectory
    path = out / f"{preset}_{method}_{seed}_{budget}{length}{scenario}{'_D' if disturbance else ''}.json"
    if path.exists():
        saved = json.loads(path.read_text())
    elif saved_only:
        return None
    else:
        start = time.perf_counter()
        result = tune(_method(method), trajectory, disturbance, seed=seed, max_evals=budget, quiet=True,
                      duration=duration, preset=preset).result
        saved = {"fun": result.fun, "nfev": result.nfev, "wall": time.perf_counter() - start,
                 "x": result.x.tolist(), "history": [h.__dict__ for h in result.history]}
        path.write_text(json.dumps(saved))
    return SimpleNamespace(fun=saved["fun"], nfev=saved["nfev"], wall=saved["wall"],
                           history=[IterationRecord(**h) for h in saved["history"]])


def known_best(preset: str, label: str, duration: float | None) -> dict[str, float]:
    """{label: the shipped tuned gains' ITSE there} on whole paths (their ITSE is of whole paths), else {}."""
    if duration is not None:
        return {}
    shipped = tuned_itse(preset)
    return {label: shipped[label]} if label in shipped else {}


def runtime_to_target(presets: list[str], out: Path, saved_only: bool = False,
                      methods: tuple[str, ...] = COMPARED, seeds: tuple[int, ...] = SEEDS,
                      budget: int = BUDGET, duration: float | None = DURATION,
                      method_budgets: dict[str, int] | None = None, trajectory: str = "circle",
                      disturbance: bool = False) -> None:
    out.mkdir(parents=True, exist_ok=True)
    length = "whole-path" if duration is None else f"{duration:g} s"
    label = scenario_label(trajectory, disturbance)
    print(f"{label}, {length} episodes, budget {budget} episodes per run, seeds {list(seeds)}; "
          f"target 1.01 x f_best")
    for preset in presets:
        results = {}
        for method in methods:
            method_seeds = seeds[:1] if _method(method).deterministic else seeds
            own = (method_budgets or {}).get(method, budget)
            runs = [r for r in (_run(method, preset, seed, own, out, saved_only, duration, trajectory, disturbance)
                                for seed in method_seeds) if r is not None]
            if runs:
                results[method] = runs if len(method_seeds) > 1 else runs * len(seeds)
        if not results:
            print(f"\n{preset} preset: no saved runs")
            continue
        known = known_best(preset, label, duration)
        f_best = scenario_best({m: runs_of(rs) for m, rs in results.items()}, label, known)
        target = 1.01 * f_best
        source = "the shipped tuned gains'" if f_best == known.get(label) else "the best run's"
        print(f"\n{preset} preset: f_best {f_best:.6g} ({source}), target {target:.6g}")
        print(f"{'method':24s} {'median episodes':>15s} {'reached':>8s} {'ERT':>10s} {'best ITSE (median)':>19s} "
              f"{'s/run':>7s}")
        for method in (m for m in methods if m not in results):
            print(f"{method:24s} (no saved runs)")
        medians, erts = {}, {}
        for method, rs in results.items():
            runs = runs_of(rs)
            medians[method] = median_evaluations(runs, target)
            erts[method] = ert_per_target(runs, [target])[0]
            reached = sum(np.isfinite(r.evaluations_to(target)) for r in runs)
            print(f"{method:24s} {medians[method]:15.0f} {reached:5d}/{len(runs)} {erts[method]:10.0f} "
                  f"{np.median([r.fun for r in rs]):19.6g} {np.median([r.wall for r in rs]):7.0f}")
        for name, figures in (("median episodes", medians), ("ERT", erts)):
            peers = {m: v for m, v in figures.items() if m != "per-joint"}
            if peers and "per-joint" in figures:
                best_peer = min(peers, key=peers.get)
                with np.errstate(invalid="ignore"):
                    ratio = figures["per-joint"] / peers[best_peer]
                verdict = "met" if ratio <= 0.5 else "not met" + (" (inf: not reached)" if np.isnan(ratio) else "")
                print(f"{name}: per-joint / best other ({best_peer}): {ratio:.3g} (target <= 0.5: {verdict})")
        print()
        print("\n".join(markdown_table(ert_header(), ert_rows({label: results}, known_best=known))))
        print(f"ECDF: {write_ecdf({label: results}, preset, out, known, f'ecdf_{preset}_{label}')}")


class TimedObjective:
    """The ITSE objective, with the time spent in it."""

    def __init__(self, objective: ITSEObjective):
        self.objective = objective
        self.seconds = 0.0

    def __call__(self, gains):
        start = time.perf_counter()
        try:
            return self.objective(gains)
        finally:
            self.seconds += time.perf_counter() - start


def overhead(skip_protocol: bool) -> None:
    import cma  # noqa: F401  (imported lazily by the tuners; import it here so its 1 s load is not timed)

    episode = Episode(trajectory="circle")
    print(f"circle episodes, budget {OVERHEAD_BUDGET} episodes per method, checkpoint after every iteration")
    print(f"{'method':15s} {'iterations':>10s} {'episodes/s':>10s} {'eval ms/it':>11s} {'own ms/it':>10s} "
          f"{'own share':>9s}")
    with tempfile.TemporaryDirectory() as tmp:
        for name in METHODS:
            per_joint = make_method(name).block_scores
            objective = TimedObjective(ITSEObjective(episode, per_joint=per_joint))
            start = time.perf_counter()
            result = minimize(name, objective, search_box(), seed=0, x0=untuned_gains(), max_evals=OVERHEAD_BUDGET,
                              checkpoint=Path(tmp) / f"{name}.jsonl")
            wall = time.perf_counter() - start
            own = wall - objective.seconds
            eval_ms = objective.seconds / result.nit * 1e3
            print(f"{name:15s} {result.nit:10d} {result.nfev / wall:10.1f} {eval_ms:11.2f} "
                  f"{own / result.nit * 1e3:10.3f} {own / wall:9.2%}")
    if not skip_protocol:
        start = time.perf_counter()
        run = tune("ga", "circle", seed=0, generations=PAPER_GENERATIONS, quiet=True)
        wall = time.perf_counter() - start
        print(f"\nthe paper's GA protocol on the circle: {run.result.nit} generations, {run.result.nfev} episodes, "
              f"{wall / 60:.1f} min wall ({wall:.0f} s, including the final four-scenario evaluation); "
              f"best ITSE {run.result.fun:.4g}")


def migo_design(presets: list[str]) -> None:
    """Per preset: the MIGO design's time, Ms and ITSE on the four scenarios beside the shipped tuned gains'."""
    for preset in presets:
        with Episode(trajectory="circle", preset=preset) as episode:
            loops = loop_model(episode)
        box = search_box(preset)
        start = time.perf_counter()
        result = minimize(MIGO(), lambda X: np.zeros(len(X)), box, loops=loops)
        seconds = time.perf_counter() - start
        shipped = tuned_itse(preset)
        scores = evaluate_scenarios(result.x, preset=preset)
        print(f"\n{preset}: MIGO design in {seconds:.1f} s, Ms bound {result.extra['ms_bound']:g}, Ms per joint "
              f"{np.array2string(np.array(result.extra['ms']), precision=4)}")
        print(f"gains / k0: {np.array2string(result.x / untuned_gains(preset), precision=3, max_line_width=120)}\n")
        rows = [[name, f"{s.itse[0]:.6g}", f"{shipped[name]:.6g}", f"{s.itse[0] / shipped[name]:.3f}"]
                for name, s in scores.items()]
        print("\n".join(markdown_table(["scenario", "MIGO ITSE", "shipped tuned ITSE", "ratio"], rows)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trajectory", default="circle", choices=["circle", "butterfly"],
                        help="the path tuned on (default circle)")
    parser.add_argument("--disturbance", action="store_true", help="with the load disturbance D")
    parser.add_argument("--presets", nargs="+", default=["paper", "hardware"], choices=["paper", "hardware"])
    parser.add_argument("--out", type=Path, default=Path("bench_tuners_runs"),
                        help="directory for the runs' histories and the ECDF figures")
    parser.add_argument("--methods", nargs="+", default=list(COMPARED), choices=COMPARED,
                        help="the methods to compare (default: all of them), run in this order")
    parser.add_argument("--seeds", type=int, default=len(SEEDS), help="seeds 1..N per method (default 5)")
    parser.add_argument("--budget", type=int, default=BUDGET, help="episodes per run (default 1500)")
    parser.add_argument("--duration", type=float, default=DURATION,
                        help=f"episode length, s (default {DURATION:g}); 0: the whole path")
    parser.add_argument("--method-budget", nargs="+", default=[], metavar="METHOD=B",
                        help="another budget for some methods (ERT counts a run that misses as its own budget)")
    parser.add_argument("--saved-only", action="store_true",
                        help="report the runs saved in --out so far, running nothing")
    parser.add_argument("--overhead", action="store_true", help="time each method's own cost instead")
    parser.add_argument("--skip-protocol", action="store_true", help="with --overhead: skip the 500-generation GA")
    parser.add_argument("--migo", action="store_true", help="the MIGO design's ITSE beside the shipped gains' instead")
    args = parser.parse_args()
    if args.migo:
        migo_design(args.presets)
    elif args.overhead:
        overhead(args.skip_protocol)
    else:
        runtime_to_target(args.presets, args.out, args.saved_only, tuple(args.methods),
                          tuple(range(1, args.seeds + 1)), args.budget, args.duration or None,
                          {m: int(b) for m, b in (item.split("=") for item in args.method_budget)}, args.trajectory,
                          args.disturbance)


if __name__ == "__main__":
    main()
