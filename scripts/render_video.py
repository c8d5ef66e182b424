"""Write an MP4 of a tracking episode: python scripts/render_video.py --help (same as `puma560 render`)."""

import sys

from puma_env.cli import main

if __name__ == "__main__":
    main(["render", *sys.argv[1:]])
