"""One variant planned where it runs (a Ray worker): its request built, validated and planned
by the same plan() as POST /v1/plan, under the same limits and deadline; the answer as one
row of the results."""

from __future__ import annotations

import os
import socket
import time
from dataclasses import dataclass, field
from typing import Any

import pydantic

from schemas import PlanRequest, Trajectory
from solver.admission import PlanLimits
from solver.errors import Deadline, DeadlineExceeded, InvalidInput

from .spec import SpecError, validation_message, variant_request

# Row statuses: a trajectory's own (succeeded, failed), or what the service would have answered
# instead of one: rejected (422), timeout (504), error (the variant's worker died on every try).
STATUSES = ("succeeded", "failed", "rejected", "timeout", "error")

METRIC_COLUMNS = (
    "duration",
    "max_path_deviation",
    "max_path_deviation_orientation",
    "max_position_error",
    "max_orientation_error",
    "min_obstacle_distance",
    "min_arm_distance",
    "min_self_distance",
    "min_distance",
    "max_joint_limit_violation",
    "compute_time",
)


@dataclass
class SweepRun:
    """What one tandem-sweep run did."""

    planned: int = 0  # variants planned by this run
    skipped: int = 0  # variants already stored (--resume)
    statuses: dict[str, int] = field(default_factory=dict)
    workers: int = 0

    def count(self, status: str) -> None:
        self.planned += 1
        self.statuses[status] = self.statuses.get(status, 0) + 1


def worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def metrics_row(trajectory: Trajectory) -> dict[str, Any]:
    """The row's figures of a returned trajectory (min_distance: the least of its min
    distances, the variant's clearance margin)."""
    metrics = trajectory.metrics
    deviation = metrics.max_path_deviation
    distances = [
        d
        for d in (
            metrics.min_obstacle_distance,
            metrics.min_arm_distance,
            metrics.min_self_distance,
        )
        if d is not None
    ]
    return {
        "status": trajectory.status,
        "failure_kind": trajectory.failure.kind if trajectory.failure else None,
        "reason": trajectory.reason,
        "duration": metrics.duration,
        "max_path_deviation": deviation.position if deviation else None,
        "max_path_deviation_orientation": deviation.orientation if deviation else None,
        "max_position_error": metrics.max_position_error,
        "max_orientation_error": metrics.max_orientation_error,
        "min_obstacle_distance": metrics.min_obstacle_distance,
        "min_arm_distance": metrics.min_arm_distance,
        "min_self_distance": metrics.min_self_distance,
        "min_distance": min(distances) if distances else None,
        "max_joint_limit_violation": metrics.max_joint_limit_violation,
        "compute_time": metrics.compute_time,
    }


def outcome_row(status: str, reason: str, kind: str | None = None) -> dict[str, Any]:
    """The row of a variant that returned no trajectory."""
    row: dict[str, Any] = dict.fromkeys(METRIC_COLUMNS)
    row.update(status=status, failure_kind=kind, reason=reason)
    return row


def plan_variant(
    base: dict[str, Any],
    paths: list[str],
    values: tuple[Any, ...],
    mode: str,
    limits: PlanLimits,
    deadline: float,
) -> dict[str, Any]:
    """The row of one variant (without its index and values, which the driver adds)."""
    from solver.plan import plan

    started = time.perf_counter()
    try:
        request = PlanRequest.model_validate(variant_request(base, paths, values, mode))
        row = metrics_row(plan(request, Deadline(deadline), limits))
    except pydantic.ValidationError as error:
        row = outcome_row("rejected", validation_message(error))
    except (SpecError, InvalidInput) as error:
        row = outcome_row("rejected", str(error))
    except DeadlineExceeded as error:
        row = outcome_row("timeout", str(error), "deadline")
    row["worker"] = worker_name()
    row["worker_time"] = time.perf_counter() - started
    return row
