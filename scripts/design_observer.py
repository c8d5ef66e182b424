"""Design the disturbance observer's bandwidth ωQ per preset (`puma_env.episodes.observer.DESIGN_BANDWIDTHS`).

For each ωQ of a grid (one ωQ on every joint), the PID gains that keep the preset's Ms bound with the observer
in the loop model: under the hardware preset the MIGO design on the loop model that includes the observer
(its Ms <= 2 on every joint; the preset's tuned gains are at the bound without the observer, so any observer
breaks it), under the paper's, which has no bound, the preset's tuned gains. Each pair is scored on
butterfly+D with the inverse-dynamics feedforward; the ωQ of the lowest ITSE is the design. The table is
printed as Markdown, with each joint's Ms.

Run: python scripts/design_observer.py [--preset hardware] [--bandwidths 40 80 120 160]
"""

from __future__ import annotations

import argparse

import numpy as np

from puma_env.episodes.engine import Episode
from puma_env.episodes.feasibility import loop_model
from puma_env.episodes.gains import tuned_gains
from puma_env.episodes.presets import PRESETS
from puma_env.reproduction.tuning import tune

SCENARIO = {"trajectory": "butterfly", "disturbance": True, "feedforward": "inverse_dynamics"}


def design_point(preset: str, bandwidth: float) -> tuple[np.ndarray, float, np.ndarray]:
    """(gains, butterfly+D ITSE, Ms per joint) of the observer at ωQ `bandwidth` rad/s under `preset`."""
    observer = f"dob:{bandwidth:g}"
    if preset == "hardware":
        gains = tune("migo", SCENARIO["trajectory"], disturbance=True, preset=preset, quiet=True,
                     feedforward="inverse_dynamics", observer=observer).result.x
    else:
        gains = tuned_gains(preset)
    with Episode(preset=preset, observer=observer, **SCENARIO) as episode:
        itse = float(episode.run(gains).itse[0])
        ms = loop_model(episode).sensitivity(gains[None])[0]
    return gains, itse, ms


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", choices=PRESETS, default="hardware")
    parser.add_argument("--bandwidths", type=float, nargs="+", default=[40.0, 80.0, 120.0, 160.0])
    args = parser.parse_args()
    rows = []
    for bandwidth in args.bandwidths:
        _, itse, ms = design_point(args.preset, bandwidth)
        rows.append((bandwidth, itse, ms))
        print(f"ωQ {bandwidth:g} rad/s: butterfly+D ITSE {itse:.6g}, Ms {np.array2string(ms, precision=3)}",
              flush=True)
    print(f"\n| ωQ, rad/s | butterfly+D ITSE ({args.preset}, PID + FF + DOB) | Ms, joints 1-6 |\n|---|---|---|")
    for bandwidth, itse, ms in rows:
        print(f"| {bandwidth:g} | {itse:.4g} | {' '.join(f'{m:.3f}' for m in ms)} |")
    best = min(rows, key=lambda row: row[1])
    print(f"\ndesign: ωQ {best[0]:g} rad/s")


if __name__ == "__main__":
    main()
