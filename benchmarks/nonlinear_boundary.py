"""The stability boundary per joint on the linear arm and on the preset's own arm, beside the loop model's margin.

For each preset and joint, the factor on that joint's (kp, ki, kd) of the shipped tuned gains, the others held,
at which a 2 s circle episode turns unstable (`puma_env.episodes.boundary.episode_boundary`, bisection):

* the loop model's gain margin at qn (`puma_env.episodes.robustness`, what `puma560 analyze` prints) and its
  range over sixteen poses along the circle (joints 1-3 see their inertia move with the pose);
* the linear arm (`LINEAR`: Coulomb friction, the amplifier's limits and the encoder's quantization off), by
  the joint's fast mode growing, and by the episode's ITSE exceeding 100x the unscaled gains';
* the preset's own arm (`NONLINEAR`: its friction, limits and quantization on), by the ITSE criterion and by
  the fast mode's energy over the episode's second half exceeding 100x the unscaled gains' (a limit cycle:
  the amplifier's limits hold a growing mode, and its ITSE may stay small).

The fast-mode criterion is bisected in [0.8, 1.25] times the model's range along the circle (far from the
boundary the path's own motion moves the fast mode's energy between eighths); the others in [1/4, 8] times the
model's margin at qn.

Each factor is also given over the model's margin at qn. Prints the tables as Markdown (each joint's row on
stderr as it is measured); --markdown FILE also writes them.

Run: python benchmarks/nonlinear_boundary.py [--presets hardware paper] [--markdown FILE]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from puma_env.episodes import robustness
from puma_env.episodes.boundary import LINEAR, NONLINEAR, episode_boundary
from puma_env.episodes.engine import Episode
from puma_env.episodes.gains import tuned_gains
from puma_env.episodes.presets import PRESET_OPTIONS

DURATION = 2.0
"""s of circle per episode: long enough for a growing mode to show over the later eighths."""
POSES = 16
RESOLUTION = 2e-3
COLUMNS = ("joint", "model at qn", "model along the circle", "linear arm, fast mode", "linear arm, ITSE x100",
           "preset's arm, ITSE x100", "preset's arm, fast-mode energy x100")


def _margin(preset: str, gains: np.ndarray, joint: int, pose: tuple | None = None) -> float:
    o = PRESET_OPTIONS[preset]
    plant = None if pose is None else robustness.loop_plant(pose=pose)
    return robustness.stability_factor(gains, joint, True, 1e-3, bool(o["control_delay"]), o["derivative_filter"],
                                       plant)


def _boundary(preset: str, gains: np.ndarray, joint: int, margin: float, bracket: tuple[float, float],
              criterion: str, options: dict) -> str:
    """The boundary in `bracket` and its ratio to `margin`, or the bracket that holds none."""
    try:
        factor = episode_boundary(preset, gains, joint, *bracket, DURATION, criterion, RESOLUTION, **options)
    except ValueError:
        return f"none in [{bracket[0]:.3g}, {bracket[1]:.3g}]"
    return f"{factor:.3f} ({factor / margin:.3f})"


def rows(preset: str) -> list[list[str]]:
    gains = tuned_gains(preset)
    with Episode(trajectory="circle", preset=preset, **LINEAR) as episode:
        poses = episode.reference.q[:: len(episode.reference.q) // POSES]
    table = []
    for joint in range(6):
        margin = _margin(preset, gains, joint)
        along = [_margin(preset, gains, joint, tuple(pose)) for pose in poses]
        near, wide = (0.8 * min(along), 1.25 * max(along)), (margin / 4, 8 * margin)
        table.append([str(joint + 1), f"{margin:.3f}", f"{min(along):.3f}-{max(along):.3f}",
                      _boundary(preset, gains, joint, margin, near, "fast-mode", LINEAR),
                      _boundary(preset, gains, joint, margin, wide, "itse", LINEAR),
                      _boundary(preset, gains, joint, margin, wide, "itse", NONLINEAR),
                      _boundary(preset, gains, joint, margin, wide, "fast-energy", NONLINEAR)])
        print(f"{preset} " + " | ".join(table[-1]), file=sys.stderr, flush=True)
    return table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--presets", nargs="+", default=["hardware", "paper"], choices=sorted(PRESET_OPTIONS))
    parser.add_argument("--markdown", type=Path, help="also write the tables to this file")
    args = parser.parse_args()
    lines = []
    for preset in args.presets:
        lines += [f"{preset} preset: factor on one joint's (kp, ki, kd) at which the arm turns unstable (over the "
                  "model's margin at qn)", "", "| " + " | ".join(COLUMNS) + " |", "|---" * len(COLUMNS) + "|"]
        lines += ["| " + " | ".join(row) + " |" for row in rows(preset)] + [""]
    text = "\n".join(lines)
    print(text)
    if args.markdown:
        args.markdown.write_text(text)


if __name__ == "__main__":
    main()
