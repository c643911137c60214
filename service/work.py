"""What a worker process runs (service.runner): the raw body in, JSON bytes out.

Each job validates the body itself, runs the solver under the request's deadline and
serialises the answer in slices, checking the deadline between them: a 100k-sample
trajectory is ~75 MB of JSON and a quarter of a second to write."""

from __future__ import annotations

import gc
import math
import pickle
import time
import traceback
import zlib
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from pydantic import TypeAdapter

from schemas import (
    CatalogEntry,
    Comparison,
    JointLimits,
    KinematicsRequest,
    PlanRequest,
    Ros2JointTrajectory,
    Ros2TrajectoryPoint,
    Trajectory,
    TrajectoryPoint,
)
from schemas.scene import SceneRequest
from solver.admission import PlanLimits, admit
from solver.errors import Deadline
from solver.kinematics import evaluate_kinematics
from solver.urdf import URDFLimits

from .jobs import COMPRESSION
from .validation import validate_body
from .warmup import warm_kinematics, warm_up
from .worker import PlanRecord

if TYPE_CHECKING:  # the checking workers import no planner (tests/test_layout.py)
    from solver.planner import Progress

POINTS_PER_SLICE = 2_000


_POINTS = TypeAdapter(list[TrajectoryPoint])
_ROS2_POINTS = TypeAdapter(list[Ros2TrajectoryPoint])


def _points_json(points: list[Any], adapter: TypeAdapter[list[Any]], deadline: Deadline) -> bytes:
    slices = []
    for start in range(0, len(points), POINTS_PER_SLICE):
        deadline.check()
        slices.append(adapter.dump_json(points[start : start + POINTS_PER_SLICE])[1:-1])
    return b"[" + b",".join(part for part in slices if part) + b"]"


def _ros2_json(message: Ros2JointTrajectory, deadline: Deadline) -> bytes:
    head = message.model_dump_json(exclude={"points"}).encode()
    return head[:-1] + b',"points":' + _points_json(message.points, _ROS2_POINTS, deadline) + b"}"


def trajectory_json(trajectory: Trajectory, deadline: Deadline) -> bytes:
    head = trajectory.model_dump_json(
        exclude={"points", "ros2_joint_trajectory", "ros2_per_arm"}
    ).encode()
    ros2 = trajectory.ros2_joint_trajectory
    per_arm = trajectory.ros2_per_arm
    per_arm_json = (
        b"null"
        if per_arm is None
        else b"[" + b",".join(_ros2_json(message, deadline) for message in per_arm) + b"]"
    )
    return (
        head[:-1]
        + b',"points":'
        + _points_json(trajectory.points, _POINTS, deadline)
        + b',"ros2_joint_trajectory":'
        + (b"null" if ros2 is None else _ros2_json(ros2, deadline))
        + b',"ros2_per_arm":'
        + per_arm_json
        + b"}"
    )


def comparison_json(comparison: Comparison, deadline: Deadline) -> bytes:
    head = comparison.model_dump_json(exclude={"pinv", "hqp"}).encode()
    return (
        head[:-1]
        + b',"pinv":'
        + trajectory_json(comparison.pinv, deadline)
        + b',"hqp":'
        + trajectory_json(comparison.hqp, deadline)
        + b"}"
    )


def _record(trajectory: Trajectory) -> PlanRecord:
    return (
        trajectory.mode,
        trajectory.metrics.compute_time,
        trajectory.failure.kind if trajectory.failure else None,
    )


def check_plan(deadline: Deadline, raw: bytes, limits: PlanLimits) -> float:
    """The refusals that need no planning (422 naming the field), answered before the
    planning queue; else the integration steps the plan should take (its lane)."""
    _, _, steps = admit(validate_body(PlanRequest, raw), limits)
    deadline.check()
    return steps


def plan(deadline: Deadline, raw: bytes, limits: PlanLimits) -> tuple[bytes, list[PlanRecord]]:
    from solver.plan import plan as plan_trajectory  # the planning workers' (warmed up) only

    trajectory = plan_trajectory(validate_body(PlanRequest, raw), deadline, limits)
    deadline.check()
    return trajectory_json(trajectory, deadline), [_record(trajectory)]


PROGRESS_PERIOD = 0.25  # s between two progress messages within one task


class ProgressSender:
    """The planner's progress to the server, as ("progress", (stage, tasks_done, task_count,
    steps, fraction)) messages: on every task finished or stage begun, else at most every
    PROGRESS_PERIOD s. The fraction gives planning 0.9 of the way, by tasks done."""

    def __init__(self, send: Callable[[Any], None]):
        self.send, self.last_time = send, 0.0
        self.last_key: tuple[str, int] | None = None

    def __call__(self, progress: Progress) -> None:
        key, now = (progress.stage, progress.tasks_done), time.monotonic()
        if key == self.last_key and now - self.last_time < PROGRESS_PERIOD:
            return
        self.last_key, self.last_time = key, now
        fraction = 0.9 * (progress.tasks_done / progress.task_count if progress.task_count else 1)
        self.send(
            (
                "progress",
                (
                    progress.stage,
                    progress.tasks_done,
                    progress.task_count,
                    progress.steps,
                    fraction,
                ),
            )
        )


def plan_job(
    deadline: Deadline, raw: bytes, limits: PlanLimits, send: Callable[[Any], None]
) -> tuple[bytes, str, list[PlanRecord]]:
    """A stored job's plan: the trajectory JSON compressed for the store, its status, and the
    record for the metrics; progress messages on the way."""
    from solver.plan import plan as plan_trajectory

    trajectory = plan_trajectory(
        validate_body(PlanRequest, raw), deadline, limits, ProgressSender(send)
    )
    deadline.check()
    payload = zlib.compress(trajectory_json(trajectory, deadline), COMPRESSION)
    return payload, trajectory.status, [_record(trajectory)]


def compare(deadline: Deadline, raw: bytes, limits: PlanLimits) -> tuple[bytes, list[PlanRecord]]:
    from solver.plan import compare as compare_modes

    comparison = compare_modes(validate_body(PlanRequest, raw), deadline, limits)
    deadline.check()
    return comparison_json(comparison, deadline), [
        _record(comparison.pinv),
        _record(comparison.hqp),
    ]


def kinematics(deadline: Deadline, raw: bytes, urdf_limits: URDFLimits) -> bytes:
    answer = evaluate_kinematics(validate_body(KinematicsRequest, raw), deadline, urdf_limits)
    deadline.check()
    return answer.model_dump_json().encode()


def robots(deadline: Deadline) -> bytes:
    """GET /v1/robots's answer: the catalog's entries with their chains' joints and limits."""
    from solver.catalog import CATALOG, catalog_chain

    def finite_or_none(value: float) -> float | None:
        return value if math.isfinite(value) else None

    entries = []
    for name, model in CATALOG.items():
        chain = catalog_chain(name)
        limits = [
            JointLimits(
                lower=finite_or_none(j.lower),
                upper=finite_or_none(j.upper),
                velocity=j.velocity,
                acceleration=j.acceleration,
                jerk=finite_or_none(j.jerk),
            )
            for j in chain.joints
        ]
        entries.append(
            CatalogEntry(
                name=name,
                description=model.description,
                joint_count=chain.dof,
                joint_names=[j.name for j in chain.joints],
                limits=limits,
            )
        )
    return _CATALOG.dump_json(entries)


_CATALOG = TypeAdapter(list[CatalogEntry])


def scene(deadline: Deadline, raw: bytes, limits: PlanLimits) -> bytes:
    from solver.scene import build_scene

    answer = build_scene(validate_body(SceneRequest, raw), deadline, limits)
    deadline.check()
    return answer.model_dump_json().encode()


JOBS: dict[str, Callable] = {
    "check_plan": check_plan,
    "plan": plan,
    "compare": compare,
    "kinematics": kinematics,
    "robots": robots,
    "scene": scene,
}
# Jobs that send messages on the way: they get the send function as their last argument.
REPORTING_JOBS: dict[str, Callable] = {"plan_job": plan_job}
WARM_UP: dict[str, Callable[[], None]] = {
    "plan": warm_up,
    "kinematics": warm_kinematics,
    "check": warm_kinematics,
}


def _portable(error: BaseException) -> BaseException:
    """The error itself if it survives pickling, else a RuntimeError that names it."""
    try:
        pickle.loads(pickle.dumps(error))
        return error
    except Exception:
        return RuntimeError(f"{type(error).__name__}: {error}")


def serve(connection, warm: str) -> None:
    """A worker's life (after service.worker.serve): warm up, say ready, then answer (job,
    expires, seconds, arguments) messages until the server closes the pipe."""
    WARM_UP[warm]()
    gc.collect()
    gc.freeze()  # what start-up built lives as long as the process
    connection.send("ready")
    while True:
        try:
            job, expires, seconds, arguments = connection.recv()
        except (EOFError, OSError):
            return
        try:
            deadline = Deadline.until(expires, seconds)
            if job in REPORTING_JOBS:
                reply = ("ok", REPORTING_JOBS[job](deadline, *arguments, connection.send))
            else:
                reply = ("ok", JOBS[job](deadline, *arguments))
        except Exception as error:
            reply = ("error", (_portable(error), traceback.format_exc()))
        connection.send(reply)
