"""MkDocs hook: the package's version in the site's header, and what the pages' markdown-exec blocks import and run.

The version has one source, `puma_env.__version__` (pyproject.toml reads it too). The pages' markdown-exec
blocks import `docs_tables` from scripts/, the module that also fills the README's generated regions.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from mkdocs.config.defaults import MkDocsConfig

SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"


def on_config(config: MkDocsConfig) -> MkDocsConfig:
    """Put scripts/ on the import path, this interpreter's `puma560` first on the PATH of the blocks' commands,
    and the version after the site's name."""
    if str(SCRIPTS) not in sys.path:
        sys.path.insert(0, str(SCRIPTS))
    os.environ["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")])
    import docs_tables

    config.site_name = f"{config.site_name} {docs_tables.version()}"
    return config
