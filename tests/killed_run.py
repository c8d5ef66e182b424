"""A real run killed with SIGKILL once its checkpoint holds some finished iterations (for resume tests)."""

import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np

from tuners import InvalidCheckpoint, read_checkpoint


def iterations_in(checkpoint: Path) -> int:
    """Finished iterations recorded in a checkpoint (0 before its header is written)."""
    try:
        return len(read_checkpoint(checkpoint).iterations) if checkpoint.exists() else 0
    except InvalidCheckpoint:  # created, header not yet written
        return 0


def kill_after(command: list[str], checkpoint: Path, iterations: int, timeout: float = 120.0) -> int:
    """Start `command`, SIGKILL it once `checkpoint` holds `iterations` iterations; the iterations it holds then."""
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + timeout
    while iterations_in(checkpoint) < iterations and proc.poll() is None and time.time() < deadline:
        time.sleep(0.02)
    assert proc.poll() is None, "the run ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = iterations_in(checkpoint)
    assert done >= iterations
    return done


def assert_resumed_as_uninterrupted(resumed, uninterrupted, evaluated: list[int], done_before_kill: int,
                                    recomputed: int = 0) -> None:
    """A resumed run's result equals the uninterrupted run's (point, value, counts, history), and it evaluated
    only what the checkpoint had not recorded (`evaluated`: the batch sizes the resumed objective was called
    with), besides at most `recomputed` uncounted points (a residual method's base, whose residuals the
    checkpoint does not hold)."""
    np.testing.assert_array_equal(resumed.x, uninterrupted.x)
    assert (resumed.fun, resumed.nfev, resumed.nit) == (uninterrupted.fun, uninterrupted.nfev, uninterrupted.nit)
    assert [(h.nfev, h.best, h.mean) for h in resumed.history] == \
        [(h.nfev, h.best, h.mean) for h in uninterrupted.history]
    replayed = uninterrupted.history[done_before_kill - 1].nfev
    assert 0 <= sum(evaluated) - (uninterrupted.nfev - replayed) <= recomputed, \
        "recorded evaluations must not be run again"
