"""Tuning the PUMA's gains: improvement on the circle, thread independence, resume after a kill, commands."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from killed_run import assert_resumed_as_uninterrupted, kill_after

from puma_env.episodes.engine import Episode
from puma_env.episodes.gains import untuned_gains
from puma_env.reproduction.tuning import ITSEObjective, read_run, search_box, tune
from tuners import METHODS, CheckpointMismatch, IterationRecord, Result, minimize
from tuners.peers import PEERS

SHORT = 1.0
"""Episode length of the improvement test, s: the circle's first second, its start's step and the first arc."""


@pytest.mark.parametrize("method", [m for m in METHODS if m not in PEERS])
def test_every_method_improves_on_the_untuned_gains_within_600_episodes(method):
    run = tune(method, "circle", seed=0, max_evals=600, quiet=True, duration=SHORT)
    assert run.result.nfev <= 600
    assert run.result.fun < Episode(trajectory="circle", duration=SHORT).run(untuned_gains()).itse[0]
    assert run.scenarios["circle"].itse[0] == pytest.approx(run.result.fun, rel=1e-12)


def test_tuning_is_bit_identical_at_any_thread_count():
    one = tune("ga", "circle", seed=5, generations=3, quiet=True, nthread=1, duration=1.0)
    two = tune("ga", "circle", seed=5, generations=3, quiet=True, nthread=2, duration=1.0)
    np.testing.assert_array_equal(one.result.x, two.result.x)
    assert [h.best for h in one.result.history] == [h.best for h in two.result.history]


_KILLABLE = """
import sys, numpy as np
from puma_env.episodes.engine import Episode
from puma_env.reproduction.tuning import ITSEObjective, search_box
from puma_env.episodes.gains import untuned_gains
from tuners import minimize
method, checkpoint = sys.argv[1], sys.argv[2]
objective = ITSEObjective(Episode(trajectory="circle", duration=0.6))
minimize(method, objective, search_box(), seed=11, x0=untuned_gains(), max_evals=1200, checkpoint=checkpoint)
"""


@pytest.mark.parametrize("method", ["ga-gps", "sa", "cma", "de"])
def test_a_killed_run_resumes_to_the_identical_result(method, tmp_path):
    checkpoint = tmp_path / "checkpoint.jsonl"
    done_before_kill = kill_after([sys.executable, "-c", _KILLABLE, method, str(checkpoint)], checkpoint, 3)

    objective = ITSEObjective(Episode(trajectory="circle", duration=0.6))
    calls = []

    def counted(gains):
        calls.append(len(gains))
        return objective(gains)

    resumed = minimize(method, counted, search_box(), seed=11, x0=untuned_gains(), max_evals=1200,
                       checkpoint=checkpoint, resume=True)
    uninterrupted = minimize(method, objective, search_box(), seed=11, x0=untuned_gains(), max_evals=1200)
    assert_resumed_as_uninterrupted(resumed, uninterrupted, calls, done_before_kill)


def test_resume_refuses_another_problems_checkpoint(tmp_path):
    tune("gps", "circle", seed=0, max_evals=40, out=tmp_path, quiet=True, duration=0.3)
    with pytest.raises(CheckpointMismatch):
        tune("gps", "butterfly", seed=0, max_evals=40, out=tmp_path, resume=True, quiet=True, duration=0.3)


def test_tune_and_evaluate_commands_write_and_read_the_run(tmp_path):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    out = tmp_path / "run"
    done = subprocess.run([sys.executable, "-m", "puma_env.cli", "tune", "--method", "ga", "--generations", "2",
                           "--seed", "3", "--out", str(out)], capture_output=True, text=True, env=env, check=True)
    assert "ga it    2" in done.stderr, "progress lines: one per generation"
    summary = json.loads((out / "gains.json").read_text())
    assert len(summary["gains"]) == 18 and summary["method"] == "ga" and summary["seed"] == 3
    assert set(summary["scenarios"]) == {"circle", "circle+D", "butterfly", "butterfly+D"}
    history = (out / "history.csv").read_text().splitlines()
    assert history[0].startswith("iteration,nfev,best_itse,mean_itse") and len(history) == 3
    assert (out / "convergence.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    quiet = subprocess.run([sys.executable, "-m", "puma_env.cli", "tune", "--method", "ga", "--generations", "2",
                            "--seed", "3", "--out", str(tmp_path / "q"), "--quiet"],
                           capture_output=True, text=True, env=env, check=True)
    assert quiet.stderr == ""
    shown = subprocess.run([sys.executable, "-m", "puma_env.cli", "evaluate", "--gains", str(out / "gains.json"),
                            "--trajectory", "circle", "--no-disturbance"],
                           capture_output=True, text=True, env=env, check=True)
    itse = float(shown.stdout.splitlines()[2].split()[1])
    assert itse == pytest.approx(summary["scenarios"]["circle"]["itse"], rel=1e-5)


def test_evaluate_command_rejects_unknown_gains():
    bad = subprocess.run([sys.executable, "-m", "puma_env.cli", "evaluate", "--gains", "nonsense"],
                         capture_output=True, text=True)
    assert bad.returncode == 1
    assert "gains must be 'untuned', 'tuned', 'table1' or an existing gains.json file" in bad.stderr


def test_a_result_round_trips_exactly_through_json():
    history = [IterationRecord(1, 60, math.inf, math.nan, 0.1 + 0.2), IterationRecord(2, 117, 1 / 3, 2 / 3, 1e-300)]
    result = Result(np.array([0.1 + 0.2, 1e300, -5e-324, 2 / 3]), 1 / 3, 117, 2, history, math.pi,
                    "iteration budget exhausted", "ga-gps", 7, {"switch_iteration": 1})
    text = json.dumps(result.to_dict(), allow_nan=False)  # strict JSON: inf and NaN as strings
    back = Result.from_dict(json.loads(text))
    assert back.x.tobytes() == result.x.tobytes()
    assert (back.fun, back.nfev, back.nit, back.wall_time, back.message, back.method, back.seed, back.extra) == \
        (1 / 3, 117, 2, math.pi, "iteration budget exhausted", "ga-gps", 7, {"switch_iteration": 1})
    assert back.history[0].best == math.inf and math.isnan(back.history[0].mean)
    assert back.history[0].wall_time == 0.30000000000000004 and back.history[1] == history[1]


def test_a_tuned_runs_gains_json_reads_back_as_its_result(tmp_path):
    run = tune("gps", "circle", seed=0, max_evals=40, out=tmp_path, quiet=True, duration=0.3)
    back = read_run(tmp_path)
    assert back.x.tobytes() == run.result.x.tobytes() and back.fun == run.result.fun
    assert [(h.nfev, h.best, h.mean) for h in back.history] == [(h.nfev, h.best, h.mean) for h in run.result.history]
    summary = json.loads((tmp_path / "gains.json").read_text())
    assert summary["gains"] == list(run.result.x) and summary["itse"] == run.result.fun
    assert (summary["preset"], summary["feedforward"]) == ("paper", None)
    header = (tmp_path / "history.csv").read_text().splitlines()[0].split(",")
    assert header[1:3] == ["nfev", "best_itse"]


def test_gains_json_names_the_preset_and_feedforward_its_scores_were_taken_under(tmp_path):
    """Gains tuned with the feedforward score differently without it: the file must say which it was."""
    run = tune("gps", "circle", seed=0, max_evals=6, out=tmp_path, quiet=True, duration=0.3, preset="hardware",
               feedforward="inverse_dynamics")
    summary = json.loads((tmp_path / "gains.json").read_text())
    assert (summary["preset"], summary["feedforward"]) == ("hardware", "inverse_dynamics")
    with Episode(trajectory="circle", duration=0.3, preset="hardware", feedforward="inverse_dynamics") as episode:
        assert summary["itse"] == float(episode.run(run.result.x).itse[0])


_IMPORT_AND_DRAW = """
import sys, matplotlib
import puma_env.reproduction.tuning, puma_env.reproduction.reproduce, puma_env.reproduction.report
from puma_env.reproduction.figures import convergence_plot
from tuners import IterationRecord, Result
history = [IterationRecord(i, 10 * i, 1.0 / i, 2.0 / i, 0.1 * i) for i in range(1, 5)]
convergence_plot(Result([1.0], 0.25, 40, 4, history, 0.4, "done", "ga", 0), sys.argv[1])
print(matplotlib.get_backend(), "matplotlib.pyplot" in sys.modules)
"""


def test_importing_and_drawing_leave_the_users_matplotlib_backend_alone(tmp_path):
    done = subprocess.run([sys.executable, "-c", _IMPORT_AND_DRAW, str(tmp_path / "c.png")], capture_output=True,
                          text=True, env={**os.environ, "MPLBACKEND": "svg"}, check=True)
    assert done.stdout.split() == ["svg", "False"]
    assert (tmp_path / "c.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_computed_torque_has_no_ms_bound_so_every_method_tunes_it_under_the_hardware_preset():
    from puma_env.episodes.controllers import untuned_gains as controller_gains
    from puma_env.reproduction.tuning import ms_constraint

    hardware = {"trajectory": "circle", "preset": "hardware", "duration": 0.2}
    with Episode(**hardware) as pid, Episode(controller="computed_torque", **hardware) as ct:
        assert ms_constraint(pid) is not None, "the PID's loop has the hardware preset's bound"
        assert ms_constraint(ct) is None
        gains = np.tile(controller_gains("computed_torque", "hardware"), (3, 1)) * [[1.0], [3.0], [0.3]]
        assert np.all(ct.run(gains).violation == 0.0), "the episode's own word: no bound"
    for method in [m for m in METHODS if m not in (*PEERS, "migo")]:
        run = tune(method, seed=0, max_evals=30, generations=2, quiet=True, controller="computed_torque", **hardware)
        assert run.result.x.shape == (12,) and math.isfinite(run.result.fun), method
    with pytest.raises(ValueError, match="migo designs on a model of the loops"):  # the PID's loops, not these
        tune("migo", quiet=True, controller="computed_torque", **hardware)
