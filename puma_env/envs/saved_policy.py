"""A trained policy loaded from its directory, scored on any scenario beside its base PID.

    >>> from puma_env.envs.saved_policy import load_policy
    >>> policy = load_policy("docs/results/rl/policies/hardware-ppo-residual")
    >>> policy.compare(trajectory="circle")       # {"ppo policy (residual)": {...}, "base PID (tuned)": {...}}

Nothing in the directory is unpickled (`puma_env.envs.policy_files`): the
network is rebuilt from `policy.json` and its weights copied in from
`policy.npz`; the observations are normalized with `obs_rms.npz` as
VecNormalize does in evaluation (frozen statistics, clipped); the PID is the
`base_gains.json` beside them.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from puma_env.envs import policy_files
from puma_env.episodes.engine import Episode
from puma_env.episodes.tracking import tracking_options

POLICY_FILES = ("policy.json", "policy.npz", "obs_rms.npz", "base_gains.json")


class SavedPolicy:
    """A policy of `puma_env.envs.train` with its normalization and base PID (see the module docstring)."""

    def __init__(self, directory: str | Path):
        from puma_env.envs.sb3 import Puma560SB3VecEnv
        from puma_env.envs.train import POLICY_FORMAT, build_model

        self.directory = d = Path(directory)
        missing = [name for name in POLICY_FILES if not (d / name).exists()]
        if missing:
            raise ValueError(f"not a policy directory: missing {', '.join(missing)} ({d})")
        self.settings = s = json.loads((d / "policy.json").read_text())
        if s.get("format") != POLICY_FORMAT:
            raise ValueError(f"policy.json has format {s.get('format')!r}, this version reads {POLICY_FORMAT} ({d})")
        self.base_gains = np.asarray(json.loads((d / "base_gains.json").read_text())["gains"], dtype=float)
        self.base_source = json.loads((d / "base_gains.json").read_text()).get("source", str(d / "base_gains.json"))
        self.env_options = dict(s["env_options"])
        self.algo = s["algo"]
        self.action_mode = self.env_options["action_mode"]
        shell = Puma560SB3VecEnv(1, nthread=1, **self._options({}))
        try:
            self.model = build_model(self.algo, shell, s["seed"], s["hyperparams"],
                                     residual=self.action_mode == "residual")
        finally:
            shell.close()
        self.model.policy.load_state_dict(policy_files.load_state_dict(d / "policy.npz"))
        self.obs_rms = policy_files.load_obs_rms(d / "obs_rms.npz")

    def _options(self, overrides: dict[str, Any]) -> dict[str, Any]:
        options = {**self.env_options, **overrides}
        if self.action_mode == "residual":
            options["gains"] = self.base_gains
        return options

    def scenario(self, **overrides: Any) -> str:
        o = {**self.env_options, **overrides}
        return f"{o['trajectory']}{'+D' if o['disturbance'] else ''} ({o['preset']} preset)"

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        r = self.obs_rms
        return np.clip((obs - r["mean"]) / np.sqrt(r["var"] + r["epsilon"]), -r["clip"], r["clip"])

    def predict(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic actions for raw observations (n, 37)."""
        return self.model.predict(self.normalize(obs), deterministic=True)[0]

    def score(self, **overrides: Any) -> dict[str, Any]:
        """One deterministic episode with the environment options overridden (trajectory, disturbance, payload, ...)."""
        from puma_env.envs.sb3 import Puma560SB3VecEnv
        from puma_env.envs.train import rollout

        venv = Puma560SB3VecEnv(1, nthread=1, **self._options(overrides))
        try:
            return rollout(self.model, venv, self.normalize)
        finally:
            venv.close()

    def base_score(self, **overrides: Any) -> dict[str, Any]:
        """The base PID alone on the same episode (the engine's whole-episode run)."""
        _, episode_options = tracking_options(**{k: v for k, v in self._options(overrides).items() if k != "gains"})
        with Episode(episode_options) as episode:
            r = episode.run(self.base_gains)
        return {"itse": float(r.itse[0]), "isex": float(r.isex[0]), "isey": float(r.isey[0]),
                "diverged": bool(r.diverged[0])}

    def compare(self, **overrides: Any) -> dict[str, dict[str, Any]]:
        """{policy label: score, base PID label: score} on one scenario."""
        base = "base PID" if self.action_mode == "residual" else "PID at action 0"
        return {f"{self.algo} policy ({self.action_mode})": self.score(**overrides),
                f"{base} ({self.base_source})": self.base_score(**overrides)}


def load_policy(directory: str | Path) -> SavedPolicy:
    return SavedPolicy(directory)
