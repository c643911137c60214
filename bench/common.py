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


def plan_share(run, patches: list[tuple[object, str]], repeat: int = 5) -> tuple[float, float]:
    """(whole run() s, of which inside the patched callables s), the fastest of `repeat`:
    each (owner, name) in `patches` is timed in place while run() goes, then restored."""
    spent = [0.0]
    originals = [(owner, name, getattr(owner, name)) for owner, name in patches]

    def timed(function):
        def wrapper(*args, **kwargs):
            started = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                spent[0] += time.perf_counter() - started

        return wrapper

    for owner, name, function in originals:
        setattr(owner, name, timed(function))
    try:
        runs = []
        for _ in range(repeat):
            spent[0] = 0.0
            started = time.perf_counter()
            run()
            runs.append((time.perf_counter() - started, spent[0]))
        return min(runs)
    finally:
        for owner, name, function in originals:
            setattr(owner, name, function)
