"""Train a Stable-Baselines3 policy on the batched simulation and score it beside the PID.

Needs the optional `rl` extra: `pip install torch==2.13.0` first (a CPU
build), then `pip install -e ".[rl]"`.

    >>> from puma_env.envs.train import train
    >>> train("ppo", "residual", 100_000, preset="hardware", trajectory="butterfly", disturbance=True)

Training runs on `Puma560SB3VecEnv` (all arms in one batched simulation)
with the settings of `hyperparams.json` beside this module, normalizes the
observations, scales the reward, evaluates one deterministic episode every
`eval_freq` env steps into `progress.csv`, and checkpoints there so that
`resume=True` continues a stopped run. In "residual" mode the last layer of
the action's mean is zeroed before training (`zero_residual`), so the
untrained policy is exactly the base PID: training starts from it.

The run directory `out` is a policy directory (`puma_env.envs.policy_files`:
nothing in it unpickles): `policy.json` (settings), `policy.npz` (weights),
`obs_rms.npz` (normalization), `base_gains.json` (the PID under the
residual, `gains.json` format), `progress.csv`, `evaluation.json`, and
`checkpoint/` for resuming: one complete directory per checkpoint (the
policy files again, optimizers, replay buffer, counters), named by
`checkpoint/latest.json` once it is whole (`policy_files.commit_checkpoint`).
A run killed at any moment resumes from that checkpoint: `progress.csv` is
cut back to its env steps, the policy files are rewritten from it, and the
run keeps its seed.

Scores are the engine's: an episode whose state diverges scores inf ITSE,
ISEX and ISEY (`rollout`), in `progress.csv`, `evaluation.json` and
wherever they are read.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from puma_env.envs import policy_files
from puma_env.envs.policies import (
    ALGOS,
    POLICY_FORMAT,
    RECURRENT,
    ZeroAction,
    baseline_label,
    build_model,
    rollout,
    sb3,
    scaled_reward,
)
from puma_env.episodes.engine import Episode
from puma_env.episodes.gains import load_gains
from puma_env.episodes.setup import options_record
from puma_env.episodes.tracking import check_history, default_observation, tracking_options
from puma_env.episodes.trajectories import PathFile
from puma_env.rundir import run_directory, write_csv, write_text

HYPERPARAMS_FILE = Path(__file__).with_name("hyperparams.json")
PROGRESS_COLUMNS = ("env_steps", "wall_time", "eval_itse", "eval_isex", "eval_isey", "eval_diverged")
CHECKPOINT = "checkpoint"
"""The run directory's entry holding its checkpoints (`policy_files.latest_checkpoint`)."""


def hyperparameters(algo: str) -> dict[str, Any]:
    """The settings of `algo` from `hyperparams.json`: its entry, with the common `env`, `eval_freq` and
    `torch_threads` merged in."""
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {', '.join(ALGOS)}, got {algo!r}")
    spec = json.loads(HYPERPARAMS_FILE.read_text())
    entry = spec[algo]
    return {"version": spec["version"], "env": {**spec["common"]["env"], **entry.get("env", {})},
            "eval_freq": spec["common"]["eval_freq"], "torch_threads": spec["common"]["torch_threads"],
            "hyperparameters": dict(entry["hyperparameters"]),
            "policy_kwargs": dict(entry["policy_kwargs"]), "action_noise_std": entry.get("action_noise_std")}


def _jsonable(value: Any) -> Any:
    """A value of the run's settings as JSON: a CSV path by its file name, form and SHA-256 (as gains.json
    records it, `setup.options_record`), numpy scalars and arrays as numbers and lists."""
    if isinstance(value, PathFile):
        return options_record({"trajectory": value})["trajectory"]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serializable: {value!r}")


class PolicyRun:
    """One training run in a directory: the model, its environments, and its files (see the module docstring)."""

    def __init__(self, settings: dict[str, Any], out: Path, nthread: int | None = None):
        from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

        from puma_env.envs.sb3 import Puma560SB3VecEnv

        self.settings = s = settings
        self.out = out
        hp = s["hyperparams"]
        env_options = {**s["env_options"], "gains": np.asarray(s["base_gains"])}
        self.env_options = env_options
        self.raw = Puma560SB3VecEnv(hp["env"]["num_envs"], nthread=nthread, **env_options)
        self.raw.seed(s["seed"])
        scaled = scaled_reward(VecMonitor(self.raw), s["reward_scale"])
        self.venv = VecNormalize(scaled, norm_obs=hp["env"]["normalize_observations"], norm_reward=False,
                                 clip_obs=hp["env"]["clip_observations"])
        nominal = {k: v for k, v in env_options.items() if k not in ("randomize", "initial_noise")}
        self.eval_env = Puma560SB3VecEnv(1, nthread=1, **nominal)
        self.model = build_model(s["algo"], self.venv, s["seed"], hp, residual=env_options["action_mode"] == "residual")
        self.updates = _update_counter()
        self.model.set_logger(self.updates)
        self.updates_before = 0
        """Gradient updates of the run before this process resumed it (the model's own count starts at 0)."""
        self.wall_time = 0.0

    # -- evaluation ------------------------------------------------------------------------------

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        return self.venv.normalize_obs(obs)

    def evaluate(self) -> dict[str, Any]:
        """One deterministic episode on a fresh arm, observations normalized with the current statistics."""
        return rollout(self.model, self.eval_env, self.normalize, recurrent=self.settings["algo"] in RECURRENT)

    # -- files -----------------------------------------------------------------------------------

    def save_policy(self, num_timesteps: int, where: Path | None = None) -> None:
        """The policy files (policy.npz, obs_rms.npz, policy.json), each carrying `num_timesteps`, into `where`
        (default: the run directory)."""
        where = self.out if where is None else where
        policy_files.save_state_dict(where / "policy.npz", self.model.policy.state_dict(), num_timesteps)
        rms = self.venv.obs_rms
        policy_files.save_obs_rms(where / "obs_rms.npz", rms.mean, rms.var, rms.count, self.venv.clip_obs,
                                  self.venv.epsilon, num_timesteps)
        write_text(where / "policy.json", json.dumps({**self.settings, "num_timesteps": num_timesteps},
                                                     indent=2, default=_jsonable) + "\n")

    def save_checkpoint(self, num_timesteps: int) -> None:
        """Everything `resume` needs, as one new checkpoint directory committed whole, then the policy files.

        The directory holds the policy files, optimizers, replay buffer (off-policy) and counters; only once all
        are written does `latest.json` name it (`policy_files.commit_checkpoint`), so a kill at any moment leaves
        the previous checkpoint in force. Random generator states are not kept: a resumed run continues from the
        checkpoint, not bit for bit as an uninterrupted run would.
        """
        root = self.out / CHECKPOINT
        where = policy_files.new_checkpoint(root, num_timesteps)
        self.save_policy(num_timesteps, where)
        policy_files.save_optimizers(where / "optimizers.npz", _optimizers(self.model))
        buffer = getattr(self.model, "replay_buffer", None)
        if buffer is not None:
            policy_files.save_replay_buffer(where / "replay_buffer.npz", buffer)
        extra = {}
        if getattr(self.model, "log_ent_coef", None) is not None:
            extra["log_ent_coef"] = float(self.model.log_ent_coef.detach().cpu().numpy()[0])
        write_text(where / "state.json", json.dumps({"num_timesteps": num_timesteps,
                                                      "n_updates": self.updates_before + self.updates.n_updates,
                                                      "wall_time": self.wall_time, **extra}) + "\n")
        policy_files.commit_checkpoint(root, where, num_timesteps)
        self.save_policy(num_timesteps)

    def load_checkpoint(self) -> int:
        """Restore the last checkpoint into the freshly built model and rewrite the policy files from it; return
        its env steps.

        Every file of the checkpoint must be of its env steps (a ValueError names the one that is not). SB3's own
        count of gradient updates has no public setter and restarts at 0: the run's count goes on from the
        checkpoint's (`updates_before`), and TD3's delayed policy updates, the one use SB3 makes of its count,
        keep their phase (`build_model`).
        """
        import torch

        where, steps = _checkpoint_of(self.out)
        state = json.loads((where / "state.json").read_text())
        stamps = {"state.json": state["num_timesteps"],
                  "policy.json": json.loads((where / "policy.json").read_text())["num_timesteps"],
                  **{name: policy_files.saved_step(where / name) for name in ("policy.npz", "obs_rms.npz")}}
        mixed = {name: n for name, n in stamps.items() if n != steps}
        if mixed:
            raise ValueError(f"the checkpoint {where.name} is of env step {steps}, but "
                             + ", ".join(f"{name} of {n}" for name, n in mixed.items()) + f" ({where})")
        self.model.policy.load_state_dict(policy_files.load_state_dict(where / "policy.npz"))
        if "log_ent_coef" in state:
            with torch.no_grad():
                self.model.log_ent_coef.fill_(state["log_ent_coef"])
        policy_files.load_optimizers(where / "optimizers.npz", _optimizers(self.model))
        rms = policy_files.load_obs_rms(where / "obs_rms.npz")
        self.venv.obs_rms.mean, self.venv.obs_rms.var, self.venv.obs_rms.count = rms["mean"], rms["var"], rms["count"]
        buffer = getattr(self.model, "replay_buffer", None)
        if buffer is not None:
            if not (where / "replay_buffer.npz").exists():
                raise ValueError(f"the checkpoint {where.name} of an off-policy run has no replay_buffer.npz "
                                 f"({where})")
            policy_files.load_replay_buffer(where / "replay_buffer.npz", buffer)
        self.model.num_timesteps = steps
        self.updates_before = state["n_updates"]
        self.wall_time = state["wall_time"]
        self.save_policy(steps)
        return steps

    def close(self) -> None:
        self.venv.close()
        self.eval_env.close()


def _update_counter() -> Any:
    """A logger for the model (`set_logger`) that writes nothing, as SB3's own at verbose=0 without tensorboard,
    and counts the gradient updates: `n_updates`, the last `train/n_updates` that the algorithm recorded (SB3
    has no public attribute for it). Defined here: SB3 is optional."""
    from stable_baselines3.common.logger import Logger

    class UpdateCounter(Logger):
        def __init__(self) -> None:
            super().__init__(folder=None, output_formats=[])
            self.n_updates = 0

        def record(self, key: str, value: Any, exclude: str | tuple[str, ...] | None = None) -> None:
            super().record(key, value, exclude)
            if key == "train/n_updates":
                self.n_updates = int(value)

    return UpdateCounter()


def _optimizers(model: Any) -> dict[str, Any]:
    found = {"policy": getattr(model.policy, "optimizer", None),
             "actor": getattr(model.actor, "optimizer", None) if hasattr(model, "actor") else None,
             "critic": getattr(model.critic, "optimizer", None) if hasattr(model, "critic") else None,
             "ent_coef": getattr(model, "ent_coef_optimizer", None)}
    return {name: opt for name, opt in found.items() if opt is not None}


def _checkpoint_of(out: Path) -> tuple[Path, int]:
    found = policy_files.latest_checkpoint(out / CHECKPOINT)
    if found is None:
        raise ValueError(f"no checkpoint to resume from ({out / CHECKPOINT})")
    return found


def _progress_callback(run: PolicyRun, total: int, eval_freq: int, quiet: bool) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class Evaluation(BaseCallback):
        """Deterministic evaluation every `eval_freq` env steps into progress.csv, a checkpoint, and the bar.

        Evaluations happen at the start of a rollout, after every update so far; the last one after the last
        update (replacing a row taken at the same env steps before it).
        """

        def _on_training_start(self) -> None:
            self.started = time.perf_counter()
            self.wall_before = run.wall_time
            self.next_eval = (self.num_timesteps // eval_freq + 1) * eval_freq
            self.bar = _bar(total, self.num_timesteps, quiet)
            if not (run.out / "progress.csv").exists():  # a new run: trim_progress removed any stale one
                self._evaluate()

        def _evaluate(self, replace_same_steps: bool = False) -> None:
            run.wall_time = self.wall_before + time.perf_counter() - self.started
            score = run.evaluate()
            row = [self.num_timesteps, run.wall_time, score["itse"], score["isex"], score["isey"], score["diverged"]]
            _append_csv(run.out / "progress.csv", row, replace_same_steps)
            run.save_checkpoint(self.num_timesteps)
            self.bar.set_postfix_str(f"eval ITSE {score['itse']:.4g}")
            self.bar.refresh()

        def _on_rollout_start(self) -> None:
            if self.num_timesteps >= self.next_eval:
                self._evaluate()
                self.next_eval = (self.num_timesteps // eval_freq + 1) * eval_freq

        def _on_step(self) -> bool:
            self.bar.update(self.num_timesteps - self.bar.n)
            return True

        def _on_training_end(self) -> None:
            self._evaluate(replace_same_steps=True)
            self.bar.close()

    return Evaluation()


def _bar(total: int, initial: int, quiet: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="step", disable=quiet, dynamic_ncols=True, leave=True)


def _append_csv(path: Path, row: list[Any], replace_same_steps: bool = False) -> None:
    """Add a row to progress.csv (atomically rewritten); with `replace_same_steps`, in place of a last row at its
    env steps."""
    rows: list[list[str]] = []
    if path.exists():
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))[1:]
    if replace_same_steps and rows and int(rows[-1][0]) == row[0]:
        rows.pop()
    write_csv(path, PROGRESS_COLUMNS, [*rows, row])


def read_progress(path: str | Path) -> list[dict[str, float]]:
    """The rows of a progress.csv, as floats (a diverged evaluation's scores are inf).

    Raises:
        ValueError: the env steps of the rows do not increase (the file of a run that an older version resumed
            after a kill, whose rows then repeated: resume it once with this version to cut them back).
    """
    with Path(path).open() as fh:
        rows = [{k: float(v) if k != "eval_diverged" else v == "True" for k, v in row.items()}
                for row in csv.DictReader(fh)]
    for before, row in itertools.pairwise(rows):
        if row["env_steps"] <= before["env_steps"]:
            raise ValueError(f"progress.csv's env_steps must increase, got {row['env_steps']:.0f} after "
                             f"{before['env_steps']:.0f} ({path})")
    return rows


def trim_progress(path: Path, last_step: int | None) -> None:
    """Cut progress.csv back to a resumed run's checkpoint: no row after `last_step` (None: no checkpoint, no row).

    A row repeating earlier env steps (left by a kill between an evaluation and its checkpoint, then resumed by
    an older version) supersedes the rows it repeats: it belongs to the run that went on.
    """
    if not path.exists():
        return
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))[1:]
    kept: list[list[str]] = []
    for row in rows:
        steps = int(row[0])
        kept = [k for k in kept if int(k[0]) < steps] + [row]
    kept = [] if last_step is None else [k for k in kept if int(k[0]) <= last_step]
    if not kept:
        path.unlink()
    elif kept != rows:
        write_csv(path, PROGRESS_COLUMNS, kept)


def base_reference(action_mode: str, base_gains: str, preset: str) -> tuple[np.ndarray, str]:
    """The PID a policy is measured from: the base of "residual", k0 (action 0) for "gains" and "voltage"."""
    spec = base_gains if action_mode == "residual" else "untuned"
    return load_gains(spec, preset), spec


def train(
    algo: str = "ppo",
    action_mode: str = "residual",
    timesteps: int = 100_000,
    *,
    preset: str = "paper",
    trajectory: str = "circle",
    disturbance: bool = False,
    base_gains: str = "tuned",
    seed: int | None = None,
    out: str | Path = "runs/sb3",
    resume: bool = False,
    overwrite: bool = False,
    eval_freq: int | None = None,
    nthread: int | None = None,
    torch_threads: int | None = None,
    history: int = 1,
    quiet: bool = False,
    **env_options: Any,
) -> dict:
    """Train (or continue) a run in `out` and write its files; return `evaluation.json`'s contents.

    Args:
        algo: "ppo", "sac", "td3" or "recurrent-ppo" (sb3-contrib's RecurrentPPO: an LSTM policy).
        action_mode: "residual" (voltages added to the PID at `base_gains`), "gains" or "voltage".
        timesteps: env steps of the whole run (a resumed run trains the rest).
        base_gains: the residual's PID: "tuned" (the preset's best committed gains), "untuned", "table1"
            or a gains.json.
        seed: the run's seed (default 0); a resumed run keeps its own and refuses another.
        eval_freq: env steps between evaluations (default: hyperparams.json).
        nthread: simulation threads of the training arms (default: all cores, at most one per arm).
        torch_threads: torch's intra-op threads (default: hyperparams.json's `torch_threads`; a resumed run keeps
            its own unless given), recorded in policy.json and evaluation.json.
        history: the observations the policy sees, stacked: the last `history` ones (1: the current one alone),
            `TrackingOptions.history`; recorded in policy.json's env_options, so a saved policy is scored with it.
        env_options: further options of the environment (`gym.make("Puma560Track-v0", **options)`).
    """
    hp = hyperparameters(algo)
    check_history(history)
    if torch_threads is not None and (isinstance(torch_threads, bool) or not isinstance(torch_threads, int)
                                      or torch_threads < 1):
        raise ValueError(f"torch_threads must be a positive integer, got {torch_threads!r}")
    if int(timesteps) != timesteps or timesteps < 1:
        raise ValueError(f"timesteps must be a positive integer, got {timesteps!r}")
    eval_freq = hp["eval_freq"] if eval_freq is None else int(eval_freq)
    if eval_freq < 1:
        raise ValueError(f"eval_freq must be a positive number of env steps, got {eval_freq!r}")
    sb3()
    import torch

    env_options = {"preset": preset, "trajectory": trajectory, "disturbance": disturbance,
                   "action_mode": action_mode, "history": int(history), **env_options}
    out = Path(out)
    # Everything that can refuse the run, before the run directory is touched.
    saved = _saved_settings(out, algo, env_options, seed) if resume else None
    if saved is not None:
        threads = saved.get("torch_threads", hp["torch_threads"])
        hp, gains, gains_spec = saved["hyperparams"], np.asarray(saved["base_gains"]), saved["base_gains_source"]
        seed = saved["seed"]
        env_options.setdefault("observation", saved["env_options"]["observation"])
    else:
        threads = hp["torch_threads"]
        gains, gains_spec = base_reference(action_mode, base_gains, preset)
        seed = 0 if seed is None else seed
    torch_threads = threads if torch_threads is None else torch_threads
    torch.set_num_threads(torch_threads)
    if action_mode != "gains":
        env_options.setdefault("voltage_scale", hp["env"]["voltage_scale"])
    _, episode_options = tracking_options(**env_options)
    env_options.setdefault("observation", default_observation(episode_options))
    with Episode(episode_options) as episode:
        base = episode.run(gains)
    settings = _settings(algo, seed, timesteps, env_options, gains, gains_spec, base, hp, torch_threads)
    run = PolicyRun(settings, out, nthread=nthread)
    try:
        with run_directory(out, resume=resume, overwrite=overwrite):
            write_text(out / "base_gains.json", json.dumps({"gains": gains.tolist(), "source": gains_spec,
                                                             "preset": preset}, indent=2) + "\n")
            done = run.load_checkpoint() if saved is not None else 0
            trim_progress(out / "progress.csv", done if saved is not None else None)
            if done < timesteps:
                callback = _progress_callback(run, int(timesteps), eval_freq, quiet)
                run.model.learn(total_timesteps=int(timesteps) - done, callback=callback,
                                reset_num_timesteps=done == 0)
            score = read_progress(out / "progress.csv")[-1]
            score = {key: score[f"eval_{key}"] for key in ("itse", "isex", "isey", "diverged")}
            baseline = rollout(ZeroAction(run.eval_env.action_space.shape[0]), run.eval_env)
            summary = _summary(settings, score, baseline, run.model.num_timesteps, run.wall_time)
            write_text(out / "evaluation.json", json.dumps(summary, indent=2, default=_jsonable) + "\n")
    finally:
        run.close()
    return summary


def _saved_settings(out: Path, algo: str, env_options: dict[str, Any], seed: int | None) -> dict[str, Any] | None:
    """The settings of the run `out` holds (None: no checkpoint yet), refused if it is another problem or seed.

    A resumed run keeps its own hyperparameters, base gains and seed, whatever hyperparams.json or
    `--base-gains tuned` say now; `seed` None takes the run's.
    """
    found = policy_files.latest_checkpoint(out / CHECKPOINT)
    if found is None:
        return None
    saved = json.loads((found[0] / "policy.json").read_text())
    saved["env_options"] = policy_files.recorded_env_options(saved["env_options"])
    options = dict(env_options)
    options.setdefault("observation", saved["env_options"]["observation"])
    if options["action_mode"] != "gains":
        options.setdefault("voltage_scale", saved["hyperparams"]["env"]["voltage_scale"])
    asked = {"algo": algo, "env_options": options, **({} if seed is None else {"seed": seed})}
    asked = json.loads(json.dumps(asked, default=_jsonable))
    for key, value in asked.items():
        if saved[key] != value:
            raise ValueError(f"--resume: the run in this directory has {key} {saved[key]!r}, not {value!r} ({out})")
    return saved


def _settings(algo: str, seed: int, timesteps: int, env_options: dict[str, Any], gains: np.ndarray, gains_spec: str,
              base: Any, hp: dict[str, Any], torch_threads: int) -> dict[str, Any]:
    """policy.json's contents: everything that rebuilds the run's model and environments."""
    base_itse = float(base.itse[0])
    reward_scale = hp["env"]["reward_scale"]
    if reward_scale == "auto":
        if not (math.isfinite(base_itse) and base_itse > 0) or bool(base.diverged[0]):
            raise ValueError(f"reward_scale 'auto' needs a stable base PID, but {gains_spec} scores ITSE {base_itse}")
        reward_scale = control_steps(env_options) / base_itse
    settings = {"format": POLICY_FORMAT, "algo": algo, "seed": seed, "timesteps": int(timesteps),
                "env_options": env_options, "base_gains": gains.tolist(), "base_gains_source": gains_spec,
                "base_itse": base_itse, "reward_scale": float(reward_scale), "hyperparams": hp,
                "torch_threads": int(torch_threads), "versions": _versions()}
    try:
        json.dumps(settings, default=_jsonable)
    except TypeError as err:
        raise ValueError(f"policy.json cannot record the run's env options: {err}") from None
    return settings


def control_steps(env_options: dict[str, Any]) -> int:
    """Control steps (env steps) of one episode with these env options."""
    from puma_env.episodes.tracking import TrackingBatch

    batch = TrackingBatch(1, nthread=1, **{k: v for k, v in env_options.items() if k != "randomize"})
    try:
        return math.ceil(batch.nsteps / batch.substeps)
    finally:
        batch.close()


def _summary(settings: dict[str, Any], score: dict[str, Any], baseline: dict[str, Any], steps: int,
             wall_time: float) -> dict[str, Any]:
    """evaluation.json's contents: the policy's last evaluation beside action 0's on the same episode."""
    options = settings["env_options"]
    mode = options["action_mode"]
    label = baseline_label(mode, settings["base_gains_source"], options.get("feedforward"))
    scores = {f"{settings['algo']} policy ({mode})": score, label: baseline}
    return {"algo": settings["algo"], "action_mode": mode, "timesteps": steps, "seed": settings["seed"],
            "wall_time": wall_time, "torch_threads": settings["torch_threads"], "env_options": settings["env_options"],
            "scores": scores}


def _versions() -> dict[str, str]:
    import stable_baselines3
    import torch

    versions = {"stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__}
    try:
        import sb3_contrib
    except ImportError:
        return versions
    return {**versions, "sb3_contrib": sb3_contrib.__version__}
