"""The JSON-lines checkpoint: exact floats, torn tails, refused files and mismatches that name the field."""

import json
import pickle

import numpy as np
import pytest

from tuners import GA, Box, CheckpointMismatch, InvalidCheckpoint, minimize, read_checkpoint

D = 4
BOX = Box(np.full(D, -2.0), np.full(D, 2.0))


def bumpy(X):
    """A sphere with failures: inf beyond x0 > 1.5, NaN beyond x1 > 1.5."""
    f = (X**2).sum(axis=1)
    f[X[:, 0] > 1.5] = np.inf
    f[X[:, 1] > 1.5] = np.nan
    return f


def _run(path, resume=False, method="ga", seed=1, objective=bumpy, **kwargs):
    return minimize(method, objective, BOX, seed=seed, max_iter=6, checkpoint=path, resume=resume, **kwargs)


class FixedBatch:
    """A method that evaluates one batch at the box centre, for objectives that return chosen numbers."""

    name = "fixed-batch"
    deterministic = True
    block_scores = False
    residuals = False
    ends_itself = True

    def __init__(self, rows):
        self.rows = rows

    def __repr__(self):
        return f"FixedBatch({self.rows})"

    def run(self, problem, rng, x0=None):
        problem.evaluate(np.full((self.rows, problem.box.dim), 0.5))
        problem.end_iteration()
        problem.finish("one batch")


def test_every_double_round_trips_bit_for_bit_and_nan_and_minus_inf_read_as_inf(tmp_path):
    hard = [0.1 + 0.2, 5e-324, -0.0, 1.7976931348623157e308, 2.0**-1074 * 3, 1 / 3, np.inf, -np.inf, np.nan]
    path = tmp_path / "c.jsonl"
    minimize(FixedBatch(len(hard)), lambda X: np.array(hard), BOX, checkpoint=path)
    (_, values, blocks), = read_checkpoint(path).iterations[0].evaluations
    expected = np.array([*hard[:-2], np.inf, np.inf])
    assert values.tobytes() == expected.tobytes(), "same bits, -0.0 and the subnormals included"
    assert blocks is None


def test_block_scores_are_stored_beside_the_values(tmp_path):
    blocks = np.array([[0.1, 0.2], [np.nan, 1.0]])
    path = tmp_path / "c.jsonl"
    minimize(FixedBatch(2), lambda X: blocks, BOX, checkpoint=path)
    record = json.loads(path.read_text().splitlines()[1])
    batch = record["evaluations"][0]
    assert batch["values"] == [0.1 + 0.2, float("inf")]
    assert batch["blocks"] == [[0.1, 0.2], [float("inf"), 1.0]]
    assert batch["points"] == [[0.5] * D, [0.5] * D], "points are unit-cube coordinates"


def test_the_file_is_plain_json_lines_with_the_documented_layout(tmp_path):
    path = tmp_path / "c.jsonl"
    result = _run(path, identity={"problem": "bumpy"})
    lines = path.read_text().splitlines()
    header = json.loads(lines[0])
    assert header["format"] == "tuners-checkpoint" and header["version"] == 1
    assert (header["method"], header["seed"], header["identity"]) == ("ga", 1, {"problem": "bumpy"})
    assert header["settings"]["dim"] == D and header["settings"]["config"]["population"] == 60
    records = [json.loads(line) for line in lines[1:]]
    assert [r["iteration"] for r in records] == [1, 2, 3, 4, 5, 6]
    assert sum(len(b["values"]) for r in records for b in r["evaluations"]) == result.nfev == 60 + 5 * 57
    assert [r["wall_time"] for r in records] == [h.wall_time for h in result.history]


def test_a_torn_last_line_is_dropped_and_the_run_resumes_to_the_same_result(tmp_path):
    whole = _run(tmp_path / "whole.jsonl")
    path = tmp_path / "c.jsonl"
    _run(path)
    data = path.read_bytes()
    last_line_start = data.rstrip(b"\n").rfind(b"\n") + 1
    path.write_bytes(data[: last_line_start + 100])
    assert len(read_checkpoint(path).iterations) == 5
    calls = []

    def counted(X):
        calls.append(len(X))
        return bumpy(X)

    resumed = _run(path, resume=True, objective=counted)
    assert calls == [57], "only the torn iteration is evaluated again"
    np.testing.assert_array_equal(resumed.x, whole.x)
    assert [(h.nfev, h.best, h.mean) for h in resumed.history] == [(h.nfev, h.best, h.mean) for h in whole.history]
    assert len(read_checkpoint(path).iterations) == 6
    assert path.read_bytes().count(b"\n") == 7, "the replayed iterations are not written again"

    def must_not_run(X):
        raise AssertionError("a recorded batch was evaluated again")

    again = _run(path, resume=True, objective=must_not_run)
    assert [(h.nfev, h.best, h.mean, h.wall_time) for h in again.history] == \
        [(h.nfev, h.best, h.mean, h.wall_time) for h in resumed.history]


class Trap:
    """Unpickling this would create a file: proof that a checkpoint is never unpickled."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


@pytest.mark.parametrize(("content", "problem"), [
    (b"", "is empty"),
    (b'{"format": "tuners-checkpoint", "vers', r"truncated header \(its first line is incomplete\)"),
    (b"hello world\n", "line 1 is not JSON"),
    (b"\xff\xfe\n", "line 1 is not JSON"),
    (b'{"format": "other", "version": 1}\n', "not a tuners checkpoint: its header's format is 'other'"),
    (b"[1, 2]\n", "not a tuners checkpoint: its header's format is 'list'"),
    (b'{"format": "tuners-checkpoint", "version": 7}\n', "format version 7; this version of tuners reads version 1"),
    (b'{"format": "tuners-checkpoint", "version": 1, "method": "ga"}\n', "the header lacks seed, settings, identity"),
    ("pickle", "is a pickle file, the checkpoint format of earlier versions"),
])
def test_a_file_that_is_not_a_checkpoint_is_refused_naming_the_file(tmp_path, content, problem):
    path = tmp_path / "checkpoint.jsonl"
    marker = tmp_path / "unpickled"
    path.write_bytes(pickle.dumps({"settings": Trap(marker)}) if content == "pickle" else content)
    with pytest.raises(InvalidCheckpoint, match=problem) as error:
        _run(path, resume=True)
    assert str(path) in str(error.value)
    assert not marker.exists()


def _damage(path, line, text):
    lines = path.read_text().splitlines(keepends=True)
    lines[line] = text
    path.write_text("".join(lines))


@pytest.mark.parametrize(("line", "text", "problem"), [
    (2, "garbage\n", r"line 3 is not JSON"),
    (2, '{"iteration": 2}\n', r"line 3 \(iteration 2\) is not an iteration record"),
    (2, '{"iteration": 5, "wall_time": 1.0, "evaluations": []}\n', r"line 3 \(iteration 2\) is numbered 5"),
    (1, '{"iteration": 1, "wall_time": NaN, "evaluations": []}\n', "wall_time must be a finite number"),
    (1, '{"iteration": 1, "wall_time": 1.0, "evaluations": [{"points": [[0.5]], "values": ["a"]}]}\n',
     "values must be an array of numbers"),
    (1, '{"iteration": 1, "wall_time": 1.0, "evaluations": [{"points": [[0.5]], "values": [1.0, 2.0]}]}\n',
     r"a batch needs points \(n, d\), values \(n,\).*got points \(1, 1\), values \(2,\)"),
    (1, '{"iteration": 1, "wall_time": 1.0, "evaluations": [{"values": [1.0]}]}\n', "a batch must have points"),
])
def test_a_damaged_record_is_refused_with_its_line(tmp_path, line, text, problem):
    path = tmp_path / "c.jsonl"
    _run(path)
    _damage(path, line, text)
    with pytest.raises(InvalidCheckpoint, match=problem):
        read_checkpoint(path)


def test_an_old_pickle_checkpoint_is_refused_beside_the_new_name_and_by_its_own(tmp_path):
    marker = tmp_path / "unpickled"
    old = tmp_path / "checkpoint.pkl"
    old.write_bytes(pickle.dumps({"settings": Trap(marker)}))
    with pytest.raises(InvalidCheckpoint, match=r"checkpoint.pkl is a checkpoint in the pickle format of earlier "
                                                 r"versions, which is no longer read"):
        _run(tmp_path / "checkpoint.jsonl", resume=True)
    with pytest.raises(InvalidCheckpoint, match=r"checkpoint.pkl: checkpoints are JSON lines \(.jsonl\) now"):
        _run(old, resume=True)
    assert not marker.exists()


@pytest.mark.parametrize(("change", "expected"), [
    ({"method": "sa"}, ["method: ga in the checkpoint, sa asked"]),
    ({"seed": 2}, ["seed: 1 in the checkpoint, 2 asked"]),
    ({"method": GA(population=40)}, ["settings.config.population: 60 in the checkpoint, 40 asked"]),
    ({"x0": np.array([0.0, 0.5, 0.0, 0.0])}, ["settings.x0[1]: 0.0 in the checkpoint, 0.5 asked"]),
    ({"max_evals": 500}, ["settings.budget.max_evals: None in the checkpoint, 500 asked"]),
    ({"identity": {"problem": "other"}}, ["identity.problem: bumpy in the checkpoint, other asked"]),
    ({"identity": None}, ["identity: {'problem': 'bumpy'} in the checkpoint, None asked"]),
])
def test_a_mismatch_names_each_differing_field_with_both_values(tmp_path, change, expected):
    path = tmp_path / "c.jsonl"
    _run(path, x0=np.zeros(D), identity={"problem": "bumpy"})
    asked = {"x0": np.zeros(D), "identity": {"problem": "bumpy"}, **change}
    with pytest.raises(CheckpointMismatch) as error:
        _run(path, resume=True, **asked)
    message = str(error.value)
    assert message == f"the checkpoint {path} is another run's: {'; '.join(expected)}"


def test_a_run_that_asks_other_points_than_its_checkpoint_is_refused(tmp_path):
    path = tmp_path / "c.jsonl"
    _run(path)
    lines = path.read_text().splitlines(keepends=True)
    record = json.loads(lines[2])
    record["evaluations"][0]["points"][0][0] = -1.0
    lines[2] = json.dumps(record) + "\n"
    path.write_text("".join(lines))
    with pytest.raises(CheckpointMismatch, match=r"does not retrace its checkpoint .* at evaluation 61"):
        _run(path, resume=True)
