"""The one entry point of planning: PlanRequest -> Trajectory."""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

import schemas

from .admission import PlanLimits, prepare
from .clearance import Clearance, SelfCheck, obstacle_body
from .convert import se3_from_pose, vector_from_schema
from .deliver import deliver
from .errors import NO_DEADLINE, Deadline, InvalidInput
from .limits import DistanceDampers, JointSpeedBounds, Limit
from .metrics import trajectory_metrics
from .planner import (
    ApproachSpec,
    CarrySpec,
    MoveSpec,
    Planner,
    PlannerSettings,
    Progress,
    ProgressCallback,
    ScrewSpec,
    SegmentOutcome,
    TaskSpec,
    velocity_cap,
)
from .resolve.hqp import HQPResolver
from .resolve.pinv import PinvResolver
from .ros2 import ros2_messages
from .self_pairs import check_allowed
from .srdf import srdf_allowed
from .step import Resolver
from .tasks import (
    AbsoluteOrientation,
    AbsolutePose,
    ArmClearance,
    Damping,
    JointLimitAvoidance,
    ObstacleAvoidance,
    Pointing,
    Posture,
    SelfClearance,
    Task,
)
from .verify import LIMIT_ROUNDING
from .workcell import Workcell


def _obstacles(workcell: schemas.Workcell):
    bodies = []
    for o in workcell.obstacles:
        if o.type == "sphere":
            bodies.append(
                obstacle_body(
                    "sphere", {"center": vector_from_schema(o.center), "radius": o.radius}
                )
            )
        elif o.type == "capsule":
            bodies.append(
                obstacle_body(
                    "capsule",
                    {
                        "a": vector_from_schema(o.a),
                        "b": vector_from_schema(o.b),
                        "radius": o.radius,
                    },
                )
            )
        else:
            bodies.append(
                obstacle_body(
                    "box", {"pose": se3_from_pose(o.pose), "size": vector_from_schema(o.size)}
                )
            )
    return bodies


def _task_spec(task) -> TaskSpec:
    if task.type == "approach":
        return ApproachSpec(se3_from_pose(task.target), task.linear_speed, task.angular_speed)
    if task.type == "move":
        return MoveSpec(
            tuple(se3_from_pose(w) for w in task.waypoints), task.linear_speed, task.angular_speed
        )
    if task.type == "carry":
        return CarrySpec(
            tuple(se3_from_pose(w) for w in task.waypoints),
            se3_from_pose(task.object),
            task.linear_speed,
            task.angular_speed,
        )
    return ScrewSpec(
        vector_from_schema(task.axis),
        vector_from_schema(task.point),
        task.pitch,
        task.turns,
        task.angular_speed,
        task.linear_speed,
    )


def _arm_index(workcell: Workcell, robot: int | str, loc: tuple) -> int:
    if robot in (1, 2):
        return int(robot) - 1
    names = [arm.name for arm in workcell.arms]
    if robot in names:
        return names.index(robot)
    raise InvalidInput(loc, f"unknown robot {robot!r}; use 1, 2, {names[0]!r} or {names[1]!r}")


def _absolute_task(workcell: Workcell, constraint, i: int) -> Task:
    arm = _arm_index(workcell, constraint.robot, ("secondary", "absolute", i, "robot"))
    if constraint.type == "pose":
        return AbsolutePose(arm, se3_from_pose(constraint.target))
    if constraint.type == "orientation":
        t = constraint.target
        return AbsoluteOrientation(arm, pin.Quaternion(t.w, t.x, t.y, t.z).toRotationMatrix())
    return Pointing(
        arm, vector_from_schema(constraint.axis), vector_from_schema(constraint.world_axis)
    )


def secondary_tasks(request: schemas.PlanRequest, workcell: Workcell, q0: np.ndarray) -> list[Task]:
    """The request's secondary criteria as tasks (section 4), in the composite's row order:
    joint limits, absolute constraints, obstacles, the other arm, the arm's own links,
    posture."""
    secondary = request.secondary
    tasks: list[Task] = []
    if secondary.joint_limit_avoidance:
        tasks.append(JointLimitAvoidance())
    tasks += [_absolute_task(workcell, c, i) for i, c in enumerate(secondary.absolute)]
    if secondary.obstacle_avoidance and request.workcell.obstacles:
        tasks.append(ObstacleAvoidance())
    if secondary.arm_clearance is not False:
        tasks.append(ArmClearance(clearance=_metres(secondary.arm_clearance)))
    if secondary.self_clearance is not False:
        tasks.append(SelfClearance(clearance=_metres(secondary.self_clearance)))
    if secondary.posture:
        tasks.append(Posture(q0.copy()))
    return tasks


def hard_limits(
    request: schemas.PlanRequest,
    workcell: Workcell,
    settings: PlannerSettings,
    body_names: tuple[str, ...] = (),
) -> list[Limit]:
    """hqp's limits: the joints' position, velocity and acceleration bounds, and the dampers
    on the distances the request keeps."""
    secondary = request.secondary
    speed = JointSpeedBounds(
        workcell.lower,
        workcell.upper,
        velocity_cap(workcell, settings),
        workcell.acceleration_limit * request.timing.acceleration_scale,
        workcell.joint_names,
    )
    dampers = DistanceDampers(
        obstacles=secondary.obstacle_avoidance and bool(request.workcell.obstacles),
        arms=secondary.arm_clearance is not False,
        arm_safety=_metres(secondary.arm_clearance),
        selves=secondary.self_clearance is not False,
        self_safety=_metres(secondary.self_clearance),
        body_names=body_names,
    )
    return [speed, dampers] if dampers.any else [speed]


def _metres(clearance: bool | float) -> float:
    """A clearance given as true / false (none kept beyond contact) or in metres."""
    return 0.0 if isinstance(clearance, bool) else float(clearance)


def _segment(segment: SegmentOutcome) -> schemas.Segment:
    diagnostics = None
    diagnostics_of = segment.diagnostics
    if diagnostics_of is not None:
        diagnostics = schemas.SegmentDiagnostics(
            levels=[
                schemas.LevelDiagnostics(
                    name=r.name, max_residual=r.max_residual, final_residual=r.final_residual
                )
                for r in diagnostics_of.levels.values()
            ],
            active_constraints=[
                schemas.ActiveConstraint(name=str(bound), steps=steps)
                for bound, steps in sorted(diagnostics_of.active.items(), key=lambda kv: -kv[1])
            ],
        )
    return schemas.Segment(
        task=segment.task,
        type=segment.type,
        start_index=segment.start_index,
        end_index=segment.end_index,
        converged=segment.converged,
        final_error=schemas.SegmentError(
            position=segment.final_position_error, orientation=segment.final_orientation_error
        ),
        diagnostics=diagnostics,
    )


def compare(
    request: schemas.PlanRequest, deadline: Deadline = NO_DEADLINE, limits: PlanLimits | None = None
) -> schemas.Comparison:
    """The same request in both modes, and their metrics side by side."""
    runs = {
        mode: plan(request.model_copy(update={"mode": mode}), deadline, limits)
        for mode in ("pinv", "hqp")
    }

    def path_length(t: schemas.Trajectory) -> float:
        q = np.array([p.positions for p in t.points])
        return float(np.abs(np.diff(q, axis=0)).sum()) if len(q) > 1 else 0.0

    rows = [
        ("task_position_error", lambda t: t.metrics.max_position_error),
        ("task_orientation_error", lambda t: t.metrics.max_orientation_error),
        (
            "path_position_deviation",
            lambda t: t.metrics.max_path_deviation and t.metrics.max_path_deviation.position,
        ),
        (
            "path_orientation_deviation",
            lambda t: t.metrics.max_path_deviation and t.metrics.max_path_deviation.orientation,
        ),
        ("max_joint_limit_violation", lambda t: t.metrics.max_joint_limit_violation),
        ("min_obstacle_distance", lambda t: t.metrics.min_obstacle_distance),
        ("min_arm_distance", lambda t: t.metrics.min_arm_distance),
        ("min_self_distance", lambda t: t.metrics.min_self_distance),
        ("joint_path_length", path_length),
        ("duration", lambda t: t.metrics.duration),
        ("compute_time", lambda t: t.metrics.compute_time),
        ("succeeded", lambda t: 1.0 if t.status == "succeeded" else 0.0),
    ]
    table = [
        schemas.ComparisonRow(metric=name, pinv=value(runs["pinv"]), hqp=value(runs["hqp"]))
        for name, value in rows
    ]
    return schemas.Comparison(pinv=runs["pinv"], hqp=runs["hqp"], table=table)


def _trajectory(
    request: schemas.PlanRequest,
    workcell: Workcell,
    delivered,
    metrics: schemas.Metrics,
    warnings: list[str],
) -> schemas.Trajectory:
    timed, failure = delivered.timed, delivered.failure
    every, per_arm = (
        ros2_messages(request.timing, workcell, timed) if request.timing.ros2 else (None, None)
    )
    return schemas.Trajectory(
        status="failed" if failure else "succeeded",
        reason=failure.detail if failure else None,
        failure=schemas.Failure(
            kind=failure.kind,
            task=failure.task,
            time=failure.time,
            detail=failure.detail,
            cause=failure.cause,
        )
        if failure
        else None,
        mode=request.mode,
        joint_names=workcell.joint_names,
        points=[
            schemas.TrajectoryPoint(
                positions=p.tolist(),
                velocities=v.tolist(),
                accelerations=a.tolist(),
                time_from_start=float(t),
            )
            for p, v, a, t in zip(
                timed.positions, timed.velocities, timed.accelerations, timed.times
            )
        ],
        segments=[_segment(segment) for segment in delivered.segments],
        metrics=metrics,
        warnings=warnings,
        ros2_joint_trajectory=every,
        ros2_per_arm=per_arm,
    )


def task_specs(request: schemas.PlanRequest) -> list[TaskSpec]:
    """The request's tasks as the planner takes them."""
    return [_task_spec(t) for t in request.tasks]


def planner_settings(request: schemas.PlanRequest, max_steps: int) -> PlannerSettings:
    path_tolerance = request.tolerances.path
    return PlannerSettings(
        step=request.timing.sample_period,
        position_tolerance=request.tolerances.position,
        orientation_tolerance=request.tolerances.orientation,
        max_position_tracking=path_tolerance.position,
        max_orientation_tracking=path_tolerance.orientation,
        velocity_scale=request.timing.velocity_scale,
        max_steps=max_steps,
    )


def build_planner(
    request: schemas.PlanRequest,
    workcell: Workcell,
    clearance: Clearance,
    q0: np.ndarray,
    max_steps: int = PlanLimits.max_steps,
) -> Planner:
    """The planner a request asks for: its secondary tasks and its mode's resolver, pinv's
    chain, or the HQP on its backend under the hard limits (with damping last)."""
    settings = planner_settings(request, max_steps)
    tasks = secondary_tasks(request, workcell, q0)
    limits: list[Limit] = []
    resolver: Resolver
    if request.mode == "hqp":
        names = tuple(body.name for body in clearance.links)
        limits = hard_limits(request, workcell, settings, names)
        tasks.append(Damping(workcell.dof))
        resolver = HQPResolver(request.solver, settings.step)
    else:
        resolver = PinvResolver(
            velocity_cap(workcell, settings), settings.step, request.secondary.self_motion
        )
    return Planner(workcell, clearance, tasks, limits, resolver, settings)


def workcell_clearance(
    request: schemas.PlanRequest,
    workcell: Workcell,
    q0: np.ndarray,
    deadline: Deadline = NO_DEADLINE,
) -> Clearance:
    """The workcell's bodies, its obstacles and, with self_clearance, the self pairs to
    measure (workcell.allowed_collisions checked against the bodies' names either way)."""
    secondary, allowed = request.secondary, request.workcell.allowed_collisions
    self_check = None
    if secondary.self_clearance is not False:
        robots = request.workcell.robots or []
        srdfs = [(arm.name, robot.srdf) for arm, robot in zip(workcell.arms, robots)]
        exempt = tuple(allowed) + tuple(srdf_allowed(srdfs))
        self_check = SelfCheck(_metres(secondary.self_clearance), exempt, q0)
    clearance = Clearance(workcell, _obstacles(request.workcell), self_check, deadline)
    check_allowed([body.name for body in clearance.links], allowed)
    arm_clearance = _metres(secondary.arm_clearance)
    if secondary.arm_clearance is not False and arm_clearance > clearance.largest_arm_distance():
        raise InvalidInput(
            ("secondary", "arm_clearance"),
            f"{arm_clearance:g} m can never hold: the two arms' bodies are never more than "
            f"{clearance.largest_arm_distance():.3g} m apart",
        )
    return clearance


def plan(
    request: schemas.PlanRequest,
    deadline: Deadline = NO_DEADLINE,
    limits: PlanLimits | None = None,
    progress: ProgressCallback | None = None,
) -> schemas.Trajectory:
    """progress: called every few hundred integration steps and after each task, then once
    as timing and the verifier start."""
    started = time.perf_counter()
    limits = limits or PlanLimits()
    workcell, q0 = prepare(request, limits)
    clearance = workcell_clearance(request, workcell, q0, deadline)
    planner = build_planner(request, workcell, clearance, q0, limits.max_steps)
    specs = task_specs(request)
    outcome = planner.plan(q0, specs, deadline, progress, limits.step_pause)
    if progress is not None:
        done = sum(1 for s in outcome.segments if s.task >= 0)
        progress(Progress("timing", done, len(specs), len(outcome.path) - 1))
    delivered = deliver(request, workcell, clearance, specs, outcome, limits.max_points, deadline)
    metrics = trajectory_metrics(
        delivered.timed, delivered.verdict, delivered.segments, compute_started=started
    )
    warnings = (
        [f"{arm.name}: {arm.geometry_warning}" for arm in workcell.arms if arm.geometry_warning]
        + list(outcome.warnings)
        + list(delivered.warnings)
    )
    if request.mode == "pinv" and metrics.max_joint_limit_violation > LIMIT_ROUNDING:
        warnings.append(
            f"joint limits exceeded by up to {metrics.max_joint_limit_violation:.3g} (pinv mode "
            "has no hard limits; hqp has)"
        )
    return _trajectory(request, workcell, delivered, metrics, warnings)
