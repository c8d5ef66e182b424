import sys
from pathlib import Path

from hypothesis import HealthCheck, settings

sys.path.insert(0, str(Path(__file__).resolve().parent))

settings.register_profile(
    "ci",
    max_examples=40,
    deadline=None,
    derandomize=True,
    database=None,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
"""The generated-input tests' profile (tests/test_generated_*.py): the same inputs on every run (derandomize: a
failure in CI fails again on a laptop, and no example database carries state between runs), no deadline
(the first episode of a kind compiles its loop), a modest number of examples per property so the suite
fits CI's time, and on a failure the blob that replays it."""
settings.load_profile("ci")


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    generated = sys.modules.get("generated")
    if generated is not None and generated.EXAMPLES:
        counts = generated.EXAMPLES
        terminalreporter.write_line(f"hypothesis: {sum(counts.values())} generated inputs over {len(counts)} "
                                    f"properties")
