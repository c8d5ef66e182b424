"""The paper's four test scenarios: its two paths, each without and with the disturbance D(t).

Every table of the reproduction, the tuned gains' scores and the benchmark suite's problems are over these,
in this order.
"""

from __future__ import annotations

SCENARIOS: dict[str, tuple[str, bool]] = {
    "circle": ("circle", False),
    "circle+D": ("circle", True),
    "butterfly": ("butterfly", False),
    "butterfly+D": ("butterfly", True),
}
"""The four test scenarios, in the tables' column order: name -> (trajectory, with the disturbance)."""
