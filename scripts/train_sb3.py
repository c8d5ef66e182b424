"""Train PPO or SAC on Puma560Track-v0: python scripts/train_sb3.py --help (same as `puma560 train`)."""

import sys

from puma_env.cli import main

if __name__ == "__main__":
    main(["train", *sys.argv[1:]])
