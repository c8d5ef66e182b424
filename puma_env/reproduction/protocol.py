"""What a reproduction runs and what it produced: its protocol (budgets), the conditions of its robustness
study, and `Reproduction`, the results the report is rendered from.

Kept apart from `reproduce` (which runs) and `report` (which renders) so that both can import it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from puma_env.episodes.disturbance import load_step_and_chirp
from puma_env.episodes.metrics import EpisodeResult
from puma_env.reproduction import paper
from puma_env.reproduction.tuning import PAPER_EVALS, PAPER_GENERATIONS
from tuners import CMAES, GA, GPS, MIGO, SA, Hybrid, LeastSquares, PerJoint, Result

TUNED_METHODS = (*paper.METHODS[1:], "cma", "per-joint", "least-squares", "migo")
"""Methods that tune: the paper's, CMA-ES, per-joint CMA-ES, least-squares and the classical design MIGO (no episode
but the one that scores it); "untuned" (k0) and "table1" (the paper's GA-GPS gains) are scored beside them."""


@dataclass(frozen=True)
class Protocol:
    """Budgets of a reproduction run."""

    name: str
    seeds: int
    ga_generations: int
    hybrid_generations: int
    evals: int
    video_size: tuple[int, int]
    video_fps: int

    def method(self, name: str) -> object:
        """The configured optimizer of a method under this protocol."""
        return {
            "ga": GA(),
            "sa": SA(),
            "gps": GPS(),
            "ga-sa": Hybrid(GA(), SA(), first_iterations=self.hybrid_generations),
            "ga-gps": Hybrid(GA(), GPS(), first_iterations=self.hybrid_generations),
            "cma": CMAES(),
            "per-joint": PerJoint(),
            "least-squares": LeastSquares(),
            "migo": MIGO(),
        }[name]

    def budget(self, name: str) -> dict:
        return {"generations": self.ga_generations} if name == "ga" else {"max_evals": self.evals}


def tuning_jobs(protocol: Protocol, methods: tuple[str, ...]) -> list[tuple[str, int]]:
    """(method, seed) of every tuning run of a reproduction: a method that draws no random numbers (GPS) gives one
    run for every seed, so it runs once."""
    return [(name, seed) for name in methods
            for seed in range(1 if protocol.method(name).deterministic else protocol.seeds)]


def run_path(out: Path, name: str, seed: int) -> Path:
    """The directory of a reproduction's tuning run of `name` with `seed`."""
    return out / "runs" / f"{name}-seed{seed}"


FULL = Protocol("full", seeds=5, ga_generations=PAPER_GENERATIONS, hybrid_generations=paper.HYBRID_GA_GENERATIONS,
                evals=PAPER_EVALS, video_size=(640, 480), video_fps=30)
"""The paper's settings: GA 500 generations of 60, hybrids 50 GA generations then SA/GPS, every other
method the GA's 28,503 episodes; five seeds."""
QUICK = Protocol("quick", seeds=2, ga_generations=10, hybrid_generations=5, evals=550, video_size=(480, 360),
                 video_fps=20)
"""Minutes on a laptop: GA 10 generations, hybrids 5 GA generations, 550 episodes per method, two seeds. (600
before the converged physics, which costs about twice as much per episode: 550 keeps the README's main job within
4 minutes on 2 cores.)"""

ROBUSTNESS_VARIANTS: dict[str, dict] = {
    "nominal": {},
    "payload 1 kg": {"payload": 1.0},
    "payload 2.5 kg": {"payload": 2.5},
    "link masses -20%": {"mass_scale": 0.8},
    "link masses +20%": {"mass_scale": 1.2},
    "friction -20%": {"friction_scale": 0.8},
    "friction +20%": {"friction_scale": 1.2},
    "step + chirp disturbance": {"disturbance": load_step_and_chirp},
}
"""Conditions beyond the paper under which the tuned gains are scored (the PUMA's rated payload is 2.5 kg)."""


@dataclass
class Reproduction:
    """Everything the report needs."""

    protocol: Protocol
    tune_on: tuple[str, bool]
    preset: str = "paper"
    """The episode preset everything was tuned and scored under (`puma_env.episodes.presets`)."""
    feedforward: str | None = None
    """The feedforward every run was tuned and scored with (`puma_env.episodes.feedforward`), or None."""
    scenario: dict = field(default_factory=dict)
    """Episode options every run was tuned and every gain set scored with, beyond the paper's (payload,
    mass_scale, ...: the scenario flags, `puma_env.scenario_args`); a robustness condition's own options win."""
    runs: dict[str, list[Result]] = field(default_factory=dict)
    gains: dict[str, list[np.ndarray]] = field(default_factory=dict)
    scores: dict[str, dict[str, list[EpisodeResult]]] = field(default_factory=dict)
    """Per label and scenario, one result per gain set; a gain set that breaks the preset's Ms bound is scored
    by the same episode without the bound (`reproduce.score_beyond_bound`) and marked in `breaks_bound`."""
    breaks_bound: dict[str, list[bool]] = field(default_factory=dict)
    """Per label, for each of its gain sets, whether it breaks the preset's Ms bound (never, without a bound)."""
    robustness: dict[str, dict[str, list[float]]] = field(default_factory=dict)
    wall_time: dict[str, list[float]] = field(default_factory=dict)
    model_based: dict = field(default_factory=dict)
    """The PID beside model-based control (`puma_env.reproduction.model_based`): "scores" per controller and
    condition (ITSE, ISEX, ISEY), the re-tuning run's "retuned_nfev" and "retuned_fun", and the computed-torque
    tuning run's "computed_torque_nfev", "computed_torque_fun" and "computed_torque_gains"."""
    projected_tuning_time: float | None = None
    """The tuning time projected before the runs (`projection.projected_seconds`), s; None when not projected."""
    tuning_time: float = 0.0
    """This invocation's wall time of its tuning runs, finished runs loaded included, s."""
    total_time: float = 0.0
    """This invocation's wall time, s, from the first tuning run to the end of the scoring."""
    concurrent: bool = False
    """Whether this invocation ran its tuning runs concurrently (on a cluster, one thread each)."""
    reproduction_time: float = 0.0
    """The whole reproduction's wall time, s, over all its invocations up to the report
    (`puma_env.reproduction.invocations`)."""
    invocations: int = 1
    """How many invocations the reproduction has had, the one that writes the report included."""
    commits: tuple[str | None, ...] = ()
    """Each invocation's commit, oldest first; None where its entry predates the record."""
    command: str = "puma_env.reproduction.reproduce.reproduce(...)"
