"""A small training run that SIGKILLs itself while it writes a chosen file (for the resume tests of `train`).

    python tests/killed_training.py OUT ALGO TIMESTEPS EVAL_FREQ SEED PATTERN OCCURRENCE

trains `ALGO` into `OUT` and, at the OCCURRENCE-th write of a file whose path inside OUT matches the glob
PATTERN (e.g. "checkpoint/step-*/replay_buffer.npz"), cuts the file's temporary copy to half its bytes and
kills the process before the copy replaces the file: what a kill in the middle of writing it leaves. Every file
of a run is written through `puma_env.rundir.atomic_file`, which ends in `os.replace`: that is where it stops.
The run's settings are shrunk (`SMALL`) so that it takes seconds; a resumed run keeps them (policy.json).
"""

import fnmatch
import os
import signal
import sys
from pathlib import Path

SHORT = {"duration": 0.3}
"""30 control steps per episode."""
SMALL = {"ppo": ({"num_envs": 4}, {"n_steps": 32, "batch_size": 32, "n_epochs": 1},
                 {"net_arch": {"pi": [16], "vf": [16]}}),
         "sac": ({"num_envs": 4}, {"buffer_size": 1000, "learning_starts": 32, "batch_size": 32, "gradient_steps": 1},
                 {"net_arch": [16]})}
"""Per algorithm: the env, hyperparameter and network settings that replace hyperparams.json's."""


def small(hp: dict, algo: str) -> dict:
    """hyperparams.json's settings `hp` of `algo` with `SMALL`'s in place."""
    env, hyper, net = SMALL[algo]
    return {**hp, "env": {**hp["env"], **env}, "hyperparameters": {**hp["hyperparameters"], **hyper},
            "policy_kwargs": {**hp["policy_kwargs"], **net}}


def kill_at_write(out: Path, pattern: str, occurrence: int) -> None:
    """Make the process kill itself at the `occurrence`-th write of a file of `out` matching `pattern`."""
    replace = os.replace
    seen = [0]

    def replace_or_die(src: str, dst: str) -> None:
        inside = os.path.relpath(dst, out)
        if fnmatch.fnmatchcase(inside, pattern):
            seen[0] += 1
            if seen[0] == occurrence:
                os.truncate(src, os.path.getsize(src) // 2)
                os.kill(os.getpid(), signal.SIGKILL)
        replace(src, dst)

    os.replace = replace_or_die


def main() -> None:
    out, algo, timesteps, eval_freq, seed, pattern, occurrence = sys.argv[1:]
    import puma_env.envs.train as train_module

    full = train_module.hyperparameters
    train_module.hyperparameters = lambda name: small(full(name), name)
    kill_at_write(Path(out).resolve(), pattern, int(occurrence))
    train_module.train(algo, "residual", int(timesteps), out=Path(out).resolve(), eval_freq=int(eval_freq),
                       seed=int(seed), quiet=True, nthread=1, **SHORT)


if __name__ == "__main__":
    main()
