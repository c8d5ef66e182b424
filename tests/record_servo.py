"""Print the servo cases' records at the default stepping, as Python literals for tests/test_servo_recorded.py."""
import pprint
import sys
from pathlib import Path

import numpy as np

from puma_env.episodes.engine import Episode, trace
from puma_env.episodes.tracking import TrackingBatch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import test_servo_recorded as t

out = {}
for name, options in t.CASES.items():
    gains = t.CT_GAINS if options.get("controller") == "computed_torque" else t.PID_GAINS
    with Episode(duration=2.0, **options) as episode:
        r = episode.run(gains, nthread=1)
        q = [trace(episode, g).q[list(t.ROWS)].tolist() for g in gains]
    out[name] = {"itse": r.itse.tolist(), "isex": r.isex.tolist(), "isey": r.isey.tolist(), "q": q}
batch = TrackingBatch(4, action_mode="residual", preset="hardware", duration=0.055, disturbance=True,
                      ms_bound=None, feedforward="inverse_dynamics", randomize=t.RANGES, initial_noise=0.01)
batch.restart(np.ones(4, bool), [np.random.default_rng(i) for i in range(4)])
rewards = []
for a in np.random.default_rng(1).uniform(-1, 1, (5, 4, 6)):
    reward, _, _ = batch.step(a, batch.step_index < batch.nsteps)
    rewards.append(reward.tolist())
tracking = {"rewards": rewards, "q": batch.state[:, 1:7].tolist(), "integral": batch.integral.tolist()}
print("CONVERGED = " + pprint.pformat({"episodes": out, "tracking": tracking}, width=116, compact=True))
