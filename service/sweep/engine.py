"""The sweep on Ray: each missing variant is one Ray task (retried by Ray when its worker
dies), `workers` of them running and a few queued; rows stored as they arrive."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

import ray
from tqdm import tqdm

from solver.admission import PlanLimits

from ..terminal import terminal_bar
from .results import Results
from .spec import Variant
from .variant import SweepRun, outcome_row, plan_variant

QUEUED = 2  # variants waiting in Ray's queue beyond the running ones: no worker waits on us
BACKSTOP = 30.0  # s past the deadlines a variant may wait on before its worker is stopped
WAIT = 1.0  # s between two looks for hung variants
TASK_RETRIES = 3  # tries after the first, for a variant whose worker dies (Ray's max_retries)

plan_variant_task = ray.remote(num_cpus=1, max_retries=TASK_RETRIES)(plan_variant)


def start_ray(address: str | None, workers: int | None) -> int:
    """Ray joined (address) or started on this machine, unless this process has joined one
    already; the number of variants planned at once (workers, else the cluster's CPUs)."""
    if ray.is_initialized():  # a Ray this process already joined (a notebook, a test)
        pass
    elif address is None:  # a Ray of its own, even beside a local `ray start` cluster
        # Ray runs its workers at nice 15: beside any busy process they would starve and
        # miss the deadline a plan gets in the service. A sweep is this machine's job.
        os.environ.setdefault("RAY_worker_niceness", "0")
        ray.init(
            address="local",
            num_cpus=workers or os.cpu_count() or 1,
            include_dashboard=False,
            log_to_driver=False,
            configure_logging=False,
        )
    else:
        ray.init(address=address, log_to_driver=False, configure_logging=False)
    return workers or max(1, int(ray.cluster_resources().get("CPU", 1)))


def _bar(total: int, done: int) -> tqdm:
    return terminal_bar(total=total, initial=done, unit="variant", smoothing=0.1)


def _row(ref: Any, stopped: bool, hung_after: float) -> dict[str, Any]:
    try:
        return ray.get(ref)
    except ray.exceptions.RayError as error:  # its worker died on every try, or was stopped
        if stopped:
            reason = f"no answer within {hung_after:g} s of its submission: its worker was stopped"
            row = outcome_row("timeout", reason, "deadline")
        else:
            row = outcome_row("error", f"{type(error).__name__}: {error}"[:2000])
        row.update(worker=None, worker_time=None)
        return row


def _stop_hung(in_flight: dict[Any, tuple[Variant, float]], hung_after: float) -> set[Any]:
    """Stop (kill the worker of) every variant in flight for longer than hung_after: the
    planner checks its deadline as it goes, so only work that never checks it gets here."""
    now = time.monotonic()
    hung = {ref for ref, (_, submitted) in in_flight.items() if now - submitted > hung_after}
    for ref in hung:
        ray.cancel(ref, force=True)
    return hung


def run_variants(
    results: Results,
    limits: PlanLimits,
    deadline: float,
    concurrency: int,
    on_row: Callable[[Variant, dict[str, Any]], None] | None = None,
    hung_after: float | None = None,
    queued: int = QUEUED,
) -> SweepRun:
    """Plan every variant the results lack, on the running Ray, and store each row: at most
    concurrency + queued in flight (queued wait in Ray's queue, where only Ray's CPUs bound
    how many run: none when --workers caps a bigger cluster). A variant
    with no answer hung_after s after its submission (default: its deadline and those of the
    variants queued before it, plus BACKSTOP) is stopped, and its row is a timeout."""
    sweep = results.sweep
    missing = results.missing()
    run = SweepRun(skipped=sweep.count - len(missing), workers=concurrency)
    hung_after = (queued + 2) * deadline + BACKSTOP if hung_after is None else hung_after
    base = ray.put(sweep.spec.request)
    queue = iter(missing)
    in_flight: dict[Any, tuple[Variant, float]] = {}
    stopped: set[Any] = set()
    bar = _bar(sweep.count, run.skipped)
    try:
        while True:
            for variant in queue:
                ref = plan_variant_task.remote(
                    base, sweep.paths, variant.values, variant.mode, limits, deadline
                )
                in_flight[ref] = (variant, time.monotonic())
                if len(in_flight) >= concurrency + queued:
                    break
            if not in_flight:
                break
            ready, _ = ray.wait(list(in_flight), num_returns=1, timeout=WAIT)
            if not ready:
                stopped |= _stop_hung(in_flight, hung_after)
            for ref in ready:
                variant, _ = in_flight.pop(ref)
                row = _row(ref, ref in stopped, hung_after)
                results.add(variant, row)
                run.count(row["status"])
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
