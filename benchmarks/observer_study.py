"""The disturbance observer against the PID and the feedforward, and the oracle, on the robustness scenarios.

Under a preset (hardware by default), on butterfly+D and the RL study's ten robustness scenarios
(`rl_study.SCENARIOS`), the ITSE of

* the tuned PID (the preset's shipped gains),
* the tuned PID + the inverse-dynamics feedforward (the same gains),
* the PID + feedforward + disturbance observer ("dob": the preset's designed bandwidths, with the gains tuned
  with it, `tuned_gains/<preset>-dob.json`),
* the oracle: the PID + feedforward with the true disturbance cancelled (the bound of any estimate),

each scored as the RL study scores its baselines: the Ms bound is a property of a gain set for tuning, so the
scenarios run without it (the tables report each gain set's worst Ms on the scenario's arm beside). Writes
`observer.csv` and `OBSERVER.md` (tables, the issue's targets met or missed) into --out.

Run: python benchmarks/observer_study.py [--preset hardware] [--out docs/results/observer]
"""

from __future__ import annotations

import argparse
import subprocess
from pathlib import Path

import numpy as np
from rl_study import SCENARIO, SCENARIOS

from puma_env.episodes.disturbance import CHIRP_SWEEP
from puma_env.episodes.engine import Episode
from puma_env.episodes.feasibility import loop_model
from puma_env.episodes.gains import tuned_gains
from puma_env.episodes.observer import DESIGN_BANDWIDTHS, ORDER
from puma_env.episodes.presets import PRESETS
from puma_env.rundir import write_csv, write_text

FEEDFORWARD = "inverse_dynamics"
CONTROLLERS = ("tuned PID", "PID + FF", "PID + FF + DOB", "oracle")


def _controllers(preset: str) -> dict[str, tuple[np.ndarray, dict]]:
    plain, observed = tuned_gains(preset), tuned_gains(preset, observer=True)
    return {"tuned PID": (plain, {}), "PID + FF": (plain, {"feedforward": FEEDFORWARD}),
            "PID + FF + DOB": (observed, {"feedforward": FEEDFORWARD, "observer": "dob"}),
            "oracle": (plain, {"feedforward": FEEDFORWARD, "observer": "oracle"})}


def score(preset: str) -> dict[str, dict[str, tuple[float, float]]]:
    """{scenario: {controller: (ITSE, worst Ms on the scenario's arm)}}."""
    table = {}
    for name, overrides in SCENARIOS.items():
        row = {}
        for label, (gains, options) in _controllers(preset).items():
            scenario = {**SCENARIO, **overrides, **options}
            with Episode(preset=preset, **scenario, ms_bound=None) as episode:
                itse = float(episode.run(gains).itse[0])
            with Episode(preset=preset, **scenario) as bounded:
                model = loop_model(bounded)
                ms = float(model.sensitivity(gains[None]).max()) if label != "oracle" else float("nan")
            row[label] = (itse, ms)
        table[name] = row
        print(f"{name}: " + ", ".join(f"{label} {itse:.4g}" for label, (itse, _) in row.items()), flush=True)
    return table


def _commit() -> str:
    return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                          cwd=Path(__file__).parent).stdout.strip() or "unknown"


def report(preset: str, table: dict) -> str:
    """OBSERVER.md: the conclusion, the table, the targets."""
    nominal = table["butterfly+D (training)"]
    dob, ff, oracle = (nominal[label][0] for label in ("PID + FF + DOB", "PID + FF", "oracle"))
    worse = [name for name, row in table.items() if row["PID + FF + DOB"][0] > row["PID + FF"][0]]
    lines = [f"# The disturbance observer, {preset} preset", "",
             f"On butterfly+D the PID + feedforward + disturbance observer scores {dob:.4g}, {dob / ff:.3f} times the "
             f"PID + feedforward ({ff:.4g}) and {dob / oracle:.2f} times the oracle ({oracle:.4g}), which cancels the "
             f"true disturbance and so bounds any estimate. It is no worse than PID + feedforward on "
             f"{len(table) - len(worse)} of the {len(table)} scenarios"
             f"{' (worse on: ' + ', '.join(worse) + ')' if worse else ''}.", "",
             "Terms: ITSE, the paper's integral of time-weighted squared joint error; FF, the nominal model's "
             "inverse-dynamics feedforward; DOB, the disturbance observer (`--observer dob`: ωQ "
             "per preset, with the gains tuned with it); oracle, the true D(t) cancelled through the motor's "
             "inverse; Ms, the largest maximum sensitivity over the six joint loops on the scenario's arm.", "",
             "| scenario | " + " | ".join(f"ITSE {c}" for c in CONTROLLERS) + " | Ms PID | Ms DOB |",
             "|---" * (len(CONTROLLERS) + 3) + "|"]
    for name, row in table.items():
        lines.append(f"| {name} | " + " | ".join(f"{row[c][0]:.4g}" for c in CONTROLLERS)
                     + f" | {row['tuned PID'][1]:.3f} | {row['PID + FF + DOB'][1]:.3f} |")
    top = 2 * np.pi * CHIRP_SWEEP[1]
    bandwidth = DESIGN_BANDWIDTHS[preset][0]
    leftover = abs(1.0 - 1.0 / (1.0 + 1j * top / bandwidth) ** ORDER)
    if "step + chirp disturbance" in worse:
        lines += ["", f"Where the observer loses: the step + chirp sweeps up to {CHIRP_SWEEP[1]:g} Hz "
                      f"({top:.0f} rad/s), where what the observer leaves of a disturbance, |1 - Q|, is "
                      f"{leftover:.2f} at ωQ = {bandwidth:g} rad/s: it no longer cancels there, while its gains "
                      "gave up PID gain to keep the Ms bound with the observer in the loop."]
    lines += ["", "Targets:", "",
              f"- PID + FF + DOB <= 0.25x PID + FF on butterfly+D: {dob / ff:.3f}x, "
              f"{'met' if dob <= 0.25 * ff else 'missed'}; within 2x of the oracle (stretch): {dob / oracle:.2f}x, "
              f"{'met' if dob <= 2 * oracle else 'missed'}.",
              f"- no worse than PID + FF on any scenario: {'met' if not worse else 'missed on ' + ', '.join(worse)}.",
              "", f"Produced by `python benchmarks/observer_study.py --preset {preset}` at commit {_commit()}."]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", choices=PRESETS, default="hardware")
    parser.add_argument("--out", type=Path, default=Path("docs/results/observer"))
    args = parser.parse_args()
    table = score(args.preset)
    args.out.mkdir(parents=True, exist_ok=True)
    write_csv(args.out / f"observer_{args.preset}.csv", ["preset", "scenario", "controller", "itse", "ms"],
              [[args.preset, name, label, itse, ms] for name, row in table.items()
               for label, (itse, ms) in row.items()])
    write_text(args.out / f"OBSERVER_{args.preset}.md", report(args.preset, table))
    print(f"wrote {args.out}/observer_{args.preset}.csv, OBSERVER_{args.preset}.md")


if __name__ == "__main__":
    main()
