"""Suite-wide options: slow and netns tests are deselected unless ``--full`` is given.

The README's test command (and ``.ci/run``) passes ``--full`` so CI covers everything, while a
plain ``pytest`` during development stays quick.
"""

from __future__ import annotations

import pytest

_HEAVY_MARKERS = ("slow", "netns")


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--full",
        action="store_true",
        default=False,
        help="also run tests marked slow or netns (soak, multi-host)",
    )


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--full"):
        return
    kept, deselected = [], []
    for item in items:
        if any(item.get_closest_marker(m) for m in _HEAVY_MARKERS):
            deselected.append(item)
        else:
            kept.append(item)
    if deselected:
        config.hook.pytest_deselected(items=deselected)
        items[:] = kept
