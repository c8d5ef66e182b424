"""Training on the batched simulation: the zero-residual start, policy files without pickle, resume, the CLI."""

import argparse
import csv
import importlib.util
import json
import signal
import subprocess
import sys
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from torch_threads import one_torch_thread  # noqa: F401  (autouse: one torch thread per test)

needs_sb3 = pytest.mark.skipif(importlib.util.find_spec("stable_baselines3") is None,
                               reason="the 'rl' extra is not installed (pip install torch==2.13.0, then "
                                      "pip install -e '.[rl]')")


SHORT = {"duration": 0.3}
"""30 control steps per episode: a PPO rollout (16 arms x 256 steps) holds 136 of them."""


def test_unknown_algorithm_is_rejected():
    """Checked before Stable-Baselines3 is imported: runs without the 'rl' extra."""
    from puma_env.envs.train import train

    with pytest.raises(ValueError, match="algo must be one of ppo, sac, td3"):
        train("dqn")


def test_hyperparameters_give_a_reason_for_every_choice():
    from puma_env.envs.train import ALGOS, HYPERPARAMS_FILE

    spec = json.loads(HYPERPARAMS_FILE.read_text())
    for algo in ALGOS:
        entry = spec[algo]
        chosen = {*entry["hyperparameters"], *entry["policy_kwargs"], *entry.get("env", {})}
        chosen |= {"action_noise_std"} if "action_noise_std" in entry else set()
        assert chosen <= set(entry["reasons"]), f"{algo}: no reason for {chosen - set(entry['reasons'])}"
    assert {*spec["common"]["env"], "eval_freq"} <= set(spec["common"]["reasons"])


@needs_sb3
@pytest.mark.parametrize(("algo", "preset"), [("ppo", "paper"), ("sac", "paper"), ("td3", "paper"),
                                               ("ppo", "hardware")])
def test_untrained_residual_policy_is_exactly_the_base_pid(algo, preset):
    """Before any update the deterministic return is -ITSE of the base gains (the engine's, run whole) to 1e-9."""
    from stable_baselines3.common.vec_env import VecNormalize

    from puma_env.envs.sb3 import Puma560SB3VecEnv
    from puma_env.envs.train import build_model, hyperparameters
    from puma_env.episodes.engine import Episode
    from puma_env.episodes.gains import tuned_gains

    base = tuned_gains(preset)
    options = {"preset": preset, "trajectory": "butterfly", "disturbance": True, "duration": 0.4,
               "action_mode": "residual", "gains": base, "voltage_scale": 5.0}
    venv = VecNormalize(Puma560SB3VecEnv(2, nthread=1, **options), norm_reward=False)
    model = build_model(algo, venv, 0, hyperparameters(algo), residual=True)
    env = gym.make("Puma560Track-v0", **options)
    obs, _ = env.reset(seed=0)
    venv.reset()
    total, done = 0.0, False
    while not done:
        action, _ = model.predict(venv.normalize_obs(obs[None]), deterministic=True)
        assert np.all(action == 0.0)
        obs, reward, terminated, truncated, _ = env.step(action[0])
        total += reward
        done = terminated or truncated
    reference = Episode(preset=preset, trajectory="butterfly", disturbance=True, duration=0.4).run(base)
    assert total == pytest.approx(-float(reference.itse[0]), rel=1e-9)


@needs_sb3
def test_td3_refuses_update_rounds_that_end_between_delayed_policy_updates():
    """A resumed run's SB3 counts its updates from 0: TD3's delayed policy updates keep their phase only if every
    round of gradient steps is a whole number of delays."""
    from stable_baselines3.common.vec_env import VecNormalize

    from puma_env.envs.sb3 import Puma560SB3VecEnv
    from puma_env.envs.train import build_model, hyperparameters

    hp = hyperparameters("td3")
    hp["hyperparameters"] = {**hp["hyperparameters"], "gradient_steps": 3}
    venv = VecNormalize(Puma560SB3VecEnv(2, nthread=1, duration=0.05), norm_reward=False)
    with pytest.raises(ValueError, match=r"gradient_steps must be a positive multiple of policy_delay \(2\), got 3"):
        build_model("td3", venv, 0, hp, residual=True)
    venv.close()


def test_optimizer_state_round_trips_through_npz(tmp_path):
    torch = pytest.importorskip("torch")
    from puma_env.envs.policy_files import load_optimizers, save_optimizers

    net = torch.nn.Linear(3, 2)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    net(torch.ones(4, 3)).sum().backward()
    opt.step()
    save_optimizers(tmp_path / "opt.npz", {"policy": opt})
    other = torch.optim.Adam(torch.nn.Linear(3, 2).parameters(), lr=5.0)
    load_optimizers(tmp_path / "opt.npz", {"policy": other})
    a, b = opt.state_dict(), other.state_dict()
    assert a["param_groups"] == b["param_groups"]
    for i in a["state"]:
        for key in a["state"][i]:
            assert torch.equal(a["state"][i][key], b["state"][i][key])


@needs_sb3
def test_train_writes_a_policy_directory_that_loads_without_pickle_and_resumes(tmp_path):
    from puma_env.envs.policy_files import latest_checkpoint
    from puma_env.envs.saved_policy import load_policy
    from puma_env.envs.train import train

    out = tmp_path / "run"
    first = train("ppo", "residual", 4096, out=out, eval_freq=4096, quiet=True, **SHORT)
    checkpoint, steps = latest_checkpoint(out / "checkpoint")
    assert steps == 4096
    for path in (out / "policy.npz", out / "obs_rms.npz", checkpoint / "optimizers.npz"):
        with np.load(path, allow_pickle=False) as f:  # raises if an object array (a pickle) is inside
            assert f.files
        assert zipfile.is_zipfile(path)
    json.loads((out / "policy.json").read_text())
    assert json.loads((out / "base_gains.json").read_text())["source"] == "tuned"
    policy = load_policy(out)
    assert policy.obs_rms["count"] > 4096, "the statistics of every observation seen in training"
    assert policy.score()["itse"] == first["scores"]["ppo policy (residual)"]["itse"]
    # SB3's PPO counts an update per epoch: 10 epochs per rollout of 16 arms x 256 steps (hyperparams.json).
    assert json.loads((checkpoint / "state.json").read_text())["n_updates"] == 10

    resumed = train("ppo", "residual", 8192, out=out, eval_freq=4096, quiet=True, resume=True, **SHORT)
    with (out / "progress.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["env_steps"]) for r in rows] == [0, 4096, 8192]
    checkpoint, steps = latest_checkpoint(out / "checkpoint")
    assert json.loads((checkpoint / "state.json").read_text())["n_updates"] == 20, "counted on from 10"
    base = resumed["scores"]["base PID (tuned)"]["itse"]
    assert float(rows[0]["eval_itse"]) == pytest.approx(base, rel=1e-9), "step 0 is the base PID"
    with pytest.raises(RuntimeError, match="already holds a run"):
        train("ppo", "residual", 4096, out=out, quiet=True, **SHORT)
    with pytest.raises(ValueError, match="--resume: the run in this directory has algo 'ppo', not 'sac'"):
        train("sac", "residual", 4096, out=out, quiet=True, resume=True, **SHORT)


@needs_sb3
def test_train_and_evaluate_commands(tmp_path):
    out = tmp_path / "ppo"
    cmd = [sys.executable, "-m", "puma_env.cli"]
    done = subprocess.run([*cmd, "train", "--algo", "ppo", "--timesteps", "4096", "--eval-freq", "4096", "--duration",
                           "1.0", "--quiet", "--out", str(out)], capture_output=True, text=True, check=True)
    assert "ppo policy (residual)" in done.stdout and "base PID (tuned)" in done.stdout
    shown = subprocess.run([*cmd, "evaluate", "--policy", str(out), "--trajectory", "circle", "--disturbance"],
                           capture_output=True, text=True, check=True)
    assert "circle+D (paper preset)" in shown.stdout and "base PID (tuned)" in shown.stdout
    from puma_env.envs.saved_policy import load_policy

    heavy = subprocess.run([*cmd, "evaluate", "--policy", str(out), "--payload", "2.5", "--mass-scale", "1.2"],
                           capture_output=True, text=True, check=True)
    assert "payload 2.5 kg" in heavy.stdout
    expected = load_policy(out).compare(payload=2.5, mass_scale=1.2)
    nominal = load_policy(out).compare()
    for label, score in expected.items():
        assert f"{score['itse']:.6g}" in heavy.stdout, "the scenario flags reach the policy's episode"
        assert score["itse"] != pytest.approx(nominal[label]["itse"], rel=1e-3)


@needs_sb3
def test_a_residual_over_pid_and_feedforward_trains_under_model_error_and_scores_beside_pid_and_feedforward(tmp_path):
    """The hardware preset's residual over the tuned PID + the inverse-dynamics feedforward, trained with
    `--randomize model-error`: the ranges are kept in policy.json, the drawn arms differ, and the base it is scored
    beside is the PID + feedforward on the nominal arm, as the engine runs it."""
    from puma_env.envs.saved_policy import load_policy
    from puma_env.episodes.engine import Episode
    from puma_env.episodes.gains import load_gains
    from puma_env.episodes.randomization import MODEL_ERROR

    out = tmp_path / "ff"
    done = subprocess.run([sys.executable, "-m", "puma_env.cli", "train", "--preset", "hardware", "--trajectory",
                           "butterfly", "--disturbance", "--duration", "0.3", "--feedforward", "inverse_dynamics",
                           "--randomize", "model-error", "--timesteps", "256", "--eval-freq", "256", "--quiet",
                           "--out", str(out)], capture_output=True, text=True, check=True)
    assert "base PID (tuned) + inverse_dynamics feedforward" in done.stdout
    settings = json.loads((out / "policy.json").read_text())
    assert settings["env_options"]["randomize"] == {k: list(v) for k, v in MODEL_ERROR.items()}
    assert settings["env_options"]["observation"] == "measured"
    policy = load_policy(out)
    base = policy.base_score()["itse"]
    with Episode(preset="hardware", trajectory="butterfly", disturbance=True, duration=0.3,
                 feedforward="inverse_dynamics") as episode:
        engine = float(episode.run(load_gains("tuned", "hardware")).itse[0])
    assert base == pytest.approx(engine, rel=1e-6)
    randomized = policy.base_score(randomize=MODEL_ERROR)["itse"]
    assert randomized != pytest.approx(base, rel=1e-3), "the draw changes the arm and the disturbance"


KILLED_TRAINING = Path(__file__).with_name("killed_training.py")
KILL_POINTS = [("ppo", "progress.csv"), ("ppo", "checkpoint/step-*/policy.npz"),
               ("ppo", "checkpoint/step-*/state.json"), ("ppo", "checkpoint/latest.json"),
               ("ppo", "obs_rms.npz"), ("ppo", "policy.json"), ("sac", "checkpoint/step-*/replay_buffer.npz")]
"""(algorithm, file written when the run is killed): every file of an evaluation's save, the replay buffer's too."""
RUNS = {"ppo": (256, 128), "sac": (128, 64)}
"""Per algorithm: env steps of the run and between evaluations (three evaluations, the kill in the second)."""


@needs_sb3
@pytest.mark.parametrize(("algo", "pattern"), KILL_POINTS)
def test_a_run_killed_while_writing_any_file_resumes_to_files_that_agree(tmp_path, algo, pattern):
    """SIGKILL in the middle of a file's write (its temporary copy cut to half), then --resume: the run finishes
    with one env step count in every file, progress rows unique and increasing, and the seed it started with."""
    from puma_env.envs.policy_files import latest_checkpoint, saved_step
    from puma_env.envs.saved_policy import load_policy
    from puma_env.envs.train import read_progress, train

    out = tmp_path / "run"
    timesteps, eval_freq = RUNS[algo]
    killed = subprocess.run([sys.executable, str(KILLED_TRAINING), str(out), algo, str(timesteps), str(eval_freq),
                             "3", pattern, "2"], capture_output=True, text=True)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    with (out / "progress.csv").open() as fh:
        before = [int(row["env_steps"]) for row in csv.DictReader(fh)]
    if "/" not in pattern and pattern != "progress.csv":  # killed among the top-level policy files: a mix
        with pytest.raises(ValueError, match=r"the policy files come from different saves: policy.json of env step "
                                             rf"(0|{eval_freq}), policy.npz of env step {eval_freq}"):
            load_policy(out)
    summary = train(algo, "residual", timesteps, out=out, eval_freq=eval_freq, quiet=True, resume=True, nthread=1,
                    **SHORT)
    steps = [int(row["env_steps"]) for row in read_progress(out / "progress.csv")]
    assert steps == [0, eval_freq, timesteps], f"rows before the resume: {before}"
    checkpoint, at = latest_checkpoint(out / "checkpoint")
    assert at == timesteps
    assert sorted(p.name for p in (out / "checkpoint").iterdir()) == sorted(["latest.json", checkpoint.name])
    for where in (out, checkpoint):
        assert json.loads((where / "policy.json").read_text())["num_timesteps"] == timesteps
        assert saved_step(where / "policy.npz") == saved_step(where / "obs_rms.npz") == timesteps
    assert json.loads((checkpoint / "state.json").read_text())["num_timesteps"] == timesteps
    assert summary["timesteps"] == timesteps and summary["seed"] == 3
    assert json.loads((out / "policy.json").read_text())["seed"] == 3
    assert json.loads((out / "evaluation.json").read_text())["seed"] == 3
    policy = load_policy(out)
    assert policy.score(**SHORT)["itse"] == summary["scores"][f"{algo} policy (residual)"]["itse"]


@needs_sb3
def test_a_resumed_run_refuses_another_seed_naming_both(tmp_path):
    from puma_env.envs.train import train

    out = tmp_path / "run"
    killed = subprocess.run([sys.executable, str(KILLED_TRAINING), str(out), "ppo", "256", "128", "3", "progress.csv",
                             "2"], capture_output=True, text=True)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    with pytest.raises(ValueError, match=r"^--resume: the run in this directory has seed 3, not 0 \("):
        train("ppo", "residual", 256, out=out, eval_freq=128, quiet=True, resume=True, seed=0, **SHORT)


def test_progress_is_cut_back_to_the_checkpoint_and_repeated_rows_refused(tmp_path):
    from puma_env.envs.train import PROGRESS_COLUMNS, read_progress, trim_progress
    from puma_env.rundir import write_csv

    path = tmp_path / "progress.csv"
    rows = [[steps, 1.0, itse, 0.0, 0.0, False] for steps, itse in ((0, 5.0), (16, 4.0), (32, 3.0), (32, 2.5),
                                                                   (48, 2.0))]
    write_csv(path, PROGRESS_COLUMNS, rows)
    with pytest.raises(ValueError, match=r"env_steps must increase, got 32 after 32"):
        read_progress(path)
    trim_progress(path, 32)
    assert [(r["env_steps"], r["eval_itse"]) for r in read_progress(path)] == [(0, 5.0), (16, 4.0), (32, 2.5)]
    trim_progress(path, None)
    assert not path.exists(), "no checkpoint: the run starts over, with no row"


@needs_sb3
def test_a_diverged_evaluation_scores_inf_and_the_voltage_baseline_is_zero_volts(tmp_path, monkeypatch):
    """Voltage mode at 100 kV per unit: the untrained policy's evaluation blows up. Its score is inf everywhere (not
    the finite ITSE accrued until then), and the row beside it is what action 0 is here, 0 V and no PID, scored
    as a plain Gymnasium episode of zero actions scores it."""
    from killed_training import small

    import puma_env.envs.train as train_module
    from puma_env.envs.sb3 import Puma560SB3VecEnv

    full = train_module.hyperparameters
    monkeypatch.setattr(train_module, "hyperparameters", lambda name: small(full(name), name))
    options = {"action_mode": "voltage", "voltage_scale": 1e5, **SHORT}

    class FullVoltage:
        def predict(self, obs, deterministic=True):
            return np.ones((len(obs), 6), np.float32), None

    venv = Puma560SB3VecEnv(1, nthread=1, **options)
    venv.seed(0)
    venv.reset()
    while True:
        _, _, done, infos = venv.step(np.ones((1, 6), np.float32))
        if done[0]:
            break
    assert infos[0]["diverged"] and np.isfinite(infos[0]["itse"]), "the env reports the ITSE accrued so far"
    score = train_module.rollout(FullVoltage(), venv)
    assert score == {"itse": np.inf, "isex": np.inf, "isey": np.inf, "diverged": True}
    venv.close()

    out = tmp_path / "run"
    summary = train_module.train("ppo", "voltage", 256, out=out, eval_freq=128, quiet=True, nthread=1,
                                 voltage_scale=1e5, duration=0.3)
    rows = train_module.read_progress(out / "progress.csv")
    assert all(r["eval_diverged"] and r["eval_itse"] == np.inf for r in rows)
    written = json.loads((out / "evaluation.json").read_text())["scores"]
    assert written["ppo policy (voltage)"]["itse"] == np.inf and summary["scores"]["ppo policy (voltage)"]["diverged"]
    spec = importlib.util.spec_from_file_location("rl_study", Path(__file__).parents[1] / "benchmarks/rl_study.py")
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    assert study._final(out)["itse"] == np.inf, "the study ranks algorithms by this final score"
    env = gym.make("Puma560Track-v0", **options)
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, info = env.step(np.zeros(6, np.float32))
        done = terminated or truncated
    assert not info["diverged"]
    assert written["0 V, no PID (action 0)"]["itse"] == pytest.approx(info["itse"], rel=1e-12)


@needs_sb3
def test_a_saved_zero_residual_scores_exactly_its_base_pid_nominal_unless_randomization_is_asked(tmp_path):
    """The committed paper TD3 policy with its residual layer zeroed and training-only options in its
    policy.json: scored nominal (as the engine scores the base gains), and equal to its base on any episode."""
    import shutil

    from puma_env.envs.saved_policy import load_policy
    from puma_env.episodes.engine import Episode

    policy_dir = tmp_path / "zero"
    shutil.copytree(Path(__file__).parents[1] / "docs/results/rl/policies/paper-td3-residual", policy_dir)
    with np.load(policy_dir / "policy.npz", allow_pickle=False) as f:
        arrays = {name: f[name] for name in f.files}
    for name in ("actor.mu.4.weight", "actor.mu.4.bias"):
        arrays[name] = np.zeros_like(arrays[name])
    np.savez(policy_dir / "policy.npz", **arrays)
    settings = json.loads((policy_dir / "policy.json").read_text())
    randomize = {"payload": [0.5, 2.5], "friction_scale": [0.8, 1.2]}
    settings["env_options"].update(duration=0.3, randomize=randomize, initial_noise=0.05)
    (policy_dir / "policy.json").write_text(json.dumps(settings))
    policy = load_policy(policy_dir)
    nominal = policy.compare()
    assert list(nominal) == ["td3 policy (residual)", "base PID (tuned)"]
    scores = list(nominal.values())
    assert scores[0] == scores[1]
    engine = Episode(preset="paper", trajectory="butterfly", disturbance=True, duration=0.3).run(policy.base_gains)
    assert scores[1]["itse"] == pytest.approx(float(engine.itse[0]), rel=1e-9)
    randomized = list(policy.compare(randomize=randomize, initial_noise=0.05).values())
    assert randomized[0] == randomized[1]
    assert randomized[1]["itse"] != pytest.approx(scores[1]["itse"], rel=1e-3), "the draw changed the episode"


def test_a_checkpoint_of_the_older_in_place_layout_is_refused(tmp_path):
    from puma_env.envs.policy_files import latest_checkpoint

    (tmp_path / "checkpoint").mkdir()
    assert latest_checkpoint(tmp_path / "checkpoint") is None
    (tmp_path / "checkpoint" / "state.json").write_text("{}")
    with pytest.raises(ValueError, match="layout of an older version"):
        latest_checkpoint(tmp_path / "checkpoint")


def test_a_study_of_some_presets_keeps_the_other_presets_sections_and_rows(tmp_path):
    spec = importlib.util.spec_from_file_location("rl_study", Path(__file__).parents[1] / "benchmarks/rl_study.py")
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    report = tmp_path / "REPORT.md"
    report.write_text("# Title\n\nintro\n\n## paper preset\n\n* Commit: a\n\n| t |\n\n## hardware preset\n\n"
                      "* Commit: b\n")
    kept = study._kept_sections(report, ["hardware"])
    assert list(kept) == ["paper"]
    assert kept["paper"] == ["## paper preset", "", "* Commit: a", "", "| t |", ""]
    assert study._kept_sections(report, ["paper", "hardware"]) == {}
    report.write_text("# Title\n\n## paper preset\n\n| t |\n\n## Provenance\n\n### paper preset\n\n* Commit: a\n\n"
                      "### hardware preset\n\n* Commit: b\n")
    assert study._kept_sections(report, ["hardware"]) == {"paper": ["## paper preset", "", "| t |", ""]}
    assert study._kept_provenance(report, ["hardware"]) == {"paper": ["### paper preset", "", "* Commit: a", ""]}
    args = argparse.Namespace(argv=["--presets", "hardware", "--runs", "/scratch/runs", "--reason",
                                    "the base's gains changed"], reason="the base's gains changed", jobs=2)
    produced, _, why, _ = study._provenance(args)
    assert produced == ("* Produced by: `python benchmarks/rl_study.py --presets hardware --runs RUNS --reason "
                        "REASON`")
    assert why == "* Why it ran: the base's gains changed"
    table = tmp_path / "final.csv"
    table.write_text("preset,run\npaper,td3 residual\nhardware,ppo residual\n")
    assert study._kept_rows(table, ["hardware"]) == [["paper", "td3 residual"]]
    assert study._budgets(["ppo=1000", "sac=50"]) == {**study.TIMESTEPS, "ppo": 1000, "sac": 50}
    with pytest.raises(SystemExit, match="ALGO=STEPS"):
        study._budgets(["ppo=many"])


def _tool_csv(path, seconds=0.3):
    """A tool path of its own (an ellipse in a tilted plane), sampled every 10 ms: a CSV of `t,x,y,z`."""
    t = np.linspace(0.0, seconds, round(seconds / 0.01) + 1)
    xyz = np.column_stack([0.38 + 0.05 * np.cos(3 * t), 0.17 + 0.04 * np.sin(3 * t), 0.13 + 0.02 * np.sin(t)])
    path.write_text("t,x,y,z\n" + "\n".join(",".join(repr(float(v)) for v in (ti, *row)) for ti, row in zip(t, xyz,
                                                                                                         strict=True)))
    return path


@needs_sb3
def test_a_policy_trained_on_a_csv_path_records_its_hash_loads_and_is_scored_only_on_that_file(tmp_path, capsys):
    import hashlib

    from puma_env.cli import main
    from puma_env.episodes.engine import Episode
    from puma_env.episodes.gains import load_gains
    from puma_env.episodes.path_files import read_path_file

    path = _tool_csv(tmp_path / "ellipse.csv")
    out = tmp_path / "run"
    train = ["train", "--trajectory", str(path), "--eval-freq", "256", "--quiet", "--out", str(out)]
    assert main([*train, "--timesteps", "256"]) == 0
    recorded = json.loads((out / "policy.json").read_text())["env_options"]["trajectory"]
    assert recorded == {"file": "ellipse.csv", "kind": "tool", "sha256": hashlib.sha256(path.read_bytes()).hexdigest()}
    assert main([*train, "--timesteps", "512", "--resume"]) == 0, "resumes"
    capsys.readouterr()

    assert main(["evaluate", "--policy", str(out), "--trajectory", str(path)]) == 0
    printed = capsys.readouterr().out
    assert "ellipse.csv (paper preset)" in printed
    with Episode(trajectory=read_path_file(path)) as episode:
        engine = float(episode.run(load_gains("tuned")).itse[0])
    base = next(line for line in printed.splitlines() if line.startswith("base PID (tuned)"))
    assert float(base.split()[3]) == pytest.approx(engine, rel=1e-5)

    def refused(*argv):
        with pytest.raises(SystemExit) as stop:
            main(["evaluate", "--policy", str(out), *argv])
        err = capsys.readouterr().err
        assert stop.value.code == 1 and err.count("\n") == 1, err
        return err

    assert "trained on the path file ellipse.csv" in refused() and "--trajectory ellipse.csv" in refused()
    path.write_text(path.read_text().replace("0.13,", "0.131,", 1))
    assert "ellipse.csv is not the path file the policy was trained on" in refused("--trajectory", str(path))


@needs_sb3
def test_a_train_refused_before_training_leaves_no_run_directory(tmp_path, capsys):
    from puma_env.cli import main

    out = tmp_path / "never"
    with pytest.raises(SystemExit) as stop:
        main(["train", "--trajectory", str(_tool_csv(tmp_path / "p.csv")), "--base-gains", str(tmp_path / "no.json"),
              "--timesteps", "256", "--quiet", "--out", str(out)])
    assert stop.value.code == 1 and "gains must be" in capsys.readouterr().err
    assert not out.exists()
