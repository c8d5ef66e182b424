"""Tune the PID on the circle with least-squares and CMA-ES at a small budget, and score the result everywhere.

Run: python examples/tune_pid.py   (about 20 s)
"""

import tempfile
from pathlib import Path

import puma_env

BUDGET = 150  # episodes per method; the paper's protocol is 28,503

with tempfile.TemporaryDirectory() as tmp:
    for method in ("least-squares", "cma"):
        out = Path(tmp) / method
        run = puma_env.tune(method, "circle", seed=0, max_evals=BUDGET, out=out, quiet=True)
        print(f"{method}: ITSE {run.result.fun:.4f} on the circle after {run.result.nfev} episodes")
        for scenario, scores in run.scenarios.items():
            print(f"    {scenario:12} ITSE {float(scores.itse[0]):.4f}")
        print(f"    wrote {', '.join(sorted(p.name for p in out.iterdir()))}")
