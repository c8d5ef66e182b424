"""A reproduction's wall time across invocations: each keeps its entry up to date, a resume adds them up."""

import json
import subprocess
import time
from pathlib import Path

import pytest

from puma_env.reproduction import invocations
from puma_env.reproduction.invocations import INVOCATIONS_NAME, invocation_clock
from puma_env.reproduction.report import _commits


def _entries(out):
    return json.loads((out / INVOCATIONS_NAME).read_text())


def test_a_resumed_invocation_adds_its_time_to_the_earlier_ones(tmp_path):
    (tmp_path / INVOCATIONS_NAME).write_text(json.dumps([{"started": "a", "seconds": 100.0},
                                                         {"started": "b", "seconds": 50.0}]))
    start = time.perf_counter()
    with invocation_clock(tmp_path, resume=True) as clock:
        time.sleep(0.2)
        total, count = clock.total(), clock.invocations
    wall = time.perf_counter() - start
    assert count == 3
    assert 150.2 <= total <= 150.0 + wall
    entries = _entries(tmp_path)
    assert [e["seconds"] for e in entries[:2]] == [100.0, 50.0]
    assert 0.2 <= entries[2]["seconds"] <= wall


def test_an_invocation_that_does_not_resume_starts_the_list_again(tmp_path):
    (tmp_path / INVOCATIONS_NAME).write_text(json.dumps([{"started": "a", "seconds": 100.0}]))
    with invocation_clock(tmp_path, resume=False) as clock:
        assert clock.invocations == 1 and clock.total() < 100.0
    assert len(_entries(tmp_path)) == 1


def test_a_running_invocation_keeps_its_entry_up_to_date(tmp_path, monkeypatch):
    """What a killed invocation leaves: its time up to its last heartbeat."""
    monkeypatch.setattr(invocations, "HEARTBEAT_SECONDS", 0.05)
    with invocation_clock(tmp_path, resume=False):
        time.sleep(0.5)
        assert _entries(tmp_path)[0]["seconds"] >= 0.3


def test_a_file_that_is_not_a_list_of_entries_is_refused(tmp_path):
    (tmp_path / INVOCATIONS_NAME).write_text(json.dumps([{"started": "a"}]))
    with pytest.raises(ValueError, match="not a list of invocations with their seconds"), \
            invocation_clock(tmp_path, resume=True):
        pass


def test_each_invocation_records_its_commit_and_the_report_lists_them_in_order(tmp_path):
    # Entries written before the commit was recorded have none; the report groups consecutive invocations.
    (tmp_path / INVOCATIONS_NAME).write_text(json.dumps([{"started": "a", "seconds": 1.0},
                                                         {"started": "b", "seconds": 1.0, "commit": "35cbfad"},
                                                         {"started": "c", "seconds": 1.0, "commit": "35cbfad"}]))
    with invocation_clock(tmp_path, resume=True) as clock:
        commits = clock.commits()
    here = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True,
                          cwd=Path(__file__).parent).stdout.strip()
    assert _entries(tmp_path)[3]["commit"].split()[0] == here
    assert commits[:3] == [None, "35cbfad", "35cbfad"] and commits[3].split()[0] == here
    assert _commits((None, "35cbfad", "35cbfad", "9d0e1f2")) == \
        "not recorded (invocation 1), 35cbfad (invocations 2-3), 9d0e1f2 (invocation 4)"
