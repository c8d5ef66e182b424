"""Batches of episodes on a Dask cluster: connect, split into chunks, gather in order.

The tuner loops stay in the client process; only their batches of episodes go
to the cluster. `Cluster.run(options, gains)` splits a batch into one chunk
per worker thread, sends each chunk with the episode's options (never a
model) to be run by `puma_env.distributed.tasks.run_chunk`, and puts the
results back in the batch's order. An episode's result depends on its own
gains alone, so the cluster's result equals a local run's bit for bit at any
number of workers.

Faults are Dask's to handle where it can: a task whose worker dies is run
again on another of the batch's workers, with the same result. When every
worker of a batch has left, the chunks not yet done go to the workers that
joined since, once checked. Where neither helps, the run ends with a
`ClusterError` (a RuntimeError) in one line: the scheduler went away
(`SchedulerLost`), a chunk killed worker after worker (`distributed.KilledWorker`),
no worker runs the client's software (`WorkerRefused`), or a wait on the
cluster outlasted its timeout (`wait_timeout` for a first worker, at the
start of a batch or after all of its workers left; `batch_timeout` for a
batch). Checkpoints are the client's, so an ended run resumes, here or on
another cluster.

The version check (`puma_env.distributed.versions`) is this client's own:
every worker it sends work to is first checked against its fingerprint, a
worker that differs is left out (and a warning logged) but left running for
the clients it does match, and every task checks again on its worker. The
check is a task, so a worker busy with another client's work answers only
once it is free: the client sends it one check, goes on with the workers it
has, and looks at the answer, without waiting, at every batch. It waits for
checks only while it has no worker at all. A client registers nothing on the
scheduler, so a refused client leaves nothing behind.

Dask is imported only when a cluster is asked for: without one nothing here
opens a socket, and the project runs without the `cluster` extra.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import threading
import time
from collections.abc import Iterator
from concurrent.futures import CancelledError
from contextlib import contextmanager
from typing import TYPE_CHECKING

import numpy as np

from puma_env.distributed.errors import ClusterError, SchedulerLost, WorkerRefused
from puma_env.episodes.metrics import EpisodeResult

if TYPE_CHECKING:
    from distributed import Client, Future, LocalCluster, Security

    from puma_env.episodes.engine import EpisodeOptions

LOCAL_PREFIX = "local:"
"""`local:N` asks for N single-threaded worker processes on this machine, on 127.0.0.1 only."""
INSTALL_HINT = "pip install 'puma560-mujoco[cluster]'"
THREADS_REFRESH = 1.0
"""Seconds between asking the scheduler which workers there are (workers come and go)."""
POLL_INTERVAL = 0.1
"""Seconds between looks at the cluster while waiting for version checks or for a first worker."""
WAIT_TIMEOUT = 60.0
"""Seconds to wait at connect for the workers to answer the version check, and in a batch for a first matching
worker to join (again, if every worker of the batch leaves)."""
BATCH_TIMEOUT = 3600.0
"""Seconds a batch may take on the cluster before the run ends (it resumes from its checkpoint)."""

logger = logging.getLogger("puma_env.distributed")


def scheduler_address(argument: str | None) -> str | None:
    """The scheduler to use: the argument, else Dask's `scheduler-address` setting, else None (run here).

    Dask's setting comes from its configuration files or the environment variable
    DASK_SCHEDULER_ADDRESS, as for every Dask program.
    """
    if argument:
        return argument
    try:
        import dask.config
    except ImportError:
        if os.environ.get("DASK_SCHEDULER_ADDRESS"):
            raise ClusterError(f"DASK_SCHEDULER_ADDRESS is set but Dask is not installed: {INSTALL_HINT}") from None
        return None
    return dask.config.get("scheduler-address", None) or None


def _local_workers(address: str) -> int:
    count = address[len(LOCAL_PREFIX):]
    if not count.isdigit() or int(count) < 1:
        raise ValueError(f"--scheduler {address!r}: local:N needs a positive number of workers N, e.g. local:2")
    return int(count)


def connect(address: str, *, security: Security | None = None, timeout: float | None = None,
            wait_timeout: float = WAIT_TIMEOUT, batch_timeout: float = BATCH_TIMEOUT) -> Cluster:
    """A `Cluster` on the scheduler at `address` (tcp://host:port, tls://host:port, or local:N).

    `local:N` starts a `distributed.LocalCluster` of N worker processes with one
    thread each, scheduler and workers on 127.0.0.1; it closes with the `Cluster`.
    `security` (a `distributed.Security`) is for TLS, `timeout` the seconds to
    wait for the scheduler; by default Dask's configuration decides both
    (`distributed.comm.tls.*`, `distributed.comm.timeouts.connect`; see docs/cluster.md).
    `wait_timeout` and `batch_timeout` bound the other waits (see `Cluster`).
    """
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ClusterError(f"running on a Dask cluster needs Dask distributed: {INSTALL_HINT}") from None
    local = None
    if address.startswith(LOCAL_PREFIX):
        local = LocalCluster(n_workers=_local_workers(address), threads_per_worker=1, processes=True,
                             host="127.0.0.1", dashboard_address="127.0.0.1:0", worker_dashboard_address=None)
    try:
        wait = {} if timeout is None else {"timeout": timeout}
        client = Client(local or address, security=security, set_as_default=False, **wait)
    except (OSError, TimeoutError) as err:
        if local is not None:
            local.close()
        raise ClusterError(f"cannot reach the Dask scheduler at {address}: {err}") from None
    return Cluster(client, local, wait_timeout=wait_timeout, batch_timeout=batch_timeout)


class Cluster:
    """A connection to a Dask cluster that runs batches of episodes (see the module docstring).

    >>> with connect("local:2") as cluster:
    ...     result = Episode(trajectory="butterfly").run(gains, cluster=cluster)

    `wait_timeout`: seconds to wait at connect for the workers to answer the version check (once one
    worker is accepted, the others get `THREADS_REFRESH` s more, then take part when they answer), and
    in a batch for a first matching worker to join, at its start or after all of its workers left;
    `batch_timeout`: seconds a batch may take. Each ends the wait with a one-line `ClusterError`.

    Raises:
        WorkerRefused: the cluster has workers, and none runs this client's software.
    """

    def __init__(self, client: Client, local: LocalCluster | None = None, *, wait_timeout: float = WAIT_TIMEOUT,
                 batch_timeout: float = BATCH_TIMEOUT):
        import cloudpickle

        from puma_env.distributed import versions

        self.client = client
        self.address: str = client.scheduler.address
        """The scheduler's address (tcp://127.0.0.1:port for local:N)."""
        self._local = local
        self.wait_timeout = float(wait_timeout)
        self.batch_timeout = float(batch_timeout)
        # By value: a worker that lacks the project can still unpickle the check and say so.
        cloudpickle.register_pickle_by_value(versions)
        self.fingerprint = versions.software_fingerprint()
        """This client's software (`versions.software_fingerprint`), which every worker it uses must share."""
        self._accepted: dict[str, int] = {}
        """Workers checked and found to run this client's software: address -> threads."""
        self._refused: dict[str, str] = {}
        """Workers checked and found not to: address -> why, in one line."""
        self._pending: dict[str, PendingCheck] = {}
        """Workers whose version check has not come back: address -> the check. Never sent twice."""
        self._identities: dict[str, str] = {}
        """The scheduler's id of the worker each verdict or pending check above is of: address -> id. A worker
        restarted at the same address (a fixed --worker-port) is another worker, checked again."""
        self._checked_at = float("-inf")
        self._lock = threading.Lock()
        """Guards the three dicts and `_checked_at` above: concurrent tuning runs (`reproduce`) share one Cluster."""
        try:
            self._await_first_checks()
            if self._refused and not self._accepted:
                raise WorkerRefused(next(iter(self._refused.values())))
        except BaseException:
            self.close()
            raise

    def workers(self) -> dict[str, int]:
        """The workers this client uses (address -> threads): those that run its software, at most 1 s old."""
        return self._check_workers()

    def threads(self) -> int:
        """Worker threads this client can use (at least 1: a batch waits for the first worker to join)."""
        return max(1, sum(self.workers().values()))

    def _check_workers(self, force: bool = False) -> dict[str, int]:
        """The accepted workers, after asking the scheduler which workers there are (at most every
        `THREADS_REFRESH` s, or now with `force`), sending the version check to each new one, and taking in
        the checks that have come back. Never waits for a check (see `PendingCheck`)."""
        with self._lock:
            if force or time.monotonic() - self._checked_at > THREADS_REFRESH:
                present = self._present()

                def same(address: str) -> bool:
                    return address in present and present[address][0] == self._identities.get(address)

                self._accepted = {a: present[a][1] for a in self._accepted if same(a)}
                self._refused = {a: why for a, why in self._refused.items() if same(a)}
                for address in [a for a in self._pending if not same(a)]:
                    self._pending.pop(address).future.cancel()
                for address, (identity, threads) in present.items():
                    if address not in self._accepted and address not in self._refused and address not in self._pending:
                        self._identities[address] = identity
                        self._pending[address] = PendingCheck(self._submit_check(address), threads,
                                                              time.monotonic() + self.wait_timeout)
                self._identities = {a: i for a, i in self._identities.items() if a in present}
                self._checked_at = time.monotonic()
            self._take_answers()
            return dict(self._accepted)

    def _present(self) -> dict[str, tuple[str, int]]:
        """The scheduler's workers now: address -> (the worker process's own id, its threads). The id is the
        worker's `server_id`, new in every worker process (its "name", by default its address, is not)."""
        return self.client.run_on_scheduler(
            lambda dask_scheduler: {address: (str(ws.server_id), int(ws.nthreads))
                                    for address, ws in dask_scheduler.workers.items()})

    def _submit_check(self, address: str) -> Future:
        """Send the version check to the worker at `address` (only there), to be looked at later."""
        from puma_env.distributed import versions

        mismatch = versions.mismatch

        def check(expected: dict[str, str]) -> str | None:
            # Local, so Dask pickles it by value (cloudpickle), and `mismatch` with it: a worker without the
            # project can run it.
            return mismatch(expected)

        return self.client.submit(check, self.fingerprint, workers=[address], allow_other_workers=False, pure=False)

    def _take_answers(self) -> None:
        """Accept or refuse the workers whose version check has come back; leave the others pending."""
        for address, pending in list(self._pending.items()):
            future = pending.future
            if future.status == "cancelled":  # the scheduler lost it: asked again at the next look
                del self._pending[address]
                continue
            if not future.done():
                if time.monotonic() > pending.warn_at:
                    logger.warning("worker %s has not answered the version check within %g s (busy with other "
                                   "work?); it takes part once it does", address, self.wait_timeout)
                    pending.warn_at = float("inf")
                continue
            del self._pending[address]
            if future.status == "error":
                problem = f"the version check failed: {str(future.exception()).splitlines()[0]}"
            else:
                problem = future.result()
            if problem is None:
                self._accepted[address] = pending.threads
            else:
                self._refused[address] = f"worker {address} refused: {problem}"
                logger.warning(self._refused[address])

    def _await_first_checks(self) -> None:
        """At connect: wait for the workers' version checks until every one has answered, or one worker
        is accepted and the others have had `THREADS_REFRESH` s more, or `wait_timeout` is over."""
        deadline = time.monotonic() + self.wait_timeout
        accepted_at = None
        self._check_workers(force=True)
        while True:
            with self._lock:
                self._take_answers()
                pending, accepted = bool(self._pending), bool(self._accepted)
            now = time.monotonic()
            if accepted and accepted_at is None:
                accepted_at = now
            if not pending or now > deadline or (accepted_at is not None and now - accepted_at > THREADS_REFRESH):
                return
            time.sleep(POLL_INTERVAL)

    def _wait_for_workers(self) -> dict[str, int]:
        """The workers to send a batch to (address -> threads), waiting up to `wait_timeout` for a first one."""
        deadline = time.monotonic() + self.wait_timeout
        accepted = self._check_workers()
        while not accepted:
            if time.monotonic() > deadline:
                raise self._no_worker(f"no worker joined the cluster at {self.address} within {self.wait_timeout:g} s")
            time.sleep(POLL_INTERVAL)
            accepted = self._check_workers(force=True)
        return accepted

    def _no_worker(self, what: str) -> ClusterError:
        """The error for a batch that found no worker to run on: `what` happened, or the refusals if any."""
        with self._lock:
            refused, pending = list(self._refused.values()), list(self._pending)
        if refused:
            return WorkerRefused(f"no worker of the cluster at {self.address} runs this client's software "
                                 f"after {self.wait_timeout:g} s: {'; '.join(refused)}")
        if pending:
            return ClusterError(f"{what}, and the workers there ({', '.join(pending)}) have not answered the "
                                "version check (busy with other work?)")
        return ClusterError(what)

    def run(self, options: EpisodeOptions, gains: np.ndarray) -> EpisodeResult:
        """Scores of the gain sets (18,) or (n, 18) on the episode `options`, equal to `Episode.run`'s."""
        from distributed import KilledWorker
        from distributed.comm import CommClosedError

        gains = np.atleast_2d(np.asarray(gains, dtype=float))
        try:
            if self.client.status in ("closing", "closed"):
                raise CommClosedError(f"the client is {self.client.status}")
            workers = self._wait_for_workers()
            chunks = np.array_split(gains, max(1, min(len(gains), sum(workers.values()))))
            results = self._run_chunks(options, chunks, workers)
        except (CancelledError, CommClosedError) as err:
            raise SchedulerLost(f"lost the Dask scheduler at {self.address} ({type(err).__name__}); "
                                "a checkpointed run resumes from its last finished iteration") from None
        except KilledWorker as err:
            raise ClusterError(f"a chunk of episodes ended every worker that ran it: {err}") from None
        return concatenate(results)

    def _run_chunks(self, options: EpisodeOptions, chunks: list[np.ndarray],
                    workers: dict[str, int]) -> list[EpisodeResult]:
        """The chunks' results in order, each chunk run on one of `workers`.

        Dask runs a chunk again when its worker dies, on the batch's other workers. When all of them have
        left, the chunks not yet done go to the workers accepted since, or, if none is within `wait_timeout`,
        the batch ends with a `ClusterError`. Results are taken in as they come, so a worker that leaves
        after its chunk is done costs nothing.
        """
        from dask.base import tokenize
        from distributed import wait

        from puma_env.distributed.tasks import run_chunk

        key = tokenize(options)
        episodes = sum(len(c) for c in chunks)

        def submit(indices: list[int], on: dict[str, int]) -> dict[int, Future]:
            k = len(indices)
            futures = self.client.map(run_chunk, [key] * k, [options] * k, [chunks[i] for i in indices],
                                      [self.fingerprint] * k, pure=False, workers=list(on), allow_other_workers=False)
            return dict(zip(indices, futures, strict=True))

        running = submit(list(range(len(chunks))), workers)
        results: dict[int, EpisodeResult] = {}
        deadline = time.monotonic() + self.batch_timeout
        left_at = None
        while True:
            try:
                with self.client.as_current():  # distributed.wait asks for the current client
                    wait(list(running.values()), timeout=max(0.0, min(THREADS_REFRESH, deadline - time.monotonic())))
            except TimeoutError:
                pass
            done = [i for i, future in running.items() if future.done()]
            results.update(zip(done, self.client.gather([running.pop(i) for i in done]), strict=True))
            if not running:
                return [results[i] for i in range(len(chunks))]
            if time.monotonic() > deadline:
                self.client.cancel(list(running.values()))
                raise ClusterError(f"a batch of {episodes} episodes did not finish on the cluster at {self.address} "
                                   f"within {self.batch_timeout:g} s (batch_timeout); a checkpointed run resumes "
                                   f"from its last finished iteration")
            accepted = self._check_workers()
            if any(a in accepted for a in workers):
                continue
            if accepted:
                logger.warning("every worker running a batch left the cluster at %s (%s); its %d chunks not done "
                               "go to the workers that joined since (%s)", self.address, ", ".join(workers),
                               len(running), ", ".join(accepted))
                self.client.cancel(list(running.values()))
                workers, left_at = accepted, None
                running = submit(list(running), workers)
                continue
            left_at = time.monotonic() if left_at is None else left_at
            if time.monotonic() - left_at > self.wait_timeout:
                self.client.cancel(list(running.values()))
                raise self._no_worker(f"every worker running a batch of {episodes} episodes left the cluster at "
                                      f"{self.address} ({', '.join(workers)}) and no worker joined within "
                                      f"{self.wait_timeout:g} s")

    def close(self) -> None:
        """Disconnect, and stop the local cluster if this object started it."""
        self.client.close()
        if self._local is not None:
            self._local.close()
            self._local = None

    def __enter__(self) -> Cluster:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclasses.dataclass
class PendingCheck:
    """A version check sent to a worker and not yet come back.

    A worker busy with other clients' tasks answers only once it is free: the
    client goes on with the workers it has accepted and looks at the check,
    without waiting, at every batch.
    """

    future: Future
    threads: int
    """The worker's threads, as the scheduler gave them when the check was sent."""
    warn_at: float
    """When (time.monotonic()) to warn that the worker has not answered; inf once warned."""


def concatenate(results: list[EpisodeResult]) -> EpisodeResult:
    """One batch's result from its chunks' results, in order."""
    return EpisodeResult(**{
        f.name: (np.concatenate([getattr(r, f.name) for r in results])
                 if isinstance(getattr(results[0], f.name), np.ndarray) else getattr(results[0], f.name))
        for f in dataclasses.fields(EpisodeResult)})


@contextmanager
def cluster_for(argument: str | None) -> Iterator[Cluster | None]:
    """The command line's cluster: `--scheduler`, else Dask's setting, else None (run in this process)."""
    address = scheduler_address(argument)
    if address is None:
        yield None
        return
    with connect(address) as cluster:
        logger.info("episodes run on the Dask cluster at %s (%d worker threads)", cluster.address,
                    cluster.threads())
        yield cluster
