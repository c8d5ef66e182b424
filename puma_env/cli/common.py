"""What several commands share besides their options: the episode options of --controller, --feedforward and
--observer, the check of a run directory before any work, and the printed score tables."""

from __future__ import annotations

import argparse

from puma_env.episodes.observer import parse_observer
from puma_env.rundir import run_kind


def controller(args: argparse.Namespace) -> dict:
    """The episode option of `--controller`, only when not the PID (so that runs without it keep their identity)."""
    return {} if args.controller == "pid" else {"controller": args.controller}


def check_controller(args: argparse.Namespace) -> None:
    """`--feedforward` or `--observer` with `--controller`, refused before any episode runs."""
    if args.feedforward is not None and args.controller != "pid":
        raise ValueError(f"--feedforward {args.feedforward} adds to the PID's voltages: it does not go with "
                         f"--controller {args.controller}, which computes its own model torques")
    if getattr(args, "observer", None) is not None and args.controller != "pid":
        raise ValueError(f"--observer {args.observer} runs beside the PID: it does not go with "
                         f"--controller {args.controller}")


def feedforward(args: argparse.Namespace) -> dict:
    """The episode options of `--feedforward` and `--observer`, each only when given (so that runs without them
    keep their identity); the observer's value is checked here, before any episode runs."""
    options = {} if args.feedforward is None else {"feedforward": args.feedforward}
    observer = getattr(args, "observer", None)
    if observer is not None:
        parse_observer(observer, args.preset)
        options["observer"] = observer
    return options


def check_run_directory(out: str | None, kind: str, args: argparse.Namespace) -> None:
    """Refuse, before any work, an --out that holds another command's run, and a --resume with no run to
    continue (the run directory's own rules, `puma_env.rundir`, come after)."""
    if out is None:
        return
    held = run_kind(out)
    if held not in (None, kind) and not args.overwrite:
        raise ValueError(f"--out holds a {held} run, not a {kind} run: choose another --out, or --overwrite to move "
                         f"that run aside ({out})")
    if args.resume and held is None:
        raise ValueError(f"--resume: there is no {kind} run here to continue; start one without --resume ({out})")


def print_scores(label: str, scores: dict) -> None:
    """A table of episode results (`EpisodeResult`s of one gain set) by scenario: ITSE, ISEX, ISEY."""
    print(f"{label}")
    print(f"{'scenario':14s} {'ITSE':>12s} {'ISEX':>10s} {'ISEY':>10s}")
    for name, s in scores.items():
        flag = "  diverged" if s.diverged[0] else ""
        print(f"{name:14s} {s.itse[0]:12.6g} {s.isex[0]:10.5g} {s.isey[0]:10.5g}{flag}")


def print_policy_scores(scores: dict) -> None:
    """A table of a policy's scores beside its base's (dicts of itse, isex, isey, diverged) by label."""
    width = max(34, *map(len, scores))
    print(f"{'controller':{width}s} {'ITSE':>12s} {'ISEX':>10s} {'ISEY':>10s}")
    for label, s in scores.items():
        flag = "  diverged" if s["diverged"] else ""
        print(f"{label:{width}s} {s['itse']:12.6g} {s['isex']:10.5g} {s['isey']:10.5g}{flag}")
