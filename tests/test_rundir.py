"""One run, one directory: refusal without --resume/--overwrite, moving aside, the lock, atomic writes."""

import logging
import os
import subprocess
import sys

import pytest

from puma_env.rundir import (
    LOCK_NAME,
    RunDirectoryError,
    atomic_file,
    holds_run,
    run_directory,
    write_csv,
    write_text,
)

_HOLD = """
import sys, time
from puma_env.rundir import run_directory
with run_directory(sys.argv[1]):
    print("holding", flush=True)
    time.sleep(60)
"""


def test_a_fresh_directory_is_created_and_left_without_its_lock(tmp_path):
    out = tmp_path / "a" / "b"
    with run_directory(out) as path:
        assert path == out and (out / LOCK_NAME).read_text() == f"{os.getpid()}\n"
        (out / "gains.json").write_text("{}")
    assert not (out / LOCK_NAME).exists()
    assert holds_run(out)


def test_a_directory_that_holds_a_run_is_refused_without_resume_or_overwrite(tmp_path):
    (tmp_path / "history.csv").write_text("nfev,best_itse\n")
    with pytest.raises(RunDirectoryError, match=r"already holds a run: continue it with --resume or start over "
                                                r"with --overwrite \(.*\)$"), run_directory(tmp_path):
        pass
    assert (tmp_path / "history.csv").read_text() == "nfev,best_itse\n", "a refusal touches nothing"
    with run_directory(tmp_path, resume=True):
        assert (tmp_path / "history.csv").exists(), "resume keeps the run"


def test_other_files_do_not_make_a_run(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with run_directory(tmp_path):
        pass
    assert not holds_run(tmp_path)


def test_overwrite_moves_the_old_run_aside(tmp_path, caplog):
    out = tmp_path / "r2"
    out.mkdir()
    (out / "gains.json").write_text("old")
    (out / "figures").mkdir()
    with caplog.at_level(logging.WARNING), run_directory(out, overwrite=True):
        assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME]
    aside = [p for p in tmp_path.iterdir() if p.name.startswith("r2.")]
    assert len(aside) == 1 and (aside[0] / "gains.json").read_text() == "old" and (aside[0] / "figures").is_dir()
    assert str(aside[0]) in caplog.text
    assert aside[0].name[3:11].isdigit(), "named <out>.<timestamp>"


def test_resume_and_overwrite_exclude_each_other(tmp_path):
    with pytest.raises(ValueError, match="resume and overwrite exclude each other"), \
            run_directory(tmp_path, resume=True, overwrite=True):
        pass


def test_a_file_in_place_of_the_directory_is_refused(tmp_path):
    (tmp_path / "out").write_text("")
    with pytest.raises(RunDirectoryError, match="exists and is not a directory"), run_directory(tmp_path / "out"):
        pass


def test_a_second_process_is_refused_and_told_the_holders_pid(tmp_path):
    holder = subprocess.Popen([sys.executable, "-c", _HOLD, str(tmp_path)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "holding"
        with pytest.raises(RunDirectoryError, match=f"another process \\(pid {holder.pid}\\) is running in this "
                                                    "directory"), run_directory(tmp_path, resume=True):
            pass
    finally:
        holder.kill()
        holder.wait()


def test_the_lock_of_a_killed_process_is_taken_over_with_a_warning(tmp_path, caplog):
    holder = subprocess.Popen([sys.executable, "-c", _HOLD, str(tmp_path)], stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "holding"
    holder.kill()
    holder.wait()
    assert (tmp_path / LOCK_NAME).read_text().strip() == str(holder.pid), "a killed process leaves its lock file"
    with caplog.at_level(logging.WARNING), run_directory(tmp_path, resume=True):
        assert (tmp_path / LOCK_NAME).read_text() == f"{os.getpid()}\n"
    assert f"took over the lock left by pid {holder.pid}" in caplog.text


def test_atomic_writes_leave_the_old_file_when_writing_fails(tmp_path):
    path = tmp_path / "history.csv"
    write_csv(path, ["nfev", "best_itse"], [[60, 0.1 + 0.2]])
    assert path.read_text().splitlines() == ["nfev,best_itse", "60,0.30000000000000004"], "floats by repr"

    def rows():
        yield [120, 0.25]
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_csv(path, ["nfev", "best_itse"], rows())
    assert path.read_text().splitlines()[1] == "60,0.30000000000000004"
    with pytest.raises(RuntimeError), atomic_file(tmp_path / "figure.png", "wb") as fh:
        fh.write(b"\x89PNG half")
        raise RuntimeError("drawing failed")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["history.csv"], "no temporary file left, none half written"
    write_text(path, "new\n")
    assert path.read_text() == "new\n" and oct(path.stat().st_mode & 0o777) == "0o644"


def test_a_lock_file_without_a_pid_is_taken_over(tmp_path):
    (tmp_path / LOCK_NAME).write_text("garbage")
    with run_directory(tmp_path):
        assert (tmp_path / LOCK_NAME).read_text() == f"{os.getpid()}\n"


def test_run_directory_error_crosses_a_process_boundary_intact():
    import pickle

    error = pickle.loads(pickle.dumps(RunDirectoryError("holds a run", "/tmp/somewhere")))
    assert (error.what, error.where, str(error)) == ("holds a run", "/tmp/somewhere", "holds a run (/tmp/somewhere)")
