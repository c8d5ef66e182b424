"""`reproduce` on a reduced protocol: tables that parse and carry the paper's numbers, figures, video, resume;
the report's claim verdicts on a synthetic reproduction with known answers."""

import csv
import shutil
import subprocess
import sys
from types import SimpleNamespace

import imageio
import numpy as np
import pytest

from puma_env.envs.view import SCENE_SHARE
from puma_env.episodes.engine import Episode
from puma_env.episodes.gains import untuned_gains
from puma_env.reproduction.report import claims
from puma_env.reproduction.reproduce import QUICK, Protocol, Reproduction, reproduce
from tuners import IterationRecord, Result

TINY = Protocol("tiny", seeds=1, ga_generations=2, hybrid_generations=1, evals=40, video_size=(160, 120),
                video_fps=4)

# Published numbers, Mazhari & Kumar, Table II (ITSE) and Table III (ISEX / ISEY).
PAPER_ITSE = {("untuned", "circle"): 1.7552, ("ga", "circle+D"): 1.0123, ("sa", "butterfly"): 12.3256,
              ("gps", "butterfly+D"): 967.0231, ("ga-sa", "circle"): 0.3809, ("ga-gps", "circle"): 0.1535,
              ("untuned", "butterfly+D"): 1626.4, ("ga-gps", "butterfly+D"): 340.6403}
PAPER_GA_GPS_CIRCLE_ISEX_ISEY = (0.2272, 0.0906)


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    reproduce(out, protocol=TINY, quiet=True)
    return out


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_table2_parses_and_carries_the_papers_itse(report_dir):
    rows = _rows(report_dir / "table2.csv")
    assert {r["method"] for r in rows} == {"untuned", "ga", "sa", "gps", "ga-sa", "ga-gps", "cma", "per-joint",
                                          "least-squares", "table1"}
    paper_itse = {(r["method"], r["scenario"]): float(r["paper_itse"]) for r in rows}
    for key, published in PAPER_ITSE.items():
        assert paper_itse[key] == published, key
    assert all(np.isnan(paper_itse[("cma", s)]) for s in ("circle", "butterfly+D")), "the paper has no CMA-ES"
    assert np.isnan(paper_itse[("per-joint", "circle")]), "nor per-joint CMA-ES"
    assert all(float(r["itse_median"]) > 0 for r in rows)
    untuned = {r["scenario"]: float(r["itse_median"]) for r in rows if r["method"] == "untuned"}
    assert untuned["circle"] == pytest.approx(7.182385644, rel=1e-6)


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
    assert "start at q = 0" in text
    assert len(_rows(report_dir / "table1.csv")) == 6
    assert len(_rows(report_dir / "robustness.csv")) == 10 * 8  # untuned, 8 tuning methods, table1; 8 conditions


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
    reproduce(out, protocol=TINY, quiet=True, videos=False, robustness=False, preset="hardware")
    return out


def test_the_hardware_report_names_its_preset_and_shows_ert_and_ecdf(hardware_dir):
    text = (hardware_dir / "REPORT.md").read_text()
    assert "* Preset: **hardware**" in text
    assert "start on the path" in text and "start at q = 0" not in text
    assert "| scenario | method | runs | f_best | ERT ε=1 | ERT ε=0.1 | ERT ε=0.01 | ERT ε=0.001 |" in text
    assert (hardware_dir / "figures" / "ecdf_hardware.png").stat().st_size > 0
    # The paper preset's verdicts beside, from the committed full reproduction (docs/results/REPORT.md).
    assert "| claim | hardware preset | paper preset |" in text
    rows = _rows(hardware_dir / "ert_hardware.csv")
    assert {r["method"] for r in rows} == {"ga", "sa", "gps", "ga-sa", "ga-gps", "cma", "per-joint",
                                          "least-squares"}
    # f_best is the best ITSE of any run, so at ε = 1 (twice f_best) the best run's method has a finite ERT.
    assert min(float(r["ERT ε=1"]) for r in rows) < np.inf
    # Tuned from the hardware preset's k0 and scored under it: untuned is k0 of that preset on its episode.
    k0 = Episode(trajectory="circle", disturbance=False, preset="hardware").run(untuned_gains("hardware"))
    untuned = next(r for r in _rows(hardware_dir / "table2.csv") if r["method"] == "untuned"
                   and r["scenario"] == "circle")
    assert float(untuned["itse_median"]) == pytest.approx(float(k0.itse[0]), rel=1e-9)


def test_a_resumed_run_equals_the_uninterrupted_one(report_dir, tmp_path):
    out = tmp_path / "resumed"
    shutil.copytree(report_dir / "runs", out / "runs")
    # One run interrupted: its summary is gone, its checkpoint remains; another never started.
    (out / "runs" / "ga-gps-seed0" / "gains.json").unlink()
    shutil.rmtree(out / "runs" / "sa-seed0")
    reproduce(out, protocol=TINY, quiet=True, resume=True, videos=False)
    for table in ("table2.csv", "table3.csv", "table1.csv", "robustness.csv"):
        assert (out / table).read_text() == (report_dir / table).read_text(), table


def test_a_second_reproduce_into_the_same_directory_is_refused(report_dir):
    with pytest.raises(RuntimeError, match="already holds a run: continue it with --resume or start over with "
                                           "--overwrite"):
        reproduce(report_dir, protocol=TINY, quiet=True)


def test_bad_arguments():
    with pytest.raises(ValueError, match="tune_on must be one of circle, circle\\+D, butterfly, butterfly\\+D"):
        reproduce("unused", protocol=TINY, tune_on="square")
    with pytest.raises(ValueError, match="seeds must be a positive integer"):
        reproduce("unused", protocol=TINY, seeds=0)


def test_reproduce_command_on_a_tiny_protocol(tmp_path):
    out = tmp_path / "cli"
    done = subprocess.run([sys.executable, "-m", "puma_env.cli", "reproduce", "--seeds", "1", "--generations", "2",
                           "--max-evals", "40", "--no-videos", "--quiet", "--preset", "paper", "--out", str(out)],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
    assert done.stdout.strip() == f"wrote {out}/REPORT.md with its tables, figures"
    text = (out / "REPORT.md").read_text()
    assert "* Produced by: `puma560 reproduce --seeds 1 --generations 2 --max-evals 40" in text
    assert "1 seeds; GA 2 generations of 60" in text and "40 episodes each" in text
    assert "* Preset: **paper**" in text and "paper preset's verdicts" not in text
    budgets = {r["method"]: r for r in _rows(out / "budgets.csv")}
    assert budgets["ga"]["iterations_median"] == "2.0" and budgets["sa"]["episodes_median"] == "40.0"
    assert not list(out.glob("*.mp4"))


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
