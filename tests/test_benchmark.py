"""The benchmark suite (`puma_env.benchmark`) against independent references: the episode engine and the
tuners' objective for the values, the tuners' Ms check for the constraint, and `runtime_report.ert_rows` on
`bench_tuners.py` run files for the archive's ERT."""

from __future__ import annotations

import csv
import importlib.util
import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from puma_env import benchmark, evaluate
from puma_env.benchmark.archive import ARCHIVE, read_archive
from puma_env.cli import main
from puma_env.episodes.engine import Episode
from puma_env.episodes.gains import TUNED_GAINS_DIR
from puma_env.reproduction.tuning import VIOLATION_SCORE, ITSEObjective, ms_constraint
from puma_env.rundir import RunDirectoryError
from tuners import IterationRecord
from tuners.runtime import EPSILONS
from tuners.runtime_report import ert_rows

ROOT = Path(__file__).resolve().parents[1]
NAMES = ["hardware/circle", "hardware/circle+D", "hardware/butterfly", "hardware/butterfly+D", "paper/circle",
         "paper/circle+D", "paper/butterfly", "paper/butterfly+D"]


def shipped(preset: str) -> dict:
    return json.loads((TUNED_GAINS_DIR / f"{preset}.json").read_text())


@pytest.fixture(scope="module")
def hardware():
    with benchmark.problem("hardware/circle") as p:
        yield p


def near_start(p, n: int, seed: int, radius: float = 0.03) -> np.ndarray:
    """Gain sets near k0 in the unit cube (most of the hardware box breaks the Ms bound)."""
    rng = np.random.default_rng(seed)
    return p.from_unit(np.clip(p.to_unit(p.x0) + rng.uniform(-radius, radius, (n, p.dimension)), 0, 1))


def test_the_suite_lists_the_eight_scenarios_of_both_presets():
    assert benchmark.problems() == NAMES
    with pytest.raises(ValueError, match=r"unknown benchmark problem 'hardware/square'.*hardware/circle, .*"
                                         r"paper/butterfly\+D"):
        benchmark.problem("hardware/square")


@pytest.mark.parametrize(("name", "trajectory", "disturbance", "preset"),
                         [("hardware/circle", "circle", False, "hardware"),
                          ("paper/butterfly+D", "butterfly", True, "paper")])
def test_values_are_the_episode_engines_and_the_tuners_objective_bit_for_bit(name, trajectory, disturbance,
                                                                              preset):
    with benchmark.problem(name) as p:
        X = np.vstack([p.x0, shipped(preset)["gains"], near_start(p, 2, 0)])
        values = p(X)
        reference = evaluate(X, trajectory=trajectory, disturbance=disturbance, preset=preset)
        assert np.array_equal(values, reference.itse)
        with Episode(trajectory=trajectory, disturbance=disturbance, duration=None, preset=preset) as episode:
            tuners_view = ITSEObjective(episode)(X)
        feasible = ~reference.violated
        assert np.array_equal(values[feasible], tuners_view[feasible])
        assert np.all(np.isinf(values[~feasible])) and np.all(tuners_view[~feasible] >= VIOLATION_SCORE)
        assert values[1] == pytest.approx(shipped(preset)["itse"][name.split("/")[1]], rel=1e-6)
        assert p(X[1]) == values[1]


def test_the_constraint_is_the_tuners_ms_check_negated_and_decides_feasibility(hardware):
    X = np.vstack([hardware.x0, near_start(hardware, 30, 1, radius=0.2)])
    with Episode(trajectory="circle", preset="hardware") as episode:
        check = ms_constraint(episode)(X)
        violated = episode.run(X).violated
    margins = hardware.constraint(X)
    assert margins.shape == (31, 6) and np.all(np.isfinite(margins))
    assert np.array_equal(margins, -check)
    assert np.array_equal(margins.min(axis=1) < 0, violated)
    assert violated.any() and not violated.all()
    assert np.isinf(hardware(X[violated][:2])).all()
    with benchmark.problem("paper/circle") as p:
        assert p.constraint(np.vstack([p.x0, p.x0])).shape == (2, 0) and p.n_constraints == 0


def test_residuals_square_to_the_itse(hardware):
    X = np.vstack([hardware.x0, shipped("hardware")["gains"]])
    r = hardware.residuals(X)
    assert r.shape[0] == 2 and r.shape[1] % 6 == 0
    assert np.sum(r**2, axis=1) == pytest.approx(hardware(X), rel=1e-9)


def test_the_count_is_one_per_episode_and_cannot_be_bypassed():
    with benchmark.problem("hardware/butterfly") as p:
        X = near_start(p, 3, 2)
        p(X)
        p(X[0])
        p.residuals(X[:2])
        p.constraint(X)
        p.to_unit(X)
        with pytest.raises(ValueError):
            p(X[:, :17])
        assert p.evaluations == 6
        with pytest.raises(AttributeError):
            p.evaluations = 0
        public = {n: getattr(p, n) for n in dir(p) if not n.startswith("_")}
        assert {n for n, v in public.items() if callable(v)} == {"close", "constraint", "from_unit", "residuals",
                                                                   "to_unit"}
        assert not any(isinstance(v, Episode | ITSEObjective) for v in public.values())
        with pytest.raises(ValueError, match="read-only"):
            p.lower[0] = 1.0
    with pytest.raises(RuntimeError, match="closed"):
        p(X)


@pytest.mark.parametrize(("bad", "message"), [
    (np.ones(17), r"one point \(18,\) or a batch \(n, 18\).*got shape \(17,\)"),
    (np.ones((2, 19)), r"got shape \(2, 19\)"),
    (np.ones((0, 18)), r"got shape \(0, 18\)"),
    (np.ones((1, 2, 18)), r"got shape \(1, 2, 18\)"),
    ([["a"] * 18], "real numbers"),
    ([[1.0] * 18, [1.0] * 17], "ragged"),
])
def test_a_wrong_shape_is_refused_naming_it_and_the_expected_one(hardware, bad, message):
    with pytest.raises(ValueError, match=message):
        hardware(bad)


def test_nan_inf_and_points_outside_the_box_are_refused_naming_row_and_coordinate(hardware):
    X = np.tile(hardware.x0, (3, 1))
    X[2, 4] = np.nan
    with pytest.raises(ValueError, match="row 2 of the points holds NaN or inf"):
        hardware(X)
    X[2, 4] = np.inf
    with pytest.raises(ValueError, match="row 2 of the points holds NaN or inf"):
        hardware.constraint(X)
    X = np.tile(hardware.x0, (3, 1))
    X[1, 13] = hardware.upper[13] * 1.01
    with pytest.raises(ValueError, match=r"row 1, coordinate 13 \(kd2\) = .* is outside the bounds"):
        hardware(X)
    with pytest.raises(ValueError, match=r"row 0, coordinate 0 \(kp1\) = -0.1 is outside"):
        hardware.from_unit(np.r_[-0.1, np.full(17, 0.5)])
    corners = hardware.from_unit(np.vstack([np.zeros(18), np.ones(18)]))
    assert corners == pytest.approx(np.vstack([hardware.lower, hardware.upper]), rel=1e-14)
    assert hardware.constraint(corners).shape == (2, 6)  # the map's corners are inside the box, never refused
    assert hardware.to_unit(hardware.x0) == pytest.approx(np.log(hardware.x0 / hardware.lower)
                                                          / np.log(hardware.upper / hardware.lower))


def test_f_best_is_the_lowest_of_the_shipped_gains_and_the_archive_and_sets_the_targets():
    with open(ARCHIVE, newline="") as fh:
        archived = [float(row["best"]) for row in csv.DictReader(fh) if row["problem"] == "hardware/circle"]
    with benchmark.problem("hardware/circle") as p:
        assert p.f_best == min([shipped("hardware")["itse"]["circle"], *archived])
        assert np.array_equal(p.targets, p.f_best * (1 + np.array(EPSILONS)))
        assert ("archive" if archived and min(archived) < shipped("hardware")["itse"]["circle"] else "shipped") in \
            p.f_best_source


def test_observe_writes_every_batch_resumes_and_refuses_another_run(tmp_path, hardware):
    X = near_start(hardware, 4, 3)
    run = tmp_path / "run"
    with benchmark.observe(hardware, run, optimizer="mine", seed=7, version="1.2") as f:
        first = f(X[:3])
        single = f(X[3])
        assert np.array_equal(first, hardware(X[:3])) and single == hardware(X[3])
        with pytest.raises(RunDirectoryError, match="another process"):
            benchmark.observe(hardware, run, optimizer="mine", seed=7, version="1.2")
    lines = (run / "evaluations.jsonl").read_text().splitlines()
    header, *batches = (json.loads(line) for line in lines)
    assert header == {"format": "puma560-benchmark-run", "version": 1, "problem": "hardware/circle",
                      "optimizer": "mine", "optimizer_version": "1.2", "seed": 7, "puma560_version": "0.1.0"}
    assert [b["evaluations"] for b in batches] == [3, 4]
    assert batches[1]["best"] == min(np.min(first), single)
    assert np.array_equal(batches[0]["points"], X[:3]) and np.array_equal(batches[0]["values"], first)
    with open(run / "evaluations.jsonl", "ab") as fh:
        fh.write(b'{"points": [[1.0, 2')  # a batch torn by a killed process
    with benchmark.observe(hardware, run, optimizer="mine", seed=7, version="1.2") as f:
        assert f.evaluations == 4 and f.best == batches[1]["best"]
        f(X[:2])
        r = f.residuals(X[:1])
        assert np.sum(r**2) == pytest.approx(hardware(X[0]), rel=1e-9)
    log = benchmark.read_run(run)
    assert [b.evaluations for b in log.batches] == [3, 4, 6, 7] and log.best <= batches[1]["best"]
    assert log.batches[-1].values[0] == pytest.approx(hardware(X[0]), rel=1e-9)
    for field, value in (("optimizer", "other"), ("seed", 8), ("version", "2.0")):
        asked = {"optimizer": "mine", "seed": 7, "version": "1.2", field: value}
        with pytest.raises(RunDirectoryError, match=f"{'optimizer_version' if field == 'version' else field}: "):
            benchmark.observe(hardware, run, **asked)
    (tmp_path / "tune").mkdir()
    (tmp_path / "tune" / "gains.json").write_text("{}")
    with pytest.raises(RunDirectoryError, match="holds a tune run"):
        benchmark.observe(hardware, tmp_path / "tune", optimizer="mine")


def bench_tuners():
    """benchmarks/bench_tuners.py as a module (it is a script, not part of the package)."""
    spec = importlib.util.spec_from_file_location("bench_tuners", ROOT / "benchmarks" / "bench_tuners.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _bench_json_runs(directory: Path) -> dict[str, list[SimpleNamespace]]:
    """The runs of `bench_tuners.py` files, read as bench_tuners.py reads them: {method: [runs]}."""
    runs: dict[str, list[SimpleNamespace]] = {}
    for path in sorted(directory.glob("hardware_*_full.json")):
        saved = json.loads(path.read_text())
        runs.setdefault(path.name.split("_")[1], []).append(
            SimpleNamespace(nfev=saved["nfev"], history=[IterationRecord(**h) for h in saved["history"]]))
    return runs


def test_a_random_search_on_the_public_api_compares_beside_the_archive(tmp_path, capsys):
    bench = tmp_path / "bench"
    bench.mkdir()
    for method in ("least-squares", "per-joint", "cma"):
        for seed in (1, 2):  # what `bench_tuners.py --duration 0 --presets hardware --seeds 2 --budget 12` runs
            bench_tuners()._run(method, "hardware", seed, 12, bench, saved_only=False, duration=None)
    archive = tmp_path / "runs.csv"
    subprocess.run([sys.executable, str(ROOT / "benchmarks" / "archive_runs.py"), "--runs", str(bench),
                    "--archive", str(archive)], check=True, capture_output=True, cwd=ROOT)
    dirs = []
    with benchmark.problem("hardware/circle") as p:
        for seed in (1, 2):
            rng = np.random.default_rng(seed)
            dirs.append(tmp_path / f"random-{seed}")
            with benchmark.observe(p, dirs[-1], optimizer="random-search", seed=seed) as f:
                for _ in range(2):
                    f(p.from_unit(np.clip(p.to_unit(p.x0) + rng.uniform(-0.05, 0.05, (10, 18)), 0, 1)))
        assert p.evaluations == 40
    assert main(["bench", "compare", *map(str, dirs), "--archive", str(archive), "--out", str(tmp_path / "cmp"),
                 "--quiet"]) == 0
    printed = capsys.readouterr().out
    rows = {line.split(" | ")[1]: line for line in printed.splitlines() if line.startswith("| hardware/circle")}
    assert set(rows) == {"random-search", "least-squares", "per-joint", "cma"}
    assert (tmp_path / "cmp" / "ert.csv").exists() and (tmp_path / "cmp" / "ecdf_hardware_circle.png").exists()
    with open(tmp_path / "cmp" / "ert.csv", newline="") as fh:
        table = {row["method"]: row for row in csv.DictReader(fh)}
    known = {"circle": shipped("hardware")["itse"]["circle"]}
    for _, method, runs, f_best, *erts, _median in ert_rows({"circle": _bench_json_runs(bench)}, known_best=known):
        assert int(table[method]["runs"]) == runs and float(table[method]["f_best"]) == f_best
        assert [float(table[method][f"ERT ε={e:g}"]) for e in EPSILONS] == erts
    assert table["random-search"]["runs"] == "2"


def test_the_archive_table_counts_by_hand(tmp_path):
    """`archive_runs.py --table` on an archive written by hand: ERT (the episodes of all runs over the hits),
    the runs within 1.01·f_best and the median best, each worked out here from the COCO definition."""
    f_best = shipped("paper")["itse"]["circle"]
    rows = [("a", 1, 50, 10, 1.5 * f_best), ("a", 1, 50, 30, 1.005 * f_best), ("a", 2, 50, 20, 1.5 * f_best),
            ("b", 1, 40, 40, float("inf"))]
    archive = tmp_path / "runs.csv"
    with open(archive, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["problem", "method", "seed", "budget", "spent", "evaluations", "best"])
        writer.writerows([("paper/circle", m, seed, spent, spent, nfev, best) for m, seed, spent, nfev, best in rows])
    printed = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "archive_runs.py"), "--table",
                              "--archive", str(archive)], check=True, capture_output=True, text=True, cwd=ROOT).stdout
    lines = [line for line in printed.splitlines() if line.startswith("| ") and "---" not in line][1:]
    cells = [[cell.strip() for cell in line.strip("|").split("|")] for line in lines]
    # a: both runs hit 2·f_best (at 10 and 20); only seed 1 hits 1.1 and 1.01·f_best (at 30, seed 2 spends 50)
    assert cells[0] == [f"paper, circle ({f_best:.6g})", "a", "2", "15", "80", "**80**", "∞", "1/2",
                        f"{np.median([1.005 * f_best, 1.5 * f_best]):.6g}"]
    assert cells[1] == ["", "b", "1", "∞", "∞", "**∞**", "∞", "0/1", "∞"]


def test_the_committed_archive_holds_whole_path_runs_of_the_suite():
    archive = read_archive()
    assert set(archive) <= set(NAMES) and archive
    for runs in archive.values():
        for method_runs in runs.values():
            for run in method_runs:
                nfev = [i.nfev for i in run.history]
                best = [i.best for i in run.history]
                assert nfev == sorted(nfev) and best == sorted(best, reverse=True) and run.nfev >= nfev[-1]
                assert best[-1] < VIOLATION_SCORE or (len(best) == 1 and nfev == [run.nfev])


@pytest.mark.parametrize(("make", "message"), [
    (lambda d: [d / "missing"], "no such run directory"),
    (lambda d: [d], "not a benchmark run directory"),
])
def test_compare_refuses_what_is_not_a_run(tmp_path, make, message):
    with pytest.raises(ValueError, match=message):
        benchmark.compare(make(tmp_path))


def test_compare_needs_a_problem_for_runs_of_several(tmp_path):
    for name in ("paper/circle", "paper/butterfly"):
        with benchmark.problem(name) as p, benchmark.observe(p, tmp_path / name.replace("/", "-"),
                                                             optimizer="x") as f:
            f(p.x0)
    dirs = [tmp_path / "paper-circle", tmp_path / "paper-butterfly"]
    with pytest.raises(ValueError, match=r"different problems .*paper/butterfly: .*paper/circle: .*--problem"):
        benchmark.compare(dirs)
    comparison = benchmark.compare(dirs, problem="paper/circle")
    assert comparison.problem == "paper/circle" and comparison.rows[0][1] == "x"


def test_bench_problems_prints_every_problem_with_its_f_best(capsys):
    assert main(["bench", "problems", "--quiet"]) == 0
    rows = [line.split(" | ") for line in capsys.readouterr().out.splitlines() if line.startswith("| ")][1:]
    assert [row[0].lstrip("| ") for row in rows] == NAMES
    for row in rows:
        with benchmark.problem(row[0].lstrip("| ")) as p:
            assert float(row[3]) == pytest.approx(p.f_best, rel=1e-3)
            assert row[2] == ("none" if p.ms_bound is None else f"Ms <= {p.ms_bound:g} per joint")


def test_compare_refuses_a_run_whose_points_are_not_of_its_problems_dimension(tmp_path, capsys):
    """A run log that says hardware/circle but holds points of 12 coordinates (computed torque's, say) is not a
    run of that problem: refused, naming the file's line, before any table is made."""
    from puma_env.benchmark.runlog import RUN_NAME, batch_line, header_line

    run = tmp_path / "twelve"
    run.mkdir()
    points = np.full((2, 12), 10.0)
    (run / RUN_NAME).write_bytes(header_line("hardware/circle", "mine", "1.0", 0, "0.1.0")
                                 + batch_line(points, np.array([1.0, 2.0]), 2, 1.0))
    with pytest.raises(ValueError, match=r"line 2 holds points of 12 coordinates, but a point of hardware/circle "
                                         r"has 18 \(its gains\)"):
        benchmark.compare([run])
    with pytest.raises(SystemExit) as stop:
        main(["bench", "compare", str(run), "--out", str(tmp_path / "cmp"), "--quiet"])
    assert stop.value.code == 1 and "12 coordinates" in capsys.readouterr().err
    assert not (tmp_path / "cmp").exists()
