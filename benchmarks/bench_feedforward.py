"""What the inverse-dynamics feedforward buys: ITSE with it over ITSE without, what it does alone, what it costs.

1. For both presets, on the circle and on the butterfly with the paper's disturbance, the ratio
   ITSE(PID + feedforward) / ITSE(PID alone) for the untuned gains k0 and for the shipped tuned gains
   (`tuned_gains(preset)`), at the nominal plant, with an unmodelled 2.5 kg payload and with link masses +20%
   (the feedforward keeps the nominal model); every episode simulated (the Ms bound off, which the tuned
   gains break with the payload under the hardware preset).
2. The feedforward alone: exact model, no disturbance, the arm started on the path, no limits, negligible PID
   gains (k0·1e-6), on the circle, at the 1 ms sample and at a quarter of it, with Coulomb friction and
   without: its ITSE beside k0's alone and its largest joint error.
3. Unless --skip-cost, the cost per episode with and without (`bench_episode.bench_feedforward`).

Prints 1 and 2 as Markdown tables. Run: python benchmarks/bench_feedforward.py [--skip-cost]
"""

from __future__ import annotations

import argparse

import numpy as np
from bench_episode import bench_feedforward

from puma_env.episodes.engine import Episode
from puma_env.episodes.gains import tuned_gains, untuned_gains

FEEDFORWARD = "inverse_dynamics"
SCENARIOS = {"circle": ("circle", False), "butterfly+D": ("butterfly", True)}
PLANTS = {"": {}, ", payload 2.5 kg": {"payload": 2.5}, ", links +20%": {"mass_scale": 1.2}}
TIMESTEPS = (1e-3, 2.5e-4)
"""s: the paper's sample and a quarter of it, for the feedforward alone."""


def ratios() -> None:
    columns = [scenario + plant for plant in PLANTS for scenario in SCENARIOS]
    print("ITSE(PID + feedforward) / ITSE(PID alone), the Ms bound off:\n")
    print("| preset | gains | " + " | ".join(columns) + " |")
    print("|---" * (len(columns) + 2) + "|")
    for preset in ("paper", "hardware"):
        gains = np.stack([untuned_gains(preset), tuned_gains(preset)])
        cells: list[list[str]] = [[], []]
        for options in PLANTS.values():
            for trajectory, disturbance in SCENARIOS.values():
                common = {"trajectory": trajectory, "disturbance": disturbance, "preset": preset, "ms_bound": None,
                          **options}
                with Episode(**common) as plain, Episode(**common, feedforward=FEEDFORWARD) as with_ff:
                    ratio = with_ff.run(gains).itse / plain.run(gains).itse
                for row, value in zip(cells, ratio, strict=True):
                    row.append(f"{value:.3g}")
        for label, row in zip(("untuned", "tuned"), cells, strict=True):
            print(f"| {preset} | {label} | " + " | ".join(row) + " |")


def alone() -> None:
    print("\nThe feedforward alone (k0·1e-6), paper preset, circle, exact model, started on the path (ITSE sums "
          "t²·e² over the samples, so it grows with their number: compare the ratio and the joint error):\n")
    print("| Coulomb friction | sample (ms) | ITSE, feedforward alone | ITSE, k0 alone | ratio | "
          "largest joint error (mrad) | ITSE, k0 + feedforward |")
    print("|---|---|---|---|---|---|---|")
    k0 = untuned_gains()
    for coulomb in (True, False):
        for timestep in TIMESTEPS:
            options = {"trajectory": "circle", "start_on_path": True, "timestep": timestep, "coulomb": coulomb}
            with Episode(**options) as pid_alone, Episode(feedforward=FEEDFORWARD, **options) as with_ff:
                pid, ff, both = pid_alone.run(k0), with_ff.run(k0 * 1e-6), with_ff.run(k0)
            print(f"| {'on' if coulomb else 'off'} | {1e3 * timestep:g} | {ff.itse[0]:.4g} | {pid.itse[0]:.4g} | "
                  f"{ff.itse[0] / pid.itse[0]:.2g} | {1e3 * ff.max_joint_error[0].max():.3g} | {both.itse[0]:.4g} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--skip-cost", action="store_true", help="only the ITSE tables (no timing)")
    args = parser.parse_args()
    ratios()
    alone()
    if not args.skip_cost:
        bench_feedforward()


if __name__ == "__main__":
    main()
