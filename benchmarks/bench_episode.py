"""Episode engine speed and memory, measured side by side in one run.

Prints per 1 ms sample the cost of (a) the engine (`Episode.run`: the servo
law and one RK4-forward step per sample in the compiled loop, scoring), (b)
the same episodes with the legacy stepping (one MuJoCo Euler step per sample,
`LEGACY_STEPPING`), (c) the plain-Python paper loop of tests/reference (PID in
numpy, the Runge-Kutta step written out); the engine's 1 -> 2 thread speed-up;
episodes per second; the projected wall time of the paper's GA protocol
(60 x 500 episodes); and the hardware preset's cost against the paper
preset's for the same 60 gain sets (its servo stepped outside the model), with
every episode simulated (Ms bound off) and as the preset runs them (gain sets
breaking the bound are not simulated), and for the small batches that CMA-ES and the per-joint
tuner evaluate; the inverse-dynamics feedforward's cost (`bench_feedforward`); and computed torque's
cost against the PID's on both presets (`bench_computed_torque`).

Then the footprint, each figure in a fresh interpreter: the time `import puma_env` takes and whether it
loaded numba or scipy.signal; the peak RSS of a 60-episode butterfly batch with disturbance on the paper
and on the hardware preset; and the episodes' cost per arm and sample of the PID on both presets and of
computed torque (60 butterfly+D episodes, Ms bound off, one thread). With `--against DIR` (another checkout
of the project, e.g. an older commit) those of DIR are timed beside this one's, alternately, and their
ratios printed.

Run: python benchmarks/bench_episode.py [--footprint-only] [--against DIR]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from functools import partial
from pathlib import Path

import mujoco
import numpy as np

from puma_env.episodes.engine import Episode
from puma_env.episodes.gains import gain_bounds
from puma_env.model.options import LEGACY_STEPPING

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from reference import paper_loop
from timing import best_of

POPULATION = 60
GENERATIONS = 500
REPEATS = 3
SMALL_BATCHES = (7, 12)
"""The batches of a per-joint stage (7) and of CMA-ES in 18 dimensions (12): the stepping's fixed costs show there."""
_timed = partial(best_of, repeats=REPEATS)


def _population(seed: int = 0) -> np.ndarray:
    lo, hi = gain_bounds()
    rng = np.random.default_rng(seed)
    return np.exp(rng.uniform(np.log(lo), np.log(hi), size=(POPULATION, 18)))


ROOT = Path(__file__).resolve().parent.parent
_VMHWM = ("print(next(line.split()[1] for line in open('/proc/self/status') if line.startswith('VmHWM')))\n")
"""VmHWM: the process's own peak (ru_maxrss would include the parent's at fork)."""


def _fresh(code: str, pythonpath: Path = ROOT) -> str:
    """The last line `code` prints in a fresh interpreter that imports the project from `pythonpath`."""
    env = {**os.environ, "PYTHONPATH": str(pythonpath)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env,
                         cwd=pythonpath)
    return out.stdout.strip().splitlines()[-1]


def _import_seconds(pythonpath: Path = ROOT) -> tuple[float, list[str]]:
    """Best of REPEATS: seconds `import puma_env` takes, and which of numba and scipy.signal it loaded."""
    code = ("import sys, time\nstart = time.perf_counter()\nimport puma_env\nseconds = time.perf_counter() - start\n"
            "print(seconds, *[m for m in ('numba', 'scipy.signal') if m in sys.modules])\n")
    runs = [_fresh(code, pythonpath).split() for _ in range(REPEATS)]
    return min(float(run[0]) for run in runs), runs[0][1:]


def _peak_rss_mb(preset: str, pythonpath: Path = ROOT) -> float:
    code = (
        "import numpy as np\n"
        "from puma_env.episodes.engine import evaluate\n"
        "from puma_env.episodes.gains import untuned_gains\n"
        f"evaluate(np.tile(untuned_gains({preset!r}), ({POPULATION}, 1)), 'butterfly', True, preset={preset!r})\n"
        + _VMHWM
    )
    return int(_fresh(code, pythonpath)) / 1024


SERVO_LOOP = """
import time
import numpy as np
from puma_env.episodes.controllers import gain_bounds
from puma_env.episodes.engine import Episode

controller = {controller!r}
lo, hi = gain_bounds(controller)
gains = np.exp(np.random.default_rng(0).uniform(np.log(lo), np.log(hi), size=({population}, len(lo))))
options = {{"ms_bound": None}} if {preset!r} == "hardware" else {{}}
episode = Episode(trajectory="butterfly", disturbance=True, preset={preset!r}, controller=controller, **options)
episode.run(gains[:2], nthread=1)  # compiles the loop
best = float("inf")
for _ in range({repeats}):
    start = time.perf_counter()
    episode.run(gains, nthread=1)
    best = min(best, time.perf_counter() - start)
print(best / ({population} * episode.nsteps) * 1e6)
"""
"""An episode's cost per arm and sample, us, for `controller` (the PID's servo or computed torque) on `preset`,
with only the API every version of it has (before the converged plant, the paper preset's PID ran on board)."""
LOOPS = (("pid", "hardware"), ("computed_torque", "hardware"), ("pid", "paper"))


def _footprint(against: Path | None) -> None:
    print("\nfootprint (each in a fresh interpreter)" + ("" if against is None else f"; beside it, {against}"))
    for where in [ROOT] + ([] if against is None else [against]):
        seconds, loaded = _import_seconds(where)
        print(f"  {where.name}: import puma_env {seconds:.3f} s (best of {REPEATS}), "
              f"loads {', '.join(loaded) if loaded else 'neither numba nor scipy.signal'}")
        for preset in ("paper", "hardware"):
            print(f"  {where.name}: peak RSS, {POPULATION} butterfly+D episodes, {preset} preset: "
                  f"{_peak_rss_mb(preset, where):.0f} MB")
    for controller, preset in LOOPS:
        code = SERVO_LOOP.format(controller=controller, preset=preset, population=POPULATION, repeats=REPEATS)
        here, there = [], []
        for _ in range(REPEATS):  # alternately, so that both see the same load on a shared machine
            here.append(float(_fresh(code)))
            if against is not None:
                there.append(float(_fresh(code, against)))
        print(f"  {ROOT.name}: {controller}, {POPULATION} butterfly+D {preset} episodes (Ms bound off), "
              f"1 thread: {min(here):.3f} us per arm and sample (best of {REPEATS} runs of {REPEATS})")
        if against is not None:
            print(f"  {against.name}: the same, {min(there):.3f} us per arm and sample; "
                  f"{ROOT.name} / {against.name}: {min(here) / min(there):.3f}")


def _bench(trajectory: str, gains: np.ndarray) -> None:
    episode = Episode(trajectory=trajectory, disturbance=True)
    legacy = Episode(trajectory=trajectory, disturbance=True, **LEGACY_STEPPING)
    steps = POPULATION * episode.nsteps
    for e in (episode, legacy):
        e.run(gains[:2])  # compiles the loop
    engine = {n: _timed(lambda n=n: episode.run(gains, nthread=n)) for n in (1, 2)}
    floor = {n: _timed(lambda n=n: legacy.run(gains, nthread=n)) for n in (1, 2)}
    python_loop = _timed(lambda: paper_loop.run(gains[0], episode.reference, episode.disturbance_torque))
    us = {k: v / steps * 1e6 for k, v in engine.items()}
    floor_us = {k: v / steps * 1e6 for k, v in floor.items()}
    loop_us = python_loop / episode.nsteps * 1e6
    print(f"\n{trajectory} with disturbance: {episode.nsteps} samples per episode (wall time per sample)")
    print(f"  (a) engine (RK4-forward)      1 thread {us[1]:6.2f} us   2 threads {us[2]:6.2f} us")
    print(f"  (b) one Euler step (legacy)   1 thread {floor_us[1]:6.2f} us   2 threads {floor_us[2]:6.2f} us")
    print(f"  (c) Python loop               1 thread {loop_us:6.2f} us")
    print(f"  engine / legacy stepping: {us[1] / floor_us[1]:.3f} (1 thread), {us[2] / floor_us[2]:.3f} (2 threads)")
    print(f"  engine speed-up 1 -> 2 threads: {engine[1] / engine[2]:.2f}x")
    print(f"  engine vs Python loop per core: {loop_us / us[1]:.1f}x faster")
    print(f"  episodes per second: {POPULATION / engine[2]:.1f} (2 threads)")
    protocol = engine[2] * GENERATIONS
    print(f"  GA protocol {POPULATION} x {GENERATIONS} episodes: {protocol / 60:.1f} min projected (2 threads)")
    for e in (episode, legacy):
        e.close()


def _bench_hardware(trajectory: str, gains: np.ndarray) -> None:
    paper = Episode(trajectory=trajectory, disturbance=True)
    every = Episode(trajectory=trajectory, disturbance=True, preset="hardware", ms_bound=None)
    preset = Episode(trajectory=trajectory, disturbance=True, preset="hardware")
    print(f"\nhardware / paper preset, {trajectory} with disturbance, the same {POPULATION} gain sets")
    for n in (1, 2):
        base = _timed(lambda n=n: paper.run(gains, nthread=n))
        simulated = _timed(lambda n=n: every.run(gains, nthread=n))
        screened = _timed(lambda n=n: preset.run(gains, nthread=n))
        skipped = int(preset.run(gains).violated.sum())
        print(f"  {n} thread{'s' if n > 1 else ' '}: paper {base:.3f} s, hardware {simulated:.3f} s "
              f"(ratio {simulated / base:.2f}); with the Ms bound {screened:.3f} s (ratio {screened / base:.2f}, "
              f"{skipped} of {POPULATION} not simulated)")
    for size in SMALL_BATCHES:
        base, simulated = (_timed(lambda e=e, part=gains[:size]: e.run(part, nthread=2)) for e in (paper, every))
        print(f"  batch of {size:2d}, 2 threads: paper {base / size * 1e3:.1f} ms, "
              f"hardware {simulated / size * 1e3:.1f} ms per episode (ratio {simulated / base:.2f})")


def bench_feedforward(trajectory: str = "butterfly") -> None:
    """Cost of the inverse-dynamics feedforward per episode, with against without, both presets; and the
    floor of a controller that needs the measured state every sample (computed torque).

    The feedforward is computed once per set-up and rides on inputs every episode already has (the on-board
    PID's ff setpoint, the servo law's extra voltage), so only the set-up should cost more. Computed torque
    needs M(q) and the bias forces at the measured state each sample: on the paper preset it cannot run on
    board, so it costs at least the servo runner with the paper's own law (no servo effect on), here
    against the on-board PID; on both presets it adds M(q) and the bias forces (`mj_fwdPosition` and
    `mj_fwdVelocity`) to every `mj_step`, timed here one call each from Python.
    """
    gains = _population()
    print(f"\nfeedforward cost, {trajectory} with disturbance, {POPULATION} gain sets, 2 threads")
    for preset in ("paper", "hardware"):
        options = {"trajectory": trajectory, "disturbance": True, "preset": preset, "ms_bound": None}
        setups = {ff: _timed(lambda ff=ff, options=options: Episode(**options, feedforward=ff).close())
                  for ff in (None, "inverse_dynamics")}
        episodes = {ff: Episode(**options, feedforward=ff) for ff in setups}
        for episode in episodes.values():
            episode.run(gains)
        runs = {ff: _timed(lambda e=e: e.run(gains, nthread=2)) for ff, e in episodes.items()}
        plain, with_ff = (runs[ff] / POPULATION * 1e3 for ff in (None, "inverse_dynamics"))
        print(f"  {preset:8s}: set-up {setups[None] * 1e3:.0f} ms -> {setups['inverse_dynamics'] * 1e3:.0f} ms "
              f"with feedforward; per episode {plain:.2f} ms -> {with_ff:.2f} ms (ratio {with_ff / plain:.3f})")
        for episode in episodes.values():
            episode.close()
    # M(q) and the bias forces against one physics step, from Python.
    with Episode(trajectory=trajectory, duration=0.01) as stepped:
        model = stepped.base_model
    data = mujoco.MjData(model)
    calls = 20000
    step = _timed(lambda: [mujoco.mj_step(model, data) for _ in range(calls)]) / calls
    dynamics = _timed(lambda: [(mujoco.mj_fwdPosition(model, data), mujoco.mj_fwdVelocity(model, data))
                               for _ in range(calls)]) / calls
    print(f"  M(q) and bias per sample {dynamics * 1e6:.2f} us against one mj_step {step * 1e6:.2f} us "
          f"(ratio {dynamics / step:.2f}, Python call overhead included in both)")


def bench_computed_torque(trajectory: str = "butterfly") -> None:
    """Cost of a computed-torque episode against a PID episode of the same preset, the same number of episodes
    (60 butterfly+D, 2 threads, every episode simulated: the hardware preset's Ms bound off). The budget is 2x."""
    from puma_env.episodes.controllers import gain_bounds as controller_bounds

    lo, hi = controller_bounds("computed_torque")
    torque_gains = np.exp(np.random.default_rng(0).uniform(np.log(lo), np.log(hi), size=(POPULATION, len(lo))))
    print(f"\ncomputed torque against the PID, {trajectory} with disturbance, {POPULATION} gain sets, 2 threads")
    for preset in ("paper", "hardware"):
        options = {"trajectory": trajectory, "disturbance": True, "preset": preset, "ms_bound": None}
        with Episode(**options) as pid, Episode(**options, controller="computed_torque") as torque:
            pid.run(_population())
            torque.run(torque_gains)
            base = _timed(lambda pid=pid: pid.run(_population(), nthread=2))
            cost = _timed(lambda torque=torque: torque.run(torque_gains, nthread=2))
        print(f"  {preset:8s}: PID {base / POPULATION * 1e3:.2f} ms, computed torque {cost / POPULATION * 1e3:.2f} ms "
              f"per episode (ratio {cost / base:.2f}, budget 2)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--footprint-only", action="store_true", help="only the import, memory and servo figures")
    parser.add_argument("--against", type=Path, help="another checkout whose compiled loops to time beside this one's")
    args = parser.parse_args()
    cores = os.cpu_count() or 1
    print(f"MuJoCo {mujoco.__version__}, {cores} cores, population {POPULATION}, best of {REPEATS}")
    if not args.footprint_only:
        gains = _population()
        for trajectory in ("circle", "butterfly"):
            _bench(trajectory, gains)
        for trajectory in ("circle", "butterfly"):
            _bench_hardware(trajectory, gains)
        bench_feedforward()
        bench_computed_torque()
    _footprint(args.against.resolve() if args.against else None)


if __name__ == "__main__":
    main()
