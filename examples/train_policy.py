"""Train a residual PPO policy over the tuned PID (hardware preset, circle) for a few thousand steps, and compare.

Needs the rl extra: pip install torch==2.13.0 && pip install -e ".[rl]".
Run: python examples/train_policy.py   (about 20 s; the budgets of the study behind docs/results/rl/ are in its report)
"""

import tempfile
from pathlib import Path

from puma_env.envs.train import train

with tempfile.TemporaryDirectory() as tmp:
    out = Path(tmp) / "ppo"
    evaluation = train("ppo", "residual", 4096, preset="hardware", trajectory="circle", seed=0, eval_freq=2048,
                       out=out, quiet=True)
    print(f"wrote {', '.join(sorted(p.name for p in out.iterdir()))}")
for controller, scores in evaluation["scores"].items():
    print(f"{controller:24} ITSE {scores['itse']:.6f}")
