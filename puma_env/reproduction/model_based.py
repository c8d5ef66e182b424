"""Beyond the paper: the PID beside model-based control, for the report's section of that name.

The controllers compared, under the reproduction's preset:

* the untuned PID (k0) and the best tuned PID (the gain set of the reproduction's runs with the lowest
  tuning objective), each alone and with the inverse-dynamics feedforward
  (`puma_env.episodes.feedforward`);
* the PID re-tuned with the feedforward on, as `puma560 tune --feedforward inverse_dynamics` does: one
  CMA-ES run with the protocol's budget, seed 0, in `runs/cma-feedforward-seed0`.

A reproduction that is itself run with the feedforward tunes every run with it: then the best run is the
re-tuned PID + feedforward, and the one CMA-ES run (`runs/cma-no-feedforward-seed0`) is the PID tuned alone.
Each controller is scored on the four scenarios (ITSE, ISEX, ISEY) and, with the robustness study, under
its conditions on the tuning scenario. The feedforward always comes from the nominal model, so the
robustness rows show how much it relies on that model.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from puma_env.episodes.engine import Episode
from puma_env.episodes.feedforward import FEEDFORWARDS
from puma_env.episodes.gains import untuned_gains
from puma_env.reproduction import paper
from puma_env.reproduction.protocol import ROBUSTNESS_VARIANTS, Reproduction
from puma_env.reproduction.tuning import read_run, tune

if TYPE_CHECKING:
    from puma_env.distributed import Cluster

FEEDFORWARD = FEEDFORWARDS[0]
RETUNING_METHOD = "cma"
CONTROLLERS = ("untuned PID", "best tuned PID", "untuned PID + feedforward", "best tuned PID + feedforward",
               "PID re-tuned with feedforward")
"""Rows of the section's tables."""


def _with(feedforward: str | None) -> dict:
    return {} if feedforward is None else {"feedforward": feedforward}


def _best_tuned(rep: Reproduction) -> np.ndarray:
    """The gain set of the reproduction's runs with the lowest tuning objective."""
    label, seed = min(((label, i) for label, runs in rep.runs.items() for i in range(len(runs))),
                      key=lambda pick: rep.runs[pick[0]][pick[1]].fun)
    return rep.gains[label][seed]


def model_based_study(out: Path, rep: Reproduction, *, resume: bool, quiet: bool, nthread: int | None,
                      robustness: bool, cluster: Cluster | None) -> None:
    """Tune (or load) the other feedforward setting's PID, score every controller; results into `rep.model_based`."""
    if not rep.runs:
        return
    preset, other = rep.preset, (None if rep.feedforward else FEEDFORWARD)
    run_dir = out / "runs" / f"{RETUNING_METHOD}-{'feedforward' if other else 'no-feedforward'}-seed0"
    result = read_run(run_dir) if resume else None
    if result is None:
        result = tune(rep.protocol.method(RETUNING_METHOD), *rep.tune_on, seed=0, out=run_dir, resume=resume,
                      quiet=quiet, nthread=nthread, cluster=cluster, preset=preset, **_with(other),
                      **rep.protocol.budget(RETUNING_METHOD)).result
    best = _best_tuned(rep)
    alone, retuned = (best, result.x) if rep.feedforward is None else (result.x, best)
    k0 = untuned_gains(preset)
    controllers = dict(zip(CONTROLLERS, [(k0, None), (alone, None), (k0, FEEDFORWARD), (alone, FEEDFORWARD),
                                         (retuned, FEEDFORWARD)], strict=True))
    conditions = {scenario: {"trajectory": t, "disturbance": d} for scenario, (t, d) in paper.SCENARIOS.items()}
    if robustness:
        tuning = {"trajectory": rep.tune_on[0], "disturbance": rep.tune_on[1]}
        conditions.update({f"robustness: {variant}": {**tuning, **options}
                           for variant, options in ROBUSTNESS_VARIANTS.items()})
    scores: dict[str, dict[str, tuple[float, float, float]]] = {name: {} for name in CONTROLLERS}
    for condition, options in conditions.items():
        for feedforward in (None, FEEDFORWARD):
            names = [name for name, (_, ff) in controllers.items() if ff == feedforward]
            with Episode(preset=preset, **options, **_with(feedforward)) as episode:
                r = episode.run(np.stack([controllers[name][0] for name in names]), nthread=nthread, cluster=cluster)
            for i, name in enumerate(names):
                scores[name][condition] = (float(r.itse[i]), float(r.isex[i]), float(r.isey[i]))
    rep.model_based = {"scores": scores, "retuned_nfev": result.nfev, "retuned_fun": result.fun}
