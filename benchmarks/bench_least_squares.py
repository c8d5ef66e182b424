"""What the least-squares tuner's choices rest on: the difference step, the memory of a Jacobian batch, variants.

* --steps: on the hardware preset's circle (quantized encoders), at k0, the
  forward and the backward difference Jacobians of the residuals for each
  step h (unit cube): their relative disagreement ||J+ - J-|| / ||J+ + J-||·2
  falls as h (curvature) for a smooth residual and grows as 1/h where
  quantization's steps dominate, so its minimum marks the step to use. The
  paper preset beside it, as the smooth reference.
* --memory: a 19-episode butterfly Jacobian batch (k0 and 18 neighbours) with
  and without the residuals: their array's size and the peak Python
  allocation (tracemalloc) of the batch, both presets.
* --variants: least-squares variants (forward or central differences, the
  constrained step or backtracking) on the hardware circle, seeds 1-2.
* --cross: on the hardware preset's whole circle, at k0 and at the MIGO design,
  the forward-difference Jacobian (step 1e-2, on the side that keeps the Ms
  bound) split by joints: for each gain, the norm of its column in the other
  joints' residuals over the norm in its own joint's, and over the whole
  Jacobian the cross-joint share ||J_cross|| / ||J||: how far from block
  diagonal (one 3-gain block per joint) it is.
* --traces RUNS OUT: the convergence traces (best ITSE against episodes, one
  line per seed) of the whole-circle runs `benchmarks/bench_tuners.py
  --duration 0` saved in RUNS, for least-squares, per-joint and CMA-ES, as
  OUT/traces_<preset>.png.

Run: python benchmarks/bench_least_squares.py [--steps] [--memory] [--variants] [--cross] [--duration S] [--budget B]
     python benchmarks/bench_least_squares.py --traces RUNS OUT
"""

from __future__ import annotations

import argparse
import json
import time
import tracemalloc
from pathlib import Path

import numpy as np

from puma_env.episodes.engine import Episode
from puma_env.episodes.gains import untuned_gains
from puma_env.reproduction.tuning import ITSEObjective, loop_model, ms_constraint, search_box
from tuners import LeastSquares, minimize

STEPS = (1e-4, 3e-4, 1e-3, 3e-3, 1e-2, 3e-2)
TRACED = ("least-squares", "per-joint", "cma")


def jacobian_disagreement(preset: str, duration: float) -> None:
    episode = Episode(trajectory="circle", preset=preset, duration=duration)
    box = search_box(preset)
    u0 = box.to_unit(untuned_gains(preset))
    print(f"{preset} preset, circle {duration:g} s, at k0: forward against backward difference Jacobians")
    print(f"{'h (unit cube)':>14s} {'disagreement':>13s}")
    for h in STEPS:
        U = np.vstack([u0, u0 + h * np.eye(len(u0)), u0 - h * np.eye(len(u0))])
        r = episode.run(box.from_unit(U), residuals=True).residuals.reshape(len(U), -1)
        forward, backward = (r[1:19] - r[0]) / h, (r[0] - r[19:]) / h
        print(f"{h:14.0e} {2 * np.linalg.norm(forward - backward) / np.linalg.norm(forward + backward):13.3g}")


def cross_joint_terms(h: float = 1e-2) -> None:
    with Episode(trajectory="circle", preset="hardware") as episode:
        box, constraint = search_box("hardware"), ms_constraint(episode)
        design = minimize("migo", lambda X: np.zeros(len(X)), box, loops=loop_model(episode)).x
        for name, gains in (("k0", untuned_gains("hardware")), ("MIGO design", design)):
            u0 = box.to_unit(gains)
            d = len(u0)
            forward = u0 + h * np.eye(d)
            signs = np.where((constraint(box.from_unit(forward)) <= 0).all(axis=1) & (forward.max(axis=1) <= 1),
                             1.0, -1.0)
            U = np.vstack([u0, u0 + h * signs[:, None] * np.eye(d)])
            keeps = (constraint(box.from_unit(U[1:])) <= 0).all(axis=1)
            r = episode.run(box.from_unit(U), residuals=True).residuals  # (n, nsteps, 6); inf past the bound
            J = np.where(keeps[:, None, None], r[1:] - r[0], 0.0) / (h * signs[:, None, None])  # (d, nsteps, 6)
            own = np.array([np.linalg.norm(J[i, :, i % 6]) for i in range(d)])
            total = np.linalg.norm(J, axis=(1, 2))
            cross = np.sqrt(np.maximum(total**2 - own**2, 0.0))
            print(f"{name}: cross-joint / own-joint column norm (-: both neighbours break the bound; "
                  f"{keeps.sum()} of {d} keep it)")
            for t, gain in enumerate(("kp", "ki", "kd")):
                ratios = " ".join(f"{cross[i] / own[i]:7.3f}" if keeps[i] else "      -"
                                  for i in range(6 * t, 6 * t + 6))
                print(f"  {gain}1..{gain}6 {ratios}")
            share = np.linalg.norm(cross[keeps]) / np.linalg.norm(total[keeps])
            print(f"  ||J_cross|| / ||J|| = {share:.3f}")


def batch_memory() -> None:
    print("19-episode butterfly Jacobian batch (k0 and 18 neighbours at h = 1e-3)")
    print(f"{'preset':9s} {'residuals':>9s} {'array MB':>9s} {'peak MB':>8s} {'s':>6s}")
    for preset in ("paper", "hardware"):
        episode = Episode(trajectory="butterfly", preset=preset)
        box = search_box(preset)
        u0 = box.to_unit(untuned_gains(preset))
        gains = box.from_unit(np.vstack([u0, u0 + 1e-3 * np.eye(len(u0))]))
        episode.run(gains[:1])
        for residuals in (False, True):
            tracemalloc.start()
            start = time.perf_counter()
            result = episode.run(gains, residuals=residuals)
            seconds = time.perf_counter() - start
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
            size = 0.0 if result.residuals is None else result.residuals.nbytes / 2**20
            print(f"{preset:9s} {residuals!s:>9s} {size:9.2f} {peak / 2**20:8.1f} {seconds:6.2f}")
        episode.close()


def variants(duration: float, budget: int) -> None:
    episode = Episode(trajectory="circle", preset="hardware", duration=duration)
    box, k0 = search_box("hardware"), untuned_gains("hardware")
    print(f"hardware preset, circle {duration:g} s, budget {budget}: best ITSE (and episodes to 1.1 x it)")
    for method in (LeastSquares(), LeastSquares(differences="central"), LeastSquares(constrained_step="backtrack"),
                   LeastSquares(diff_step=1e-3)):
        for seed in (1, 2):
            start = time.perf_counter()
            r = minimize(method, ITSEObjective(episode, residuals=True), box, seed=seed, x0=k0, max_evals=budget,
                         constraint=ms_constraint(episode))
            near = next(h.nfev for h in r.history if h.best <= 1.1 * r.fun)
            print(f"{method.differences:8s} {method.constrained_step:10s} h={method.diff_step:g} seed {seed}: "
                  f"{r.fun:.5g} ({near} episodes), {time.perf_counter() - start:.0f} s")


def traces(runs: Path, out: Path) -> None:
    from matplotlib.figure import Figure

    out.mkdir(parents=True, exist_ok=True)
    for preset in ("paper", "hardware"):
        fig = Figure(figsize=(6, 4))
        ax = fig.subplots()
        for colour, method in zip(("C0", "C1", "C2"), TRACED, strict=True):
            for i, path in enumerate(sorted(runs.glob(f"{preset}_{method}_*_full.json"))):
                history = json.loads(path.read_text())["history"]
                ax.step([h["nfev"] for h in history], [h["best"] for h in history], where="post", color=colour,
                        alpha=0.7, label=method if i == 0 else None)
        ax.set(xscale="log", yscale="log", xlabel="episodes", ylabel="best ITSE so far",
               title=f"circle ({preset} preset), one line per seed")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / f"traces_{preset}.png", dpi=100)
        print(out / f"traces_{preset}.png")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", action="store_true")
    parser.add_argument("--memory", action="store_true")
    parser.add_argument("--variants", action="store_true")
    parser.add_argument("--cross", action="store_true")
    parser.add_argument("--duration", type=float, default=1.0, help="episode length for --steps, --variants (s)")
    parser.add_argument("--budget", type=int, default=400, help="episodes per --variants run")
    parser.add_argument("--traces", nargs=2, type=Path, metavar=("RUNS", "OUT"))
    args = parser.parse_args()
    if args.traces:
        traces(*args.traces)
        return
    if args.cross:
        cross_joint_terms()
        return
    everything = not (args.steps or args.memory or args.variants)
    if args.steps or everything:
        for preset in ("hardware", "paper"):
            jacobian_disagreement(preset, args.duration)
    if args.memory or everything:
        batch_memory()
    if args.variants or everything:
        variants(args.duration, args.budget)


if __name__ == "__main__":
    main()
