"""`reproduce` on a reduced protocol: tables that parse and carry the paper's numbers, figures, video, resume;
the report's claim verdicts on a synthetic reproduction with known answers."""

import csv
import dataclasses
import json
import re
import shutil
import subprocess
import sys
import time
from types import SimpleNamespace

import imageio
import numpy as np
import pytest

import puma_env
from puma_env.envs.view import SCENE_SHARE
from puma_env.episodes.engine import Episode
from puma_env.episodes.gains import TABLE1_GAINS, gain_bounds, untuned_gains
from puma_env.episodes.presets import MS_BOUND
from puma_env.episodes.scenarios import SCENARIOS
from puma_env.reproduction import report
from puma_env.reproduction.invocations import INVOCATIONS_NAME
from puma_env.reproduction.projection import batch_pattern, expected_evaluations, jobs_to_do, projected_seconds
from puma_env.reproduction.report import claims
from puma_env.reproduction.reproduce import FULL, QUICK, TUNED_METHODS, Protocol, Reproduction, reproduce
from puma_env.reproduction.tuning import search_box
from tuners import IterationRecord, Result

TINY = Protocol("tiny", seeds=1, ga_generations=2, hybrid_generations=1, evals=40, video_size=(160, 120),
                video_fps=4)

# Published numbers, Mazhari & Kumar, Table II (ITSE) and Table III (ISEX / ISEY).
PAPER_ITSE = {("untuned", "circle"): 1.7552, ("ga", "circle+D"): 1.0123, ("sa", "butterfly"): 12.3256,
              ("gps", "butterfly+D"): 967.0231, ("ga-sa", "circle"): 0.3809, ("ga-gps", "circle"): 0.1535,
              ("untuned", "butterfly+D"): 1626.4, ("ga-gps", "butterfly+D"): 340.6403}
PAPER_GA_GPS_CIRCLE_ISEX_ISEY = (0.2272, 0.0906)
PAPER_PRESET_COLUMNS = {
    "table2": "method,scenario,itse_median,itse_min,itse_max,paper_itse,improvement,paper_improvement",
    "table3": "method,scenario,isex_median,paper_isex,isey_median,paper_isey,isex_settled_median,isey_settled_median",
    "robustness": "method,condition,itse_median,degradation",
}
"""The paper preset's CSV headers, as they were before gain sets breaking a bound were flagged."""


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The reproduction on TINY, not quiet, so that it projects its tuning time (the projection's accuracy is
    printed by benchmarks/bench_projection.py, not asserted): (its directory, its result)."""
    out = tmp_path_factory.mktemp("reproduce")
    return out, reproduce(out, protocol=TINY)


@pytest.fixture(scope="module")
def report_dir(tiny):
    return tiny[0]


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_table2_parses_and_carries_the_papers_itse(report_dir):
    rows = _rows(report_dir / "table2.csv")
    assert {r["method"] for r in rows} == {"untuned", "ga", "sa", "gps", "ga-sa", "ga-gps", "cma", "per-joint",
                                          "least-squares", "migo", "table1"}
    paper_itse = {(r["method"], r["scenario"]): float(r["paper_itse"]) for r in rows}
    for key, published in PAPER_ITSE.items():
        assert paper_itse[key] == published, key
    assert all(np.isnan(paper_itse[("cma", s)]) for s in ("circle", "butterfly+D")), "the paper has no CMA-ES"
    assert np.isnan(paper_itse[("per-joint", "circle")]), "nor per-joint CMA-ES"
    assert all(float(r["itse_median"]) > 0 for r in rows)
    untuned = {r["scenario"]: float(r["itse_median"]) for r in rows if r["method"] == "untuned"}
    assert untuned["circle"] == pytest.approx(puma_env.evaluate(puma_env.untuned_gains(), "circle").itse[0], rel=1e-6)


def test_report_tables_show_the_papers_numbers(report_dir):
    text = (report_dir / "REPORT.md").read_text()
    for value in ("1.755", "0.1535", "1626", "340.6", "0.2272", "0.0906"):
        assert value in text, value
    for heading in ("## Table II: ITSE", "## Table III: ISEX and ISEY", "## Table I: tuned gains",
                    "## The paper's claims in this model", "## Budgets and wall times", "## Robustness beyond"):
        assert heading in text
    table3 = _rows(report_dir / "table3.csv")
    ga_gps = next(r for r in table3 if r["method"] == "ga-gps" and r["scenario"] == "circle")
    assert (float(ga_gps["paper_isex"]), float(ga_gps["paper_isey"])) == PAPER_GA_GPS_CIRCLE_ISEX_ISEY
    finite = [r for r in table3 if np.isfinite(float(r["isex_median"]))]
    assert finite
    for r in finite:  # the post-settle sums are over a subset of the same samples: never larger, never negative
        assert 0 <= float(r["isex_settled_median"]) <= float(r["isex_median"])
        assert 0 <= float(r["isey_settled_median"]) <= float(r["isey_median"])
    assert any(float(r["isex_settled_median"]) < float(r["isex_median"]) for r in finite)
    assert len(_rows(report_dir / "table1.csv")) == 6
    assert len(_rows(report_dir / "robustness.csv")) == 11 * 8  # untuned, 9 tuning methods, table1; 8 conditions


def test_the_paper_preset_flags_no_bound(report_dir):
    """The paper preset has no Ms bound: no row is marked, and the CSVs keep their columns."""
    assert "breaks Ms" not in (report_dir / "REPORT.md").read_text()
    for table, columns in PAPER_PRESET_COLUMNS.items():
        assert (report_dir / f"{table}.csv").read_text().splitlines()[0] == columns, table


def test_the_paper_header_names_its_start_and_box(report_dir):
    header = (report_dir / "REPORT.md").read_text().split("## Table II")[0]
    assert "start at rest at q = 0, so the episode opens with a step" in header
    assert "every gain in [k0/3, 3·k0]" in header and "D as a joint torque on all six joints" in header
    assert "Ms <=" not in header
    assert "* Physics: 1 RK4-forward step per 1 ms sample" in header and "the converged physics, new" in header


def test_the_header_names_the_legacy_stepping_when_it_ran():
    legacy = SimpleNamespace(preset="paper", scenario={"substeps": 1, "integrator": "Euler", "actearly": True})
    line = report._physics_line(legacy)
    assert line.startswith("* Physics: 1 Euler step per 1 ms sample, `actearly` on") and "LEGACY_STEPPING" in line
    finer = SimpleNamespace(preset="hardware", scenario={"substeps": 4, "integrator": "Euler", "actearly": False})
    assert "4 Euler steps per 1 ms sample, `actearly` off" in report._physics_line(finer)
    assert "not the default" in report._physics_line(finer)


def test_the_markdown_shows_the_csv_rows(report_dir):
    """Both are rendered from the same rows: each Table II row of the CSV appears in the Markdown."""
    text = (report_dir / "REPORT.md").read_text()
    for r in _rows(report_dir / "table2.csv"):
        assert f"| {r['method']} | {float(r['itse_median']):.4g} | [{float(r['itse_min']):.4g}, " in text


def test_figures_and_a_video_that_shows_the_arm_move(report_dir):
    for name in ("convergence", "table2", "joints_circle", "joints_circle_D", "joints_butterfly",
                 "joints_butterfly_D", "cartesian_butterfly_D"):
        assert (report_dir / "figures" / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    with imageio.get_reader(report_dir / "ga-gps_butterfly_D.mp4") as reader:
        frames = [frame.astype(int) for frame in reader]  # list(reader) fails: it reports an infinite length
    assert len(frames) == 1 + int(np.ceil(2 * np.pi * TINY.video_fps))
    assert frames[-1].shape == (120, 160, 3)
    # The camera is fixed, so sky and floor are the same in every frame; the arm moves from its start pose
    # (q = 0) onto the path. Pixels of the 3D view (the frame's top) that change and are not the orange trace
    # are the arm.
    scene = slice(None, round(120 * SCENE_SHARE))
    changed = np.abs(frames[len(frames) // 2][scene] - frames[0][scene]).max(axis=2) > 40
    new = frames[len(frames) // 2][scene][changed]
    trace = (new[:, 0] > 150) & (new[:, 1] < 140) & (new[:, 2] < 110)
    assert (~trace).sum() > 0.02 * changed.size, "the arm must be drawn and move"


@pytest.fixture(scope="module")
def hardware_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce-hardware")
    reproduce(out, protocol=TINY, quiet=True, videos=False, preset="hardware")
    return out


def test_the_hardware_report_names_its_preset_and_shows_ert_and_ecdf(hardware_dir):
    text = (hardware_dir / "REPORT.md").read_text()
    assert "* Preset: **hardware**" in text
    assert "| scenario | method | runs | f_best | ERT ε=1 | ERT ε=0.1 | ERT ε=0.01 | ERT ε=0.001 |" in text
    assert (hardware_dir / "figures" / "ecdf_hardware.png").stat().st_size > 0
    # The paper preset's verdicts beside, from the committed full reproduction (docs/results/REPORT.md).
    assert "| claim | hardware preset | paper preset |" in text
    rows = _rows(hardware_dir / "ert_hardware.csv")
    assert {r["method"] for r in rows} == {"ga", "sa", "gps", "ga-sa", "ga-gps", "cma", "per-joint",
                                          "least-squares", "migo"}
    # f_best is the best ITSE of any run, so at ε = 1 (twice f_best) the best run's method has a finite ERT.
    assert min(float(r["ERT ε=1"]) for r in rows) < np.inf
    # Tuned from the hardware preset's k0 and scored under it: untuned is k0 of that preset on its episode.
    k0 = Episode(trajectory="circle", disturbance=False, preset="hardware").run(untuned_gains("hardware"))
    untuned = next(r for r in _rows(hardware_dir / "table2.csv") if r["method"] == "untuned"
                   and r["scenario"] == "circle")
    assert float(untuned["itse_median"]) == pytest.approx(float(k0.itse[0]), rel=1e-9)


def test_the_hardware_header_says_its_own_start_box_and_bound(hardware_dir):
    header = (hardware_dir / "REPORT.md").read_text().split("## Table II")[0]
    assert "start on the path, at the reference's first pose and velocity" in header
    assert "q = 0" not in header and "opens with a step" not in header
    assert "D as a joint torque on all six joints" in header
    # The box the tuners search, per gain type, from the bounds themselves.
    k0 = untuned_gains("hardware")
    lower, upper = gain_bounds("hardware")
    for i, kind in enumerate(("kp", "ki", "kd")):
        rows = slice(6 * i, 6 * i + 6)
        below, above = np.unique(np.round(k0[rows] / lower[rows], 9)), np.unique(np.round(upper[rows] / k0[rows], 9))
        assert len(below) == len(above) == 1, kind
        assert f"{kind} in [k0/{below[0]:g}, {above[0]:g}·k0]" in header
    assert f"each joint loop held to Ms <= {MS_BOUND:g}" in header


def test_gains_that_break_the_bound_are_scored_without_it_and_marked(hardware_dir):
    # Under the hardware preset the paper's Table I gains break the Ms bound: the preset does not simulate them.
    assert Episode(trajectory="circle", preset="hardware").run(TABLE1_GAINS).violated[0]
    table2 = {(r["method"], r["scenario"]): r for r in _rows(hardware_dir / "table2.csv")}
    table3 = {(r["method"], r["scenario"]): r for r in _rows(hardware_dir / "table3.csv")}
    for scenario, (trajectory, disturbance) in SCENARIOS.items():
        free = Episode(trajectory=trajectory, disturbance=disturbance, preset="hardware", ms_bound=None).run(
            TABLE1_GAINS)
        assert np.isfinite(free.itse[0]), scenario
        assert float(table2["table1", scenario]["itse_median"]) == pytest.approx(float(free.itse[0]), rel=1e-9)
        assert float(table3["table1", scenario]["isex_median"]) == pytest.approx(float(free.isex[0]), rel=1e-9)
        assert float(table3["table1", scenario]["isey_median"]) == pytest.approx(float(free.isey[0]), rel=1e-9)
    # Flagged in every table that shows them; every tuned method's best gains keep the bound.
    for table in ("table2", "table3", "robustness"):
        flagged = {r["method"] for r in _rows(hardware_dir / f"{table}.csv") if r["breaks_ms_bound"] == "True"}
        assert flagged == {"table1"}, table
    text = (hardware_dir / "REPORT.md").read_text()
    mark = f"table1 (breaks Ms <= {MS_BOUND:g})"
    for section in ("## Table II", "## Table III", "## Robustness beyond the paper"):
        shown = text.split(section, 1)[1].split("\n## ")[0]
        assert f"| {mark} | " in shown and "without the bound (`ms_bound=None`)" in shown, section
        assert "| table1 | " not in shown, section
    assert f"(row `{mark}` of Tables II and III): circle ITSE {float(table2['table1', 'circle']['itse_median']):.4g}" \
        in text


EARLIER_INVOCATION = 600.0
"""Seconds an earlier, interrupted invocation of the resumed reproduction ran (`resumed`)."""


@pytest.fixture(scope="module")
def resumed(report_dir, tmp_path_factory):
    """The TINY reproduction resumed after an interruption: (its directory, the resume's wall time, s)."""
    out = tmp_path_factory.mktemp("resumed")
    shutil.copytree(report_dir / "runs", out / "runs")
    # One run interrupted: its summary is gone, its checkpoint remains; another never started. The
    # interrupted invocation ran for EARLIER_INVOCATION seconds.
    (out / "runs" / "ga-gps-seed0" / "gains.json").unlink()
    shutil.rmtree(out / "runs" / "sa-seed0")
    (out / INVOCATIONS_NAME).write_text(json.dumps([{"started": "2026-01-01T00:00:00+00:00",
                                                     "seconds": EARLIER_INVOCATION}]))
    start = time.perf_counter()
    reproduce(out, protocol=TINY, quiet=True, resume=True, videos=False)
    return out, time.perf_counter() - start


def test_a_resumed_run_equals_the_uninterrupted_one(report_dir, resumed):
    out, _ = resumed
    for table in ("table2.csv", "table3.csv", "table1.csv", "robustness.csv"):
        assert (out / table).read_text() == (report_dir / table).read_text(), table


def test_the_report_gives_the_whole_reproductions_wall_time_across_invocations(resumed):
    out, wall = resumed
    entries = json.loads((out / INVOCATIONS_NAME).read_text())
    assert len(entries) == 2 and entries[0]["seconds"] == EARLIER_INVOCATION
    assert 0 < entries[1]["seconds"] <= wall
    text = (out / "REPORT.md").read_text()
    tuning = re.search(r"The tuning runs took ([\d.]+) min in all \(the sum of their wall times; the runs this "
                       r"invocation tuned ran one after another\)", text)
    assert tuning, "the budgets section must state the tuning runs' time"
    provenance = text.split("\n## Provenance\n", 1)[1]
    found = re.search(r"\* Wall time: this invocation, scoring included and figures and videos not, ([\d.]+) min; the "
                      r"whole reproduction, 2 invocations \(the pauses between them not counted\) from its first "
                      r"start to this report, ([\d.]+) min of wall time\.", provenance)
    assert found, "the Provenance appendix must state both times"
    runs = sum(json.loads(g.read_text())["wall_time"] for g in (out / "runs").glob("*/gains.json")
               if g.parent.name in {f"{m}-seed0" for m in TUNED_METHODS})
    assert float(tuning[1]) == pytest.approx(runs / 60, abs=0.051)
    # The earlier invocation and this one up to its report: at least the former, at most both in full.
    assert EARLIER_INVOCATION / 60 <= float(found[2]) <= (EARLIER_INVOCATION + wall) / 60 + 0.05


def test_the_projection_counts_a_run_that_stops_by_its_own_rule_at_its_stop():
    """GPS on a quadratic bowl stops at its mesh tolerance long before the full protocol's budget; SA runs to its
    budget. Under a bound the stand-in cannot see, every run counts at its budget."""
    box, k0 = search_box("paper"), untuned_gains("paper")
    gps = batch_pattern(FULL.method("gps"), FULL.budget("gps"), box, k0, None)
    assert gps.stopped and 0 < gps.evaluations < FULL.evals
    assert expected_evaluations(gps, FULL.budget("gps"), bounded=False) == gps.evaluations
    assert expected_evaluations(gps, FULL.budget("gps"), bounded=True) == FULL.evals
    sa = batch_pattern(TINY.method("sa"), TINY.budget("sa"), box, k0, None)
    assert not sa.stopped and expected_evaluations(sa, TINY.budget("sa"), bounded=False) == TINY.evals


def test_a_resumed_reproduction_projects_only_the_runs_left(report_dir, tmp_path):
    assert projected_seconds(TINY, ("circle", False), out=report_dir) == 0.0, "every run is finished"
    out = tmp_path / "partial"
    shutil.copytree(report_dir / "runs", out / "runs")
    (out / "runs" / "ga-gps-seed0" / "gains.json").unlink()
    shutil.rmtree(out / "runs" / "sa-seed0")
    lines = (out / "runs" / "ga-gps-seed0" / "checkpoint.jsonl").read_text().splitlines()[1:]
    recorded = sum(len(batch["points"]) for line in lines for batch in json.loads(line)["evaluations"])
    assert recorded == TINY.evals
    assert jobs_to_do(TINY, TUNED_METHODS, out) == [("sa", 0), ("ga-gps", recorded)]


def test_a_resumed_reproduction_prices_a_methods_runs_left_by_its_finished_runs(report_dir, tmp_path):
    """With a second seed, every randomized method has one finished run (seed 0) and one to do: each is priced
    at its finished run's own wall time, here set to an hour, plus a run's overhead (seconds)."""
    out = tmp_path / "two-seeds"
    shutil.copytree(report_dir / "runs", out / "runs")
    hour = 3600.0
    for path in (out / "runs").glob("*-seed0/gains.json"):
        data = json.loads(path.read_text())
        path.write_text(json.dumps(data | {"wall_time": hour}))
    two = dataclasses.replace(TINY, seeds=2)
    randomized = [name for name in TUNED_METHODS if not two.method(name).deterministic]
    assert jobs_to_do(two, TUNED_METHODS, out) == [(name, 0) for name in randomized]
    projected = projected_seconds(two, ("circle", False), out=out)
    assert len(randomized) * hour < projected < len(randomized) * (hour + 60.0)


def test_a_second_reproduce_into_the_same_directory_is_refused(report_dir):
    with pytest.raises(RuntimeError, match="already holds a run: continue it with --resume or start over with "
                                           "--overwrite"):
        reproduce(report_dir, protocol=TINY, quiet=True)


def test_bad_arguments():
    with pytest.raises(ValueError, match="tune_on must be one of circle, circle\\+D, butterfly, butterfly\\+D"):
        reproduce("unused", protocol=TINY, tune_on="square")
    with pytest.raises(ValueError, match="seeds must be a positive integer"):
        reproduce("unused", protocol=TINY, seeds=0)


def test_the_produced_by_command_names_its_output_directory_relatively(tmp_path, monkeypatch):
    from puma_env.reproduction.report import relative_command

    monkeypatch.chdir(tmp_path)
    inside = tmp_path / "runs" / "full"
    assert relative_command(f"puma560 reproduce --full --out {inside} --resume") == \
        "puma560 reproduce --full --out runs/full --resume"
    assert relative_command("puma560 reproduce --out /elsewhere/paper_full") == "puma560 reproduce --out paper_full"
    assert relative_command("puma560 reproduce --out=/elsewhere/x --full") == "puma560 reproduce --out=x --full"
    assert relative_command("puma560 reproduce --quick --out results") == "puma560 reproduce --quick --out results"
    assert relative_command("puma_env.reproduction.reproduce.reproduce(...)") == \
        "puma_env.reproduction.reproduce.reproduce(...)"


def test_reproduce_command_on_a_tiny_protocol(tmp_path):
    """The command on 0.3 s episodes with a 2.5 kg payload: its scenario reaches the tuning runs' records, the
    report's header and Table II, whose score of the tuned gains is `puma_env.evaluate`'s with that scenario."""
    out = tmp_path / "cli"
    done = subprocess.run([sys.executable, "-m", "puma_env.cli", "reproduce", "--seeds", "1", "--generations", "2",
                           "--max-evals", "40", "--no-videos", "--quiet", "--preset", "paper", "--payload", "2.5",
                           "--duration", "0.3", "--out", str(out)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
    assert done.stdout.strip() == f"wrote {out}/REPORT.md with its tables, figures"
    text = (out / "REPORT.md").read_text()
    assert "* Produced by: `puma560 reproduce --seeds 1 --generations 2 --max-evals 40" in text
    # What was measured and what it shows open the report; how it was produced closes it.
    opening, rest = text.split("## Table II", 1)
    assert "**What was measured:**" in opening and "**What it shows:**" in opening and "Produced by" not in opening
    assert rest.rsplit("\n## ", 1)[1].startswith("Provenance") and "* Commit: " in rest.rsplit("\n## ", 1)[1]
    assert " cores" not in text
    assert f"--out {out.name}`" in text and str(tmp_path) not in text
    assert "1 seeds; GA 2 generations of 60" in text and "40 episodes each" in text
    assert "* Preset: **paper**" in text and "paper preset's verdicts" not in text
    budgets = {r["method"]: r for r in _rows(out / "budgets.csv")}
    assert budgets["ga"]["iterations_median"] == "2.0" and budgets["sa"]["episodes_median"] == "40.0"
    assert not list(out.glob("*.mp4"))
    run = json.loads((out / "runs" / "gps-seed0" / "gains.json").read_text())
    assert run["scenario"] == {"trajectory": "circle", "payload": 2.5, "duration": 0.3}
    assert "* Scenario: payload 2.5 kg, duration 0.3" in text
    table2 = {(r["method"], r["scenario"]): float(r["itse_median"]) for r in _rows(out / "table2.csv")}
    scored = puma_env.evaluate(np.array(run["gains"]), "circle", payload=2.5, duration=0.3).itse[0]
    assert table2["gps", "circle"] == pytest.approx(scored, rel=1e-12)
    assert abs(puma_env.evaluate(np.array(run["gains"]), "circle", duration=0.3).itse[0] - scored) > 1e-6 * scored


# -- claims on a synthetic reproduction: medians chosen so that each verdict is known ---------------------

def _synthetic(itse: dict[str, dict[str, list[float]]], ga_history: list[float] | None = None) -> Reproduction:
    rep = Reproduction(QUICK, ("circle", False))
    for label, by_scenario in itse.items():
        rep.scores[label] = {s: [SimpleNamespace(itse=np.array([v])) for v in values]
                             for s, values in by_scenario.items()}
    if ga_history is not None:
        history = [IterationRecord(i + 1, 60 * (i + 1), b, b, 1.0) for i, b in enumerate(ga_history)]
        rep.runs["ga"] = [Result(np.zeros(18), ga_history[-1], 60 * len(history), len(history), history, 1.0,
                                 "iteration budget exhausted", "ga", 0)]
    return rep


def _four(circle: float, circle_d: float, butterfly: float = 1.0, butterfly_d: float = 2.0) -> dict:
    return {"circle": [circle], "circle+D": [circle_d], "butterfly": [butterfly], "butterfly+D": [butterfly_d]}


def _verdicts(rep: Reproduction) -> dict[str, str]:
    return {c.name: c.verdict for c in claims(rep)}


def test_claims_hold_when_the_papers_order_is_reproduced():
    rep = _synthetic({"untuned": _four(10, 20, 30, 60), "ga": _four(5, 9, 9, 20), "sa": _four(4, 8, 8, 18),
                      "gps": _four(3, 7, 7, 16), "ga-sa": _four(3.5, 7.5, 7.5, 17), "ga-gps": _four(2, 3, 4, 5)},
                     ga_history=[2.0] * 50 + [1.05] + [1.0] * 49)
    verdicts = _verdicts(rep)
    assert verdicts["Ranking"] == "holds"
    assert verdicts["GA-GPS better than its parts"] == "holds"
    assert verdicts["GA-SA better than its parts"] == "holds"
    assert verdicts["GA reaches its final region in about 50 generations"] == "holds"  # 1.05 / 1.0 within 10%
    assert verdicts["GA-GPS most robust to the disturbance on the circle"] == "holds"
    assert verdicts["GA-GPS most robust to the disturbance on the butterfly"] == "holds"


def test_claims_name_ties_and_inversions():
    # gps and ga-gps agree to 1e-8 (relative): a tie; sa beats gps and ga is worse than untuned: inversions.
    # Medians: sa's two seeds give 2.5.
    rep = _synthetic({"untuned": _four(4, 5), "ga": _four(6, 6), "sa": {**_four(0, 4), "circle": [2.0, 3.0]},
                      "gps": _four(3.0, 1.0), "ga-sa": _four(7, 6), "ga-gps": _four(3.0 * (1 + 1e-8), 1.0)},
                     ga_history=[1.2] * 51 + [1.0])
    verdicts = _verdicts(rep)
    assert verdicts["Ranking"] == "does not hold: ga-gps and gps tie; sa beats gps; untuned beats ga"
    assert verdicts["GA-GPS better than its parts"] == "does not hold: it ties with gps, which reaches the same point"
    assert verdicts["GA-SA better than its parts"] == "does not hold: sa is better"
    assert verdicts["GA reaches its final region in about 50 generations"] == "does not hold"  # 1.2 > 1.1
    assert verdicts["GA-GPS most robust to the disturbance on the circle"] == "holds jointly: GA-GPS ties with gps"


def test_a_difference_above_the_tie_tolerance_is_not_a_tie():
    rep = _synthetic({"untuned": _four(10, 20), "ga": _four(5, 9), "sa": _four(4, 8), "gps": _four(3, 7),
                      "ga-sa": _four(3.5, 7.5), "ga-gps": _four(3 * (1 - 1e-5), 6)})
    verdicts = _verdicts(rep)
    assert verdicts["Ranking"] == "holds"
    assert "GA reaches its final region in about 50 generations" not in verdicts, "the GA did not run"
    assert verdicts["GA-GPS most robust to the disturbance on the circle"] == "holds"
    # Every method scores 2.0 on butterfly+D: all tie for the lowest.
    assert verdicts["GA-GPS most robust to the disturbance on the butterfly"] == \
        "holds jointly: GA-GPS ties with ga, sa, gps, ga-sa"


def test_control_terms_table_gives_each_best_seeds_worst_joint_on_butterfly_d(report_dir):
    """control_terms.csv: a row per method of Table II; its butterfly+D ITSE is Table II's (TINY has one seed,
    so the best seed is the only one), reached by the analysis' own episode; the untuned row's Ms is the largest
    of the six joints' from the loop model (`robustness.max_sensitivity`, the paper preset: no delay or filter)."""
    from puma_env.episodes.gains import untuned_gains
    from puma_env.episodes.robustness import max_sensitivity
    from puma_env.reproduction.control_terms import TITLE

    terms = {r["method"]: r for r in _rows(report_dir / "control_terms.csv")}
    table2 = {r["method"]: float(r["itse_median"]) for r in _rows(report_dir / "table2.csv")
              if r["scenario"] == "butterfly+D"}
    assert set(terms) == set(table2)
    for method, row in terms.items():
        assert float(row["itse_butterfly_D"]) == pytest.approx(table2[method], rel=1e-12), method
        assert float(row["worst_ms"]) >= 1.0 and float(row["worst_mt"]) >= 1.0 - 1e-12, method
        assert 0.0 <= float(row["worst_saturation_fraction"]) <= 1.0, method
    assert float(terms["untuned"]["worst_ms"]) == pytest.approx(float(np.max(max_sensitivity(untuned_gains()))),
                                                                  rel=1e-3)
    assert TITLE in (report_dir / "REPORT.md").read_text()
