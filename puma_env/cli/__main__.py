"""`python -m puma_env.cli`: the `puma560` command."""

import sys

from puma_env.cli import main

sys.exit(main())
