"""The run's bookkeeping around any objective: failures scored one way, checkpoints on disk, none destroyed."""

import os

import numpy as np
import pytest

from tuners import Box, minimize
from tuners import checkpoint as checkpoint_module
from tuners.problem import Budget, Problem

BOX = Box(np.zeros(2), np.ones(2))


def _problem(objective, **kwargs):
    return Problem(objective, BOX, Budget(max_evals=100), method="test", seed=0, **kwargs)


def test_minus_inf_is_a_failure_on_the_value_and_the_block_path_alike():
    points = np.array([[0.1, 0.1], [0.5, 0.5], [0.9, 0.9]])
    values = _problem(lambda X: np.array([1.0, -np.inf, 2.0])).evaluate(points)
    blocks_problem = _problem(lambda X: np.array([[0.5, 0.5], [-np.inf, 1.0], [1.0, 1.0]]))
    block_values, blocks = blocks_problem.evaluate_blocks(points)
    np.testing.assert_array_equal(values, [1.0, np.inf, 2.0])
    np.testing.assert_array_equal(block_values, [1.0, np.inf, 2.0])
    assert not np.any(np.isneginf(blocks))
    value_problem = _problem(lambda X: np.array([1.0, -np.inf, 2.0]))
    value_problem.evaluate(points)
    assert value_problem.best_f == blocks_problem.best_f == 1.0, "a -inf never becomes the best point"


def test_a_minus_inf_meets_no_target(tmp_path):
    result = minimize("ga", lambda X: np.full(len(X), -np.inf), BOX, seed=0, max_iter=2, target=0.0)
    assert result.fun == np.inf and result.message != "target reached"


def test_every_iteration_end_puts_the_checkpoint_on_disk(tmp_path, monkeypatch):
    synced = []
    real_fsync = os.fsync

    def fsync(fd):
        synced.append(os.readlink(f"/proc/self/fd/{fd}") if os.path.exists("/proc/self/fd") else fd)
        real_fsync(fd)

    monkeypatch.setattr(checkpoint_module.os, "fsync", fsync)
    path = tmp_path / "run.jsonl"
    result = minimize("ga", lambda X: (X**2).sum(axis=1), BOX, seed=0, max_iter=3, checkpoint=path)
    assert result.nit == 3
    assert len(synced) == 3, "one fsync per finished iteration"
    assert all(str(name).startswith(str(tmp_path)) for name in synced)


def test_a_new_run_refuses_an_existing_checkpoint_unless_told_to_overwrite(tmp_path):
    path = tmp_path / "run.jsonl"
    sphere = lambda X: (X**2).sum(axis=1)  # noqa: E731
    minimize("ga", sphere, BOX, seed=0, max_iter=2, checkpoint=path)
    before = path.read_bytes()
    with pytest.raises(FileExistsError, match=r"run\.jsonl.*resume=True.*overwrite=True"):
        minimize("ga", sphere, BOX, seed=1, max_iter=2, checkpoint=path)
    with pytest.raises(FileExistsError):
        _problem(sphere, checkpoint=path)
    assert path.read_bytes() == before, "the earlier run's checkpoint is untouched"
    minimize("ga", sphere, BOX, seed=1, max_iter=2, checkpoint=path, overwrite=True)
    assert path.read_bytes() != before
    resumed = minimize("ga", sphere, BOX, seed=1, max_iter=2, checkpoint=path, resume=True)
    assert resumed.nit == 2
