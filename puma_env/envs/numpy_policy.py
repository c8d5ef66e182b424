"""A saved policy's deterministic actions in plain NumPy: no torch, no Stable-Baselines3, no pickle.

    >>> from puma_env.envs.numpy_policy import NumpyPolicy
    >>> policy = NumpyPolicy("docs/results/rl/policies/hardware-ppo-residual")
    >>> policy.score()                      # {"itse": ..., "isex": ..., "isey": ..., "diverged": False}

A policy directory (`puma_env.envs.policy_files`) is what a user is handed
to run a controller, so running it should need neither the training stack
nor trust in its files. This reads `policy.json`, `policy.npz` and
`obs_rms.npz` with `allow_pickle=False` and computes the actions of SB3's
networks by their equations, in float32 as torch computes them:

* ppo: the actor's layers (`mlp_extractor.policy_net`, Linear then tanh, SB3's default activation) and
  `action_net`; the action is that mean, clipped to [-1, 1];
* recurrent-ppo: the same after the actor's one-layer LSTM (`lstm_actor`, torch's gate order i, f, g, o),
  whose hidden and cell states carry over from step to step and start at zero in each episode;
* sac: `actor.latent_pi` (Linear then ReLU) and `actor.mu`, squashed by tanh;
* td3: `actor.mu`, Linear then ReLU, the last Linear then tanh.

Observations are normalized with `obs_rms.npz` as VecNormalize does in
evaluation, and the stacked window of `history` observations is the
environment's own (`TrackingOptions.history`). The actions equal torch's
to float32 rounding (about 1e-7: the sums run in another order), so an
episode on the true state (`observation="true"`, the paper preset) scores
as under `evaluate --policy` to about 1e-9. With measured observations (the
hardware preset) the encoder's grid can turn such a rounding difference
into a count of difference, after which the two episodes part: the
committed hardware PPO policy scores within 2% of its `evaluate --policy`
ITSE here, not to rounding.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from puma_env.envs import policy_files
from puma_env.episodes.gains import read_gains_file, read_json_file
from puma_env.episodes.pid import GAIN_NAMES, check_gains

TRAINING_ONLY_OPTIONS = ("randomize", "initial_noise")
"""Env options of the training that a score leaves out unless asked (as `saved_policy` does)."""
LSTM_PREFIX = "lstm_actor"


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


def _relu(x: np.ndarray) -> np.ndarray:
    return np.maximum(x, 0.0)


def _layers(weights: dict[str, np.ndarray], prefix: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """The Linear layers `prefix.<index>.weight` / `.bias` of a torch Sequential, in their order."""
    found = sorted({int(m.group(1)) for name in weights
                    if (m := re.fullmatch(rf"{re.escape(prefix)}\.(\d+)\.weight", name))})
    return [(weights[f"{prefix}.{i}.weight"], weights[f"{prefix}.{i}.bias"]) for i in found]


class NumpyPolicy:
    """A policy directory's deterministic actions and scores without SB3 (see the module docstring).

    Args:
        directory: a policy directory of `puma560 train`.

    Raises:
        ValueError: a file is missing or is not what `puma560 train` writes (a missing key or array, a network
            whose input is not the observation's size); the message names the directory.
    """

    def __init__(self, directory: str | Path):
        self.directory = d = Path(directory)
        try:
            self._load(d)
        except (OSError, KeyError, TypeError, ValueError) as err:
            reason = f"no key or array {err.args[0]!r}" if isinstance(err, KeyError) else str(err)
            raise ValueError(f"not a policy directory NumpyPolicy can run: {reason} ({d})") from None
        size = (self.lstm["weight_ih"] if self.lstm is not None else (self.hidden or [self.out])[0][0]).shape[1]
        if self.obs_rms["mean"].shape != (size,):
            raise ValueError(f"obs_rms.npz's mean has shape {self.obs_rms['mean'].shape}, the network takes "
                             f"{size} observations ({d})")

    def _load(self, d: Path) -> None:
        settings = read_json_file(d / "policy.json", "policy.json")
        self.algo = settings["algo"]
        self.env_options = policy_files.recorded_env_options(settings["env_options"])
        self.action_mode = self.env_options["action_mode"]
        self.base_gains = read_gains_file(d / "base_gains.json", len(GAIN_NAMES), check_gains)
        with np.load(d / "policy.npz", allow_pickle=False) as f:
            weights = {name: f[name].astype(np.float32) for name in f.files if name != policy_files.STEP_ARRAY}
        self.obs_rms = policy_files.load_obs_rms(d / "obs_rms.npz")
        if self.algo in ("ppo", "recurrent-ppo"):
            self.hidden = _layers(weights, "mlp_extractor.policy_net")
            self.out = (weights["action_net.weight"], weights["action_net.bias"])
            self.activation, self.squash = np.tanh, False
        elif self.algo == "sac":
            self.hidden = _layers(weights, "actor.latent_pi")
            self.out = (weights["actor.mu.weight"], weights["actor.mu.bias"])
            self.activation, self.squash = _relu, True
        elif self.algo == "td3":
            *self.hidden, self.out = _layers(weights, "actor.mu")
            self.activation, self.squash = _relu, True
        else:
            raise ValueError(f"policy.json's algo must be one of ppo, recurrent-ppo, sac, td3, got {self.algo!r}")
        self.lstm = None
        if self.algo == "recurrent-ppo":
            self.lstm = {k: weights[f"{LSTM_PREFIX}.{k}_l0"] for k in ("weight_ih", "weight_hh", "bias_ih", "bias_hh")}
            self.lstm_size = self.lstm["weight_hh"].shape[1]

    def initial_state(self, n: int = 1) -> tuple[np.ndarray, np.ndarray] | None:
        """The recurrent state of n arms at an episode's start (zeros); None for a policy without memory."""
        if self.lstm is None:
            return None
        return np.zeros((n, self.lstm_size), np.float32), np.zeros((n, self.lstm_size), np.float32)

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        r = self.obs_rms
        return np.clip((obs - r["mean"]) / np.sqrt(r["var"] + r["epsilon"]), -r["clip"], r["clip"])

    def act(self, obs: np.ndarray, state: tuple[np.ndarray, np.ndarray] | None = None,
            episode_start: np.ndarray | None = None) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray] | None]:
        """Deterministic actions (n, action size) for raw observations (n, size), and the next recurrent state.

        `episode_start` (n,) bool zeroes the recurrent state of the arms whose episode starts at `obs`, as
        sb3-contrib's RecurrentPPO does; a policy without memory ignores both.
        """
        x = self.normalize(np.asarray(obs, np.float64)).astype(np.float32)
        if self.lstm is not None:
            n = len(x)
            h, c = self.initial_state(n) if state is None else state
            if episode_start is not None:
                keep = (1.0 - np.asarray(episode_start, np.float32))[:, None]
                h, c = keep * h, keep * c
            w = self.lstm
            gates = x @ w["weight_ih"].T + w["bias_ih"] + h @ w["weight_hh"].T + w["bias_hh"]
            i, f, g, o = np.split(gates, 4, axis=1)
            c = _sigmoid(f) * c + _sigmoid(i) * np.tanh(g)
            h = _sigmoid(o) * np.tanh(c)
            state, x = (h, c), h
        for weight, bias in self.hidden:
            x = self.activation(x @ weight.T + bias)
        mean = x @ self.out[0].T + self.out[1]
        action = np.tanh(mean) if self.squash else np.clip(mean, -1.0, 1.0)
        return action, state

    def options(self, **overrides: Any) -> dict[str, Any]:
        """The environment of a score: the training's options without its randomization, then `overrides`."""
        options = {k: v for k, v in self.env_options.items() if k not in TRAINING_ONLY_OPTIONS}
        options.update(overrides)
        if isinstance(options["trajectory"], dict):
            raise ValueError(f"the policy was trained on the path file {options['trajectory']['file']}, which its "
                             f"directory does not hold: give it as trajectory=PathFile(...) ({self.directory})")
        if self.action_mode == "residual":
            options["gains"] = self.base_gains
        return options

    def score(self, **overrides: Any) -> dict[str, Any]:
        """One deterministic episode (seed 0) on `Puma560Track-v0` with the options overridden, as
        `SavedPolicy.score` runs it; a diverged episode scores inf."""
        from puma_env.envs.track import Puma560TrackEnv

        env = Puma560TrackEnv(**self.options(**overrides))
        try:
            obs, _ = env.reset(seed=0)
            state, start = self.initial_state(), np.ones(1, bool)
            while True:
                action, state = self.act(obs[None], state, start)
                obs, _, terminated, truncated, info = env.step(action[0])
                start = np.zeros(1, bool)
                if terminated or truncated:
                    diverged = bool(info["diverged"])
                    return {**{key: math.inf if diverged else float(info[key]) for key in ("itse", "isex", "isey")},
                            "diverged": diverged}
        finally:
            env.close()
