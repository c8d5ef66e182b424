"""The RL study: learned controllers measured against the tuned PID, written to docs/results/rl/.

Runs, each in its own resumable directory under `--runs` (default `<out>/runs/`, not committed: a policy
directory of `puma560 train` with its checkpoint), `--jobs` at a time, each on one core:

* per preset, `ppo`, `sac` and `td3` in residual mode over the study's base, `<out>/base_gains_<preset>.json`:
  a copy of the preset's shipped tuned gains (`--base-gains tuned`) taken when the study first starts, so
  that a later refresh of the shipped gains changes neither the runs nor the baselines they are measured
  against; on the main scenario, butterfly+D, for `--seeds` seeds and `TIMESTEPS` env steps each (`--timesteps`
  sets one budget for all);
* per preset, the best of them (lowest median final ITSE) again in "gains" and "voltage" modes;
* per preset, the per-joint tuner on the same scenario (for the cost comparison).

Then `<out>/REPORT.md` with the learning curves (`figures/learning_curves_<preset>.png`: median eval
ITSE against env steps, the min-max band over seeds, and the untuned and tuned PID as horizontal
lines, and the tuned PID with the inverse-dynamics feedforward; every evaluation point in `curves.csv`),
the final table (`final.csv`), the generalization of each preset's best residual policy
(`generalization.csv`: circle+D, payload 2.5 kg, link masses x0.8 and x1.2, the step-and-chirp
disturbance, each beside the tuned PID), and the cost (`cost.csv`: episodes of experience against
the per-joint tuner's episodes to reach the same ITSE). Each preset's best residual policy is copied
to `<out>/policies/<preset>-<algo>-residual/`.

Stopped at any point, the same command continues: finished runs are read back, a run in progress
resumes from its last evaluation's checkpoint.

    python benchmarks/rl_study.py --out docs/results/rl --jobs 2        # the study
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
from puma_env.reproduction.tuning import tune
from puma_env.rundir import write_csv, write_text

log = logging.getLogger("rl_study")

SCENARIO = {"trajectory": "butterfly", "disturbance": True}
"""The main scenario: every run trains and is evaluated on it."""
TIMESTEPS = {"ppo": 300_000, "sac": 60_000, "td3": 60_000}
"""Env steps per run: 477 butterfly episodes for PPO, 95 for SAC and TD3. Measured in the committed study
(hyperparams.json version 3, four runs sharing this machine's 2 cores, evaluations included): PPO ran at
260-300 env steps/s a run and SAC and TD3 at 53-62 (their 4 gradient steps per step of 16 arms bound them), so
a run of either took 16-19 min, and the study about 2 h of both cores. At 300k steps each, the off-policy
runs alone would take it past 6 h; the curves are plotted against env steps, so every algorithm can be
compared at 60k."""
SEEDS = 3
TARGET_GAIN = 0.3
"""The study's target: the best residual policy's median ITSE at least 30% below the tuned PID's."""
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


def study_base(out: Path, preset: str) -> Path:
    """The study's residual base for `preset`: `<out>/base_gains_<preset>.json`, copied from the preset's
    shipped tuned gains (`tuned_gains/<preset>.json`, gains and provenance) the first time it is asked for."""
    base = out / f"base_gains_{preset}.json"
    if not base.exists():
        write_text(base, (TUNED_GAINS_DIR / f"{preset}.json").read_text())
    return base


def _run_dir(runs: Path, preset: str, algo: str, mode: str, seed: int) -> Path:
    return runs / f"{preset}-{algo}-{mode}-s{seed}"


def _train_one(where: Path, base: Path, preset: str, algo: str, mode: str, seed: int, timesteps: int) -> str:
    """One run, in a worker process of its own: one simulation thread, one torch thread, no progress bar."""
    import torch

    torch.set_num_threads(1)
    summary = train(algo, mode, timesteps, preset=preset, base_gains=str(base), seed=seed, out=where, resume=True,
                    quiet=True, nthread=1, **SCENARIO)
    return f"{where.name}: eval ITSE {next(iter(summary['scores'].values()))['itse']:.4g} after {timesteps:,} steps"


def _train_all(specs: list[tuple[str, str, str, int]], args: argparse.Namespace,
               share: float = 1.0) -> dict[tuple, Path]:
    """Train (or read back) every run of `specs` (preset, algo, mode, seed), `args.jobs` at a time, each for
    `share` of its algorithm's budget (`_budget`)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    where = {spec: _run_dir(args.runs, *spec) for spec in specs}
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=args.jobs, mp_context=context) as pool:
        futures = [pool.submit(_train_one, where[spec], study_base(Path(args.out), spec[0]), *spec,
                               round(share * _budget(spec[1], args))) for spec in specs]
        for future in as_completed(futures):
            log.info("%s", future.result())
    return where


def _budget(algo: str, args: argparse.Namespace) -> int:
    return TIMESTEPS[algo] if args.timesteps is None else args.timesteps


def _final(run: Path) -> dict[str, float]:
    rows = read_progress(run / "progress.csv")
    last = rows[-1]
    return {"itse": last["eval_itse"], "isex": last["eval_isex"], "isey": last["eval_isey"],
            "wall_time": last["wall_time"], "env_steps": last["env_steps"],
            "steps_per_second": last["env_steps"] / last["wall_time"]}


def _median_range(values: list[float]) -> str:
    return f"{np.median(values):.4g} [{min(values):.4g}, {max(values):.4g}]"


BASELINES = {"untuned PID": ("untuned", None), "tuned PID": ("base", None),
             "tuned PID + feedforward": ("base", "inverse_dynamics")}
"""The horizontal lines of the learning curves: (gains, feedforward) on the main scenario; "base" is the
study's residual base (`study_base`)."""


def _baselines(preset: str, base: Path) -> dict[str, float]:
    scores = {}
    for label, (spec, feedforward) in BASELINES.items():
        with Episode(preset=preset, feedforward=feedforward, **SCENARIO) as episode:
            scores[label] = float(episode.run(load_gains(str(base) if spec == "base" else spec, preset)).itse[0])
    return scores


def _learning_curves(out: Path, preset: str, groups: dict[str, list[Path]], baselines: dict[str, float]) -> Path:
    fig = Figure(figsize=(12, 4.5))
    whole, near = fig.subplots(1, 2)
    for label, runs in groups.items():
        steps, values = _curves(runs)
        for ax, scale in ((whole, 1.0), (near, baselines["tuned PID"])):
            line, = ax.plot(steps, np.median(values, axis=0) / scale, label=f"{label} (median of {len(runs)})")
            ax.fill_between(steps, values.min(axis=0) / scale, values.max(axis=0) / scale, color=line.get_color(),
                            alpha=0.2)
    for (label, itse), style in zip(baselines.items(), (":", "--", "-."), strict=True):
        whole.axhline(itse, color="k", linestyle=style, label=f"{label} ({itse:.4g})")
        if label != "untuned PID":
            near.axhline(itse / baselines["tuned PID"], color="k", linestyle=style, label=label)
    near.axhline(1.0 - TARGET_GAIN, color="tab:red", linestyle=(0, (1, 3)),
                 label=f"target: {100 * TARGET_GAIN:.0f}% below the tuned PID")
    near.set_ylim(0.0, 1.5)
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
    where = args.runs / f"{preset}-per-joint-tuner"
    tune("per-joint", SCENARIO["trajectory"], SCENARIO["disturbance"], seed=0, max_evals=TUNER_EPISODES, out=where,
         resume=(where / "history.csv").exists(), quiet=True, preset=preset)
    with (where / "history.csv").open() as fh:
        history = [(int(r["nfev"]), float(r["best_itse"])) for r in csv.DictReader(fh)]
    return {name: next((n for n, best in history if best <= target), float("inf")) for name, target in targets.items()}


def _curves(runs: list[Path]) -> tuple[np.ndarray, np.ndarray]:
    """Env steps (n,) of the evaluation points all `runs` have, and each run's eval ITSE there (runs, n)."""
    curves = [read_progress(r / "progress.csv") for r in runs]
    steps = sorted(set.intersection(*[{row["env_steps"] for row in c} for c in curves]))
    values = np.array([[next(row["eval_itse"] for row in c if row["env_steps"] == s) for s in steps] for c in curves])
    return np.array(steps), values


def _episodes_to(runs: list[Path], target: float, steps_per_episode: float) -> float:
    """Episodes of experience until the median learning curve of `runs` first reaches `target` (inf: never)."""
    steps, values = _curves(runs)
    median = np.median(values, axis=0)
    reached = np.flatnonzero(median <= target)
    return float(steps[reached[0]] / steps_per_episode) if reached.size else float("inf")


def study(args: argparse.Namespace) -> Path:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    budgets = ", ".join(f"{algo} {_budget(algo, args):,}" for algo in args.algos)
    mode_budget = ", ".join(f"{algo} {round(args.mode_share * _budget(algo, args)):,}" for algo in args.algos)
    lines = [
        "# Learned controllers against the tuned PID",
        "",
        f"* Produced by: `python benchmarks/rl_study.py {' '.join(args.argv)}`",
        f"* Commit: {_commit()}; {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC; {platform.machine()}, "
        f"Python {platform.python_version()}; {args.jobs} runs at a time, one core each",
        f"* Scenario: butterfly+D (train and evaluate); env steps per run: {budgets} (a gains or voltage run of "
        f"the best algorithm: {mode_budget}); seeds 0..{args.seeds - 1}; settings: puma_env/envs/hyperparams.json; one "
        "deterministic evaluation episode per evaluation point",
        "",
    ]
    residual = [(preset, algo, "residual", seed) for preset in args.presets for algo in args.algos
                for seed in range(args.seeds)]
    where = _train_all(residual, args)
    finals = {spec: _final(run) for spec, run in where.items()}
    best = {preset: min(args.algos, key=lambda a, p=preset: np.median(
        [finals[(p, a, "residual", s)]["itse"] for s in range(args.seeds)])) for preset in args.presets}
    if args.modes:
        modes = [(preset, best[preset], mode, seed) for preset in args.presets for mode in ("gains", "voltage")
                 for seed in range(args.seeds)]
        where.update(_train_all(modes, args, args.mode_share))
    final_rows, gen_rows, cost_rows, curve_rows = [], [], [], []
    for preset in args.presets:
        base = study_base(out, preset)
        baselines = _baselines(preset, base)
        groups: dict[str, list[Path]] = {}
        for (p, algo, mode, _seed), run in where.items():
            if p == preset:
                groups.setdefault(f"{algo} {mode}", []).append(run)
        finals_of = {label: [_final(r) for r in runs] for label, runs in groups.items()}
        figure = _learning_curves(out, preset, groups, baselines)
        lines += [f"## {preset} preset", "",
                  "Baselines on butterfly+D: " + "; ".join(f"{k} {v:.4g}" for k, v in baselines.items())
                  + f" (the tuned PID is the residual's base, `{base.name}`).", "",
                  f"![learning curves]({figure.relative_to(out)})", "",
                  "| run | ITSE | ISEX | ISEY | wall time (s) | env steps/s | vs tuned PID |",
                  "|---|---|---|---|---|---|---|"]
        for label, fs in finals_of.items():
            cells = [_median_range([f[k] for f in fs]) for k in ("itse", "isex", "isey")]
            itse = float(np.median([f["itse"] for f in fs]))
            wall = float(np.median([f["wall_time"] for f in fs]))
            rate = float(np.median([f["steps_per_second"] for f in fs]))
            change = 100.0 * (itse / baselines["tuned PID"] - 1.0)
            lines.append(f"| {label} | {' | '.join(cells)} | {wall:.0f} | {rate:,.0f} | {change:+.1f}% |")
            final_rows += [[preset, label, i, f["itse"], f["isex"], f["isey"], f["wall_time"], f["env_steps"]]
                           for i, f in enumerate(fs)]
            for i, run in enumerate(groups[label]):
                curve_rows += [[preset, label, i, row["env_steps"], row["wall_time"], row["eval_itse"],
                                row["eval_isex"], row["eval_isey"]] for row in read_progress(run / "progress.csv")]
        best_change = 100.0 * (np.median([f["itse"] for f in finals_of[f"{best[preset]} residual"]])
                               / baselines["tuned PID"] - 1.0)
        lines += ["", f"Best residual algorithm: {best[preset]}, median {best_change:+.1f}% ITSE against the tuned PID "
                  "it starts from.", ""]
        best_runs = groups[f"{best[preset]} residual"]
        best_run = min(best_runs, key=lambda r: _final(r)["itse"])
        target = out / "policies" / f"{preset}-{best[preset]}-residual"
        target.mkdir(parents=True, exist_ok=True)
        for name in POLICY_FILES:
            shutil.copy2(best_run / name, target / name)
        lines += [f"Generalization of the {best[preset]} residual policies (trained on butterfly+D), median "
                  "[min, max] over seeds beside their base, the tuned PID (ratio > 1: the policy is better):", "",
                  "| scenario | policy ITSE | tuned PID ITSE | ratio |", "|---|---|---|---|"]
        for name, overrides in GENERALIZATION.items():
            scores = [load_policy(r).compare(**overrides) for r in best_runs]
            policy = [next(iter(s.values()))["itse"] for s in scores]
            pid = list(scores[0].values())[1]["itse"]
            lines.append(f"| {name} | {_median_range(policy)} | {pid:.4g} | {pid / np.median(policy):.3g}x |")
            gen_rows += [[preset, best[preset], name, i, p, pid] for i, p in enumerate(policy)]
        lines += ["", f"The best seed's policy is committed in `policies/{target.name}/`; "
                  f"`puma560 evaluate --policy {out.as_posix()}/policies/{target.name}` scores it.", ""]
        steps_per_episode = control_steps({"preset": preset, "action_mode": "residual", **SCENARIO})
        medians = {label: float(np.median([f["itse"] for f in fs])) for label, fs in finals_of.items()}
        tuner = _tuner_cost(out, preset, medians, args)
        lines += ["Cost: episodes of experience until the median learning curve first reaches its final value "
                  "(RL: the first evaluation point at or below it, the base PID's own tuning not counted), beside "
                  "the episodes the per-joint tuner, tuning on butterfly+D from k0, takes until its best is at or "
                  "below the same ITSE (inf: not within its "
                  f"{TUNER_EPISODES} episodes).", "",
                  "| run | final ITSE | RL episodes | per-joint tuner episodes |", "|---|---|---|---|"]
        for label, itse in medians.items():
            if itse >= baselines["tuned PID"]:
                lines.append(f"| {label} | {itse:.4g} | no gain over the tuned PID | {tuner[label]:.0f} |")
                cost_rows.append([preset, label, itse, float("nan"), tuner[label]])
                continue
            episodes = _episodes_to(groups[label], itse, steps_per_episode)
            lines.append(f"| {label} | {itse:.4g} | {episodes:.0f} | {tuner[label]:.0f} |")
            cost_rows.append([preset, label, itse, episodes, tuner[label]])
        source = json.loads(base.read_text())["source"]
        lines += ["", f"The tuned PID's gains (the residual's base) come from: {source}.", ""]
    write_csv(out / "final.csv", ["preset", "run", "seed", "itse", "isex", "isey", "wall_time", "env_steps"],
              final_rows)
    write_csv(out / "curves.csv", ["preset", "run", "seed", "env_steps", "wall_time", "eval_itse", "eval_isex",
                                   "eval_isey"], curve_rows)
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
    parser.add_argument("--timesteps", type=int, help="one budget of env steps for every run (default: TIMESTEPS)")
    parser.add_argument("--mode-share", type=float, default=1.0,
                        help="env steps of each gains and voltage run, as a share of its algorithm's budget")
    parser.add_argument("--runs", type=Path, help="the runs' directories (default: <out>/runs)")
    parser.add_argument("--jobs", type=int, default=1, help="runs at a time, each on one core")
    parser.add_argument("--modes", action=argparse.BooleanOptionalAction, default=True,
                        help="also run the best algorithm in gains and voltage modes")
    parser.add_argument("--quiet", action="store_true", help="only warnings and the report's path")
    argv = sys.argv[1:] if argv is None else argv
    args = parser.parse_args(argv)
    args.argv = argv
    if args.runs is None:
        args.runs = Path(args.out) / "runs"
    logging.basicConfig(level=logging.WARNING if args.quiet else logging.INFO, format="%(message)s")
    print(f"wrote {study(args)}")


if __name__ == "__main__":
    main()
