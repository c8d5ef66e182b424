"""Reproduce the paper: tune with every method over seeds, score, compare with the paper, write a report.

`reproduce(out, quick=...)` runs, for each method of the paper (GA, SA, GPS,
GA-SA, GA-GPS) and CMA-ES, one tuning run per seed on the tuning scenario
(default: the circle without disturbance; the paper does not say which it
used), scores every tuned gain set (and the untuned k0 and the paper's
Table I gains) on the four scenarios, runs a robustness study, and writes
`REPORT.md` with CSV tables, PNG figures and MP4 videos (`puma_env.reproduction.report`).
Each tuning run keeps its own directory and checkpoint under `out/runs`, so
`resume=True` picks up finished runs and continues interrupted ones.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import threading
import time
from collections.abc import Callable
from concurrent.futures import FIRST_EXCEPTION, ThreadPoolExecutor, wait
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from puma_env.episodes.engine import Episode, EpisodeOptions
from puma_env.episodes.feedforward import check_feedforward
from puma_env.episodes.gains import TABLE1_GAINS, untuned_gains
from puma_env.episodes.metrics import EpisodeResult
from puma_env.episodes.observer import parse_observer
from puma_env.episodes.presets import check_preset
from puma_env.episodes.scenarios import SCENARIOS
from puma_env.reproduction.invocations import invocation_clock
from puma_env.reproduction.model_based import model_based_study
from puma_env.reproduction.projection import projected_seconds
from puma_env.reproduction.protocol import (
    FULL,
    QUICK,
    ROBUSTNESS_VARIANTS,
    TUNED_METHODS,
    Protocol,
    Reproduction,
    run_path,
    tuning_jobs,
)
from puma_env.reproduction.report import write_report
from puma_env.reproduction.tuning import read_run, scenario_name, tune
from puma_env.rundir import run_directory
from tuners import Result

if TYPE_CHECKING:
    from puma_env.distributed import Cluster

__all__ = ["FULL", "QUICK", "ROBUSTNESS_VARIANTS", "TUNED_METHODS", "Protocol", "Reproduction", "projected_seconds",
           "reproduce"]

log = logging.getLogger(__name__)


def reproduce(
    out: str | Path,
    *,
    quick: bool = False,
    protocol: Protocol | None = None,
    seeds: int | None = None,
    tune_on: str = "circle",
    resume: bool = False,
    overwrite: bool = False,
    quiet: bool = False,
    nthread: int | None = None,
    methods: tuple[str, ...] = TUNED_METHODS,
    robustness: bool = True,
    videos: bool = True,
    command: str | None = None,
    cluster: Cluster | None = None,
    preset: str = "paper",
    feedforward: str | None = None,
    scenario: dict | None = None,
    observer: str = "dob",
) -> Reproduction:
    """Run the reproduction and write its report into `out` (see the module docstring).

    `out` is a run directory (`puma_env.rundir`): one that holds a reproduction is refused
    unless `resume` (keep its finished runs, continue the interrupted ones) or `overwrite` (move it aside
    to `<out>.<timestamp>` and start over) is given. Progress is logged at INFO (`quiet`: not at all).

    With `cluster` (`puma_env.distributed.connect`), every episode runs on its
    workers and the tuning runs go concurrently, so that the workers stay busy
    even when one run's batches are small; the results equal a local run's. When one run fails, or
    the call is interrupted, the others stop before their next batch of episodes, and all have ended
    before it raises and unlocks `out`; `resume` continues them from their checkpoints.

    `preset` ("paper" or "hardware", `puma_env.episodes.presets`) is the episode every run is tuned
    (in that preset's box, from its k0) and every gain set scored under; the report names it. `feedforward`
    ("inverse_dynamics" or None) likewise. The report's section "Beyond the paper: model-based control"
    compares the PID with and without the feedforward, and with the disturbance observer `observer` ("dob" or
    "dob:WQ") beside the oracle (`puma_env.reproduction.model_based`). `scenario`: episode
    options laid over every episode, tuning and scoring alike (`{"payload": 2.5}`; any `EpisodeOptions` field but
    the path and D, which are the paper's four scenarios, and the preset, controller and feedforward); a robustness
    condition's own options win over it. The report names it.
    """
    check_preset(preset)
    check_feedforward(feedforward)
    spec = parse_observer(observer, preset)
    if spec is None or spec.kind != "dob":
        raise ValueError(f"observer must be 'dob' or 'dob:WQ' (the model-based section's observer), got {observer!r}")
    scenario = dict(scenario or {})
    fixed = sorted(set(scenario) & {"trajectory", "disturbance", "preset", "controller", "feedforward"})
    if fixed:
        raise ValueError(f"scenario cannot set {', '.join(fixed)}: the reproduction's paths and D are the paper's "
                         "(--tune-on picks the tuning one), and preset and feedforward are arguments of their own")
    EpisodeOptions(**scenario)
    protocol = protocol or (QUICK if quick else FULL)
    if seeds is not None:
        if int(seeds) != seeds or seeds < 1:
            raise ValueError(f"seeds must be a positive integer, got {seeds!r}")
        protocol = dataclasses.replace(protocol, seeds=int(seeds))
    if tune_on not in SCENARIOS:
        raise ValueError(f"tune_on must be one of {', '.join(SCENARIOS)}, got {tune_on!r}")
    unknown = [m for m in methods if m not in TUNED_METHODS]
    if unknown:
        raise ValueError(f"unknown methods {unknown}; valid: {', '.join(TUNED_METHODS)}")
    with run_directory(out, resume=resume, overwrite=overwrite) as out_dir, \
            invocation_clock(out_dir, resume=resume) as clock:
        rep = Reproduction(protocol, SCENARIOS[tune_on], preset, feedforward, scenario)
        rep = _run(out_dir, rep, resume, quiet, nthread, methods, robustness, cluster)
        model_based_study(out_dir, rep, resume=resume, quiet=quiet, nthread=nthread, robustness=robustness,
                          cluster=cluster, observer=observer)
        if command is not None:
            rep.command = command
        rep.reproduction_time, rep.invocations, rep.commits = clock.total(), clock.invocations, tuple(clock.commits())
        write_report(rep, out_dir, videos=videos)
    return rep


def _run(out: Path, rep: Reproduction, resume: bool, quiet: bool, nthread: int | None, methods: tuple[str, ...],
         robustness: bool, cluster: Cluster | None) -> Reproduction:
    """Tune (or load) every run and score every gain set: the reproduction before its report."""
    protocol, preset = rep.protocol, rep.preset
    shared = ({} if rep.feedforward is None else {"feedforward": rep.feedforward}) | rep.scenario
    if not quiet:
        rep.projected_tuning_time = projected_seconds(protocol, rep.tune_on, nthread, cluster, preset,
                                                      methods=methods, feedforward=rep.feedforward, out=out,
                                                      scenario=rep.scenario)
        log.info(_projection_line(rep, methods, nthread, cluster))
    start = time.perf_counter()
    jobs = tuning_jobs(protocol, methods)

    def run_or_load(job: tuple[str, int], stop: threading.Event | None = None) -> Result:
        name, seed = job
        run_dir = run_path(out, name, seed)
        result = read_run(run_dir) if resume else None
        if result is not None:
            return result
        if not quiet and cluster is None:
            log.info(f"-- {name}, seed {seed}")
        # Concurrent runs would interleave their progress lines: on a cluster each says when it ends instead.
        result = tune(protocol.method(name), *rep.tune_on, seed=seed, out=run_dir, resume=resume,
                      quiet=quiet or cluster is not None, nthread=nthread, cluster=cluster, preset=preset,
                      stop=stop, **shared, **protocol.budget(name)).result
        if not quiet and cluster is not None:
            log.info(f"-- {name}, seed {seed} done: best ITSE {result.fun:.6g} after {result.nfev} episodes")
        return result

    if cluster is None:
        finished = {job: run_or_load(job) for job in jobs}
    else:
        # Concurrent runs, one thread each: every method draws only from its own generators.
        finished = _tune_concurrently(jobs, run_or_load)
    rep.tuning_time = time.perf_counter() - start
    for name in methods:
        results = [finished[job] for job in jobs if job[0] == name]
        copies = protocol.seeds // len(results)
        rep.runs[name] = results * copies
        rep.gains[name] = [r.x for r in results] * copies
        rep.wall_time[name] = [r.wall_time for r in results] * copies

    rep.gains["untuned"] = [untuned_gains(preset)]
    rep.gains["table1"] = [TABLE1_GAINS.copy()]
    for label, gain_sets in rep.gains.items():
        batch = np.stack(gain_sets)
        rep.scores[label] = {}
        for scenario, (trajectory, disturbance) in SCENARIOS.items():
            episode = Episode(trajectory=trajectory, disturbance=disturbance, preset=preset, **shared)
            r, broken = score_beyond_bound(episode, batch, nthread, cluster)
            rep.scores[label][scenario] = [_pick(r, i) for i in range(len(batch))]
        rep.breaks_bound[label] = [bool(b) for b in broken]
    if robustness:
        for variant, options in ROBUSTNESS_VARIANTS.items():
            opts = {"trajectory": rep.tune_on[0], "disturbance": rep.tune_on[1], "preset": preset, **shared, **options}
            episode = Episode(**opts)
            rep.robustness[variant] = {label: list(score_beyond_bound(episode, np.stack(g), nthread, cluster)[0].itse)
                                       for label, g in rep.gains.items()}
    rep.total_time = time.perf_counter() - start
    rep.concurrent = cluster is not None
    return rep


def _tune_concurrently(jobs: list[tuple[str, int]], run_or_load: Callable[[tuple[str, int], threading.Event], Result]
                       ) -> dict[tuple[str, int], Result]:
    """Every job's result, the jobs run at once, one thread each (`run_or_load(job, stop)`).

    When a run fails, or this thread is interrupted (Ctrl-C), the other runs are stopped before their next
    batch of episodes (their `tune(stop=...)` raises `TuningStopped`) and every thread has ended before
    this raises, so the caller's run directory is never unlocked while a run still writes its checkpoint.
    A run's checkpoint then holds its finished iterations; `resume` continues it. The error raised is the
    first failed run's (in the jobs' order), or the interrupt.
    """
    stop = threading.Event()
    pool = ThreadPoolExecutor(max_workers=len(jobs), thread_name_prefix="tuning-run")
    futures = [pool.submit(run_or_load, job, stop) for job in jobs]
    try:
        wait(futures, return_when=FIRST_EXCEPTION)
        for future in futures:
            if future.done() and future.exception() is not None:
                future.result()
        return {job: future.result() for job, future in zip(jobs, futures, strict=True)}
    finally:
        stop.set()
        running = sum(not future.done() for future in futures)
        if running:
            log.warning(f"stopping the {running} tuning runs still going, each after its current batch of episodes")
        _join(pool)


def _join(pool: ThreadPoolExecutor) -> None:
    """Wait for every thread of `pool` to end, through further interrupts (each thread ends within one batch)."""
    while True:
        try:
            pool.shutdown(wait=True, cancel_futures=True)
            return
        except KeyboardInterrupt:
            log.warning("still waiting for the tuning runs to end their current batch of episodes")


def _projection_line(rep: Reproduction, methods: tuple[str, ...], nthread: int | None, cluster: Cluster | None) -> str:
    """The log line that announces the reproduction and its projected tuning time."""
    where = (f"{nthread or os.cpu_count()} simulation threads here" if cluster is None
             else f"{cluster.threads()} cluster worker threads")
    bound = EpisodeOptions(preset=rep.preset).ms_bound
    caveat = ("" if bound is None else f" (an upper bound: gain sets that break Ms <= {bound:g} are not simulated, "
              "and how many there will be only the runs can tell)")
    return (f"reproduce ({rep.protocol.name}, {rep.preset} preset): {len(methods)} methods x {rep.protocol.seeds} "
            f"seeds on {scenario_name(*rep.tune_on)}; projected tuning time {rep.projected_tuning_time / 60:.1f} min "
            f"on {where}{caveat}")


def score_beyond_bound(episode: Episode, gains: np.ndarray, nthread: int | None = None,
                       cluster: Cluster | None = None) -> tuple[EpisodeResult, np.ndarray]:
    """Scores of gain sets (n, 18) on `episode`, and which of them (n,) break its Ms bound.

    The episode does not simulate a gain set that breaks its bound (every score inf). A report still
    wants to know how such a set tracks (the paper's Table I gains under the hardware preset), so those
    rows are scored by the same episode without the bound (`ms_bound=None`); the mask says which they are.
    """
    result = episode.run(gains, nthread=nthread, cluster=cluster)
    broken = result.violated.copy()
    if broken.any():
        with Episode(episode.options, ms_bound=None) as unbounded:
            free = unbounded.run(gains[broken], nthread=nthread, cluster=cluster)
        result = _with_rows(result, broken, free)
    return result, broken


def _with_rows(result: EpisodeResult, rows: np.ndarray, other: EpisodeResult) -> EpisodeResult:
    """`result` with its rows `rows` (a mask) replaced by the rows of `other`, in order."""
    def merged(name: str) -> np.ndarray:
        values = getattr(result, name).copy()
        values[rows] = getattr(other, name)
        return values

    return dataclasses.replace(result, **{f.name: merged(f.name) for f in dataclasses.fields(result)
                                          if isinstance(getattr(result, f.name), np.ndarray)})


def _pick(result: EpisodeResult, i: int) -> EpisodeResult:
    """Row i of a batched result as a one-episode result (its per-episode arrays sliced, the rest kept)."""
    return dataclasses.replace(result, **{f.name: getattr(result, f.name)[i: i + 1]
                                          for f in dataclasses.fields(result)
                                          if isinstance(getattr(result, f.name), np.ndarray)})
