"""The refusals that need no planning: a plan request's workcell builds, its start fits it,
its limit overrides name its joints, and its tasks fit what one request may ask for (each an
InvalidInput, 422 naming the field). Light on purpose: the workers that answer these before
the planning queue import this, not the planner."""

from __future__ import annotations

import math

import numpy as np

import schemas

from .convert import vector_from_schema, workcell_from_schema
from .errors import InvalidInput
from .jacobians import KinematicState
from .request_limits import PlanLimits
from .ros2 import check_joint_names
from .workcell import Workcell


def _recovery_seconds(
    request: schemas.PlanRequest, workcell: Workcell, q0: np.ndarray, limits: PlanLimits
) -> float:
    """How long hqp's recovery of joints that start outside their limits takes, at least:
    rest to rest over the excess e, e / v + v / a once cruising is reached, else 2 sqrt(e / a)."""
    excess = np.maximum(np.maximum(q0 - workcell.upper, workcell.lower - q0), 0.0)
    velocity = workcell.velocity_limit * request.timing.velocity_scale
    acceleration = workcell.acceleration_limit * request.timing.acceleration_scale
    cruising = excess >= velocity**2 / acceleration
    rest_to_rest = np.where(
        cruising,
        excess / velocity + velocity / acceleration,
        2.0 * np.sqrt(excess / acceleration),
    )
    seconds = float(rest_to_rest.max(initial=0.0))
    step = request.timing.sample_period
    if seconds / step > limits.max_steps:
        raise InvalidInput(
            ("start",),
            f"joints start up to {excess.max():.3g} outside their limits: bringing them back "
            f"takes about {seconds / step:.3g} integration steps; the limit is "
            f"{limits.max_steps}",
        )
    return seconds


def _task_seconds(request: schemas.PlanRequest, start: KinematicState, limits: PlanLimits) -> float:
    """The tasks' durations at their speeds (a move's or a carry's path length checked on
    the way; a carry's object from where tool 1 starts)."""
    seconds = 0.0
    previous = start.relative_pose.translation
    carried = start.tool_poses[0].translation
    for i, task in enumerate(request.tasks):
        if task.type in ("move", "carry"):
            first = carried if task.type == "carry" else previous
            points = [first] + [vector_from_schema(w.position) for w in task.waypoints]
            length = float(sum(np.linalg.norm(b - a) for a, b in zip(points[:-1], points[1:])))
            if length > limits.max_path_length:
                kind = "object's" if task.type == "carry" else "relative"
                raise InvalidInput(
                    ("tasks", i, "waypoints"),
                    f"the {kind} path is {length:.3g} m long; the limit is "
                    f"{limits.max_path_length:g} m",
                )
            turning = np.pi * len(task.waypoints) / task.angular_speed / 4
            seconds += length / task.linear_speed + turning
            if task.type == "carry":
                carried = points[-1]
            else:
                previous = points[-1]
        elif task.type == "screw":
            seconds += 2 * np.pi * abs(task.turns) / task.angular_speed
        elif task.type == "approach":
            target = vector_from_schema(task.target.position)
            distance = float(np.linalg.norm(target - previous))
            seconds += distance / task.linear_speed + np.pi / task.angular_speed
            previous = target
    return seconds


def _check_size(
    request: schemas.PlanRequest, workcell: Workcell, q0: np.ndarray, limits: PlanLimits
) -> float:
    """Refuse (422, naming the field) what would run past the limits, before running it;
    else the integration steps it should take (the service's lanes go by them)."""
    step, dof = request.timing.sample_period, workcell.dof
    seconds = _recovery_seconds(request, workcell, q0, limits) if request.mode == "hqp" else 0.0
    seconds += _task_seconds(request, KinematicState(workcell, q0), limits)
    steps = seconds / step
    if not math.isfinite(steps) or steps > limits.max_steps:
        raise InvalidInput(
            ("timing", "sample_period"),
            f"the tasks need about {steps:.3g} integration steps of {step:g} s; "
            f"the limit is {limits.max_steps}: use a longer sample_period or fewer, shorter tasks",
        )
    if steps * dof > limits.max_step_joints:
        raise InvalidInput(
            ("timing", "sample_period"),
            f"the tasks need about {steps:.3g} integration steps of {dof} joints; "
            f"the limit is {limits.max_step_joints} steps x joints",
        )
    return steps


def prepare(request: schemas.PlanRequest, limits: PlanLimits) -> tuple[Workcell, np.ndarray]:
    """The refusals that need no planning (InvalidInput, 422 naming the field): the workcell
    builds, `start` fits it, `timing.limits` name its joints, and the tasks fit the limits."""
    workcell, q0, _ = admit(request, limits)
    return workcell, q0


def admit(request: schemas.PlanRequest, limits: PlanLimits) -> tuple[Workcell, np.ndarray, float]:
    """prepare()'s workcell and start, and the integration steps the tasks should take."""
    try:
        workcell = workcell_from_schema(request.workcell, limits.urdf)
    except InvalidInput as error:
        raise error.under("workcell") from None
    q0 = workcell.check_positions(request.start, ("start",))
    _apply_jerk_limits(workcell, request.timing.jerk_limits)
    _apply_limit_overrides(workcell, request.timing.limits)
    check_joint_names(request.timing, workcell)
    steps = _check_size(request, workcell, q0, limits)
    return workcell, q0, steps


def _apply_jerk_limits(workcell: Workcell, jerk: float | list[float] | None) -> None:
    if jerk is None:
        return
    if isinstance(jerk, list):
        if len(jerk) not in (1, workcell.dof):
            raise InvalidInput(
                ("timing", "jerk_limits"),
                f"expected 1 or {workcell.dof} values (one per joint), got {len(jerk)}",
            )
        workcell.jerk_limit[:] = jerk
    else:
        workcell.jerk_limit[:] = jerk


def _apply_limit_overrides(workcell: Workcell, overrides: list[schemas.JointLimitOverride]) -> None:
    for i, override in enumerate(overrides):
        if override.joint not in workcell.joint_names:
            raise InvalidInput(
                ("timing", "limits", i, "joint"),
                f"unknown joint {override.joint!r}; joints are {', '.join(workcell.joint_names)}",
            )
        k = workcell.joint_names.index(override.joint)
        if override.velocity is not None:
            workcell.velocity_limit[k] = override.velocity
        if override.acceleration is not None:
            workcell.acceleration_limit[k] = override.acceleration
        if override.jerk is not None:
            workcell.jerk_limit[k] = override.jerk
