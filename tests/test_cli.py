"""The `puma560` command as a person runs it: `info`, exit codes and messages, one run per directory,
two processes on one directory, and Ctrl-C / SIGTERM during `tune` followed by a resume."""

import json
import os
import re
import shlex
import signal
import subprocess
import sys

import pytest

CLI = [sys.executable, "-m", "puma_env.cli"]
ENV = dict(os.environ)


def puma560(*args, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, env=ENV, **kwargs)


def test_info_prints_the_published_arm():
    done = puma560("info")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert "nq=6 nu=6" in lines[0] and "sampled every 1 ms, 1 RK4-forward step per sample" in lines[0]
    # Link masses 17.4 + 4.8 + 0.82 + 0.34 + 0.09 kg (Armstrong, Khatib & Burdick 1986; link 1 has none).
    assert "total mass 23.450 kg" in lines[1]
    # Joint limits, degrees (Wang & Chen 1991).
    limits = [tuple(float(v) for v in re.findall(r"-?\d+\.\d", line)[:2]) for line in lines[3:9]]
    assert limits == [(-160, 160), (-45, 225), (-225, 45), (-110, 170), (-100, 100), (-266, 266)]
    # Tool at q = 0 by the DH table: x = a2 + a3, y = -d3, z = d1 + d4 + l4.
    qz = next(line for line in lines if line.startswith("qz:"))
    x, y, z = (float(v) for v in re.search(r"\[(.*?)\]", qz).group(1).split())
    assert (x, y, z) == pytest.approx((0.4318 + 0.0203, -0.15005, 0.67183 + 0.4318 + 0.056), abs=1e-4)


def test_an_argument_error_exits_2_with_the_usage():
    done = puma560("tune", "--method", "newton")
    assert done.returncode == 2
    assert done.stderr.startswith("usage: puma560 tune")
    assert "argument --method: invalid choice: 'newton'" in done.stderr


def _circle_itse(*preset: str) -> float:
    done = puma560("evaluate", "--gains", "untuned", "--trajectory", "circle", "--no-disturbance", *preset)
    assert done.returncode == 0, done.stderr
    return float(next(line for line in done.stdout.splitlines() if line.startswith("circle ")).split()[1])


def test_preset_hardware_reaches_the_episode_of_evaluate():
    from puma_env.episodes.engine import Episode
    from puma_env.episodes.gains import untuned_gains

    hardware = Episode(trajectory="circle", disturbance=False, preset="hardware").run(untuned_gains("hardware"))
    assert _circle_itse("--preset", "hardware") == pytest.approx(float(hardware.itse[0]), rel=1e-5)
    paper = Episode(trajectory="circle", disturbance=False).run(untuned_gains())
    assert _circle_itse() == pytest.approx(float(paper.itse[0]), rel=1e-5)  # the paper's episode: untuned k0
    assert _circle_itse("--preset", "paper") == _circle_itse()
    assert abs(float(hardware.itse[0]) - float(paper.itse[0])) > 0.1  # two episodes, not one under two names


@pytest.mark.parametrize("command", ["tune", "evaluate", "render", "train", "reproduce"])
def test_an_unknown_preset_exits_2_naming_the_choices(command):
    done = puma560(command, "--preset", "no-such-arm")
    assert done.returncode == 2
    assert "argument --preset: invalid choice: 'no-such-arm' (choose from 'paper', 'hardware')" in done.stderr


def test_a_runtime_error_is_one_line_exit_1_without_usage_or_traceback(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    done = puma560("evaluate", "--gains", bad)
    assert done.returncode == 1
    assert done.stderr.count("\n") == 1 and done.stdout == ""
    assert done.stderr.startswith("puma560: error: the gains file is not valid JSON")
    assert done.stderr.rstrip().endswith(f"({bad})")


def _files(directory):
    return {p.name: p.read_bytes() for p in directory.iterdir() if p.is_file()}


def test_tune_again_is_refused_resume_continues_overwrite_moves_the_old_run_aside(tmp_path):
    out = tmp_path / "r2"
    tune = ["tune", "--method", "ga", "--generations", "1", "--quiet", "--out", out]
    assert puma560(*tune).returncode == 0
    first = _files(out)

    again = puma560(*tune)
    assert again.returncode == 1
    assert again.stderr == f"puma560: error: this directory already holds a run: continue it with --resume or " \
                           f"start over with --overwrite ({out})\n"
    assert _files(out) == first, "the refused command changed nothing"

    resumed = puma560(*tune, "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads((out / "gains.json").read_text())["gains"] == json.loads(first["gains.json"])["gains"]

    before = _files(out)
    fresh = puma560(*tune, "--overwrite")
    assert fresh.returncode == 0, fresh.stderr
    aside = [p for p in tmp_path.iterdir() if p.name.startswith("r2.")]
    assert len(aside) == 1 and fresh.stderr == f"puma560: warning: moved the previous run aside to {aside[0]}\n"
    assert _files(aside[0]) == before, "the old run, moved whole"
    assert set(_files(out)) == set(before), "a new run in its place"

    both = puma560(*tune, "--resume", "--overwrite")
    assert both.returncode == 2 and "not allowed with argument" in both.stderr


def _tune_long(out):
    """A GA run of several seconds whose progress lines arrive on stderr."""
    return subprocess.Popen([*CLI, "tune", "--method", "ga", "--generations", "6", "--seed", "4", "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=ENV)


def _wait_for_generation(proc, n=1):
    for line in proc.stderr:
        if re.match(rf"ga it +{n} \|", line):
            return
    raise AssertionError(f"the run ended before generation {n}")


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("uninterrupted") / "run"
    done = puma560("tune", "--method", "ga", "--generations", "6", "--seed", "4", "--quiet", "--out", out)
    assert done.returncode == 0, done.stderr
    return out


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupted_tune_says_how_to_resume_and_resumes_to_the_uninterrupted_result(
        signum, code, tmp_path, uninterrupted):
    out = tmp_path / "run"
    proc = _tune_long(out)
    try:
        _wait_for_generation(proc)
        second = puma560("tune", "--method", "ga", "--generations", "6", "--seed", "4", "--out", out, "--resume")
        proc.send_signal(signum)
        rest = proc.stderr.read()
        proc.wait(timeout=60)
    finally:
        proc.kill()
        proc.wait()
    assert second.returncode == 1
    assert second.stderr == f"puma560: error: another process (pid {proc.pid}) is running in this directory; " \
                            f"wait for it to finish or stop it ({out})\n"
    assert proc.returncode == code
    last = rest.strip().splitlines()[-1]
    name = signal.Signals(signum).name
    assert last.startswith(f"puma560: interrupted by {name}; every finished iteration is checkpointed, resume "
                           f"with: puma560 tune ")
    assert not (out / "gains.json").exists(), "an interrupted run has not finished"
    command = shlex.split(last.split("resume with: ")[1])
    assert command[0] == "puma560" and command[-1] == "--resume"

    resumed = puma560(*command[1:], "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    ours, theirs = (json.loads((d / "gains.json").read_text()) for d in (out, uninterrupted))
    assert (ours["gains"], ours["itse"], ours["nfev"], ours["nit"]) == \
        (theirs["gains"], theirs["itse"], theirs["nfev"], theirs["nit"])
    history = [line.split(",")[1:3] for line in (out / "history.csv").read_text().splitlines()]
    assert history == [line.split(",")[1:3] for line in (uninterrupted / "history.csv").read_text().splitlines()]


def test_each_command_keeps_its_own_seed_default():
    """train's --seed defaults to None (a resumed run keeps its own); tune's stays 0: argparse parents share their
    actions, so one command's default must not be set on a shared one."""
    from puma_env.cli import build_parser

    parser = build_parser()
    assert parser.parse_args(["tune", "--method", "ga"]).seed == 0
    assert parser.parse_args(["train"]).seed is None
    assert parser.parse_args(["tune", "--method", "ga"]).seed == 0


def test_analyze_plots_of_computed_torque_skip_the_loops_with_a_note_and_plot_the_episode(tmp_path, capsys):
    from puma_env.cli import main

    out = tmp_path / "plots"
    assert main(["analyze", "--controller", "computed_torque", "--gains", "untuned", "--preset", "hardware",
                 "--duration", "0.05", "--plots", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "no loop plots: the computed_torque controller's loops are not the PID's" in printed
    assert sorted(p.name for p in out.iterdir()) == ["effort.png"]
    assert (out / "effort.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
