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

* `replay_buffer.npz` (checkpoints of SAC and TD3): the filled part of the
  replay buffer's arrays, with its position and whether it has wrapped;

and the caller's JSON beside them. The network is rebuilt from its settings
by SB3 and the arrays copied into it. Every file is written whole or not at
all (`puma_env.rundir.write_npz`). `policy.npz` and `obs_rms.npz` also hold
the env steps they were saved at (`STEP_ARRAY`; absent in the files of
format 1), so that a reader can tell a directory whose files come from two
different saves.

A run's checkpoint is a directory of its own under `checkpoint/`, written
complete before `latest.json` (`CHECKPOINT_POINTER`, replaced atomically)
names it; a run killed at any moment resumes from the last directory named
there, never from a half-written one (`new_checkpoint`, `commit_checkpoint`,
`latest_checkpoint`).
"""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from puma_env.rundir import write_npz, write_text

NPZ_SEPARATOR = "/"
STEP_ARRAY = "num_timesteps"
"""The array of `policy.npz` and `obs_rms.npz` holding the env steps of the save (no tensor has this name)."""
CHECKPOINT_POINTER = "latest.json"
"""The file under a run's `checkpoint/` that names its complete checkpoint directory and its env steps."""
UNRECORDED_OBSERVATION = "true"
"""The observation (`TrackingOptions.observation`) of a policy.json whose env_options name none: policies
saved before the option existed were trained on the true state, whatever the preset."""
REPLAY_BUFFER_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


UNRECORDED_HISTORY = 1
"""The stacked observations (`TrackingOptions.history`) of a policy.json whose env_options name none: policies
saved before the option existed saw the current observation alone."""


def recorded_env_options(env_options: dict[str, Any]) -> dict[str, Any]:
    """policy.json's env_options as the environment needs them: with the observation the policy saw and how many
    were stacked, `UNRECORDED_OBSERVATION` and `UNRECORDED_HISTORY` where the file names none."""
    return {"observation": UNRECORDED_OBSERVATION, "history": UNRECORDED_HISTORY, **env_options}


def save_state_dict(path: str | Path, state: dict[str, Any], num_timesteps: int) -> None:
    """Write a torch `state_dict` (tensors only) as an .npz, one array per entry, and the env steps it was saved at."""
    write_npz(path, **{name: tensor.detach().cpu().numpy() for name, tensor in state.items()},
              **{STEP_ARRAY: np.int64(num_timesteps)})


def load_state_dict(path: str | Path) -> dict[str, Any]:
    """The `state_dict` written by `save_state_dict`, as torch tensors."""
    import torch

    with np.load(path, allow_pickle=False) as arrays:
        return {name: torch.from_numpy(arrays[name].copy()) for name in arrays.files if name != STEP_ARRAY}


def saved_step(path: str | Path) -> int | None:
    """The env steps `policy.npz` or `obs_rms.npz` was saved at (None: a file of format 1, which has none)."""
    with np.load(path, allow_pickle=False) as arrays:
        return int(arrays[STEP_ARRAY]) if STEP_ARRAY in arrays.files else None


def save_obs_rms(path: str | Path, mean: np.ndarray, var: np.ndarray, count: float, clip: float,
                 epsilon: float, num_timesteps: int) -> None:
    write_npz(path, mean=mean, var=var, count=np.float64(count), clip=np.float64(clip), epsilon=np.float64(epsilon),
              **{STEP_ARRAY: np.int64(num_timesteps)})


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
    write_npz(path, **arrays)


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


def save_replay_buffer(path: str | Path, buffer: Any) -> None:
    """Write the filled part of an SB3 `ReplayBuffer` (its `REPLAY_BUFFER_ARRAYS`, `pos` and `full`)."""
    size = buffer.buffer_size if buffer.full else buffer.pos
    write_npz(path, pos=np.int64(buffer.pos), full=np.bool_(buffer.full),
              **{name: getattr(buffer, name)[:size] for name in REPLAY_BUFFER_ARRAYS})


def load_replay_buffer(path: str | Path, buffer: Any) -> None:
    """Restore what `save_replay_buffer` wrote into a buffer built alike (same size, spaces and env count)."""
    with np.load(path, allow_pickle=False) as f:
        for name in REPLAY_BUFFER_ARRAYS:
            values = f[name]
            getattr(buffer, name)[: len(values)] = values
        buffer.pos, buffer.full = int(f["pos"]), bool(f["full"])


def new_checkpoint(root: str | Path, num_timesteps: int) -> Path:
    """A new empty directory under `root` (a run's `checkpoint/`) to write the checkpoint at `num_timesteps` into.

    Its name is unique, so the checkpoint `latest.json` names is never written over, even by a save at the same
    env steps."""
    root = Path(root)
    root.mkdir(exist_ok=True)
    return Path(tempfile.mkdtemp(prefix=f"step-{num_timesteps}-", dir=root))


def commit_checkpoint(root: str | Path, directory: Path, num_timesteps: int) -> None:
    """Make the complete checkpoint `directory` the run's: one atomic replace of `latest.json`, then remove
    everything else under `root` (older checkpoints, and what a killed process left half-written)."""
    root = Path(root)
    write_text(root / CHECKPOINT_POINTER, json.dumps({"directory": directory.name,
                                                      "num_timesteps": int(num_timesteps)}) + "\n")
    for entry in root.iterdir():
        if entry.is_dir() and entry.name != directory.name:
            shutil.rmtree(entry)
        elif entry.is_file() and entry.name != CHECKPOINT_POINTER:
            entry.unlink()


def latest_checkpoint(root: str | Path) -> tuple[Path, int] | None:
    """The directory and env steps of the run's last complete checkpoint (None: no checkpoint yet).

    Raises:
        ValueError: `root` holds a checkpoint of the older layout (its files directly in `checkpoint/`, written one
            after another in place, so possibly a mix of two saves), or `latest.json` names a missing directory.
    """
    root = Path(root)
    pointer = root / CHECKPOINT_POINTER
    if not pointer.exists():
        if (root / "state.json").exists():
            raise ValueError(f"this run's checkpoint has the layout of an older version, written file by file in "
                             f"place, which a kill can leave mixed: start the run over with --overwrite ({root})")
        return None
    named = json.loads(pointer.read_text())
    directory = root / named["directory"]
    if not directory.is_dir():
        raise ValueError(f"{CHECKPOINT_POINTER} names the checkpoint directory {named['directory']!r}, which is "
                         f"missing ({root})")
    return directory, int(named["num_timesteps"])
