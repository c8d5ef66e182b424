"""Beyond the paper: the PID beside model-based control, for the report's section of that name.

The controllers compared, under the reproduction's preset:

* the untuned PID (k0) and the best tuned PID (the gain set of the reproduction's runs with the lowest
  tuning objective), each alone and with the inverse-dynamics feedforward
  (`puma_env.episodes.feedforward`);
* the PID re-tuned with the feedforward on, as `puma560 tune --feedforward inverse_dynamics` does: one
  CMA-ES run with the protocol's budget, seed 0, in `runs/cma-feedforward-seed0`;
* computed torque (`puma_env.episodes.computed_torque`), untuned (ωn the PID's bandwidths, ζ = 1) and
  tuned as `puma560 tune --controller computed_torque` does: one CMA-ES run with the protocol's budget,
  seed 0, in `runs/cma-computed-torque-seed0`;
* the PID + feedforward + disturbance observer (`puma_env.episodes.observer`; "dob" unless the reproduction
  is given another), with the preset's gains tuned with it (`tuned_gains/<preset>-dob.json`), and the
  oracle, the best tuned PID + feedforward with the true disturbance cancelled: the bound of any estimate.

A reproduction that is itself run with the feedforward tunes every run with it: then the best run is the
re-tuned PID + feedforward, and the one CMA-ES run (`runs/cma-no-feedforward-seed0`) is the PID tuned alone.
Each controller is scored on the four scenarios (ITSE, ISEX, ISEY) and, with the robustness study, under
its conditions on the tuning scenario. The feedforward and computed torque always come from the nominal
model, so the robustness rows show how much they rely on that model.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from puma_env.episodes.controllers import untuned_gains as untuned_controller_gains
from puma_env.episodes.engine import Episode
from puma_env.episodes.feedforward import FEEDFORWARDS
from puma_env.episodes.gains import load_gains, untuned_gains
from puma_env.episodes.scenarios import SCENARIOS
from puma_env.reproduction.protocol import ROBUSTNESS_VARIANTS, Reproduction
from puma_env.reproduction.tuning import read_run, tune

if TYPE_CHECKING:
    from puma_env.distributed import Cluster

FEEDFORWARD = FEEDFORWARDS[0]
COMPUTED_TORQUE = "computed_torque"
RETUNING_METHOD = "cma"
CONTROLLERS = ("untuned PID", "best tuned PID", "untuned PID + feedforward", "best tuned PID + feedforward",
               "PID re-tuned with feedforward", "untuned computed torque", "tuned computed torque",
               "PID + feedforward + observer", "oracle: best tuned PID + feedforward, D cancelled")
"""Rows of the section's tables."""
COMPUTED_TORQUE_RUN = f"{RETUNING_METHOD}-computed-torque-seed0"
"""The computed-torque tuning run's directory under `runs/`."""


def _with(feedforward: str | None) -> dict:
    return {} if feedforward is None else {"feedforward": feedforward}


def _tuned(run_dir: Path, rep: Reproduction, *, resume: bool, quiet: bool, nthread: int | None,
           cluster: Cluster | None, **options: object):
    """One CMA-ES run on the tuning scenario with the protocol's budget, seed 0, or its result if finished."""
    result = read_run(run_dir) if resume else None
    if result is None:
        result = tune(rep.protocol.method(RETUNING_METHOD), *rep.tune_on, seed=0, out=run_dir, resume=resume,
                      quiet=quiet, nthread=nthread, cluster=cluster, preset=rep.preset, **rep.scenario, **options,
                      **rep.protocol.budget(RETUNING_METHOD)).result
    return result


def _best_tuned(rep: Reproduction) -> np.ndarray:
    """The gain set of the reproduction's runs with the lowest tuning objective."""
    label, seed = min(((label, i) for label, runs in rep.runs.items() for i in range(len(runs))),
                      key=lambda pick: rep.runs[pick[0]][pick[1]].fun)
    return rep.gains[label][seed]


def model_based_study(out: Path, rep: Reproduction, *, resume: bool, quiet: bool, nthread: int | None,
                      robustness: bool, cluster: Cluster | None, observer: str = "dob") -> None:
    """Tune (or load) the other feedforward setting's PID and computed torque, score every controller (the
    observer's row with `observer`, "dob" or "dob:WQ"); results into `rep.model_based`."""
    if not rep.runs:
        return
    preset, other = rep.preset, (None if rep.feedforward else FEEDFORWARD)
    run_dir = out / "runs" / f"{RETUNING_METHOD}-{'feedforward' if other else 'no-feedforward'}-seed0"
    common = {"resume": resume, "quiet": quiet, "nthread": nthread, "cluster": cluster}
    result = _tuned(run_dir, rep, **common, **_with(other))
    torque = _tuned(out / "runs" / COMPUTED_TORQUE_RUN, rep, **common, controller=COMPUTED_TORQUE)
    best = _best_tuned(rep)
    alone, retuned = (best, result.x) if rep.feedforward is None else (result.x, best)
    k0 = untuned_gains(preset)
    pid, with_ff, ct = {}, _with(FEEDFORWARD), {"controller": COMPUTED_TORQUE}
    observed, oracle = {**with_ff, "observer": observer}, {**with_ff, "observer": "oracle"}
    controllers = dict(zip(CONTROLLERS, [(k0, pid), (alone, pid), (k0, with_ff), (alone, with_ff),
                                         (retuned, with_ff), (untuned_controller_gains(COMPUTED_TORQUE, preset), ct),
                                         (torque.x, ct), (load_gains("tuned", preset, observer=observer), observed),
                                         (alone, oracle)], strict=True))
    conditions = {scenario: {"trajectory": t, "disturbance": d} for scenario, (t, d) in SCENARIOS.items()}
    if robustness:
        tuning = {"trajectory": rep.tune_on[0], "disturbance": rep.tune_on[1]}
        conditions.update({f"robustness: {variant}": {**tuning, **options}
                           for variant, options in ROBUSTNESS_VARIANTS.items()})
    scores: dict[str, dict[str, tuple[float, float, float]]] = {name: {} for name in CONTROLLERS}
    for condition, options in conditions.items():
        for controller in (pid, with_ff, ct, observed, oracle):
            names = [name for name, (_, these) in controllers.items() if these is controller]
            with Episode(preset=preset, **(rep.scenario | options), **controller) as episode:
                r = episode.run(np.stack([controllers[name][0] for name in names]), nthread=nthread, cluster=cluster)
            for i, name in enumerate(names):
                scores[name][condition] = (float(r.itse[i]), float(r.isex[i]), float(r.isey[i]))
    rep.model_based = {"scores": scores, "retuned_nfev": result.nfev, "retuned_fun": result.fun,
                       "computed_torque_nfev": torque.nfev, "computed_torque_fun": torque.fun,
                       "computed_torque_gains": [float(g) for g in torque.x], "observer": observer}
