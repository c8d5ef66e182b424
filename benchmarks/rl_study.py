"""The RL study: learned controllers measured against the tuned PID and PID + feedforward, in docs/results/rl/.

Runs, each in its own resumable directory under `--runs` (default `<out>/runs/`, not committed: a policy
directory of `puma560 train` with its checkpoint), `--jobs` at a time, each on one core:

* per preset, `--algos` in residual mode over the study's base, `<out>/base_gains_<preset>.json`: a copy of
  the preset's shipped tuned gains (`--base-gains tuned`) taken when the study first starts, so that a later
  refresh of the shipped gains changes neither the runs nor the baselines they are measured against; on the
  main scenario, butterfly+D, for `--seeds` seeds and `TIMESTEPS` env steps each (`--budget ALGO=STEPS` sets
  others);
* per preset, the best of them (lowest median final ITSE) again as a residual over the base PID plus the
  inverse-dynamics feedforward, trained under model error (`KINDS["residual+ff"]`: payload, link masses,
  friction and the disturbance drawn at every reset), unless `--no-feedforward-residual`. This model-error
  setting can instead run the algorithms `--ff-algos` (recurrent-ppo among them: a policy with memory), each
  with every stacked observation count of `--history` (1: the observation of the moment), over every
  controller of `--observers` (none: PID + feedforward; dob: PID + feedforward + disturbance observer, whose
  base is `<out>/base_gains_<preset>-dob.json`, a copy of the preset's gains tuned with the observer), and take
  further env options (`--env-option KEY=VALUE`), which reach its training, its baseline and its scoring alike;
  each combination is a run kind of its own (`_variant`: e.g. "residual+ff+h4+observer=dob");
* per preset, the best algorithm again in "gains" and "voltage" modes, unless `--no-modes`;
* per preset, the per-joint tuner on the same scenario (for the cost comparison).

Every policy sees what the preset's PID sees (`observation` at the environment's default: the servo's
measurements under the hardware preset). Then `<out>/REPORT.md`, one section per preset, with the learning
curves (`figures/learning_curves_<preset>.png`: median eval ITSE against env steps, the min-max band over
seeds, each run also relative to its own base; every evaluation point in `curves.csv`), the final table
(`final.csv`), the robustness table (`robustness.csv`: every run's policies on butterfly+D and on each of
`SCENARIOS`, beside the tuned PID, the tuned PID + feedforward and each run's own base on the same episodes; the
Markdown table adds the oracle, the same PID + feedforward with D(t) cancelled exactly), the study's targets
(`TARGET_GAIN`, `OBSERVER_TARGET`), and the cost (`cost.csv`: episodes of experience against the per-joint
tuner's episodes to reach the same ITSE). Each kind's best policy (the best seed of its best algorithm) is copied
with its base gains to `<out>/policies/<preset>-<algo>-<kind>/`.

A study of some presets (`--presets`) rewrites only their sections of the report and their rows of the CSV
files: the other presets' stay as they were, each section naming the command and commit that made it.

Stopped at any point, the same command continues: finished runs are read back, a run in progress
resumes from its last evaluation's checkpoint.

    python benchmarks/rl_study.py --out docs/results/rl --jobs 2        # the study
    python benchmarks/rl_study.py --out /tmp/pilot --presets hardware --algos ppo --seeds 1 \\
        --budget ppo=40960 --no-modes                                    # a pilot
    python benchmarks/rl_study.py --out /tmp/memory --presets hardware --algos ppo --no-modes \\
        --ff-algos ppo recurrent-ppo --history 1 4 16 --observers none dob  # residuals with memory under model error
"""

from __future__ import annotations

import argparse
import csv
import datetime
import itertools
import json
import logging
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from puma_env.envs.policies import ALGOS, RECURRENT
from puma_env.envs.saved_policy import POLICY_FILES, load_policy
from puma_env.envs.train import control_steps, read_progress, train
from puma_env.episodes.disturbance import load_step_and_chirp
from puma_env.episodes.engine import Episode
from puma_env.episodes.gains import load_gains, tuned_gains_file
from puma_env.episodes.observer import parse_observer
from puma_env.episodes.presets import PRESETS
from puma_env.episodes.randomization import MODEL_ERROR
from puma_env.reproduction.tuning import tune
from puma_env.rundir import write_csv, write_text

log = logging.getLogger("rl_study")

SCENARIO = {"trajectory": "butterfly", "disturbance": True}
"""The main scenario: every run trains and is evaluated on it."""
TIMESTEPS = {"ppo": 300_000, "sac": 60_000, "td3": 60_000, "recurrent-ppo": 300_000}
"""Default env steps per run (the committed paper rows' budgets): 477 butterfly episodes for PPO, 95 for SAC and
TD3, whose 4 gradient steps per step of 16 arms make them 5-10x slower per env step (`--budget` sets others);
recurrent-ppo as PPO, whose settings it shares."""
STUDY_ALGOS = ("ppo", "sac", "td3")
"""The algorithms of the residual runs unless `--algos` names others: those without memory."""
SEEDS = 3
TARGET_GAIN = 0.3
"""The study's target: a residual's median ITSE at least 30% below its base's (the tuned PID, or the tuned PID +
feedforward under which it was trained)."""
OBSERVER_TARGET = 0.8
"""The study's target for a residual over the tuned PID + feedforward + disturbance observer: a median ITSE at most
0.8x that base's on butterfly+D, and below it on at least `OBSERVER_TARGET_SCENARIOS` of the robustness scenarios.
The observer already rejects most of D(t), which is what the 30% of `TARGET_GAIN` asked a residual to learn."""
OBSERVER_TARGET_SCENARIOS = 8
ORACLE = "oracle: tuned PID + feedforward, D cancelled"
"""The robustness table's bound: the tuned PID + feedforward with the true D(t) cancelled through the motor's
inverse (`observer="oracle"`), what no estimator of D can beat."""
TUNER_EPISODES = 3000
"""The per-joint tuner's budget on the main scenario (it reaches 1.01x its best within it on the circle)."""
FEEDFORWARD = "inverse_dynamics"
KINDS = {"residual": {}, "residual+ff": {"feedforward": FEEDFORWARD, "randomize": MODEL_ERROR, "voltage_scale": 2.0}}
"""The residual policies: over the study's base PID; over that PID plus the inverse-dynamics feedforward of the
nominal model, trained under model error (`MODEL_ERROR`, drawn at every reset; scoring is nominal), at 2 V per
unit of action instead of hyperparams.json's 5 V: that base's errors are a seventh of the PID's, and at 5 V PPO's
exploration (0.7 V) and steps drove its deterministic evaluation up, not down. Pilots (hardware, butterfly+D,
seed 0, 300k env steps, eval ITSE against the base's 0.003897): 5 V, nominal training 0.00440 (+13%); 5 V under
model error, three seeds of 1M steps, median 0.00442 (+13.5%); 2 V, nominal 0.00386 (-1%); 2 V under model error
0.00379 (-3%, its best 0.00373 after 100k steps)."""
BASE_OF = {"residual": "tuned PID", "residual+ff": "tuned PID + feedforward", "gains": "tuned PID",
           "voltage": "tuned PID"}
"""The baseline each kind of run is measured against: the controller it starts from (gains and voltage runs: the
tuned PID they would replace)."""


def _variant(mode: str) -> tuple[str, int, dict[str, object]]:
    """(kind, stacked observations, env options) of a run's mode: a kind of `KINDS` or "gains" / "voltage",
    then "+h<K>" for `history` K > 1 and "+KEY=VALUE" per env option (the value as JSON, else a string), in the
    order `_mode_of` writes them."""
    kind = next((k for k in sorted(KINDS, key=len, reverse=True) if mode == k or mode.startswith(k + "+")), mode)
    history, options = 1, {}
    for token in filter(None, mode[len(kind):].split("+")):
        key, sep, value = token.partition("=")
        if sep:
            options[key] = _option_value(value)
        else:
            history = int(token.removeprefix("h"))
    return kind, history, options


def _mode_of(kind: str, history: int, options: dict[str, object]) -> str:
    """The mode naming a kind of run with `history` stacked observations and further env options (`_variant`)."""
    return kind + (f"+h{history}" if history > 1 else "") + "".join(f"+{k}={_text(v)}"
                                                                       for k, v in sorted(options.items()))


def _text(value: object) -> str:
    """An env option's value as `_option_value` reads it back: a string as it is, anything else as JSON."""
    return value if isinstance(value, str) else json.dumps(value)


def _option_value(text: str) -> object:
    """An env option's value from the command line: a JSON number, boolean or null as such, else the string."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _base_of(mode: str) -> str:
    """The baseline of a mode: its kind's (`BASE_OF`), with its env options (e.g. "tuned PID + feedforward +
    observer=dob")."""
    kind, _, options = _variant(mode)
    return BASE_OF[kind] + "".join(f" + {k}={_text(v)}" for k, v in sorted(options.items()))
SCENARIOS = {
    "butterfly+D (training)": {},
    "circle+D": {"trajectory": "circle"},
    "payload 1 kg": {"payload": 1.0},
    "payload 2.5 kg": {"payload": 2.5},
    "link masses x0.8": {"mass_scale": 0.8},
    "link masses x1.2": {"mass_scale": 1.2},
    "friction x0.8": {"friction_scale": 0.8},
    "friction x1.2": {"friction_scale": 1.2},
    "step + chirp disturbance": {"disturbance": load_step_and_chirp},
    "payload 2.5 kg, link masses x1.2": {"payload": 2.5, "mass_scale": 1.2},
}
"""The robustness scenarios: each a change of the main scenario, scored with randomization off. The last is the
heaviest corner of `MODEL_ERROR`, where the hardware preset's tuned PID, with or without the feedforward, is
several times worse than at either change alone."""
WRITTEN_CSV = {
    "final.csv": ["preset", "run", "seed", "itse", "isex", "isey", "wall_time", "env_steps"],
    "curves.csv": ["preset", "run", "seed", "env_steps", "wall_time", "eval_itse", "eval_isex", "eval_isey"],
    "robustness.csv": ["preset", "run", "scenario", "seed", "policy_itse", "tuned_pid_itse", "tuned_pid_ff_itse",
                       "base_itse"],
    "cost.csv": ["preset", "run", "final_itse", "rl_episodes", "tuner_episodes"],
}
"""The study's tables, each with a first column of presets: a study of some presets keeps the others' rows
(`_kept_rows`). robustness.csv's base_itse is the run's own base on the same episode."""


def study_base(out: Path, preset: str, mode: str = "residual") -> Path:
    """The study's residual base for `preset` and a run's `mode`: `<out>/base_gains_<preset>.json`, or
    `<out>/base_gains_<preset>-dob.json` for a mode with a disturbance observer, copied from the preset's shipped
    tuned gains (`tuned_gains_file`: gains and provenance) the first time it is asked for."""
    observer = parse_observer(_variant(mode)[2].get("observer"), preset)
    dob = observer is not None and observer.kind == "dob"
    base = out / f"base_gains_{preset}{'-dob' if dob else ''}.json"
    if not base.exists():
        write_text(base, tuned_gains_file(preset, dob).read_text())
    return base


def _slug(mode: str) -> str:
    """A mode as part of a directory name: "+", "=" and ":" become "-"."""
    return mode.replace("+", "-").replace("=", "-").replace(":", "-")


def _run_dir(runs: Path, preset: str, algo: str, mode: str, seed: int) -> Path:
    return runs / f"{preset}-{algo}-{_slug(mode)}-s{seed}"


def _train_one(where: Path, base: Path, preset: str, algo: str, mode: str, seed: int, timesteps: int) -> str:
    """One run, in a worker process of its own: one simulation thread, hyperparams.json's torch threads (recorded
    in the run's policy.json), no progress bar."""
    kind, history, options = _variant(mode)
    action_mode = "residual" if kind in KINDS else kind
    summary = train(algo, action_mode, timesteps, preset=preset, base_gains=str(base), seed=seed, out=where,
                    resume=True, quiet=True, nthread=1, history=history, **SCENARIO,
                    **KINDS.get(kind, {}), **options)
    return f"{where.name}: eval ITSE {next(iter(summary['scores'].values()))['itse']:.4g} after {timesteps:,} steps"


def _train_all(specs: list[tuple[str, str, str, int]], args: argparse.Namespace,
               share: float = 1.0) -> dict[tuple, Path]:
    """Train (or read back) every run of `specs` (preset, algo, mode, seed), `args.jobs` at a time, each for
    `share` of its algorithm's budget (`args.budget`)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    where = {spec: _run_dir(args.runs, *spec) for spec in specs}
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=args.jobs, mp_context=context) as pool:
        futures = [pool.submit(_train_one, where[spec], study_base(Path(args.out), spec[0], spec[2]), *spec,
                               round(share * args.budget[spec[1]])) for spec in specs]
        for future in as_completed(futures):
            log.info("%s", future.result())
    return where


def _budgets(pairs: list[str]) -> dict[str, int]:
    """`TIMESTEPS` with the `--budget ALGO=STEPS` pairs applied."""
    budget = dict(TIMESTEPS)
    for pair in pairs:
        algo, _, steps = pair.partition("=")
        if algo not in ALGOS or not steps.isdigit() or int(steps) < 1:
            raise SystemExit(f"--budget: {pair!r} is not ALGO=STEPS with ALGO one of {', '.join(ALGOS)} and STEPS "
                             "a positive integer")
        budget[algo] = int(steps)
    return budget


def _history(text: str) -> int:
    """A `--history` count: a positive integer."""
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer (observations stacked), got {text!r}")
    return int(text)


def _env_option(text: str) -> tuple[str, object]:
    """A `--env-option KEY=VALUE` pair; "+" in either would break the run's mode (`_variant`); the observer is
    `--observers`'."""
    key, sep, value = text.partition("=")
    if not sep or not key.isidentifier() or not value or "+" in value:
        raise argparse.ArgumentTypeError(f"must be KEY=VALUE with KEY an option name and a VALUE without '+', "
                                         f"got {text!r}")
    if key == "observer":
        raise argparse.ArgumentTypeError(f"the observer is set by --observers, got {text!r}")
    return key, _option_value(value)


def _observer(text: str) -> str:
    """An `--observers` value: "none" or an observer `parse_observer` reads ("dob", "dob:WQ"; not the oracle,
    which the robustness table shows as a bound)."""
    if text == "none":
        return text
    try:
        kind = parse_observer(text, "hardware").kind
    except ValueError:
        kind = None
    if kind != "dob":
        raise argparse.ArgumentTypeError(f"must be 'none', 'dob' or 'dob:WQ' (rad/s), got {text!r}")
    return text


def _final(run: Path) -> dict[str, float]:
    rows = read_progress(run / "progress.csv")
    last = rows[-1]
    return {"itse": last["eval_itse"], "isex": last["eval_isex"], "isey": last["eval_isey"],
            "wall_time": last["wall_time"], "env_steps": last["env_steps"],
            "steps_per_second": last["env_steps"] / last["wall_time"]}


def _median_range(values: list[float]) -> str:
    return f"{np.median(values):.4g} [{min(values):.4g}, {max(values):.4g}]"


BASELINES = {"untuned PID": ("untuned", None), "tuned PID": ("base", None),
             "tuned PID + feedforward": ("base", FEEDFORWARD)}
"""The horizontal lines of the learning curves: (gains, feedforward) on the main scenario; "base" is the
study's residual base (`study_base`)."""


def _baselines(preset: str, out: Path, modes: list[str]) -> dict[str, float]:
    """`BASELINES` on the main scenario, then the base of each mode with env options (`_base_of`), each on its
    mode's base gains (`study_base`)."""
    scores = {}
    for label, (spec, feedforward) in BASELINES.items():
        gains = str(study_base(out, preset)) if spec == "base" else spec
        with Episode(preset=preset, feedforward=feedforward, **SCENARIO) as episode:
            scores[label] = float(episode.run(load_gains(gains, preset)).itse[0])
    for mode in modes:
        kind, _, options = _variant(mode)
        label = _base_of(mode)
        if label not in scores:
            _, feedforward = BASELINES[BASE_OF[kind]]
            with Episode(preset=preset, feedforward=feedforward, **SCENARIO, **options) as episode:
                scores[label] = float(episode.run(load_gains(str(study_base(out, preset, mode)), preset)).itse[0])
    return scores


def _goal(mode: str) -> float:
    """A mode's target as a share of its base's ITSE: `OBSERVER_TARGET` over an observer, else `TARGET_GAIN`
    below it."""
    return OBSERVER_TARGET if "observer" in _variant(mode)[2] else 1.0 - TARGET_GAIN


def _mode(label: str) -> str:
    return label.split(" ", 1)[1]


def _learning_curves(out: Path, preset: str, groups: dict[str, list[Path]], baselines: dict[str, float]) -> Path:
    fig = Figure(figsize=(12, 4.5))
    whole, near = fig.subplots(1, 2)
    for label, runs in groups.items():
        steps, values = _curves(runs)
        for ax, scale in ((whole, 1.0), (near, baselines[_base_of(_mode(label))])):
            line, = ax.plot(steps, np.median(values, axis=0) / scale, label=f"{label} (median of {len(runs)})")
            ax.fill_between(steps, values.min(axis=0) / scale, values.max(axis=0) / scale, color=line.get_color(),
                            alpha=0.2)
    for (label, itse), style in zip(baselines.items(), itertools.cycle((":", "--", "-.", (0, (3, 1, 1, 1)))),
                                    strict=False):
        whole.axhline(itse, color="k", linestyle=style, label=f"{label} ({itse:.4g})")
    near.axhline(1.0, color="k", linestyle="--", label="the run's base (residual+ff: tuned PID + feedforward, with "
                 "the observer where the run names it; the others: tuned PID)")
    for goal in sorted({_goal(_mode(label)) for label in groups}):
        near.axhline(goal, color="tab:red", linestyle=(0, (1, 3)) if goal < 0.75 else (0, (5, 3)),
                     label=f"target: {goal:g}x the base" + (" (over the observer)" if goal == OBSERVER_TARGET else ""))
    near.set_ylim(0.0, 1.5)
    whole.set_yscale("log")
    whole.set_ylabel("eval ITSE (butterfly+D)")
    near.set_ylabel("eval ITSE / its base's ITSE")
    for ax in (whole, near):
        ax.set_xlabel("env steps")
    whole.legend(fontsize=8)
    near.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=2)
    fig.suptitle(f"{preset} preset: deterministic evaluation; band = min-max over seeds")
    path = out / "figures" / f"learning_curves_{preset}.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    return path


def _tuner_cost(preset: str, targets: dict[str, float], args: argparse.Namespace) -> dict[str, float]:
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


def _robustness(groups: dict[str, list[Path]]) -> dict[str, dict[str, list[float]]]:
    """{scenario: {run label (policy ITSE per seed) or "tuned PID" / "tuned PID + feedforward": [ITSE]}}, every
    score a step-wise episode of `SCENARIOS`' options, randomization off.

    The baselines are action 0 of a policy over the plain base PID, with and without the feedforward, and with
    the feedforward and the true D(t) cancelled (`ORACLE`); and action 0 of a policy of each mode that has env
    options (its own base: with an observer, the gains tuned with it), so that they run on the same episodes as
    the policies.
    """
    policies = {label: [load_policy(r) for r in runs] for label, runs in groups.items()}
    reference = next(loaded[0] for label, loaded in policies.items() if _mode(label) == "residual")
    extra = {_base_of(_mode(label)): loaded[0] for label, loaded in policies.items() if _variant(_mode(label))[2]}
    with_oracle = any(_variant(_mode(label))[0] == "residual+ff" for label in groups)
    table: dict[str, dict[str, list[float]]] = {}
    for name, overrides in SCENARIOS.items():
        row = {"tuned PID": [reference.base_score(**overrides)["itse"]],
               "tuned PID + feedforward": [reference.base_score(**overrides, feedforward=FEEDFORWARD)["itse"]]}
        if with_oracle:
            row[ORACLE] = [reference.base_score(**overrides, feedforward=FEEDFORWARD, observer="oracle")["itse"]]
        row.update({base: [policy.base_score(**overrides)["itse"]] for base, policy in extra.items()})
        for label, loaded in policies.items():
            row[label] = [policy.score(**overrides)["itse"] for policy in loaded]
        table[name] = row
        log.info("robustness: %s scored", name)
    return table


def _robustness_lines(table: dict[str, dict[str, list[float]]]) -> list[str]:
    labels = list(next(iter(table.values())))
    lines = ["| scenario | " + " | ".join(labels) + " |", "|---" * (len(labels) + 1) + "|"]
    for name, row in table.items():
        lines.append(f"| {name} | " + " | ".join(f"{np.median(row[label]):.4g}" for label in labels) + " |")
    return lines


def _best_of_kinds(finals_of: dict[str, list[dict[str, float]]]) -> dict[str, str]:
    """{residual mode (a kind of `KINDS`, or a variant of one): the label of its run with the lowest median final
    ITSE}, for the modes that ran."""
    best = {}
    modes = dict.fromkeys(_mode(label) for label in finals_of if _variant(_mode(label))[0] in KINDS)
    for mode in modes:
        labels = [label for label in finals_of if _mode(label) == mode]
        best[mode] = min(labels, key=lambda label: np.median([f["itse"] for f in finals_of[label]]))
    return best


def _target_lines(finals_of: dict[str, list[dict[str, float]]], baselines: dict[str, float],
                  table: dict[str, dict[str, list[float]]]) -> list[str]:
    """The study's targets for the residual kinds (median over seeds), met or missed and by how much."""
    lines = []
    for mode, best in _best_of_kinds(finals_of).items():
        kind = _variant(mode)[0]
        itse = float(np.median([f["itse"] for f in finals_of[best]]))
        base = _base_of(mode)
        goal = _goal(mode) * baselines[base]
        verdict = "met" if itse <= goal else f"missed: {100 * (itse / goal - 1):.1f}% above the target"
        line = (f"* {best}: median ITSE {itse:.4g} on butterfly+D, {100 * (itse / baselines[base] - 1):+.1f}% "
                f"against the {base} ({baselines[base]:.4g}); target {goal:.4g} ({_goal(mode):g}x): {verdict}.")
        if kind == "residual+ff":
            worse = [name for name, row in table.items() if np.median(row[best]) >= np.median(row[base])]
            line += (f" Lower than the {base} on every robustness scenario." if not worse else
                     f" Not lower than the {base} on {len(worse)} of {len(table)}: {'; '.join(worse)}.")
            if _goal(mode) == OBSERVER_TARGET:
                lower = len(table) - len(worse)
                line += (f" Lower on {lower} of {len(table)} scenarios (target: {OBSERVER_TARGET_SCENARIOS}): "
                         f"{'met' if lower >= OBSERVER_TARGET_SCENARIOS else 'missed'}.")
        lines.append(line)
    return lines


def _measured(args: argparse.Namespace, preset: str, algos: list[str]) -> list[str]:
    """What a preset's section measured: the scenario, the budgets, the seeds and what the policies observe."""
    budgets = ", ".join(f"{algo} {args.budget[algo]:,}" for algo in algos)
    return [f"* Scenario: butterfly+D (train and evaluate); env steps per run: {budgets} (a gains or voltage run: "
            f"{args.mode_share:g} of its algorithm's); seeds 0..{args.seeds - 1}; settings: "
            "puma_env/envs/hyperparams.json; one deterministic evaluation episode per evaluation point",
            f"* Observation: {_observation(preset)}",
            *([f"* residual+ff: the {FEEDFORWARD} feedforward of the nominal model under the residual, trained under "
               f"`--randomize model-error` ({', '.join(f'{k} {lo:g}-{hi:g}' for k, (lo, hi) in MODEL_ERROR.items())}"
               f"), {KINDS['residual+ff']['voltage_scale']:g} V per unit of action (`KINDS` in "
               "benchmarks/rl_study.py); algorithms: "
               f"{', '.join(args.ff_algos) if args.ff_algos else 'the best of the residual runs'}; stacked "
               f"observations: {', '.join(map(str, args.history))}; observers: {', '.join(args.observers)}; "
               "env options: "
               f"{', '.join(f'{k}={_text(v)}' for k, v in sorted(args.env_options.items())) or 'none'}"]
              if args.feedforward_residual else []), ""]


def _provenance(args: argparse.Namespace) -> list[str]:
    """How a preset's runs were made, for the report's Provenance appendix: the command (its `--reason` given on a
    line of its own rather than shell-quoted inside it, its `--runs` directory as RUNS: where the uncommitted
    run directories were kept), the commit and why it ran."""
    hidden = {"--reason": "REASON", "--runs": "RUNS"}  # the reason on a line of its own; no path of the machine
    argv = [hidden.get(args.argv[i - 1], a) if i else a for i, a in enumerate(args.argv)]
    return [f"* Produced by: `python benchmarks/rl_study.py {shlex.join(argv)}`",
            f"* Commit: {_commit()}; {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC; {args.jobs} runs at "
            "a time, one core each",
            *([f"* Why it ran: {args.reason}"] if args.reason else []), ""]


def _observation(preset: str) -> str:
    from puma_env.episodes.tracking import default_observation, tracking_options

    _, options = tracking_options(preset=preset, **SCENARIO)
    seen = default_observation(options)
    return {"measured": "measured: the encoder's angle one sample late, the servo's filtered derivative and its "
                        "integrator, as the PID sees them",
            "true": "true: the simulated joint angles and speeds, as the PID sees them"}[seen]


def _section(args: argparse.Namespace, preset: str,
             where: dict[tuple, Path]) -> tuple[list[str], list[str], dict[str, list]]:
    """The report's section of `preset`, the lines of its targets (what the study shows) and its rows of
    `WRITTEN_CSV`."""
    out = Path(args.out)
    rows: dict[str, list] = {name: [] for name in WRITTEN_CSV}
    groups: dict[str, list[Path]] = {}
    for (p, algo, mode, _seed), run in where.items():
        if p == preset:
            groups.setdefault(f"{algo} {mode}", []).append(run)
    bases = list(dict.fromkeys([study_base(out, preset), *(study_base(out, preset, _mode(label)) for label in groups)]))
    baselines = _baselines(preset, out, [_mode(label) for label in groups])
    finals_of = {label: [_final(r) for r in runs] for label, runs in groups.items()}
    figure = _learning_curves(out, preset, groups, baselines)
    table = _robustness(groups)
    targets = _target_lines(finals_of, baselines, table)
    lines = [f"## {preset} preset", "", *_measured(args, preset, sorted({label.split()[0] for label in groups})),
             "Targets (median of the seeds):", "", *targets, "",
             "Baselines on butterfly+D: " + "; ".join(f"{k} {v:.4g}" for k, v in baselines.items())
             + f" (the tuned PID is the residual's base, `{bases[0].name}`"
             + "".join(f"; with the observer, `{b.name}`" for b in bases[1:]) + ").", "",
             f"![learning curves]({figure.relative_to(out)})", "",
             "| run | ITSE | ISEX | ISEY | wall time (s) | env steps/s | vs its base |",
             "|---|---|---|---|---|---|---|"]
    for label, fs in finals_of.items():
        cells = [_median_range([f[k] for f in fs]) for k in ("itse", "isex", "isey")]
        itse = float(np.median([f["itse"] for f in fs]))
        wall = float(np.median([f["wall_time"] for f in fs]))
        rate = float(np.median([f["steps_per_second"] for f in fs]))
        base_label = _base_of(_mode(label))
        change = 100.0 * (itse / baselines[base_label] - 1.0)
        lines.append(f"| {label} | {' | '.join(cells)} | {wall:.0f} | {rate:,.0f} | {change:+.1f}% ({base_label}) |")
        rows["final.csv"] += [[preset, label, i, f["itse"], f["isex"], f["isey"], f["wall_time"], f["env_steps"]]
                              for i, f in enumerate(fs)]
        for i, run in enumerate(groups[label]):
            rows["curves.csv"] += [[preset, label, i, row["env_steps"], row["wall_time"], row["eval_itse"],
                                    row["eval_isex"], row["eval_isey"]] for row in read_progress(run / "progress.csv")]
    lines += ["", "Robustness: median ITSE over seeds of each run's policies, beside the tuned PID, the tuned PID + "
              "feedforward, the oracle (the same with D(t) cancelled exactly) and each run's own base on the same "
              "episodes (trained on butterfly+D only; scored with randomization off):", "",
              *_robustness_lines(table), ""]
    for name, row in table.items():
        for label in groups:
            rows["robustness.csv"] += [[preset, label, name, i, itse, row["tuned PID"][0],
                                        row["tuned PID + feedforward"][0], row[_base_of(_mode(label))][0]]
                                       for i, itse in enumerate(row[label])]
    for mode, best in _best_of_kinds(finals_of).items():
        best_run = min(groups[best], key=lambda r: _final(r)["itse"])
        target = out / "policies" / f"{preset}-{best.split()[0]}-{_slug(mode)}"
        target.mkdir(parents=True, exist_ok=True)
        for name in POLICY_FILES:
            shutil.copy2(best_run / name, target / name)
        scores = list(load_policy(target).compare().values())
        lines.append(f"* {best}: the best seed's policy is committed in `policies/{target.name}/` with its base "
                     f"gains; `puma560 evaluate --policy {out.as_posix()}/policies/{target.name}` scores it: ITSE "
                     f"{scores[0]['itse']:.6g} against its base's {scores[1]['itse']:.6g}.")
    steps_per_episode = control_steps({"preset": preset, "action_mode": "residual", **SCENARIO})
    medians = {label: float(np.median([f["itse"] for f in fs])) for label, fs in finals_of.items()}
    tuner = _tuner_cost(preset, medians, args)
    lines += ["", "Cost: episodes of experience until the median learning curve first reaches its final value "
              "(RL: the first evaluation point at or below it, the base PID's own tuning not counted), beside "
              "the episodes the per-joint tuner, tuning on butterfly+D from k0, takes until its best is at or "
              f"below the same ITSE (inf: not within its {TUNER_EPISODES} episodes).", "",
              "| run | final ITSE | RL episodes | per-joint tuner episodes |", "|---|---|---|---|"]
    for label, itse in medians.items():
        if itse >= baselines[_base_of(_mode(label))]:
            lines.append(f"| {label} | {itse:.4g} | no gain over its base | {tuner[label]:.0f} |")
            rows["cost.csv"].append([preset, label, itse, float("nan"), tuner[label]])
            continue
        episodes = _episodes_to(groups[label], itse, steps_per_episode)
        lines.append(f"| {label} | {itse:.4g} | {episodes:.0f} | {tuner[label]:.0f} |")
        rows["cost.csv"].append([preset, label, itse, episodes, tuner[label]])
    sources = [json.loads(b.read_text())["source"].rstrip(".") for b in bases]
    lines += ["", f"The tuned PID's gains (the residual's base) come from: {sources[0]}.", "",
              *[line for source in sources[1:] for line in
                (f"The gains under the observer (its runs' base) come from: {source}.", "")]]
    return lines, targets, rows


def _kept_sections(report: Path, presets: list[str]) -> dict[str, list[str]]:
    """The sections ("## <preset> preset" to the next "## ") of the presets not in `presets` in an existing
    report."""
    if not report.exists():
        return {}
    kept: dict[str, list[str]] = {}
    current = None
    for line in report.read_text().splitlines():
        if line.startswith("## "):
            name = line[3:].removesuffix(" preset")
            current = name if name in PRESETS and name not in presets else None
        if current is not None:
            kept.setdefault(current, []).append(line)
    return kept


def _kept_provenance(report: Path, presets: list[str]) -> dict[str, list[str]]:
    """The subsections ("### <preset> preset") of the presets not in `presets` in an existing report's
    Provenance appendix."""
    text = report.read_text() if report.exists() else ""
    if "\n## Provenance\n" not in text:
        return {}
    kept: dict[str, list[str]] = {}
    current = None
    for line in text.split("\n## Provenance\n", 1)[1].splitlines():
        if line.startswith("## "):
            break
        if line.startswith("### "):
            name = line[4:].removesuffix(" preset")
            current = name if name in PRESETS and name not in presets else None
        if current is not None:
            kept.setdefault(current, []).append(line)
    return kept


def _kept_rows(path: Path, presets: list[str]) -> list[list[str]]:
    """The rows of the presets not in `presets` in an existing table of `WRITTEN_CSV`; a robustness row written
    before its base_itse column gets it from its kind's base (residual+ff: the tuned PID + feedforward)."""
    if not path.exists():
        return []
    with path.open(newline="") as fh:
        header, *rows = list(csv.reader(fh))
    kept = [row for row in rows if row[0] not in presets]
    if path.name == "robustness.csv" and "base_itse" not in header:
        kept = [[*row, row[6] if _variant(_mode(row[1]))[0] == "residual+ff" else row[5]] for row in kept]
    return kept


def _model_error_specs(args: argparse.Namespace, best: dict[str, str]) -> list[tuple[str, str, str, int]]:
    """The model-error setting's runs (preset, algo, mode, seed): `--ff-algos` (default: each preset's best
    residual algorithm) x `--observers` x `--history` x seeds, each mode with the `--env-option`s (`_mode_of`); a
    recurrent algorithm at history 1 only (its LSTM is its memory)."""
    modes = [(history, _mode_of("residual+ff", history, {**args.env_options, **({} if observer == "none" else
                                                                                {"observer": observer})}))
             for observer in args.observers for history in args.history]
    return [(preset, algo, mode, seed) for preset in args.presets for algo in (args.ff_algos or [best[preset]])
            for history, mode in modes if history == 1 or algo not in RECURRENT for seed in range(args.seeds)]


def study(args: argparse.Namespace) -> Path:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    residual = [(preset, algo, "residual", seed) for preset in args.presets for algo in args.algos
                for seed in range(args.seeds)]
    where = _train_all(residual, args)
    finals = {spec: _final(run) for spec, run in where.items()}
    best = {preset: min(args.algos, key=lambda a, p=preset: np.median(
        [finals[(p, a, "residual", s)]["itse"] for s in range(args.seeds)])) for preset in args.presets}
    later = _model_error_specs(args, best) if args.feedforward_residual else []
    where.update(_train_all(later, args))
    if args.modes:
        modes = [(preset, best[preset], mode, seed) for preset in args.presets for mode in ("gains", "voltage")
                 for seed in range(args.seeds)]
        where.update(_train_all(modes, args, args.mode_share))
    kept = _kept_sections(out / "REPORT.md", args.presets)
    provenance = _kept_provenance(out / "REPORT.md", args.presets)
    sections: dict[str, list[str]] = dict(kept)
    shows: dict[str, list[str]] = {}
    rows = {name: _kept_rows(out / name, args.presets) for name in WRITTEN_CSV}
    for preset in args.presets:
        sections[preset], shows[preset], new_rows = _section(args, preset, where)
        provenance[preset] = [f"### {preset} preset", "", *_provenance(args)]
        for name, values in new_rows.items():
            rows[name] += values
    lines = ["# Learned controllers against the tuned PID and PID + feedforward", "",
             "**What was measured:** policies trained by reinforcement learning on butterfly+D as residuals over "
             "the tuned PID (and, where the section says so, over PID + feedforward under model error), in gains "
             "and voltage modes, several seeds each, every one scored beside the PID baselines and on robustness "
             "scenarios. **What it shows:** each preset's targets, median over seeds:", ""]
    for preset in PRESETS:
        if preset in shows:
            lines += [f"* {preset} preset, {line[2:]}" for line in shows[preset]]
        elif preset in sections:
            lines.append(f"* {preset} preset: [its section](#{preset}-preset), from an earlier run of the study.")
    lines.append("")
    for preset in PRESETS:
        if preset in sections:
            lines += sections[preset]
    lines += ["## Provenance", "", "The command and commit that made each preset's runs.", ""]
    for preset in PRESETS:
        lines += provenance.get(preset, [])
    for name, columns in WRITTEN_CSV.items():
        write_csv(out / name, columns, sorted(rows[name], key=lambda row: PRESETS.index(row[0]) if row[0] in PRESETS
                                             else len(PRESETS)))
    write_text(out / "REPORT.md", "\n".join(lines).rstrip("\n") + "\n")
    return out / "REPORT.md"


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True,
                              cwd=Path(__file__).parent).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="docs/results/rl")
    parser.add_argument("--presets", nargs="+", default=list(PRESETS), choices=PRESETS)
    parser.add_argument("--algos", nargs="+", default=list(STUDY_ALGOS), choices=ALGOS,
                        help=f"the residual runs' algorithms (default: {' '.join(STUDY_ALGOS)})")
    parser.add_argument("--seeds", type=int, default=SEEDS)
    parser.add_argument("--budget", nargs="+", default=[], metavar="ALGO=STEPS",
                        help="env steps of each run of ALGO (default: TIMESTEPS)")
    parser.add_argument("--mode-share", type=float, default=1.0,
                        help="env steps of each gains and voltage run, as a share of its algorithm's budget")
    parser.add_argument("--runs", type=Path, help="the runs' directories (default: <out>/runs)")
    parser.add_argument("--jobs", type=int, default=1, help="runs at a time, each on one core")
    parser.add_argument("--feedforward-residual", action=argparse.BooleanOptionalAction, default=True,
                        help="also the best algorithm's residual over the tuned PID + feedforward, trained under "
                             "model error")
    parser.add_argument("--ff-algos", nargs="+", choices=ALGOS, metavar="ALGO",
                        help="the model-error setting's algorithms, recurrent-ppo among them (default: the best of "
                             "the residual runs)")
    parser.add_argument("--history", nargs="+", type=_history, default=[1], metavar="K",
                        help="the model-error setting's stacked observations: a run kind per K (default: 1; a "
                             "recurrent algorithm runs at 1 only)")
    parser.add_argument("--observers", nargs="+", type=_observer, default=["none"], metavar="OBSERVER",
                        help="the model-error setting's controllers under the residual: a run kind per value, "
                             "'none' (PID + feedforward) or 'dob[:WQ]' (PID + feedforward + disturbance observer, "
                             "over the gains tuned with it) (default: none)")
    parser.add_argument("--env-option", action="append", type=_env_option, default=[], metavar="KEY=VALUE",
                        help="an env option of the model-error setting's runs, their baseline and their scoring "
                             "(e.g. initial_noise=0.01); VALUE as JSON, else a string; repeatable")
    parser.add_argument("--modes", action=argparse.BooleanOptionalAction, default=True,
                        help="also run the best algorithm in gains and voltage modes")
    parser.add_argument("--reason", help="why this study runs its presets again, for the report's opening (a study "
                        "of some presets keeps the others' sections)")
    parser.add_argument("--quiet", action="store_true", help="only warnings and the report's path")
    argv = sys.argv[1:] if argv is None else argv
    args = parser.parse_args(argv)
    args.argv = argv
    args.budget = _budgets(args.budget)
    args.env_options = dict(args.env_option)
    if args.runs is None:
        args.runs = Path(args.out) / "runs"
    logging.basicConfig(level=logging.WARNING if args.quiet else logging.INFO, format="%(message)s")
    print(f"wrote {study(args)}")


if __name__ == "__main__":
    main()
