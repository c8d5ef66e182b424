"""Figures written as PNG (matplotlib, no display needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from tuners import Result


def convergence_plot(result: Result, path: str | Path, title: str | None = None) -> None:
    """Best (and mean) ITSE per iteration, like the paper's Figs. 4-8; log scale."""
    it = np.array([r.iteration for r in result.history])
    best = np.array([r.best for r in result.history])
    mean = np.array([r.mean for r in result.history])
    fig, ax = plt.subplots(figsize=(7, 4.2), dpi=120)
    ax.plot(it, best, label="best", color="tab:blue", lw=1.8)
    finite = np.isfinite(mean)
    if finite.any():
        ax.plot(it[finite], mean[finite], label="mean", color="tab:orange", lw=1.0, alpha=0.8)
    switch = result.extra.get("switch_iteration")
    if switch is not None:
        ax.axvline(switch, color="grey", ls="--", lw=1, label=f"switch after iteration {switch}")
    ax.set_yscale("log")
    ax.set_xlabel("iteration (generation)")
    ax.set_ylabel("ITSE")
    ax.set_title(title or f"{result.method}: best ITSE {result.fun:.4g} after {result.nfev} evaluations")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
