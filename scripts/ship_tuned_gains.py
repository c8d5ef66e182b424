"""Write a tuning run's gains as a preset's shipped tuned gains (`puma_env/episodes/tuned_gains/<preset>.json`).

The file records the gains, the method and scenario they were tuned with, where they come from (`--source`, the
command and commit of the run), and their ITSE on the paper's four scenarios, scored here;
`tests/test_tuned_gains.py` holds the file to those scores. A run tuned with the disturbance observer
(`--observer` of `tune`) is the preset's observer set, `<preset>-dob.json`, scored with the run's feedforward
and observer.

Run: python scripts/ship_tuned_gains.py RUN_DIR --source "the command and commit that produced RUN_DIR"
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from puma_env.episodes.gains import tuned_gains_file
from puma_env.reproduction.tuning import evaluate_scenarios


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a tuning run's directory (its gains.json)")
    parser.add_argument("--source", required=True, help="the command and commit that produced the run")
    args = parser.parse_args()
    run = json.loads((args.run / "gains.json").read_text())
    preset = run["preset"]
    observer = run["scenario"].get("observer")
    additions = {} if observer is None else {"feedforward": run["feedforward"], "observer": observer}
    scores = evaluate_scenarios(run["gains"], preset=preset, **additions)
    over = {key: run["scenario"][key] for key in ("scenarios", "robust") if key in run["scenario"]}
    shipped = {"gains": run["gains"], "preset": preset, "method": run["method"], "tuned_on": run["trajectory"],
               **over, **additions, "source": args.source,
               "itse": {name: float(score.itse[0]) for name, score in scores.items()}}
    path = tuned_gains_file(preset, observer is not None)
    path.write_text(json.dumps(shipped, indent=2) + "\n")
    print(f"wrote {path}: " + ", ".join(f"{name} {itse:.6g}" for name, itse in shipped["itse"].items()))


if __name__ == "__main__":
    main()
