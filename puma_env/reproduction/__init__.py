"""Tuning runs and the paper's reproduction over them.

- `paper`: the paper's published numbers (Tables I-III, settings), once.
- `tuning`: the episode ITSE as the tuners' objective; `tune` and its run files.
- `protocol`: a reproduction's budgets and robustness conditions, and its results (`Reproduction`).
- `reproduce`: every method over seeds on the paper's scenarios, resumable.
- `report`: REPORT.md with its CSV tables, claims, budgets and robustness.
- `figures`: convergence, tracking and bar plots (PNG).
"""
