"""`puma560 render`: an MP4 of an episode, one gain set or several side by side."""

from __future__ import annotations

import argparse

from puma_env.cli import common
from puma_env.cli.options import Command, Groups, at_most, positive_int, video
from puma_env.envs.render import MAX_HEIGHT, MAX_WIDTH
from puma_env.episodes.controllers import load_gains
from puma_env.scenario_args import scenario_options


def add(command: Command, groups: Groups) -> None:
    """The `render` command."""
    g = groups
    render = command("render", run, "write an MP4 of an episode: the arm on the desired path, the path's plane "
                     "in mm, time and running ITSE", g.framed_scenario, g.preset, g.feedforward)
    gain_sets = render.add_mutually_exclusive_group()
    gain_sets.add_argument("--gains", help="'untuned' (default), 'table1' or a gains.json from `tune`")
    gain_sets.add_argument("--compare", metavar="GAINS,GAINS[,...]",
                           help="two or more gain sets (as --gains), side by side on one time base")
    render.add_argument("--out", default="episode.mp4", type=video, help="the MP4 to write (.mp4)")
    render.add_argument("--width", type=at_most(MAX_WIDTH), default=640,
                        help=f"of each controller's picture, px (up to {MAX_WIDTH})")
    render.add_argument("--height", type=at_most(MAX_HEIGHT), default=480, help=f"px (up to {MAX_HEIGHT})")
    render.add_argument("--fps", type=positive_int, default=30, help="frames per second of the video")
    render.add_argument("--camera", default="path", help="'path' (the path and the arm's end), 'workspace' (the "
                        "whole arm) or 'free'")
    render.add_argument("--still", nargs=2, metavar=("SECONDS", "PNG"),
                        help="also write the frame at SECONDS of the episode as a PNG (the picture itself, not "
                        "decoded from the MP4)")


def run(args: argparse.Namespace) -> None:
    """Render the episode of one gain set, or of several side by side, to --out."""
    from puma_env.envs.video import controller_label, render_episodes

    specs = ["untuned" if args.gains is None else args.gains] if args.compare is None else args.compare.split(",")
    if args.compare is not None and (len(specs) < 2 or "" in specs):
        raise ValueError(f"--compare needs two or more gain sets separated by commas, got {args.compare!r}")
    gains = [load_gains(spec, args.preset, observer=args.observer) for spec in specs]
    controllers = dict(zip([controller_label(spec, args.preset) for spec in specs], gains, strict=True))
    if len(controllers) < len(specs):
        raise ValueError(f"--compare names a gain set twice: {args.compare}")
    still = None if args.still is None else (seconds(args.still[0]), args.still[1])
    scenario = scenario_options(args)
    if "height" in scenario:
        scenario["plane_height"] = scenario.pop("height")
    infos = render_episodes(args.out, controllers, scenario.pop("trajectory"), args.disturbance, width=args.width,
                            height=args.height, fps=args.fps, camera=args.camera, still=still, preset=args.preset,
                            **common.feedforward(args), **scenario)
    for label, info in infos.items():
        print(f"{label}: ITSE {info['itse']:.6g}, ISEX {info['isex']:.5g}, ISEY {info['isey']:.5g}")
    print(f"wrote {args.out}: {next(iter(infos.values()))['frames']} frames")
    if still is not None:
        print(f"wrote {args.still[1]}: the frame at {still[0]:g} s")


def seconds(text: str) -> float:
    """--still's time as a number (`render_episodes` checks its range)."""
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"--still SECONDS must be a number of seconds >= 0, got {text!r}") from None
