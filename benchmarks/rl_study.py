"""The RL study: learned controllers measured against the tuned PID, written to docs/results/rl/.

Runs, each in its own resumable directory under `<out>/runs/` (a policy directory of `puma560 train`):

* per preset, `ppo`, `sac` and `td3` in residual mode over the preset's tuned gains (`--base-gains tuned`),
  on the main scenario, butterfly+D, for `--seeds` seeds and `--timesteps` env steps each;
* per preset, the best of them (lowest median final ITSE) again in "gains" and "voltage" modes;
* per preset, the per-joint tuner on the same scenario (for the cost comparison).

Then `<out>/REPORT.md` with the learning curves (`figures/learning_curves_<preset>.png`: median eval
ITSE against env steps, the min-max band over seeds, and the untuned and tuned PID as horizontal
lines), the final table (`final.csv`), the generalization of each preset's best residual policy
(`generalization.csv`: circle+D, payload 2.5 kg, link masses x0.8 and x1.2, the step-and-chirp
disturbance, each beside the tuned PID), and the cost (`cost.csv`: episodes of experience against
the per-joint tuner's episodes to reach the same ITSE). Each preset's best residual policy is copied
to `<out>/policies/<preset>-<algo>-residual/`.

Stopped at any point, the same command continues: finished runs are read back, a run in progress
resumes from its last evaluation's checkpoint.

    python benchmarks/rl_study.py --out docs/results/rl                 # the study: 3 seeds x 300k steps
    python benchmarks/rl_study.py --out /tmp/pilot --presets hardware --algos ppo --seeds 1 \\
        --timesteps 40960 --no-modes                                     # a pilot
"""

from __future__ import annotations

import argparse
import csv
import datetime
import json
import logging
import platform
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from puma_env.envs.saved_policy import POLICY_FILES, load_policy
from puma_env.envs.train import ALGOS, control_steps, read_progress, train
from puma_env.episodes.disturbance import load_step_and_chirp
from puma_env.episodes.engine import Episode
from puma_env.episodes.gains import TUNED_GAINS_DIR, load_gains
from puma_env.episodes.presets import PRESETS
from puma_env.reproduction.rundir import write_csv, write_text
from puma_env.reproduction.tuning import tune

log = logging.getLogger("rl_study")

SCENARIO = {"trajectory": "butterfly", "disturbance": True}
"""The main scenario: every run trains and is evaluated on it."""
TIMESTEPS = 300_000
"""Env steps per run: 477 butterfly episodes. Measured with `puma560 train` on butterfly+D (hyperparams.json
version 3, this 2-core machine shared with other work, one run at a time, evaluations included): PPO trains at
about 2,300-2,500 env steps/s on either preset (2 min a run), SAC and TD3 at about 200-215 after their 5000
random steps (their gradient steps bound them: 24 min a run). So the residual runs (3 seeds x ppo, sac, td3 x 2
presets) take about 5 h, the best algorithm's gains and voltage runs (12 more) 25 min if it is PPO and 4.7 h if
it is SAC or TD3, the per-joint tuner's 3000 episodes 2 min a preset: the whole study about 5.5 h to 10 h."""
SEEDS = 3
TUNER_EPISODES = 3000
"""The per-joint tuner's budget on the main scenario (it reaches 1.01x its best within it on the circle)."""
GENERALIZATION = {
    "butterfly+D (training)": {},
    "circle+D": {"trajectory": "circle"},
    "payload 2.5 kg": {"payload": 2.5},
    "link masses x0.8": {"mass_scale": 0.8},
    "link masses x1.2": {"mass_scale": 1.2},
    "step + chirp disturbance": {"disturbance": load_step_and_chirp},
}
"""Scenarios the best residual policy of each preset is scored on, trained on butterfly+D only."""


def _run_dir(out: Path, preset: str, algo: str, mode: str, seed: int) -> Path:
    return out / "runs" / f"{preset}-{algo}-{mode}-s{seed}"


def _train(out: Path, preset: str, algo: str, mode: str, seed: int, args: argparse.Namespace) -> Path:
    where = _run_dir(out, preset, algo, mode, seed)
    log.info("run %s", where.name)
    train(algo, mode, args.timesteps, preset=preset, seed=seed, out=where, resume=True, quiet=args.quiet,
          nthread=args.nthread, **SCENARIO)
    return where


def _final(run: Path) -> dict[str, float]:
    rows = read_progress(run / "progress.csv")
    last = rows[-1]
    return {"itse": last["eval_itse"], "isex": last["eval_isex"], "isey": last["eval_isey"],
            "wall_time": last["wall_time"], "env_steps": last["env_steps"],
            "steps_per_second": last["env_steps"] / last["wall_time"]}


def _median_range(values: list[float]) -> str:
    return f"{np.median(values):.4g} [{min(values):.4g}, {max(values):.4g}]"


def _baselines(preset: str) -> dict[str, float]:
    with Episode(preset=preset, **SCENARIO) as episode:
        return {spec: float(episode.run(load_gains(spec, preset)).itse[0]) for spec in ("untuned", "tuned")}


def _learning_curves(out: Path, preset: str, groups: dict[str, list[Path]], baselines: dict[str, float]) -> Path:
    fig = Figure(figsize=(12, 4.5))
    whole, near = fig.subplots(1, 2)
    for label, runs in groups.items():
        curves = [read_progress(r / "progress.csv") for r in runs]
        steps = sorted(set.intersection(*[{row["env_steps"] for row in c} for c in curves]))
        values = np.array([[next(row["eval_itse"] for row in c if row["env_steps"] == s) for s in steps]
                           for c in curves])
        for ax, scale in ((whole, 1.0), (near, baselines["tuned"])):
            line, = ax.plot(steps, np.median(values, axis=0) / scale, label=f"{label} (median of {len(runs)})")
            ax.fill_between(steps, values.min(axis=0) / scale, values.max(axis=0) / scale, color=line.get_color(),
                            alpha=0.2)
    for spec, style in (("untuned", ":"), ("tuned", "--")):
        whole.axhline(baselines[spec], color="k", linestyle=style, label=f"{spec} PID ({baselines[spec]:.4g})")
    near.axhline(1.0, color="k", linestyle="--", label="tuned PID")
    near.axhline(0.7, color="k", linestyle="-.", label="target: 30% below the tuned PID")
    whole.set_yscale("log")
    whole.set_ylabel("eval ITSE (butterfly+D)")
    near.set_ylabel("eval ITSE / tuned PID's ITSE")
    for ax in (whole, near):
        ax.set_xlabel("env steps")
        ax.legend(fontsize=8)
    fig.suptitle(f"{preset} preset: deterministic evaluation; band = min-max over seeds")
    path = out / "figures" / f"learning_curves_{preset}.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    return path


def _tuner_cost(out: Path, preset: str, targets: dict[str, float], args: argparse.Namespace) -> dict[str, float]:
    """Episodes the per-joint tuner, on the main scenario, needs to first reach each target ITSE (inf: never)."""
    where = out / "runs" / f"{preset}-per-joint-tuner"
    tune("per-joint", SCENARIO["trajectory"], SCENARIO["disturbance"], seed=0, max_evals=TUNER_EPISODES, out=where,
         resume=(where / "history.csv").exists(), quiet=True, nthread=args.nthread, preset=preset)
    with (where / "history.csv").open() as fh:
        history = [(int(r["nfev"]), float(r["best_itse"])) for r in csv.DictReader(fh)]
    return {name: next((n for n, best in history if best <= target), float("inf")) for name, target in targets.items()}


def _episodes_to(run: Path, target: float, steps_per_episode: float) -> float:
    for row in read_progress(run / "progress.csv"):
        if row["eval_itse"] <= target:
            return row["env_steps"] / steps_per_episode
    return float("inf")


def study(args: argparse.Namespace) -> Path:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    lines = [
        "# Learned controllers against the tuned PID",
        "",
        f"* Produced by: `python benchmarks/rl_study.py {' '.join(args.argv)}`",
        f"* Commit: {_commit()}; {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC; {platform.machine()}, "
        f"Python {platform.python_version()}",
        f"* Scenario: butterfly+D (train and evaluate); {args.timesteps:,} env steps per run; seeds "
        f"0..{args.seeds - 1}; settings: puma_env/envs/hyperparams.json; one deterministic evaluation episode "
        "per evaluation point",
        "",
    ]
    final_rows, gen_rows, cost_rows = [], [], []
    for preset in args.presets:
        baselines = _baselines(preset)
        groups = {f"{algo} residual": [_train(out, preset, algo, "residual", s, args) for s in range(args.seeds)]
                  for algo in args.algos}
        finals = {label: [_final(r) for r in runs] for label, runs in groups.items()}
        best = min(args.algos, key=lambda a: np.median([f["itse"] for f in finals[f"{a} residual"]]))
        if args.modes:
            for mode in ("gains", "voltage"):
                runs = [_train(out, preset, best, mode, s, args) for s in range(args.seeds)]
                groups[f"{best} {mode}"] = runs
                finals[f"{best} {mode}"] = [_final(r) for r in runs]
        figure = _learning_curves(out, preset, groups, baselines)
        lines += [f"## {preset} preset", "",
                  f"Untuned PID ITSE {baselines['untuned']:.4g}; tuned PID (`--base-gains tuned`) "
                  f"{baselines['tuned']:.4g}.", "", f"![learning curves]({figure.relative_to(out)})", "",
                  "| run | ITSE | ISEX | ISEY | wall time (s) | env steps/s | vs tuned PID |",
                  "|---|---|---|---|---|---|---|"]
        for label, fs in finals.items():
            cells = [_median_range([f[k] for f in fs]) for k in ("itse", "isex", "isey")]
            itse = float(np.median([f["itse"] for f in fs]))
            wall = float(np.median([f["wall_time"] for f in fs]))
            rate = float(np.median([f["steps_per_second"] for f in fs]))
            lines.append(f"| {label} | {' | '.join(cells)} | {wall:.0f} | {rate:,.0f} | "
                         f"{baselines['tuned'] / itse:.3g}x |")
            final_rows += [[preset, label, i, f["itse"], f["isex"], f["isey"], f["wall_time"], f["env_steps"]]
                           for i, f in enumerate(fs)]
        lines.append("")
        best_runs = groups[f"{best} residual"]
        best_run = min(best_runs, key=lambda r: _final(r)["itse"])
        target = Path(out) / "policies" / f"{preset}-{best}-residual"
        target.mkdir(parents=True, exist_ok=True)
        for name in POLICY_FILES:
            shutil.copy2(best_run / name, target / name)
        lines += [f"Generalization of the {best} residual policies (trained on butterfly+D), median over seeds "
                  "beside the tuned PID:", "", "| scenario | policy ITSE | tuned PID ITSE | ratio |",
                  "|---|---|---|---|"]
        for name, overrides in GENERALIZATION.items():
            scores = [load_policy(r).compare(**overrides) for r in best_runs]
            policy = [next(iter(s.values()))["itse"] for s in scores]
            pid = list(scores[0].values())[1]["itse"]
            lines.append(f"| {name} | {_median_range(policy)} | {pid:.4g} | {pid / np.median(policy):.3g}x |")
            gen_rows += [[preset, best, name, i, p, pid] for i, p in enumerate(policy)]
        lines.append("")
        steps_per_episode = control_steps({"preset": preset, "action_mode": "residual", **SCENARIO})
        medians = {label: float(np.median([f["itse"] for f in fs])) for label, fs in finals.items()}
        tuner = _tuner_cost(out, preset, medians, args)
        lines += ["Cost: episodes of experience until the median run's final ITSE is first reached (RL: the "
                  "first evaluation at or below it; per-joint tuner on butterfly+D: the first episode whose best "
                  "is at or below it; the base PID's own tuning is not counted for RL).", "",
                  "| run | final ITSE | RL episodes | per-joint tuner episodes |", "|---|---|---|---|"]
        for label, itse in medians.items():
            if itse >= baselines["tuned"]:
                lines.append(f"| {label} | {itse:.4g} | no gain over the tuned PID | {tuner[label]:.0f} |")
                cost_rows.append([preset, label, itse, float("nan"), tuner[label]])
                continue
            episodes = float(np.median([_episodes_to(r, itse, steps_per_episode) for r in groups[label]]))
            lines.append(f"| {label} | {itse:.4g} | {episodes:.0f} | {tuner[label]:.0f} |")
            cost_rows.append([preset, label, itse, episodes, tuner[label]])
        source = json.loads((TUNED_GAINS_DIR / f"{preset}.json").read_text())["source"]
        lines += ["", f"The tuned PID's gains (the residual's base) come from: {source}.", ""]
    write_csv(out / "final.csv", ["preset", "run", "seed", "itse", "isex", "isey", "wall_time", "env_steps"],
              final_rows)
    write_csv(out / "generalization.csv", ["preset", "algo", "scenario", "seed", "policy_itse", "tuned_pid_itse"],
              gen_rows)
    write_csv(out / "cost.csv", ["preset", "run", "final_itse", "rl_episodes", "tuner_episodes"], cost_rows)
    write_text(out / "REPORT.md", "\n".join(lines) + "\n")
    return out / "REPORT.md"


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="docs/results/rl")
    parser.add_argument("--presets", nargs="+", default=list(PRESETS), choices=PRESETS)
    parser.add_argument("--algos", nargs="+", default=list(ALGOS), choices=ALGOS)
    parser.add_argument("--seeds", type=int, default=SEEDS)
    parser.add_argument("--timesteps", type=int, default=TIMESTEPS)
    parser.add_argument("--modes", action=argparse.BooleanOptionalAction, default=True,
                        help="also run the best algorithm in gains and voltage modes")
    parser.add_argument("--nthread", type=int, help="simulation threads per run (default: all cores)")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    argv = sys.argv[1:] if argv is None else argv
    args = parser.parse_args(argv)
    args.argv = argv
    logging.basicConfig(level=logging.WARNING if args.quiet else logging.INFO, format="%(message)s")
    import torch

    torch.set_num_threads(1)
    print(f"wrote {study(args)}")


if __name__ == "__main__":
    main()
