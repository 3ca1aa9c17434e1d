"""Fuzzing profile and the input counter (docs/fuzzing.md).

Each fuzz test feeds its decoder through :func:`feed`, which counts the inputs; the count per
decoder is printed at the end of the run. ``COMETS_FUZZ_EXAMPLES`` sets the examples per
test (default 150: the suite stays quick); the long run sets it to thousands.
"""

from __future__ import annotations

import os
from collections import Counter

import pytest
from hypothesis import HealthCheck, settings

EXAMPLES = int(os.environ.get("COMETS_FUZZ_EXAMPLES", "150"))
settings.register_profile(
    "comets-fuzz",
    max_examples=EXAMPLES,
    deadline=None,  # a shared 2-core machine: timing is not the property
    suppress_health_check=[
        HealthCheck.too_slow,
        HealthCheck.data_too_large,
        HealthCheck.large_base_example,  # the live tests draw one list of N samples
    ],
    derandomize=EXAMPLES <= 150,  # the default suite is reproducible; long runs explore
    database=None,
)
settings.load_profile("comets-fuzz")

INPUTS: Counter[str] = Counter()


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    if INPUTS:
        total = sum(INPUTS.values())
        terminalreporter.write_line(
            f"fuzz inputs: {total} ("
            + ", ".join(f"{k} {v}" for k, v in sorted(INPUTS.items()))
            + ")"
        )
