"""The reproduction report: Markdown and CSV tables beside the paper's numbers, PNG figures, MP4 videos.

Compute, then render: each table's rows are computed once from the reproduction (`tables`, a `Table` of
plain values per CSV file), and the claims are judged once (`claims`); the CSV files are then written by
one helper (`rundir.write_csv`) and the Markdown by one renderer (`markdown_table`) from those same rows.
"""

from __future__ import annotations

import datetime
import itertools
import platform
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from puma_env.envs.video import render_episode
from puma_env.episodes.engine import Episode, trace
from puma_env.episodes.gains import TABLE1_GAINS, box_factors
from puma_env.episodes.presets import GAIN_TYPES
from puma_env.episodes.scenarios import SCENARIOS as SCENARIOS_BY_NAME
from puma_env.episodes.setup import DEFAULT_SETTLE_TIME, EpisodeOptions, describe_scenario, has_servo_effects
from puma_env.model import params
from puma_env.model.options import DEFAULT_INTEGRATOR, DEFAULT_SUBSTEPS, LEGACY_STEPPING, RUNGE_KUTTA
from puma_env.reproduction import control_terms, paper
from puma_env.reproduction.figures import cartesian_tracking, convergence_over_seeds, itse_bars, joint_tracking
from puma_env.reproduction.invocations import git_commit
from puma_env.reproduction.model_based import COMPUTED_TORQUE_RUN, CONTROLLERS, FEEDFORWARD, RETUNING_METHOD
from puma_env.reproduction.protocol import TUNED_METHODS, Reproduction
from puma_env.reproduction.tuning import scenario_name
from puma_env.rundir import write_csv, write_text
from tuners import Result, runtime_report

SCENARIOS = tuple(SCENARIOS_BY_NAME)
"""Names of the scenarios, the tables' column order."""
LABELS = (paper.METHODS[0], *TUNED_METHODS, "table1")
"""Rows of the tables: untuned k0, the tuning methods (the paper's, CMA-ES, per-joint, least-squares, and the classical
design MIGO), and the paper's Table I gains run in this model."""
PAPER_PRESET_REPORT = Path(__file__).resolve().parents[2] / "docs" / "results" / "REPORT.md"
"""The committed report of the full reproduction under the paper preset, whose claim verdicts a report of
another preset shows beside its own."""
GA_REGION_TOLERANCE = 1.10
"""The GA 'reaches its final region in about 50 generations' if its best at generation 50 is within 10%
of its final best (the paper's own ratio, `paper.GA_BEST_WITHIN_50 / paper.GA_BEST_FINAL`, is 1.062)."""
GA_REGION_GENERATION = 50
"""The generation of that claim."""
DISTURBANCE_AS = {"joint": "a joint torque", "motor_shaft": "a motor-shaft torque",
                  "armature_voltage": "an armature voltage"}
"""How the header names each place D(t) enters (`presets.DISTURBANCE_ENTRIES`)."""
TIE_TOLERANCE = 1e-6
"""Two medians tie when they agree to this relative tolerance: runs that converge on the same optimum differ
by about 1e-8 (the tuners' own stopping tolerances), methods that do not by percent."""


@dataclass
class Table:
    """One table of the report: its CSV name, its columns and its rows of plain values, computed once."""

    name: str
    columns: tuple[str, ...]
    rows: list[dict[str, object]]

    def values(self) -> list[list[object]]:
        return [[row[c] for c in self.columns] for row in self.rows]


@dataclass(frozen=True)
class Claim:
    """One claim of the paper judged in this model: what was compared and the verdict."""

    name: str
    evidence: str
    verdict: str
    """"holds", "holds jointly: ...", "does not hold: ..." or "not evaluated: ..."."""
    note: str = ""
    """Figures shown after the verdict."""


def _median(values: list[float]) -> float:
    return float(np.median(values))


def _fmt(x: float) -> str:
    if not np.isfinite(x):
        return "inf"
    return f"{x:.4g}"


def _show(x: float, suffix: str = "") -> str:
    """A paper value, or '-' where the paper has none."""
    return _fmt(x) + suffix if np.isfinite(x) else "-"


def _stat(rep: Reproduction, label: str, scenario: str, key: str) -> tuple[float, float, float]:
    values = [float(getattr(r, key)[0]) for r in rep.scores[label][scenario]]
    return _median(values), min(values), max(values)


def _labels(rep: Reproduction) -> list[str]:
    return [label for label in LABELS if label in rep.scores]


def _options(rep: Reproduction) -> EpisodeOptions:
    """The episode options of the reproduction's preset and scenario (its defaults: the bound, the limits)."""
    return EpisodeOptions(preset=rep.preset, **rep.scenario)


def _ms_bound(rep: Reproduction) -> float | None:
    """The preset's bound on each joint loop's maximum sensitivity (`EpisodeOptions.ms_bound`), None without one."""
    return _options(rep).ms_bound


def _breaks(rep: Reproduction, label: str) -> bool:
    """Whether a gain set of `label` breaks the preset's Ms bound (and was scored without it)."""
    return any(rep.breaks_bound.get(label, ()))


def _marked(rep: Reproduction, label: str) -> str:
    """A label as the tables show it: with "(breaks Ms <= 2)" where a gain set of it breaks the preset's bound."""
    return f"{label} (breaks Ms <= {_ms_bound(rep):g})" if _breaks(rep, label) else label


def _bound_columns(rep: Reproduction) -> tuple[str, ...]:
    """The CSV column that flags a row breaking the Ms bound, for a preset that has one (none for the paper's)."""
    return () if _ms_bound(rep) is None else ("breaks_ms_bound",)


def _bound_note(rep: Reproduction, labels: list[str]) -> list[str]:
    """The note under a table that shows a row breaking the Ms bound (nothing where none does)."""
    broken = [label for label in labels if _breaks(rep, label)]
    if not broken:
        return []
    return [f"Marked (breaks Ms <= {_ms_bound(rep):g}): {', '.join(broken)}, whose gain set breaks the {rep.preset} "
            "preset's bound on some joint loop's maximum sensitivity (`docs/hardware.md`). The preset does not "
            "simulate such a set (every score inf); its scores here are the same episodes' without the bound "
            "(`ms_bound=None`).", ""]


def _best_seed(rep: Reproduction, label: str) -> int:
    if label in ("untuned", "table1"):
        return 0
    return int(np.argmin([r.fun for r in rep.runs[label]]))


def relative_command(command: str) -> str:
    """The command with its `--out` directory named relatively, so a report names no machine's path.

    An absolute `--out` inside the current directory becomes its path from there, any other absolute one its
    last component (`--out /data/runs/paper_full` -> `--out paper_full`); a relative one is kept as given.
    """
    words = command.split(" ")
    for i, word in enumerate(words):
        if word == "--out" and i + 1 < len(words):
            words[i + 1] = _relative(words[i + 1])
        elif word.startswith("--out="):
            words[i] = "--out=" + _relative(word.removeprefix("--out="))
    return " ".join(words)


def _relative(directory: str) -> str:
    """`directory` from the current directory when it lies inside it, else its last component."""
    path = Path(directory)
    if not path.is_absolute():
        return directory
    try:
        return str(path.relative_to(Path.cwd()))
    except ValueError:
        return path.name


def markdown_table(headings: tuple[str, ...] | list[str], cells: list[list[str]]) -> list[str]:
    """The one Markdown table renderer: a heading row, the separator, a row per list of cells."""
    return ["| " + " | ".join(headings) + " |", "|" + "---|" * len(headings),
            *("| " + " | ".join(row) + " |" for row in cells)]


def _paper(table: dict[str, tuple[float, ...]], label: str, s: int) -> float:
    return table.get(label, (np.nan,) * len(SCENARIOS))[s]


def tables(rep: Reproduction) -> dict[str, Table]:
    """Every table of the report, computed once, by CSV name."""
    return {t.name: t for t in (_table2(rep), _table3(rep), _table1(rep), _budgets(rep), _robustness(rep),
                                _ert(rep), _model_based(rep), _control_terms(rep)) if t is not None}


def _table2(rep: Reproduction) -> Table:
    rows = []
    for s, scenario in enumerate(SCENARIOS):
        untuned = _stat(rep, "untuned", scenario, "itse")[0]
        for label in _labels(rep):
            med, lo, hi = _stat(rep, label, scenario, "itse")
            ref = _paper(paper.TABLE2_ITSE, label, s)
            paper_ratio = paper.TABLE2_ITSE["untuned"][s] / ref if np.isfinite(ref) else np.nan
            rows.append({"method": label, "scenario": scenario, "itse_median": med, "itse_min": lo, "itse_max": hi,
                         "paper_itse": ref, "improvement": untuned / med, "paper_improvement": paper_ratio,
                         "breaks_ms_bound": _breaks(rep, label)})
    return Table("table2", ("method", "scenario", "itse_median", "itse_min", "itse_max", "paper_itse",
                            "improvement", "paper_improvement", *_bound_columns(rep)), rows)


def _table3(rep: Reproduction) -> Table:
    rows = [{"method": label, "scenario": scenario, "isex_median": _stat(rep, label, scenario, "isex")[0],
             "paper_isex": _paper(paper.TABLE3_ISEX, label, s), "isey_median": _stat(rep, label, scenario, "isey")[0],
             "paper_isey": _paper(paper.TABLE3_ISEY, label, s),
             "isex_settled_median": _stat(rep, label, scenario, "isex_settled")[0],
             "isey_settled_median": _stat(rep, label, scenario, "isey_settled")[0],
             "breaks_ms_bound": _breaks(rep, label)}
            for label in _labels(rep) for s, scenario in enumerate(SCENARIOS)]
    return Table("table3", ("method", "scenario", "isex_median", "paper_isex", "isey_median", "paper_isey",
                            "isex_settled_median", "isey_settled_median", *_bound_columns(rep)), rows)


def _table1(rep: Reproduction) -> Table | None:
    if "ga-gps" not in rep.gains:
        return None
    best = rep.gains["ga-gps"][_best_seed(rep, "ga-gps")]
    rows = [{"joint": j + 1, "kp": best[j], "ki": best[6 + j], "kd": best[12 + j], "paper_kp": TABLE1_GAINS[j],
             "paper_ki": TABLE1_GAINS[6 + j], "paper_kd": TABLE1_GAINS[12 + j]} for j in range(6)]
    return Table("table1", ("joint", "kp", "ki", "kd", "paper_kp", "paper_ki", "paper_kd"), rows)


def _stop(runs: list[Result]) -> str:
    """Why a method's runs stopped; a budget that ended before the first iteration says so (such a run's
    gains are the best of the episodes it ran, and it has no convergence curve)."""
    idle = sum(r.nit == 0 for r in runs)
    if idle == 0:
        return runs[0].message
    return f"{runs[0].message}; no iteration" + ("" if idle == len(runs) else f" in {idle} of {len(runs)} runs")


def _budgets(rep: Reproduction) -> Table:
    rows = [{"method": label, "episodes_median": _median([r.nfev for r in runs]),
             "iterations_median": _median([r.nit for r in runs]), "wall_time_median_s": _median(rep.wall_time[label]),
             "stop": _stop(runs)} for label, runs in rep.runs.items()]
    return Table("budgets", ("method", "episodes_median", "iterations_median", "wall_time_median_s", "stop"), rows)


def _robustness(rep: Reproduction) -> Table | None:
    if not rep.robustness:
        return None
    rows = []
    for label in _labels(rep):
        nominal = _median(rep.robustness["nominal"][label])
        for variant, values in rep.robustness.items():
            value = _median(values[label])
            rows.append({"method": label, "condition": variant, "itse_median": value, "degradation": value / nominal,
                         "breaks_ms_bound": _breaks(rep, label)})
    return Table("robustness", ("method", "condition", "itse_median", "degradation", *_bound_columns(rep)), rows)


def _model_based(rep: Reproduction) -> Table | None:
    if not rep.model_based:
        return None
    rows = [{"controller": name, "condition": condition, "itse": itse, "isex": isex, "isey": isey}
            for name in CONTROLLERS for condition, (itse, isex, isey) in rep.model_based["scores"][name].items()]
    return Table("model_based", ("controller", "condition", "itse", "isex", "isey"), rows)


def _control_terms(rep: Reproduction) -> Table:
    best = {label: rep.gains[label][_best_seed(rep, label)] for label in _labels(rep)}
    return Table("control_terms", control_terms.COLUMNS,
                 control_terms.rows(best, rep.preset, rep.feedforward, rep.scenario))


def _runtime_groups(rep: Reproduction) -> runtime_report.RunsByScenario:
    return {scenario_name(*rep.tune_on): rep.runs}


def _ert(rep: Reproduction) -> Table | None:
    if not rep.runs:
        return None
    columns = tuple(runtime_report.ert_header())
    rows = [dict(zip(columns, row, strict=True)) for row in runtime_report.ert_rows(_runtime_groups(rep))]
    return Table(f"ert_{rep.preset}", columns, rows)


def _render_table2(t: Table, rep: Reproduction) -> list[str]:
    lines = ["## Table II: ITSE", "",
             f"Median over seeds [min, max]; the paper's value; improvement over untuned (untuned ITSE / "
             f"method ITSE) in this model and in the paper. Tuned on **{scenario_name(*rep.tune_on)}**.", ""]
    for scenario in SCENARIOS:
        cells = [[_marked(rep, r["method"]), _fmt(r["itse_median"]), f"[{_fmt(r['itse_min'])}, {_fmt(r['itse_max'])}]",
                  _show(r["paper_itse"]), f"{_fmt(r['improvement'])}x", _show(r["paper_improvement"], "x")]
                 for r in t.rows if r["scenario"] == scenario]
        lines += [f"### {scenario}", "", *markdown_table(
            ("method", "ITSE (median)", "[min, max]", "paper", "improvement", "paper's improvement"), cells), ""]
    return lines + _bound_note(rep, _labels(rep))


def _render_table3(t: Table, rep: Reproduction) -> list[str]:
    cells = [[_marked(rep, r["method"]), r["scenario"], _fmt(r["isex_median"]), _show(r["paper_isex"]),
              _fmt(r["isey_median"]), _show(r["paper_isey"]), _fmt(r["isex_settled_median"]),
              _fmt(r["isey_settled_median"])]
             for r in t.rows]
    return ["## Table III: ISEX and ISEY", "",
            f"Medians over seeds; the paper's values beside. The last two columns sum only the samples at t >= "
            f"{DEFAULT_SETTLE_TIME} s, after the opening transient (the same sum, m²·s).", "",
            *markdown_table(("method", "scenario", "ISEX", "paper ISEX", "ISEY", "paper ISEY",
                             f"ISEX, t >= {DEFAULT_SETTLE_TIME} s", f"ISEY, t >= {DEFAULT_SETTLE_TIME} s"), cells), "",
            *_bound_note(rep, _labels(rep))]


def _render_table1(t: Table | None, rep: Reproduction) -> list[str]:
    lines = ["## Table I: tuned gains", ""]
    if t is None:
        return [*lines, "GA-GPS was not run.", ""]
    cells = [[str(r["joint"]), *(_fmt(r[k]) for k in ("kp", "paper_kp", "ki", "paper_ki", "kd", "paper_kd"))]
             for r in t.rows]
    return [*lines, f"GA-GPS gains of its best seed (seed {_best_seed(rep, 'ga-gps')}) beside the paper's Table I:",
            "", *markdown_table(("joint", "kp", "paper kp", "ki", "paper ki", "kd", "paper kd"), cells), "",
            f"The paper's Table I gains run in this model (row `{_marked(rep, 'table1')}` of Tables II and III): "
            + ", ".join(f"{sc} ITSE {_fmt(_stat(rep, 'table1', sc, 'itse')[0])}" for sc in SCENARIOS) + ".", ""]


def _render_budgets(t: Table, rep: Reproduction) -> list[str]:
    cells = [[r["method"], f"{r['episodes_median']:.0f}", f"{r['iterations_median']:.0f}",
              f"{r['wall_time_median_s']:.1f}", r["stop"]] for r in t.rows]
    # A deterministic method's one run stands for all its seeds: count each run once.
    tuning = sum({id(r): r.wall_time for runs in rep.runs.values() for r in runs}.values())
    return ["## Budgets and wall times", "",
            *markdown_table(("method", "episodes (median)", "iterations (median)", "wall time per run, median (s)",
                             "stop"), cells), "",
            f"The tuning runs took {tuning / 60:.1f} min in all (the sum of their wall times; {_how_runs_ran(rep)}); "
            "the whole reproduction's wall time is in the Provenance appendix.", ""]


def _render_provenance(rep: Reproduction) -> list[str]:
    """The appendix: the command and commit that produced the report, and the wall time of its invocations."""
    return ["## Provenance", "",
            f"* Produced by: `{relative_command(rep.command)}`",
            f"* Commit: {git_commit()}; {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC; "
            f"Python {platform.python_version()}",
            *([f"* The invocations' commits, oldest first: {_commits(rep.commits)}"] if len(rep.commits) > 1 else []),
            f"* Wall time: this invocation, scoring included and figures and videos not, {rep.total_time / 60:.1f} "
            f"min; the whole reproduction, {_invocations(rep.invocations)} from its first start to this report, "
            f"{rep.reproduction_time / 60:.1f} min of wall time.", ""]


def _summary(rep: Reproduction, found: list[Claim]) -> str:
    """The report's opening: what it measured and what that shows, before the tables."""
    tune = scenario_name(*rep.tune_on)
    tuned = {label: _stat(rep, label, tune, "itse")[0] for label in _labels(rep)
             if label not in ("untuned", "table1") and not _breaks(rep, label)}
    best = min(tuned.values())
    leaders = [label for label, value in tuned.items() if _same(value, best)]
    judged = [c for c in found if not c.verdict.startswith("not evaluated")]
    holding = [c for c in judged if c.verdict.startswith("holds")]
    return (f"**What was measured:** each tuning method of the paper, and newer ones, tuned the six joint PIDs on "
            f"the {tune} under the {rep.preset} preset, over {rep.protocol.seeds} seeds, and every tuned gain set "
            f"was scored on the paper's four scenarios. **What it shows:** the best median ITSE on the {tune} is "
            f"{_fmt(best)} ({', '.join(leaders)}), against {_fmt(_stat(rep, 'untuned', tune, 'itse')[0])} untuned; "
            f"{len(holding)} of the paper's {len(judged)} claims judged here hold in this model "
            "([the claims](#the-papers-claims-in-this-model)).")


def _how_runs_ran(rep: Reproduction) -> str:
    """How this invocation ran its tuning runs, which says how their summed wall times relate to the clock's."""
    if rep.concurrent:
        return ("the runs this invocation tuned ran concurrently, one thread each, on a Dask cluster, so the sum "
                "exceeds the wall time they took")
    return "the runs this invocation tuned ran one after another"


def _commits(commits: tuple[str | None, ...]) -> str:
    """Each run of invocations at one commit, in order: "35cbfad (invocations 1-3), 9d0e1f2 (4)"."""
    groups: list[tuple[str, int, int]] = []
    for number, commit in enumerate(commits, start=1):
        name = commit or "not recorded"
        if groups and groups[-1][0] == name:
            groups[-1] = (name, groups[-1][1], number)
        else:
            groups.append((name, number, number))
    return ", ".join(f"{name} (invocation{'s' if last > first else ''} {first}{f'-{last}' if last > first else ''})"
                     for name, first, last in groups)


def _invocations(n: int) -> str:
    """How many invocations the reproduction took, for the budgets' sentence (the pauses between them not counted)."""
    return "one invocation" if n == 1 else f"{n} invocations (the pauses between them not counted)"


def _render_ert(t: Table | None, rep: Reproduction, out: Path) -> list[str]:
    if t is None:
        return []
    figure = runtime_report.write_ecdf(_runtime_groups(rep), rep.preset, out / "figures")
    return ["## Runtime to target: ERT and ECDF", "",
            f"Per method, over its seeds on {scenario_name(*rep.tune_on)}: the expected running time (ERT, "
            "episodes: all episodes of all runs over the runs that reached the target) to the targets "
            "f_best·(1 + ε), f_best the best ITSE any run found (COCO's definition, `tuners.runtime`); ∞: no run "
            "reached it. GPS and MIGO draw no random numbers: each one's single run stands for every seed, and the "
            "runs column counts it once per seed.", "",
            *runtime_report.markdown_table(list(t.columns), t.values()), "",
            f"![ecdf](figures/{figure.name}) (the fraction of (run, target) pairs reached against episodes)", ""]


def _start(options: EpisodeOptions) -> str:
    """How the preset's episodes start (`start_on_path`, `initial_q`), as the report's header says it."""
    if options.start_on_path:
        return "start on the path, at the reference's first pose and velocity, so the episode opens without a step"
    q = "0" if not options.initial_q.any() else f"({', '.join(f'{a:g}' for a in options.initial_q)}) rad"
    return f"start at rest at q = {q}, so the episode opens with a step"


def _disturbance(options: EpisodeOptions) -> str:
    """Where D(t) enters and on which joints (`disturbance_entry`, `disturbance_joints`), for the header."""
    joints = options.disturbance_joints
    which = ("all six joints" if len(joints) == params.NJOINTS
             else "joint" + ("s " if len(joints) > 1 else " ") + ", ".join(str(j + 1) for j in joints))
    return f"D as {DISTURBANCE_AS[options.disturbance_entry]} on {which}"


def _box(preset: str) -> str:
    """The preset's search box, from the factors its bounds are built of (`gains.box_factors`), for the header."""
    below, above = (np.reshape(f, (len(GAIN_TYPES), params.NJOINTS)) for f in box_factors(preset))
    faces = [f"[k0/{lo[0]:g}, {hi[0]:g}·k0]" for lo, hi in zip(below, above, strict=True)]
    if len(set(faces)) == 1:
        return f"every gain in {faces[0]}"
    return ", ".join(f"{kind} in {face}" for kind, face in zip(GAIN_TYPES, faces, strict=True))


def _frame_free(scenario: dict) -> dict:
    """A scenario's options as the rendering environment takes them: its `height` is the frame's."""
    return {("plane_height" if k == "height" else k): v for k, v in scenario.items()}


def _preset_line(rep: Reproduction) -> str:
    """The header's line on the preset: its box, its Ms bound if it has one, its k0, the feedforward."""
    bound = _ms_bound(rep)
    return (f"* Preset: **{rep.preset}** (option `--preset`): every gain set tuned in the preset's box "
            f"({_box(rep.preset)}"
            + ("" if bound is None else f"; each joint loop held to Ms <= {bound:g}: the tuners do not simulate "
               "a gain set beyond it")
            + ") from its k0 and scored under it; `docs/hardware.md` describes the hardware preset."
            + ("" if rep.feedforward is None else f" Every episode with the `{rep.feedforward}` feedforward "
               "(option `--feedforward`, `docs/episodes.md`)."))


CONVERGED_PHYSICS = "the converged physics, new in this release"
"""How a report's Physics line names the default stepping; `scripts/docs_tables.py` tells a committed report that
ran on it from one that ran before it by this phrase."""


def _physics_line(rep: Reproduction) -> str:
    """The header's line on the physics under each sample: this run's stepping, and where it stands against
    the converged physics of this release and the single Euler step of the releases before it."""
    options = _options(rep)
    steps = (f"{options.substeps} {options.integrator} step{'s' if options.substeps > 1 else ''} per "
             f"{1e3 * options.timestep:g} ms sample"
             + ("" if options.integrator == RUNGE_KUTTA else f", `actearly` {'on' if options.actearly else 'off'}"))
    if all(getattr(options, key) == value for key, value in LEGACY_STEPPING.items()):
        where = ("the stepping of the releases before the converged physics (`LEGACY_STEPPING`), kept to "
                 "reproduce their figures")
    elif options.integrator == DEFAULT_INTEGRATOR and options.substeps == DEFAULT_SUBSTEPS:
        where = (f"{CONVERGED_PHYSICS}: the releases before ran one MuJoCo Euler step per sample with `actearly` "
                 "on, so their figures differ from these")
    else:
        where = (f"not the default ({DEFAULT_SUBSTEPS} {DEFAULT_INTEGRATOR} step per sample, the converged "
                 "physics)")
    return (f"* Physics: {steps}, the law's voltage held over the sample: {where} (`docs/explanation/model.md`, "
            "\"One plant\"). The paper's columns are its own published numbers, unchanged.")


def _choices(rep: Reproduction) -> str:
    """The header's paragraph on what the paper leaves open, with this preset's start and disturbance."""
    options = EpisodeOptions(preset=rep.preset)
    servo = f" and the {rep.preset} preset's servo" if has_servo_effects(options) else ""
    return ("What the paper leaves open and how this model chose (path height 0.15 m, tool 45° down, u = t, "
            f"one closed path each; {_disturbance(options)}; untuned gains k0 by pole placement, the same rule in "
            f"both presets; {_start(options)}) is in `docs/episodes.md`; the tuners' settings are in "
            "`docs/tuners.md`. Numbers of this model and the paper's differ in scale because these choices (and "
            f"the paper's unpublished k0{servo}) set the error levels; the comparisons that carry over are the "
            "ratios and the rankings.")


def _paper_preset_verdicts() -> list[tuple[str, str]] | None:
    """(claim with its scenario, verdict) of the committed paper-preset report, None if it is not at hand."""
    if not PAPER_PRESET_REPORT.exists():
        return None
    section = PAPER_PRESET_REPORT.read_text().split("## The paper's claims in this model", 1)[-1].split("\n## ")[0]
    found = []
    for line in section.splitlines():
        bold = re.findall(r"\*\*(.+?)\*\*", line) if line.startswith("* **") else []
        if len(bold) >= 2:
            found.append((bold[0], bold[-1]))
    return found


def _render_paper_preset_claims(found: list[Claim], rep: Reproduction) -> list[str]:
    if rep.preset == "paper":
        return []
    beside = _paper_preset_verdicts()
    same = beside is not None and len(beside) == len(found)
    if not same or any(not c.name.startswith(n) for (n, _), c in zip(beside, found, strict=True)):
        return [f"The paper preset's verdicts are not shown: {PAPER_PRESET_REPORT} is not at hand or judges "
                "other claims.", ""]
    cells = [[c.name, c.verdict, verdict] for c, (_, verdict) in zip(found, beside, strict=True)]
    return [f"The same claims under the {rep.preset} preset (this run) and under the paper preset (the committed "
            "full reproduction, `docs/results/REPORT.md`, `puma560 reproduce --full`; its protocol may differ "
            "from this run's):", "",
            *markdown_table(("claim", f"{rep.preset} preset", "paper preset"), cells), ""]


def _degradation(ratio: float, variant: str) -> str:
    """' (1.07x)' beside a condition's ITSE; nothing for the nominal column or where the nominal ITSE is inf."""
    return "" if variant == "nominal" or np.isnan(ratio) else f" ({ratio:.2f}x)"


def _render_robustness(t: Table | None, rep: Reproduction) -> list[str]:
    if t is None:
        return []
    variants = list(rep.robustness)
    cells = []
    for label in _labels(rep):
        row = {r["condition"]: r for r in t.rows if r["method"] == label}
        cells.append([_marked(rep, label), *(_fmt(row[v]["itse_median"]) + _degradation(row[v]["degradation"], v)
                                             for v in variants)])
    return ["## Robustness beyond the paper", "",
            f"Median ITSE on {scenario_name(*rep.tune_on)} under each condition, and its ratio to the nominal "
            "ITSE (degradation).", "", *markdown_table(("method", *variants), cells), "",
            *_bound_note(rep, _labels(rep))]


def _render_model_based(t: Table | None, rep: Reproduction) -> list[str]:
    if t is None:
        return []
    score = {(r["controller"], r["condition"]): r for r in t.rows}
    cells = [[name, *(" / ".join(_fmt(score[name, s][k]) for k in ("itse", "isex", "isey")) for s in SCENARIOS)]
             for name in CONTROLLERS]
    tuned = "with" if rep.feedforward else "without"
    lines = ["## Beyond the paper: model-based control", "",
             f"The PID beside the `{FEEDFORWARD}` feedforward (`--feedforward`, `docs/episodes.md`): the nominal "
             "model's inverse dynamics along the path, turned into armature voltage by the paper's motor equations "
             "and added to the PID's. Best tuned PID: the gain set of this reproduction's runs (tuned "
             f"{tuned} the feedforward) with the lowest tuning objective; the PID "
             f"{'tuned alone' if rep.feedforward else 're-tuned with the feedforward'}: {RETUNING_METHOD} "
             f"({rep.model_based['retuned_nfev']} episodes, seed 0, tuned on {scenario_name(*rep.tune_on)}). "
             f"{rep.preset.capitalize()} preset; ITSE / ISEX / ISEY per scenario. The feedforward lies outside the "
             "loop, so it leaves every loop's stability and the hardware preset's Ms bound unchanged. Computed "
             "torque (`--controller computed_torque`, `docs/episodes.md`): the nominal model's inverse dynamics at "
             "the measured state every sample, per joint ωn and ζ; untuned: ωn the PID's bandwidths, ζ = 1; tuned: "
             f"{RETUNING_METHOD} ({rep.model_based['computed_torque_nfev']} episodes, seed 0, tuned on "
             f"{scenario_name(*rep.tune_on)}, `runs/{COMPUTED_TORQUE_RUN}`). The Ms bound is the PID's and does "
             "not screen it. PID + feedforward + observer: the disturbance observer "
             f"(`--observer {rep.model_based.get('observer', 'dob')}`, `docs/episodes.md`) with the preset's gains "
             "tuned with it; the oracle cancels the true disturbance, the bound of any estimate.", "",
             *markdown_table(("controller", *SCENARIOS), cells), ""]
    variants = [c.removeprefix("robustness: ") for c in rep.model_based["scores"][CONTROLLERS[0]]
                if c.startswith("robustness: ")]
    if variants:
        def itse(name: str, v: str) -> float:
            return score[name, f"robustness: {v}"]["itse"]

        cells = [[name, *(_fmt(itse(name, v)) + _degradation(itse(name, v) / itse(name, "nominal"), v)
                          for v in variants)] for name in CONTROLLERS]
        lines += [f"ITSE on {scenario_name(*rep.tune_on)} under the robustness conditions (ratio to nominal). The "
                  "feedforward and computed torque keep the nominal model while the plant changes:", "",
                  *markdown_table(("controller", *variants), cells), ""]
    return lines


def _same(a: float, b: float) -> bool:
    """Two medians tie (`TIE_TOLERANCE`)."""
    return abs(a - b) <= TIE_TOLERANCE * max(abs(a), abs(b))


def claims(rep: Reproduction) -> list[Claim]:
    """The paper's claims judged on the medians over seeds of the tuning scenario (ties by `_same`)."""
    tune = scenario_name(*rep.tune_on)

    def med(label: str, scenario: str = tune) -> float:
        return _stat(rep, label, scenario, "itse")[0]

    found = []
    paper_methods = [m for m in paper.METHODS[1:] if m in rep.scores]
    order = sorted([*paper_methods, "untuned"], key=med)
    ranking = order[0] + f" ({_fmt(med(order[0]))})"
    for a, b in itertools.pairwise(order):
        ranking += (" = " if _same(med(a), med(b)) else " < ") + f"{b} ({_fmt(med(b))})"
    pairs = list(itertools.pairwise([m for m in paper.CLAIMED_RANKING if m in order]))
    problems = [f"{a} and {b} tie" for a, b in pairs if _same(med(a), med(b))]
    problems += [f"{b} beats {a}" for a, b in pairs if med(b) < med(a) and not _same(med(a), med(b))]
    found.append(Claim("Ranking", f" (paper: GA-GPS best, GPS next, then SA and GA, all better than untuned), on "
                                  f"{tune}: {ranking}. The claimed order",
                       "holds" if not problems else "does not hold: " + "; ".join(problems)))
    for hybrid, parts in (("ga-gps", ("ga", "gps")), ("ga-sa", ("ga", "sa"))):
        if hybrid in rep.scores and all(p in rep.scores for p in parts):
            best_part = min(parts, key=med)
            if _same(med(hybrid), med(best_part)):
                verdict = f"does not hold: it ties with {best_part}, which reaches the same point"
            else:
                verdict = "holds" if med(hybrid) < med(best_part) else f"does not hold: {best_part} is better"
            found.append(Claim(f"{hybrid.upper()} better than its parts", f": {_fmt(med(hybrid))} against "
                               + ", ".join(f"{p} {_fmt(med(p))}" for p in parts) + ":", verdict))
    if "ga" in rep.runs:
        found.append(_ga_region_claim(rep))
    if "ga-gps" in rep.scores:
        for trajectory in ("circle", "butterfly"):
            scen = scenario_name(trajectory, True)
            lowest = min(med(m, scen) for m in paper_methods)
            best = [m for m in paper_methods if _same(med(m, scen), lowest)]
            growth = {m: med(m, scen) / med(m, trajectory) for m in paper_methods}
            if best == ["ga-gps"]:
                verdict = "holds"
            elif "ga-gps" in best:
                verdict = f"holds jointly: GA-GPS ties with {', '.join(m for m in best if m != 'ga-gps')}"
            else:
                verdict = f"does not hold: {', '.join(best)} lower"
            found.append(Claim(f"GA-GPS most robust to the disturbance on the {trajectory}",
                               f": lowest ITSE with D {_fmt(lowest)} ({', '.join(best)}; GA-GPS "
                               f"{_fmt(med('ga-gps', scen))}):", verdict, "ITSE with D / without D: "
                               + ", ".join(f"{m} {growth[m]:.2f}" for m in paper_methods) + "."))
    return found


def _ga_region_claim(rep: Reproduction) -> Claim:
    name = f"GA reaches its final region in about {GA_REGION_GENERATION} generations"
    ratios = [r.history[GA_REGION_GENERATION].best / r.fun for r in rep.runs["ga"] if r.nit > GA_REGION_GENERATION]
    if not ratios:
        return Claim(name, ":", f"not evaluated: the GA ran {rep.runs['ga'][0].nit} generations in this mode")
    ratio = _median(ratios)
    return Claim(name, f" (paper: {paper.GA_BEST_WITHIN_50} before {GA_REGION_GENERATION}, {paper.GA_BEST_FINAL} "
                       f"final, ratio {paper.GA_BEST_WITHIN_50 / paper.GA_BEST_FINAL:.3f}): median best at generation "
                       f"{GA_REGION_GENERATION} / final best = {ratio:.3f} (criterion: within "
                       f"{GA_REGION_TOLERANCE - 1:.0%}):",
                 "holds" if ratio <= GA_REGION_TOLERANCE else "does not hold")


def _render_claims(found: list[Claim]) -> list[str]:
    tolerance = f"{TIE_TOLERANCE:.0e}".replace("e-0", "e-")
    return ["## The paper's claims in this model", "",
            f"Medians over seeds; two medians within {tolerance} (relative) of each other are a tie: methods "
            "that converge on the same optimum differ by about 1e-8.", "",
            *(f"* **{c.name}**{c.evidence} **{c.verdict}**." + (f" {c.note}" if c.note else "") for c in found), ""]


def _figures(rep: Reproduction, out: Path, videos: bool) -> list[str]:
    fig_dir = out / "figures"
    fig_dir.mkdir(exist_ok=True)
    tune = scenario_name(*rep.tune_on)
    lines = ["## Figures and videos", ""]
    if rep.runs:
        convergence_over_seeds(rep.runs, fig_dir / "convergence.png", tune)
        lines.append("* Convergence, median and spread over seeds (the paper's Figs. 4-8): "
                     "![convergence](figures/convergence.png)")
    itse_bars({_marked(rep, label): [_stat(rep, label, s, "itse")[0] for s in SCENARIOS] for label in _labels(rep)},
              {_marked(rep, label): values for label, values in paper.TABLE2_ITSE.items()}, SCENARIOS,
              fig_dir / "table2.png")
    lines.append("* Table II as bars: ![table2](figures/table2.png)")
    shown = [label for label in ("untuned", "ga", "ga-gps") if label in rep.gains]
    for scen, (trajectory, disturbance) in SCENARIOS_BY_NAME.items():
        episode = Episode(trajectory=trajectory, disturbance=disturbance, preset=rep.preset,
                          feedforward=rep.feedforward, **rep.scenario)
        traces = {label: trace(episode, rep.gains[label][_best_seed(rep, label)]) for label in shown}
        name = f"joints_{trajectory}{'_D' if disturbance else ''}.png"
        joint_tracking({k: v for k, v in traces.items() if k != "ga"}, fig_dir / name,
                       f"{scen}: desired and actual joint angles")
        lines.append(f"* Joint angles on {scen} (the paper's Figs. 9-12): ![{scen}](figures/{name})")
        if trajectory == "butterfly" and disturbance:
            cartesian_tracking(traces, fig_dir / "cartesian_butterfly_D.png",
                               "butterfly with disturbance: Cartesian path and error")
            lines.append("* Cartesian path and error on butterfly+D (the paper's Figs. 13-14), and below them the "
                         "error norm in mm on one log scale: ![cartesian](figures/cartesian_butterfly_D.png)")
    if videos:
        width, height = rep.protocol.video_size
        for label in [x for x in ("untuned", "ga-gps") if x in rep.gains]:
            name = f"{label}_butterfly_D.mp4"
            render_episode(out / name, rep.gains[label][_best_seed(rep, label)], "butterfly", True,
                           label=f"{label}, {rep.preset} preset", width=width, height=height,
                           fps=rep.protocol.video_fps, preset=rep.preset, feedforward=rep.feedforward,
                           **_frame_free(rep.scenario))
            lines.append(f"* Video, {label} on butterfly+D, desired path blue, tool trace orange, the path's plane "
                         f"in mm below: [{name}]({name})")
    lines.append("")
    return lines


def write_report(rep: Reproduction, out: Path, *, videos: bool = True) -> Path:
    """Write REPORT.md, the CSV tables, figures and videos into `out`; return the report's path."""
    p = rep.protocol
    computed, found = tables(rep), claims(rep)
    header = [
        f"# Reproduction, {rep.preset} preset: Mazhari & Kumar's PID tuning of the PUMA 560 by GA, SA, GPS and "
        "hybrids",
        "",
        _summary(rep, found),
        "",
        _preset_line(rep),
        _physics_line(rep),
        *([f"* Scenario: {describe_scenario(rep.scenario)} (laid over every episode, tuning and scoring; "
             "a robustness condition's own options win)"] if rep.scenario else []),
        f"* Mode: **{p.name}**: {p.seeds} seeds; GA {p.ga_generations} generations of 60; hybrids "
        f"{p.hybrid_generations} GA generations then SA/GPS; SA, GPS, hybrids, CMA-ES, per-joint and least-squares "
        f"{p.evals} "
        "episodes each; MIGO, the classical design on the joint loops' model (per joint the largest ki under "
        "a bound on the maximum sensitivity, the preset's or MIGO's 2.0), one episode, the one that scores it"
        + ("" if p.name == "full" else " (the paper's protocol is `--full`: 500 generations, 5 seeds)"),
        f"* Tuning scenario: **{scenario_name(*rep.tune_on)}** (the paper does not say; option `--tune-on`). "
        "Every tuned gain set is then scored on all four scenarios. GPS and MIGO draw no random numbers, so one "
        "run stands for all their seeds (their spread is zero).",
        "",
        _choices(rep),
        "",
    ]
    for table in computed.values():
        write_csv(out / f"{table.name}.csv", table.columns, table.values())
    body = (_render_table2(computed["table2"], rep) + _render_table3(computed["table3"], rep)
            + _render_table1(computed.get("table1"), rep) + _render_claims(found)
            + _render_paper_preset_claims(found, rep) + _render_budgets(computed["budgets"], rep)
            + _render_ert(computed.get(f"ert_{rep.preset}"), rep, out)
            + _render_robustness(computed.get("robustness"), rep)
            + _render_model_based(computed.get("model_based"), rep)
            + control_terms.render(computed["control_terms"].rows, lambda label: _marked(rep, label),
                                   _options(rep).voltage_limit, " ".join(_bound_note(rep, _labels(rep))))
            + _figures(rep, out, videos) + _render_provenance(rep))
    path = out / "REPORT.md"
    write_text(path, "\n".join(header + body) + "\n")
    return path
