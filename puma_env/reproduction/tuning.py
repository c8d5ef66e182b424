"""Tuning a controller's gains (the PID's 18, computed torque's 12): the episode engine as the tuners' black-box
objective.

The objective of a gain set is its episode's ITSE (eq. 7); a diverged episode
scores inf, which every method treats as the worst possible value. The
search box is the controller's under the preset (the PID's: the paper's
[k0/3, 3·k0]; `puma_env.episodes.controllers`) mapped log-uniformly onto the
unit cube (`tuners.space.Box(log=True)`), so u = 0.5 is the untuned gains and
every method starts from, or includes, them (`x0`). The episode option
`controller` sets the dimension.

Budgets: by default every method gets the evaluations of the paper's GA
protocol, `PAPER_EVALS` = 60 + 499·57 = 28,503 (500 generations of 60 with
3 elites carried over unevaluated); the GA itself runs its 500 generations.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from puma_env.episodes.controllers import gain_names, untuned_gains
from puma_env.episodes.engine import Episode
from puma_env.episodes.feasibility import VIOLATION_SCORE, loop_model, ms_constraint, search_box
from puma_env.episodes.metrics import EpisodeResult
from puma_env.episodes.scenarios import SCENARIOS
from puma_env.episodes.setup import ROBUST, options_record
from puma_env.reproduction.figures import convergence_plot
from puma_env.reproduction.paper import GA_GENERATIONS
from puma_env.rundir import run_directory, write_csv, write_text
from tuners import Result, make_method, minimize
from tuners.ga import GA
from tuners.validation import check_integer

if TYPE_CHECKING:
    from puma_env.distributed import Cluster

def ga_episodes(generations: int, ga: GA | None = None) -> int:
    """Episodes a GA runs in `generations` (its elites are carried over unevaluated)."""
    ga = ga or GA()
    return ga.population + (generations - 1) * (ga.population - ga.elite_count)


PAPER_GENERATIONS = GA_GENERATIONS
PAPER_EVALS = ga_episodes(PAPER_GENERATIONS)
CHECKPOINT_NAME = "checkpoint.jsonl"
"""The checkpoint file inside a run directory."""
GAINS_NAME = "gains.json"
"""The run's summary inside a run directory: the tuned gains (key "gains"), their scores and the result."""
_RENAMED = {"x": "gains", "fun": "itse"}
"""`tuners.Result` fields under another name in gains.json."""
_DRAWING = threading.Lock()
"""Matplotlib is not thread-safe: runs tuned concurrently (`reproduce` on a cluster) draw one at a time."""


def scenario_name(trajectory: str, disturbance: bool) -> str:
    """The name of a scenario in `SCENARIOS` (e.g. "butterfly+D")."""
    return f"{trajectory}{'+D' if disturbance else ''}"


class TuningStopped(RuntimeError):
    """A run ended before one of its batches of episodes because its `stop` event was set; its checkpoint
    (the iterations before that batch) resumes."""


class ITSEObjective:
    """Batch objective: ITSE of each gain set (n, 18), or (n, 12) for computed torque, on one episode, here or
    on a cluster; or on several (`episodes` a sequence), combined by `robust`.

    A gain set that breaks the episode's Ms bound (hardware preset) has
    ITSE inf in its `EpisodeResult`; here it scores `VIOLATION_SCORE` plus
    its violation, which orders the infeasible sets by how far they are from
    the bound without changing any comparison between feasible ones.

    With `per_joint`, each joint's ITSE (n, 6) instead: block scores whose row
    sum is the ITSE, for methods that search the joints' gains as blocks
    (`tuners.per_joint`); joint j's block is gains (j, j + 6, j + 12), for computed torque (j, j + 6). An
    infeasible gain set's score is shared equally among its six blocks.

    With `residuals`, every sample's weighted errors t_k·e_j(k) (n, 6·nsteps),
    whose sum of squares is the ITSE, for least-squares methods; they run
    here even with a cluster (its workers return scores, not residuals), and
    an infeasible or diverged gain set's residuals are inf (those methods keep
    to the feasible set, `ms_constraint`).

    Over several scenarios (a real arm carries different tools, so one gain
    set must serve them all) the objective is the sum of the scenarios' ITSE
    or, `robust="worst"`, the largest; each batch runs on every scenario's
    episode in turn. The structure stays: block scores are the sum of the
    scenarios' per-joint ITSE, or the worst scenario's (so a row still sums
    to the objective); residuals are the scenarios' side by side (their sum
    of squares is the summed ITSE), or, `robust="worst"`, the same layout with
    every scenario's slot zero but the worst's (its sum of squares is the
    worst ITSE, and an entry means the same sample of the same episode at every
    point, so a least-squares method's differences between points never set
    one episode's error against another's).

    With `stop`, a batch asked for once the event is set raises `TuningStopped` instead of running: a run
    in another thread ends within one batch, before its checkpoint gets the unfinished iteration.
    """

    def __init__(self, episode: Episode | Sequence[Episode], nthread: int | None = None,
                 cluster: Cluster | None = None, per_joint: bool = False, residuals: bool = False,
                 robust: str = "sum", stop: threading.Event | None = None):
        if robust not in ROBUST:
            raise ValueError(f"robust must be one of {', '.join(ROBUST)}, got {robust!r}")
        self.episodes = [episode] if isinstance(episode, Episode) else list(episode)
        if not self.episodes:
            raise ValueError("an objective needs at least one episode")
        self.episode = self.episodes[0]
        self.nthread = nthread
        self.cluster = cluster
        self.per_joint = per_joint
        self.residuals = residuals
        self.robust = robust
        self.stop = stop

    def __call__(self, gains: np.ndarray) -> np.ndarray:
        if self.stop is not None and self.stop.is_set():
            path = self.episode.options.trajectory
            raise TuningStopped(f"the tuning run on {getattr(path, 'name', path)} was stopped before a batch of "
                                f"{len(gains)} episodes; its checkpoint resumes")
        if len(self.episodes) == 1:
            return self._one(self.episode, gains)
        parts = [self._one(episode, gains) for episode in self.episodes]
        if self.robust == "sum":
            return np.concatenate(parts, axis=1) if self.residuals else np.sum(parts, axis=0)
        totals = np.stack([np.sum(np.square(p), axis=1) if self.residuals else p.sum(axis=1) if self.per_joint
                           else p for p in parts])
        worst = np.argmax(totals, axis=0)
        if not (self.residuals or self.per_joint):
            return totals[worst, np.arange(len(worst))]
        if self.per_joint:
            return np.stack([parts[scenario][i] for i, scenario in enumerate(worst)])
        # Residuals: every scenario keeps its own slot, the others' zero, so that an entry is always the same
        # sample of the same episode, whichever scenario is the worst at a point.
        edges = np.cumsum([0, *(p.shape[1] for p in parts)])
        out = np.zeros((len(worst), edges[-1]))
        for i, scenario in enumerate(worst):
            out[i, edges[scenario]: edges[scenario + 1]] = parts[scenario][i]
        return out

    def _one(self, episode: Episode, gains: np.ndarray) -> np.ndarray:
        if self.residuals:
            weighted = episode.run(gains, nthread=self.nthread, residuals=True).residuals
            return weighted.reshape(len(weighted), -1)
        result = episode.run(gains, nthread=self.nthread, cluster=self.cluster)
        infeasible = VIOLATION_SCORE + result.violation
        if self.per_joint:
            joints = result.itse_per_joint.shape[1]
            return np.where(result.violated[:, None], infeasible[:, None] / joints, result.itse_per_joint)
        return np.where(result.violated, infeasible, result.itse)


@dataclass
class TuningRun:
    """A finished tuning run: the optimizer's result and the tuned gains' scores."""

    result: Result
    trajectory: str
    disturbance: bool
    scenarios: dict[str, EpisodeResult]
    controller: str = "pid"
    preset: str = "paper"
    feedforward: str | None = None
    scenario: dict = dataclasses.field(default_factory=dict)
    """The tuning scenario's other episode options (payload, path file, ...), as recorded in gains.json."""


def evaluate_scenarios(gains: np.ndarray, nthread: int | None = None, cluster: Cluster | None = None,
                       **options: object) -> dict[str, EpisodeResult]:
    """The gains' scores on the paper's four scenarios."""
    return {name: Episode(trajectory=t, disturbance=d, **options).run(gains, nthread=nthread, cluster=cluster)
            for name, (t, d) in SCENARIOS.items()}


def tune(
    method: str | object,
    trajectory: str = "circle",
    disturbance: bool = False,
    *,
    seed: int = 0,
    max_evals: int | None = None,
    generations: int | None = None,
    out: str | Path | None = None,
    resume: bool = False,
    overwrite: bool = False,
    quiet: bool = False,
    nthread: int | None = None,
    cluster: Cluster | None = None,
    scenarios: Sequence[dict] = (),
    robust: str = "sum",
    stop: threading.Event | None = None,
    **episode_options: object,
) -> TuningRun:
    """Tune a controller's gains (the PID's by default) with one method and, with `out`, write the run's files.

    Args:
        method: a name from `tuners.METHODS` (ga, sa, gps, ga-sa, ga-gps, cma, de, dual-annealing, per-joint,
            least-squares, migo; with the peers extra optuna-tpe, optuna-cma, ngopt)
            or a configured method object (e.g. `Hybrid(GA(), GPS(), first_iterations=5)`).
        trajectory, disturbance: the tuning scenario.
        seed: the run's seed; same seed, same result at any thread count.
        max_evals, generations: budgets (default: the paper's GA protocol, see module docs).
        out: the run directory, for gains.json, history.csv, convergence.png, scenarios.csv and the
            checkpoint; one run per directory (`puma_env.rundir`): a directory that holds a
            run is refused unless `resume` or `overwrite` is given.
        resume: continue the run checkpointed in `out`.
        overwrite: start over in `out`, first moving the run it holds aside to `<out>.<timestamp>`.
        quiet: no progress lines (they are logged at INFO to the "tuners" logger).
        cluster: run the batches of episodes on this Dask cluster (`puma_env.distributed.connect`);
            the result is the same bit for bit, and the checkpoint stays in `out`.
        scenarios: tune over several scenarios at once: each a dict of episode options (`trajectory`,
            `disturbance` and any field of `EpisodeOptions` but the preset, controller and feedforward) laid over
            the run's own (`[{"payload": 0.0}, {"payload": 2.5}]`), the objective their summed ITSE or, with
            `robust="worst"`, the largest (`ITSEObjective`), under every scenario's Ms bound.
        robust: "sum" or "worst", with `scenarios`.
        stop: an event that, once set, ends the run before its next batch of episodes with `TuningStopped`
            (for a run in a thread of its own: `reproduce` on a cluster); its checkpoint resumes.
        episode_options: any field of `EpisodeOptions`; `preset="hardware"` also selects that preset's
            search box and k0 (`puma_env.episodes.presets`), `controller="computed_torque"` that
            controller's gains, box and untuned start (`puma_env.episodes.controllers`).

    Raises:
        puma_env.rundir.RunDirectoryError: `out` holds a run or another process runs in it.
        tuners.CheckpointMismatch: `resume` on a checkpoint of another run.
        TuningStopped: `stop` was set.
    """
    optimizer = make_method(method) if isinstance(method, str) else method
    if max_evals is None and generations is None:
        if optimizer.name == "ga":
            generations = PAPER_GENERATIONS
        else:
            max_evals = PAPER_EVALS
    if out is None and (resume or overwrite):
        raise ValueError("resume and overwrite need the run directory `out`")
    check_integer("max_evals", max_evals, optional=True)  # bad budgets are refused before the directory is touched
    check_integer("generations", generations, optional=True)
    if robust != "sum" and not scenarios:
        raise ValueError(f"robust={robust!r} combines several scenarios: give them with scenarios (--scenario); over "
                         "the one scenario of the run it would be that scenario's ITSE, as the sum is")
    episode = Episode(trajectory=trajectory, disturbance=disturbance, **episode_options)
    preset, controller = episode.options.preset, episode.options.controller
    episodes = [episode] if not scenarios else _scenario_episodes(trajectory, disturbance, episode_options, scenarios)
    directory = contextlib.nullcontext() if out is None else run_directory(out, resume=resume, overwrite=overwrite)
    with directory as out_dir:
        result = minimize(
            optimizer, ITSEObjective(episodes, nthread, cluster, per_joint=optimizer.block_scores,
                                     residuals=getattr(optimizer, "residuals", False), robust=robust, stop=stop),
            search_box(preset, controller), seed=seed, constraint=ms_constraint(episodes), loops=loop_model(episodes),
            x0=untuned_gains(controller, preset), max_evals=max_evals, max_iter=generations,
            checkpoint=None if out_dir is None else out_dir / CHECKPOINT_NAME, resume=resume, quiet=quiet,
            identity={"trajectory": options_record({"trajectory": trajectory})["trajectory"],
                      "disturbance": disturbance,
                      "options": repr(sorted(_without_paper_preset(episode_options).items()))}
            | ({"scenarios": [options_record(s) for s in scenarios], "robust": robust} if scenarios else {}))
        scores = evaluate_scenarios(result.x, nthread=nthread, cluster=cluster, **episode_options)
        scenario = options_record(_scenario_of(trajectory, episode_options))
        if scenarios:
            scenario |= {"scenarios": [options_record(s) for s in scenarios], "robust": robust}
        run = TuningRun(result, getattr(trajectory, "name", trajectory), disturbance, scores, controller, preset,
                        episode.options.feedforward, scenario)
        if out_dir is not None:
            write_run(run, out_dir)
    return run


def _scenario_episodes(trajectory: object, disturbance: object, episode_options: dict,
                       scenarios: Sequence[dict]) -> list[Episode]:
    """One episode per scenario of a scenario set, each the run's options with the scenario's laid over them."""
    episodes = []
    for i, scenario in enumerate(scenarios):
        fixed = {"preset", "controller", "feedforward"} & set(scenario)
        if fixed:
            raise ValueError(f"scenario {i + 1} sets {', '.join(sorted(fixed))}: a scenario set shares the run's "
                             "preset, controller and feedforward")
        own = {"trajectory": trajectory, "disturbance": disturbance} | episode_options | dict(scenario)
        episodes.append(Episode(**own))
    return episodes


def _scenario_of(trajectory: object, episode_options: dict) -> dict:
    """The tuning scenario's options besides the preset, controller and feedforward (recorded on their own)."""
    return {"trajectory": trajectory} | {k: v for k, v in episode_options.items()
                                         if k not in ("preset", "controller", "feedforward")}


def _without_paper_preset(episode_options: dict) -> dict:
    """The options that identify a run: preset="paper" is the default, so runs checkpointed before the
    option existed still resume."""
    return {k: v for k, v in episode_options.items() if (k, v) != ("preset", "paper")}


def write_run(run: TuningRun, out_dir: Path) -> None:
    """gains.json, history.csv, scenarios.csv and convergence.png of a run, each written atomically.

    gains.json is the result's `to_dict` with `x` named "gains" and `fun` named "itse", beside the gain
    names, the controller, the preset and the feedforward it was tuned and scored with (gains tuned with the
    feedforward are another controller's without it), the tuning scenario and the scores on the four scenarios;
    `read_run` reads it back exactly.
    """
    r = run.result
    scores = {name: {"itse": float(s.itse[0]), "isex": float(s.isex[0]), "isey": float(s.isey[0]),
                     "diverged": bool(s.diverged[0])} for name, s in run.scenarios.items()}
    write_csv(out_dir / "history.csv", ["iteration", "nfev", "best_itse", "mean_itse", "wall_time_s"],
              [[h.iteration, h.nfev, h.best, h.mean, f"{h.wall_time:.3f}"] for h in r.history])
    write_csv(out_dir / "scenarios.csv", ["scenario", "itse", "isex", "isey", "diverged"],
              [[name, *score.values()] for name, score in scores.items()])
    with _DRAWING:
        convergence_plot(r, out_dir / "convergence.png",
                         title=f"{r.method} on {scenario_name(run.trajectory, run.disturbance)}: "
                               f"best ITSE {r.fun:.4g} after {r.nfev} episodes")
    summary = {_RENAMED.get(k, k): v for k, v in r.to_dict().items()}
    summary |= {"gain_names": list(gain_names(run.controller)), "controller": run.controller,
                "preset": run.preset, "feedforward": run.feedforward, "trajectory": run.trajectory,
                "disturbance": run.disturbance, "scenario": run.scenario, "scenarios": scores,
                "history": summary.pop("history")}
    write_text(out_dir / GAINS_NAME, json.dumps(summary, indent=2) + "\n")  # last: it marks the run finished


def read_run(out_dir: str | Path) -> Result | None:
    """The result recorded in a finished run's gains.json (None if the run has not finished)."""
    path = Path(out_dir) / GAINS_NAME
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text())
        return Result.from_dict({f.name: data[_RENAMED.get(f.name, f.name)] for f in dataclasses.fields(Result)})
    except (ValueError, KeyError, TypeError) as err:
        raise ValueError(f"not a finished run's {GAINS_NAME}: {type(err).__name__} {err} ({path})") from None
