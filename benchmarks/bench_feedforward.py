"""What the inverse-dynamics feedforward buys: ITSE with it over ITSE without, and what it costs.

For both presets, on the circle and on the butterfly with the paper's disturbance, the ratio
ITSE(PID + feedforward) / ITSE(PID alone) for the untuned gains k0 and for the committed tuned gains (the
GA-GPS gains of the best seed of the full reproductions, `docs/results/table1.csv` and
`docs/results/hardware/table1.csv`), at the nominal plant, with an unmodelled 2.5 kg payload and with link
masses +20% (the feedforward keeps the nominal model). Then the cost per episode with and without
(`bench_episode.bench_feedforward`). Run: python benchmarks/bench_feedforward.py
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
from bench_episode import bench_feedforward

from puma_env.episodes.engine import Episode
from puma_env.episodes.gains import untuned_gains

RESULTS = Path(__file__).resolve().parent.parent / "docs" / "results"
COMMITTED_GAINS = {"paper": RESULTS / "table1.csv", "hardware": RESULTS / "hardware" / "table1.csv"}
SCENARIOS = {"circle": ("circle", False), "butterfly+D": ("butterfly", True)}
PLANTS = {"nominal": {}, "payload 2.5 kg": {"payload": 2.5}, "link masses +20%": {"mass_scale": 1.2}}


def committed_gains(preset: str) -> np.ndarray:
    """The 18 gains [kp1..kp6, ki1..ki6, kd1..kd6] of a committed table1.csv."""
    with open(COMMITTED_GAINS[preset]) as f:
        rows = list(csv.DictReader(f))
    return np.array([float(r[k]) for k in ("kp", "ki", "kd") for r in rows])


def main() -> None:
    print("ITSE(PID + inverse-dynamics feedforward) / ITSE(PID alone); tuned = committed GA-GPS best-seed gains")
    print(f"{'preset':9s} {'plant':17s} {'scenario':12s} {'gains':8s} {'PID alone':>11s} {'PID + FF':>11s} "
          f"{'ratio':>8s}")
    for preset in ("paper", "hardware"):
        gains = np.stack([untuned_gains(preset), committed_gains(preset)])
        for plant, options in PLANTS.items():
            for scenario, (trajectory, disturbance) in SCENARIOS.items():
                common = {"trajectory": trajectory, "disturbance": disturbance, "preset": preset, **options}
                with Episode(**common) as plain, Episode(**common, feedforward="inverse_dynamics") as with_ff:
                    alone, both = plain.run(gains).itse, with_ff.run(gains).itse
                for i, label in enumerate(("untuned", "tuned")):
                    print(f"{preset:9s} {plant:17s} {scenario:12s} {label:8s} {alone[i]:11.4g} {both[i]:11.4g} "
                          f"{both[i] / alone[i]:8.3g}")
    bench_feedforward()


if __name__ == "__main__":
    main()
