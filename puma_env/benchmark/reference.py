"""f_best of a problem, the value its targets f_best·(1 + ε) are relative to, and where it comes from.

f_best is the lowest ITSE known on the problem: the shipped tuned gains' on that scenario
(`puma_env/episodes/tuned_gains/<preset>.json`, key "itse") or the archive's best run, whichever is lower.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from puma_env.benchmark.archive import ARCHIVE, archive_best, read_archive
from puma_env.benchmark.suite import split_name
from puma_env.episodes.gains import tuned_itse
from tuners.runtime import EPSILONS, targets


@dataclass(frozen=True)
class BestKnown:
    """f_best (an ITSE) and a sentence naming its source."""

    value: float
    source: str


def best_known(name: str, archive: Path = ARCHIVE) -> BestKnown:
    """The problem's f_best: the lower of the shipped tuned gains' ITSE and the best run of `archive` (default:
    the package's)."""
    preset, scenario = split_name(name)
    shipped = tuned_itse(preset).get(scenario, np.inf)
    archived, run = archive_best(read_archive(archive), name)
    if archived < shipped:
        return BestKnown(float(archived), f"archive: {run}")
    return BestKnown(float(shipped), f"shipped tuned gains (tuned_gains/{preset}.json)")


def target_values(f_best: float) -> np.ndarray:
    """The targets f_best·(1 + ε) for ε in `tuners.runtime.EPSILONS`, the reports' ladder."""
    return targets(f_best, EPSILONS)
