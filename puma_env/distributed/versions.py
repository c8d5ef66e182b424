"""What a worker must share with the client for its episodes to equal local ones bit for bit.

A worker computes episodes with its own copy of the project and of every
package that enters a result: MuJoCo (the physics), NumPy (the scores),
numba (the digital servo's compiled law) and SciPy (the Ms bound). If any of
them differs from the client's, the "same" episode can give other numbers,
so such a worker must never take part. `software_fingerprint` names what
decides the numbers: the project's version, a digest of its Python sources
(which catches a worker left running on older code of the same version),
and those packages' versions, read from their installed metadata without
importing them.

The check is the client's, not the cluster's: each client checks every
worker it uses against its own fingerprint (`puma_env.distributed.cluster`),
and every task checks again on the worker that runs it
(`puma_env.distributed.tasks`), so a worker that joins later, or one met
again after a scheduler restart, is checked too. Nothing is left on the
scheduler: clients with different software can share a cluster, each on
the workers that match it.

This module is shipped to the workers by value (see
`cloudpickle.register_pickle_by_value` in `puma_env.distributed.cluster`), so
that a worker without the project installed can still run the check and
say what is missing; it therefore imports nothing of the project at the top.
"""

from __future__ import annotations

import hashlib
import importlib
from importlib import metadata
from pathlib import Path

PACKAGES = ("puma_env", "tuners")
"""The project's importable packages, whose sources the fingerprint digests."""
RESULT_PACKAGES = ("mujoco", "numpy", "numba", "scipy")
"""The distributions, besides the project, whose versions enter an episode's result."""


def software_fingerprint() -> dict[str, str]:
    """The versions that decide an episode's numbers; raises ImportError without the project."""
    digest = hashlib.sha256()
    version = importlib.import_module(PACKAGES[0]).__version__
    for name in PACKAGES:
        root = Path(importlib.import_module(name).__file__).parent
        for path in sorted(root.rglob("*.py")):
            digest.update(path.relative_to(root.parent).as_posix().encode() + b"\0" + path.read_bytes())
    fingerprint = {"puma560-mujoco": version, "sources": digest.hexdigest()[:16]}
    for name in RESULT_PACKAGES:
        try:
            fingerprint[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            fingerprint[name] = "not installed"
    return fingerprint


def differences(found: dict[str, str], expected: dict[str, str]) -> str | None:
    """Why software with fingerprint `found` cannot compute the episodes of `expected`'s, in one line, or None."""
    differ = [f"{name} {found.get(name)} here, {value} on the client"
              for name, value in expected.items() if found.get(name) != value]
    if not differ:
        return None
    return "; ".join(differ) + "; install the client's version on every worker"


def mismatch(expected: dict[str, str]) -> str | None:
    """Why this process cannot compute the client's episodes, in one line, or None if it can."""
    try:
        found = software_fingerprint()
    except ImportError as err:
        return (f"the project puma560-mujoco {expected['puma560-mujoco']} is not installed here ({err}); "
                f"install the client's version on every worker")
    return differences(found, expected)
