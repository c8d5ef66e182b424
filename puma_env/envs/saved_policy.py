"""A trained policy loaded from its directory, scored on any scenario beside its base PID.

    >>> from puma_env.envs.saved_policy import load_policy
    >>> policy = load_policy("docs/results/rl/policies/hardware-ppo-residual")
    >>> policy.compare(trajectory="circle")       # {"ppo policy (residual)": {...}, "base PID (tuned)": {...}}

Nothing in the directory is unpickled (`puma_env.envs.policy_files`): the
network is rebuilt from `policy.json` and its weights copied in from
`policy.npz`; the observations are normalized with `obs_rms.npz` as
VecNormalize does in evaluation (frozen statistics, clipped); the PID is the
`base_gains.json` beside them.

`compare` scores the policy and action 0 (the base PID in "residual" mode,
k0 in "gains", 0 V in "voltage") on the same episode of the same
environment: the training's domain randomization and initial noise are off
unless the caller asks for them (`randomize=...`, `initial_noise=...`), and
then both meet the same draw. A policy that adds a zero residual scores
exactly its base PID.
"""

from __future__ import annotations

import contextlib
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from puma_env.envs import policy_files
from puma_env.envs.policies import (
    ALGOS,
    READABLE_FORMATS,
    RECURRENT,
    ZeroAction,
    baseline_label,
    build_model,
    rollout,
)
from puma_env.episodes.gains import read_gains_file, read_json_file
from puma_env.episodes.pid import GAIN_NAMES, check_gains
from puma_env.episodes.tracking import ACTION_MODES
from puma_env.episodes.trajectories import NAMED, PathFile

POLICY_FILES = ("policy.json", "policy.npz", "obs_rms.npz", "base_gains.json")
SETTINGS_TYPES = {"format": int, "algo": str, "seed": int, "env_options": dict, "hyperparams": dict}
"""The keys of policy.json read here, with their types."""
ENV_OPTION_TYPES = {"action_mode": str, "trajectory": (str, dict), "disturbance": bool, "preset": str}
"""The keys of policy.json's env_options read here, with their types (the rest go to the environment); a
trajectory is a named path, or a path file's record {"file", "kind", "sha256"} (`setup.options_record`)."""
PATH_RECORD = ("file", "kind", "sha256")
"""The keys of a path file's record in policy.json: the file is not in the policy directory, its hash is."""
TRAINING_ONLY_OPTIONS = ("randomize", "initial_noise")
"""Env options of the training that scoring leaves out unless asked: a score is of the nominal episode."""
_JSON_TYPES = {int: "an integer", str: "a string", dict: "an object", bool: "true or false",
               (str, dict): "a path's name or a path file's record"}


class SavedPolicy:
    """A policy of `puma_env.envs.train` with its normalization and base PID (see the module docstring).

    Every file is checked as it is read: a missing file, key or array, a value of the wrong type, or a
    network that does not match policy.json, is a ValueError that names the file."""

    def __init__(self, directory: str | Path):
        self.directory = d = Path(directory)
        if not d.is_dir():
            raise ValueError(f"not a policy directory: {'not a directory' if d.exists() else 'no such directory'} "
                             f"({d})")
        missing = [name for name in POLICY_FILES if not (d / name).exists()]
        if missing:
            raise ValueError(f"not a policy directory: missing {', '.join(missing)} ({d})")
        settings_file = d / "policy.json"
        self.settings = s = _read_json(settings_file)
        _check_types(s, SETTINGS_TYPES, "", settings_file)
        if s["format"] not in READABLE_FORMATS:
            raise ValueError(f"policy.json has format {s['format']!r}, this version reads "
                             f"{', '.join(map(str, READABLE_FORMATS))} ({d})")
        _check_types(s["env_options"], ENV_OPTION_TYPES, "env_options.", settings_file)
        self.path_record = _path_record(s["env_options"]["trajectory"], settings_file)
        _check_choice(s["algo"], ALGOS, "algo", settings_file)
        _check_choice(s["env_options"]["action_mode"], ACTION_MODES, "env_options.action_mode", settings_file)
        self.base_gains = read_gains_file(d / "base_gains.json", len(GAIN_NAMES), check_gains)
        source = _read_json(d / "base_gains.json").get("source")
        self.base_source = source if isinstance(source, str) else str(d / "base_gains.json")
        self.env_options = policy_files.recorded_env_options(s["env_options"])
        self.algo = s["algo"]
        self.action_mode = self.env_options["action_mode"]
        from puma_env.envs.sb3 import Puma560SB3VecEnv  # gymnasium and SB3: once the files have been checked

        training = {**self.env_options, **({"gains": self.base_gains} if self.action_mode == "residual" else {})}
        if self.path_record is not None:  # the network's shapes do not depend on the path: a named one builds it
            training["trajectory"] = "circle"
        try:
            shell = Puma560SB3VecEnv(1, nthread=1, **training)
        except (TypeError, ValueError) as err:
            raise ValueError(f"policy.json's env_options make no environment: {_flat(err)} ({settings_file})") from None
        try:
            self.model = build_model(self.algo, shell, s["seed"], s["hyperparams"],
                                     residual=self.action_mode == "residual")
            observations = shell.observation_space.shape
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            raise ValueError(f"policy.json's hyperparams make no {self.algo} model: {_flat(err)} "
                             f"({settings_file})") from None
        finally:
            shell.close()
        with _npz_errors(d / "policy.npz", f"the {self.algo} network of policy.json"):
            self.model.policy.load_state_dict(policy_files.load_state_dict(d / "policy.npz"))
        with _npz_errors(d / "obs_rms.npz", "an observation normalization (mean, var, count, clip, epsilon)"):
            self.obs_rms = policy_files.load_obs_rms(d / "obs_rms.npz")
            if self.obs_rms["mean"].shape != observations or self.obs_rms["var"].shape != observations:
                raise ValueError(f"mean and var must have shape {observations}, got {self.obs_rms['mean'].shape} "
                                 f"and {self.obs_rms['var'].shape}")
        if s["format"] >= 2:
            _check_one_save(d, s.get("num_timesteps"))

    def _options(self, overrides: dict[str, Any]) -> dict[str, Any]:
        """The environment of a score: the training's options without `TRAINING_ONLY_OPTIONS`, then `overrides`."""
        options = {k: v for k, v in self.env_options.items() if k not in TRAINING_ONLY_OPTIONS}
        options.update(overrides)
        self.check_path(options["trajectory"])
        if self.action_mode == "residual":
            options["gains"] = self.base_gains
        return options

    def check_path(self, trajectory: object) -> None:
        """Refuse a path the policy cannot be scored on: its own path file when none is given (the policy
        directory holds its hash, not the file), a path file other than its own (another SHA-256), or a path file
        for a policy trained on a named path."""
        record = self.path_record
        if isinstance(trajectory, dict):
            raise ValueError(f"the policy was trained on the path file {record['file']} (SHA-256 "
                             f"{record['sha256'][:16]}...), which its directory does not hold: give that file as "
                             f"the trajectory (evaluate --policy {self.directory} --trajectory {record['file']})")
        if not isinstance(trajectory, PathFile):
            return
        if record is None:
            raise ValueError(f"the policy was trained on a named path: score it on one of {', '.join(NAMED)}, "
                             f"not on the path file {trajectory.name} ({self.directory})")
        if trajectory.digest != record["sha256"]:
            raise ValueError(f"{trajectory.name} is not the path file the policy was trained on: its SHA-256 "
                             f"{trajectory.digest[:16]}... differs from {record['file']}'s {record['sha256'][:16]}... "
                             f"({self.directory})")

    def scenario(self, **overrides: Any) -> str:
        o = {**self.env_options, **overrides}
        path = o["trajectory"]
        name = path["file"] if isinstance(path, dict) else getattr(path, "name", path)
        return f"{name}{'+D' if o['disturbance'] else ''} ({o['preset']} preset)"

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        r = self.obs_rms
        return np.clip((obs - r["mean"]) / np.sqrt(r["var"] + r["epsilon"]), -r["clip"], r["clip"])

    def predict(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic actions for raw observations (n, observation size: 37 per stacked step); a recurrent
        policy acts from a zero state, as at an episode's start (`score` carries its state over the episode)."""
        return self.model.predict(self.normalize(obs), deterministic=True)[0]

    def score(self, **overrides: Any) -> dict[str, Any]:
        """One deterministic episode (seed 0) of the nominal environment with the options overridden (trajectory,
        disturbance, payload, randomize, initial_noise, ...); a diverged episode scores inf."""
        return self._rollout(self.model, self.normalize, overrides, recurrent=self.algo in RECURRENT)

    def base_score(self, **overrides: Any) -> dict[str, Any]:
        """Action 0 on the same episode as `score`'s: the base PID in "residual" mode, k0 in "gains", 0 V (no PID,
        the feedforward alone if the options have one) in "voltage"."""
        return self._rollout(ZeroAction(self.model.action_space.shape[0]), None, overrides)

    def _rollout(self, model: Any, normalize: Any, overrides: dict[str, Any],
                 recurrent: bool = False) -> dict[str, Any]:
        from puma_env.envs.sb3 import Puma560SB3VecEnv

        venv = Puma560SB3VecEnv(1, nthread=1, **self._options(overrides))
        try:
            return rollout(model, venv, normalize, recurrent)
        finally:
            venv.close()

    def compare(self, **overrides: Any) -> dict[str, dict[str, Any]]:
        """{policy label: score, action 0's label: score} on one episode (see the module docstring)."""
        feedforward = {**self.env_options, **overrides}.get("feedforward")
        return {f"{self.algo} policy ({self.action_mode})": self.score(**overrides),
                baseline_label(self.action_mode, self.base_source, feedforward): self.base_score(**overrides)}


def load_policy(directory: str | Path) -> SavedPolicy:
    return SavedPolicy(directory)


def _flat(err: BaseException) -> str:
    """An exception's message on one line (a KeyError's: the key it missed)."""
    return f"no key {err.args[0]!r}" if isinstance(err, KeyError) and err.args else " ".join(str(err).split())


def _read_json(path: Path) -> dict[str, Any]:
    """A JSON object from `path`; every error names the file."""
    data = read_json_file(path, path.name)
    if not isinstance(data, dict):
        raise ValueError(f"{path.name} must hold a JSON object, got {type(data).__name__} ({path})")
    return data


def _path_record(trajectory: str | dict, path: Path) -> dict[str, str] | None:
    """The record of the path file a policy was trained on (None: a named path), checked."""
    if isinstance(trajectory, str):
        if trajectory not in NAMED:
            raise ValueError(f"{path.name}'s env_options.trajectory must be one of {', '.join(NAMED)} or a path file's "
                             f"record, got {trajectory!r} ({path})")
        return None
    if set(trajectory) != set(PATH_RECORD) or not all(isinstance(v, str) for v in trajectory.values()):
        raise ValueError(f"{path.name}'s env_options.trajectory must be a path file's record with the strings "
                         f"{', '.join(PATH_RECORD)}, got {trajectory!r} ({path})")
    return dict(trajectory)


def _check_types(data: dict[str, Any], types: dict[str, type | tuple[type, ...]], prefix: str, path: Path) -> None:
    for key, kind in types.items():
        if key not in data:
            raise ValueError(f"{path.name} has no key {prefix}{key} ({path})")
        value = data[key]
        if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            raise ValueError(f"{path.name}'s {prefix}{key} must be {_JSON_TYPES[kind]}, got {value!r} ({path})")


def _check_one_save(directory: Path, num_timesteps: Any) -> None:
    """Refuse a directory whose policy files come from different saves (a run killed while writing them)."""
    stamps = {"policy.json": num_timesteps,
              **{name: policy_files.saved_step(directory / name) for name in ("policy.npz", "obs_rms.npz")}}
    if len(set(stamps.values())) > 1:
        raise ValueError("the policy files come from different saves: " + ", ".join(
            f"{name} of env step {n}" for name, n in stamps.items()) + " (resume the run to rewrite them from its "
            f"checkpoint) ({directory})")


def _check_choice(value: str, choices: tuple[str, ...], key: str, path: Path) -> None:
    if value not in choices:
        raise ValueError(f"{path.name}'s {key} must be one of {', '.join(choices)}, got {value!r} ({path})")


@contextlib.contextmanager
def _npz_errors(path: Path, what: str) -> Iterator[None]:
    """Errors of reading an .npz (truncated, not a zip, missing or misshapen arrays) as one naming the file."""
    if path.is_file() and not zipfile.is_zipfile(path):  # np.load would take it for a pickle
        raise ValueError(f"{path.name} is not {what}: not an .npz archive ({path})")
    try:
        yield
    except (OSError, EOFError, KeyError, TypeError, ValueError, RuntimeError, zipfile.BadZipFile) as err:
        reason = err.strerror if isinstance(err, OSError) and err.strerror else _flat(err)
        raise ValueError(f"{path.name} is not {what}: {reason} ({path})") from None
