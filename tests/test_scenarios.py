"""Scenarios from the command line: a user's CSV path in both forms, the scenario flags, `--option`, what a run
records of its scenario, and every bad input of a path file named in one line."""

import json
import math

import numpy as np
import pytest

import puma_env
from puma_env import cli
from puma_env.episodes.path_files import read_path_file
from puma_env.episodes.trajectories import joint_reference
from puma_env.model import params
from puma_env.model.kinematics import fkine

SECONDS = 0.4


def _tool_path(t):
    """An ellipse in a tilted plane that no test or path of the project uses, m."""
    return np.column_stack([0.38 + 0.05 * np.cos(3 * t), 0.17 + 0.04 * np.sin(3 * t), 0.13 + 0.02 * np.sin(t)])


def _write(path, header, rows):
    path.write_text(",".join(header) + "\n" + "\n".join(",".join(repr(float(v)) for v in row) for row in rows) + "\n")
    return path


@pytest.fixture(scope="module")
def paths(tmp_path_factory):
    root = tmp_path_factory.mktemp("paths")
    t = np.arange(round(SECONDS / params.TIMESTEP) + 1) * params.TIMESTEP
    tool = _write(root / "tool.csv", ("t", "x", "y", "z"), np.column_stack([t, _tool_path(t)]))
    q = joint_reference(_tool_path, duration=SECONDS).q
    joints = _write(root / "joints.csv", ("t", *(f"q{j}" for j in range(1, 7))), np.column_stack([t, q]))
    coarse_t = np.linspace(0, SECONDS, 41)
    coarse = _write(root / "coarse.csv", ("t", "x", "y", "z"), np.column_stack([coarse_t, _tool_path(coarse_t)]))
    return {"tool": tool, "joints": joints, "coarse": coarse, "root": root}


def test_tool_and_joint_forms_of_one_path_score_the_same(paths):
    gains = puma_env.untuned_gains("hardware")
    scores = [puma_env.evaluate(gains, read_path_file(paths[form]), preset="hardware").itse[0]
              for form in ("tool", "joints")]
    assert scores[0] == pytest.approx(scores[1], rel=1e-9)
    reference = joint_reference(read_path_file(paths["joints"]))
    np.testing.assert_allclose(reference.position, fkine(reference.q)[:, :3, 3])


def test_a_coarse_path_is_resampled_by_a_spline_through_its_rows(paths):
    resampled = read_path_file(paths["coarse"])
    assert resampled.samples.shape == (round(SECONDS / params.TIMESTEP) + 1, 3)
    t = np.arange(len(resampled.samples)) * params.TIMESTEP
    np.testing.assert_allclose(resampled.samples[::10], _tool_path(t[::10]), atol=1e-12)  # the rows themselves
    np.testing.assert_allclose(resampled.samples, _tool_path(t), atol=2e-6)  # a cubic between 10 ms rows


def _run(capsys, *argv):
    with pytest.raises(SystemExit) as stop:
        cli.main([str(a) for a in argv])
    out = capsys.readouterr()
    return stop.value.code, out.out, out.err


def test_tune_on_a_csv_path_with_a_payload_records_its_scenario_and_evaluate_scores_it(paths, capsys, tmp_path):
    out = tmp_path / "run"
    assert cli.main(["tune", "--method", "per-joint", "--preset", "hardware", "--payload", "2.5", "--trajectory",
                     str(paths["tool"]), "--max-evals", "12", "--out", str(out), "--quiet"]) == 0
    recorded = json.loads((out / "gains.json").read_text())
    analysis = json.loads((out / "analysis.json").read_text())
    assert analysis["scenario"]["payload"] == 2.5 and len(analysis["joints"]) == 6
    assert recorded["trajectory"] == "tool.csv"
    assert recorded["scenario"]["payload"] == 2.5
    assert recorded["scenario"]["trajectory"]["file"] == "tool.csv" and len(recorded["scenario"]["trajectory"]
                                                                            ["sha256"]) == 64
    gains = np.array(recorded["gains"])
    expected = puma_env.evaluate(gains, read_path_file(paths["tool"]), preset="hardware", payload=2.5).itse[0]
    assert recorded["itse"] == pytest.approx(expected, rel=1e-12)
    capsys.readouterr()
    assert cli.main(["evaluate", "--gains", str(out / "gains.json"), "--preset", "hardware", "--payload", "2.5",
                     "--trajectory", str(paths["tool"]), "--no-disturbance"]) == 0
    printed = capsys.readouterr()
    row = next(line for line in printed.out.splitlines() if line.startswith("tool.csv"))
    assert float(row.split()[1]) == pytest.approx(expected, rel=1e-5)
    assert "warning" not in printed.err
    assert cli.main(["evaluate", "--gains", str(out / "gains.json"), "--trajectory", "circle",
                     "--no-disturbance", "--duration", "0.05"]) == 0
    warned = capsys.readouterr().err
    assert "tuned with preset hardware, scored here with preset paper" in warned
    assert "tuned with payload 2.5, scored here with payload (default)" in warned


def test_option_reads_each_field_by_its_type(capsys):
    done = puma_env.evaluate(puma_env.untuned_gains(), "circle", duration=0.05, voltage_limit=20.0,
                             coulomb=False, initial_q=np.full(6, 0.1)).itse[0]
    assert cli.main(["evaluate", "--gains", "untuned", "--trajectory", "circle", "--no-disturbance",
                     "--duration", "0.05", "--option", "voltage_limit=20", "--option", "coulomb=false",
                     "--option", "initial_q=0.1,0.1,0.1,0.1,0.1,0.1"]) == 0
    row = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("circle"))
    assert float(row.split()[1]) == pytest.approx(done, rel=1e-5)


@pytest.mark.parametrize(("content", "message"), [
    ("t,x,y\n0,0.4,0.2\n", "missing column z"),
    ("t,x,y,z,w\n0,0.4,0.2,0.1,1\n", "unknown column w"),
    ("t,x,y,z\n0,0.4,0.2,0.13\n0.01,0.4,abc,0.13\n", "row 2, column y: 'abc' is not a number"),
    ("t,x,y,z\n0,0.4,0.2,0.13\n0.01,0.4,nan,0.13\n", "row 2, column y: 'nan' is not finite"),
    ("t,x,y,z\n0.1,0.4,0.2,0.13\n0.2,0.4,0.2,0.13\n", "row 1, column t: the times must start at 0 s"),
    ("t,x,y,z\n0,0.4,0.2,0.13\n0.02,0.4,0.2,0.13\n0.01,0.4,0.2,0.13\n", "row 3, column t: the times must increase"),
    ("t,x,y,z\n0,0.4,0.2,0.13\n0.01,3.0,0.2,0.13\n", "row 2: the tool position [3.0, 0.2, 0.13] m is unreachable"),
    ("t,x,y,z\n0,0.4,0.2,0.13\n", "at least 2 rows"),
    ("t,x,y,z\n0,0.4,0.2\n", "row 1 has 3 cells, the header 4"),
    ("", "the path file is empty"),
    ("t,q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0,0\n0.01,0,4.5,0,0,0,0\n", "row 2, column q2: 4.5 rad lies outside"),
    ("t,q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0,0\n0.002,0.5,0,0,0,0,0\n", "the path is too fast at t = 0.001 s: joint 1"),
], ids=lambda x: x if len(x) < 30 else None)
def test_bad_path_files_are_refused_naming_the_row_and_column(tmp_path, capsys, content, message):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(ValueError, match=None) as err:
        read_path_file(path)
    assert message in str(err.value) and "bad.csv" in str(err.value)
    code, _, err_text = _run(capsys, "tune", "--method", "ga", "--trajectory", path, "--out", tmp_path / "r")
    assert code == 1 and message in err_text and "Traceback" not in err_text
    assert not (tmp_path / "r").exists(), "nothing is written for a bad path"


@pytest.mark.parametrize(("argv", "message"), [
    (["--payload", "-1"], "argument --payload: must be a finite number at least 0, got '-1'"),
    (["--payload", "nan"], "argument --payload: must be a finite number at least 0"),
    (["--mass-scale", "0"], "argument --mass-scale: must be a finite number above 0"),
    (["--friction-scale", "x"], "argument --friction-scale: must be a number, got 'x'"),
    (["--duration", "-2"], "argument --duration: must be a finite number above 0"),
    (["--option", "voltage_limit"], "argument --option: takes KEY=VALUE"),
    (["--option", "colour=red"], "argument --option: unknown key 'colour'; allowed: friction"),
    (["--option", "payload=2"], "argument --option: unknown key 'payload'; use --payload"),
    (["--option", "coulomb=maybe"], "argument --option: coulomb=maybe: expected true or false"),
    (["--option", "voltage_limit=abc"], "argument --option: voltage_limit=abc: expected a number or none"),
    (["--trajectory", "square"], "argument --trajectory: must be one of circle, butterfly or a CSV file"),
    (["--trajectory", "missing.csv"], "cannot read the path file"),
])
def test_bad_scenario_flags_are_refused_in_one_line(capsys, argv, message):
    code, _, err = _run(capsys, "tune", "--method", "ga", *argv)
    assert code in (1, 2) and message in err and "Traceback" not in err


def test_analyze_prints_and_writes_every_figure(capsys, tmp_path):
    assert cli.main(["analyze", "--gains", "tuned", "--preset", "hardware", "--duration", "0.1", "--json",
                     str(tmp_path / "a.json"), "--plots", str(tmp_path / "plots")]) == 0
    printed = capsys.readouterr().out
    document = json.loads((tmp_path / "a.json").read_text())
    assert [j["joint"] for j in document["joints"]] == [1, 2, 3, 4, 5, 6]
    for key in ("ms", "mt", "gain_margin", "phase_margin_deg", "gain_crossover_rad_s", "bandwidth_rad_s",
                "rise_time_s", "overshoot", "settling_time_s", "peak_voltage", "rms_voltage", "peak_current",
                "saturation_fraction", "energy_j", "noise_gain"):
        assert key in printed
        assert all(isinstance(j[key], float) and math.isfinite(j[key]) for j in document["joints"]), key
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == ["effort.png",
                                                                       *(f"joint{j}.png" for j in range(1, 7))]


@pytest.fixture(scope="module")
def payloads():
    from puma_env.episodes.engine import Episode

    return [Episode(trajectory="circle", duration=0.3, preset="hardware", payload=p) for p in (0.0, 2.5)]


def test_the_objective_over_several_scenarios_keeps_the_block_and_residual_structure(payloads):
    from puma_env.reproduction.tuning import ITSEObjective

    rng = np.random.default_rng(4)
    gains = puma_env.untuned_gains("hardware") * 1.6 ** rng.uniform(-1, 1, size=(5, 18))
    alone = np.stack([ITSEObjective(e)(gains) for e in payloads])
    assert np.all(alone < 1e3), "the test's gain sets must be feasible on both arms"
    total = ITSEObjective(payloads)(gains)
    np.testing.assert_allclose(total, alone.sum(axis=0), rtol=1e-15)
    np.testing.assert_array_equal(ITSEObjective(payloads, robust="worst")(gains), alone.max(axis=0))
    for robust, expected in (("sum", alone.sum(axis=0)), ("worst", alone.max(axis=0))):
        blocks = ITSEObjective(payloads, per_joint=True, robust=robust)(gains)
        np.testing.assert_allclose(blocks.sum(axis=1), expected, rtol=1e-12)
        residuals = ITSEObjective(payloads, residuals=True, robust=robust)(gains)
        np.testing.assert_allclose(np.sum(residuals**2, axis=1), expected, rtol=1e-9)
    with pytest.raises(ValueError, match="robust must be one of sum, worst, got 'mean'"):
        ITSEObjective(payloads, robust="mean")


def test_every_scenarios_ms_bound_holds(payloads):
    from puma_env.reproduction.tuning import ms_constraint

    gains = np.stack([load_tuned("hardware"), puma_env.untuned_gains("hardware")])
    each = [ms_constraint(e)(gains) for e in payloads]
    np.testing.assert_array_equal(ms_constraint(payloads)(gains), np.maximum(*each))
    assert np.any(each[1][0] > 0) and np.all(each[0][0] <= 0), "the shipped gains keep the bound at 0 kg only"


def load_tuned(preset):
    from puma_env.episodes.gains import tuned_gains

    return tuned_gains(preset)


def test_tune_over_a_scenario_set_records_it_and_scores_the_sum(capsys, tmp_path):
    out = tmp_path / "set"
    assert cli.main(["tune", "--method", "per-joint", "--preset", "hardware", "--duration", "0.3", "--scenario",
                     "payload=0", "--scenario", "payload=2.5 friction_scale=1.2", "--max-evals", "12", "--out",
                     str(out), "--quiet"]) == 0
    recorded = json.loads((out / "gains.json").read_text())
    assert recorded["scenario"]["scenarios"] == [{"payload": 0.0}, {"payload": 2.5, "friction_scale": 1.2}]
    assert recorded["scenario"]["robust"] == "sum"
    gains = np.array(recorded["gains"])
    parts = [puma_env.evaluate(gains, "circle", preset="hardware", duration=0.3, **s).itse[0]
             for s in ({"payload": 0.0}, {"payload": 2.5, "friction_scale": 1.2})]
    assert recorded["itse"] == pytest.approx(sum(parts), rel=1e-12)
    code, _, err = _run(capsys, "tune", "--method", "ga", "--scenario", "payload=-1")
    assert code == 2 and "argument --scenario: payload must be a finite number at least 0" in err
    code, _, err = _run(capsys, "tune", "--method", "ga", "--scenario", "preset=hardware")
    assert code == 2 and "argument --scenario: unknown key 'preset'; use --preset" in err


def test_plane_height_reaches_the_episode_from_every_command_that_takes_it(tmp_path):
    """`--height` (tune, evaluate, train, analyze, reproduce) and render's `--plane-height` land in the episode's
    `height`; the environment takes it as `plane_height`, since its `height` is the frame's."""
    from puma_env.envs.track import Puma560TrackEnv
    from puma_env.scenario_args import scenario_options

    parser = cli.build_parser()
    for argv in (["tune", "--method", "gps", "--height", "0.2"], ["evaluate", "--gains", "untuned", "--height", "0.2"],
                 ["analyze", "--height", "0.2"], ["train", "--height", "0.2"], ["reproduce", "--height", "0.2"],
                 ["render", "--plane-height", "0.2", "--height", "240"]):
        assert scenario_options(parser.parse_args(argv))["height"] == 0.2, argv
    env = Puma560TrackEnv(plane_height=0.2, height=120, width=160)
    low = Puma560TrackEnv(height=120, width=160)
    try:
        assert env.batch.options.height == 0.2 and low.batch.options.height != 0.2
    finally:
        env.close()
        low.close()


def test_a_path_faster_than_a_motor_can_turn_is_refused_where_the_voltage_is_limited(tmp_path, capsys):
    """Joint 1 at 4 rad/s, above its no-load speed at the hardware preset's 40 V (40 / (Ke·N) = 3.37 rad/s, from
    the published motor constants): refused in one line naming the joint and the speed; the paper's model, which
    limits no voltage, runs it."""
    t = np.arange(0, 0.2001, 0.001)
    q = np.tile(params.NAMED_POSES["qr"] + np.array([0.0, 0.1, -0.1, 0.0, 0.3, 0.0]), (len(t), 1))
    q[:, 0] = 4.0 * t
    path = _write(tmp_path / "fast.csv", ("t", *(f"q{j}" for j in range(1, 7))), np.column_stack([t, q]))
    assert 40.0 / (0.19 * 62.55) == pytest.approx(3.3657, abs=1e-3)
    with pytest.raises(SystemExit) as stop:
        cli.main(["evaluate", "--gains", "untuned", "--preset", "hardware", "--trajectory", str(path)])
    assert stop.value.code == 1
    message = capsys.readouterr().err
    assert "joint 1 moves at 4 rad/s" in message and "no-load speed 3.366 rad/s" in message, message
    assert math.isfinite(puma_env.evaluate(puma_env.untuned_gains(), read_path_file(path)).itse[0])


def test_option_rotation_takes_the_matrix_row_by_row_and_reaches_the_episode(capsys):
    from puma_env.episodes.trajectories import tool_rotation

    rotation = tool_rotation(0.2, -0.7)
    expected = puma_env.evaluate(puma_env.untuned_gains(), "circle", duration=0.05, rotation=rotation).itse[0]
    assert cli.main(["evaluate", "--gains", "untuned", "--trajectory", "circle", "--no-disturbance", "--duration",
                     "0.05", "--option", "rotation=" + ",".join(repr(float(x)) for x in rotation.ravel())]) == 0
    printed = capsys.readouterr().out.splitlines()
    row = next(line for line in printed if line.startswith("circle"))
    assert float(row.split()[1]) == pytest.approx(expected, rel=1e-5)
    assert printed[0].startswith("gains untuned") and printed[0].endswith(":") and "rotation [[" in printed[0]
    code, _, err = _run(capsys, "evaluate", "--gains", "untuned", "--option", "rotation=1,0,0")
    assert code == 2 and "rotation=1,0,0: expected the 3x3 matrix's 9 numbers row by row" in err
    code, _, err = _run(capsys, "evaluate", "--gains", "untuned", "--option", "rotation=1,0,0,0,1,0,0,0,2")
    assert code == 2 and "rotation must be a rotation matrix (orthonormal, determinant +1)" in err.splitlines()[-1]


def test_a_scenario_sets_path_file_is_read_with_the_scenarios_timestep_laid_over_the_runs(paths):
    """`--scenario trajectory=FILE.csv` reads the file as `--trajectory` does: under the scenario's options laid
    over the run's, here the run's 2 ms timestep, and a scenario's own 1 ms."""
    from puma_env.scenario_args import scenario_set

    args = cli.build_parser().parse_args(["tune", "--method", "ga", "--option", "timestep=0.002", "--scenario",
                                          f"trajectory={paths['coarse']}", "--scenario",
                                          f"trajectory={paths['coarse']} timestep=0.001"])
    runs, own = (s["trajectory"] for s in scenario_set(args))
    assert runs.timestep == 0.002 and len(runs.samples) == round(SECONDS / 0.002) + 1
    assert own.timestep == 0.001 and len(own.samples) == round(SECONDS / 0.001) + 1
    t = np.arange(len(runs.samples)) * 0.002
    np.testing.assert_allclose(runs.samples, _tool_path(t), atol=2e-6)


def test_a_joint_path_whose_spline_leaves_the_limits_between_rows_is_refused_naming_time_joint_and_rows(tmp_path):
    from scipy.interpolate import CubicSpline

    t = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.5])
    q3 = np.array([0.0, 0.5, 0.78, 0.78, 0.3, 0.2])  # every row inside joint 3's upper limit 0.7854 rad
    assert np.all(q3 < params.QMAX[2])
    q = np.tile(params.NAMED_POSES["qn"], (len(t), 1))
    q[:, 2] = q3
    path = _write(tmp_path / "overshoot.csv", ("t", *(f"q{j}" for j in range(1, 7))), np.column_stack([t, q]))
    grid = np.arange(501) * params.TIMESTEP
    first = grid[np.argmax(CubicSpline(t, q3)(grid) > params.QMAX[2])]
    with pytest.raises(ValueError) as err:
        read_path_file(path)
    message = str(err.value)
    assert f"leaves joint 3's limits [{params.QMIN[2]:.4f}, {params.QMAX[2]:.4f}] rad at t = {first:.3f} s" in message
    assert "between rows 3 and 4" in message and message.endswith(f"({path})")


def test_the_worst_scenarios_residuals_keep_each_scenarios_own_slot():
    """`robust="worst"` with residuals: at each point the worst scenario's weighted errors in its own slot, the
    other's zeros, whichever is worst there (checked on points where the worst switches)."""
    from puma_env.episodes.engine import Episode
    from puma_env.episodes.gains import gain_bounds
    from puma_env.reproduction.tuning import ITSEObjective

    lower, upper = gain_bounds()
    gains = np.exp(np.random.default_rng(0).uniform(np.log(lower), np.log(upper), (16, 18)))
    episodes = [Episode(trajectory="circle", disturbance=True, duration=0.3),
                Episode(trajectory="butterfly", payload=2.5, duration=0.2)]
    own = [e.run(gains, residuals=True).residuals.reshape(len(gains), -1) for e in episodes]
    itse = np.stack([np.sum(r**2, axis=1) for r in own])
    worst = np.argmax(itse, axis=0)
    assert set(worst) == {0, 1}, "the case: the worst scenario switches between the points"
    residuals = ITSEObjective(episodes, residuals=True, robust="worst")(gains)
    size = own[0].shape[1]
    assert residuals.shape == (len(gains), size + own[1].shape[1])
    for i, w in enumerate(worst):
        slots = (residuals[i, :size], residuals[i, size:])
        np.testing.assert_array_equal(slots[w], own[w][i])
        assert not slots[1 - w].any()
    np.testing.assert_allclose(np.sum(residuals**2, axis=1), itse.max(axis=0), rtol=1e-12)


def test_robust_worst_without_a_scenario_set_is_refused_in_one_line(capsys, tmp_path):
    out = tmp_path / "run"
    code, _, err = _run(capsys, "tune", "--method", "ga", "--generations", "1", "--robust", "worst", "--duration",
                        "0.05", "--out", out)
    assert code == 1 and err.count("\n") == 1
    assert "robust='worst' combines several scenarios: give them with scenarios (--scenario)" in err
    assert not out.exists()
