"""Regenerate every recorded output of the documentation and the README from its commands, in one run.

An output too slow to compute at each `mkdocs build` (the fast ones are markdown-exec blocks in the pages) is an
entry of RECORDED: steps, each a shell command or Python code, run in a fresh directory in which `docs/`,
`examples/` and `benchmarks/` of this repository are linked, so that the commands print the paths a reader sees.
The script writes what the steps print to docs/outputs/NAME.json (with the commands and the commit) and renders it to
docs/outputs/NAME.md, which the pages include (pymdownx.snippets); the README's generated regions, between
`<!-- generated: NAME -->` and `<!-- end generated -->`, are rewritten from the same files and from
scripts/docs_tables.py. tests/test_docs_outputs.py reruns the outputs marked fast, and tests/test_examples.py
every example, and fails when one prints something else (numbers compared to the entry's relative tolerance).

After a change to the simulator, the tuners or the CLI's output:

    python scripts/refresh_docs_outputs.py            # every output, then the README (about 3 min on 2 cores)
    python scripts/refresh_docs_outputs.py NAME ...   # only these outputs, then the README
    python scripts/refresh_docs_outputs.py --readme   # only the README's regions, from the recorded files
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # docs_tables, when imported by the tests

import docs_tables

ROOT = Path(__file__).resolve().parents[1]
OUTPUTS = ROOT / "docs" / "outputs"
README = ROOT / "README.md"
LINKED = ("docs", "examples", "benchmarks")
"""Folders of the repository linked into each entry's run directory."""
WALL_TIME = r"\d+(\.\d+)? s\b"
"""Wall times, which differ from run to run: masked when outputs are compared."""
NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?inf\b|nan\b")


@dataclasses.dataclass(frozen=True)
class Step:
    code: str
    """A shell command (run by bash) or, with `python`, Python source run by this interpreter."""
    python: bool = False
    shown: bool = True
    """False for a set-up step: run, but neither it nor its output is shown."""
    output: bool = True
    """False: the command is shown, its output elided as "..."."""
    markdown: bool = False
    """True: the output is Markdown (tables), rendered below the command instead of shown as console text."""


@dataclasses.dataclass(frozen=True)
class Recorded:
    name: str
    steps: tuple[Step, ...]
    fast: bool = True
    """Whether tests/test_docs_outputs.py reruns it (examples are rerun by tests/test_examples.py instead)."""
    rtol: float = 1e-4
    """Relative tolerance for the numbers when a rerun is compared with the recorded output."""
    volatile: tuple[str, ...] = (WALL_TIME,)
    """Regular expressions of the parts that differ from run to run, masked when outputs are compared."""
    timeout: float = 900.0
    """s each step may take before the refresh gives up on it."""


def console(*commands: str, **kwargs) -> tuple[Step, ...]:
    return tuple(Step(command, **kwargs) for command in commands)


def example(name: str) -> Recorded:
    """The output of `python examples/NAME.py`, rerun by tests/test_examples.py."""
    return Recorded(f"example-{name}", console(f"python examples/{name}.py"), fast=False)


ELLIPSE = Step('''import numpy as np

t = np.linspace(0.0, 3.0, 301)
x = 0.35 + 0.10 * np.cos(2 * np.pi * t / 3.0)
y = 0.20 + 0.05 * np.sin(2 * np.pi * t / 3.0)
np.savetxt("ellipse.csv", np.column_stack([t, x, y, np.full_like(t, 0.15)]),
           delimiter=",", header="t,x,y,z", comments="", fmt="%.6g")''', python=True)
TUNE_LS = "puma560 tune --method least-squares --max-evals 200 --seed 0 --out runs/ls"
RENDER = "puma560 render --gains runs/ls/gains.json --trajectory butterfly --disturbance --out butterfly.mp4"
POLICY = "docs/results/rl/policies/hardware-ppo-residual"
ENV_LOOP = '''import gymnasium as gym
import numpy as np
import puma_env  # registers Puma560Track-v0; gym.make("puma_env:Puma560Track-v0") works without the import

env = gym.make("Puma560Track-v0", trajectory="butterfly", disturbance=True)
obs, info = env.reset(seed=0)
total, done = 0.0, False
while not done:
    obs, reward, terminated, truncated, info = env.step(np.zeros(18, np.float32))  # 0: the untuned gains
    total += reward
    done = terminated or truncated
print(obs.shape, round(total, 2), round(info["itse"], 2))  # the return is exactly -ITSE'''

RECORDED = (
    Recorded("quickstart-evaluate", (Step('''import puma_env

result = puma_env.evaluate([puma_env.untuned_gains(), puma_env.TABLE1_GAINS], "circle")
print(result.itse)''', python=True),)),
    Recorded("env-loop", (Step(ENV_LOOP, python=True),)),
    Recorded("tune-least-squares", console(TUNE_LS)),
    Recorded("render-butterfly", (Step(TUNE_LS + " --quiet", shown=False), Step(RENDER)), fast=False),  # 1.5 min
    Recorded("history-csv", (Step(TUNE_LS + " --quiet", shown=False), Step("head -3 runs/ls/history.csv")),
             volatile=(WALL_TIME, r",[\d.]+$")),  # and the wall-time column
    Recorded("analyze-hardware", console("puma560 analyze --gains tuned --preset hardware")),
    Recorded("evaluate-tuned-hardware", console("puma560 evaluate --gains tuned --preset hardware")),
    Recorded("evaluate-feedforward",
             console("puma560 evaluate --gains tuned --preset hardware --feedforward inverse_dynamics")),
    Recorded("evaluate-observer",
             console("puma560 evaluate --gains tuned --preset hardware --trajectory butterfly --disturbance "
                     "--feedforward inverse_dynamics --observer dob")),
    Recorded("evaluate-computed-torque",
             console("puma560 evaluate --gains untuned --preset hardware --controller computed_torque")),
    Recorded("ellipse-file", (ELLIPSE, Step("head -3 ellipse.csv"))),
    Recorded("ellipse-payload", (Step(ELLIPSE.code, python=True, shown=False), Step('''import puma_env
from puma_env.episodes.gains import tuned_gains
from puma_env.episodes.path_files import read_path_file

path = read_path_file("ellipse.csv")
for payload in (0.0, 2.5):
    print(payload, puma_env.evaluate([puma_env.untuned_gains(), tuned_gains()], path, payload=payload).itse)''',
                                                                                         python=True))),
    Recorded("ellipse-tuned-gains", (Step(ELLIPSE.code, python=True, shown=False), *console(
        "puma560 evaluate --gains tuned --preset hardware --payload 2.5 --trajectory ellipse.csv"))),
    Recorded("ellipse-tune", (Step(ELLIPSE.code, python=True, shown=False),
                              Step("puma560 tune --method least-squares --preset hardware --payload 2.5 "
                                   "--trajectory ellipse.csv --max-evals 150 --out runs/ellipse", output=False),
                              Step("puma560 evaluate --gains runs/ellipse/gains.json --preset hardware "
                                   "--payload 2.5 --trajectory ellipse.csv")), fast=False),  # 150 hardware episodes
    Recorded("train-ppo", console("puma560 train --algo ppo --preset hardware --trajectory circle --timesteps 4096 "
                                  "--eval-freq 2048 --seed 0 --out runs/ppo")),
    Recorded("evaluate-policy", console(f"puma560 evaluate --policy {POLICY}",
                                        f"puma560 evaluate --policy {POLICY} --trajectory circle"), fast=False),
    Recorded("evaluate-policy-ff", console(f"puma560 evaluate --policy {POLICY}-ff",
                                           f"puma560 evaluate --policy {POLICY}-ff --payload 2.5 --mass-scale 1.2"),
             fast=False),  # half a minute each on 2 cores
    Recorded("nonlinear-boundary", console("python benchmarks/nonlinear_boundary.py", markdown=True),
             fast=False),  # a minute
    Recorded("plant-cost", console("python benchmarks/plant_convergence.py --cost-only", markdown=True),
             fast=False),  # six minutes; a timing, so never compared
    Recorded("bench-feedforward", console("python benchmarks/bench_feedforward.py --skip-cost", markdown=True),
             fast=False),  # half a minute
    Recorded("bench-tuners-migo", console("python benchmarks/bench_tuners.py --migo", markdown=True),
             fast=False),  # a minute
    Recorded("hardware-ms-reach", console("python benchmarks/hardware_optimum.py --skip-acceptance --ms-reach",
                                          markdown=True), fast=False, timeout=3600.0),  # 7-20 minutes
    *(example(path.stem) for path in sorted((ROOT / "examples").glob("*.py"))),
)
BY_NAME = {entry.name: entry for entry in RECORDED}

README_REGIONS = {
    "quickstart-evaluate": lambda: fragment(BY_NAME["quickstart-evaluate"], load("quickstart-evaluate"), True),
    "tune-least-squares": lambda: fragment(BY_NAME["tune-least-squares"], load("tune-least-squares"), True),
    "render-butterfly": lambda: fragment(BY_NAME["render-butterfly"], load("render-butterfly"), True),
    "env-loop": lambda: fragment(BY_NAME["env-loop"], load("env-loop"), True),
    "results": lambda: docs_tables.headline_results(lambda path: f"docs/{path}"),
}
"""The README's generated regions and what fills each."""


def run(entry: Recorded, where: Path | None = None) -> list[str]:
    """What each step of `entry` prints to stdout, run in a fresh directory (or `where`)."""
    with tempfile.TemporaryDirectory() as tmp:
        cwd = Path(where or tmp)
        for folder in LINKED:
            (cwd / folder).symlink_to(ROOT / folder)
        env = {**os.environ, "PATH": os.pathsep.join([str(Path(sys.executable).parent), os.environ["PATH"]]),
               "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
               "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
        outputs = []
        for step in entry.steps:
            command = [sys.executable, "-c", step.code] if step.python else ["bash", "-c", step.code]
            done = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=entry.timeout)
            if done.returncode != 0:
                raise RuntimeError(f"{entry.name}: {step.code.splitlines()[0]} exited {done.returncode}:\n"
                                   f"{done.stderr[-2000:]}")
            outputs.append(done.stdout.rstrip("\n"))
        return outputs


def commit() -> str:
    """The short hash of HEAD, and a note when files other than the recorded outputs differ from it."""
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                          check=True).stdout.strip()
    changed = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                             capture_output=True, text=True, check=True).stdout.splitlines()
    others = [line for line in changed if not line[3:].startswith(("docs/outputs/", "README.md"))]
    return head + (" with uncommitted changes" if others else "")


def load(name: str) -> dict:
    return json.loads((OUTPUTS / f"{name}.json").read_text())


def fragment(entry: Recorded, record: dict, readme: bool = False) -> str:
    """Markdown of the shown steps and their outputs, with the line that says where the output comes from."""
    blocks: list[str] = []
    shell: list[str] = []

    def close_shell() -> None:
        if shell:
            blocks.append("```console\n" + "\n".join(shell) + "\n```")
            shell.clear()

    for step, output in zip(entry.steps, record["outputs"], strict=True):
        if not step.shown:
            continue
        if step.python:
            close_shell()
            blocks.append(f"```python\n{step.code}\n```")
            if output:
                blocks.append(f"```text\n{output}\n```")
        else:
            shell.append("$ " + step.code)
            if output and step.markdown:
                close_shell()
                blocks.append(output)
            elif output:
                shell.append(output if step.output else "...")
    close_shell()
    note = f"Output recorded at commit {record['commit']}"
    note += (f"; the tests check that it is current, numbers to within {entry.rtol:.2%}." if entry.fast
             or entry.name.startswith("example-") else ".")
    blocks.append(f"*{note}*" if readme else f"{note}\n{{ .recorded }}")
    return "\n\n".join(blocks) + "\n"


def write(entry: Recorded, outputs: list[str]) -> None:
    OUTPUTS.mkdir(exist_ok=True)
    record = {"name": entry.name, "commands": [step.code for step in entry.steps], "commit": commit(),
              "outputs": outputs}
    (OUTPUTS / f"{entry.name}.json").write_text(json.dumps(record, indent=1) + "\n")
    (OUTPUTS / f"{entry.name}.md").write_text(fragment(entry, record))


def readme_text(text: str) -> str:
    """`text` (the README) with every generated region filled anew."""
    def fill(match: re.Match) -> str:
        name = match.group(2)
        if name not in README_REGIONS:
            raise KeyError(f"README.md: no generator for the region {name!r}; known: {', '.join(README_REGIONS)}")
        return f"{match.group(1)}{README_REGIONS[name]().rstrip()}\n{match.group(3)}"

    return re.sub(r"(<!-- generated: (\S+) -->\n).*?(<!-- end generated -->)", fill, text, flags=re.S)


def same(entry: Recorded, recorded: str, fresh: str) -> str | None:
    """None when `fresh` matches `recorded` (text exactly, numbers within the entry's rtol, volatile parts
    masked), else the first difference."""
    def parts(text: str) -> tuple[list[str], list[float]]:
        for pattern in entry.volatile:
            text = re.sub(pattern, "<volatile>", text, flags=re.M)
        return NUMBER.split(text), [float(n) for n in NUMBER.findall(text)]

    (words_a, numbers_a), (words_b, numbers_b) = parts(recorded), parts(fresh)
    if words_a != words_b or len(numbers_a) != len(numbers_b):
        lines = [(a, b) for a, b in zip(recorded.splitlines(), fresh.splitlines(), strict=False) if a != b]
        return f"text differs: {lines[0] if lines else (recorded[-200:], fresh[-200:])}"
    for a, b in zip(numbers_a, numbers_b, strict=True):
        if not (a == b or math.isclose(a, b, rel_tol=entry.rtol)):
            return f"{b:g} where the recorded output shows {a:g} (relative tolerance {entry.rtol:g})"
    return None


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("names", nargs="*", help=f"outputs to refresh (default: all): {', '.join(BY_NAME)}")
    parser.add_argument("--readme", action="store_true", help="only rewrite the README's regions")
    args = parser.parse_args(argv)
    unknown = [name for name in args.names if name not in BY_NAME]
    if unknown:
        parser.error(f"unknown output {', '.join(unknown)}; known: {', '.join(BY_NAME)}")
    if not args.readme:
        for entry in [BY_NAME[name] for name in args.names] or RECORDED:
            print(f"{entry.name}: {'; '.join(step.code.splitlines()[0] for step in entry.steps)}", flush=True)
            write(entry, run(entry))
    README.write_text(readme_text(README.read_text()))
    print("wrote README.md")


if __name__ == "__main__":
    main()
