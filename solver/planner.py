"""Relative task sequences -> a joint path, one closed-loop integration step at a time.

Each step builds the task stack (the phase's relative task, then the secondary rows),
asks the resolver for qdot, and scales the whole step so no joint exceeds its velocity
limit (never clamping single joints, so the relative motion keeps its shape); reference
time advances by the same scale.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
import pinocchio as pin

from .clearance import Clearance
from .jacobians import KinematicState, relative_distance_jacobian
from .sequence import MoveReference, ScrewReference, error_norms, pose_error
from .stack import ApproachTask, MatingTask, StepStack
from .tasks import (
    AbsoluteOrientation,
    AbsolutePose,
    ArmClearance,
    JointLimitAvoidance,
    ObstacleAvoidance,
    Pointing,
    Posture,
    Rows,
)
from .workcell import Workcell


@dataclass(frozen=True)
class ApproachSpec:
    target: pin.SE3
    linear_speed: float
    angular_speed: float
    type: str = "approach"


@dataclass(frozen=True)
class MoveSpec:
    waypoints: tuple[pin.SE3, ...]
    linear_speed: float
    angular_speed: float
    type: str = "move"


@dataclass(frozen=True)
class ScrewSpec:
    axis: np.ndarray
    point: np.ndarray
    pitch: float
    turns: float
    angular_speed: float
    linear_speed: float
    type: str = "screw"


TaskSpec = ApproachSpec | MoveSpec | ScrewSpec


@dataclass
class SecondaryCriteria:
    joint_limits: JointLimitAvoidance | None = None
    obstacles: ObstacleAvoidance | None = None
    arms: ArmClearance | None = None
    absolute: list[AbsolutePose | AbsoluteOrientation | Pointing] = field(default_factory=list)
    posture: Posture | None = None


@dataclass(frozen=True)
class PlannerSettings:
    step: float = 0.01  # integration step, s
    position_gain: float = 10.0  # 1/s, closed loop on the relative pose error
    orientation_gain: float = 10.0
    position_tolerance: float = 1e-4
    orientation_tolerance: float = 1e-3
    velocity_scale: float = 1.0
    stall_time: float = 2.0  # s without progress ends a segment as failed
    max_tracking_error: float = 0.05  # m (or rad) behind the reference ends a segment as failed
    max_steps: int = 100_000


@dataclass
class SegmentOutcome:
    task: int
    type: str
    start_index: int
    end_index: int
    converged: bool
    final_position_error: float
    final_orientation_error: float
    reference: MoveReference | ScrewReference | None  # None for approach


@dataclass
class PathOutcome:
    path: np.ndarray  # (K, N)
    tau: np.ndarray  # (K,) reference time of each point within its segment
    segment_of_point: np.ndarray  # (K,) segment index of each point (a segment's first point is the previous end)
    segments: list[SegmentOutcome]
    failure: str | None


class Planner:
    def __init__(self, workcell: Workcell, clearance: Clearance, criteria: SecondaryCriteria,
                 resolve: Callable[[StepStack], np.ndarray], settings: PlannerSettings):
        self.workcell = workcell
        self.clearance = clearance
        self.criteria = criteria
        self.resolve = resolve
        self.settings = settings
        self.link_joint_ids = [body.joint_id for body in clearance.links]
        self.velocity_limit = workcell.velocity_limit * settings.velocity_scale
        influences = []
        if criteria.obstacles:
            influences.append(criteria.obstacles.influence)
        if criteria.arms:
            influences.append(criteria.arms.clearance + criteria.arms.influence)
        self.proximity_range = max(influences, default=0.0)

    def secondary_rows(self, state: KinematicState) -> list[Rows]:
        c = self.criteria
        rows: list[Rows] = []
        if c.joint_limits:
            rows += c.joint_limits.rows(state.q, self.workcell.lower, self.workcell.upper)
        for constraint in c.absolute:
            rows += constraint.rows(state)
        if self.proximity_range > 0.0:
            obstacle_hits, arm_hits = self.clearance.evaluate(within=self.proximity_range)
            if c.obstacles:
                rows += c.obstacles.rows(state, self.link_joint_ids, obstacle_hits)
            if c.arms:
                rows += c.arms.rows(state, self.link_joint_ids, arm_hits)
        if c.posture:
            rows += c.posture.rows(state.q)
        return rows

    def plan(self, q0: np.ndarray, tasks: Sequence[TaskSpec]) -> PathOutcome:
        self._path = [q0.copy()]
        self._tau = [0.0]
        self._segment_of_point = [0]
        segments: list[SegmentOutcome] = []
        failure = None
        for index, task in enumerate(tasks):
            outcome, failure = self._run_segment(index, task)
            segments.append(outcome)
            if failure:
                break
        return PathOutcome(np.array(self._path), np.array(self._tau), np.array(self._segment_of_point), segments, failure)

    def _run_segment(self, index: int, task: TaskSpec) -> tuple[SegmentOutcome, str | None]:
        s = self.settings
        wc = self.workcell
        q = self._path[-1].copy()
        start_index = len(self._path) - 1
        start_pose = KinematicState(wc, q).relative_pose.copy()
        reference: MoveReference | ScrewReference | None = None
        if isinstance(task, MoveSpec):
            reference = MoveReference(start_pose, list(task.waypoints), task.linear_speed, task.angular_speed, s.step)
        elif isinstance(task, ScrewSpec):
            reference = ScrewReference(start_pose, task.axis, task.point, task.pitch, task.turns, task.angular_speed, task.linear_speed)
        goal = task.target if isinstance(task, ApproachSpec) else reference.end
        label = f"task {index} ({task.type})"

        tau = 0.0
        last_rotation = None
        best = math.inf
        best_step = 0
        stall_steps = max(int(s.stall_time / s.step), 10)
        failure = None
        position_error = orientation_error = math.inf
        step = 0
        while True:
            state = KinematicState(wc, q)
            T_R = state.relative_pose
            position_error, orientation_error = error_norms(goal, T_R)
            tracking = reference is not None and tau < reference.duration
            if not tracking and position_error <= s.position_tolerance and orientation_error <= s.orientation_tolerance:
                break
            J_R = state.relative_jacobian()
            if reference is None:
                error = pose_error(goal, T_R)
                if last_rotation is not None and np.linalg.norm(error[3:]) > math.pi - 0.05 and error[3:] @ last_rotation < 0:
                    error[3:] = -error[3:]  # a half turn has two directions: keep the one under way
                last_rotation = error[3:]
                distance, target_distance = np.linalg.norm(T_R.translation), np.linalg.norm(goal.translation)
                # One scale for distance, rotation and position, so they finish together.
                d_dot = s.position_gain * (target_distance - distance)
                omega = s.orientation_gain * error[3:]
                linear = s.position_gain * error[:3]
                demand = max(abs(d_dot) / task.linear_speed, np.linalg.norm(linear) / task.linear_speed,
                             np.linalg.norm(omega) / task.angular_speed, 1.0)
                d_dot, omega, linear = d_dot / demand, omega / demand, linear / demand
                primary = ApproachTask(J_R, relative_distance_jacobian(T_R, J_R), np.concatenate([[d_dot], omega]), linear)
            else:
                target, _ = reference.at(tau)
                # Feed-forward: the reference's secant over the coming step (exact for the
                # step actually integrated, ramps and turns included).
                horizon = min(s.step, reference.next_break(tau) - tau) if tracking else s.step
                ahead, _ = reference.at(tau + horizon)
                feedforward = pose_error(ahead, target) / horizon
                error = pose_error(target, T_R)
                if tracking and max(np.linalg.norm(error[:3]), np.linalg.norm(error[3:])) > s.max_tracking_error:
                    failure = (f"{label}: could not follow the relative path (error {np.linalg.norm(error[:3]):.3g} m, "
                               f"{np.linalg.norm(error[3:]):.3g} rad at t = {tau:.2f} s of {reference.duration:.2f} s)")
                    break
                gains = np.repeat([s.position_gain, s.orientation_gain], 3)
                primary = MatingTask(J_R, feedforward + gains * error)
            qdot = self.resolve(StepStack(primary, self.secondary_rows(state)))
            if not np.all(np.isfinite(qdot)):
                failure = f"{label}: the resolver returned a non-finite joint velocity"
                break
            peak = np.max(np.abs(qdot) / self.velocity_limit)
            scale = 1.0 / peak if peak > 1.0 else 1.0
            advance = scale * s.step
            if tracking:  # land on each waypoint (and the end) instead of cutting past it
                advance = min(advance, reference.next_break(tau) - tau)
            q = q + advance * qdot
            tau += advance
            self._path.append(q)
            self._tau.append(tau)
            self._segment_of_point.append(index)
            step += 1

            progress = position_error + 0.1 * orientation_error  # 0.1 m per rad
            if tracking:  # progress is the reference's: it must keep moving
                best = math.inf
                if scale > 1e-2:
                    best_step = step
            elif progress < best * (1.0 - 1e-3):
                best, best_step = progress, step
            if step - best_step > stall_steps:
                failure = (f"{label}: stalled {position_error:.3g} m / {orientation_error:.3g} rad from its "
                           f"{'target' if reference is None else 'final waypoint'}; the target may be out of reach")
                break
            if len(self._path) > s.max_steps:
                failure = f"{label}: step limit ({s.max_steps}) reached {position_error:.3g} m from the target"
                break
        end_index = len(self._path) - 1
        outcome = SegmentOutcome(index, task.type, start_index, end_index, failure is None,
                                 position_error, orientation_error, reference)
        return outcome, failure
