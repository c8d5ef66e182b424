"""How long a reproduction's tuning runs should take: what each run will do, priced by measurements here.

A tuning run's wall time is its batches of episodes, its method's own work between them (CMA-ES's updates,
least-squares' models and its checks of the Ms bound, the checkpoint), and what every run costs besides
(its episode's set-up, the tuned gains' scores on the four scenarios, its files). `projected_seconds`
counts each for the runs still to do and prices it on this machine (or cluster):

* what a run asks for: its method's own loop, run for up to `DRY_SECONDS` on a stand-in objective that
  costs nothing (`batch_pattern`): the sizes of its batches per evaluation, and its own seconds per
  evaluation. Batch sizes matter: a batch of b episodes on T threads takes about ceil(b / T) episode
  times, so a per-joint batch of 7 on 2 threads costs 4 episode times, not 3.5, and a batch of 12 on 32
  threads as much as one of 32;
* each batch size, timed once on the real episode after every thread has run one (`batch_seconds`);
* the rest of a run: one real tuning run of one episode into a scratch directory, less that episode;
* the evaluations of a run: its budget, or, for a method whose loop stopped on its own rule within
  `DRY_SECONDS` on the stand-in (GPS at its mesh tolerance, CMA-ES at tolfun), as many as it took there,
  less what its checkpoint already holds when a reproduction resumes; a finished run costs nothing. On the
  paper preset's circle the stand-in's counts for GPS, GA-GPS and CMA-ES (4185, 19373, 3840) were within
  65% of the committed full reproduction's medians (2542, 13861, 6312, `docs/results/REPORT.md`) one by one
  and, with GA, SA and GA-SA at their budgets and GPS's one run for all five seeds, within 4% in sum, where
  their budgets (28503 each) made the sum 39% too large.

A resumed reproduction knows better than the stand-in for a method with finished runs here: their own
wall time per evaluation (which has every episode the Ms bound spared, every early stop and this machine's
load in it) and their median evaluations price that method's runs still to do (`finished_runs`). Only
here: on a cluster a run's wall time is shared with the runs beside it.

Runs here run one after another, so their times add up. On a cluster they run concurrently and share its
workers: they take the longer of the longest run alone and all runs' episodes at full occupancy.

Every evaluation is counted as simulated. Under a preset with an Ms bound (hardware) the episode does not
simulate a gain set that breaks it, and how many do depends on where each run goes: in the quick protocol
on the hardware circle, 5% of SA's evaluations were simulated, 40% of CMA-ES's and all of least-squares'
(which never asks for an infeasible one). The stand-in knows nothing of the bound, so under such a preset
every run is counted at its budget, and the projection is an upper bound.
"""

from __future__ import annotations

import os
import tempfile
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from puma_env.episodes.engine import Episode
from puma_env.episodes.gains import untuned_gains
from puma_env.model import params
from puma_env.reproduction.protocol import TUNED_METHODS, Protocol, run_path, tuning_jobs
from puma_env.reproduction.tuning import (
    CHECKPOINT_NAME,
    ga_episodes,
    loop_model,
    ms_constraint,
    read_run,
    search_box,
    tune,
)
from tuners import GA, Box, Loops, minimize, read_checkpoint

if TYPE_CHECKING:
    from puma_env.distributed import Cluster

TIMED_SHARE = 0.1
"""A batch size is timed if it carries this share of some method's evaluations; the others are interpolated."""
DRY_SECONDS = 5.0
"""Longest a method's loop runs on the stand-in objective to show what it asks for and whether it stops on its
own, s (per-joint CMA-ES, the slowest to stop on the paper preset, took 2.6 s)."""
OCCUPANCY = GA().population
"""Episodes of the batch whose time per episode is the cluster's when every worker is busy (at least two per
worker thread): a GA generation."""
STAND_IN_MINIMUM = 0.75
"""Where the stand-in objective is least, in unit-cube coordinates on every axis: above k0 (0.5), where tuned
gains lie, so that a method moves as it does on the real objective before it settles."""


@dataclass(frozen=True)
class Pattern:
    """What a method's loop asked for on the stand-in objective."""

    batches: Counter[int]
    """Batch size -> how many batches of that size."""
    evaluations: int
    own_seconds: float
    """The method's own time per evaluation (all but the objective), s."""
    stopped: bool
    """Whether the loop stopped by its own rule, before its budget and before `DRY_SECONDS`."""

    def batches_per_evaluation(self) -> dict[int, float]:
        return {size: count / self.evaluations for size, count in self.batches.items()}


def budget_evaluations(budget: dict) -> int:
    """The evaluations a run's budget (`Protocol.budget`) allows: the GA's are its generations' episodes."""
    return ga_episodes(budget["generations"]) if "generations" in budget else budget["max_evals"]


def stand_in(method: object) -> Callable[[np.ndarray], np.ndarray]:
    """An objective that costs nothing, in the form the method asks for (values, per-joint blocks or residuals):
    the squared distance, in log-gains, from the gains at `STAND_IN_MINIMUM`."""
    def objective(gains: np.ndarray, box: Box) -> np.ndarray:
        r = np.log(gains / box.from_unit(np.full(box.dim, STAND_IN_MINIMUM)))
        if method.residuals:
            return r
        if method.block_scores:
            return (r**2).reshape(len(r), -1, params.NJOINTS).sum(axis=1)  # joint j: gains j, j + 6, j + 12
        return (r**2).sum(axis=1)

    return objective


def batch_pattern(method: object, budget: dict, box: Box, x0: np.ndarray,
                  constraint: Callable[[np.ndarray], np.ndarray] | None, loops: Loops | None = None) -> Pattern:
    """Run a method's loop for up to `DRY_SECONDS` on `stand_in` (with the real constraint, which least-squares
    checks, and the real loop model, which migo designs on), with a scratch checkpoint as a run writes one;
    what it asked for."""
    sizes: Counter[int] = Counter()
    objective = stand_in(method)

    def counted(gains: np.ndarray) -> np.ndarray:
        sizes[len(gains)] += 1
        return objective(gains, box)

    start = time.perf_counter()
    capped = False

    def out_of_time(_: object) -> bool:
        nonlocal capped
        capped = time.perf_counter() - start > DRY_SECONDS
        return capped

    with tempfile.TemporaryDirectory() as scratch:
        result = minimize(method, counted, box, seed=0, x0=x0, max_evals=budget.get("max_evals"),
                          max_iter=budget.get("generations"), checkpoint=Path(scratch) / CHECKPOINT_NAME,
                          constraint=constraint, loops=loops, callback=out_of_time)
    stopped = not capped and result.nfev < budget_evaluations(budget)
    return Pattern(sizes, result.nfev, (time.perf_counter() - start) / result.nfev, stopped)


def batch_seconds(episode: Episode, sizes: set[int], gains: np.ndarray, nthread: int | None,
                  cluster: Cluster | None) -> dict[int, float]:
    """Wall time, s, of one batch of each size on `episode`, after a batch that gives every thread an episode (it
    loads the model and compiles the hardware servo's loop, which a run pays once per process)."""
    threads = cluster.threads() if cluster is not None else nthread or os.cpu_count() or 1
    episode.run(np.tile(gains, (max(threads, 2), 1)), nthread=nthread, cluster=cluster)
    seconds = {}
    for size in sorted(sizes):
        start = time.perf_counter()
        episode.run(np.tile(gains, (size, 1)), nthread=nthread, cluster=cluster)
        seconds[size] = time.perf_counter() - start
    return seconds


def run_overhead(tune_on: tuple[str, bool], one_episode: float, nthread: int | None, cluster: Cluster | None,
                 **options: object) -> float:
    """What a tuning run costs besides its evaluations, s: one real run of one episode, files and scores
    included, less that episode."""
    with tempfile.TemporaryDirectory() as scratch:
        start = time.perf_counter()
        tune("cma", *tune_on, seed=0, max_evals=1, out=Path(scratch) / "run", quiet=True, nthread=nthread,
             cluster=cluster, **options)
        return max(time.perf_counter() - start - one_episode, 0.0)


def done_evaluations(run_dir: Path) -> int | None:
    """Evaluations a run directory already holds: None if the run is finished, else its checkpoint's (0 if none)."""
    if read_run(run_dir) is not None:
        return None
    checkpoint = run_dir / CHECKPOINT_NAME
    if not checkpoint.exists():
        return 0
    return sum(len(points) for it in read_checkpoint(checkpoint).iterations for points, _, _ in it.evaluations)


@dataclass(frozen=True)
class FinishedRuns:
    """What a method's finished runs in a reproduction's directory took."""

    seconds_per_evaluation: float
    """Their wall times over their evaluations, s."""
    evaluations: float
    """Their median evaluations."""


def finished_runs(protocol: Protocol, methods: tuple[str, ...], out: Path | None) -> dict[str, FinishedRuns]:
    """Per method with at least one finished run in `out`, what its finished runs took ({} without `out`)."""
    if out is None:
        return {}
    results: dict[str, list] = {}
    for name, seed in tuning_jobs(protocol, methods):
        result = read_run(run_path(out, name, seed))
        if result is not None and result.nfev > 0:
            results.setdefault(name, []).append(result)
    return {name: FinishedRuns(sum(r.wall_time for r in runs) / sum(r.nfev for r in runs),
                               float(np.median([r.nfev for r in runs])))
            for name, runs in results.items()}


@dataclass(frozen=True)
class RunCost:
    """A run still to do, priced, s: alone (its batches one after another), and its share of a cluster's time
    when every worker is busy."""

    alone: float
    shared: float


def timed_sizes(patterns: list[Pattern], occupancy: int) -> set[int]:
    """The batch sizes to time: one episode, `occupancy` (a batch that keeps every thread busy), the largest
    asked for, and every size that carries `TIMED_SHARE` of some method's evaluations."""
    sizes = {1, occupancy, max(max(p.batches) for p in patterns)}
    for p in patterns:
        sizes |= {b for b, count in p.batches.items() if b * count >= TIMED_SHARE * p.evaluations}
    return sizes


def per_evaluation(pattern: Pattern, seconds: dict[int, float]) -> float:
    """Wall time per evaluation, s, of a method's batches run one after another (sizes not timed interpolated)."""
    sizes = sorted(seconds)
    batch = {b: float(np.interp(b, sizes, [seconds[s] for s in sizes])) for b in pattern.batches}
    return sum(share * batch[b] for b, share in pattern.batches_per_evaluation().items())


def jobs_to_do(protocol: Protocol, methods: tuple[str, ...], out: Path | None) -> list[tuple[str, int]]:
    """(method, evaluations its checkpoint holds, which a resumed run replays) of every run not finished in `out`
    (all of them, none done, without)."""
    todo = []
    for name, seed in tuning_jobs(protocol, methods):
        done = 0 if out is None else done_evaluations(run_path(out, name, seed))
        if done is not None:
            todo.append((name, done))
    return todo


def expected_evaluations(pattern: Pattern, budget: dict, bounded: bool) -> int:
    """The evaluations a run should take: as many as on the stand-in if its loop stopped there on its own and the
    preset has no Ms bound (which the stand-in does not know), else its budget."""
    return pattern.evaluations if pattern.stopped and not bounded else budget_evaluations(budget)


def projected_seconds(protocol: Protocol, tune_on: tuple[str, bool], nthread: int | None = None,
                      cluster: Cluster | None = None, preset: str = "paper", *,
                      methods: tuple[str, ...] = TUNED_METHODS, feedforward: str | None = None,
                      out: Path | None = None, scenario: dict | None = None) -> float:
    """Wall time, s, the tuning runs of `methods` still to do in `out` (all of them without `out`) should take
    here or on `cluster` (see the module docstring: a method with finished runs here priced by them; the others
    with every evaluation counted as simulated, and under a preset with an Ms bound every run at its budget, so
    for such a preset an upper bound). `scenario`: further episode options of the runs (`reproduce`'s)."""
    todo = jobs_to_do(protocol, methods, out)
    if not todo:
        return 0.0
    options = {"preset": preset} | ({} if feedforward is None else {"feedforward": feedforward}) | (scenario or {})
    with Episode(trajectory=tune_on[0], disturbance=tune_on[1], **options) as episode:
        k0 = untuned_gains(preset)
        box, constraint, loops = search_box(preset), ms_constraint(episode), loop_model(episode)
        patterns = {name: batch_pattern(protocol.method(name), protocol.budget(name), box, k0, constraint, loops)
                    for name in dict.fromkeys(name for name, _ in todo)}
        bounded = episode.options.ms_bound is not None
        occupancy = max(OCCUPANCY, 2 * (1 if cluster is None else cluster.threads()))
        seconds = batch_seconds(episode, timed_sizes(list(patterns.values()), occupancy), k0, nthread, cluster)
    overhead = run_overhead(tune_on, seconds[1], nthread, cluster, **options)
    busy = seconds[occupancy] / occupancy
    measured = finished_runs(protocol, methods, out) if cluster is None else {}
    costs = []
    for name, replay in todo:
        pattern = patterns[name]
        if name in measured:
            took = measured[name]
            alone = overhead + max(took.evaluations - replay, 0) * took.seconds_per_evaluation \
                + replay * pattern.own_seconds
            costs.append(RunCost(alone, alone))
            continue
        left = max(expected_evaluations(pattern, protocol.budget(name), bounded) - replay, 0)
        costs.append(RunCost(overhead + left * (per_evaluation(pattern, seconds) + pattern.own_seconds)
                             + replay * pattern.own_seconds,
                             overhead + left * (busy + pattern.own_seconds) + replay * pattern.own_seconds))
    if cluster is None:
        return sum(c.alone for c in costs)
    return max(max(c.alone for c in costs), sum(c.shared for c in costs))
