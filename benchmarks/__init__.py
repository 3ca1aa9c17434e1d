"""Side-by-side benchmarks, run by ``comets bench``.

A group is a module ``benchmarks/bench_<group>.py`` exposing
``run(quick: bool) -> list[benchmarks.harness.Row]``. Every row compares a measured value with a
baseline measured in the same run.
"""
