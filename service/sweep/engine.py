"""The sweep on Ray: each missing variant is one Ray task (retried by Ray when its worker
dies), at most `workers` of them in flight; rows stored as they arrive."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import Any

import ray
from tqdm import tqdm

from solver.admission import PlanLimits

from .results import Results
from .spec import Variant
from .variant import SweepRun, outcome_row, plan_variant

QUEUED = 2  # variants waiting in Ray's queue beyond the running ones: no worker waits on us
TASK_RETRIES = 3  # tries after the first, for a variant whose worker dies (Ray's max_retries)

plan_variant_task = ray.remote(num_cpus=1, max_retries=TASK_RETRIES)(plan_variant)


def start_ray(address: str | None, workers: int | None) -> int:
    """Ray joined (address) or started on this machine; the number of variants to keep in
    flight (workers, else the cluster's CPUs)."""
    if address is None:
        ray.init(
            num_cpus=workers or os.cpu_count() or 1,
            include_dashboard=False,
            log_to_driver=False,
            configure_logging=False,
        )
    else:
        ray.init(address=address, log_to_driver=False, configure_logging=False)
    return workers or max(1, int(ray.cluster_resources().get("CPU", 1)))


def _bar(total: int, done: int) -> tqdm:
    return tqdm(
        total=total,
        initial=done,
        unit="variant",
        disable=not sys.stderr.isatty(),
        file=sys.stderr,
        smoothing=0.1,
    )


def run_variants(
    results: Results,
    limits: PlanLimits,
    deadline: float,
    concurrency: int,
    on_row: Callable[[Variant, dict[str, Any]], None] | None = None,
) -> SweepRun:
    """Plan every variant the results lack, on the running Ray, and store each row."""
    sweep = results.sweep
    missing = results.missing()
    run = SweepRun(skipped=sweep.count - len(missing), statuses={}, workers=concurrency)
    base = ray.put(sweep.spec.request)
    queue = iter(missing)
    in_flight: dict[Any, Variant] = {}
    bar = _bar(sweep.count, run.skipped)
    try:
        while True:
            for variant in queue:
                ref = plan_variant_task.remote(
                    base, sweep.paths, variant.values, variant.mode, limits, deadline
                )
                in_flight[ref] = variant
                if len(in_flight) >= concurrency + QUEUED:
                    break
            if not in_flight:
                break
            ready, _ = ray.wait(list(in_flight), num_returns=1)
            for ref in ready:
                variant = in_flight.pop(ref)
                try:
                    row = ray.get(ref)
                except ray.exceptions.RayError as error:  # its worker died on every try
                    row = outcome_row("error", f"{type(error).__name__}: {error}"[:2000])
                    row.update(worker=None, worker_time=None)
                results.add(variant, row)
                run.planned += 1
                run.statuses[row["status"]] = run.statuses.get(row["status"], 0) + 1
                bar.set_postfix(run.statuses, refresh=False)
                bar.update()
                if on_row is not None:
                    on_row(variant, row)
    finally:
        bar.close()
        results.flush()
        for ref in in_flight:
            ray.cancel(ref, force=True)
    return run
