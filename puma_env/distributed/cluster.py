"""Batches of episodes on a Dask cluster: connect, split into chunks, gather in order.

The tuner loops stay in the client process; only their batches of episodes go
to the cluster. `Cluster.run(options, gains)` splits a batch into one chunk
per worker thread, sends each chunk with the episode's options (never a
model) to be run by `puma_env.distributed.tasks.run_chunk`, and puts the
results back in the batch's order. An episode's result depends on its own
gains alone, so the cluster's result equals a local run's bit for bit at any
number of workers.

Faults are Dask's to handle where it can: a task whose worker dies is run
again elsewhere, with the same result. Where it cannot, the run ends with a
`ClusterError` (a RuntimeError) in one line: the scheduler went away
(`SchedulerLost`), a chunk killed worker after worker (`distributed.KilledWorker`),
no worker runs the client's software (`WorkerRefused`), or a wait on the
cluster outlasted its timeout (`wait_timeout` for the version check and the
first worker, `batch_timeout` for a batch). Checkpoints are the client's, so
an ended run resumes, here or on another cluster.

The version check (`puma_env.distributed.versions`) is this client's own:
every worker it sends work to is first checked against its fingerprint, a
worker that differs is left out (and a warning logged) but left running for
the clients it does match, and every task checks again on its worker. A
client registers nothing on the scheduler, so a refused client leaves
nothing behind.

Dask is imported only when a cluster is asked for: without one nothing here
opens a socket, and the project runs without the `cluster` extra.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import time
from collections.abc import Iterator
from concurrent.futures import CancelledError
from contextlib import contextmanager
from typing import TYPE_CHECKING

import numpy as np

from puma_env.distributed.errors import ClusterError, SchedulerLost, WorkerRefused
from puma_env.episodes.metrics import EpisodeResult

if TYPE_CHECKING:
    from distributed import Client, LocalCluster, Security

    from puma_env.episodes.engine import EpisodeOptions

LOCAL_PREFIX = "local:"
"""`local:N` asks for N single-threaded worker processes on this machine, on 127.0.0.1 only."""
INSTALL_HINT = "pip install 'puma560-mujoco[cluster]'"
THREADS_REFRESH = 1.0
"""Seconds between asking the scheduler which workers there are (workers come and go)."""
WAIT_TIMEOUT = 60.0
"""Seconds to wait for workers to answer the version check, and for a first matching worker to join."""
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

    `wait_timeout`: seconds to wait for workers to answer the version check and, in a batch, for a
    first matching worker to join; `batch_timeout`: seconds a batch may take. Each ends the wait with
    a one-line `ClusterError`.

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
        self._checked_at = float("-inf")
        try:
            self._check_workers(force=True)
            if self._refused and not self._accepted:
                raise WorkerRefused(next(iter(self._refused.values())))
        except BaseException:
            self.close()
            raise

    def workers(self) -> dict[str, int]:
        """The workers this client uses (address -> threads): those that run its software, at most 1 s old."""
        self._check_workers()
        return dict(self._accepted)

    def threads(self) -> int:
        """Worker threads this client can use (at least 1: a batch waits for the first worker to join)."""
        return max(1, sum(self.workers().values()))

    def _check_workers(self, force: bool = False) -> None:
        """Check every worker not checked yet against this client's fingerprint, on the worker itself."""
        from distributed import wait

        from puma_env.distributed import versions

        if not force and time.monotonic() - self._checked_at <= THREADS_REFRESH:
            return
        present = self.client.nthreads()
        self._accepted = {a: present[a] for a in self._accepted if a in present}
        self._refused = {a: why for a, why in self._refused.items() if a in present}
        new = [a for a in present if a not in self._accepted and a not in self._refused]
        mismatch = versions.mismatch

        def check(expected: dict[str, str]) -> str | None:
            # Local, so Dask pickles it by value (cloudpickle), and `mismatch` with it: a worker without the
            # project can run it.
            return mismatch(expected)

        futures = [self.client.submit(check, self.fingerprint, workers=[a], allow_other_workers=False, pure=False)
                   for a in new]
        try:
            with self.client.as_current():  # distributed.wait asks for the current client
                wait(futures, timeout=self.wait_timeout)
        except TimeoutError:
            pass  # the workers that did not answer are asked again next time
        for address, future in zip(new, futures, strict=True):
            if future.status == "finished":
                problem = future.result()
            elif future.status == "error":
                problem = f"the version check failed: {str(future.exception()).splitlines()[0]}"
            else:
                future.cancel()
                logger.warning("worker %s did not answer the version check within %g s", address, self.wait_timeout)
                continue
            if problem is None:
                self._accepted[address] = present[address]
            else:
                self._refused[address] = f"worker {address} refused: {problem}"
                logger.warning(self._refused[address])
        self._checked_at = time.monotonic()

    def _wait_for_workers(self) -> list[str]:
        """The workers to send a batch to, waiting up to `wait_timeout` for a first one."""
        deadline = time.monotonic() + self.wait_timeout
        self._check_workers()
        while not self._accepted:
            if time.monotonic() > deadline:
                if self._refused:
                    raise WorkerRefused(f"no worker of the cluster at {self.address} runs this client's software "
                                        f"after {self.wait_timeout:g} s: {'; '.join(self._refused.values())}")
                raise ClusterError(f"no worker joined the cluster at {self.address} within {self.wait_timeout:g} s")
            time.sleep(0.1)
            self._check_workers(force=True)
        return list(self._accepted)

    def run(self, options: EpisodeOptions, gains: np.ndarray) -> EpisodeResult:
        """Scores of the gain sets (18,) or (n, 18) on the episode `options`, equal to `Episode.run`'s."""
        from dask.base import tokenize
        from distributed import KilledWorker, wait
        from distributed.comm import CommClosedError

        from puma_env.distributed.tasks import run_chunk

        gains = np.atleast_2d(np.asarray(gains, dtype=float))
        try:
            if self.client.status in ("closing", "closed"):
                raise CommClosedError(f"the client is {self.client.status}")
            workers = self._wait_for_workers()
            threads = sum(self._accepted.get(a, 0) for a in workers)
            chunks = np.array_split(gains, max(1, min(len(gains), threads)))
            n = len(chunks)
            futures = self.client.map(run_chunk, [tokenize(options)] * n, [options] * n, chunks,
                                      [self.fingerprint] * n, pure=False, workers=workers, allow_other_workers=False)
            try:
                with self.client.as_current():
                    wait(futures, timeout=self.batch_timeout)
            except TimeoutError:
                self.client.cancel(futures)
                raise ClusterError(f"a batch of {len(gains)} episodes did not finish on the cluster at {self.address} "
                                   f"within {self.batch_timeout:g} s (batch_timeout); a checkpointed run resumes "
                                   f"from its last finished iteration") from None
            results = self.client.gather(futures)
        except (CancelledError, CommClosedError) as err:
            raise SchedulerLost(f"lost the Dask scheduler at {self.address} ({type(err).__name__}); "
                                "a checkpointed run resumes from its last finished iteration") from None
        except KilledWorker as err:
            raise ClusterError(f"a chunk of episodes ended every worker that ran it: {err}") from None
        return concatenate(results)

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
