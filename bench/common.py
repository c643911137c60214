"""Shared by the benchmarks: best-of-n wall time, and the example requests."""

from __future__ import annotations

import time
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
SQUARE = EXAMPLES / "square_two_ur5.json"


def best(function, repeat: int = 5) -> float:
    """The fastest of `repeat` runs of function(), in seconds (the least disturbed one)."""
    times = []
    for _ in range(repeat):
        started = time.perf_counter()
        function()
        times.append(time.perf_counter() - started)
    return min(times)
