"""Your own path and payload: an ellipse from a CSV file, scored with and without the rated 2.5 kg at the tool.

Run: python examples/own_path_and_payload.py   (a few seconds)
"""

import tempfile
from pathlib import Path

import numpy as np

import puma_env
from puma_env.episodes.gains import tuned_gains
from puma_env.episodes.path_files import read_path_file

# An ellipse in the paper's plane (z = 0.15 m), 0.2 m by 0.1 m around the circle's centre, once round in 3 s.
t = np.linspace(0.0, 3.0, 301)
x = 0.35 + 0.10 * np.cos(2 * np.pi * t / 3.0)
y = 0.20 + 0.05 * np.sin(2 * np.pi * t / 3.0)
z = np.full_like(t, 0.15)

with tempfile.TemporaryDirectory() as tmp:
    csv = Path(tmp) / "ellipse.csv"
    np.savetxt(csv, np.column_stack([t, x, y, z]), delimiter=",", header="t,x,y,z", comments="")
    path = read_path_file(csv)  # resampled to 1 ms, every row checked for reach and joint limits

gains = {"untuned k0": puma_env.untuned_gains(), "tuned": tuned_gains()}
print(f"{'ITSE on the ellipse':24}" + "".join(f"{name:>12}" for name in gains))
for payload in (0.0, 2.5):
    result = puma_env.evaluate(list(gains.values()), path, payload=payload)
    print(f"{f'payload {payload} kg':24}" + "".join(f"{itse:12.4g}" for itse in result.itse))
