"""Score gain sets: the untuned gains k0, the paper's Table I and the shipped tuned gains on all four scenarios.

Run: python examples/score_gains.py   (a few seconds)
"""

import puma_env
from puma_env.episodes.gains import tuned_gains

GAIN_SETS = {"untuned k0": puma_env.untuned_gains(), "Table I": puma_env.TABLE1_GAINS, "tuned": tuned_gains()}
SCENARIOS = {"circle": ("circle", False), "circle+D": ("circle", True),
             "butterfly": ("butterfly", False), "butterfly+D": ("butterfly", True)}

print(f"{'ITSE':12}" + "".join(f"{name:>14}" for name in GAIN_SETS))
for scenario, (trajectory, disturbance) in SCENARIOS.items():
    # One call scores every gain set: the episodes run in parallel.
    result = puma_env.evaluate(list(GAIN_SETS.values()), trajectory, disturbance)
    print(f"{scenario:12}" + "".join(f"{itse:14.4g}" for itse in result.itse))
