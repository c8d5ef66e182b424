"""Episodes on a Dask cluster: the cost of a task, 60 butterfly episodes here and on 2 workers, and a projection.

On a `local:2` cluster (2 worker processes, 1 thread each, on 127.0.0.1):

1. the round trip of a one-chunk batch of one 10-step episode (the latency a
   tuner's iteration pays), and the cost of a task in a flood of such chunks
   (wall time per task: what the client, the scheduler and a worker spend
   on a chunk beside its episodes);
2. 60 butterfly episodes, here on all cores against the 2-worker cluster
   (target: cluster / local <= 1.25), after a warm-up batch has built the
   episode on every worker;
3. a projection of the paper's full protocol (every run of
   docs/results/budgets.csv, concurrently, as `reproduce` runs them on a
   cluster) at 8, 32 and 128 workers, from the measured costs;
4. a shared cluster: batches of 4 short episodes, 1.5 s apart (so that each
   asks the scheduler again for its workers), from a client that connects
   while both workers are free, and from one that connects while another
   client keeps one worker busy (its version check then waits behind that
   work; the batches must not: target busy / free <= 2, the busy batches
   having one worker instead of two).

Run: python benchmarks/bench_distributed.py
"""

from __future__ import annotations

import csv
import math
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from timing import best_of

from puma_env.distributed import connect
from puma_env.distributed.cluster import THREADS_REFRESH
from puma_env.distributed.tasks import run_chunk
from puma_env.episodes.engine import Episode
from puma_env.episodes.gains import gain_bounds
from puma_env.reproduction.reproduce import FULL, TUNED_METHODS

BUDGETS = Path(__file__).resolve().parent.parent / "docs" / "results" / "budgets.csv"
"""The full protocol as it ran: median episodes and iterations of each method's runs."""
FLOOD = 200
"""Tiny chunks submitted at once to measure the cost of a task."""
NETWORK_ROUND_TRIP = 0.5e-3
"""Assumed extra round trip per batch on a real network (s): a data-centre LAN; loopback is measured."""
WORKERS = (8, 32, 128)
REPEATS = 4
"""Timed repeats of the 60-episode batch, here and on the cluster alternately."""
SHARED_BATCHES = 6
"""Timed batches of 4 short episodes per client on the shared cluster (section 4)."""
SHARED_ROUNDS = 3
"""Rounds of free then busy clients (section 4), so that a change in the machine's other load falls on both."""
SHARED_SPACING = THREADS_REFRESH + 0.5
"""Seconds between those batches: longer than the client's refresh, so every batch looks at the workers anew."""


def _gains(n: int, seed: int = 0) -> np.ndarray:
    lower, upper = gain_bounds()
    return np.random.default_rng(seed).uniform(lower, upper, (n, 18))


def task_costs(cluster) -> tuple[float, float, float]:
    """(one-chunk batch round trip, wall time per task in a flood, the tiny episode's own cost), s."""
    tiny = Episode(trajectory="circle", duration=0.01)
    one = _gains(1)
    tiny.run(one, cluster=cluster)
    round_trip = best_of(lambda: tiny.run(one, cluster=cluster), 20)
    episode_cost = best_of(lambda: tiny.run(one, nthread=1), 20)

    from dask.base import tokenize

    key = tokenize(tiny.options)

    def flood() -> None:
        futures = cluster.client.map(run_chunk, [key] * FLOOD, [tiny.options] * FLOOD, [one] * FLOOD,
                                      [cluster.fingerprint] * FLOOD, pure=False)
        cluster.client.gather(futures)

    per_task = best_of(flood, 3) / FLOOD
    return round_trip, per_task, episode_cost


def shared_cluster_batches() -> tuple[tuple[float, float], tuple[float, float]]:
    """((connect, median batch) with both workers free, the same with one busy with another client's task), s:
    the round with the lower median of each, free and busy alternately (the first connect includes the
    workers' first import of the project)."""
    from distributed import Client, LocalCluster

    episode = Episode(trajectory="circle", duration=0.5)
    gains = _gains(4, seed=3)

    def timed(address: str) -> tuple[float, float]:
        start = time.perf_counter()
        with connect(address) as cluster:
            connected = time.perf_counter() - start
            episode.run(gains, cluster=cluster)   # builds the episode on the workers
            batches = []
            for _ in range(SHARED_BATCHES):
                time.sleep(SHARED_SPACING)
                start = time.perf_counter()
                episode.run(gains, cluster=cluster)
                batches.append(time.perf_counter() - start)
        return connected, statistics.median(batches)

    def hold(path: str) -> None:
        while not os.path.exists(path):
            time.sleep(0.05)

    free = busy = (float("inf"), float("inf"))
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0", worker_dashboard_address=None) as local, \
            Client(local, set_as_default=False) as other, tempfile.TemporaryDirectory() as scratch:
        other.wait_for_workers(2)
        busy_worker = sorted(other.nthreads())[1]
        for repeat in range(SHARED_ROUNDS):
            free = min(free, timed(local.scheduler_address), key=lambda t: t[1])
            released = os.path.join(scratch, f"released-{repeat}")
            held = other.submit(hold, released, workers=[busy_worker], allow_other_workers=False, pure=False)
            try:
                while not other.processing(workers=[busy_worker]).get(busy_worker):
                    time.sleep(0.01)
                busy = min(busy, timed(local.scheduler_address), key=lambda t: t[1])
            finally:
                Path(released).touch()
                held.result()
    return free, busy


def protocol_runs() -> list[tuple[str, float, float]]:
    """(method, episodes, iterations) of every tuning run of the committed full protocol's report.

    Methods the report predates (it lists the budgets it ran) are left out of the projection.
    """
    with open(BUDGETS) as fh:
        rows = {row["method"]: row for row in csv.DictReader(fh)}
    runs = []
    for name in (m for m in TUNED_METHODS if m in rows):
        seeds = 1 if FULL.method(name).deterministic else FULL.seeds
        runs += [(name, float(rows[name]["episodes_median"]), float(rows[name]["iterations_median"]))] * seeds
    return runs


def projection(workers: int, episode: float, task: float, latency: float, central: float,
               min_chunk: int = 1) -> tuple[float, float]:
    """Lower and upper bound of the protocol's wall time (s) on `workers` single-core workers.

    Each run's iterations are sequential; an iteration of b episodes goes out as
    min(b / min_chunk, workers) chunks (`Cluster.run` uses min_chunk = 1) and
    costs latency + task + ceil(b / chunks) episodes.
    Lower bound: the largest of the work spread evenly over the workers, the
    longest run's chain of iterations, and the tasks passing one by one through
    the client and scheduler (`central` s each). Upper bound: work / workers plus
    the longest chain (Graham's bound for greedy scheduling) plus the central time.
    """
    work = chain = tasks = 0.0
    for _, episodes, iterations in protocol_runs():
        batch = episodes / iterations
        chunks = min(math.ceil(batch / min_chunk), workers)
        work += iterations * (chunks * task + batch * episode)
        chain = max(chain, iterations * (latency + task + math.ceil(batch / chunks) * episode))
        tasks += iterations * chunks
    return max(work / workers, chain, tasks * central), work / workers + chain + tasks * central


def main() -> None:
    print(f"machine: {os.cpu_count()} cores; shared with other work, so every figure is the best of a few repeats")
    butterfly = Episode(trajectory="butterfly")
    sixty = _gains(60, seed=1)
    circle = Episode(trajectory="circle")
    twelve = _gains(12, seed=2)
    circle.run(twelve, nthread=1)
    episode = best_of(lambda: circle.run(twelve, nthread=1), 3) / len(twelve)
    with connect("local:2") as cluster:
        cluster.client.wait_for_workers(2)
        round_trip, per_task, tiny = task_costs(cluster)
        same = np.array_equal(butterfly.run(sixty, cluster=cluster).itse, butterfly.run(sixty).itse)
        # Alternated, so that a change in the machine's other load falls on both alike.
        local = remote = float("inf")
        for _ in range(REPEATS):
            local = min(local, best_of(lambda: butterfly.run(sixty), 1))
            remote = min(remote, best_of(lambda: butterfly.run(sixty, cluster=cluster), 1))

    print("\n1. cost of a task on a local:2 cluster (loopback)")
    print(f"   one-chunk batch round trip (one 10-step episode of {tiny * 1e3:.2f} ms): {round_trip * 1e3:.2f} ms")
    print(f"   wall time per task, {FLOOD} one-episode chunks at once: {per_task * 1e3:.2f} ms "
          f"({(per_task - tiny / 2) * 1e3:.2f} ms beside the episode's own {tiny * 1e3:.2f} ms over 2 workers)")
    print("\n2. 60 butterfly episodes")
    print(f"   here, all {os.cpu_count()} cores in threads: {local:.3f} s")
    print(f"   local:2 cluster, 2 chunks of 30:  {remote:.3f} s   cluster / local = {remote / local:.2f} "
          f"(target <= 1.25); results bit-identical: {same}")

    runs = protocol_runs()
    episodes = sum(e for _, e, _ in runs)
    task = max(round_trip - tiny, 0.0)
    latency = NETWORK_ROUND_TRIP
    central = per_task
    print(f"\n3. the full protocol: {len(runs)} runs, {episodes:,.0f} circle episodes ({BUDGETS.name}), all runs "
          "concurrent")
    print(f"   assumptions: one core per worker, a circle episode costs {episode * 1e3:.1f} ms of one core "
          f"(measured here), a task {task * 1e3:.2f} ms beside its episodes (the measured round trip), "
          f"{latency * 1e3:.1f} ms network round trip per batch, {central * 1e3:.2f} ms of client and scheduler "
          "time per task, one task at a time (measured flood)")
    print(f"   one core, no cluster: {episodes * episode / 60:.0f} min")
    # The alternative split: chunks of at least m episodes, m such that a task's overhead is <= 10% of its work.
    m = max(1, math.ceil(task / (0.1 * episode)))
    print(f"   {'':8s} {'chunk per worker thread (as run)':>34s} {f'chunks of >= {m} episodes':>34s}")
    print(f"   {'workers':>8s} {'lower bound':>16s} {'upper bound':>16s} {'lower bound':>16s} {'upper bound':>16s}")
    for workers in WORKERS:
        bounds = [*projection(workers, episode, task, latency, central),
                  *projection(workers, episode, task, latency, central, min_chunk=m)]
        print(f"   {workers:8d} " + " ".join(f"{b / 60:12.1f} min" for b in bounds))

    (free_connect, free), (busy_connect, busy) = shared_cluster_batches()
    print(f"\n4. a shared local:2 cluster, batches of 4 half-second circle episodes {SHARED_SPACING:g} s apart "
          f"(median of {SHARED_BATCHES}, best of {SHARED_ROUNDS} rounds)")
    print(f"   both workers free:                        connect {free_connect:.2f} s, batch {free * 1e3:.0f} ms")
    print(f"   one worker busy with another client's task: connect {busy_connect:.2f} s, batch {busy * 1e3:.0f} ms")
    print(f"   busy / free = {busy / free:.2f} (target <= 2: the busy batches run on one worker, "
          "and never wait for its version check)")


if __name__ == "__main__":
    main()
