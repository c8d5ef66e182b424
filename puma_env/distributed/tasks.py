"""What a worker runs: one chunk of a batch of episodes, on an `Episode` it builds once and keeps.

The client sends each task the episode's options (a small picklable
`EpisodeOptions`), a key that names them, a chunk of gain sets and its own
software fingerprint; never a compiled model. The task first checks the
fingerprint against this worker's (computed once per process, when the
worker first runs a task, so it describes the code the worker loaded) and
refuses to compute on a mismatch. A worker thread builds the `Episode` the
first time it meets a key and reuses it for every later chunk with that key,
so the reference path, the inverse kinematics and the model are built once
per worker thread, not once per task. Each thread has its own cache because
an `Episode` is not shared between threads. A chunk runs on one core
(`nthread=1`): the cluster's parallelism comes from its worker threads, and
an episode's result does not depend on the thread count.

The cached episodes hold threads and MuJoCo's pools: they are closed when
they leave the cache, and all of them when the worker shuts down (a plugin
added to the worker itself, never to the scheduler).
"""

from __future__ import annotations

import functools
import threading
from collections import OrderedDict

import numpy as np

from puma_env.distributed import versions
from puma_env.distributed.errors import WorkerRefused
from puma_env.episodes.engine import Episode, EpisodeOptions
from puma_env.episodes.metrics import EpisodeResult

CACHED_EPISODES = 16
"""Episodes kept per worker thread (the reproduction uses about a dozen option sets); least recent goes first."""
CLOSER_NAME = "puma560-close-episodes"
"""The name of the worker plugin that closes the cached episodes at shutdown."""

_cache = threading.local()
_lock = threading.Lock()
_open: list[Episode] = []
"""Every cached episode of this process, whichever thread's cache holds it."""
_closers: set[int] = set()
"""The workers (by id()) that close this process's episodes when they shut down."""


@functools.cache
def own_fingerprint() -> dict[str, str]:
    """This process's software fingerprint, taken once (`versions.software_fingerprint`)."""
    return versions.software_fingerprint()


def cached_episode(key: str, options: EpisodeOptions) -> Episode:
    """This thread's `Episode` for `options`, built on first use."""
    episodes: OrderedDict[str, Episode] = _cache.__dict__.setdefault("episodes", OrderedDict())
    if key in episodes:
        episodes.move_to_end(key)
        return episodes[key]
    if len(episodes) >= CACHED_EPISODES:
        _close(episodes.popitem(last=False)[1])
    _close_with_worker()
    episode = Episode(options)
    episodes[key] = episode
    with _lock:
        _open.append(episode)
    return episode


def run_chunk(key: str, options: EpisodeOptions, gains: np.ndarray, expected: dict[str, str]) -> EpisodeResult:
    """Scores of the gain sets `gains` (m, 18) on the episode `options` (a task of the cluster), computed only
    if this worker's software is the client's (`expected`)."""
    problem = versions.differences(own_fingerprint(), expected)
    if problem is not None:
        raise WorkerRefused(f"worker refused: {problem}")
    return cached_episode(key, options).run(gains, nthread=1)


def close_cached_episodes() -> None:
    """Close every cached episode of this process, in every thread's cache."""
    with _lock:
        episodes = list(_open)
        _open.clear()
    for episode in episodes:
        episode.close()


def cached_episodes() -> int:
    """How many episodes this process keeps open."""
    with _lock:
        return len(_open)


def _close(episode: Episode) -> None:
    with _lock:
        if episode in _open:
            _open.remove(episode)
    episode.close()


def _close_with_worker() -> None:
    """Have the Dask worker running this task close the cached episodes when it shuts down."""
    from distributed import WorkerPlugin, get_worker

    try:
        worker = get_worker()
    except ValueError:  # not on a worker (a direct call)
        return
    with _lock:
        if id(worker) in _closers:
            return
        _closers.add(id(worker))

    class CloseEpisodes(WorkerPlugin):
        def teardown(self, worker: object) -> None:
            close_cached_episodes()

    worker.loop.add_callback(worker.plugin_add, plugin=CloseEpisodes(), name=CLOSER_NAME)
