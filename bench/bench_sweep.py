"""tandem-sweep's throughput on Ray against a plain loop, side by side in one process.

The same variants (a 6 x 4 x 2 grid of the layout example: robot 2's base x and yaw, both
modes) are planned three ways, each warm (its workers have planned once before the clock
starts), best of 3:
- a plain loop calling the variants' plan() in this process (no Ray): the floor;
- Ray with 1 worker: the plain loop plus Ray's cost per variant (task, transfer, rows);
- Ray with 2 workers: the speed-up on this machine's cores.
Also the cold start: ray.init and a worker's first plan (imports, numba's cache).

.venv/bin/python bench/bench_sweep.py
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import ray
from common import best

from service.settings import Settings
from service.sweep.engine import plan_variant_task, run_variants, start_ray
from service.sweep.results import Results
from service.sweep.spec import check_spec
from service.sweep.variant import plan_variant
from schemas.sweep import SweepSpec

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "sweep_layout.json"


def bench_spec() -> SweepSpec:
    spec = json.loads(EXAMPLE.read_text())
    spec["vary"][0]["range"] = [0.8, 1.3, 6]  # feasible placements: every plan does full work
    spec["vary"][1]["range"] = [2.8416, 3.4416, 4]
    return SweepSpec.model_validate_json(json.dumps(spec))


REPEAT = 3  # best of: this machine's timings vary by 20 % from run to run


def plain_loop(sweep, limits, deadline) -> float:
    plan_variant(sweep.spec.request, sweep.paths, sweep.variant(0).values, "pinv", limits, deadline)

    def loop():
        for v in sweep.variants():
            plan_variant(sweep.spec.request, sweep.paths, v.values, v.mode, limits, deadline)

    return best(loop, REPEAT)


def on_ray(sweep, limits, deadline, workers: int) -> tuple[float, float, float]:
    """(ray.init s, first plans s, the sweep s: best of REPEAT) on a fresh local Ray of
    `workers` CPUs."""
    started = time.perf_counter()
    concurrency = start_ray(None, workers)
    initialised = time.perf_counter()
    warm = [
        plan_variant_task.remote(sweep.spec.request, sweep.paths, v.values, v.mode, limits, deadline)
        for v in list(sweep.variants())[: 2 * workers]
    ]
    ray.get(warm)
    warmed = time.perf_counter()

    def sweep_once():
        with tempfile.TemporaryDirectory() as directory:
            results = Results(Path(directory) / "bench.parquet", sweep, resume=False)
            run_variants(results, limits, deadline, concurrency)
            results.finish()

    elapsed = best(sweep_once, REPEAT)
    ray.shutdown()
    return initialised - started, warmed - initialised, elapsed


def main() -> None:
    settings = Settings()
    limits, deadline = settings.plan_limits(), settings.deadline
    sweep = check_spec(bench_spec(), limits)
    n = sweep.count
    plain = plain_loop(sweep, limits, deadline)
    init1, first1, one = on_ray(sweep, limits, deadline, 1)
    init2, first2, two = on_ray(sweep, limits, deadline, 2)
    print(f"bench_sweep: {n} variants of the layout example (square), warm")
    print(f"  plain loop, no Ray:   {n / plain:5.2f} variants/s  ({plain / n * 1000:6.1f} ms each)")
    print(f"  Ray, 1 worker:        {n / one:5.2f} variants/s  ({one / n * 1000:6.1f} ms each)")
    print(f"  Ray, 2 workers:       {n / two:5.2f} variants/s  ({two / n * 1000:6.1f} ms each)")
    print(f"  2 workers / 1 worker: {one / two:5.2f}x")
    print(f"  Ray's cost per variant (1 worker - plain): {(one - plain) / n * 1000:+.1f} ms "
          f"({one / plain:.3f}x the plain loop)")
    print(f"  cold start: ray.init {init1:.1f} s / {init2:.1f} s; first plans in new workers "
          f"{first1:.1f} s / {first2:.1f} s (1 / 2 workers)")


if __name__ == "__main__":
    main()
