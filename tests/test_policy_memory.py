"""Policies with memory: stacked observations (`history`) and the recurrent PPO, saved without pickle, scored
alike by SB3 and by the plain NumPy forward pass (`puma_env.envs.numpy_policy`)."""

import importlib.util
import json
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from torch_threads import one_torch_thread  # noqa: F401  (autouse: one torch thread per test)

import puma_env  # noqa: F401  (registers Puma560Track-v0)
from puma_env.episodes.tracking import OBS_SIZE

needs_sb3 = pytest.mark.skipif(importlib.util.find_spec("stable_baselines3") is None
                               or importlib.util.find_spec("sb3_contrib") is None,
                               reason="the 'rl' extra is not installed (pip install torch==2.13.0, then "
                                      "pip install -e '.[rl]')")
SHORT = {"duration": 0.3}
"""30 control steps per episode: one PPO rollout (16 arms x 256 steps) crosses many episode starts."""
NO_SB3 = ("import json, sys\n"
          "sys.modules.update({name: None for name in ('torch', 'stable_baselines3', 'sb3_contrib')})\n"
          "from puma_env.envs.numpy_policy import NumpyPolicy\n"
          "print(json.dumps(NumpyPolicy(sys.argv[1]).score()))\n")
"""A NumPy-only score in a process where importing torch, SB3 or sb3-contrib fails."""


def _actions(n, size, steps, seed=0):
    return np.random.default_rng(seed).uniform(-0.5, 0.5, (steps, n, size)).astype(np.float32)


def test_a_stacked_observation_is_the_window_of_the_single_observations_filled_at_each_start():
    """Reference: the same arms with history 1, their observations windowed by hand."""
    k, n, steps = 4, 3, 40  # 40 steps cross the 30-step episodes' end: the autoreset refills the window
    plain = gym.make_vec("Puma560Track-v0", num_envs=n, vectorization_mode="vector_entry_point",
                         action_mode="residual", **SHORT)
    stacked = gym.make_vec("Puma560Track-v0", num_envs=n, vectorization_mode="vector_entry_point",
                           action_mode="residual", history=k, **SHORT)
    assert stacked.single_observation_space.shape == (k * OBS_SIZE,)
    seen, _ = plain.reset(seed=0)
    got, _ = stacked.reset(seed=0)
    window = [seen] * k
    np.testing.assert_array_equal(got, np.concatenate(window, axis=1))
    ends = 0
    for a in _actions(n, 6, steps):
        seen, reward, *_ = plain.step(a)
        got, reward_k, *_ = stacked.step(a)
        restarted = np.flatnonzero(np.isclose(seen[:, -1], 0.0))  # the phase t/duration is 0 at a start
        window = [*window[1:], seen]
        for i in restarted:
            for slot in window:
                slot[i] = seen[i]
        ends += restarted.size
        np.testing.assert_array_equal(got, np.concatenate(window, axis=1))
        np.testing.assert_array_equal(reward_k, reward)
    assert ends == n, "every arm restarted once within the steps"
    plain.close()
    stacked.close()


@needs_sb3
def test_the_sb3_adapter_stacks_alike_and_its_terminal_observation_is_the_last_window():
    from puma_env.envs.sb3 import Puma560SB3VecEnv

    k, n = 3, 2
    plain = Puma560SB3VecEnv(n, nthread=1, action_mode="residual", **SHORT)
    stacked = Puma560SB3VecEnv(n, nthread=1, action_mode="residual", history=k, **SHORT)
    window = [plain.reset()] * k
    np.testing.assert_array_equal(stacked.reset(), np.concatenate(window, axis=1))
    ends = 0
    for a in _actions(n, 6, 35):
        seen, _, done, infos = plain.step(a)
        got, _, done_k, infos_k = stacked.step(a)
        np.testing.assert_array_equal(done_k, done)
        ends += done.sum()
        ended = [info.get("terminal_observation", s) for info, s in zip(infos, seen, strict=True)]
        last = [*window[1:], np.stack(ended)]
        for i in np.flatnonzero(done):
            np.testing.assert_array_equal(infos_k[i]["terminal_observation"], np.concatenate(last, axis=1)[i])
        window = [np.where(done[:, None], seen, w) for w in last[:-1]] + [seen]
        np.testing.assert_array_equal(got, np.concatenate(window, axis=1))
    assert ends == n, "the 30th step ended both episodes"
    plain.close()
    stacked.close()


@pytest.mark.parametrize("bad", [0, -2, 2.5, True, "4", None])
def test_a_history_that_is_not_a_positive_integer_is_refused_naming_it(bad):
    with pytest.raises(ValueError, match=rf"history must be a positive integer .*got {bad!r}"):
        gym.make("Puma560Track-v0", history=bad)


def test_train_refuses_a_bad_history_or_torch_threads_before_touching_the_run_directory(tmp_path):
    from puma_env.envs.train import train

    with pytest.raises(ValueError, match=r"history must be a positive integer .*got 0"):
        train("ppo", out=tmp_path / "run", history=0)
    with pytest.raises(ValueError, match=r"torch_threads must be a positive integer, got 1\.5"):
        train("ppo", out=tmp_path / "run", torch_threads=1.5)
    assert not (tmp_path / "run").exists()
    done = subprocess.run([sys.executable, "-m", "puma_env.cli", "train", "--history", "0", "--out",
                           str(tmp_path / "cli")], capture_output=True, text=True)
    assert done.returncode != 0 and "--history" in done.stderr and "must be a positive integer, got 0" in done.stderr
    assert not (tmp_path / "cli").exists()


def _saved_without_pickle(out):
    for name in ("policy.npz", "obs_rms.npz"):
        assert zipfile.is_zipfile(out / name)
        with np.load(out / name, allow_pickle=False) as f:  # raises if an object array (a pickle) is inside
            assert f.files


def _numpy_score_without_sb3(out):
    done = subprocess.run([sys.executable, "-c", NO_SB3, str(out)], capture_output=True, text=True, check=True)
    return json.loads(done.stdout)


def _evaluate_command(out):
    shown = subprocess.run([sys.executable, "-m", "puma_env.cli", "evaluate", "--policy", str(out)],
                           capture_output=True, text=True, check=True)
    return shown.stdout


@needs_sb3
def test_a_history_4_policy_saves_loads_and_scores_the_same_in_numpy_without_sb3_as_in_evaluate(tmp_path):
    from puma_env.envs.numpy_policy import NumpyPolicy
    from puma_env.envs.saved_policy import load_policy
    from puma_env.envs.train import train

    out = tmp_path / "h4"
    summary = train("ppo", "residual", 4096, out=out, eval_freq=4096, quiet=True, history=4, seed=1, torch_threads=2,
                    **SHORT)
    _saved_without_pickle(out)
    settings = json.loads((out / "policy.json").read_text())
    assert settings["env_options"]["history"] == 4 and summary["env_options"]["history"] == 4
    assert settings["torch_threads"] == summary["torch_threads"] == 2, "the run's threads, not the default's"
    policy = load_policy(out)
    assert policy.obs_rms["mean"].shape == (4 * OBS_SIZE,)
    trained = summary["scores"]["ppo policy (residual)"]
    assert policy.score()["itse"] == trained["itse"]
    assert trained["itse"] != summary["scores"]["base PID (tuned)"]["itse"], "one update moved the policy"
    # The forward pass itself: NumPy's actions are SB3's, to float32 rounding, on observations about the data's.
    rms = policy.obs_rms
    obs = np.random.default_rng(0).normal(size=(64, 4 * OBS_SIZE)) * np.sqrt(rms["var"]) + rms["mean"]
    mine = NumpyPolicy(out).act(obs)[0]
    np.testing.assert_allclose(mine, policy.predict(obs), rtol=0, atol=1e-6)
    assert np.abs(mine).max() > 1e-4, "actions away from zero, so the comparison checks the weights"
    numpy_score = _numpy_score_without_sb3(out)
    assert numpy_score["itse"] == pytest.approx(trained["itse"], rel=1e-9)
    assert f"{numpy_score['itse']:.6g}" in _evaluate_command(out)


@needs_sb3
def test_a_recurrent_ppo_policy_carries_its_lstm_state_saves_without_pickle_resumes_and_scores_the_same_in_numpy(
        tmp_path):
    from puma_env.envs.numpy_policy import NumpyPolicy
    from puma_env.envs.policy_files import latest_checkpoint
    from puma_env.envs.saved_policy import load_policy
    from puma_env.envs.train import train

    out = tmp_path / "lstm"
    train("recurrent-ppo", "residual", 4096, out=out, eval_freq=4096, quiet=True, **SHORT)
    _saved_without_pickle(out)
    with np.load(out / "policy.npz", allow_pickle=False) as f:
        assert {"lstm_actor.weight_ih_l0", "lstm_actor.weight_hh_l0", "lstm_critic.weight_hh_l0"} <= set(f.files)
    summary = train("recurrent-ppo", "residual", 8192, out=out, eval_freq=4096, quiet=True, resume=True, **SHORT)
    assert latest_checkpoint(out / "checkpoint")[1] == 8192
    trained = summary["scores"]["recurrent-ppo policy (residual)"]
    policy = load_policy(out)
    assert policy.score()["itse"] == trained["itse"]

    # Step by step: SB3's recurrent predict with its state carried, and reset by an episode start, against NumPy's.
    mine = NumpyPolicy(out)
    rms = policy.obs_rms
    obs = np.random.default_rng(1).normal(size=(12, 2, OBS_SIZE)) * np.sqrt(rms["var"]) + rms["mean"]
    starts = np.zeros((12, 2), bool)
    starts[0] = True
    starts[7, 1] = True
    theirs_state, my_state, stateless = None, None, []
    for o, start in zip(obs, starts, strict=True):
        theirs, theirs_state = policy.model.predict(policy.normalize(o), state=theirs_state, episode_start=start,
                                                    deterministic=True)
        action, my_state = mine.act(o, my_state, start)
        np.testing.assert_allclose(action, theirs, rtol=0, atol=1e-6)
        stateless.append(mine.act(o, None, np.ones(2, bool))[0])
    assert np.abs(np.array(stateless[1:]) - action).max() > 0, "the state changes the actions"

    numpy_score = _numpy_score_without_sb3(out)
    assert numpy_score["itse"] == pytest.approx(trained["itse"], rel=1e-9)
    assert f"{numpy_score['itse']:.6g}" in _evaluate_command(out)


def _study():
    spec = importlib.util.spec_from_file_location("rl_study", Path(__file__).parents[1] / "benchmarks/rl_study.py")
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    return study


def test_the_study_runs_its_model_error_setting_per_algorithm_and_history_with_the_env_options_passed_through():
    import argparse

    study = _study()
    parser_args = ["--presets", "hardware", "--seeds", "2", "--ff-algos", "ppo", "recurrent-ppo", "--history", "1",
                   "4", "--observers", "none", "dob:30", "--env-option", "initial_noise=0.01"]
    captured = {}

    def run(args):
        captured["args"] = args
        return Path("REPORT.md")

    real = study.study
    study.study = run
    try:
        study.main([*parser_args, "--quiet"])
    finally:
        study.study = real
    args = captured["args"]
    assert args.env_options == {"initial_noise": 0.01} and args.observers == ["none", "dob:30"]
    specs = study._model_error_specs(args, {"hardware": "sac"})
    modes = ["residual+ff+initial_noise=0.01", "residual+ff+h4+initial_noise=0.01",
             "residual+ff+initial_noise=0.01+observer=dob:30", "residual+ff+h4+initial_noise=0.01+observer=dob:30"]
    assert specs == [("hardware", algo, mode, seed) for algo in ("ppo", "recurrent-ppo") for mode in modes
                     if algo == "ppo" or "+h4" not in mode for seed in (0, 1)], "an LSTM runs at history 1 only"
    assert study._variant(modes[3]) == ("residual+ff", 4, {"initial_noise": 0.01, "observer": "dob:30"})
    assert study._variant("residual+ff") == ("residual+ff", 1, {})
    assert study._variant("gains") == ("gains", 1, {})
    assert study._base_of(modes[2]) == "tuned PID + feedforward + initial_noise=0.01 + observer=dob:30"
    assert study._slug(modes[3]) == "residual-ff-h4-initial_noise-0.01-observer-dob-30"
    assert study._goal(modes[3]) == study.OBSERVER_TARGET and study._goal(modes[1]) == 1 - study.TARGET_GAIN
    assert study._model_error_specs(argparse.Namespace(presets=["paper"], ff_algos=None, history=[1], env_options={},
                                                       observers=["none"], seeds=1), {"paper": "td3"}) == [
        ("paper", "td3", "residual+ff", 0)]


def test_an_observer_run_of_the_study_starts_from_the_gains_tuned_with_the_observer(tmp_path):
    from puma_env.episodes.gains import tuned_gains_file

    study = _study()
    plain = study.study_base(tmp_path, "hardware", "residual+ff+h4")
    observed = study.study_base(tmp_path, "hardware", "residual+ff+h4+observer=dob")
    assert plain.name == "base_gains_hardware.json" and observed.name == "base_gains_hardware-dob.json"
    assert json.loads(observed.read_text()) == json.loads(tuned_gains_file("hardware", observer=True).read_text())
    assert json.loads(plain.read_text())["gains"] != json.loads(observed.read_text())["gains"]


@pytest.mark.parametrize(("flag", "value", "message"), [("--history", "0", "must be a positive integer"),
                                                        ("--env-option", "observer", "must be KEY=VALUE"),
                                                        ("--env-option", "a=1+2", "without '+'"),
                                                        ("--env-option", "observer=dob", "set by --observers"),
                                                        ("--observers", "oracle", "must be 'none', 'dob'"),
                                                        ("--observers", "dob:-1", "must be 'none', 'dob'")])
def test_the_study_refuses_a_bad_history_or_env_option_naming_it(flag, value, message, capsys):
    with pytest.raises(SystemExit):
        _study().main([flag, value])
    err = capsys.readouterr().err
    assert message in err and repr(value) in err


@needs_sb3
@pytest.mark.parametrize("name", ["paper-td3-residual", "hardware-ppo-residual"])
def test_the_committed_policies_act_in_numpy_as_in_sb3_and_score_alike_on_the_true_state(name):
    """The actions agree to float32 rounding; the paper preset's episode (true state) scores alike to rounding.
    Under the hardware preset the encoder's grid can turn a rounding difference into a count, so only the
    actions are compared there (see `numpy_policy`)."""
    from puma_env.envs.numpy_policy import NumpyPolicy
    from puma_env.envs.saved_policy import load_policy

    directory = Path(__file__).parents[1] / "docs" / "results" / "rl" / "policies" / name
    theirs, mine = load_policy(directory), NumpyPolicy(directory)
    rms = theirs.obs_rms
    obs = np.random.default_rng(2).normal(size=(256, OBS_SIZE)) * np.sqrt(rms["var"]) + rms["mean"]
    expected = theirs.predict(obs)
    assert np.abs(expected).max() > 0.01
    np.testing.assert_allclose(mine.act(obs)[0], expected, rtol=0, atol=2e-6)
    if theirs.env_options["preset"] == "paper":
        assert mine.score()["itse"] == pytest.approx(theirs.score()["itse"], rel=1e-6)


REPORTED_SCORE = re.compile(r"`puma560 evaluate --policy docs/results/rl/policies/(\S+)` scores it: ITSE (\S+) "
                            r"against its base's (\S+?)\.?$")


def _reported_scores():
    report = (Path(__file__).parents[1] / "docs/results/rl/REPORT.md").read_text()
    return [match.groups() for line in report.splitlines() if (match := REPORTED_SCORE.search(line))]


def test_the_report_quotes_a_score_for_every_committed_hardware_policy():
    quoted = {name for name, _, _ in _reported_scores()}
    committed = {p.name for p in (Path(__file__).parents[1] / "docs/results/rl/policies").iterdir()
                 if p.name.startswith("hardware-")}
    assert committed and committed <= quoted, f"committed without a quoted score: {sorted(committed - quoted)}"


@needs_sb3
@pytest.mark.parametrize(("name", "itse", "base_itse"), _reported_scores())
def test_a_committed_policy_scores_what_the_report_says(name, itse, base_itse):
    """`evaluate --policy` of each committed policy of the study (its SavedPolicy.compare: the policy, then
    its base) prints the two figures the report quotes, to the six digits it shows."""
    from puma_env.envs.saved_policy import load_policy

    scores = list(load_policy(Path(__file__).parents[1] / "docs/results/rl/policies" / name).compare().values())
    assert f"{scores[0]['itse']:.6g}" == itse
    assert f"{scores[1]['itse']:.6g}" == base_itse
