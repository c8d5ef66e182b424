"""Reproduce the paper at a tiny budget: every method tuned once (2 GA generations, 40 episodes), the report written.

The paper's protocol is `puma560 reproduce --full` (500 generations, 28,503 episodes per method, 5 seeds);
`--quick` is the two-seed version. This script shows the same pipeline end to end in under a minute.

Run: python examples/reproduce_paper.py
"""

import dataclasses
import tempfile
from pathlib import Path

from puma_env.reproduction.reproduce import QUICK, reproduce

TINY = dataclasses.replace(QUICK, seeds=1, ga_generations=2, evals=40)

with tempfile.TemporaryDirectory() as tmp:
    out = Path(tmp) / "results"
    reproduce(out, protocol=TINY, quiet=True, videos=False, robustness=False)
    report = (out / "REPORT.md").read_text().splitlines()
    table = report.index("### circle")  # Table II on the circle: this model's ITSE beside the paper's
    print("\n".join(report[table:table + 16]))
    print(f"wrote {out.name}/REPORT.md, {len(list(out.glob('*.csv')))} CSV tables, "
          f"{len(list((out / 'figures').glob('*.png')))} figures")
