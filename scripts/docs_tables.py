"""Tables and figures that the documentation site and the README show, computed from their one source each.

The extras table comes from `pyproject.toml`; the result tables from the committed studies' CSV files under
docs/results/, so a rerun that rewrites those files rewrites every page that cites them. The site calls these
functions at build time (markdown-exec blocks; docs/hooks/paths.py puts this folder on the import path), and
`scripts/refresh_docs_outputs.py` writes the same text into the README's generated regions.
"""

from __future__ import annotations

import csv
import re
import statistics
import tomllib
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"

EXTRA_USES = {
    "test": "`python -m pytest`, `ruff check .`",
    "rl": "`puma560 train`; install PyTorch's CPU build first: `pip install torch==2.13.0`",
    "cluster": "`--scheduler` on `tune`, `evaluate`, `reproduce`",
    "peers": "the methods `optuna-tpe`, `optuna-cma`, `ngopt`",
    "bench": "`examples/benchmark_pymoo.py` (the other benchmark examples need `peers` or nothing)",
    "docs": "this site: `mkdocs serve`, `mkdocs build --strict`, and its browser test",
    "all": "every extra above",
}
"""What each optional extra of pyproject.toml is for (pyproject.toml says what it installs)."""

TIE = 1e-3
"""Methods whose median ITSE lies within this relative distance of the best are named together as the best."""


def extras() -> dict[str, list[str]]:
    """Each optional extra of pyproject.toml and the distributions it installs, by name."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    return {extra: [re.split(r"[\[<>=!~ ;]", requirement, maxsplit=1)[0] for requirement in requirements]
            for extra, requirements in project["optional-dependencies"].items()}


def extras_table() -> str:
    """The extras as a Markdown table: what each installs and what it is for."""
    lines = ["| extra | installs | for |", "|---|---|---|"]
    for extra, names in extras().items():
        installs = "the extras above" if extra == "all" else ", ".join(names)
        lines.append(f"| `{extra}` | {installs} | {EXTRA_USES[extra]} |")
    return "\n".join(lines)


def version() -> str:
    """The package's version, as pyproject.toml takes it (`puma_env.__version__`)."""
    import puma_env

    return puma_env.__version__


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def _g(value: float) -> str:
    return f"{value:.4g}"


def _report_folder(preset: str) -> Path:
    """Where the committed reproduction of `preset` lies: the paper preset's in docs/results, another's in its
    own subfolder."""
    return RESULTS if preset == "paper" else RESULTS / preset


def _circle_erts(preset: str) -> list[dict[str, str]]:
    """The rows on the circle of a committed reproduction's ERT table (its ert_<preset>.csv)."""
    return [r for r in _rows(_report_folder(preset) / f"ert_{preset}.csv") if r["scenario"] == "circle"]


def episodes(value: float) -> str:
    """An episode count (an ERT: a mean, so it may have a fraction): 4 significant digits below 1,000, whole
    episodes with thousands separators above ("33,980", not "3.398e+04"), ∞ for a target no run reached."""
    if value == float("inf"):
        return "∞"
    return _g(value) if value < 1000 else f"{value:,.0f}"


def table2_best(preset: str, scenario: str = "circle") -> tuple[float, float, list[str]]:
    """(untuned ITSE, best median ITSE, the methods within TIE of it) of a committed reproduction's Table II:
    the tuned methods only (not the untuned gains or Table I), and under the hardware preset only gain sets that
    keep the Ms bound."""
    rows = [r for r in _rows(_report_folder(preset) / "table2.csv") if r["scenario"] == scenario]
    untuned = next(float(r["itse_median"]) for r in rows if r["method"] == "untuned")
    tuned = {r["method"]: float(r["itse_median"]) for r in rows
             if r["method"] not in ("untuned", "table1") and r.get("breaks_ms_bound", "False") != "True"}
    best = min(tuned.values())
    return untuned, best, [m for m, v in tuned.items() if v <= best * (1 + TIE)]


def converged_plant(preset: str) -> bool:
    """Whether the committed reproduction of `preset` ran on the converged physics: its report's header says so
    (reports from before the converged physics have no Physics line)."""
    from puma_env.reproduction.report import CONVERGED_PHYSICS

    return CONVERGED_PHYSICS in (_report_folder(preset) / "REPORT.md").read_text().split("## Table II")[0]


def plant_note(preset: str) -> str:
    """", on the plant before the converged physics" where the committed reproduction ran before it, else ""."""
    return "" if converged_plant(preset) else ", on the plant before the converged physics"


def rl_plant_note(preset: str) -> str:
    """", on the plant before the converged physics" where the RL study's section of `preset` says it ran on that
    plant (a section kept from before the converged physics carries a "Plant:" line), else ""."""
    text = (RESULTS / "rl" / "REPORT.md").read_text()
    section = text.split(f"\n## {preset} preset\n", 1)[1].split("\n## ", 1)[0]
    return ", on the plant before the converged physics" if "* Plant: the one before the converged physics" in \
        section else ""


def _median(rows: list[dict[str, str]], key: str) -> float:
    return statistics.median(float(r[key]) for r in rows)


def rl_hardware(scenario: str = "butterfly+D (training)") -> dict[str, float | str]:
    """The hardware RL study on one of its robustness scenarios: the tuned PID, the PID + feedforward, the best
    residual over the PID (its run and median over seeds), the memoryless PPO residual over PID + feedforward, and
    the best residual over PID + feedforward, with memory or without (its run and median over seeds)."""
    rows = [r for r in _rows(RESULTS / "rl" / "robustness.csv") if r["preset"] == "hardware"
            and r["scenario"] == scenario]
    runs = {run: [r for r in rows if r["run"] == run] for run in dict.fromkeys(r["run"] for r in rows)}
    residual = {run: _median(group, "policy_itse") for run, group in runs.items() if run.endswith(" residual")}
    best = min(residual, key=residual.get)
    over_ff = {run: _median(group, "policy_itse") for run, group in runs.items()
               if "residual+ff" in run and "observer=" not in run}
    best_ff = min(over_ff, key=over_ff.get)
    return {"pid": float(rows[0]["tuned_pid_itse"]), "pid_ff": float(rows[0]["tuned_pid_ff_itse"]),
            "best_run": best, "best": residual[best], "residual_ff": over_ff["ppo residual+ff"],
            "best_ff_run": best_ff, "best_ff": over_ff[best_ff]}


def rl_memory(scenario: str = "butterfly+D (training)") -> dict[str, float | str]:
    """The hardware RL study's residuals over PID + feedforward + disturbance observer on one robustness
    scenario: their base and the best run with memory (stacked observations or an LSTM; median over seeds)."""
    rows = [r for r in _rows(RESULTS / "rl" / "robustness.csv") if r["preset"] == "hardware"
            and r["scenario"] == scenario and "observer=" in r["run"]]
    runs = {run: [r for r in rows if r["run"] == run] for run in dict.fromkeys(r["run"] for r in rows)}
    memory = {run: _median(group, "policy_itse") for run, group in runs.items()
              if "+h" in run or run.startswith("recurrent-ppo")}
    best = min(memory, key=memory.get)
    return {"base": float(runs[best][0]["base_itse"]), "best_run": best, "best": memory[best]}


def rl_paper() -> dict[str, float | str]:
    """The paper preset's RL study on butterfly+D: the tuned PID and the best residual (run, median over seeds)."""
    rows = [r for r in _rows(RESULTS / "rl" / "final.csv") if r["preset"] == "paper"]
    runs = {run: [r for r in rows if r["run"] == run] for run in dict.fromkeys(r["run"] for r in rows)}
    residual = {run: _median(group, "itse") for run, group in runs.items() if run.endswith(" residual")}
    best = min(residual, key=residual.get)
    pid = next(float(r["tuned_pid_itse"]) for r in _rows(RESULTS / "rl" / "generalization.csv")
               if r["preset"] == "paper" and r["scenario"] == "butterfly+D (training)")
    return {"pid": pid, "best_run": best, "best": residual[best], "pid_ff": paper_pid_ff()}


def paper_pid_ff() -> float:
    """ITSE on butterfly+D of the paper RL study's base PID with the inverse-dynamics feedforward, on the plant
    the study ran on (`LEGACY_STEPPING` where it ran before the converged physics), so that it stands beside the
    study's own figures (computed: the paper preset's episode takes a fraction of a second)."""
    import puma_env
    from puma_env.episodes.gains import load_gains
    from puma_env.model.options import LEGACY_STEPPING

    gains = load_gains(str(RESULTS / "rl" / "base_gains_paper.json"))
    plant = LEGACY_STEPPING if rl_plant_note("paper") else {}
    return float(puma_env.evaluate(gains, "butterfly", True, feedforward="inverse_dynamics", **plant).itse[0])


def _change(new: float, old: float) -> str:
    return f"{100 * (new / old - 1):+.2g}%"


def _run(run: str) -> str:
    return run.split()[0].upper()


def residual_name(run: str) -> str:
    """A residual run named for a reader: "PPO", "PPO, 16 stacked observations" or "RecurrentPPO"."""
    algo, mode = run.split(" ", 1)
    if algo == "recurrent-ppo":
        return "RecurrentPPO"
    history = [token[1:] for token in mode.split("+") if token.startswith("h") and token[1:].isdigit()]
    return f"{algo.upper()}, {history[0]} stacked observations" if history else algo.upper()


def observer_hardware() -> dict[str, float]:
    """butterfly+D under the hardware preset from the observer study: ITSE per controller."""
    return {r["controller"]: float(r["itse"]) for r in _rows(RESULTS / "observer" / "observer_hardware.csv")
            if r["scenario"] == "butterfly+D (training)"}


def headline_results(link: Callable[[str], str]) -> str:
    """The studies' headline numbers as a Markdown table; `link(path)` turns a path under docs/ into a link of
    the page that shows the table."""
    paper, hardware = table2_best("paper"), table2_best("hardware")
    rl, rl_ff, rlp = rl_hardware(), rl_hardware("payload 2.5 kg, link masses x1.2"), rl_paper()
    dob, memory = observer_hardware(), rl_memory()
    lines = ["| study | scenario | baseline ITSE | best ITSE | report |", "|---|---|---|---|---|",
             f"| the paper's protocol, paper preset{plant_note('paper')} | circle | untuned {_g(paper[0])} | "
             f"{_g(paper[1])} ({', '.join(paper[2])}; median of seeds) | [paper preset]({link('results/REPORT.md')}) |",
             f"| the paper's protocol, hardware preset{plant_note('hardware')} | circle | untuned {_g(hardware[0])} | "
             f"{_g(hardware[1])} ({', '.join(hardware[2])}; median of seeds) | "
             f"[hardware preset]({link('results/hardware/REPORT.md')}) |",
             f"| residual RL over the tuned PID, hardware preset | butterfly+D | tuned PID {_g(rl['pid'])} | "
             f"{_g(rl['best'])} ({_run(rl['best_run'])}, median of seeds, {_change(rl['best'], rl['pid'])}); "
             f"PID + feedforward {_g(rl['pid_ff'])} | [learned controllers]({link('results/rl/REPORT.md')}) |",
             f"| residual RL over PID + feedforward, trained under model error, hardware preset | butterfly+D, "
             f"payload 2.5 kg, links x1.2 | PID + feedforward {_g(rl_ff['pid_ff'])} | {_g(rl_ff['best_ff'])} "
             f"({residual_name(str(rl_ff['best_ff_run']))}, median of seeds, "
             f"{_change(rl_ff['best_ff'], rl_ff['pid_ff'])}); without memory {_g(rl_ff['residual_ff'])} (PPO) | "
             f"[learned controllers]({link('results/rl/REPORT.md')}) |",
             f"| residual RL over the tuned PID, paper preset{rl_plant_note('paper')} | butterfly+D | tuned PID "
             f"{_g(rlp['pid'])} | "
             f"{_g(rlp['best'])} ({_run(rlp['best_run'])}, median of seeds, {_change(rlp['best'], rlp['pid'])}); "
             f"PID + feedforward {_g(rlp['pid_ff'])} | [learned controllers]({link('results/rl/REPORT.md')}) |",
             f"| disturbance observer beside the PID + feedforward, hardware preset | butterfly+D | PID + feedforward "
             f"{_g(dob['PID + FF'])} | {_g(dob['PID + FF + DOB'])} (PID + FF + DOB, "
             f"{_change(dob['PID + FF + DOB'], dob['PID + FF'])}); oracle {_g(dob['oracle'])} | "
             f"[the disturbance observer]({link('results/observer/OBSERVER_hardware.md')}) |",
             f"| residual RL with memory over PID + feedforward + observer, trained under model error, hardware "
             f"preset | butterfly+D | PID + FF + DOB {_g(memory['base'])} | {_g(memory['best'])} "
             f"({residual_name(str(memory['best_run']))}, median of seeds, "
             f"{_change(memory['best'], memory['base'])}) | "
             f"[learned controllers]({link('results/rl/REPORT.md')}) |"]
    return "\n".join(lines)


FACE = 1e-6
"""A gain within this relative distance of its box's bound lies on that face."""


def box_faces(preset: str) -> tuple[int, int, int]:
    """How many of the preset's shipped tuned gains lie on its box's upper face, on its lower face and inside."""
    import numpy as np

    from puma_env.episodes.gains import gain_bounds, load_gains

    gains, (lower, upper) = load_gains("tuned", preset), gain_bounds(preset)
    on_upper, on_lower = np.isclose(gains, upper, rtol=FACE), np.isclose(gains, lower, rtol=FACE)
    return int(on_upper.sum()), int(on_lower.sum()), int(gains.size - on_upper.sum() - on_lower.sum())


def shipped_ms(preset: str) -> list[float]:
    """Each joint loop's Ms of the preset's shipped tuned gains, the others closed (the preset's own servo and
    loop model, `puma_env.episodes.feasibility.loop_model`)."""
    from puma_env.episodes.engine import Episode
    from puma_env.episodes.feasibility import loop_model
    from puma_env.episodes.gains import load_gains

    with Episode(preset=preset, duration=0.01) as episode:
        return [float(ms) for ms in loop_model(episode).sensitivity(load_gains("tuned", preset)[None])[0]]


def reached_within(preset: str, epsilon: str = "0.01") -> dict[str, float]:
    """The methods of a committed reproduction whose runs reached f_best·(1 + epsilon) on the circle, with their
    ERT in episodes (its ert CSV)."""
    return {r["method"]: float(r[f"ERT ε={epsilon}"]) for r in _circle_erts(preset)
            if float(r[f"ERT ε={epsilon}"]) < float("inf")}


def ert_table(preset: str) -> str:
    """A committed reproduction's ERT table on the circle, fastest first (by ε = 0.01, then the coarser
    targets), with its f_best, and how far apart the methods that reach within 1% lie."""
    rows = [r for r in _circle_erts(preset) if r["method"] != "migo"]
    columns = ["ERT ε=1", "ERT ε=0.1", "ERT ε=0.01", "ERT ε=0.001"]
    rows.sort(key=lambda r: [float(r[c]) for c in reversed(columns[:3])])
    lines = [f"f_best = {_g(float(rows[0]['f_best']))}{plant_note(preset)}:", "",
             "| method | " + " | ".join(columns) + " |", "|---|" + "---|" * len(columns)]
    lines += ["| " + r["method"] + " | " + " | ".join(episodes(float(r[c]))
                                                        for c in columns) + " |" for r in rows]
    reached = reached_within(preset)
    reached.pop("migo", None)
    if len(reached) > 1:
        lines += ["", f"{len(reached)} of these methods come within 1% of f_best; they differ by a factor of "
                  f"{max(reached.values()) / min(reached.values()):.0f} in the episodes they need to."]
    return "\n".join(lines)


def presets_compared() -> str:
    """The two presets side by side, from their committed reproductions and their shipped tuned gains: the best
    median ITSE on the circle, the methods that reach it, the untuned ITSE and where the best gains lie."""
    best = {p: table2_best(p) for p in ("paper", "hardware")}
    reached = {p: reached_within(p) for p in best}
    faces = {p: box_faces(p) for p in best}
    ms = shipped_ms("hardware")

    def winners(preset: str) -> str:
        names = best[preset][2]
        return f"{_g(best[preset][1])}, {len(names)} methods tied" if len(names) > 1 else \
            f"{names[0]} {_g(best[preset][1])} (median)"

    def where(preset: str) -> str:
        upper, lower, inside = faces[preset]
        parts = [f"{n} on its {face} face" for n, face in ((upper, "upper"), (lower, "lower")) if n]
        return ", ".join([*parts, f"{inside} inside"]) + " the box"

    def ert(preset: str) -> str:
        return "; ".join(f"{m} {episodes(v)}" for m, v in sorted(reached[preset].items(), key=lambda item: item[1]))

    lines = ["| | paper preset | hardware preset |", "|---|---|---|",
             f"| best ITSE on the circle, full protocol | {winners('paper')} | {winners('hardware')} |",
             f"| methods whose runs reach within 1% of f_best (ERT, episodes) | {ert('paper')} | {ert('hardware')} |",
             f"| the untuned gains' ITSE on the circle | {_g(best['paper'][0])} | {_g(best['hardware'][0])} |",
             f"| the shipped tuned gains (18) | {where('paper')} | {where('hardware')}, on the Ms bound "
             f"(Ms {min(ms):.3f}-{max(ms):.3f} per joint) |"]
    notes = [f"The {p} preset's reproduction (the first three rows) ran on the plant before the converged "
             f"physics; its shipped gains are tuned on the converged one." for p in best if not converged_plant(p)]
    return "\n".join(lines + (["", *notes] if notes else []))


def rl_study_table() -> str:
    """The RL study's medians on butterfly+D per preset, beside the PID baselines."""
    rl, rlp = rl_hardware(), rl_paper()
    lines = ["| preset | tuned PID | best residual over it | tuned PID + inverse-dynamics feedforward | "
             "residual over that, trained under model error |", "|---|---|---|---|---|",
             f"| hardware | {_g(rl['pid'])} | {_g(rl['best'])} ({_run(rl['best_run'])}, "
             f"{_change(rl['best'], rl['pid'])}) | {_g(rl['pid_ff'])} | {_g(rl['residual_ff'])} "
             f"(PPO, {_change(rl['residual_ff'], rl['pid_ff'])}) |",
             f"| paper{rl_plant_note('paper')} | {_g(rlp['pid'])} | {_g(rlp['best'])} "
             f"({_run(rlp['best_run'])}, "
             f"{_change(rlp['best'], rlp['pid'])}) | {_g(rlp['pid_ff'])} | not run |"]
    return "\n".join(lines)


def rl_timesteps(preset: str = "hardware", run: str = "ppo residual") -> int:
    """The environment steps a run of the committed RL study took, to two significant digits (PPO rounds its
    budget up to whole rollouts)."""
    steps = max(float(r["env_steps"]) for r in _rows(RESULTS / "rl" / "final.csv")
                if r["preset"] == preset and r["run"] == run)
    return int(float(f"{steps:.2g}"))
