"""Benchmark rows, timing helpers, and the table/JSON output of ``comets bench``."""

from __future__ import annotations

import importlib
import json
import math
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass

GROUPS = ("blackboard", "segmentation", "geometry", "dacle", "sim", "links", "realdata")


@dataclass(frozen=True)
class Row:
    """One comparison: ``ratio = value / baseline_value`` (for a time, < 1 is faster)."""

    name: str
    value: float
    unit: str
    baseline: str
    baseline_value: float
    ratio: float

    @classmethod
    def compare(
        cls, name: str, value: float, unit: str, baseline: str, baseline_value: float
    ) -> Row:
        ratio = value / baseline_value if baseline_value else math.nan
        return cls(name, float(value), unit, baseline, float(baseline_value), float(ratio))


def time_per_call(
    fn: Callable[[], object], *, min_time: float = 0.2, repeat: int = 5, max_calls: int = 10**7
) -> float:
    """Median seconds per call of ``fn`` over ``repeat`` batches of at least ``min_time`` each."""
    fn()  # warm caches and lazy imports
    calls = 1
    while True:
        start = time.perf_counter()
        for _ in range(calls):
            fn()
        elapsed = time.perf_counter() - start
        if elapsed >= min_time / repeat or calls >= max_calls:
            break
        calls *= 2
    samples = []
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(calls):
            fn()
        samples.append((time.perf_counter() - start) / calls)
    samples.sort()
    return samples[len(samples) // 2]


def available_groups() -> list[str]:
    found = []
    for group in GROUPS:
        try:
            importlib.import_module(f"benchmarks.bench_{group}")
        except ModuleNotFoundError as exc:
            if exc.name != f"benchmarks.bench_{group}":
                raise
            continue
        found.append(group)
    return found


def run_groups(groups: Iterable[str], *, quick: bool) -> list[Row]:
    rows: list[Row] = []
    for group in groups:
        if group not in GROUPS:
            raise ValueError(f"unknown benchmark group {group!r}; known: {', '.join(GROUPS)}")
        try:
            module = importlib.import_module(f"benchmarks.bench_{group}")
        except ModuleNotFoundError as exc:
            if exc.name != f"benchmarks.bench_{group}":
                raise
            raise ValueError(f"benchmark group {group!r} has no rows yet") from None
        rows.extend(module.run(quick=quick))
    return rows


def format_table(rows: list[Row]) -> str:
    headers = ("name", "value", "unit", "baseline", "baseline value", "ratio")
    cells = [
        (r.name, f"{r.value:.4g}", r.unit, r.baseline, f"{r.baseline_value:.4g}", f"{r.ratio:.3f}")
        for r in rows
    ]
    widths = [
        max(len(h), *(len(c[i]) for c in cells)) if cells else len(h) for i, h in enumerate(headers)
    ]
    lines = ["  ".join(h.ljust(w) for h, w in zip(headers, widths, strict=True))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(c.ljust(w) for c, w in zip(cell, widths, strict=True)) for cell in cells]
    return "\n".join(lines)


def rows_to_json(rows: list[Row]) -> str:
    return json.dumps([asdict(r) for r in rows], indent=2)
