"""A policy's files that load without running code: torch tensors as .npz, everything else JSON.

SB3's own `model.save()` zip holds cloudpickled fields (`json_to_data` in
`stable_baselines3.common.save_util` calls `cloudpickle.loads` on them when
`PPO.load` reads the zip), and `VecNormalize.save` pickles the whole wrapper:
loading either runs whatever the file's author put in it. A policy directory
here holds instead:

* `policy.npz`: the policy network's `state_dict` (SB3's `model.policy`), one
  array per tensor, read with `allow_pickle=False`;
* `obs_rms.npz`: the observation normalization (`mean`, `var`, `count`, and
  `clip` and `epsilon` as VecNormalize applies them);
* `optimizers.npz` (checkpoints): each optimizer's `state_dict`, tensors as
  arrays and its `param_groups` as a JSON string;

and the caller's JSON beside them. The network is rebuilt from its settings
by SB3 and the arrays copied into it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

NPZ_SEPARATOR = "/"


def save_state_dict(path: str | Path, state: dict[str, Any]) -> None:
    """Write a torch `state_dict` (tensors only) as an .npz, one array per entry."""
    np.savez(path, **{name: tensor.detach().cpu().numpy() for name, tensor in state.items()})


def load_state_dict(path: str | Path) -> dict[str, Any]:
    """The `state_dict` written by `save_state_dict`, as torch tensors."""
    import torch

    with np.load(path, allow_pickle=False) as arrays:
        return {name: torch.from_numpy(arrays[name].copy()) for name in arrays.files}


def save_obs_rms(path: str | Path, mean: np.ndarray, var: np.ndarray, count: float, clip: float,
                 epsilon: float) -> None:
    np.savez(path, mean=mean, var=var, count=np.float64(count), clip=np.float64(clip), epsilon=np.float64(epsilon))


def load_obs_rms(path: str | Path) -> dict[str, Any]:
    """{"mean", "var" (arrays), "count", "clip", "epsilon" (floats)} as `save_obs_rms` wrote them."""
    with np.load(path, allow_pickle=False) as f:
        return {"mean": f["mean"].copy(), "var": f["var"].copy(), "count": float(f["count"]),
                "clip": float(f["clip"]), "epsilon": float(f["epsilon"])}


def save_optimizers(path: str | Path, optimizers: dict[str, Any]) -> None:
    """Write named torch optimizers' states: per optimizer its param_groups (JSON) and its per-parameter tensors."""
    arrays: dict[str, np.ndarray] = {}
    for name, optimizer in optimizers.items():
        state = optimizer.state_dict()
        arrays[f"{name}{NPZ_SEPARATOR}param_groups"] = np.array(json.dumps(state["param_groups"]))
        for index, values in state["state"].items():
            for key, value in values.items():
                arrays[f"{name}{NPZ_SEPARATOR}{index}{NPZ_SEPARATOR}{key}"] = value.detach().cpu().numpy()
    np.savez(path, **arrays)


def load_optimizers(path: str | Path, optimizers: dict[str, Any]) -> None:
    """Restore the optimizers saved by `save_optimizers` into optimizers built alike."""
    import torch

    with np.load(path, allow_pickle=False) as f:
        for name, optimizer in optimizers.items():
            # JSON has no tuples: torch's optimizers keep pairs such as Adam's betas as tuples.
            groups = [{key: tuple(v) if isinstance(v, list) and key != "params" else v for key, v in group.items()}
                      for group in json.loads(str(f[f"{name}{NPZ_SEPARATOR}param_groups"]))]
            state: dict[int, dict[str, Any]] = {}
            for entry in f.files:
                owner, *rest = entry.split(NPZ_SEPARATOR)
                if owner != name or rest == ["param_groups"]:
                    continue
                index, key = rest
                state.setdefault(int(index), {})[key] = torch.from_numpy(f[entry].copy())
            optimizer.load_state_dict({"state": state, "param_groups": groups})
